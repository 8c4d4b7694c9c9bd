"""Free-stream preservation on irregular meshes, static and moving (discrete GCL with BDF2).

A uniform flow is an exact solution of the discrete equations only if every
flux is consistent and every cell's faces close (sum S_f = 0) -- and, on a
moving mesh, only if the grid fluxes satisfy the discrete geometric
conservation law for the time scheme used. Any of these defects shows up as an
O(1e-3..1) change of the state, far above round-off.
"""

import numpy as np
import pytest

from fsi_core.cfd import (
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    SolverSettings,
    TimeSettings,
    limiters,
    riemann_solvers,
)
from fsi_core.mesh import box, rectangle

# Round-off level for O(1) states after a few residual evaluations/steps on
# meshes of a few hundred cells: ~1e-15 per operation, accumulated; 1e-12 is
# three orders above what we observe and many orders below any real defect.
MACHINE_ZERO = 1e-12


def _settings(mesh, **time):
    fs = FreeStreamSettings(
        mach=0.6, alpha_deg=20.0, beta_deg=10.0 if mesh.ndim == 3 else 0.0, nondimensional=True
    )
    return dict(
        freestream=fs,
        boundaries={p.name: "farfield" for p in mesh.patches if not p.is_empty},
        **time,
    )


@pytest.fixture(scope="module")
def tet_box():
    return box(4, 4, 4, cell="tet", perturb=0.25, seed=3)


@pytest.fixture(scope="module")
def tri_rect():
    return rectangle(7, 6, cell="tri", perturb=0.25, seed=4)


@pytest.mark.parametrize("riemann", riemann_solvers.names())
@pytest.mark.parametrize("limiter", limiters.names())
def test_residual_is_machine_zero_on_irregular_mesh(tet_box, riemann, limiter):
    s = SolverSettings(
        numerics=NumericsSettings(riemann=riemann, limiter=limiter, order=2), **_settings(tet_box)
    )
    sol = FlowSolver(tet_box, s)
    res = sol.disc.residual(sol.u)
    scale = np.abs(sol.disc.flux).max()
    assert scale > 0.1  # the face fluxes themselves are O(1)
    assert np.abs(res).max() < MACHINE_ZERO * scale


def test_residual_is_machine_zero_2d(tri_rect):
    sol = FlowSolver(tri_rect, SolverSettings(**_settings(tri_rect)))
    res = sol.disc.residual(sol.u)
    assert np.abs(res).max() < MACHINE_ZERO * np.abs(sol.disc.flux).max()
    assert np.all(sol.u[:, 3] == 0.0)  # no z-momentum in 2-D


def _deform(mesh, x0, t):
    """Smooth, time-varying interior deformation (in-plane for 2-D meshes)."""
    inner = np.ones(mesh.n_nodes, bool)
    inner[mesh.boundary_nodes()] = False
    if mesh.ndim == 2:
        d = 0.04 * np.sin(5 * x0[:, [1, 0, 0]] + 3 * t) * np.sin(2 + 5 * t)
        d[:, 2] = 0.0
    else:
        d = 0.04 * np.sin(5 * x0[:, [1, 2, 0]] + 3 * t) * np.sin(2 + 5 * t)
    x = x0.copy()
    x[inner] += d[inner]
    return x


@pytest.mark.parametrize("mesh_name", ["tet_box", "tri_rect"])
def test_uniform_flow_stays_uniform_on_moving_mesh(mesh_name, request):
    """Dual time stepping, BDF1 start then BDF2 (one variable-step BDF2 step too)."""
    mesh = request.getfixturevalue(mesh_name)
    x0 = mesh.nodes_ref.copy()
    s = SolverSettings(
        **_settings(
            mesh,
            time=TimeSettings(mode="unsteady", dt=0.05, inner_iterations=3, min_inner_iterations=3),
        )
    )
    sol = FlowSolver(mesh, s)
    u0 = sol.u.copy()
    t = 0.0
    moved = 0.0
    try:
        for n, dt in enumerate([0.05, 0.05, 0.03, 0.05, 0.05]):
            t += dt
            x = _deform(mesh, x0, t)
            moved = max(moved, np.abs(x - x0).max())
            sol.step(dt, nodes_next=x)
            assert np.abs(sol.u - u0).max() < MACHINE_ZERO, f"step {n}"
        # the mesh stops: BDF2 still carries the previous step's swept volume
        sol.step(0.05)
        assert np.abs(sol.u - u0).max() < MACHINE_ZERO
        assert np.abs(sol.disc.vgn).max() > 1e-3  # the grid fluxes were really non-zero
        assert moved > 0.01
    finally:
        mesh.update_geometry(x0)


def test_gcl_violation_is_detected(tet_box):
    """Control: grid speeds from the BDF1 formula in a BDF2 step break uniformity,
    so the test above can fail."""
    x0 = tet_box.nodes_ref.copy()
    s = SolverSettings(
        **_settings(tet_box, time=TimeSettings(mode="unsteady", dt=0.05, inner_iterations=3))
    )
    sol = FlowSolver(tet_box, s)
    u0 = sol.u.copy()
    try:
        sol.step(0.05, nodes_next=_deform(tet_box, x0, 0.05))
        sol.swept_n[:] = 0.0  # forget the previous swept volumes (wrong for BDF2)
        sol.step(0.05, nodes_next=_deform(tet_box, x0, 0.10))
        assert np.abs(sol.u - u0).max() > 1e-6
    finally:
        tet_box.update_geometry(x0)


def test_2d_mesh_must_move_in_plane(tri_rect):
    from fsi_core.config import ConfigError

    s = SolverSettings(**_settings(tri_rect, time=TimeSettings(mode="unsteady", dt=0.05)))
    sol = FlowSolver(tri_rect, s)
    x = tri_rect.nodes.copy()
    x[0, 2] += 0.01
    with pytest.raises(ConfigError, match="x-y plane"):
        sol.step(0.05, nodes_next=x)


@pytest.mark.parametrize("mesh_name", ["tet_box", "tri_rect"])
def test_noslip_walls_moving_with_the_flow_keep_it_uniform(mesh_name, request):
    """Viscous flow, the whole mesh (no-slip wall included) translating with the free-stream
    velocity: the wall velocity (BDF derivative of the face centres, normal part from the
    swept volumes) equals the fluid velocity, so there is no shear and the flow stays uniform."""
    from fsi_core.cfd import GasSettings

    mesh = request.getfixturevalue(mesh_name)
    x0 = mesh.nodes_ref.copy()
    wall = mesh.patches[0].name
    s = SolverSettings(
        gas=GasSettings(viscosity="constant", mu=0.05),
        **_settings(mesh, time=TimeSettings(mode="unsteady", dt=0.05, inner_iterations=3)),
    )
    s = s.replace(boundaries={**s.boundaries, wall: "wall"})
    sol = FlowSolver(mesh, s)
    v = sol.freestream.velocity.copy()
    if mesh.ndim == 2:
        v[2] = 0.0
    u0 = sol.u.copy()
    try:
        for n in range(4):
            sol.step(0.05, nodes_next=x0 + (n + 1) * 0.05 * v)
            assert np.abs(sol.u - u0).max() < MACHINE_ZERO
        g = next(g for g in sol.disc.groups if g.name == wall)
        vw = sol.disc.vwall[g.start - mesh.n_interior : g.stop - mesh.n_interior]
        assert np.abs(vw - v).max() < 1e-12
        # control: a wall at rest under the same moving flow feels shear
        sol.disc.vwall[:] = 0.0
        sol.disc.residual(sol.u)
        assert np.abs(sol.wall_loads([wall]).shear).max() > 1e-3
    finally:
        mesh.update_geometry(x0)
