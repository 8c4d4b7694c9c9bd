"""Validation of the GAF reduced-order models against full-solver runs (issue 7).

Protocol (:mod:`rom.validation`): whole flight conditions (Mach, alpha) are held
out (inside the hull of the others); both families (Volterra, neural) and the
quasi-steady baseline train on the forced-motion runs of the other conditions;
the held-out forced-motion runs give the GAF NRMSE, the held-out free-response
runs are replayed with each ROM (same structure, flight condition, release and
judging window) for the delta error and class agreement; the speed-up is the
full run's wall time over one ROM stability evaluation (and, as
``speedup_batched``, over the per-condition time of a batched evaluation of
64 conditions, as in a stability map or the planner).

Writes ``benchmarks/results/rom_validation.json`` (top-level keys ``volterra``,
``neural``: ``gaf_nrmse``, ``delta_mae``, ``class_agreement``, ``speedup``,
``n_train_runs``, ``n_test_runs``; also ``quasi_steady``, ``dataset``,
``targets``) and plots (predicted vs full GAF histories, ROM vs full q(t) for a
convergent and a divergent case, ROM stability map beside the full-solver
points).

Run on a dataset folder (the shipped reference dataset, or any ``data.Dataset``)::

    python benchmarks/rom_validation.py --dataset PATH

or, until the reference dataset exists, on the synthetic system of
:mod:`rom.synthetic` (clearly labelled; written to the git-ignored
``benchmarks/work/rom_validation_synthetic.json`` and PNGs, so it is never
taken for, or committed as, the real validation)::

    python benchmarks/rom_validation.py --synthetic [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
from _common import figure_path, write_result  # noqa: E402

from rom import ROMStabilityPredictor, modal_model_from_record  # noqa: E402
from rom.validation import (  # noqa: E402
    EIGEN_FAMILY_PARAMS,
    FLUTTER_TARGETS,
    TARGETS,
    flutter_reference,
    flutter_validation,
    synthetic_identification_records,
    dynamic_pressure_check,
    evaluate_family,
    load_records,
    one_per_condition,
    screen_identification,
    split_by_condition,
    synthetic_records_for_validation,
    train_families,
)

NAME = "rom_validation"
#: Synthetic runs go here (git-ignored), never to benchmarks/results.
SYNTHETIC_DIR = Path(__file__).resolve().parent / "work"


def _synthetic_figure(name, suffix=""):
    SYNTHETIC_DIR.mkdir(parents=True, exist_ok=True)
    return SYNTHETIC_DIR / f"{name}{suffix}.png"


def _write_synthetic(name, payload) -> Path:
    import datetime as _dt
    import json

    out = dict(
        payload,
        date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        machine=_common.machine(),
        git_commit=_common.git_commit(),
    )
    SYNTHETIC_DIR.mkdir(parents=True, exist_ok=True)
    path = SYNTHETIC_DIR / f"{name}.json"
    path.write_text(json.dumps(_common._clean(out), indent=1) + "\n")
    return path


def _say(msg):
    print(msg, flush=True)


def _plots(name, results, held, records, models, synthetic, label, q_map, tau_map):
    fig_path = _synthetic_figure if synthetic else figure_path
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fams = [f for f in ("volterra", "neural") if f in results]
    # 1. predicted vs full GAF histories (first held-out forced run, first two modes)
    forced = results[fams[0]]["forced"]
    if forced:
        d0 = forced[0]
        fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
        for i, ax in enumerate(axes):
            ax.plot(d0["t"], d0["true"][:, i], "k-", lw=1.6, label="full solver" + label)
            for f, st in zip(fams, ("--", ":"), strict=True):
                ax.plot(d0["t"], results[f]["forced"][0]["pred"][:, i], st, lw=1.2, label=f)
            ax.set_ylabel(f"GAF mode {i + 1}")
        axes[0].set_title(
            f"held-out forced motion at Mach {d0['condition'][0]:.3g}, "
            f"alpha {d0['condition'][1]:.3g} deg{label}"
        )
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        fig.savefig(fig_path(name, "_gaf"), dpi=110)
        plt.close(fig)
    # 2. ROM vs full q(t): a convergent and a divergent held-out free response
    free = results[fams[0]]["free"]
    if free:
        growth = np.array([np.nanmax(d["delta_full"]) for d in free])
        picks = [int(np.nanargmin(growth)), int(np.nanargmax(growth))]
        fig, axes = plt.subplots(2, 1, figsize=(9, 5.5))
        kinds = ("most convergent", "most divergent" if growth[picks[1]] > 0 else "least damped")
        for ax, k, kind in zip(axes, picks, kinds, strict=True):
            mode = int(np.nanargmax(free[k]["delta_full"]))
            ax.plot(
                free[k]["t_full"],
                free[k]["q_full"][:, mode],
                "k-",
                lw=1.6,
                label="full solver" + label,
            )
            for f, st in zip(fams, ("--", ":"), strict=True):
                dd = results[f]["free"][k]
                ax.plot(
                    dd["t"],
                    dd["q_rom"][:, mode],
                    st,
                    lw=1.2,
                    label=f"{f} (delta {dd['delta_rom'][mode]:+.3f})",
                )
            c = free[k]["condition"]
            ax.set_title(
                f"{kind}: Mach {c[0]:.3g}, alpha {c[1]:.3g}, q {free[k]['q_dyn']:.0f} Pa, "
                f"tau {free[k]['tau']:.2g}, mode {mode + 1} "
                f"(full delta {free[k]['delta_full'][mode]:+.3f})",
                fontsize=9,
            )
            ax.set_ylabel("q")
            ax.legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        fig.savefig(fig_path(name, "_response"), dpi=110)
        plt.close(fig)
    # 3. ROM stability map (max delta over modes) beside the full-solver points
    vol = models["volterra"]
    conds = vol.conditions_
    mach = np.linspace(conds[:, 0].min(), conds[:, 0].max(), 9)
    alpha = np.linspace(conds[:, 1].min(), conds[:, 1].max(), 7)
    struct = next((r for r in records if r.kind == "free_response"), records[0])
    model = synthetic["model"] if synthetic else modal_model_from_record(struct)
    temp = float(struct.config["flight"].get("temperature", 220.0))
    pred = ROMStabilityPredictor(vol, model, temperature=temp)
    M, A = np.meshgrid(mach, alpha, indexing="ij")
    t0 = time.perf_counter()
    dmap = pred.predict_delta(M, A, q_map, tau_map if synthetic else 1.0)[0].max(axis=-1)
    map_s = time.perf_counter() - t0
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True, sharey=True)
    lim = max(0.05, float(np.nanmax(np.abs(dmap))))
    cs = axes[0].contourf(M, A, dmap, levels=np.linspace(-lim, lim, 21), cmap="RdBu_r")
    axes[0].contour(M, A, dmap, levels=[0.0], colors="k")
    axes[0].set_title(
        f"Volterra ROM{label}: max delta, q {q_map:.0f} Pa, tau {tau_map:g}\n"
        f"({M.size} conditions in {map_s:.1f} s; x: held-out conditions)",
        fontsize=8,
    )
    pts = [
        (
            r.config["flight"]["mach"],
            r.config["flight"]["alpha_deg"],
            np.nanmax(r.summary.get("delta", [np.nan])),
        )
        for r in records
        if r.kind == "free_response"
        and abs(float(r.config["flight"]["q_dyn"]) - q_map) < 1e-6
        and abs(float((r.config.get("structure") or {}).get("tau", 1.0)) - tau_map) < 1e-9
    ]
    if synthetic:
        ex = np.array(
            [
                [
                    synthetic["aero"]
                    .exact_delta(
                        synthetic["scaled"],
                        mach=m,
                        alpha_deg=a,
                        q_dyn=q_map,
                        velocity=synthetic["velocity"](m, q_map),
                    )
                    .max()
                    for a in alpha
                ]
                for m in mach
            ]
        )
        axes[1].contourf(M, A, ex, levels=np.linspace(-lim, lim, 21), cmap="RdBu_r")
        axes[1].contour(M, A, ex, levels=[0.0], colors="k")
        axes[1].set_title(
            "exact synthetic system (eigenvalues)\n+ its free-response runs (dots)" + label,
            fontsize=8,
        )
    else:
        axes[1].set_title(
            f"full-solver free-response runs (max delta), q {q_map:.0f} Pa", fontsize=8
        )
    if pts:
        p = np.array(pts, dtype=float)
        axes[1].scatter(
            p[:, 0], p[:, 1], c=p[:, 2], cmap="RdBu_r", vmin=-lim, vmax=lim, edgecolors="k", s=60
        )
    for h in held:
        axes[0].plot(h[0], h[1], "kx")
    for ax in axes:
        ax.set_xlabel("Mach")
    axes[0].set_ylabel("alpha [deg]")
    fig.colorbar(cs, ax=axes, label="max delta per cycle")
    fig.savefig(fig_path(name, "_map"), dpi=110)
    plt.close(fig)
    return map_s


def _is_identification(rec) -> bool:
    ex = ((rec.config.get("run") or {}).get("excitation")) or {}
    return rec.kind == "forced_motion" and ex.get("signal") == "periodic_multisine"


def eigen_route(records, train, test_forced, test_free, *, size, synthetic, q_damping=800.0,
                damping=None):
    """Issue 13: every family's stability answer through the eigen route, on held-out conditions.

    The parametric model (rom.parametric), the Volterra and quasi-steady families (per-condition
    GCV) are trained on the training identification runs; each held-out identification run,
    identified on its own, is the reference; the q_f map over the dataset's forced conditions
    (and, for the speed-up, the full-solver runs it replaces: one identification run per point)."""
    from rom.parametric import ParametricAero, ParametricFlutterBoundary
    from rom.volterra import QuasiSteadyGAF, VolterraGAF

    train_id, refused = screen_identification([r for r in train if _is_identification(r)])
    test_id, refused_test = screen_identification([r for r in test_forced if _is_identification(r)])
    refused += refused_test
    train_id, repeats = one_per_condition(train_id)
    test_id, repeats_test = one_per_condition(test_id)
    refused += repeats + repeats_test
    for r in refused:
        _say(f"eigen route: run {r['run_id']} left out: {r['reason']}")
    if not train_id or not test_id:
        _say("eigen route: no periodic-multisine identification runs in the split; skipped")
        return None
    hp = EIGEN_FAMILY_PARAMS[size]
    t0 = time.perf_counter()
    fams = {"parametric_aero": ParametricAero(**hp["parametric_aero"]).fit(train_id)}
    fit_s = {"parametric_aero": time.perf_counter() - t0}
    for name, cls in (("volterra", VolterraGAF), ("quasi_steady", QuasiSteadyGAF)):
        t0 = time.perf_counter()
        fams[name] = cls(**hp[name]).fit(train_id)
        fit_s[name] = time.perf_counter() - t0
        _say(f"eigen route: {name} fitted in {fit_s[name]:.1f} s")
    model = modal_model_from_record(train_id[0])
    ref = flutter_reference(test_id, identify={"n_replicates": 50 if size == "default" else 20})
    q = np.geomspace(50.0, 20000.0, 40)
    truth = None
    if synthetic:
        from rom.synthetic import SyntheticAero, synthetic_shell

        sh = synthetic_shell()
        aero = SyntheticAero(sh)
        sel = sh.model.select(range(model.n_modes))

        def truth(m, a, v):
            return aero.statespace(m, a, sel, v)

    res = flutter_validation(fams, ref, model, q, free_records=test_free, q_damping=q_damping,
                             damping_ratios=damping, truth=truth, progress=_say)
    for name in res:
        res[name]["fit_s"] = fit_s[name]
        res[name]["meets_target"] = bool(
            res[name]["q_flutter_rel_error"] <= FLUTTER_TARGETS["q_flutter_rel_error"]
            and (name == "quasi_steady" or res[name]["beats_quasi_steady"]))
    # the q_f map of the parametric model over every forced condition of the dataset, with its
    # per-mode interval, against the full-solver identification runs it replaces
    pa = fams["parametric_aero"]
    conds = sorted({(float(r.config["flight"]["mach"]), float(r.config["flight"]["alpha_deg"]))
                    for r in records if _is_identification(r)})
    inside = [c for c in conds if pa.hull_.contains(c[0], c[1])]
    bnd = ParametricFlutterBoundary(pa, model, q, structural_damping=(
        0.0 if damping is None else float(damping)))
    from fsi_core.config import ConfigError

    t0 = time.perf_counter()
    pts, map_failed = [], []
    for c in inside:
        try:
            pts.append(dict(mach=c[0], alpha=c[1], **{k: np.asarray(v).tolist() for k, v in
                                                      bnd.point(c[0], c[1]).items()}))
        except ConfigError as exc:  # e.g. the interpolated apparent mass makes M - q D2 indefinite
            map_failed.append({"mach": c[0], "alpha": c[1], "reason": str(exc)})
    map_s = time.perf_counter() - t0
    from fsi_core.analysis.flutter import eigen_sweep

    st = bnd_structure(model, damping)
    t0 = time.perf_counter()
    failed_c = {(f["mach"], f["alpha"]) for f in map_failed}
    for c in inside:  # nominal only: one eigen sweep per point
        if c not in failed_c:
            eigen_sweep(st, pa.statespace(c[0], c[1]), q)
    map_nominal_s = time.perf_counter() - t0
    walls = [float(r.summary.get("wall_s", np.nan)) for r in records if _is_identification(r)]
    full = float(np.nanmedian(walls)) * len(inside)
    return {
        "families": res,
        "held_out": [[r["mach"], r["alpha_deg"]] for r in ref],
        "refused_identification": refused,
        "q_range_pa": [float(q[0]), float(q[-1])],
        "structural_damping": "the runs' own" if damping is None else float(damping),
        "q_damping_pa": q_damping,
        "parametric": {"poles_reduced": pa.fit_report_["common_poles"]["poles_reduced"],
                       "n_poles": pa.fit_report_["common_poles"]["n_poles"],
                       "interpolation": pa.interpolation_,
                       "loco_frf": {k: v["mean"] for k, v in pa.loco_.items()},
                       "loco_q_flutter": pa.flutter_loco(model, q)},
        "map": {"n_points": len(inside), "rom_s": map_s, "rom_nominal_s": map_nominal_s,
                "full_solver_s": full,
                "speedup": full / map_s if map_s > 0 else float("nan"),
                "speedup_nominal": full / map_nominal_s if map_nominal_s > 0 else float("nan"),
                "points": pts,
                "failed": map_failed,
                "note": ("full_solver_s = median identification-run wall time x points (one run "
                         "per (Mach, alpha) gives q_f there; q and tau come free)"
                         + ("; SYNTHETIC: the 'full solver' is rom.synthetic, so the speed-up "
                            "is not that over CFD" if synthetic else ""))},
    }


def bnd_structure(model, damping):
    from rom.parametric import _structure

    return _structure(model, 1.0, damping)


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--dataset", type=Path, help="dataset folder (data.Dataset)")
    src.add_argument(
        "--synthetic", action="store_true", help="use the synthetic system (labelled as such)"
    )
    ap.add_argument("--quick", action="store_true", help="smaller models (and synthetic grid)")
    ap.add_argument("--held-out-fraction", type=float, default=0.25)
    ap.add_argument(
        "--gaf-holdout",
        type=int,
        default=1,
        help="forced-motion conditions held out for the GAF error when the free responses "
        "have conditions of their own (the reference dataset)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--damping", type=float, default=None,
                    help="structural damping ratio of the eigen route (default: the runs' own)")
    ap.add_argument("--eigen-only", action="store_true",
                    help="only the eigen-route validation (issue 13), not the free-response replay")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    label = " [SYNTHETIC]" if args.synthetic else ""
    synthetic = None
    if args.synthetic:
        _say(
            "SYNTHETIC validation: the 'full solver' is the known system of rom.synthetic, not CFD."
        )
        records = synthetic_identification_records(quick=args.quick, seed=args.seed,
                                                   progress=_say)
        from fsi_core.structure.thickness import scale_thickness
        from rom.scaling import flight_reference
        from rom.synthetic import SyntheticAero, synthetic_shell

        sh = synthetic_shell()
        synthetic = {
            "aero": SyntheticAero(sh),
            "model": sh.model,
            "scaled": scale_thickness(sh.model, 1.0),
            "velocity": lambda m, q: flight_reference(
                m, q, 220.0, length=sh.length, area=sh.ref_area
            )["velocity"],
        }
        name = NAME + "_synthetic"
        dataset = {
            "synthetic": True,
            "source": "rom.synthetic (dimensional panel aerodynamics)",
            "n_runs": len(records),
        }
    else:
        records = load_records(args.dataset)
        name = NAME
        dataset = {"synthetic": False, "path": str(args.dataset), "n_runs": len(records)}
    train, test_forced, test_free, held = split_by_condition(
        records, held_out_fraction=args.held_out_fraction, seed=args.seed,
        gaf_holdout=args.gaf_holdout,
    )
    _say(
        f"{len(records)} runs; held-out conditions {held}; "
        f"{len(train)} training forced-motion runs, "
        f"{len(test_forced)} + {len(test_free)} test runs (forced + free response){label}"
    )
    size = "quick" if args.quick else "default"
    eigen = eigen_route(records, train, test_forced, test_free, size=size,
                        synthetic=bool(args.synthetic), damping=args.damping)
    if eigen is not None:
        _say(f"{'family':<16}{'q_f err':>9}{'max':>8}{'d1 MAE':>9}{'FRF err':>9}{'class':>7}"
             f"{'beats QS':>9}")
        for fam, r in eigen["families"].items():
            _say(f"{fam:<16}{r['q_flutter_rel_error']:>9.4f}{r['q_flutter_rel_error_max']:>8.3f}"
                 f"{r['mode1_damping_mae']:>9.4f}{r['frf_rel_error']:>9.4f}"
                 f"{r['class_agreement_decisive']:>7.2f}{str(r['beats_quasi_steady']):>9}")
        mp = eigen["map"]
        _say(f"q_f map: {mp['n_points']} points in {mp['rom_s']:.1f} s with intervals "
             f"({mp['rom_nominal_s']:.2f} s nominal); full-solver runs replaced "
             f"{mp['full_solver_s']:.3g} s: speed-up {mp['speedup']:.3g} ({mp['speedup_nominal']:.3g})")
    if args.eigen_only:
        payload = {"eigen_route": eigen, "dataset": dataset, "flutter_targets": FLUTTER_TARGETS,
                   "held_out_conditions": [list(h) for h in held],
                   "wall_s": time.perf_counter() - t_start}
        path = _write_synthetic(name, payload) if args.synthetic else write_result(name, payload)
        _say(f"wrote {path}")
        return payload
    fitted = train_families(
        train, size=size, families=("volterra", "neural", "quasi_steady"), progress=_say
    )
    models = {k: v[0] for k, v in fitted.items()}
    results = {}
    for fam, model in models.items():
        results[fam] = evaluate_family(model, test_forced, test_free)
        results[fam]["metrics"]["fit_s"] = fitted[fam][1]
    free_q = [float(r.config["flight"]["q_dyn"]) for r in records if r.kind == "free_response"]
    q_map = float(max(set(free_q), key=free_q.count)) if free_q else 800.0
    map_s = _plots(name, results, held, records, models, synthetic, label, q_map=q_map, tau_map=1.0)
    payload = {fam: results[fam]["metrics"] for fam in ("volterra", "neural", "quasi_steady")}
    if eigen is not None:
        # issue 13's keys per family (the eigen route; neural: no linearisation yet)
        for fam, r in eigen["families"].items():
            payload.setdefault(fam, {})
            for k in ("q_flutter_rel_error", "q_flutter_rel_error_max", "mode1_damping_mae",
                      "beats_quasi_steady", "class_agreement_decisive", "n_decisive",
                      "frf_rel_error", "meets_target"):
                payload[fam][k] = r[k]
        payload["eigen_route"] = eigen
        payload["flutter_targets"] = FLUTTER_TARGETS
    # batched evaluation (as in a stability map or the planner): wall time per condition
    free = [r for r in records if r.kind == "free_response"]
    if free:
        struct = modal_model_from_record(free[0])
        conds = np.array(
            [
                [
                    r.config["flight"]["mach"],
                    r.config["flight"]["alpha_deg"],
                    r.config["flight"]["q_dyn"],
                ]
                for r in free
            ]
        )
        reps = max(1, 64 // conds.shape[0])
        batch = np.repeat(conds, reps, axis=0)
        temp = float(free[0].config["flight"].get("temperature", 220.0))
        for fam in ("volterra", "neural", "quasi_steady"):
            pred = ROMStabilityPredictor(
                models[fam],
                struct,
                temperature=temp,
                duration=float(free[0].histories["t"][-1]),
                dt=float(np.diff(free[0].histories["t"][:2])[0]),
            )
            t0 = time.perf_counter()
            pred.predict_delta(batch[:, 0], batch[:, 1], batch[:, 2], 1.0)
            per = (time.perf_counter() - t0) / batch.shape[0]
            r = payload[fam]
            r["rom_eval_batched_s"] = per
            r["speedup_batched"] = (
                r["full_wall_s"] / per if np.isfinite(r["full_wall_s"]) else float("nan")
            )
    scaling = dynamic_pressure_check(records, models)
    # per held-out free response: full-solver and ROM delta / class per mode
    fams = ("volterra", "neural", "quasi_steady")
    free_table = [
        {
            "run_id": d["run_id"],
            "mach": d["condition"][0],
            "alpha_deg": d["condition"][1],
            "q_dyn": d["q_dyn"],
            "tau": d["tau"],
            "delta_full": d["delta_full"],
            "class_full": d["class_full"],
            **{
                f: {"delta": results[f]["free"][k]["delta_rom"],
                    "class": results[f]["free"][k]["class_rom"]}
                for f in fams
            },
        }
        for k, d in enumerate(results["volterra"]["free"])
    ]
    payload.update(
        {
            "dynamic_pressure_scaling": scaling,
            "free_responses": free_table,
            "n_forced_runs": sum(r.kind == "forced_motion" for r in records),
            "n_free_runs": sum(r.kind == "free_response" for r in records),
            "dataset": dataset,
            "held_out_conditions": [list(h) for h in held],
            "targets": TARGETS,
            "map_wall_s": map_s,
            "wall_s": time.perf_counter() - t_start,
            "notes": (
                "SYNTHETIC data: the 'full solver' is rom.synthetic; speedup compares with that "
                "system, not with CFD."
                if args.synthetic
                else "full-solver dataset"
            ),
        }
    )
    path = _write_synthetic(name, payload) if args.synthetic else write_result(name, payload)
    _say(
        f"\nvalidation{label} (targets: delta_mae <= {TARGETS['delta_mae']}, class agreement >= "
        f"{TARGETS['class_agreement']:.0%}, speedup >= {TARGETS['speedup']:.0e})"
    )
    _say(
        f"{'family':<14}{'gaf_nrmse':>10}{'fluct.':>9}{'delta_mae':>11}{'class':>8}{'speedup':>10}"
        f"{'batched':>9}{'train':>7}{'test':>6}{'fit s':>8}"
    )
    for fam in ("volterra", "neural", "quasi_steady"):
        r = payload[fam]
        _say(
            f"{fam:<14}{r['gaf_nrmse']:>10.4f}{r['gaf_nrmse_fluctuating']:>9.4f}{r['delta_mae']:>11.4f}"
            f"{r['class_agreement']:>8.1%}{r['speedup']:>10.3g}"
            f"{r.get('speedup_batched', np.nan):>9.3g}{r['n_train_runs']:>7d}{r['n_test_runs']:>6d}"
            f"{r['fit_s']:>8.1f}"
        )
    for e in scaling:
        c = e["collapse"]
        _say(
            f"dynamic-pressure scaling at Mach {e['condition'][0]:g}, alpha {e['condition'][1]:g}: "
            f"q {e['q_dyn'][0]:g} vs {e['q_dyn'][1]:g} Pa: full-solver coefficient NRMSE "
            f"{c['coeff_nrmse']:.4f} (input mismatch {c['eta_mismatch']:.2e}, static offset "
            f"{c['mean_offset']:.4f}); ROM GAF NRMSE at the two q: "
            + ", ".join(
                f"{f} {v['gaf_nrmse'][0]:.3f} / {v['gaf_nrmse'][1]:.3f}"
                f"{' (in training)' if all(v['in_training']) else ''}"
                for f, v in e["models"].items()
            )
        )
    _say(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
