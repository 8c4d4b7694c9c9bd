"""The paper's Fig. 21 as a flutter boundary: q_f(Mach, alpha), one identification run per point.

Study ``flutter_map`` (:mod:`fsi_core.cases.fairing.studies`): identification runs
at Mach {0.2, ..., 0.85} x alpha {0, 20, 45, 70, 90} deg, the coarse Mach grid
{0.2, 0.4, 0.6, 0.8} first. Each run gives, without another run:

- q_f with its interval and the flutter mode, at structural damping 0 (the
  paper's setting) and 1 % (a realistic value), and at the thickness factors
  1.0 / 1.2 / 1.5 / 1.8 (Figs. 22-23) by the paper's shortcut (mass x tau,
  stiffness x tau^3, shapes kept) and by the FE re-analysis of the thickened skin
  projected on the run's modes (:class:`fsi_core.cases.fairing.flutter.ThicknessReanalysis`;
  rows ``method`` "shortcut" / "reanalysis");
- the decay rate per cycle of every mode with its interval at 400-1200 Pa
  (Figs. 17-20 read off the eigenvalues);
- where the buffet peaks against each mode's frequency: ``lock_in_check`` at
  Ma 0.2 / 70 and 90 deg, where the earlier free responses diverged.

Free responses of the dataset at map points are judged with calibrated intervals
against the eigen route (``free_response_checks``). ``paper_comparison`` sets the
paper's qualitative findings (Figs. 12, 17, 18, 21, the q and thickness trends)
beside ours, point by point; a finding whose points are not all run yet is
``agree = None`` with the missing points named.

    python benchmarks/fairing_flutter_map.py --run                 # run what is missing (resumable)
    python benchmarks/fairing_flutter_map.py --run --mach 0.2,0.4  # part of the grid
    python benchmarks/fairing_flutter_map.py --dataset my_runs     # analyse another dataset

Runs go to the studies' working dataset (``runs/fairing_studies`` or
``$FAIRING_STUDY_DATASET``). Writes ``benchmarks/results/fairing_flutter_map.json``
(keys ``points``, ``paper_comparison``, ``free_response_checks``, ``lock_in_check``,
``thickness_method``, ``missing``, ``wall_s``, ``cost``) and ``fairing_flutter_map.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, write_result  # noqa: E402
from fairing_flutter import _free_records  # noqa: E402
from fairing_studies import study_dataset  # noqa: E402

from data import Dataset, study  # noqa: E402
from data.schema import run_id_for  # noqa: E402
from data.spec import load_spec  # noqa: E402
from fsi_core.analysis import DEFAULT_TOL  # noqa: E402
from fsi_core.analysis.frf import IdentificationError  # noqa: E402
from fsi_core.cases.fairing import studies  # noqa: E402
from fsi_core.cases.fairing.flutter import (  # noqa: E402
    ThicknessReanalysis,
    analyse_record,
    free_response_agreement,
    thickness_rows,
)
from fsi_core.config import ConfigError  # noqa: E402

NAME = "fairing_flutter_map"
TAUS = tuple(studies.TAUS)
ZETAS = (0.0, 0.01)
Q_READ = (400.0, 600.0, 800.0, 1000.0, 1200.0)
MODEL_WHY = (
    "ours: inviscid Euler on the coarse preset (about 7 cells across the diameter, not shown "
    "grid-converged: fairing_grid_study.json), verdicts from eigenvalues of identified "
    "aerodynamics "
    "with intervals; the paper: k-omega SST on ~1.9 M cells, verdicts from one free response each "
    "with the held-force coupling, whose bias we measure at +0.016 per cycle at Ma 0.6 / 90 deg "
    "(fairing_flutter.json)"
)


def analyse_point(rec, reanalysis=None) -> tuple[dict, list, object]:
    """One map point: the flutter rows (method x tau x zeta) and the decay rates at ``Q_READ``."""
    p, (ident, sweep, st) = analyse_record(rec, 0.0, (), q_report=Q_READ)
    rows = thickness_rows(rec, ident, TAUS, ZETAS, sweeps={(1.0, 0.0): sweep},
                          reanalysis=reanalysis)
    point = {
        "mach": p["mach"],
        "alpha": p["alpha"],
        "run_id": rec.run_id,
        "damping_at_q": p["damping_at_q"],
        "coherence_min": p["coherence_min"],
        "fit": p["fit"],
        "buffet": p["buffet"],
        "inner_convergence": p["inner_convergence"],
        "wall_s_run": p["wall_s_run"],
        "cpu_s_run": p["cpu_s_run"],
    }
    return point, rows, (p, (ident, sweep, st))


def _at(points, mach, alpha):
    for p in points:
        if abs(p["mach"] - mach) < 1e-9 and abs(p["alpha"] - alpha) < 1e-9:
            return p
    return None


def _mode1(p, q):
    d = p["damping_at_q"][f"{q:g}"]
    ci = (d.get("delta_ci") or [None])[0]
    return {
        "delta": d["delta"][0],
        "delta_ci": ci,
        "class": (d.get("class") or [None])[0],
        "critical": (
            ci is not None and None not in ci and -DEFAULT_TOL <= ci[0] and ci[1] <= DEFAULT_TOL
        ),
    }


def _finding(finding, paper, needed, points, q, judge):
    have = {k: _at(points, *k) for k in needed}
    miss = [f"Ma {m} / {a:g} deg" for (m, a), v in have.items() if v is None]
    if miss:
        got = {
            f"Ma {m} / {a:g}": _mode1(v, q)["class"] for (m, a), v in have.items() if v is not None
        }
        return {
            "finding": finding,
            "paper": paper,
            "ours": got or None,
            "agree": None,
            "why": f"not evaluated: {len(miss)} of {len(needed)} points not run yet "
            f"({', '.join(miss)})",
        }
    ours, agree = judge(have)
    return {
        "finding": finding,
        "paper": paper,
        "ours": ours,
        "agree": agree,
        "why": "same qualitative answer" if agree else MODEL_WHY,
    }


def paper_comparison(points, rows) -> list:
    out = []

    def fig12(have):
        c = {a: _mode1(have[(0.6, a)], 1000.0) for a in (0.0, 70.0, 90.0)}
        agree = (
            c[0.0]["class"] == "convergent"
            and c[90.0]["class"] == "divergent"
            and (c[70.0]["class"] == "undetermined" or c[70.0]["critical"])
        )
        return {f"alpha {a:g}": v for a, v in c.items()}, bool(agree)

    out.append(
        _finding(
            "Fig. 12: Ma 0.6, 1000 Pa",
            "alpha 0 converges, 70 critical, 90 diverges",
            [(0.6, 0.0), (0.6, 70.0), (0.6, 90.0)],
            points,
            1000.0,
            fig12,
        )
    )

    def fig17(have):
        c = {m: _mode1(have[(m, 90.0)], 600.0) for m in (0.6, 0.7, 0.8)}
        agree = ("divergent" in (c[0.6]["class"], c[0.7]["class"])) and c[0.8][
            "class"
        ] == "convergent"
        return {f"Ma {m}": v for m, v in c.items()}, bool(agree)

    out.append(
        _finding(
            "Fig. 17: alpha 90, 600 Pa",
            "mode 1 diverges near Ma 0.6-0.7, converges near 0.8",
            [(0.6, 90.0), (0.7, 90.0), (0.8, 90.0)],
            points,
            600.0,
            fig17,
        )
    )

    def fig18(have):
        c = {m: _mode1(have[(m, 45.0)], 800.0) for m in (0.3, 0.4, 0.5, 0.6, 0.7)}
        agree = any(c[m]["class"] == "divergent" for m in (0.3, 0.4, 0.5)) and all(
            c[m]["class"] == "convergent" for m in (0.6, 0.7)
        )
        return {f"Ma {m}": v for m, v in c.items()}, bool(agree)

    out.append(
        _finding(
            "Fig. 18: alpha 45, 800 Pa",
            "mode 1 diverges at Ma 0.3-0.5, converges above",
            [(m, 45.0) for m in (0.3, 0.4, 0.5, 0.6, 0.7)],
            points,
            800.0,
            fig18,
        )
    )

    # delta rises with q (Figs. 19-20, at the paper's conditions): mode-1 delta over 400-1200 Pa
    def rises(have):
        ours, ok = {}, []
        for (m, a), p in have.items():
            d = [p["damping_at_q"][f"{q:g}"]["delta"][0] for q in Q_READ]
            ours[f"Ma {m} / {a:g}"] = {"q_pa": list(Q_READ), "mode1_delta": d}
            ok.append(all(b > c for c, b in zip(d[:-1], d[1:], strict=True)))
        return ours, all(ok)

    out.append(
        _finding(
            "Figs. 19-20: delta against q (Ma 0.4 / 45, Ma 0.6 / 90)",
            "mode-1 delta rises with q",
            [(0.4, 45.0), (0.6, 90.0)],
            points,
            800.0,
            rises,
        )
    )
    # thickening stabilises (Figs. 22-23): q_f at 1 % damping, mode-1 delta at 800 Pa, against tau
    for method in sorted({r["method"] for r in rows}, reverse=True):
        out.extend(_thickening([r for r in rows if r["method"] == method], method))
    # danger zones (Fig. 21, conclusions): alpha <= 45 near Ma 0.4; alpha >= 45 at Ma 0.6-0.8
    out.append(_danger_zones(points))
    return out


THICKNESS_METHODS = {
    "shortcut": "the paper's shortcut (mass x tau, stiffness x tau^3, shapes kept)",
    "reanalysis": "FE re-analysis of the thickened skin (membrane ~ tau, bending ~ tau^3, "
    "stiffeners and non-structural mass unchanged) projected on the run's modes",
}


def _thickening(rows, method) -> list:
    """Figs. 22-23 (thickening stabilises): q_f at 1 % damping and mode-1 delta against tau."""
    out = []
    by = {(r["mach"], r["alpha"], r["tau"], r["zeta"]): r for r in rows}
    keys = sorted({(m, a) for (m, a, t, z) in by if t == 1.0})
    if keys:
        ours, ok = {}, []
        for m, a in keys:
            qf = [by[(m, a, t, 0.01)]["q_flutter_pa"] for t in TAUS]
            st = [by[(m, a, t, 0.01)]["status"] for t in TAUS]
            d1 = [by[(m, a, t, 0.0)]["damping_800"]["delta"][0] for t in TAUS]
            # stabilising: q_f never falls as tau grows (no crossing in range counts as above it)
            # and a mode 1 that diverges at tau 1 diverges less at tau 1.8
            qv = [
                math.inf if (v is None and s == "no_flutter_in_range") else v
                for v, s in zip(qf, st, strict=True)
            ]
            q_ok = all(
                b is not None and c is not None and b >= c
                for c, b in zip(qv[:-1], qv[1:], strict=True)
            )
            d_ok = d1[0] <= 0.0 or d1[-1] < d1[0]
            ours[f"Ma {m} / {a:g}"] = {
                "tau": list(TAUS),
                "q_flutter_1pct": qf,
                "status_1pct": st,
                "mode1_delta_800": d1,
                "stabilises": bool(q_ok and d_ok),
                "mode1_class_800_tau_max": by[(m, a, TAUS[-1], 0.0)]["damping_800"].get(
                    "class", [None]
                )[0],
            }
            ok.append(q_ok and d_ok)
        frac = float(np.mean(ok))
        out.append(
            {
                "finding": f"Figs. 22-23: thickening stabilises ({method})",
                "paper": "tau 1.5-1.8 makes mode 1 converge (the paper: shortcut only)",
                "ours": {
                    "points": ours,
                    "fraction_stabilised": frac,
                    "method": THICKNESS_METHODS[method] + "; stabilising: q_f at 1 % "
                    "structural damping never falls with tau, and a mode 1 divergent at tau 1 "
                    "(damping 0, 800 Pa) has a lower decay rate at 1.8",
                },
                "agree": bool(frac == 1.0),
                "why": "same trend at every point run" if frac == 1.0 else MODEL_WHY,
            }
        )
    return out


def _danger_zones(points) -> dict:
    grid = [(m, a) for m in studies.MACHS for a in studies.ALPHAS]
    missing = [k for k in grid if _at(points, *k) is None]
    danger = sorted(
        {(p["mach"], p["alpha"]) for p in points if _mode1(p, 800.0)["class"] == "divergent"}
    )
    zone = {
        "divergent_at_800pa": [f"Ma {m} / {a:g}" for m, a in danger],
        "n_points_run": len(points),
        "n_points_grid": len(grid),
    }
    if missing:
        return {
            "finding": "Fig. 21: danger zones",
            "paper": "alpha <= 45: near Ma 0.4; alpha >= 45: Ma 0.6-0.8",
            "ours": zone,
            "agree": None,
            "why": f"not evaluated: {len(missing)} of {len(grid)} map points not run yet",
        }
    low = {m for m, a in danger if a <= 45.0}
    high = {m for m, a in danger if a >= 45.0}
    agree = (
        bool(low)
        and all(abs(m - 0.4) < 0.051 for m in low)
        and bool(high)
        and all(0.6 - 1e-9 <= m <= 0.8 + 1e-9 for m in high)
    )
    return {
        "finding": "Fig. 21: danger zones",
        "paper": "alpha <= 45: near Ma 0.4; alpha >= 45: Ma 0.6-0.8",
        "ours": zone,
        "agree": bool(agree),
        "why": "same zones" if agree else MODEL_WHY,
    }


def lock_in_check(points) -> dict:
    """Issue 13's Ma 0.2 / 70-90 deg check: the coarse-mesh free responses of the earlier method
    diverged there (U / (f_1 D) ~ 8.6); the eigen route's verdict and whether the buffet peaks
    on mode 1's frequency (vortex-shedding lock-in)."""
    out = {}
    for a in (70.0, 90.0):
        p = _at(points, 0.2, a)
        if p is None:
            out[f"Ma 0.2 / {a:g}"] = None
            continue
        b = p["buffet"]
        out[f"Ma 0.2 / {a:g}"] = {
            "mode1_800": _mode1(p, 800.0),
            "buffet_peak_hz_mode1": (b.get("peak_hz") or [None])[0],
            "peak_over_f1": (b.get("peak_over_mode_frequency") or [None])[0],
            "strouhal_diameter": (b.get("strouhal_diameter") or [None])[0],
            "reduced_velocity_u_over_f1_d": (
                b["velocity_m_s"] / (b["mode_frequencies_hz"][0] * b["diameter_m"])
                if b.get("peak_hz") else None
            ),
            "frequency_resolution_hz": b.get("frequency_resolution_hz"),
        }
    return out


def plot(points, rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    col = {"convergent": "tab:green", "undetermined": "0.7", "divergent": "tab:red"}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    ax = axes[0]
    for p in points:
        m1 = _mode1(p, 800.0)
        ax.scatter(
            [p["mach"]],
            [p["alpha"]],
            s=300,
            marker="s",
            color=col.get(m1["class"], "w"),
            edgecolors="k",
        )
        r = [
            x
            for x in rows
            if x["mach"] == p["mach"]
            and x["alpha"] == p["alpha"]
            and x["tau"] == 1.0
            and x["zeta"] == 0.01
            and x["method"] == "shortcut"
        ]
        if r and r[0]["q_flutter_pa"] is not None:
            ax.annotate(
                f"{r[0]['q_flutter_pa']:.0f}",
                (p["mach"], p["alpha"]),
                fontsize=7,
                ha="center",
                va="center",
            )
    for k, c in col.items():
        ax.scatter(
            [], [], s=80, marker="s", color=c, edgecolors="k", label=f"mode 1 at 800 Pa: {k}"
        )
    ax.set_xlim(0.15, 0.9)
    ax.set_ylim(-10, 100)
    ax.set_xlabel("Mach")
    ax.set_ylabel("alpha [deg]")
    ax.set_title("eigen route; numbers: q_f [Pa] at 1 % structural damping")
    ax.legend(fontsize=7, loc="lower right")
    ax = axes[1]
    for a in studies.ALPHAS:
        pts = sorted((p for p in points if p["alpha"] == a), key=lambda p: p["mach"])
        if not pts:
            continue
        y = [_mode1(p, 800.0)["delta"] for p in pts]
        ci = [_mode1(p, 800.0)["delta_ci"] for p in pts]
        lo = [yy - (c[0] if c and c[0] is not None else yy) for yy, c in zip(y, ci, strict=True)]
        hi = [(c[1] if c and c[1] is not None else yy) - yy for yy, c in zip(y, ci, strict=True)]
        ax.errorbar(
            [p["mach"] for p in pts], y, yerr=[lo, hi], marker="o", capsize=3, label=f"alpha {a:g}"
        )
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("Mach")
    ax.set_ylabel("mode-1 decay rate per cycle at 800 Pa")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--dataset", default=None, help="working dataset (default: the studies' dataset)"
    )
    ap.add_argument("--run", action="store_true", help="run the missing runs first (resumable)")
    ap.add_argument("--mach", default=None, help="run only these Mach numbers (comma list)")
    ap.add_argument("--alpha", default=None, help="run only these angles in deg (comma list)")
    ap.add_argument("--n-workers", type=int, default=2)
    ap.add_argument("--calibration-samples", type=int, default=200)
    args = ap.parse_args(argv)
    try:
        machs = None if args.mach is None else [float(v) for v in args.mach.split(",")]
        alphas = None if args.alpha is None else [float(v) for v in args.alpha.split(",")]
    except ValueError as exc:
        ap.error(f"--mach / --alpha: {exc}")
    t0 = time.perf_counter()
    dataset = Path(args.dataset) if args.dataset else study_dataset()
    spec = studies.flutter_specs()["flutter_map"]
    if args.run:
        study.run_studies(
            {"flutter_map": spec},
            ["flutter_map"],
            dataset,
            backend="local",
            n_workers=args.n_workers,
            select=partial(studies.select, machs=machs, alphas=alphas),
        )
    if not (dataset / "dataset.json").exists():
        print(f"{dataset}: no dataset yet; run with --run", file=sys.stderr)
        return 2
    ds = Dataset(dataset)
    runs = ds.runs
    done = set(runs[runs["status"] == "completed"]["run_id"])
    points, rows, ids_points, objs, refused, missing = [], [], [], [], [], []
    reanalysis, reanalysis_error = None, None
    for cfg in load_spec(spec).expand():
        rid = run_id_for(cfg)
        key = {"mach": cfg["flight"]["mach"], "alpha": cfg["flight"]["alpha_deg"], "run_id": rid}
        if rid not in done:
            st = runs.loc[runs["run_id"] == rid, ["status", "reason"]]
            if len(st):  # ran and ended otherwise (e.g. numerical_failure)
                key = {**key, "status": st["status"].iloc[0], "reason": st["reason"].iloc[0]}
            missing.append(key)
            continue
        try:
            rec = ds.record(rid)
            if reanalysis is None and reanalysis_error is None:
                try:
                    reanalysis = ThicknessReanalysis(rec)
                except ConfigError as exc:  # e.g. a Nastran structure: the shortcut only
                    reanalysis_error = str(exc)
            point, prow, (p, o) = analyse_point(rec, reanalysis)
        except IdentificationError as exc:
            refused.append({**key, "identification_error": str(exc)})
            continue
        except ConfigError as exc:  # e.g. the identified apparent mass makes M - q D2 indefinite
            refused.append({**key, "eigen_sweep_error": str(exc)})
            print(f"Ma {key['mach']} / {key['alpha']:g}: eigen sweep refused: {exc}", flush=True)
            continue
        points.append(point)
        rows.extend(prow)
        ids_points.append(p)
        objs.append(o)
        m1 = _mode1(point, 800.0)
        print(
            f"Ma {point['mach']} / {point['alpha']:g}: mode-1 at 800 Pa {m1['class']} "
            f"({m1['delta']:+.4f}); "
            f"q_f(tau 1) {[r['q_flutter_pa'] for r in prow if r['tau'] == 1.0][:2]}",
            flush=True,
        )
    fra = (
        free_response_agreement(_free_records(ds), ids_points, objs, args.calibration_samples)
        if ids_points
        else None
    )
    cpu = [p["cpu_s_run"] for p in points if p.get("cpu_s_run")]
    payload = {
        "points": rows,
        "decay_rates": points,
        "paper_comparison": paper_comparison(points, rows),
        "free_response_checks": fra,
        "refused": refused,
        "missing": missing,
        "n_points_grid": len(studies.MACHS) * len(studies.ALPHAS),
        "thickness_method": {
            **THICKNESS_METHODS,
            "reanalysis_frequencies_hz": (
                None if reanalysis is None
                else {f"{t:g}": reanalysis.frequencies_hz(t) for t in TAUS}
            ),
            "reanalysis_error": reanalysis_error,
        },
        "lock_in_check": lock_in_check(points),
        "cost": {
            "runs_analysed": len(points),
            "cpu_s_runs": float(sum(cpu)),
            "wall_s_runs": float(sum(p["wall_s_run"] or 0.0 for p in points)),
        },
        "dataset": str(dataset),
        "wall_s": time.perf_counter() - t0,
    }
    if points:
        plot(points, rows, figure_path(NAME))
    path = write_result(NAME, payload)
    print(
        f"{len(points)} of {payload['n_points_grid']} map points; missing {len(missing)}; "
        f"wrote {path}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
