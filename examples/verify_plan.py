"""Plan, re-verify the plan with the full FSI solver, refit the ROM on failures, re-plan (closed
loop).

Run (after ``examples/plan.py`` works)::

    python examples/verify_plan.py --rom models/volterra.npz --modal models/fairing_modes.npz \\
        --dataset data/reference --verify-dataset runs/verification --runner fairing \\
        --max-rounds 3 --out verified_report

Each round: plan (``planner.RecoveryPlanner``), run every flown segment's worst-case condition
(Mach, q, T, alpha, tau) with the full solver as a data-layer sweep (``--backend local`` process
pool, ``serial``, or ``dask`` with ``--scheduler tcp://HOST:8786``; runs land in
``--verify-dataset`` and are never repeated), compare ROM and full-solver delta per segment;
segments that are unstable or disagree beyond the margin are added to the training runs, the ROM
families are refitted (same hyper-parameters, ``sklearn.base.clone``) and the plan is solved again.
It stops when verified or after ``--max-rounds`` and says which, in the report's ``summary.json``.

Edit ``BASE_CONFIG`` for the full-solver runs (mesh preset, solver and run settings) and pass the
fairing case's runner name or ``package.module:function`` with ``--runner``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

# the planning settings of examples/plan.py
from plan import (  # noqa: E402
    DESCENT,
    PLANNER,
    add_input_arguments,
    load_drag,
    setup_logging,
    with_structure,
)

from planner import RecoveryPlanner, closed_loop, sweep_run_conditions, write_report  # noqa: E402
from planner.atmosphere import StandardAtmosphere1976  # noqa: E402

log = logging.getLogger("verify_plan")

# Full-solver run settings shared by every verification run (the flight condition and tau are set
# per segment). Keys follow the run-record layout (interfaces.md): mesh, solver, run, structure.
BASE_CONFIG = {
    "mesh": {"preset": "coarse"},
    "run": {"kind": "free_response", "dt": 0.005, "n_steps": 1000},  # 5 s, as in the paper
    "structure": {"n_modes": 4},
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_input_arguments(ap, "training dataset (drag coefficients and ROM training runs)")
    ap.add_argument(
        "--verify-dataset", default="runs/verification", help="where the verification runs go"
    )
    ap.add_argument(
        "--runner",
        required=True,
        help="full-solver runner: registry name or package.module:function",
    )
    ap.add_argument("--backend", default="local", help="local | serial | dask")
    ap.add_argument("--n-workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (backend dask)")
    ap.add_argument("--max-rounds", type=int, default=3)
    ap.add_argument("--method", default="combined")
    ap.add_argument("--out", default="verified_report")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    setup_logging(args.verbose)

    from sklearn.base import clone

    import data
    import rom
    from fsi_core.structure.modal import ModalModel

    atmosphere = StandardAtmosphere1976()
    roms = [rom.load_model(p) for p in args.rom]
    modal = ModalModel.load(args.modal)
    sigma = "both" if len(roms) > 1 else "ensemble"

    def make_predictor(models):
        return rom.ROMStabilityPredictor(
            models, modal, temperature=atmosphere.temperature_from_mach_q, sigma=sigma
        )

    predictor = make_predictor(roms)
    # the vehicle of the dataset's structural model, cost weights scaled to its mass
    descent, planner_cfg = with_structure(DESCENT, PLANNER, args.dataset)
    planner = RecoveryPlanner(predictor, load_drag(args.dataset), descent, planner_cfg)

    backend_options = {}
    if args.n_workers:
        backend_options["n_workers"] = args.n_workers
    if args.scheduler:
        backend_options["scheduler"] = args.scheduler
    run_conditions = sweep_run_conditions(
        args.verify_dataset,
        BASE_CONFIG,
        runner=args.runner,
        backend=args.backend,
        **backend_options,
    )
    train = data.Dataset(args.dataset)
    verify_ds = data.Dataset.create(args.verify_dataset)

    def refit(new_runs):
        """Refit every ROM family on the training runs plus the verification runs that failed."""
        extra = [verify_ds.record(r["run_id"]) for r in new_runs if r.get("run_id")]
        records = [train.record(rid) for rid in train.runs["run_id"]] + extra
        models = [clone(m).fit(records) for m in planner.predictor.roms]
        return make_predictor(models)

    t0 = time.perf_counter()
    out = closed_loop(
        planner,
        run_conditions,
        refit,
        method=args.method,
        max_rounds=args.max_rounds,
        progress=lambda r, text: print(text, flush=True),
    )
    wall = time.perf_counter() - t0
    stages = dict(out.stage_seconds, total=wall)
    folder = write_report(
        args.out,
        out.final,
        predictor=planner.predictor,
        verification=out.verification,
        stage_seconds=stages,
        closed_loop=out,
        settings=planner_cfg,
        title="Fairing recovery plan, re-verified with the full solver",
    )
    print(
        f"{'VERIFIED' if out.verified else 'NOT verified'} ({out.stop_reason}) after "
        f"{out.n_rounds} round(s); "
        f"report: {folder}/report.md"
    )
    return 0 if out.verified else 2


if __name__ == "__main__":
    raise SystemExit(main())
