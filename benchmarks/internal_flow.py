"""Laminar internal flows through the inflow/outflow boundary kinds (issue 12).

1. **Poiseuille development** in a plane channel: height H = 1, length 10 H,
   uniform inflow (``velocity_inlet``, free-stream temperature), non-reflecting
   ``pressure_outlet``, no-slip adiabatic walls; Navier-Stokes at Mach 0.1 and
   Re = rho U H / mu = 100 (U the mean velocity). The entrance length is about
   4.5 H at this Re (Durst et al. 2005, L/H = 0.631/(1 + 0.044 Re) + 0.0442 Re).
   Measured at x = 8 H: the velocity profile against the cell averages of the
   parabola ``6 U (y/H)(1 - y/H)`` with the local mean velocity (L2 error over the
   section, relative to U), and the pressure gradient over 6-9 H against
   ``dp/dx = -12 mu U / H^2`` (relative error), on three grids with the observed
   order. At Mach 0.1 the flow is slightly compressible:
   the streamwise momentum flux grows as the density falls, which changes
   dp/dx by about ``1.2 gamma M^2`` (1.7 %; from the integral momentum balance
   ``d/dx (1/H) int (p + rho u^2) dy = -12 mu U / H^2`` of a parabolic profile);
   that part is not a discretisation error, so the momentum-balance gradient
   ``G = d/dx [(1/H) int (p + rho u^2) dy]`` is reported beside ``dp/dx``.
2. **Backward-facing step, Gartling (1990)** ("A test problem for outflow boundary
   conditions -- flow over a backward-facing step", Int. J. Numer. Meth. Fluids 11,
   953-967): expansion ratio 2, the domain starts at the step (x = 0), channel
   height H = 1 downstream, inlet y in [0, H/2] with ``u = 24 y (1/2 - y)`` (mean
   1), outlet at x = 30 H, Re = U H / nu = 800. Gartling's values: lower-wall
   reattachment 6.10 H; upper-wall separation bubble from 4.85 H to 10.48 H.
   Here at Mach 0.1 (O(M^2) ~ 1 % compressibility), uniform cells of H/2/ny_half
   in y, 2x that in x up to 15 H, then growing by 5 % per cell to the outlet.

Solver: Roe, MUSCL with the Venkatakrishnan limiter, to a residual drop of 8
orders. Channel: steady LU-SGS with Weiss-Smith preconditioning, CFL 5 -> 50 (at
cfl_max 200 its second-order iterations stall, with the old far-field boundaries
as well); Newton-Krylov converges the two coarser channel grids in ~40
iterations but stalled on 160 x 32 (3000 iterations). Step: steady
Newton-Krylov (``TimeSettings.steady_solver = "newton_krylov"``; LU-SGS needs
~13000 iterations on the coarsest step grid and gives the same lengths; on the
H/32 and H/48 step grids Newton-Krylov stalled at 3.6 and 3.8 orders within 800
iterations, measured; a step solve that Newton-Krylov does not converge in 300
iterations continues from its state with LU-SGS, and ``solvers`` records both).
Converged enough, checked on the step: the separation points are recorded each
time the residual has dropped another order from 4 orders on, and must move by
less than 0.1 % between the last two (the recorded history shows the approach).
Grids: channel h = H/8, H/16, H/32 (quick: H/4, H/8); step H/20 and H/32 in y
(quick: H/12). ``benchmark.ours`` is the finest step grid that converged;
levels that did not are kept in ``benchmark.levels`` with ``converged = false``.

Usage::

    python benchmarks/internal_flow.py           # 3 channel grids, 3 step grids
    python benchmarks/internal_flow.py --quick   # 2 coarse channel grids, 1 coarse step
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, git_commit, write_result  # noqa: E402

from fsi_core.analysis.convergence import richardson_extrapolate  # noqa: E402
from fsi_core.cfd import (  # noqa: E402
    FlowSolver,
    FreeStreamSettings,
    GasSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.cfd.boundary import VelocityInlet  # noqa: E402
from fsi_core.cfd.exact import poiseuille  # noqa: E402
from fsi_core.mesh.internal import backward_facing_step, channel_2d  # noqa: E402

NAME = "internal_flow"
MACH = 0.1
CHANNEL = {"length": 10.0, "height": 1.0, "reynolds": 100.0, "station": 8.0, "window": (6.0, 9.0)}
CHANNEL_GRIDS = {"full": [(40, 8), (80, 16), (160, 32)], "quick": [(20, 4), (40, 8)]}
# steady solvers: LU-SGS for the channel (Newton-Krylov converges 40 x 8 and 80 x 16 in ~40
# iterations but stalled on 160 x 32: 3000 iterations, no convergence), Newton-Krylov for
# the step (LU-SGS needs ~13000 iterations on its coarsest grid)
CHANNEL_SOLVER = "lusgs"
STEP_SOLVER = "newton_krylov"
STEP = {"reynolds": 800.0, "length": 30.0, "x_uniform": 15.0, "x_ratio": 1.05}
STEP_GRIDS = {"full": [10, 16], "quick": [6]}
GARTLING = {
    "name": "backward-facing step, Re 800, expansion ratio 2 (Gartling 1990)",
    "source": "Gartling (1990) Int. J. Numer. Meth. Fluids 11:953-967",
    "reference": {
        "lower_reattachment_x_over_H": 6.10,
        "upper_separation_x_over_H": 4.85,
        "upper_reattachment_x_over_H": 10.48,
    },
}


def _time_settings(solver, max_iterations, tolerance_orders):
    """Steady solver settings: ``"newton_krylov"`` (its own SER CFL ramp,
    TimeSettings.newton) or ``"lusgs"`` (CFL 5 -> 50 with Weiss-Smith low-Mach
    preconditioning: at cfl_max 200 its second-order iterations stall on these flows)."""
    if solver == "newton_krylov":
        return TimeSettings(
            max_iterations=max_iterations,
            tolerance_orders=tolerance_orders,
            steady_solver="newton_krylov",
        )
    return TimeSettings(
        cfl=5.0,
        cfl_max=50.0,
        max_iterations=max_iterations,
        tolerance_orders=tolerance_orders,
        preconditioning=True,
        steady_solver="lusgs",
    )


# ----------------------------------------------------------------------------- channel
def _sections(sol, mesh):
    """Per streamwise column of cells: x, y (sorted), rho, u, p."""
    w = sol.primitive()
    xc = mesh.cell_centroid
    xs = np.unique(np.round(xc[:, 0], 12))
    cols = []
    for x in xs:
        sel = np.flatnonzero(np.abs(xc[:, 0] - x) < 1e-9)
        o = sel[np.argsort(xc[sel, 1])]
        cols.append((x, xc[o, 1], w[o, 0], w[o, 1], w[o, 4]))
    return cols


def channel_metrics(sol, mesh, ny):
    H = CHANNEL["height"]
    mu = float(sol.disc.vp[1])
    dy = H / ny
    cols = _sections(sol, mesh)
    x_all = np.array([c[0] for c in cols])
    j = int(np.argmin(np.abs(x_all - CHANNEL["station"])))
    x, y, rho, u, p = cols[j]
    # mean velocity of the section: mass flux / (mean density * H)
    u_mean = float(np.sum(rho * u) / np.sum(rho))
    exact, _ = poiseuille(y, H, u_mean, mu, cell_average_dy=dy)
    l2 = math.sqrt(float(np.mean((u - exact) ** 2))) / u_mean
    lo, hi = CHANNEL["window"]
    win = [c for c in cols if lo <= c[0] <= hi]
    xw = np.array([c[0] for c in win])
    pbar = np.array([np.mean(c[4]) for c in win])
    mom = np.array([np.mean(c[4] + c[2] * c[3] ** 2) for c in win])
    dpdx = float(np.polyfit(xw, pbar, 1)[0])
    g_mom = float(np.polyfit(xw, mom, 1)[0])
    # the analytic gradient with the window's mean velocity
    u_win = float(np.mean([np.sum(c[2] * c[3]) / np.sum(c[2]) for c in win]))
    rho_win = float(np.mean([np.mean(c[2]) for c in win]))
    c_win = math.sqrt(sol.gas.gamma * float(np.mean(pbar)) / rho_win)
    _, dpdx_exact = poiseuille(0.0, H, u_win, mu)
    comp = 1.2 * sol.gas.gamma * (u_win / c_win) ** 2
    # outlet pressure (boundary faces) against the target
    d = sol.disc
    g = next(g for g in d.groups if g.name == "outlet")
    b = np.arange(g.start, g.stop) - mesh.n_interior
    p_out = float(np.mean(d.wb[b, 4]))
    p_t = float(sol.freestream.pressure)
    return {
        "station_x_over_H": float(x),
        "u_mean_station": u_mean,
        "profile_l2_error": l2,
        "umax_over_umean": float(u.max() / u_mean),
        "dpdx": dpdx,
        "dpdx_exact": dpdx_exact,
        "dpdx_rel_error": dpdx / dpdx_exact - 1.0,
        "momentum_gradient": g_mom,
        "momentum_gradient_rel_error": g_mom / dpdx_exact - 1.0,
        "compressibility_estimate_1p2_gamma_M2": comp,
        # dp/dx against the compressible estimate -12 mu U / (H^2 (1 - 1.2 gamma M^2))
        "dpdx_rel_error_vs_compressible_estimate": dpdx * (1.0 - comp) / dpdx_exact - 1.0,
        "outlet_pressure_offset_over_target": (p_out - p_t) / p_t,
        "outlet_pressure_offset_over_channel_drop": (p_out - p_t)
        / (-dpdx_exact * CHANNEL["length"]),
        "profile": {"y": y.tolist(), "u": u.tolist(), "u_exact": exact.tolist()},
    }


def run_channel(nx, ny):
    H, L = CHANNEL["height"], CHANNEL["length"]
    mesh = channel_2d(nx, ny, length=L, height=H)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=MACH, nondimensional=True),
        gas=GasSettings(viscosity="constant", reynolds=CHANNEL["reynolds"]),
        time=_time_settings(CHANNEL_SOLVER, 60000, 8.0),
        boundaries={"inlet": "velocity_inlet", "outlet": "pressure_outlet", "wall": "wall"},
    )
    sol = FlowSolver(mesh, s)
    t0 = time.perf_counter()
    res = sol.solve_steady(show_progress=False)
    wall = time.perf_counter() - t0
    out = channel_metrics(sol, mesh, ny)
    out.update(
        {
            "nx": nx,
            "ny": ny,
            "cells": mesh.n_cells,
            "h_over_H": H / ny,
            "iterations": res.iterations,
            "residual_drop_orders": res.residual_drop_orders,
            "converged": res.converged,
            "wall_s": wall,
        }
    )
    print(
        f"channel {nx}x{ny}: L2 {out['profile_l2_error']:.4g}, dp/dx err "
        f"{out['dpdx_rel_error']:+.4g}, momentum-gradient err "
        f"{out['momentum_gradient_rel_error']:+.4g}, {res.iterations} it, {wall:.0f} s",
        flush=True,
    )
    return out


def _richardson(levels, keys):
    if len(levels) < 2:
        return None
    c, f = levels[-2], levels[-1]
    ratio = c["h_over_H"] / f["h_over_H"]
    return {
        k: richardson_extrapolate(f[k], c[k], ratio, 2.0)
        if f[k] is not None and c[k] is not None
        else None
        for k in keys
    }


def _orders(levels, key):
    e = [abs(v[key]) for v in levels]
    return [math.log2(e[i] / e[i + 1]) if e[i + 1] > 0 else None for i in range(len(e) - 1)]


# ----------------------------------------------------------------------------- step
def gartling_inflow(x):
    """Gartling's inflow ``u = 24 y (1/2 - y)`` on the inlet y in [0, 1/2] (mean 1)."""
    y = x[:, 1]
    return np.stack([24.0 * y * (0.5 - y), np.zeros_like(y), np.zeros_like(y)], axis=1)


def _zero_crossings(x, u):
    """Sign changes of ``u`` along ``x``: (x at the zero, +1 for - -> +, -1 for + -> -)."""
    s = np.sign(u)
    idx = np.flatnonzero(s[:-1] * s[1:] < 0)
    return [
        (float(x[i] - u[i] * (x[i + 1] - x[i]) / (u[i + 1] - u[i])), int(np.sign(u[i + 1])))
        for i in idx
    ]


def step_lengths(sol, mesh, h):
    """Separation/reattachment points from the sign of u in the wall-adjacent cells
    (the zero of the wall shear to O(h^2)): the primary reattachment is the first
    change from backflow to forward flow on the floor (a corner eddy at the foot of the
    step, forward flow at the floor, comes before it); the upper bubble is the first
    forward -> back change on the top wall and the next back -> forward one."""
    w = sol.primitive()
    xc = mesh.cell_centroid
    down = xc[:, 0] > 0.0
    out = {}
    for name, yrow in (("lower", xc[down, 1].min()), ("upper", xc[down, 1].max())):
        sel = np.flatnonzero((np.abs(xc[:, 1] - yrow) < 1e-9) & down)
        o = sel[np.argsort(xc[sel, 0])]
        out[name] = _zero_crossings(xc[o, 0], w[o, 1])
    lower_re = next((x for x, d in out["lower"] if d > 0), None)
    up_sep = next((x for x, d in out["upper"] if d < 0), None)
    up_re = next((x for x, d in out["upper"] if d > 0 and up_sep is not None and x > up_sep), None)
    return {
        "lower_reattachment_x_over_H": lower_re,
        "upper_separation_x_over_H": up_sep,
        "upper_reattachment_x_over_H": up_re,
        "lower_zero_crossings": [x for x, _ in out["lower"]],
        "upper_zero_crossings": [x for x, _ in out["upper"]],
    }


def run_step(ny_half, max_iterations=300, tol=1e-3, fallback_iterations=40000):
    h = 0.5 / ny_half
    mesh = backward_facing_step(
        step_height=0.5,
        inlet_height=0.5,
        length=STEP["length"],
        ny_step=ny_half,
        ny_inlet=ny_half,
        dx=2.0 * h,
        x_uniform=STEP["x_uniform"],
        x_ratio=STEP["x_ratio"],
    )
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=MACH, nondimensional=True),
        gas=GasSettings(viscosity="constant", reynolds=STEP["reynolds"]),
        time=_time_settings(STEP_SOLVER, max_iterations, 8.0),
        boundaries={
            "inlet": VelocityInlet(profile=gartling_inflow),
            "outlet": "pressure_outlet",
            "wall": "wall",
        },
    )
    sol = FlowSolver(mesh, s)
    keys = (
        "lower_reattachment_x_over_H",
        "upper_separation_x_over_H",
        "upper_reattachment_x_over_H",
    )
    # convergence check: the separation points each time the residual has dropped
    # another order (from 4 orders on); converged enough when they move less than `tol`
    # (relative) between the last two orders
    history = []
    state = {"r0": None, "next": 4}

    def record(solver, iteration, norm):
        if state["r0"] is None:
            state["r0"] = norm
            return
        drop = math.log10(state["r0"] / norm) if norm > 0 else 16.0
        if drop >= state["next"]:
            cur = step_lengths(solver, mesh, h)
            history.append(
                {"iteration": iteration, "residual_drop_orders": drop, **{k: cur[k] for k in keys}}
            )
            print(f"step ny={ny_half}: {history[-1]}", flush=True)
            state["next"] = math.floor(drop) + 1

    t0 = time.perf_counter()
    res = sol.solve_steady(max_iterations=max_iterations, callback=record, show_progress=False)
    solvers = [{"solver": STEP_SOLVER, "iterations": res.iterations, "converged": res.converged}]
    if not res.converged and fallback_iterations:
        # Newton-Krylov stalled: continue from its state with LU-SGS (the slower solver that
        # converges these flows), to the same total drop of 8 orders below the first residual
        drop_nk = res.residual_drop_orders
        s_lu = s.replace(time=_time_settings("lusgs", fallback_iterations, 8.0 - drop_nk))
        sol_nk, sol = sol, FlowSolver(mesh, s_lu)
        sol.set_primitive(sol_nk.primitive())
        res = sol.solve_steady(callback=record, show_progress=False)
        solvers.append(
            {"solver": "lusgs", "iterations": res.iterations, "converged": res.converged}
        )
        res.residual_drop_orders += drop_nk  # total, from the Newton-Krylov start
    settled = len(history) >= 2 and all(
        history[-1][k] is not None
        and history[-2][k] is not None
        and abs(history[-1][k] - history[-2][k]) <= tol * abs(history[-1][k])
        for k in keys
    )
    wall = time.perf_counter() - t0
    out = step_lengths(sol, mesh, h)
    ref = GARTLING["reference"]
    out.update(
        {
            "ny_per_half_height": ny_half,
            "h_over_H": h,
            "dx_over_H_near_step": 2.0 * h,
            "cells": mesh.n_cells,
            "iterations": sum(x["iterations"] for x in solvers),
            "settled": settled,
            "converged": res.converged,
            "residual_drop_orders": res.residual_drop_orders,
            "solvers": solvers,
            "settle_tolerance_between_last_two_orders": tol,
            "wall_s": wall,
            "rel_error": {k: (out[k] / ref[k] - 1.0) if out[k] is not None else None for k in keys},
            "history": history,
        }
    )
    return out, sol, mesh


# ----------------------------------------------------------------------------- plot
def plot(channel_levels, step_levels, step_fields, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker  # noqa: F401

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for lv in channel_levels:
        pr = lv["profile"]
        ax[0].plot(
            np.array(pr["u"]) / lv["u_mean_station"],
            pr["y"],
            "o-",
            ms=3,
            label=f"{lv['nx']}x{lv['ny']}",
        )
    yy = np.linspace(0, 1, 101)
    ax[0].plot(6 * yy * (1 - yy), yy, "k--", label="Poiseuille")
    ax[0].set_xlabel("u / U")
    ax[0].set_ylabel("y / H")
    ax[0].set_title(f"channel, Re {CHANNEL['reynolds']:.0f}, x = {CHANNEL['station']:.0f} H")
    ax[0].legend(fontsize=8)
    h = [lv["h_over_H"] for lv in channel_levels]
    ax[1].loglog(
        h, [abs(lv["profile_l2_error"]) for lv in channel_levels], "o-", label="profile L2 / U"
    )
    ax[1].loglog(
        h, [abs(lv["dpdx_rel_error"]) for lv in channel_levels], "s-", label="|dp/dx rel. error|"
    )
    ax[1].loglog(
        h,
        [abs(lv["momentum_gradient_rel_error"]) for lv in channel_levels],
        "^-",
        label="|momentum-balance gradient rel. error|",
    )
    ax[1].loglog(
        h,
        [0.5 * x**2 / h[0] ** 2 * channel_levels[0]["profile_l2_error"] for x in h],
        "k:",
        label="h^2",
    )
    ax[1].set_xlabel("h / H")
    ax[1].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[1].set_title("grid refinement")
    ax[1].legend(fontsize=8)
    ref = GARTLING["reference"]
    for (ny_half, (sol, mesh)), lv in zip(step_fields.items(), step_levels, strict=True):
        w = sol.primitive()
        xc = mesh.cell_centroid
        hh = lv["h_over_H"]
        for yrow, ls in ((-0.5 + 0.5 * hh, "-"), (0.5 - 0.5 * hh, "--")):
            sel = np.flatnonzero(np.abs(xc[:, 1] - yrow) < 1e-9)
            o = sel[np.argsort(xc[sel, 0])]
            ax[2].plot(xc[o, 0], w[o, 1], ls, label=f"ny/2 = {ny_half}, y = {yrow:+.3f}")
    for v in ref.values():
        ax[2].axvline(v, color="k", lw=0.8, ls=":")
    ax[2].axhline(0, color="gray", lw=0.5)
    ax[2].set_xlim(0, 15)
    ax[2].set_xlabel("x / H")
    ax[2].set_ylabel("u of the wall-adjacent cells")
    ax[2].set_title("step Re 800 (dotted: Gartling 1990)")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse grids only (CI size)")
    args = ap.parse_args(argv)
    form = "quick" if args.quick else "full"
    commit = git_commit()  # before this run writes its (tracked) plot and JSON
    t0 = time.perf_counter()
    channel_levels = [run_channel(nx, ny) for nx, ny in CHANNEL_GRIDS[form]]
    step_levels, step_fields = [], {}
    for ny_half in STEP_GRIDS[form]:
        lv, sol, mesh = run_step(ny_half)
        step_levels.append(lv)
        step_fields[ny_half] = (sol, mesh)
    finest = channel_levels[-1]
    # the step's answer: the finest grid whose solve converged (8 orders) and settled
    done = [lv for lv in step_levels if lv["converged"] and lv["settled"]]
    best = done[-1] if done else step_levels[-1]
    keys = list(GARTLING["reference"])
    fig = figure_path(NAME)
    plot(channel_levels, step_levels, step_fields, fig)
    result = {
        "form": form,
        "poiseuille": {
            "profile_l2_error": finest["profile_l2_error"],
            "dpdx_rel_error": finest["dpdx_rel_error"],
            "momentum_gradient_rel_error": finest["momentum_gradient_rel_error"],
            "grid": f"{finest['nx']} x {finest['ny']} (finest)",
            "definition": (
                "profile_l2_error: RMS over the section at x = 8 H of u minus the cell "
                "averages of 6 U (y/H)(1 - y/H), over U (the section's mean velocity); "
                "dpdx_rel_error: slope of the section-mean pressure over 6-9 H against "
                "-12 mu U / H^2 (U over the window); momentum_gradient_rel_error: the same "
                "for d/dx of the section mean of p + rho u^2 (the compressible momentum "
                "balance of a parabolic profile)"
            ),
            "case": {**CHANNEL, "mach": MACH},
            "levels": channel_levels,
            "observed_order_profile": _orders(channel_levels, "profile_l2_error"),
            "observed_order_dpdx": _orders(channel_levels, "dpdx_rel_error"),
            "observed_order_momentum_gradient": _orders(
                channel_levels, "momentum_gradient_rel_error"
            ),
            "error_decreases_with_refinement": {
                k: all(
                    abs(channel_levels[i + 1][k]) < abs(channel_levels[i][k])
                    for i in range(len(channel_levels) - 1)
                )
                for k in ("profile_l2_error", "dpdx_rel_error", "momentum_gradient_rel_error")
            },
        },
        "benchmark": {
            "name": GARTLING["name"],
            "source": GARTLING["source"],
            "reference": GARTLING["reference"],
            "ours": {k: best[k] for k in keys},
            "ours_grid": f"{best['cells']} cells, H/{int(round(1 / best['h_over_H']))} in y",
            "rel_error": best["rel_error"],
            # two finest grids, error assumed O(h^2): x + (x - x_coarse) / ((h_c/h)^2 - 1)
            "richardson_h2_estimate": _richardson(done, keys),
            "ours_converged": bool(best["converged"] and best["settled"]),
            "levels_not_converged": [
                lv["ny_per_half_height"] for lv in step_levels if lv not in done
            ],
            "case": {**STEP, "mach": MACH, "inflow": "u = 24 y (1/2 - y), y in [0, 1/2]"},
            "levels": step_levels,
        },
        "solver": {
            "riemann": "roe",
            "limiter": "venkatakrishnan",
            "channel_time": _time_settings(CHANNEL_SOLVER, 60000, 8.0).to_dict(),
            "step_time": _time_settings(STEP_SOLVER, 3000, 8.0).to_dict(),
            "boundaries": "velocity_inlet / pressure_outlet (non-reflecting, sigma 0.25) / wall",
        },
        "plot": str(fig.relative_to(fig.parent.parent.parent)),
        "total_wall_s": time.perf_counter() - t0,
        "git_commit": commit,
    }
    path = write_result(NAME, result)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
