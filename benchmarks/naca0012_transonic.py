"""Steady transonic Euler flow past a NACA 0012: Mach 0.8, alpha 1.25 deg (issue 3).

Reference: AGARD AR-211 (1985) test case 1 -- Cl about 0.35-0.36, Cd about 0.023
(inviscid wave drag of the upper-surface shock; the values spread with the grid
and the trailing-edge closure among the AR-211 contributors).

Meshes: ``fsi_core.mesh.gmsh_cases.naca0012`` coarse / medium / fine (3.9k, 10.4k,
30.2k triangles, sharp trailing edge, far field at 50 chords). Solver: Roe flux,
weighted least-squares MUSCL with the Venkatakrishnan limiter (K = 5), implicit
LU-SGS with local time stepping, CFL 5 -> 100 over 100 iterations; the limiter is
frozen after half the iteration budget so that the residual can converge (the
forces have settled by then; both are recorded). Coefficients on chord x span,
moment about the quarter chord, ``cm`` = ``M_z / (q c^2 span)`` (counter-clockwise
positive, i.e. nose-down positive for this x-y orientation).

Usage::

    python benchmarks/naca0012_transonic.py           # coarse, medium, fine
    python benchmarks/naca0012_transonic.py --quick   # coarse and medium only
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, write_result  # noqa: E402

from fsi_core.cfd import (  # noqa: E402
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    ReferenceSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.mesh.gmsh_cases import naca0012  # noqa: E402

NAME = "naca0012_transonic"
MACH, ALPHA = 0.8, 1.25
AGARD = {"cl": (0.35, 0.36), "cd": 0.023, "source": "AGARD AR-211 (1985), test case 1"}
ITERATIONS = {"coarse": 3000, "medium": 4000, "fine": 6000}


def solve(level: str, iterations: int, riemann: str):
    t0 = time.perf_counter()
    mesh = naca0012(level)
    span = float(np.ptp(mesh.nodes[:, 2]))
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=MACH, alpha_deg=ALPHA, nondimensional=True),
        numerics=NumericsSettings(
            riemann=riemann, limiter="venkatakrishnan", venkat_k=5.0, freeze_limiter=iterations // 2
        ),
        time=TimeSettings(
            cfl=5.0,
            cfl_max=100.0,
            cfl_ramp_iterations=100,
            max_iterations=iterations,
            tolerance_orders=8.0,
        ),
        boundaries={"airfoil": "slip_wall", "farfield": "farfield"},
        reference=ReferenceSettings(area=1.0 * span, length=1.0, point=(0.25, 0.0, 0.0)),
    )
    sol = FlowSolver(mesh, s)
    track = {"iteration": [], "cl": [], "cd": []}

    def cb(solver, it, norm):
        if it % 50 == 0:
            c = solver.coefficients(["airfoil"])  # flux arrays of this residual evaluation
            track["iteration"].append(it)
            track["cl"].append(c["cl"])
            track["cd"].append(c["cd"])

    res = sol.solve_steady(callback=cb)
    c = sol.coefficients(["airfoil"])
    xc, cp = sol.surface_cp(["airfoil"])
    freeze = iterations // 2
    r = np.asarray(res.residuals)
    out = {
        "level": level,
        "cells": mesh.n_cells,
        "cl": c["cl"],
        "cd": c["cd"],
        "cm": c["cm"],
        "iterations": res.iterations,
        "residual_drop_orders": res.residual_drop_orders,
        "residual_drop_before_freeze": float(np.log10(r[0] / r[:freeze].min())),
        "cl_at_freeze": float(np.interp(freeze, track["iteration"], track["cl"])),
        "cd_at_freeze": float(np.interp(freeze, track["iteration"], track["cd"])),
        "wall_s": time.perf_counter() - t0,
        "threads": sol.threads,
        "riemann": riemann,
    }
    print(
        f"[{level}] {mesh.n_cells} cells: cl {c['cl']:.4f} cd {c['cd']:.5f} cm {c['cm']:.4f}, "
        f"{res.iterations} it, {res.residual_drop_orders:.1f} orders, {out['wall_s']:.0f} s",
        flush=True,
    )
    return out, res.residuals, track, (xc, cp, mesh)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--riemann", default="roe")
    args = ap.parse_args(argv)
    levels = ["coarse", "medium"] if args.quick else ["coarse", "medium", "fine"]
    runs, hists, tracks, cps = {}, {}, {}, {}
    for lv in levels:
        n = ITERATIONS[lv]
        runs[lv], hists[lv], tracks[lv], cps[lv] = solve(lv, n, args.riemann)
    finest = runs[levels[-1]]
    payload = {
        "cl": finest["cl"],
        "cd": finest["cd"],
        "cm": finest["cm"],
        "mesh": levels[-1],
        "mach": MACH,
        "alpha_deg": ALPHA,
        "reference": AGARD,
        "runs": runs,
        "quick": args.quick,
        "note": "Euler; the machine was shared with other jobs (wall times are upper bounds)",
    }
    path = write_result(NAME, payload)
    plot(runs, hists, tracks, cps)
    print("wrote", path)


def plot(runs, hists, tracks, cps):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for lv, (xc, cp, _mesh) in cps.items():
        o = np.argsort(xc[:, 0])
        up = xc[o, 1] >= 0
        ax[0].plot(xc[o, 0][up], -cp[o][up], "-", lw=1, label=f"{lv} upper")
        ax[0].plot(xc[o, 0][~up], -cp[o][~up], "--", lw=1, label=f"{lv} lower")
    ax[0].set(xlabel="x/c", ylabel="-Cp", title=f"NACA 0012, M {MACH}, alpha {ALPHA} deg")
    ax[0].legend(fontsize=7)
    for lv, h in hists.items():
        ax[1].semilogy(h, lw=0.8, label=lv)
    ax[1].set(
        xlabel="iteration",
        ylabel="scaled RMS residual",
        title="convergence (limiter frozen at half budget)",
    )
    ax[1].legend(fontsize=8)
    n = [runs[k]["cells"] for k in runs]
    ax[2].plot(n, [runs[k]["cl"] for k in runs], "o-", label="Cl")
    ax[2].plot(n, [10 * runs[k]["cd"] for k in runs], "s-", label="10 Cd")
    ax[2].axhspan(*AGARD["cl"], color="C0", alpha=0.2, label="AGARD Cl")
    ax[2].axhline(10 * AGARD["cd"], color="C1", ls=":", label="AGARD 10 Cd")
    ax[2].set_xscale("log")
    ax[2].set(xlabel="cells", title="grid convergence")
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(figure_path(NAME), dpi=120)


if __name__ == "__main__":
    main()
