"""Fairing flutter from identified aerodynamics (issue 11): q_f per (Mach, alpha) with its interval.

For every completed identification run (a forced periodic-multisine run, see
:func:`fsi_core.cases.fairing.studies.identification_run`) of a dataset:

1. identify the motion-induced GAF response per unit q, its noise, coherence and
   the buffet spectrum, and fit a stable state-space with its replicates
   (:func:`fsi_core.analysis.identify_gaf_from_record`);
2. couple it to the run's modal structure (mass-normalised modes at the run's
   thickness, structural damping ``--damping``, 0 = the paper's setting) and sweep
   q: per-mode decay rate per cycle with its interval, q_f with its interval, the
   flutter mode (:func:`fsi_core.analysis.flutter.eigen_sweep`); q_f also at the
   damping ratios ``--also-damping`` (default 1 %: with no structural damping a mode
   whose aerodynamic damping is negative grows at every q, so q_f is 0, "below the
   range");
3. the weak coupling's hold lag on the identified system
   (:func:`fsi_core.analysis.calibration.held_force_eigenvalues`: mode-1 delta with
   the held force and with the ``force_linear`` predictor, minus the exact one);
4. the calibration of the free-response delta at 800 Pa under the measured buffet
   (:func:`fsi_core.analysis.calibration.calibrate_decay`: coverage of the
   calibrated 2-sigma band, and of the naive Newey-West one).

Pairs of runs at one condition that differ only in the multisine realisation give
the reproducibility; pairs that differ only in the time step give the time-step
check (issue 12); free responses at identified conditions give the agreement of
decisive free-response verdicts with the eigen route.

A run the identification refuses (e.g. coherence below the threshold in a mode's
band) is listed under ``refused`` with the reason. Writes
``benchmarks/results/fairing_flutter.json`` (keys ``points``, ``refused``,
``reproducibility``, ``free_response_agreement``, ``coupling_bias``, ``calibration``,
``dt_study``, ``table2``: both routes at the paper's Table 2 conditions) and
``fairing_flutter.png`` (V-g of every point).

    python benchmarks/fairing_flutter.py                     # the shipped data/identification
    python benchmarks/fairing_flutter.py --dataset my_runs   # any dataset of identification runs
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, write_result  # noqa: E402

from data import Dataset  # noqa: E402
from fsi_core.analysis.calibration import (  # noqa: E402
    AeroelasticSystem,
    calibrate_decay,
)
from fsi_core.analysis.flutter import plot_vg  # noqa: E402
from fsi_core.analysis.frf import IdentificationError  # noqa: E402
from fsi_core.cases.fairing.flutter import (  # noqa: E402
    Q_GRID,
    analyse_record,
    free_response_agreement,
    record_condition,
)
from fsi_core.cases.fairing.flutter import finite as _f  # noqa: E402
from fsi_core.cases.fairing.studies import FREE_RELEASE_ETA  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
#: The paper's Table 2 working conditions: (Mach, q [Pa], T [K]).
TABLE2 = ((0.5, 700.0, 218.6), (0.6, 1000.0, 220.0))
TARGETS = {"eigen_rel_error": 0.05, "reproducibility": 0.95, "q_flutter_change": 0.10,
           "free_response_agreement": 0.95, "calibration_coverage": [0.90, 0.98]}


def _free_records(ds) -> list:
    """The dataset's completed free responses (summaries only)."""
    r = ds.runs
    ids = r[(r["kind"] == "free_response") & (r["status"] == "completed")]["run_id"]
    return [ds.record(i, histories=False) for i in ids]


def _key(p, *drop):
    keys = ("mach", "alpha", "tau", "dt", "seed", "displacement", "size_factor", "preset")
    return tuple(p[k] for k in keys if k not in drop)


def _pairs(points, vary):
    groups = {}
    for p in points:
        groups.setdefault(_key(p, vary), []).append(p)
    return [g for g in groups.values() if len({p[vary] for p in g}) > 1]


def _verdict_800(p, mode=0):
    d = p["damping_at_q"]["800"]
    return None if d["class"] is None else d["class"][mode]


def reproducibility(points) -> dict:
    pairs = _pairs(points, "seed")
    rows, agree, change = [], [], []
    for g in pairs:
        a, b = g[0], g[1]
        same = [_verdict_800(a, i) == _verdict_800(b, i) for i in range(len(a["damping_at_q"]["800"]["delta"]))]
        qa, qb = a["q_flutter_pa"], b["q_flutter_pa"]
        rel = None if qa is None or qb is None else abs(qa - qb) / (0.5 * (qa + qb))
        rows.append({"mach": a["mach"], "alpha": a["alpha"], "seeds": [a["seed"], b["seed"]],
                     "verdicts_800": [a["damping_at_q"]["800"]["class"], b["damping_at_q"]["800"]["class"]],
                     "q_flutter_pa": [qa, qb], "relative_change": rel})
        agree.append(all(same))
        if rel is not None:
            change.append(rel)
    return {"n_pairs": len(rows), "fraction_verdicts_agree_800pa": (float(np.mean(agree)) if agree else None),
            "median_relative_q_flutter_change": (float(np.median(change)) if change else None),
            "pairs": rows,
            "note": "pairs of identification runs at one condition differing only in the multisine "
                    "realisation (seed); a pair with no crossing in range on either side has no q_f change"}


def dt_study(points) -> dict:
    rows = []
    for g in _pairs(points, "dt"):
        g = sorted(g, key=lambda p: p["dt"])
        d = [p["damping_at_q"]["800"] for p in g]
        rows.append({"mach": g[0]["mach"], "alpha": g[0]["alpha"], "dt": [p["dt"] for p in g],
                     "mode1_delta_800": [x["delta"][0] for x in d],
                     "mode1_delta_ci_800": [x["delta_ci"][0] if x["delta_ci"] else None for x in d],
                     "mode1_frequency_hz_800": [x["frequency_hz"][0] for x in d],
                     "q_flutter_pa": [p["q_flutter_pa"] for p in g],
                     "within_ci": _within(d)})
    return {"pairs": rows, "note": "mode-1 decay rate and frequency at 800 Pa identified at two time "
                                   "steps; within_ci: the coarser step's value lies inside the finer "
                                   "step's interval"}


def _within(d):
    a, b = d[0], d[-1]
    if not a["delta_ci"]:
        return None
    lo, hi = a["delta_ci"][0]
    return bool(lo is not None and hi is not None and lo <= b["delta"][0] <= hi)


def table2(points, fra_rows) -> dict:
    """Both routes at the paper's Table 2 conditions, at every identified angle."""
    rows = []
    for mach, q, temp in TABLE2:
        for p in points:
            if abs(p["mach"] - mach) > 1e-9:
                continue
            d = p["damping_at_q"][f"{q:g}"]
            free = [{"run_id": r["run_id"], "release_eta": r["release_eta"], "free_delta": r["free_delta"],
                     "free_class": r["free_class"], "calibrated": r["calibrated"]}
                    for r in fra_rows if abs(r["mach"] - mach) < 1e-9 and abs(r["alpha"] - p["alpha"]) < 1e-9
                    and abs(r["q"] - q) < 1e-6 and r["predictor"] != "none"]
            rows.append({"mach": mach, "q": q, "temperature_paper": temp,
                         "temperature_run": p.get("temperature"), "alpha": p["alpha"],
                         "identification_run": p["run_id"], "dt": p["dt"], "seed": p["seed"],
                         "eigen_delta": d["delta"], "eigen_delta_ci": d["delta_ci"],
                         "eigen_class": d["class"], "q_flutter_pa": p["q_flutter_pa"],
                         "q_flutter_ci": p["q_flutter_ci"], "free_responses": free})
    return {"conditions": [{"mach": m, "q": q, "temperature": t} for m, q, t in TABLE2], "points": rows,
            "note": "the paper's Table 2 working conditions at every angle with an identification run at "
                    "that Mach number: the eigen route's per-mode delta at the condition's q (the "
                    "identification is per unit q, so any q comes from the same run) and the free "
                    "responses run there"}


def free_response_dt(rows) -> list:
    """Free responses at one condition, release and predictor that differ in the time step."""
    groups = {}
    for r in rows:
        groups.setdefault((r["mach"], r["alpha"], r["q"], r["release_eta"], r["predictor"]), []).append(r)
    out = []
    for (mach, alpha, q, eta, pred), g in groups.items():
        if len({r["dt_free"] for r in g}) > 1:
            g = sorted(g, key=lambda r: r["dt_free"])
            out.append({"mach": mach, "alpha": alpha, "q": q, "release_eta": eta, "predictor": pred,
                        "dt": [r["dt_free"] for r in g], "run_ids": [r["run_id"] for r in g],
                        "free_delta": [r["free_delta"] for r in g],
                        "free_delta_ci": [[c["delta_ci"] for c in r["calibrated"]] for r in g]})
    return out


def measured_hold_bias(rows) -> list:
    """Free-response pairs at one condition and release that differ only in the predictor:
    mode-1 delta with the held force minus with ``force_linear`` (the same flow, so the same buffet)."""
    out = []
    for h in (r for r in rows if r["predictor"] == "none"):
        for lin in (r for r in rows if r["predictor"] == "force_linear"):
            if (lin["mach"], lin["alpha"], lin["q"], lin["release_eta"]) == (h["mach"], h["alpha"], h["q"],
                                                                           h["release_eta"]):
                out.append({"mach": h["mach"], "alpha": h["alpha"], "q": h["q"],
                            "release_eta": h["release_eta"], "run_ids": [h["run_id"], lin["run_id"]],
                            "mode1_delta_held_force": h["free_delta"][0],
                            "mode1_delta_force_linear": lin["free_delta"][0],
                            "mode1_delta_difference": _f(h["free_delta"][0] - lin["free_delta"][0])})
    return out


def calibration(ident_sweeps, points, n_samples: int) -> dict:
    rows = []
    for (ident, _, st), p in zip(ident_sweeps, points, strict=True):
        system = AeroelasticSystem(st.M, st.C, st.K, ident.model, 800.0)
        f_b, csd = ident.buffet_frequencies_hz, ident.buffet_csd_at(800.0)
        # the studies' release: qdot0_1 = eta0 omega_1 L / s_1 (fsi_core.cases.fairing: release_eta)
        qdot0 = np.zeros(st.n_modes)
        qdot0[0] = FREE_RELEASE_ETA * st.omega[0] * p["length"] / p["mode_scale"][0]
        cal = calibrate_decay(system, f_b, csd, dt=p["dt"], n_steps=int(round(5.0 / p["dt"])), mode=0,
                              etadot0=qdot0, n_samples=n_samples, seed=0)
        rows.append({"mach": p["mach"], "alpha": p["alpha"], **{k: _f(getattr(cal, k)) for k in
                     ("delta_model", "bias", "stderr", "nw_stderr_median", "inflation", "coverage",
                      "coverage_nw")}, "n_samples": n_samples})
    cov = [r["coverage"] for r in rows if r["coverage"] is not None]
    return {"coverage": (float(np.mean(cov)) if cov else None), "points": rows,
            "note": "Monte Carlo of the free-response delta estimator (5 s window after the default "
                    "transient) on the identified system at 800 Pa driven by the buffet measured in the "
                    "same run, mode 1 released as the studies' free responses (release_eta = "
                    f"{FREE_RELEASE_ETA:g}); coverage of the calibrated 2-sigma band on held-out replicates, "
                    "coverage_nw of the naive Newey-West band"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=str(ROOT / "data" / "identification"),
                    help="dataset of identification runs (default: the shipped data/identification)")
    ap.add_argument("--damping", type=float, default=0.0, help="structural damping ratio (0: the paper)")
    ap.add_argument("--also-damping", type=float, nargs="*", default=[0.01],
                    help="further structural damping ratios whose q_f is reported per point "
                         "(default 0.01, a realistic value)")
    ap.add_argument("--calibration-samples", type=int, default=200)
    ap.add_argument("--quick", action="store_true", help="first two runs, 60 calibration samples")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    ds = Dataset(Path(args.dataset))
    runs = ds.runs
    ids = runs[(runs["kind"] == "forced_motion") & (runs["status"] == "completed")]["run_id"].tolist()
    recs = [ds.record(i) for i in ids]
    recs = [r for r in recs if (r.config["run"].get("excitation") or {}).get("signal") == "periodic_multisine"]
    if args.quick:
        recs = recs[:2]
    if not recs:
        print(f"no completed identification runs in {args.dataset}", file=sys.stderr)
        return 2
    points, objs, refused = [], [], []
    for rec in recs:
        try:
            p, o = analyse_record(rec, args.damping, args.also_damping)
        except IdentificationError as exc:  # e.g. coherence too low: reported, not analysed
            refused.append({**record_condition(rec), "run_id": rec.run_id, "identification_error": str(exc)})
            print(f"{rec.run_id}: {exc}", flush=True)
            continue
        points.append(p)
        objs.append(o)
        print(f"Ma {p['mach']} / {p['alpha']:g} deg (dt {p['dt']}, seed {p['seed']}): q_f = {p['q_flutter_pa']} Pa "
              f"{p['q_flutter_ci']}, mode {p['flutter_mode']}, 800 Pa mode-1 {p['damping_at_q']['800']['class']}",
              flush=True)
    singles = {}
    for p, o in zip(points, objs, strict=True):  # one calibration per condition
        singles.setdefault((p["mach"], p["alpha"]), (o, p))
    cal = calibration([o for o, _ in singles.values()], [p for _, p in singles.values()],
                      60 if args.quick else args.calibration_samples)
    bias = [{"mach": p["mach"], "alpha": p["alpha"], "dt": p["dt"],
             "mode1_delta_bias_held_force": p["hold_bias_mode1_800pa"]["zero"],
             "mode1_delta_bias_force_linear": p["hold_bias_mode1_800pa"]["linear"]} for p in points]
    fra = free_response_agreement(_free_records(ds), points, objs,
                                  60 if args.quick else args.calibration_samples)
    payload = {
        "points": points,
        "refused": refused,
        "reproducibility": reproducibility(points),
        "free_response_agreement": fra,
        "coupling_bias": {"points": bias, "note": "mode-1 delta per cycle at 800 Pa of the identified "
                          "system advanced as the weak coupling advances it, minus the exact eigenvalue: "
                          "the held force (the paper's scheme) and the force_linear predictor",
                          "measured": measured_hold_bias(fra["points"])},
        "calibration": cal,
        "dt_study": {**dt_study(points), "free_responses": free_response_dt(fra["points"])},
        "table2": table2(points, fra["points"]),
        "targets": TARGETS,
        "dataset": str(Path(args.dataset).resolve().relative_to(ROOT)) if str(Path(args.dataset).resolve()).startswith(str(ROOT)) else args.dataset,
        "structural_damping": args.damping,
        "q_grid_pa": [float(Q_GRID[0]), float(Q_GRID[-1]), int(Q_GRID.size)],
        "wall_s": time.perf_counter() - t0,
        "wall_s_runs": float(sum(p["wall_s_run"] or 0.0 for p in points)),
    }
    plot_vg([o[1] for o in objs], figure_path("fairing_flutter"), title="fairing, identified aerodynamics",
            labels=[f"Ma {p['mach']} / {p['alpha']:g} deg, dt {p['dt']}, seed {p['seed']}" for p in points])
    path = write_result("fairing_flutter", payload)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
