"""Speed of a ROM stability prediction against the full-solver run it replaces (issue 7).

What is timed (after a warm-up call, so numba compilation is excluded and
reported separately as ``first_call_s``):

* ``single``: one :meth:`rom.ROMStabilityPredictor.predict_delta` call for one
  flight condition (ROM-coupled march of the run's length and step, then the
  decay analysis of every mode and ensemble member), repeated; median wall and
  CPU seconds;
* ``batched``: a dense stability map (Mach x alpha x q x tau grid) in one call;
  seconds per condition (median of repeats), and how the time splits between
  the fused march and the batched decay analysis;
* the full solver's cost per run, from the run records of the dataset
  (``summary["cpu_s"]`` where recorded, else ``summary["wall_s"]``; which one
  is stated), median over completed runs;
* ``speedup`` = full-solver CPU seconds per run (median over the runs that
  record them) / ROM CPU seconds per condition, like for like on a shared
  machine; ``speedup_wall`` the same with wall seconds on both sides (the
  issue's definition; inflated on both sides when the machine is
  oversubscribed); single call and batched, against issue 7's target 1e4;
* ``decay_fast_vs_reference``: the compiled decay analysis
  (:func:`fsi_core.analysis.decay_rate`) against the original SciPy one
  (:func:`fsi_core.analysis._reference.decay_rate_reference`) on the ROM's own
  responses: CPU-time ratio and the largest |delta difference|.

The models are fitted on the dataset's completed forced-motion runs with the
validation hyper-parameters (:data:`rom.validation.FAMILY_PARAMS`), or loaded
with ``--models DIR`` (files written by ``examples/train_rom.py``).

Run::

    python benchmarks/rom_speed.py --dataset PATH [--models DIR] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_result  # noqa: E402

from fsi_core.analysis import decay_rate  # noqa: E402
from fsi_core.analysis._reference import decay_rate_reference  # noqa: E402
from rom import ROMStabilityPredictor, load_model, modal_model_from_record  # noqa: E402
from rom.coupled import judge_histories, simulate_rom  # noqa: E402
from rom.validation import TARGETS, load_records, train_families  # noqa: E402

NAME = "rom_speed"
FAMILIES = ("volterra", "neural")


def _timed(fn, repeats: int) -> dict:
    """Median wall and CPU seconds of ``fn()`` over ``repeats`` calls."""
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return {"wall_s": float(np.median(wall)), "cpu_s": float(np.median(cpu)), "repeats": repeats}


def full_solver_cost(records) -> dict:
    """Median cost of a completed full-solver run, per kind and overall (CPU s where recorded)."""
    rows = []
    for r in records:
        if r.status != "completed":
            continue
        s = r.summary
        rows.append((r.kind, s.get("cpu_s"), s.get("wall_s")))
    out = {}
    for kind in sorted({k for k, _, _ in rows}) + ["all"]:
        sel = [row for row in rows if kind in ("all", row[0])]
        cpu = [float(c) for _, c, _ in sel if c is not None]
        wall = [float(w) for _, _, w in sel if w is not None]
        out[kind] = {
            "n_runs": len(sel),
            "n_with_cpu_s": len(cpu),
            "cpu_s": float(np.median(cpu)) if cpu else None,
            "wall_s": float(np.median(wall)) if wall else None,
        }
    return out


def _models(args, records):
    if args.models is not None:
        return {f: load_model(next(args.models.glob(f"{f}.*"))) for f in FAMILIES}
    train = [r for r in records if r.kind == "forced_motion" and r.status == "completed"]
    size = "quick" if args.quick else "default"
    return {f: m for f, (m, _) in train_families(train, size=size, families=FAMILIES).items()}


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--dataset", type=Path, required=True, help="dataset folder (data.Dataset)")
    ap.add_argument("--models", type=Path, help="folder with volterra.* and neural.* model files")
    ap.add_argument("--quick", action="store_true", help="fewer repeats, smaller map and models")
    args = ap.parse_args(argv)
    records = load_records(args.dataset)
    if not records:
        raise SystemExit(f"{args.dataset}: no completed runs")
    full = full_solver_cost(records)
    per_run = full["all"]
    full_cpu, full_wall = per_run["cpu_s"], per_run["wall_s"]
    models = _models(args, records)
    # the structure and time grid of a full-solver run (a free response where there is one)
    struct_rec = next((r for r in records if r.kind == "free_response"), records[0])
    structure = modal_model_from_record(struct_rec)
    t_rec = np.asarray(struct_rec.histories["t"], dtype=float)
    duration, dt = float(t_rec[-1] - t_rec[0]), float(t_rec[1] - t_rec[0])
    temp = float(struct_rec.config["flight"].get("temperature", 220.0))
    conds = np.array([[r.config["flight"]["mach"], r.config["flight"]["alpha_deg"]] for r in records])
    mach_ax = np.linspace(conds[:, 0].min(), conds[:, 0].max(), 4 if args.quick else 8)
    alpha_ax = np.linspace(conds[:, 1].min(), conds[:, 1].max(), 4 if args.quick else 7)
    q_ax = np.array([500.0, 800.0, 1200.0])
    tau_ax = np.array([1.0]) if args.quick else np.array([0.8, 1.0, 1.3])
    grid = np.meshgrid(mach_ax, alpha_ax, q_ax, tau_ax, indexing="ij")
    n_map = grid[0].size
    centre = (float(np.median(mach_ax)), float(np.median(alpha_ax)), 800.0, 1.0)
    reps_single = 5 if args.quick else 15
    reps_map = 1 if args.quick else 3
    out = {}
    for fam, rom in models.items():
        pred = ROMStabilityPredictor(rom, structure, temperature=temp, duration=duration, dt=dt)
        w0 = time.perf_counter()
        pred.predict_delta(*centre)
        first = time.perf_counter() - w0
        single = _timed(lambda p=pred: p.predict_delta(*centre), reps_single)
        batched = _timed(lambda p=pred: p.predict_delta(*grid), reps_map)
        per_cond = {k: batched[k] / n_map for k in ("wall_s", "cpu_s")}
        # split of a batch: fused march vs batched decay analysis (one batch of the map)
        B = min(pred.batch_size, n_map)
        sel = [g.ravel()[:B] for g in grid]
        res = {}

        def march(sel=sel, rom=rom, res=res):
            res["r"] = simulate_rom(
                rom, structure, mach=sel[0], alpha_deg=sel[1], q_dyn=sel[2], temperature=temp,
                tau=sel[3], t=pred.time, record=("q",),
            )

        t_march = _timed(march, reps_map)
        r = res["r"]
        K, nb, m = r.q.shape[1:]
        qh = r.q.reshape(pred.time.shape[0], K * nb, m)
        t_judge = _timed(
            lambda: judge_histories(pred.time, qh, n_valid=r.n_valid.reshape(-1),
                                    tripped=r.tripped.reshape(-1, m),
                                    options=pred.decay_options), reps_map)
        # fast vs reference decay analysis on the ROM's responses (completed rows only)
        ok = np.flatnonzero(r.n_valid.reshape(-1) == pred.time.shape[0])[: (8 if args.quick else 32)]
        sig = [qh[:, j, i] for j in ok for i in range(m)]
        opts = pred.decay_options
        d_fast, d_ref, c_fast, c_ref = [], [], 0.0, 0.0
        for x in sig:
            for fn, dl in ((decay_rate, d_fast), (decay_rate_reference, d_ref)):
                c0 = time.process_time()
                try:
                    dl.append(fn(pred.time, x, options=opts).delta)
                except Exception as exc:  # AnalysisError: both must refuse the same signals
                    dl.append(type(exc).__name__)
                dc = time.process_time() - c0
                if fn is decay_rate:
                    c_fast += dc
                else:
                    c_ref += dc
        both = [(a, b) for a, b in zip(d_fast, d_ref, strict=True)
                if isinstance(a, float) and isinstance(b, float)]
        same_refusals = all(isinstance(a, float) == isinstance(b, float)
                            for a, b in zip(d_fast, d_ref, strict=True))
        def ratio(full_s, rom_s):
            return None if full_s is None else full_s / rom_s

        out[fam] = {
            "n_members": int(rom.n_members_),
            "first_call_s": first,
            "single": single,
            "batched": {**batched, "n_conditions": n_map, "per_condition": per_cond},
            "batch_split": {"n_rows": int(K * nb), "march": t_march, "decay_analysis": t_judge},
            "speedup": ratio(full_cpu, single["cpu_s"]),
            "speedup_batched": ratio(full_cpu, per_cond["cpu_s"]),
            "speedup_wall": ratio(full_wall, single["wall_s"]),
            "speedup_wall_batched": ratio(full_wall, per_cond["wall_s"]),
            "meets_target": bool((ratio(full_cpu, single["cpu_s"]) or 0) >= TARGETS["speedup"]),
            "meets_target_batched": bool(
                (ratio(full_cpu, per_cond["cpu_s"]) or 0) >= TARGETS["speedup"]
            ),
            "decay_fast_vs_reference": {
                "n_signals": len(sig),
                "cpu_s_fast": c_fast,
                "cpu_s_reference": c_ref,
                "ratio": c_ref / c_fast if c_fast > 0 else None,
                "max_abs_delta_difference": (
                    float(max(abs(a - b) for a, b in both)) if both else None
                ),
                "same_refusals": same_refusals,
            },
        }
        o = out[fam]
        print(
            f"{fam}: single {single['wall_s'] * 1e3:.1f} ms wall / {single['cpu_s'] * 1e3:.1f} ms "
            f"CPU; map {n_map} conditions {batched['wall_s']:.2f} s "
            f"({per_cond['cpu_s'] * 1e3:.2f} ms CPU per condition); speed-up on CPU "
            f"{o['speedup'] or float('nan'):.3g} (batched {o['speedup_batched'] or float('nan'):.3g}),"
            f" on wall {o['speedup_wall']:.3g} (batched {o['speedup_wall_batched']:.3g}); decay "
            f"fast/reference CPU ratio {o['decay_fast_vs_reference']['ratio']:.3g}",
            flush=True,
        )
    payload = {
        **out,
        "full_solver": {**full, "per_run_cpu_s": full_cpu, "per_run_wall_s": full_wall},
        "target_speedup": TARGETS["speedup"],
        "setup": {
            "dataset": str(args.dataset),
            "structure_run": struct_rec.run_id,
            "duration_s": duration,
            "dt_s": dt,
            "map_axes": {"mach": mach_ax, "alpha_deg": alpha_ax, "q_dyn": q_ax, "tau": tau_ax},
            "single_condition": centre,
            "quick": bool(args.quick),
        },
        "notes": (
            "Timings on a shared 2-core machine while the full-solver sweep ran on both cores "
            "(loaded): medians; ROM CPU seconds of this process. The full-solver cost is per "
            "run, from the records' summary['cpu_s'] (runs that record it) and summary['wall_s']."
        ),
    }
    path = write_result(NAME, payload)
    print(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
