"""Subsonic inviscid flow past a circular cylinder: the entropy error of the
steady solution must fall with grid refinement (the exact flow is isentropic),
and the drag (D'Alembert: zero) must vanish with it.
"""

import math

import numpy as np

from fsi_core.cfd import (
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.mesh import extrude_2d


def o_grid(n_theta, n_r, r0=0.5, r1=10.0):
    """Structured O-grid around a cylinder of radius r0 (geometric radial spacing)."""
    q = (r1 / r0) ** (1.0 / n_r)
    r = r0 * q ** np.arange(n_r + 1)
    th = np.linspace(0.0, 2.0 * math.pi, n_theta, endpoint=False)
    R, T = np.meshgrid(r, th, indexing="ij")
    pts = np.stack([R * np.cos(T), R * np.sin(T)], -1).reshape(-1, 2)

    def nid(i, j):
        return i * n_theta + j % n_theta

    i, j = (a.ravel() for a in np.meshgrid(np.arange(n_r), np.arange(n_theta), indexing="ij"))
    quads = np.stack([nid(i, j), nid(i + 1, j), nid(i + 1, j + 1), nid(i, j + 1)], 1)
    jj = np.arange(n_theta)
    lines = {
        "cylinder": np.stack([nid(0, jj + 1), nid(0, jj)], 1),
        "farfield": np.stack([nid(n_r, jj), nid(n_r, jj + 1)], 1),
    }
    return extrude_2d(pts, quads=quads, boundary_lines=lines, dz=0.1)


def solve(n_theta, n_r):
    mesh = o_grid(n_theta, n_r)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.3, nondimensional=True),
        numerics=NumericsSettings(riemann="roe", limiter="none"),
        time=TimeSettings(
            cfl=5.0, cfl_max=1e3, cfl_ramp_iterations=30, max_iterations=600, tolerance_orders=4.0
        ),
        boundaries={"cylinder": "slip_wall", "farfield": "farfield"},
    )
    s = s.replace(reference=s.reference.replace(area=1.0 * 0.1, length=1.0))
    sol = FlowSolver(mesh, s)
    res = sol.solve_steady()
    assert res.converged, res.residual_drop_orders
    ent = sol.fields()["entropy"]
    vol = mesh.cell_volume
    return math.sqrt(np.sum(ent**2 * vol) / vol.sum()), sol.coefficients()


def test_entropy_error_decreases_with_refinement():
    (e1, c1), (e2, c2) = solve(32, 16), solve(64, 32)
    # second-order scheme on smooth flow: expect a ratio ~4; require > 2.5 (an O(h)
    # scheme gives 2) and the spurious (numerical) drag to shrink at least as fast
    # as first order (factor 2; observed ~5).
    assert e1 / e2 > 2.5, (e1, e2)
    assert abs(c2["cd"]) < 0.5 * abs(c1["cd"]), (c1["cd"], c2["cd"])
    # (the lift is not checked: the inviscid cylinder admits circulation, a slowly
    # decaying mode of the steady iteration; it tends to 0 only at tight tolerances)
