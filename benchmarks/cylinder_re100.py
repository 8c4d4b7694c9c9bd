"""2-D laminar flow past a circular cylinder at Re = 100 (low Mach): Strouhal number,
mean drag, lift amplitude, against the literature and OpenFOAM (issue 3).

References: St 0.164-0.165, mean Cd 1.33-1.35, Cl amplitude ~0.33 (Williamson
1996; Park, Kwon & Choi 1998; Liu, Zheng & Sung 1998, incompressible); the
peer's OpenFOAM rhoPimpleFoam on the 36,466-cell mesh at Mach 0.2: St 0.1646,
Cd 1.366, Cl amplitude 0.3335, 4.0 s wall per convective time D/U on 2 ranks.

Set-up (non-dimensional, rho = U = D = 1): Mach 0.2, mu = 1/Re, Pr 0.7, constant
viscosity; far field on inlet/outlet/sides, no-slip adiabatic cylinder; low-Mach
Roe flux (Rieper 2011, ``roe_lm``; ``--riemann`` changes it), Venkatakrishnan
limiter; dual time stepping (BDF2, inner LU-SGS with 2 SGS sweeps until the
residual dropped 2 orders; low-Mach preconditioning off: at these time steps its
unsteady reference-velocity bound L/(pi dt) >= c switches it off anyway); an
asymmetric velocity blob in the near wake starts the shedding. Statistics as the peer's
``analyse_cyl.py``: St from upward zero crossings of Cl over the last whole
periods, mean Cd over the same periods, Cl amplitude = mean over periods of
(max - min)/2.

Runs (``--only GROUPS`` or ``--runs LABELS`` picks some; ``--t-end`` convective times
each, default 120, statistics over the last 10 shedding periods):

* ``peer``   -- the peer's 36k mesh (``cylinder_2d()`` defaults), dt 0.05: the headline
  numbers and ``wall_s_per_convective_time``;
* ``grid``   -- coarse / medium / peer mesh at dt 0.05 (grid sensitivity);
* ``domain`` -- coarse mesh in domains of half, default and double size;
* ``dt``     -- coarse mesh at dt 0.1, 0.05, 0.025.

The coarse mesh at dt 0.05 in the default domain is one run shared by the three groups.
A finished run leaves ``result.json`` in its cache folder; ``--resume`` reuses it, so
groups run in separate processes can be gathered into one JSON afterwards.

``--quick``: the coarse mesh, dt 0.08, t = 90, plus a short timing run on the peer's
mesh (t = 0..12, timed over 6..12) for ``wall_s_per_convective_time``. Long runs
checkpoint every 500 steps into ``$FSI_BENCH_CACHE``; ``--resume`` continues them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, write_result  # noqa: E402

from fsi_core.cfd import (  # noqa: E402
    FlowSolver,
    FreeStreamSettings,
    GasSettings,
    NumericsSettings,
    ReferenceSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.mesh.gmsh_cases import cylinder_2d  # noqa: E402

NAME = "cylinder_re100"
CACHE = Path(os.environ.get("FSI_BENCH_CACHE", Path(tempfile.gettempdir()) / "fsi_bench_cache"))
LITERATURE = {"strouhal": (0.164, 0.165), "cd_mean": (1.33, 1.35), "cl_amplitude": 0.33}
OPENFOAM = {
    "strouhal": 0.1646,
    "cd_mean": 1.366,
    "cl_amplitude": 0.3335,
    "wall_s_per_convective_time": 4.0,
    "cells": 36466,
    "ranks": 2,
}
MESHES = {
    "coarse": dict(n_quarter=20, n_radial=20, first_cell=0.02, wake_size=0.2, far_size=2.0),
    "medium": dict(n_quarter=28, n_radial=28, first_cell=0.014, wake_size=0.14, far_size=1.6),
    "peer": dict(),  # the defaults rebuild the peer's 36,466-cell mesh
}
DOMAIN = (-20.0, 40.0, -20.0, 20.0)
#: label -> (mesh, dt, domain[, run_case options]) of the full (non --quick) runs
RUNS = {
    "peer": ("peer", 0.05, DOMAIN),
    "grid_coarse": ("coarse", 0.05, DOMAIN),
    "grid_medium": ("medium", 0.05, DOMAIN),
    "domain_half": ("coarse", 0.05, (-10.0, 20.0, -10.0, 10.0)),
    "domain_default": ("coarse", 0.05, DOMAIN),
    "domain_double": ("coarse", 0.05, (-40.0, 80.0, -40.0, 40.0)),
    "dt_0.1": ("coarse", 0.1, DOMAIN),
    "dt_0.05": ("coarse", 0.05, DOMAIN),
    "dt_0.025": ("coarse", 0.025, DOMAIN),
    # the wall time per D/U on the peer's mesh alone: t = 0..12, timed over 6..12 (run it
    # on an otherwise idle machine with FSI_NUM_THREADS=2, as OpenFOAM ran on 2 ranks)
    "peer_timing": ("peer", 0.05, DOMAIN, {"t_end": 12.0, "timing_from": 6.0}),
}
#: sensitivity groups; a run shared by several (the coarse mesh at dt 0.05) is solved once
GROUPS = {
    "peer": ["peer", "peer_timing"],
    "grid": ["grid_coarse", "grid_medium", "peer"],
    "domain": ["domain_half", "domain_default", "domain_double"],
    "dt": ["dt_0.1", "dt_0.05", "dt_0.025"],
}


def settings(mach, dt, riemann, span):
    return SolverSettings(
        gas=GasSettings(viscosity="constant", reynolds=100.0, prandtl=0.7),
        freestream=FreeStreamSettings(mach=mach, nondimensional=True),
        numerics=NumericsSettings(riemann=riemann, limiter="venkatakrishnan"),
        time=TimeSettings(
            mode="unsteady",
            dt=dt,
            inner_iterations=30,
            inner_orders=2.0,
            pseudo_cfl=1e3,
            preconditioning=False,  # measured: no effect on the inner iterations here
        ),
        boundaries={
            "inlet": "farfield",
            "outlet": "farfield",
            "sides": "farfield",
            "cylinder": "wall",
        },
        reference=ReferenceSettings(area=1.0 * span, length=1.0),
    )


def analyse(t, cd, cl, n_periods):
    """St, mean Cd and Cl amplitude over the last ``n_periods`` whole shedding periods."""
    t, cd, cl = map(np.asarray, (t, cd, cl))
    tail = t > t[-1] - 0.5 * (t[-1] - t[0])
    clm = cl - np.mean(cl[tail])
    idx = np.flatnonzero((clm[:-1] < 0) & (clm[1:] >= 0))
    if idx.size < 3:
        return {
            "strouhal": None,
            "cd_mean": float(np.mean(cd[tail])),
            "cl_amplitude": float(0.5 * (cl[tail].max() - cl[tail].min())),
            "periods_used": 0,
            "shedding": False,
        }
    tz = t[idx] - clm[idx] * (t[idx + 1] - t[idx]) / (clm[idx + 1] - clm[idx])
    tz = tz[-(n_periods + 1) :]
    period = np.diff(tz)
    m = (t >= tz[0]) & (t <= tz[-1])
    cd_mean = float(np.trapezoid(cd[m], t[m]) / (t[m][-1] - t[m][0]))
    amps = [
        0.5 * (cl[(t >= a) & (t < b)].max() - cl[(t >= a) & (t < b)].min())
        for a, b in zip(tz[:-1], tz[1:], strict=True)
    ]
    half = len(amps) // 2
    growth = (np.mean(amps[half:]) / np.mean(amps[:half]) - 1.0) if half else None
    return {
        "strouhal": float(1.0 / period.mean()),
        "period_std": float(np.std(period)),
        "cd_mean": cd_mean,
        "cl_amplitude": float(np.mean(amps)),
        "periods_used": int(period.size),
        "t_window": [float(tz[0]), float(tz[-1])],
        "amplitude_growth_over_window": growth,
        "shedding": True,
    }


def run_case(
    label,
    mesh_name,
    *,
    dt,
    t_end,
    mach=0.2,
    riemann="roe_lm",
    domain=DOMAIN,
    n_periods=10,
    resume=False,
    timing_from=None,
):
    t0 = time.perf_counter()
    mesh = cylinder_2d(**MESHES[mesh_name], domain=domain)
    span = float(np.ptp(mesh.nodes[:, 2]))
    print(
        f"[{label}] {mesh_name} mesh {mesh.n_cells} cells, domain {domain}, dt {dt}, "
        f"t_end {t_end} ({time.perf_counter() - t0:.0f} s to mesh)",
        flush=True,
    )
    sol = FlowSolver(mesh, settings(mach, dt, riemann, span))
    work = CACHE / f"cylinder_{label}"
    ck = work / "checkpoint.npz"
    hist = {"t": [], "cd": [], "cl": [], "inner": [], "wall": []}
    params = {"mesh": mesh_name, "dt": dt, "t_end": t_end, "mach": mach, "riemann": riemann,
              "domain": list(domain), "n_periods": n_periods, "timing_from": timing_from}
    done_file = work / "result.json"
    if resume and done_file.exists():
        saved = json.loads(done_file.read_text())
        if saved["params"] == params:
            print(f"[{label}] finished earlier; result read from {done_file}", flush=True)
            return saved["result"], saved["history"]
    if resume and ck.exists():
        sol.load_checkpoint(ck)
        hist = json.loads((work / "history.json").read_text())
        print(f"[{label}] resumed at t = {sol.time:.2f}", flush=True)
    else:
        x = mesh.cell_centroid
        w = np.tile(sol.freestream.primitive(), (mesh.n_cells, 1))
        w[:, 2] += 0.3 * np.exp(-((x[:, 0] - 1.5) ** 2 + (x[:, 1] - 0.25) ** 2) / 0.25)
        sol.set_primitive(w)
    last_print = time.perf_counter()
    while sol.time < t_end - 1e-9:
        r = sol.step()
        c = sol.coefficients(["cylinder"])
        hist["t"].append(sol.time)
        hist["cd"].append(c["cd"])
        hist["cl"].append(c["cl"])
        hist["inner"].append(r.inner_iterations)
        hist["wall"].append(r.wall_s)
        if sol.step_count % 500 == 0:
            work.mkdir(parents=True, exist_ok=True)
            sol.save_checkpoint(ck)
            (work / "history.json").write_text(json.dumps(hist))
        if time.perf_counter() - last_print > 60:
            last_print = time.perf_counter()
            print(
                f"[{label}] t = {sol.time:.2f}  cd {c['cd']:.4f}  cl {c['cl']:+.4f}  inner "
                f"{r.inner_iterations} ({r.residual_drop_orders:.2f} orders)  "
                f"{r.wall_s:.2f} s/step",
                flush=True,
            )
    work.mkdir(parents=True, exist_ok=True)
    sol.save_checkpoint(ck)
    (work / "history.json").write_text(json.dumps(hist))
    res = analyse(hist["t"], hist["cd"], hist["cl"], n_periods)
    t = np.asarray(hist["t"])
    wall = np.asarray(hist["wall"])
    if timing_from is not None:
        win = t >= timing_from
    elif res.get("t_window"):
        win = (t >= res["t_window"][0]) & (t <= res["t_window"][1])
    else:
        win = t > 0
    res.update(
        {
            "label": label,
            "mesh": mesh_name,
            "cells": mesh.n_cells,
            "domain": list(domain),
            "dt": dt,
            "t_end": t_end,
            "mach": mach,
            "riemann": riemann,
            "wall_s_per_convective_time": float(wall[win].sum() / (t[win][-1] - t[win][0] + dt)),
            "timing_window": [float(t[win][0] - dt), float(t[win][-1])],
            "inner_iterations_mean": float(np.mean(hist["inner"][len(hist["inner"]) // 2 :])),
            "inner_iterations_max": int(np.max(hist["inner"][len(hist["inner"]) // 2 :])),
            "steps_per_convective_time": 1.0 / dt,
            "threads": sol.threads,
            "memory_bytes_per_cell": sol.memory_bytes()["per_cell"],
        }
    )
    print(
        f"[{label}] -> St {res['strouhal']}, Cd {res['cd_mean']:.4f}, Cl amp "
        f"{res['cl_amplitude']:.4f}, {res['wall_s_per_convective_time']:.1f} s per D/U",
        flush=True,
    )
    tmp = done_file.with_suffix(".tmp")
    tmp.write_text(json.dumps({"params": params, "result": res, "history": hist}))
    tmp.replace(done_file)
    return res, hist


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", default=None, help="comma list of groups: peer,grid,domain,dt")
    ap.add_argument("--runs", default=None, help="comma list of run labels (overrides --only)")
    ap.add_argument("--t-end", type=float, default=120.0, help="convective times per run")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--riemann", default="roe_lm")
    ap.add_argument(
        "--no-peer-timing",
        action="store_true",
        help="--quick without the short timing run on the peer's 36k mesh",
    )
    args = ap.parse_args(argv)
    runs = {}
    hist_main = None
    if args.quick:
        res, hist_main = run_case(
            "quick",
            "coarse",
            dt=0.08,
            t_end=90.0,
            riemann=args.riemann,
            n_periods=6,
            resume=args.resume,
        )
        runs["quick"] = res
        main_res = dict(res)
        if not args.no_peer_timing:
            # the wall time per D/U on the peer's own mesh (OpenFOAM's 4.0 s), from a short
            # run: t = 0..12, timed over t = 6..12 (after the impulsive start)
            res_t, _ = run_case(
                "peer_timing",
                "peer",
                dt=0.05,
                t_end=12.0,
                riemann=args.riemann,
                resume=args.resume,
                timing_from=6.0,
            )
            runs["peer_timing"] = res_t
            main_res["wall_s_per_convective_time"] = res_t["wall_s_per_convective_time"]
            main_res["label"] = "quick (St, Cd, Cl) + peer_timing (wall s per D/U)"
    else:
        groups = set(args.only.split(",")) if args.only else set(GROUPS)
        bad = groups - set(GROUPS)
        if bad:
            ap.error(f"--only {args.only!r}: unknown group(s) {sorted(bad)}; use {sorted(GROUPS)}")
        wanted = args.runs.split(",") if args.runs else [
            lab for g in GROUPS if g in groups for lab in GROUPS[g]
        ]
        for lab in wanted:
            if lab not in RUNS:
                ap.error(f"--runs: unknown run {lab!r}; use {sorted(RUNS)}")
        done = {}  # one solver run per distinct (mesh, dt, domain): the shared baseline
        hists = {}
        for lab in dict.fromkeys(wanted):
            mesh_name, dt, dom, *extra = RUNS[lab]
            opts = {"t_end": args.t_end, **(extra[0] if extra else {})}
            key = (mesh_name, dt, dom, tuple(sorted(opts.items())))
            if key not in done:
                done[key] = run_case(
                    lab, mesh_name, dt=dt, domain=dom, riemann=args.riemann,
                    resume=args.resume, **opts,
                )
            res, hists[lab] = done[key]
            if res["label"] != lab:
                res = dict(res, label=lab, same_run_as=res["label"])
            runs[lab] = res
        head = "peer" if "peer" in runs else next(iter(runs))
        main_res, hist_main = dict(runs[head]), hists[head]
        if head != "peer":
            main_res["label"] = f"{head} (the peer mesh was not run)"
        elif "peer_timing" in runs:
            tm = runs["peer_timing"]
            main_res["wall_s_per_convective_time"] = tm["wall_s_per_convective_time"]
            main_res["label"] = (
                f"peer (St, Cd, Cl) + peer_timing (wall s per D/U, {tm['threads']} threads)"
            )
    payload = {
        "strouhal": main_res["strouhal"],
        "cd_mean": main_res["cd_mean"],
        "cl_amplitude": main_res["cl_amplitude"],
        "mach": main_res["mach"],
        "wall_s_per_convective_time": main_res["wall_s_per_convective_time"],
        "headline_run": main_res["label"],
        "literature": LITERATURE,
        "openfoam_peer": OPENFOAM,
        "runs": runs,
        "quick": args.quick,
        "note": "wall times on a 2-core machine shared with other jobs unless stated otherwise",
    }
    if hist_main is not None:
        k = max(1, len(hist_main["t"]) // 4000)
        payload["history"] = {key: hist_main[key][::k] for key in ("t", "cd", "cl", "inner")}
    path = write_result(NAME, payload)
    plot(hist_main, runs)
    print("wrote", path)


def plot(hist, runs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    if hist is not None:
        ax[0].plot(hist["t"], hist["cl"], lw=0.8, label="Cl")
        ax[0].plot(hist["t"], hist["cd"], lw=0.8, label="Cd")
        ax[0].axhline(OPENFOAM["cd_mean"], color="k", ls=":", lw=0.8, label="OpenFOAM Cd mean")
        ax[0].set(xlabel="t U/D", title="force coefficients", ylim=(-1.0, 2.0))
        ax[0].legend(fontsize=8)
    labels = [k for k in runs if runs[k]["shedding"]]  # timing-only runs have no statistics
    x = np.arange(len(labels))
    for a, key, ref in (
        (ax[1], "strouhal", LITERATURE["strouhal"]),
        (ax[2], "cd_mean", LITERATURE["cd_mean"]),
    ):
        vals = [runs[k][key] if runs[k][key] is not None else np.nan for k in labels]
        a.plot(x, vals, "o")
        a.axhspan(ref[0], ref[1], color="g", alpha=0.2, label="literature")
        a.axhline(OPENFOAM[key], color="k", ls=":", label="OpenFOAM (peer)")
        a.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        a.set(title=key)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(figure_path(NAME), dpi=120)


if __name__ == "__main__":
    main()
