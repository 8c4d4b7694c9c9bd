"""The Newton-Krylov inner solver: same state as LU-SGS, temporal order, steady start,
restarts, thread counts, honest convergence reporting and the explicit scheme's CFL."""

import logging
import math

import numpy as np
import pytest

from fsi_core.cfd import (
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.cfd.errors import DivergenceError, InnerSolveStalled, NumericalFailure
from fsi_core.cfd.exact import isentropic_vortex
from fsi_core.cfd.settings import NewtonSettings
from fsi_core.mesh import channel, rectangle

FAR = {k: "farfield" for k in ("xmin", "xmax", "ymin", "ymax")}


def _vortex(time, *, n=12, limiter="none", threads=0):
    mesh = rectangle(n, n, lengths=(10.0, 10.0), origin=(-5.0, -5.0), cell="tri", perturb=0.2)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.3, nondimensional=True),
        numerics=NumericsSettings(limiter=limiter),
        time=time,
        boundaries=FAR,
        threads=threads,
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
    return sol


def _nk(**kw):
    newton = kw.pop("newton", {})
    kw.setdefault("dt", 0.5)
    return TimeSettings(
        mode="unsteady", inner_solver="newton_krylov", newton=NewtonSettings(**newton), **kw
    )


def test_newton_step_converges_to_the_lusgs_state():
    """Both inner solvers converged 8 orders solve the same BDF equations: the states agree
    to the iteration error (~1e-8 of the step's change), far below the change itself."""
    tight = dict(inner_orders=8.0, inner_iterations=400)
    lu = _vortex(
        TimeSettings(mode="unsteady", dt=0.5, pseudo_cfl=1e3, inner_solver="lusgs", **tight)
    )
    nk = _vortex(_nk(**tight, newton={"precision": "float64", "krylov_precision": "float64"}))
    u0 = lu.u.copy()
    for _ in range(2):
        r_lu, r_nk = lu.step(), nk.step()
        assert r_lu.converged and r_nk.converged
    change = np.abs(lu.u - u0).max()
    assert np.abs(nk.u - lu.u).max() < 1e-6 * change
    # Newton needs far fewer inner iterations than the pseudo-time iterations of LU-SGS
    assert r_nk.inner_iterations <= 6 < r_lu.inner_iterations


@pytest.mark.parametrize("operator", ["matrix_free", "first_order"])
def test_newton_reaches_the_inner_target_in_few_iterations(operator):
    sol = _vortex(_nk(inner_iterations=20, newton={"operator": operator}), n=16)
    res = [sol.step() for _ in range(3)]
    assert all(r.converged and r.residual_drop_orders >= 2.0 for r in res)
    # matrix-free Newton: quadratic convergence, 2-3 steps; defect correction: linear
    bound = 3 if operator == "matrix_free" else 8
    assert max(r.inner_iterations for r in res) <= bound, [r.inner_iterations for r in res]
    assert all(r.linear_iterations >= r.inner_iterations for r in res)
    assert sol._nk.builds < 3 * len(res)  # the preconditioner was reused


def test_bdf2_order_with_newton_krylov():
    """Observed temporal order of BDF2 with the Newton-Krylov inner solver (as the LU-SGS
    test in test_cfd_dualtime): the error against an RK3 reference at a 20x smaller
    step falls ~4x per halving of dt; first order (a loose inner solve, the control)
    does not."""
    t_end = 0.6

    def vortex(time):
        mesh = rectangle(16, 16, lengths=(10.0, 10.0), origin=(-5.0, -5.0), cell="tri", perturb=0.2)
        s = SolverSettings(
            freestream=FreeStreamSettings(mach=1.0 / math.sqrt(1.4), nondimensional=True),
            numerics=NumericsSettings(limiter="none"),
            time=time,
            boundaries=FAR,
        )
        sol = FlowSolver(mesh, s)
        x = mesh.cell_centroid
        sol.set_primitive(isentropic_vortex(x[:, 0], x[:, 1], 0.0))
        return sol

    ref = vortex(TimeSettings(mode="unsteady", scheme="rk3", dt=0.005, cfl=0.5))
    ref.advance_to(t_end)
    errs = []
    for dt in (0.1, 0.05, 0.025):
        sol = vortex(_nk(dt=dt, inner_orders=5.0, inner_iterations=30))
        res = [sol.step() for _ in range(round(t_end / dt))]
        assert all(r.converged for r in res)
        errs.append(np.linalg.norm(sol.u - ref.u))
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    # the LU-SGS run of the same test observes 1.71 and 1.89
    assert orders[1] > 1.8 and orders[0] > 1.55, (errs, orders)


def test_steady_newton_start_reaches_its_residual_level():
    """Pseudo-transient Newton-Krylov with the SER ramp converges the bump flow 8 orders in
    far fewer iterations than LU-SGS, to the same state."""

    def bump(time):
        mesh = rectangle(
            12,
            8,
            cell="tri",
            perturb=0.2,
            names={"xmin": "far", "xmax": "far", "ymax": "far", "ymin": "wall"},
        )
        x = mesh.nodes.copy()
        x[:, 1] += 0.03 * np.sin(np.pi * x[:, 0]) * (1.0 - x[:, 1])
        mesh.update_geometry(x)
        s = SolverSettings(
            freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
            time=time,
            boundaries={"far": "farfield", "wall": "slip_wall"},
        )
        return FlowSolver(mesh, s)

    nk = bump(TimeSettings(steady_solver="newton_krylov", tolerance_orders=8.0, max_iterations=200))
    r_nk = nk.solve_steady()
    lu = bump(
        TimeSettings(
            cfl_max=200.0, tolerance_orders=8.0, max_iterations=3000, steady_solver="lusgs"
        )
    )
    r_lu = lu.solve_steady()
    assert r_nk.converged and r_lu.converged
    assert r_nk.residual_drop_orders >= 8.0 and r_nk.residual <= r_nk.residuals[0] * 1e-8
    assert r_nk.iterations < 0.2 * r_lu.iterations, (r_nk.iterations, r_lu.iterations)
    scale = np.abs(lu.u).max()
    assert np.abs(nk.u - lu.u).max() < 1e-5 * scale


def _moving(sol, steps):
    mesh = sol.mesh
    for _ in range(steps):
        t = sol.time + sol.settings.time.dt
        x = mesh.nodes_ref.copy()
        x[:, 1] += 0.05 * np.sin(2.0 * t) * np.exp(-0.1 * x[:, 0] ** 2)
        sol.step(nodes_next=x)


def test_newton_restart_and_snapshot_are_bit_identical(tmp_path):
    """A checkpoint carries the reused preconditioner: the run that wrote it, the run
    restarted from it and the run that wrote none continue bit-identically; so does an
    in-memory snapshot, so a redone step equals the step never tried."""
    r = _vortex(_nk(inner_iterations=6))
    _moving(r, 6)
    b = _vortex(_nk(inner_iterations=6))
    _moving(b, 3)
    path = b.save_checkpoint(tmp_path / "ck.npz")
    _moving(b, 3)
    c = _vortex(_nk(inner_iterations=6))
    c.load_checkpoint(path)
    _moving(c, 3)
    for x in (b, c):
        assert (
            np.array_equal(x.u, r.u)
            and x.history["linear_iterations"] == r.history["linear_iterations"]
        )

    a = _vortex(_nk(inner_iterations=6))
    _moving(a, 4)
    d = _vortex(_nk(inner_iterations=6))
    _moving(d, 2)
    snap = d.snapshot()
    x = d.mesh.nodes_ref.copy()
    x[:, 1] += 0.2  # another trial motion (a shift)
    d.step(nodes_next=x)
    d.restore(snap)
    _moving(d, 2)
    assert np.array_equal(d.u, a.u)


def test_newton_results_do_not_depend_on_the_thread_count():
    import numba

    runs = []
    for t in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        sol = _vortex(_nk(inner_iterations=6), threads=t)
        _moving(sol, 3)
        runs.append(sol.u.copy())
    assert all(np.array_equal(r, runs[0]) for r in runs)


def test_stalled_inner_solve_is_a_numerical_failure():
    """No residual drop at the cap raises InnerSolveStalled (a NumericalFailure, not a
    divergence) with the step and the residual history."""
    sol = _vortex(
        TimeSettings(
            mode="unsteady",
            dt=0.5,
            pseudo_cfl=1e-6,
            pseudo_cfl_start=1e-6,
            inner_iterations=3,
            inner_solver="lusgs",
        )
    )
    with pytest.raises(InnerSolveStalled) as info:
        sol.step()
    err = info.value
    assert isinstance(err, NumericalFailure) and not isinstance(err, DivergenceError)
    assert err.step == 0 and len(err.residuals) == 4 and "stalled" in str(err)
    assert max(err.residuals) / min(err.residuals) < 1.26  # no drop: < 0.1 orders


def test_capped_steps_are_counted_and_warned(caplog):
    sol = _vortex(
        TimeSettings(
            mode="unsteady",
            dt=0.5,
            inner_iterations=1,
            inner_orders=3.0,
            min_inner_iterations=1,
            inner_solver="lusgs",
        )
    )
    with caplog.at_level(logging.WARNING, logger="fsi_core.cfd.solver"):
        res = sol.advance_to(8 * 0.5)
    assert all(r.capped for r in res)
    c = sol.convergence_summary()
    assert c["steps"] == 8 and c["capped_fraction"] == 1.0 and c["most_capped"]
    assert 0.0 < c["median_residual_drop"] < 3.0
    assert any("hit the inner-iteration cap" in r.message for r in caplog.records)
    # a converged run is not warned about
    ok = _vortex(_nk(inner_iterations=10))
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="fsi_core.cfd.solver"):
        ok.advance_to(2 * 0.5)
    assert ok.convergence_summary()["capped_fraction"] == 0.0
    assert not any("inner-iteration cap" in r.message for r in caplog.records)


def _shock_tube(time):
    mesh = channel(40)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        time=time,
        boundaries={"left": "slip_wall", "right": "slip_wall", "wall": "slip_wall"},
    )
    sol = FlowSolver(mesh, s)
    x = mesh.cell_centroid[:, 0]
    sol.set_primitive(np.where(x[:, None] < 0.5, [1.0, 0, 0, 0, 1.0], [0.125, 0, 0, 0, 0.1]))
    return sol


def test_explicit_scheme_gets_a_safe_default_cfl(caplog):
    """rk3's default CFL (0.8) runs Sod's shock tube stably; CFL 5 (the old default, shared
    with the steady start) blows it up, and asking for it is warned about."""
    ts = TimeSettings(mode="unsteady", scheme="rk3", dt=1.0)
    assert ts.cfl == 0.8 and TimeSettings().cfl == 5.0
    sol = _shock_tube(ts)
    for _ in range(40):
        sol.step()
    assert np.all(np.isfinite(sol.u)) and sol.primitive()[:, 4].min() > 0
    with caplog.at_level(logging.WARNING, logger="fsi_core.cfd.settings"):
        bad = _shock_tube(TimeSettings(mode="unsteady", scheme="rk3", dt=1.0, cfl=5.0))
    assert any("unstable above CFL" in r.message for r in caplog.records)
    with pytest.raises(DivergenceError):
        for _ in range(40):
            bad.step()


def test_slow_but_steady_inner_progress_is_not_a_stall():
    """The stall rule: capped below stall_orders *and* (almost) no progress over the second
    half. A steady LU-SGS creep of 0.077 orders in 10 iterations (measured on the coarse
    fairing at Mach 0.4 / 45 deg) is slow, not stalled; rising or flat residuals are."""
    from fsi_core.cfd.solver import _stalled

    steady = [1.118, 1.097, 1.079, 1.063, 1.046, 1.026, 1.004, 0.981, 0.959, 0.944, 0.937]
    assert not _stalled(steady, math.log10(steady[0] / steady[-1]), 0.1)
    rising = [19.4, 1.74, 1.93, 10.9, 3.75, 1.33, 0.82, 12.3, 37.5, 95.9, 183.0]
    assert _stalled(rising, math.log10(rising[0] / rising[-1]), 0.1)
    flat = [1.0, 1.0 - 1e-7, 1.0 - 2e-7, 1.0 - 3e-7]
    assert _stalled(flat, math.log10(flat[0] / flat[-1]), 0.1)
    assert not _stalled(flat, 2.5, 0.1)  # a drop above the threshold is never a stall


def test_newton_globalization_converges_where_full_newton_steps_diverge():
    """Sod's shock tube at dt = 0.2 and 0.3 (10 Newton iterations, CFL from 1e3): full Newton
    updates (globalization = "none") overshoot, the first step's residual rising 3.96 ->
    77.5 at dt = 0.3 (InnerSolveStalled) and reaching 0.17 orders at dt = 0.2; with the line
    search, rejection and CFL adaptation every step reaches its 2 orders and no inner
    residual ever rises."""
    for dt in (0.2, 0.3):
        sol = _shock_tube(_nk(dt=dt, inner_iterations=10))
        res = [sol.step() for _ in range(8)]
        assert all(r.converged for r in res), [r.residual_drop_orders for r in res]
        for r in res:
            assert all(b <= a for a, b in zip(r.residuals, r.residuals[1:])), (dt, r.residuals)
        assert sol.newton_stats["backtracked"] + sol.newton_stats["rejected"] > 0
        assert sol.primitive()[:, 4].min() > 0.0
    full = _shock_tube(_nk(dt=0.2, inner_iterations=10, newton={"globalization": "none"}))
    first = full.step()
    assert not first.converged and max(first.residuals[1:]) > first.residuals[0], first.residuals
    with pytest.raises(InnerSolveStalled):
        _shock_tube(_nk(dt=0.3, inner_iterations=10, newton={"globalization": "none"})).step()
