"""Dual time stepping: observed temporal order of BDF2, inner convergence, and the
steady -> unsteady hand-over of the coupled-run procedure."""

import math

import numpy as np

from fsi_core.cfd import (
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.cfd.exact import isentropic_vortex
from fsi_core.mesh import rectangle


def _vortex_solver(time):
    mesh = rectangle(16, 16, lengths=(10.0, 10.0), origin=(-5.0, -5.0), cell="tri", perturb=0.2)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=1.0 / math.sqrt(1.4), nondimensional=True),
        numerics=NumericsSettings(limiter="none"),
        time=time,
        boundaries={k: "farfield" for k in ("xmin", "xmax", "ymin", "ymax")},
    )
    sol = FlowSolver(mesh, s)
    x = mesh.cell_centroid
    sol.set_primitive(isentropic_vortex(x[:, 0], x[:, 1], 0.0))
    return sol


def test_bdf2_observed_temporal_order():
    """Temporal error of the same semi-discrete system (same mesh) against an RK3
    solution at a 20x smaller step (its error, O(dt^3), is negligible): halving dt
    must divide it by ~4. The first step is BDF1, whose O(dt^2) local error keeps the
    global order 2. The inner residual is converged 5 orders so iteration errors
    (~1e-5 relative) stay far below the temporal ones (~1e-2)."""
    t_end = 0.6
    ref = _vortex_solver(TimeSettings(mode="unsteady", scheme="rk3", dt=0.005, cfl=0.5))
    ref.advance_to(t_end)
    errs = []
    for dt in (0.1, 0.05, 0.025):
        sol = _vortex_solver(
            TimeSettings(
                mode="unsteady",
                dt=dt,
                inner_iterations=100,
                inner_orders=5.0,
                min_inner_iterations=3,
                pseudo_cfl=1e3,
            )
        )
        res = [sol.step() for _ in range(round(t_end / dt))]
        assert all(r.converged for r in res)
        errs.append(np.linalg.norm(sol.u - ref.u))
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    # observed 1.71 and 1.89 (pre-asymptotic at dt = 0.1, where the vortex crosses a cell
    # in ~5 steps); a first-order scheme gives ~1
    assert orders[1] > 1.8 and orders[0] > 1.55, (errs, orders)


def test_inner_iterations_reach_two_orders_quickly():
    """At acoustic CFL ~15 the implicit inner solver drops the residual 2 orders in a
    modest number of iterations (observed 5-8; bound 15)."""
    mesh = rectangle(24, 24, lengths=(10.0, 10.0), origin=(-5.0, -5.0), cell="tri", perturb=0.2)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.3, nondimensional=True),
        time=TimeSettings(mode="unsteady", dt=1.0, inner_iterations=40, inner_orders=2.0),
        boundaries={k: "farfield" for k in ("xmin", "xmax", "ymin", "ymax")},
    )
    sol = FlowSolver(mesh, s)
    fs = sol.freestream
    x = mesh.cell_centroid
    sol.set_primitive(
        isentropic_vortex(
            x[:, 0],
            x[:, 1],
            strength=2.0,
            velocity=fs.velocity[:2],
            rho_inf=fs.density,
            p_inf=fs.pressure,
        )
    )
    dt = 15.0 * sol.stable_time_step()
    res = [sol.step(dt) for _ in range(4)]
    assert all(r.converged and r.residual_drop_orders >= 2.0 for r in res)
    assert max(r.inner_iterations for r in res) <= 15, [r.inner_iterations for r in res]


def test_steady_state_hands_over_to_unsteady_steps():
    """A converged steady flow is a fixed point of the unsteady scheme: after
    solve_steady, BDF steps leave it (nearly) unchanged -- the time levels were reset."""
    mesh = rectangle(
        12,
        8,
        cell="tri",
        perturb=0.2,
        names={"xmin": "far", "xmax": "far", "ymax": "far", "ymin": "wall"},
    )
    x = mesh.nodes.copy()
    x[:, 1] += 0.03 * np.sin(np.pi * x[:, 0]) * (1.0 - x[:, 1])  # a bump on the wall
    mesh.update_geometry(x)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        time=TimeSettings(
            cfl=5.0, cfl_max=200.0, tolerance_orders=9.0, max_iterations=3000, dt=0.05
        ),
        boundaries={"far": "farfield", "wall": "slip_wall"},
    )
    sol = FlowSolver(mesh, s)
    assert sol.solve_steady().converged
    u_steady = sol.u.copy()
    for _ in range(3):
        sol.step()
    change = np.abs(sol.u - u_steady).max() / np.abs(u_steady).max()
    assert change < 1e-6, change  # the steady residual was 9 orders down


def _limited_shock_tube(limiter_updates):
    from fsi_core.mesh import channel

    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        numerics=NumericsSettings(limiter="venkatakrishnan", venkat_k=0.05),
        time=TimeSettings(
            mode="unsteady",
            dt=0.01,
            inner_solver="lusgs",
            inner_iterations=6,
            sgs_limiter_updates=limiter_updates,
        ),
        boundaries={"left": "slip_wall", "right": "slip_wall", "wall": "slip_wall"},
    )
    mesh = channel(40)
    sol = FlowSolver(mesh, s)
    x = mesh.cell_centroid[:, 0]
    sol.set_primitive(np.where(x[:, None] < 0.5, [1.0, 0, 0, 0, 1.0], [0.125, 0, 0, 0, 0.1]))
    return sol


def test_lusgs_limiter_is_frozen_within_a_step():
    """``sgs_limiter_updates = 1``: the LU-SGS inner iterations of a step use the limiter of
    the step's start state (re-evaluated at every iteration it stalled coarse fairing steps),
    the loads afterwards are those of that limiter, and the next step re-evaluates it;
    ``0`` re-evaluates it at every inner iteration."""
    lagged, free = _limited_shock_tube(1), _limited_shock_tube(0)
    lagged.step()
    free.step()
    lagged.disc.residual(lagged.u)
    phi_start = lagged.disc.phi.copy()  # the limiter of the start state of step 2
    assert phi_start.min() < 0.5  # the limiter is active at the discontinuities
    lagged.step()
    free.step()
    assert not np.array_equal(lagged.u, free.u)
    assert np.array_equal(lagged.disc.phi, phi_start) and lagged._phi_lagged
    assert not free._phi_lagged
    # the loads of the lagged step are evaluated with the step's limiter, not with the
    # limiter of the end state (which differs: it would have moved during the step)
    p_lagged = lagged.wall_loads().pressure.copy()
    assert np.array_equal(lagged.disc.phi, phi_start)
    lagged._phi_lagged = False
    lagged._flux_valid = False
    p_own = lagged.wall_loads().pressure
    assert not np.array_equal(lagged.disc.phi, phi_start)
    assert np.abs(p_own - p_lagged).max() > 0.0
    # re-evaluated at every iteration, the limiter of the last residual is the end state's
    phi_free = free.disc.phi.copy()
    free.disc.residual(free.u)
    assert np.array_equal(free.disc.phi, phi_free)


def _converged_vortex(guess):
    return _vortex_solver(
        TimeSettings(
            mode="unsteady",
            dt=0.05,
            inner_iterations=100,
            inner_orders=5.0,
            min_inner_iterations=3,
            pseudo_cfl=1e3,
            initial_guess=guess,
        )
    )


def test_extrapolated_initial_guess_starts_closer_and_ends_at_the_same_state():
    """On a smooth flow with converged steps, ``initial_guess = "extrapolate"`` starts the
    inner iterations of every BDF2 step from a first-order predictor: its first inner
    residual is smaller than from the previous state, and the converged states agree to the
    inner tolerance. The BDF1 first step starts from U_n either way."""
    prev, extr = _converged_vortex("previous"), _converged_vortex("extrapolate")
    rp = [prev.step() for _ in range(8)]
    re = [extr.step() for _ in range(8)]
    assert all(r.converged for r in rp + re)
    assert re[0].residuals[0] == rp[0].residuals[0]
    for a, b in zip(rp[2:], re[2:], strict=True):
        assert b.residuals[0] < 0.5 * a.residuals[0], (a.residuals[0], b.residuals[0])
    diff = np.linalg.norm(extr.u - prev.u) / np.linalg.norm(prev.u - prev.u.mean(axis=0))
    assert diff < 1e-3, diff


def test_extrapolation_keeps_the_previous_state_where_it_would_halve_density_or_pressure():
    sol = _converged_vortex("extrapolate")
    sol.step()
    sol.step()
    un = sol.u_n.copy()
    sol.u_nm1[0, 0] = 3.0 * un[0, 0]  # extrapolated density would be negative in cell 0
    sol.u_nm1[1, 4] = 2.0 * un[1, 4]  # and the energy (so the pressure) far lower in cell 1
    sol.u[:] = un
    sol._extrapolate_guess(sol.dt_prev)
    assert np.array_equal(sol.u[:2], un[:2])
    w = np.arange(2, un.shape[0])
    assert np.allclose(sol.u[w], 2.0 * un[w] - sol.u_nm1[w])
