"""Spring-analogy deformation (Eq. 19-21): linear solve vs Eq. 19 sweeps, modal
superposition, rigid motion, sliding planes, 2-D layers, inversion detection."""

import numpy as np
import pytest

from fsi_core.config import ConfigError
from fsi_core.deform import (
    MeshInvertedError,
    SpringConfig,
    SpringDeformer,
    jacobi_sweeps,
    preconditioners,
)
from fsi_core.mesh import box, rectangle

# CG stops at a relative residual rtol; the error in the displacement is at most
# cond(A) * rtol times its size. On these ~100-node meshes cond(A) < 1e3, so with
# rtol = 1e-12 an agreement of 1e-8 relative is a safe but still sharp bound.
RTOL = 1e-12
AGREE = 1e-8


def _bump(x, amp=0.05):
    """A smooth wall displacement vanishing on the wall's edges (unit square)."""
    d = np.zeros((x.shape[0], 3))
    d[:, 2] = amp * np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1])
    return d


@pytest.mark.parametrize("precond", preconditioners.names())
@pytest.mark.parametrize("cell", ["tet", "hex"])
def test_linear_solve_equals_eq19_iterated(precond, cell):
    m = box(4, 4, 4, cell=cell, perturb=0.2, seed=2)
    d = SpringDeformer(m, ["zmin"], config=SpringConfig(rtol=RTOL, preconditioner=precond, k_fac=3.0))
    sn = d.surface_nodes
    disp = _bump(m.nodes[sn])
    u = d.solve(disp)
    presc = np.flatnonzero(d._prescribed)
    dp = np.zeros((m.n_nodes, 3))
    dp[sn] = disp
    uj, sweeps = jacobi_sweeps(d.edges, m.nodes, m.n_nodes, presc, dp[presc], tol=1e-14)
    assert sweeps > 10  # a real iteration, not the initial guess
    assert np.abs(u - uj).max() < AGREE * np.abs(disp).max()
    # equilibrium of every free node (Eq. 19 fixed point), and the boundary values
    np.testing.assert_array_equal(u[sn], disp)
    fixed = m.boundary_nodes(["xmin", "xmax", "ymin", "ymax", "zmax"])
    fixed = np.setdiff1d(fixed, sn)
    np.testing.assert_array_equal(u[fixed], 0.0)
    assert np.abs(u[m.cell_node_idx]).max() > 0


def test_modal_superposition_equals_direct_solve():
    m = box(4, 3, 3, cell="prism", perturb=0.15, seed=4)
    d = SpringDeformer(m, ["zmin", "xmin"], config=SpringConfig(rtol=RTOL))
    rng = np.random.default_rng(0)
    ns = d.surface_nodes.size
    phi = rng.normal(scale=0.01, size=(3, ns, 3))
    d.set_modes(phi)
    q = np.array([0.7, -1.3, 0.4])
    x_modal = d.deform(q)
    x_direct = m.nodes + d.solve(np.tensordot(q, phi, axes=1))
    assert np.abs(x_modal - x_direct).max() < AGREE * np.abs(phi).max()
    # the precomputed fields are linear: D(q) = sum q_i D_i
    np.testing.assert_allclose(d.modal_displacement(2 * q), 2 * (x_modal - m.nodes), atol=1e-15)


@pytest.mark.parametrize("cell", ["tet", "pyramid"])
def test_rigid_translation_of_all_boundaries(cell):
    m = box(3, 3, 3, cell=cell, perturb=0.2)
    names = [p.name for p in m.patches]
    d = SpringDeformer(m, names, config=SpringConfig(rtol=RTOL))
    t = np.array([0.03, -0.02, 0.05])
    u = d.solve(np.tile(t, (d.surface_nodes.size, 1)))
    # interior nodes exist and move rigidly
    assert d.n_dof > 0
    assert np.abs(u - t).max() < AGREE * np.abs(t).max()


def test_sliding_symmetry_plane_and_rigid_slide():
    m = box(4, 3, 3, cell="tet", perturb=0.2)
    d = SpringDeformer(m, ["zmin", "zmax", "xmin", "xmax"], sliding=["ymin", "ymax"],
                       config=SpringConfig(rtol=RTOL))
    sn = d.surface_nodes
    # rigid slide along x: sliding nodes and interior follow exactly
    t = np.array([0.05, 0.0, 0.0])
    u = d.solve(np.tile(t, (sn.size, 1)))
    assert np.abs(u - t).max() < AGREE * 0.05
    # a wall bump: nodes on y planes keep y = const but move in x and z
    disp = np.zeros((sn.size, 3))
    x = m.nodes[sn]
    on_zmin = np.abs(x[:, 2]) < 1e-12
    disp[on_zmin, 2] = 0.05 * np.sin(np.pi * x[on_zmin, 0])
    u = d.solve(disp)
    ysl = np.setdiff1d(m.boundary_nodes(["ymin", "ymax"]), sn)
    assert ysl.size > 0
    np.testing.assert_array_equal(u[ysl, 1], 0.0)
    assert np.abs(u[ysl, 2]).max() > 1e-3


def test_2d_layers_move_together_in_plane():
    m = rectangle(6, 5, cell="tri", perturb=0.15, dz=0.4)
    d = SpringDeformer(m, ["ymin"], config=SpringConfig(rtol=RTOL))
    sn = d.surface_nodes
    x = m.nodes[sn]
    disp = np.zeros((sn.size, 3))
    disp[:, 1] = 0.05 * np.sin(np.pi * x[:, 0])
    disp[:, 0] = 0.02 * np.sin(np.pi * x[:, 0])
    u = d.solve(disp)
    a, b = m.extrude_pairs.T
    np.testing.assert_array_equal(u[a], u[b])  # tied, not merely close
    np.testing.assert_array_equal(u[:, 2], 0.0)
    assert np.abs(u[:, 1]).max() == pytest.approx(0.05, rel=1e-6)
    # the in-plane system is the 2-D spring system: Eq. 19 on one layer
    e2 = d.edges[(np.isin(d.edges[:, 0], a)) & (np.isin(d.edges[:, 1], a))]
    presc = np.concatenate([a[d._prescribed[a]], b])  # layer b is not in the 2-D system
    uj, _ = jacobi_sweeps(e2, m.nodes, m.n_nodes, presc, u[presc], tol=1e-14)
    assert np.abs(uj[a] - u[a]).max() < AGREE * 0.05
    with pytest.raises(ConfigError, match="z component"):
        bad = disp.copy()
        bad[:, 2] = 0.01
        d.solve(bad)


def test_inversion_detected_and_state_kept():
    m = box(3, 3, 3, cell="hex")
    d = SpringDeformer(m, ["zmin"])
    sn = d.surface_nodes
    phi = np.zeros((1, sn.size, 3))
    x = m.nodes[sn]
    inner = (x[:, 0] > 0.1) & (x[:, 0] < 0.9) & (x[:, 1] > 0.1) & (x[:, 1] < 0.9)
    phi[0, inner, 2] = 1.0  # push the inner wall nodes up
    d.set_modes(phi)
    ok = d.deform([0.1])
    assert np.all(m.cell_volume_check(ok)[1] > 0)
    with pytest.raises(MeshInvertedError) as exc:
        d.deform([0.9])  # past the first cell layer (height 1/3) and beyond
    err = exc.value
    assert err.cells.size > 0 and err.min_volume <= 0
    assert err.amplitude == pytest.approx(0.9)
    assert "cell" in str(err) and "0.9" in str(err)
    # the bad cells are the ones above the pushed nodes
    assert np.all(m.cell_centroid[err.cells, 2] < 2 / 3)
    np.testing.assert_array_equal(d.nodes, ok)


def test_incremental_mode():
    m = box(4, 4, 3, cell="tet", perturb=0.1)
    cfg = SpringConfig(rtol=RTOL, mode="incremental")
    d = SpringDeformer(m, ["zmin"], config=cfg)
    lin = SpringDeformer(m, ["zmin"], config=SpringConfig(rtol=RTOL))
    sn = d.surface_nodes
    phi = _bump(m.nodes[sn], amp=1.0)[None]
    d.set_modes(phi)
    lin.set_modes(phi)
    # first step from the reference: identical to the frozen-spring solve
    x1 = d.deform([0.02])
    assert np.abs(x1 - lin.deform([0.02])).max() < AGREE
    # marching to a large deformation: boundary exactly on target, mesh valid,
    # and the answer differs from the linear one (springs were re-linearised)
    for qk in np.linspace(0.05, 0.3, 6):
        x = d.deform([qk])
    np.testing.assert_allclose(x[sn] - m.nodes[sn], 0.3 * phi[0], atol=1e-14)
    assert m.invalid_cells(x).size == 0
    xl = lin.deform([0.3])
    assert np.abs(x - xl).max() > 1e-4


def test_incremental_state_restore_repeats_a_step():
    # A strongly coupled step is re-done from its start state: restoring the
    # deformer's state must make the repeated step bit-identical.
    m = box(4, 4, 3, cell="tet", perturb=0.1)
    d = SpringDeformer(m, ["zmin"], config=SpringConfig(rtol=RTOL, mode="incremental"))
    d.set_modes(_bump(m.nodes[d.surface_nodes], amp=1.0)[None])
    d.deform([0.05])
    start = d.state()
    first = d.deform([0.1]).copy()
    d.deform([0.2])  # wander off
    d.set_state(start)
    np.testing.assert_array_equal(d.deform([0.1]), first)
    with pytest.raises(ConfigError, match="state nodes"):
        d.set_state((np.zeros((3, 3)), start[1]))


def test_bad_inputs_refused():
    m = box(2, 2, 2)
    with pytest.raises(ConfigError, match="not a patch"):
        SpringDeformer(m, ["wall"])
    with pytest.raises(ConfigError, match="more than one role"):
        SpringDeformer(m, ["zmin"], sliding=["zmin"])
    with pytest.raises(ConfigError, match="SpringConfig.preconditioner"):
        SpringConfig(preconditioner="magic")
    d = SpringDeformer(m, ["zmin"])
    with pytest.raises(ConfigError, match="expected shape"):
        d.solve(np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="set_modes"):
        d.deform([1.0])


def test_moving_baffle_keeps_twins_and_gcl():
    """A plate baffle bends; both wetted sides move as one surface and the swept
    volumes of the deformation satisfy the discrete GCL."""
    from fsi_core.mesh import gmsh_cases

    m = gmsh_cases.plate_in_box(size=0.3)
    d = SpringDeformer(m, ["plate"], config=SpringConfig(rtol=RTOL))
    sn = d.surface_nodes
    x = m.nodes[sn]
    phi = np.zeros((1, sn.size, 3))
    phi[0, :, 2] = np.sin(np.pi * (x[:, 0] - 0.5)) * np.sin(np.pi * (x[:, 1] - 0.25) / 0.5)
    d.set_modes(phi)
    x0 = m.nodes.copy()
    x1 = d.deform([0.1])
    sw = m.face_swept_volume(x0, x1)
    v0 = m.cell_volume.copy()
    m.update_geometry(x1)
    cells = np.repeat(np.arange(m.n_cells), np.diff(m.cell_face_ptr))
    dv = np.zeros(m.n_cells)
    np.add.at(dv, cells, m.cell_face_sign * sw[m.cell_face_idx])
    assert np.abs(dv - (m.cell_volume - v0)).max() < 1e-12 * v0.mean()
    p = m.patch("plate")
    f = np.arange(p.start, p.stop)
    np.testing.assert_allclose(m.face_area_vec[f], -m.face_area_vec[m.baffle_twin[f]], atol=1e-15)
    assert m.cell_volume.sum() == pytest.approx(v0.sum(), rel=1e-12)  # walls fixed: total kept
    assert np.abs(m.face_normal[f, 2]).min() < 1 - 1e-4  # the plate really bent
