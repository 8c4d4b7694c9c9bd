"""Grid study of the fairing flutter answer (the paper's Table 3, on the eigen route).

One identification run (:func:`fsi_core.cases.fairing.studies.identification_run`)
per mesh and condition: the conditions ``GRID_POINTS`` (Ma 0.4 / 45, Ma 0.6 / 90,
Ma 0.8 / 70 deg, q 800 Pa) on the preset family's size factors
``FLUTTER_GRID_FACTORS`` (1.0 = the coarse preset, 0.63 = medium, 0.4; each step
refines the near-field cell size by >= 1.5). Per mesh and condition it reports
the cell count, the cells across the 3 m diameter, the mean Cd and Cm, the
identified mode-1 aerodynamic damping and stiffness at 800 Pa (from H_11(i w_1),
with the replicates' interval), the mode-1 decay rate per cycle at 800 Pa, and
q_f with its interval (structural damping 0, the paper's setting, and 1 %).
Per condition and quantity it reports the change per refinement and, with three
monotone levels, the observed order and the Richardson estimate
(:mod:`fsi_core.analysis.convergence`).

The chosen preset is the cheapest whose answer agrees with the next finer
mesh's at every condition: q_f within 10 % of the finer mesh's and inside its
interval, at structural damping 0 and 1 % (wherever either mesh has a crossing
in the q range), the same flutter status, and the mode-1 decay rate at 800 Pa
inside the finer mesh's interval. ``converged`` is
true only when such a mesh exists among those run.

    python benchmarks/fairing_grid_study.py --run               # run what is missing, then analyse
    python benchmarks/fairing_grid_study.py --factors 1.0,0.63  # only the affordable meshes
    python benchmarks/fairing_grid_study.py --dataset my_runs   # analyse another dataset

Runs go to the studies' working dataset (``runs/fairing_studies``, or
``$FAIRING_STUDY_DATASET``), resumable: kill it at any time and run it again.
Writes ``benchmarks/results/fairing_grid_study.json`` (keys ``presets``,
``chosen_preset``, ``converged``, ``criterion``, ``refinement``, ``missing``,
``paper_table3``, ``cost``) and ``fairing_grid_study.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, write_result  # noqa: E402
from fairing_studies import study_dataset  # noqa: E402

from data import Dataset, study  # noqa: E402
from data.schema import run_id_for  # noqa: E402
from fsi_core.analysis.convergence import first_converged, refinement_study  # noqa: E402
from fsi_core.analysis.frf import IdentificationError  # noqa: E402
from fsi_core.cases.fairing import studies  # noqa: E402
from fsi_core.cases.fairing.flutter import aero_mode, analyse_record  # noqa: E402

NAME = "fairing_grid_study"
Q_REF = 800.0
REL_TOL = 0.10
PAPER_TABLE3 = {
    "fine": {"elements": 2362564, "min_volume_m3": 4.8e-8},
    "baseline": {"elements": 1876113, "min_volume_m3": 5.1e-8},
    "coarse": {"elements": 1517761, "min_volume_m3": 5.5e-8},
    "refinement_per_step": "7-8 % in cell count",
    "finding": "baseline and fine similar; coarse smaller amplitude; baseline used",
}


def planned_runs(factors) -> dict:
    """``{(mach, alpha, size_factor): (spec name, point)}`` of the study's runs on ``factors``."""
    specs = studies.flutter_specs()
    out = {}
    for name in ("flutter_map", "flutter_grid"):
        sp = specs[name]
        for pt in sp["points"]:
            key = (pt["mach"], pt["alpha_deg"])
            f = pt.get("mesh.size_factor", 1.0)
            if key in studies.GRID_POINTS and any(abs(f - g) < 1e-9 for g in factors):
                out[(key[0], key[1], f)] = (name, pt)
    return out


def _spec_of(name: str, points: list) -> dict:
    sp = studies.flutter_specs()[name]
    return {**sp, "points": points}


def _resolved_ids(planned: dict) -> dict:
    """Run ids of the planned points, through the data layer's own config resolution."""
    from data.spec import load_spec

    ids = {}
    for key, (name, pt) in planned.items():
        (cfg,) = load_spec(_spec_of(name, [pt])).expand()
        ids[key] = run_id_for(cfg)
    return ids


def _level_name(f: float) -> str:
    from fsi_core.cases.fairing.mesh import PRESETS

    for n, v in PRESETS.items():
        if abs(v - f) < 1e-9:
            return n
    return f"size_factor {f:g}"


def analyse(ds, ids: dict) -> tuple[list, list, list]:
    """Per completed planned run: the condition entry; the refused ones; the sweeps for plotting."""
    runs = ds.runs
    done = set(runs[runs["status"] == "completed"]["run_id"])
    entries, refused, plots = [], [], []
    for (mach, alpha, f), rid in sorted(ids.items(), key=lambda kv: (-kv[0][2], kv[0][0])):
        if rid not in done:
            continue
        rec = ds.record(rid)
        try:
            p, (ident, sweep, st) = analyse_record(rec, 0.0, (0.01,))
        except IdentificationError as exc:
            refused.append(
                {
                    "mach": mach,
                    "alpha": alpha,
                    "size_factor": f,
                    "run_id": rid,
                    "identification_error": str(exc),
                }
            )
            continue
        s = rec.summary
        diameter = 2.0 * math.sqrt(s["reference"]["area"] / math.pi)
        d800 = p["damping_at_q"][f"{Q_REF:g}"]
        entries.append(
            {
                "size_factor": f,
                "mach": mach,
                "alpha": alpha,
                "run_id": rid,
                "n_cells": int(s["n_cells"]),
                "surface_size_m": float(s["mesh"]["sizes"]["surface"]),
                "cells_across_diameter": diameter / float(s["mesh"]["sizes"]["surface"]),
                "cd": float(s["cd"]),
                "cm": float(s["cm"]),
                "mode1_aero": aero_mode(ident, st, Q_REF),
                "mode1_delta_800": d800["delta"][0],
                "mode1_delta_ci_800": (d800["delta_ci"] or [None])[0],
                "mode1_frequency_hz_800": d800["frequency_hz"][0],
                "mode1_class_800": (d800["class"] or [None])[0],
                "q_flutter_pa": p["q_flutter_pa"],
                "q_flutter_ci": p["q_flutter_ci"],
                "flutter_status": p["flutter_status"],
                "flutter_mode": p["flutter_mode"],
                "q_flutter_1pct": p["q_flutter_by_damping"]["0.01"],
                "coherence_min": p["coherence_min"],
                "fit": p["fit"],
                "inner_convergence": s.get("inner_convergence"),
                "wall_s_run": p["wall_s_run"],
                "cpu_s_run": s.get("cpu_s"),
            }
        )
        plots.append((sweep, f"Ma {mach} / {alpha:g} deg, {_level_name(f)}"))
    return entries, refused, plots


def presets_table(entries) -> list:
    out = {}
    for e in entries:
        pr = out.setdefault(
            e["size_factor"],
            {
                "name": _level_name(e["size_factor"]),
                "size_factor": e["size_factor"],
                "conditions": {},
            },
        )
        pr["n_cells"] = e["n_cells"]
        pr["cells_across_diameter"] = e["cells_across_diameter"]
        a = e["mode1_aero"]
        pr["conditions"][f"Ma {e['mach']} / {e['alpha']:g}"] = {
            "cd": e["cd"],
            "cm": e["cm"],
            "mode1_aero_damping": a["damping_ratio"],
            "mode1_aero_damping_ci": a["damping_ratio_ci"],
            "mode1_aero_stiffness": a["stiffness_ratio"],
            "mode1_aero_stiffness_ci": a["stiffness_ratio_ci"],
            "mode1_delta_800": e["mode1_delta_800"],
            "mode1_delta_ci_800": e["mode1_delta_ci_800"],
            "q_flutter_pa": e["q_flutter_pa"],
            "q_flutter_ci": e["q_flutter_ci"],
            "flutter_status": e["flutter_status"],
            "q_flutter_1pct": e["q_flutter_1pct"],
            "run_id": e["run_id"],
            "n_cells": e["n_cells"],
            "surface_size_m": e["surface_size_m"],
            "wall_s_run": e["wall_s_run"],
            "cpu_s_run": e["cpu_s_run"],
            "inner_capped_fraction": (e["inner_convergence"] or {}).get("capped_fraction"),
            "median_residual_drop": (e["inner_convergence"] or {}).get("median_residual_drop"),
        }
    return [out[f] for f in sorted(out, reverse=True)]


def refinement(presets) -> dict:
    conds = sorted({c for p in presets for c in p["conditions"]})
    out = {}
    for c in conds:
        levels = [p for p in presets if c in p["conditions"]]
        if len(levels) < 2:
            out[c] = {
                "levels": [p["name"] for p in levels],
                "note": "one mesh only: no change to report",
            }
            continue
        h = [p["conditions"][c]["surface_size_m"] for p in levels]
        row = {
            "levels": [p["name"] for p in levels],
            "h_note": "h = the near-field (surface) cell size [m]; the far field is not refined",
        }
        for qty in (
            "cd",
            "cm",
            "mode1_aero_damping",
            "mode1_aero_stiffness",
            "mode1_delta_800",
            "q_flutter_pa",
        ):
            row[qty] = refinement_study(h, [p["conditions"][c][qty] for p in levels])
        row["q_flutter_1pct_pa"] = refinement_study(
            h, [p["conditions"][c]["q_flutter_1pct"]["q_flutter_pa"] for p in levels]
        )
        out[c] = row
    return out


def _q_check(qc, qf, ci_f, label) -> dict | None:
    """The q_f rule on one structural damping; ``None`` where neither mesh has a crossing."""
    if qc is None and qf is None:
        return None
    sel = first_converged([qc, qf], [None, ci_f], rel_tol=REL_TOL)
    return {"on": label, "passes": sel["index"] == 0, "q_flutter_pa": [qc, qf], **sel["checks"][0]}


def level_agrees(coarse: dict, fine: dict) -> dict:
    """Whether a mesh's answer at one condition agrees with the next finer one's (module docstring).

    Every applicable check must pass: q_f at structural damping 0 and at 1 % (where either
    mesh has a crossing in range), the same flutter status at both dampings, and the
    coarser mesh's mode-1 decay rate at 800 Pa inside the finer mesh's interval.
    """
    checks = []
    for label, qc, qf, ci in (
        (
            "q_flutter_pa (damping 0)",
            coarse["q_flutter_pa"],
            fine["q_flutter_pa"],
            fine["q_flutter_ci"],
        ),
        (
            "q_flutter_pa (damping 1 %)",
            coarse["q_flutter_1pct"]["q_flutter_pa"],
            fine["q_flutter_1pct"]["q_flutter_pa"],
            fine["q_flutter_1pct"]["q_flutter_ci"],
        ),
    ):
        c = _q_check(qc, qf, ci, label)
        if c is not None:
            checks.append(c)
    statuses = [
        [coarse["flutter_status"], fine["flutter_status"]],
        [coarse["q_flutter_1pct"]["status"], fine["q_flutter_1pct"]["status"]],
    ]
    checks.append(
        {
            "on": "flutter status (damping 0, 1 %)",
            "statuses": statuses,
            "passes": all(a == b for a, b in statuses),
        }
    )
    ci = fine["mode1_delta_ci_800"]
    d = coarse["mode1_delta_800"]
    inside = None if ci is None or None in ci or d is None else bool(ci[0] <= d <= ci[1])
    checks.append(
        {
            "on": "mode1_delta_800 inside the finer mesh's interval",
            "values": [d, fine["mode1_delta_800"]],
            "finer_ci": ci,
            "passes": bool(inside),
        }
    )
    return {"checks": checks, "passes": all(c["passes"] for c in checks)}


def choose(presets) -> dict:
    conds = sorted({c for p in presets for c in p["conditions"]})
    checks = []
    chosen = None
    for i in range(len(presets) - 1):
        a, b = presets[i], presets[i + 1]
        per = {
            c: level_agrees(a["conditions"][c], b["conditions"][c])
            for c in conds
            if c in a["conditions"] and c in b["conditions"]
        }
        missing = [c for c in conds if c not in per]
        ok = bool(per) and not missing and all(v["passes"] for v in per.values())
        checks.append(
            {
                "preset": a["name"],
                "against": b["name"],
                "conditions": per,
                "conditions_missing": missing,
                "passes": ok,
            }
        )
        if ok and chosen is None:
            chosen = a["name"]
    if chosen is not None:
        return {"chosen_preset": chosen, "converged": True, "checks": checks}
    # none passes: the best available is the finest mesh run at every condition
    full = [p for p in presets if len(p["conditions"]) == len(conds)]
    best = full[-1]["name"] if full else (presets[-1]["name"] if presets else None)
    return {
        "chosen_preset": best,
        "converged": False,
        "checks": checks,
        "reason": (
            "no mesh run agrees with the next finer one by the criterion (see checks)"
            if len(presets) > 1
            else "only one mesh has been run: nothing to compare"
        ),
    }


def plot(presets, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = sorted({c for p in presets for c in p["conditions"]})
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for c in conds:
        lv = [p for p in presets if c in p["conditions"]]
        x = [p["cells_across_diameter"] for p in lv]
        for ax, qty, ci in (
            (axes[0], "mode1_aero_damping", "mode1_aero_damping_ci"),
            (axes[1], "mode1_delta_800", "mode1_delta_ci_800"),
        ):
            y = np.array(
                [np.nan if p["conditions"][c][qty] is None else p["conditions"][c][qty] for p in lv]
            )
            lo = np.array(
                [
                    np.nan
                    if (p["conditions"][c][ci] or [None])[0] is None
                    else p["conditions"][c][ci][0]
                    for p in lv
                ]
            )
            hi = np.array(
                [
                    np.nan
                    if (p["conditions"][c][ci] or [None, None])[1] is None
                    else p["conditions"][c][ci][1]
                    for p in lv
                ]
            )
            ax.errorbar(x, y, yerr=[y - lo, hi - y], marker="o", capsize=3, label=c)
        axes[2].plot(x, [p["conditions"][c]["cd"] for p in lv], "o-", label=c)
    axes[0].set_ylabel("mode-1 aerodynamic damping ratio at 800 Pa")
    axes[1].set_ylabel("mode-1 decay rate per cycle at 800 Pa")
    axes[1].axhline(0.0, color="k", lw=0.5)
    axes[2].set_ylabel("mean Cd")
    for ax in axes:
        ax.set_xlabel("cells across the diameter")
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
    ap.add_argument(
        "--factors",
        default=",".join(f"{f:g}" for f in studies.FLUTTER_GRID_FACTORS),
        help="size factors to run and analyse, coarse to fine (comma list)",
    )
    ap.add_argument("--n-workers", type=int, default=2)
    args = ap.parse_args(argv)
    try:
        factors = [float(v) for v in args.factors.split(",")]
    except ValueError as exc:
        ap.error(f"--factors {args.factors!r}: {exc}")
    bad = [f for f in factors if not any(abs(f - g) < 1e-9 for g in studies.FLUTTER_GRID_FACTORS)]
    if bad:
        ap.error(f"--factors {bad}: the study's size factors are {studies.FLUTTER_GRID_FACTORS}")
    t0 = time.perf_counter()
    dataset = Path(args.dataset) if args.dataset else study_dataset()
    planned = planned_runs(factors)
    if args.run:
        by_spec = {}
        for name, pt in planned.values():
            by_spec.setdefault(name, []).append(pt)
        specs = {n: _spec_of(n, pts) for n, pts in by_spec.items()}
        study.run_studies(specs, list(specs), dataset, backend="local", n_workers=args.n_workers)
    if not (dataset / "dataset.json").exists():
        print(f"{dataset}: no dataset yet; run with --run", file=sys.stderr)
        return 2
    ds = Dataset(dataset)
    ids = _resolved_ids(planned)
    entries, refused, plots = analyse(ds, ids)
    done = {(e["mach"], e["alpha"], e["size_factor"]) for e in entries}
    done |= {(r["mach"], r["alpha"], r["size_factor"]) for r in refused}
    runs = ds.runs
    st = dict(zip(runs["run_id"], runs["status"], strict=True))
    missing = [
        {
            "mach": k[0],
            "alpha": k[1],
            "size_factor": k[2],
            "run_id": ids[k],
            "status": st.get(ids[k], "not run"),
        }
        for k in sorted(planned)
        if k not in done
    ]
    presets = presets_table(entries)
    sel = choose(presets)
    cpu = [e["cpu_s_run"] for e in entries if e["cpu_s_run"]]
    payload = {
        "presets": presets,
        "chosen_preset": sel["chosen_preset"],
        "converged": sel["converged"],
        "criterion": (
            f"the cheapest mesh that agrees with the next finer one at every condition: q_f within "
            f"{REL_TOL:.0%} of the finer mesh's, inside its interval, at structural damping 0 and "
            "1 % (wherever either has a crossing in range), the same flutter status, and the "
            f"mode-1 decay rate at {Q_REF:g} Pa inside the finer mesh's interval"
        ),
        "selection": sel,
        "refinement": refinement(presets),
        "refused": refused,
        "missing": missing,
        "factors": factors,
        "paper_table3": PAPER_TABLE3,
        "cost": {
            "runs_analysed": len(entries),
            "cpu_s_runs": float(sum(cpu)),
            "wall_s_runs": float(sum(e["wall_s_run"] or 0.0 for e in entries)),
            "note": "wall_s_runs sums each run's own wall time (runs ran two at a time on 2 cores)",
        },
        "dataset": str(dataset),
        "wall_s": time.perf_counter() - t0,
    }
    if presets:
        plot(presets, figure_path(NAME))
    path = write_result(NAME, payload)
    for p in presets:
        for c, v in p["conditions"].items():
            print(
                f"{p['name']:<10} {p['n_cells']:>7} cells  {c}: "
                f"Cd {v['cd']:.4f} Cm {v['cm']:+.4f}  "
                f"zeta_a1 {v['mode1_aero_damping']:+.4f} {v['mode1_aero_damping_ci']}  "
                f"delta1 {v['mode1_delta_800']:+.4f}  "
                f"q_f {v['q_flutter_pa']} ({v['flutter_status']})"
            )
    print(
        f"chosen {sel['chosen_preset']}, converged {sel['converged']}; "
        f"missing {len(missing)}; wrote {path}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
