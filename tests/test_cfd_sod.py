"""Sod shock tube against the exact Riemann solution (Toro 2009, Sec. 4.3.3).

Left (rho, u, p) = (1, 0, 1), right (0.125, 0, 0.1), gamma 1.4, diaphragm at
x = 0.5, t = 0.2, on the quasi-1-D channel mesh (slip walls top/bottom).
"""

import numpy as np
import pytest

from fsi_core.cfd import (
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.cfd.exact import riemann_sample, riemann_star
from fsi_core.mesh import channel

LEFT, RIGHT = (1.0, 0.0, 1.0), (0.125, 0.0, 0.1)


def test_exact_riemann_solver_star_state():
    """Toro (2009) Table 4.2, test 1: p* = 0.30313, u* = 0.92745 (5 digits as tabulated)."""
    p, u = riemann_star(LEFT, RIGHT, 1.4)
    assert p == pytest.approx(0.30313, abs=5e-6)
    assert u == pytest.approx(0.92745, abs=5e-6)


def test_exact_solution_shock_position_and_plateaus():
    x = np.linspace(0.0, 1.0, 20001)
    rho, u, p = riemann_sample(LEFT, RIGHT, (x - 0.5) / 0.2, 1.4)
    shock = x[np.flatnonzero(rho > 0.125 + 1e-9)[-1]]
    assert shock == pytest.approx(0.8504, abs=1e-4)  # grid spacing 5e-5
    # conservation across the shock (Rankine-Hugoniot, mass): rho2 (S - u*) = rho_R S
    s = (shock - 0.5) / 0.2
    rho2 = rho[np.searchsorted(x, shock) - 10]
    assert rho2 * (s - u[np.searchsorted(x, shock) - 10]) == pytest.approx(0.125 * s, rel=1e-3)


def _sod(n, riemann, scheme="rk3"):
    mesh = channel(n)
    time = (
        TimeSettings(mode="unsteady", scheme="rk3", dt=0.01, cfl=0.8)
        if scheme == "rk3"
        else TimeSettings(
            mode="unsteady",
            scheme="dual_time",
            dt=0.25 / n,
            inner_iterations=30,
            inner_orders=3.0,
            pseudo_cfl=50.0,
        )
    )
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        numerics=NumericsSettings(riemann=riemann, limiter="venkatakrishnan"),
        time=time,
        boundaries={"left": "slip_wall", "right": "slip_wall", "wall": "slip_wall"},
    )
    sol = FlowSolver(mesh, s)
    x = mesh.cell_centroid[:, 0]
    sol.set_primitive(np.where(x[:, None] < 0.5, [1.0, 0, 0, 0, 1.0], [0.125, 0, 0, 0, 0.1]))
    sol.advance_to(0.2)
    rho_exact, _, _ = riemann_sample(LEFT, RIGHT, (x - 0.5) / 0.2, 1.4)
    w = sol.primitive()
    return np.mean(np.abs(w[:, 0] - rho_exact)), w, x


@pytest.mark.parametrize("riemann", ["roe", "hllc"])
def test_sod_l1_error_decreases_with_refinement(riemann):
    errs = [_sod(n, riemann)[0] for n in (50, 100, 200)]
    # Discontinuous solution: L1 error converges at about first order or less
    # (contact ~ h^(1/2)..h^(2/3), shock ~ h); require a real decrease each time
    # (factor < 0.85) and an observed rate of at least 0.5.
    assert errs[1] < 0.85 * errs[0] and errs[2] < 0.85 * errs[1], errs
    rate = np.log2(errs[0] / errs[2]) / 2
    assert rate > 0.5, (errs, rate)
    assert errs[2] < 0.01  # 200 cells: ~0.005 for a second-order limited scheme


def test_sod_dual_time_matches_exact_plateau():
    """Dual time stepping (BDF2 + LU-SGS) resolves the same wave pattern."""
    err, w, x = _sod(100, "roe", scheme="dual_time")
    assert err < 0.02
    plateau = (x > 0.72) & (x < 0.80)  # between contact (0.685) and shock (0.850)
    assert np.mean(w[plateau, 4]) == pytest.approx(0.30313, rel=0.02)
    assert np.mean(w[plateau, 1]) == pytest.approx(0.92745, rel=0.02)
