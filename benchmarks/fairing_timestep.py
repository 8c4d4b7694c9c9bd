"""Time step and inner convergence of the fairing's identified aerodynamics (issue 12).

The identification run (:func:`fsi_core.cases.fairing.studies.identification_run`)
at ``TIMESTEP_POINTS`` is repeated at the time steps and inner-iteration caps of
``TIMESTEP_VARIANTS`` (study ``flutter_timestep``). Each run is analysed on the
eigen route (mode-1 decay rate per cycle and frequency at 800 Pa with their
intervals, q_f). A variant *holds* when its mode-1 decay rate and frequency lie
inside its reference's intervals. Two axes: the time step at the default
inner-iteration cap (reference: the smallest step) and the inner solve at the
default step (inner-iteration caps and solvers; reference: the most converged
inner solve, the largest median residual drop per step). The recommended
identification step is the largest step that holds on the first axis; the study
is converged only if that step exists and the default inner cap holds on the
second axis.

Also reported per run: the fraction of physical steps that hit the inner cap,
the median residual drop per step, and the residual drop reached by the steady
start at release.

    python benchmarks/fairing_timestep.py --run     # run what is missing (resumable), then analyse

Runs go to the studies' working dataset (``runs/fairing_studies`` or
``$FAIRING_STUDY_DATASET``; ``--dataset`` for another). Writes
``benchmarks/results/fairing_timestep.json`` (keys ``variants``, ``reference``,
``holds``, ``recommended_dt_s``, ``dt_axis_by_solver``,
``inner_converged``, ``converged``, ``missing``,
``cost``) and
``fairing_timestep.png``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import figure_path, write_result  # noqa: E402
from fairing_studies import study_dataset  # noqa: E402

from data import Dataset, study  # noqa: E402
from data.schema import run_id_for  # noqa: E402
from data.spec import load_spec  # noqa: E402
from fsi_core.analysis.frf import IdentificationError  # noqa: E402
from fsi_core.cases.fairing import studies  # noqa: E402
from fsi_core.cases.fairing.flutter import analyse_record  # noqa: E402

NAME = "fairing_timestep"
STUDY = "flutter_timestep"


def _inside(v, ci) -> bool | None:
    if v is None or ci is None or None in ci:
        return None
    return bool(ci[0] <= v <= ci[1])


def _against(r, ref) -> dict:
    hd = _inside(r["mode1_delta_800"], ref["mode1_delta_ci_800"])
    hf = _inside(r["mode1_frequency_hz_800"], ref["mode1_frequency_ci_800"])
    return {
        "dt_s": r["dt_s"],
        "inner_iterations": r["inner_iterations"],
        "inner_solver": r["inner_solver"],
        "median_residual_drop": r["median_residual_drop"],
        "delta_change": r["mode1_delta_800"] - ref["mode1_delta_800"],
        "frequency_change_hz": r["mode1_frequency_hz_800"] - ref["mode1_frequency_hz_800"],
        "delta_inside_reference_ci": hd,
        "frequency_inside_reference_ci": hf,
        "holds": bool(hd and hf),
    }


def _ref(r):
    keys = ("dt_s", "inner_iterations", "inner_solver", "median_residual_drop", "run_id")
    return None if r is None else {k: r[k] for k in keys}


def analyse(ds, cfgs) -> tuple[list, list]:
    runs = ds.runs
    done = set(runs[runs["status"] == "completed"]["run_id"])
    status = dict(zip(runs["run_id"], runs["status"], strict=True))
    reason = dict(zip(runs["run_id"], runs["reason"], strict=True))
    rows, missing = [], []
    for cfg in cfgs:
        rid = run_id_for(cfg)
        dt = float(cfg["run"]["dt"])
        inner = int(cfg["solver"]["time"]["inner_iterations"])
        solver = cfg["solver"]["time"]["inner_solver"]
        base = {
            "mach": cfg["flight"]["mach"],
            "alpha": cfg["flight"]["alpha_deg"],
            "dt_s": dt,
            "inner_iterations": inner,
            "inner_solver": solver,
            "run_id": rid,
        }
        if rid not in done:
            if rid in status:  # ran and ended otherwise (e.g. numerical_failure): a result
                rows.append({**base, "status": status[rid], "reason": reason[rid]})
            else:
                missing.append(base)
            continue
        rec = ds.record(rid)
        try:
            p, _ = analyse_record(rec, 0.0, (0.01,))
        except IdentificationError as exc:
            rows.append({**base, "identification_error": str(exc)})
            continue
        d = p["damping_at_q"]["800"]
        s = rec.summary
        ic = s.get("inner_convergence") or {}
        rows.append(
            {
                **base,
                "mode1_delta_800": d["delta"][0],
                "mode1_delta_ci_800": (d["delta_ci"] or [None])[0],
                "mode1_frequency_hz_800": d["frequency_hz"][0],
                "mode1_frequency_ci_800": (d["frequency_ci"] or [None])[0],
                "mode1_class_800": (d["class"] or [None])[0],
                "delta_800_all_modes": d["delta"],
                "q_flutter_pa": p["q_flutter_pa"],
                "q_flutter_ci": p["q_flutter_ci"],
                "flutter_status": p["flutter_status"],
                "q_flutter_1pct": p["q_flutter_by_damping"]["0.01"],
                "coherence_min": p["coherence_min"],
                "capped_fraction": ic.get("capped_fraction"),
                "median_residual_drop": ic.get("median_residual_drop"),
                "steady_start": s.get("steady"),
                "wall_s_run": p["wall_s_run"],
                "cpu_s_run": s.get("cpu_s"),
            }
        )
    return rows, missing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--dataset", default=None, help="working dataset (default: the studies' dataset)"
    )
    ap.add_argument("--run", action="store_true", help="run the missing runs first (resumable)")
    ap.add_argument("--n-workers", type=int, default=2)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    dataset = Path(args.dataset) if args.dataset else study_dataset()
    spec = studies.flutter_specs()[STUDY]
    if args.run:
        study.run_studies(
            {STUDY: spec}, [STUDY], dataset, backend="local", n_workers=args.n_workers
        )
    if not (dataset / "dataset.json").exists():
        print(f"{dataset}: no dataset yet; run with --run", file=sys.stderr)
        return 2
    ds = Dataset(dataset)
    cfgs = load_spec(spec).expand()
    base_time = load_spec(studies.flutter_specs()["flutter_map"]).expand()[0]["solver"]["time"]
    default_inner = int(base_time["inner_iterations"])
    default_solver = base_time["inner_solver"]
    rows, missing = analyse(ds, cfgs)
    ok = [r for r in rows if "mode1_delta_800" in r]
    default_dt = float(load_spec(studies.flutter_specs()["flutter_map"]).expand()[0]["run"]["dt"])

    # two axes: the step at the default inner cap, the inner cap at the default step
    def is_default(r):
        return r["inner_iterations"] == default_inner and r["inner_solver"] == default_solver

    def dt_axis(solver):
        """The step axis of one inner solver at the default cap: reference, holds, passing."""
        on = [
            r for r in ok
            if r["inner_iterations"] == default_inner and r["inner_solver"] == solver
        ]
        ref = min(on, key=lambda r: r["dt_s"]) if on else None
        held = [_against(r, ref) for r in on if r is not ref]
        return on, ref, held, [h["dt_s"] for h in held if h["holds"]]

    # the step axis of every inner solver run at more than one step (the default's is the headline)
    by_solver = {}
    for solver in sorted({r["inner_solver"] for r in ok}):
        on, ref, held, ok_dt = dt_axis(solver)
        if len(on) < 2:
            continue
        by_solver[solver] = {
            "reference": _ref(ref),
            "holds": held,
            "recommended_dt_s": max(ok_dt) if ok_dt else ref["dt_s"],
            "coarser_step_holds": bool(ok_dt),
        }
    on_dt, ref_dt, _, _ = dt_axis(default_solver)
    on_inner = [r for r in ok if abs(r["dt_s"] - default_dt) < 1e-12]
    # the inner axis' reference: the most converged inner solve (largest median drop per step)
    ref_inner = (
        max(on_inner, key=lambda r: r["median_residual_drop"] or -math.inf) if on_inner else None
    )
    holds_dt = [_against(r, ref_dt) for r in on_dt if r is not ref_dt]
    holds_inner = [_against(r, ref_inner) for r in on_inner if r is not ref_inner]
    passing = [h["dt_s"] for h in holds_dt if h["holds"]]
    rec_dt = max(passing) if passing else (None if ref_dt is None else ref_dt["dt_s"])
    default_run = [
        h
        for h, r in zip(holds_inner, [r for r in on_inner if r is not ref_inner], strict=True)
        if is_default(r)
    ]
    inner_converged = bool(default_run and default_run[0]["holds"])
    converged = bool(passing) and inner_converged
    notes = []
    if not passing:
        notes.append(
            "no coarser step holds against the finest at the default inner cap: the "
            "recommended step is the finest run, not shown to be converged"
        )
    if not inner_converged:
        notes.append(
            f"at dt {default_dt:g} s the default {default_inner} inner iterations do not "
            "hold against the most converged inner solve: the inner solve is not converged, "
            "so no step is converged at that cap"
        )
    cpu = [r["cpu_s_run"] for r in ok if r.get("cpu_s_run")]
    payload = {
        "variants": rows,
        "reference": {"dt_axis": _ref(ref_dt), "inner_axis": _ref(ref_inner)},
        "holds": {"dt_axis": holds_dt, "inner_axis": holds_inner},
        "recommended_dt_s": rec_dt,
        "dt_axis_by_solver": by_solver,
        "inner_converged": inner_converged,
        "converged": converged,
        "default_dt_s": default_dt,
        "default_inner_iterations": default_inner,
        "criterion": (
            "a variant holds when its mode-1 decay rate and frequency at 800 Pa lie inside the "
            "reference's 95 % intervals; dt axis (default inner cap): reference = the smallest "
            "step; inner axis (default step): reference = the most converged inner solve "
            "(largest median residual drop per step); dt_axis_by_solver repeats the dt axis for "
            "every inner solver run at two or more steps; recommended "
            "= the largest step that holds on the dt axis; converged = such a step exists and "
            "the default inner cap holds on the inner axis"
        ),
        "note": "; ".join(notes) or None,
        "missing": missing,
        "cost": {
            "runs_analysed": len(ok),
            "cpu_s_runs": float(sum(cpu)),
            "wall_s_runs": float(sum(r["wall_s_run"] or 0.0 for r in ok)),
            "note": "wall_s_runs sums each run's own wall time (two runs shared the 2 cores)",
        },
        "dataset": str(dataset),
        "wall_s": time.perf_counter() - t0,
    }
    if ok:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for r in ok:
            lab = f"dt {r['dt_s']:g} s, {r['inner_solver']} {r['inner_iterations']}"
            for ax, v, ci in (
                (axes[0], "mode1_delta_800", "mode1_delta_ci_800"),
                (axes[1], "mode1_frequency_hz_800", "mode1_frequency_ci_800"),
            ):
                y, c = r[v], r[ci]
                err = None if c is None or None in c else [[y - c[0]], [c[1] - y]]
                ax.errorbar(
                    [r["dt_s"]],
                    [y],
                    yerr=err,
                    marker="o" if is_default(r) else "s",
                    capsize=3,
                    label=lab,
                )
        axes[0].set_ylabel("mode-1 decay rate per cycle at 800 Pa")
        axes[1].set_ylabel("mode-1 frequency at 800 Pa [Hz]")
        for ax in axes:
            ax.set_xscale("log")
            ax.set_xlabel("time step [s]")
            ax.legend(fontsize=7)
        fig.suptitle(f"fairing identification, Ma {ok[0]['mach']} / {ok[0]['alpha']:g} deg")
        fig.tight_layout()
        fig.savefig(figure_path(NAME), dpi=110)
        plt.close(fig)
    path = write_result(NAME, payload)
    for r in ok:
        print(
            f"dt {r['dt_s']:<7g} {r['inner_solver']} {r['inner_iterations']:>3}: "
            f"delta1 {r['mode1_delta_800']:+.4f} "
            f"{r['mode1_delta_ci_800']}  f1 {r['mode1_frequency_hz_800']:.4f} Hz "
            f"{r['mode1_frequency_ci_800']}  capped {r['capped_fraction']}"
        )
    for r in rows:
        if "status" in r:
            print(
                f"dt {r['dt_s']:<7g} inner {r['inner_iterations']:>3}: "
                f"{r['status']}: {r['reason'][:160]}"
            )
    print(f"recommended dt {rec_dt} (converged {converged}); missing {len(missing)}; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
