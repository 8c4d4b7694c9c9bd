"""Least-squares gradients and slope limiters (parametrised over the limiter registry)."""

import numpy as np
import pytest

from fsi_core.cfd import FlowSolver, FreeStreamSettings, NumericsSettings, SolverSettings, limiters
from fsi_core.mesh import box, rectangle

TOL = 1e-11  # round-off of 3x3 least-squares solves with O(1) data


@pytest.fixture(scope="module", params=["tet3d", "tri2d"])
def mesh(request):
    if request.param == "tet3d":
        return box(5, 4, 4, cell="tet", perturb=0.25, seed=2)
    return rectangle(8, 7, cell="tri", perturb=0.25, seed=2)


def _solver(mesh, limiter="none"):
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        numerics=NumericsSettings(limiter=limiter),
        boundaries={p.name: "farfield" for p in mesh.patches if not p.is_empty},
    )
    return FlowSolver(mesh, s)


def test_lsq_gradient_exact_for_linear_fields(mesh):
    sol = _solver(mesh)
    d = sol.disc
    g = np.array(
        [[0.1, -0.2, 0.3], [1.0, 0.5, -0.5], [-0.3, 0.2, 0.7], [0.0, 0.0, 0.0], [0.4, -0.1, 0.2]]
    )
    if mesh.ndim == 2:
        g[:, 2] = 0.0
    w = 1.0 + mesh.cell_centroid @ g.T
    wb = 1.0 + mesh.face_centre[mesh.n_interior :] @ g.T  # linear boundary values
    d.wb[:] = wb
    d.gradients(w)
    assert np.abs(d.grad - g[None]).max() < TOL


@pytest.mark.parametrize("name", limiters.names())
def test_limiter_bounds_and_monotonicity(mesh, name):
    """0 <= phi <= 1 always; Barth-Jespersen keeps every reconstructed face value inside
    the min/max of the cell and its neighbours (local maximum principle)."""
    sol = _solver(mesh, name)
    rng = np.random.default_rng(5)
    w = np.tile(sol.freestream.primitive(), (mesh.n_cells, 1))
    w *= 1.0 + 0.3 * rng.random((mesh.n_cells, 5))  # rough data: limiters must act
    d = sol.disc
    d.wb[:] = w[mesh.face_left[mesh.n_interior :]]
    d.gradients_limited(w)
    assert np.all(d.phi >= 0.0) and np.all(d.phi <= 1.0)
    if name == "none":
        assert np.all(d.phi == 1.0)
        return
    assert d.phi.min() < 0.5  # rough data is limited
    if name != "barth_jespersen":
        return
    m = mesh
    lo = w.copy()
    hi = w.copy()
    for f in range(m.n_interior):
        a, b = m.face_left[f], m.face_right[f]
        lo[a] = np.minimum(lo[a], w[b])
        hi[a] = np.maximum(hi[a], w[b])
        lo[b] = np.minimum(lo[b], w[a])
        hi[b] = np.maximum(hi[b], w[a])
    for f in range(m.n_faces):
        if d.face_use[f] == 0:
            continue
        for c in (m.face_left[f],) if f >= m.n_interior else (m.face_left[f], m.face_right[f]):
            rec = w[c] + d.phi[c] * (d.grad[c] @ (m.face_centre[f] - m.cell_centroid[c]))
            assert np.all(rec >= lo[c] - 1e-12) and np.all(rec <= hi[c] + 1e-12)


def test_fused_pass_equals_separate_passes(mesh):
    sol = _solver(mesh, "venkatakrishnan")
    d = sol.disc
    rng = np.random.default_rng(6)
    w = np.tile(sol.freestream.primitive(), (mesh.n_cells, 1)) * (
        1 + 0.1 * rng.random((mesh.n_cells, 5))
    )
    d.wb[:] = w[mesh.face_left[mesh.n_interior :]]
    d.gradients_limited(w)
    g1, p1 = d.grad.copy(), d.phi.copy()
    d.gradients(w)
    d.limit(w)
    assert np.array_equal(g1, d.grad) and np.array_equal(p1, d.phi)
