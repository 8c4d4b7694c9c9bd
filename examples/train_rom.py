"""Train both GAF ROMs on a dataset, save them, reload them, print the validation table.

Issue 7's "Done when": on the shipped reference dataset this trains the
Volterra and the neural ROM (and the quasi-steady baseline) from a fresh clone
in a few minutes on a 2-core machine, writes them to ``--out``
(``volterra.npz``, ``neural.pt``, ``quasi_steady.npz``: numpy + JSON and torch
weights-only + JSON, no pickle), reloads them, checks that the reloaded models
predict exactly what the trained ones did, and prints the validation table
(:mod:`rom.validation`: held-out flight conditions; GAF NRMSE on their
forced-motion runs; delta error and class agreement on their free-response
runs; speed-up over the full solver).

Run::

    python examples/train_rom.py --dataset PATH/TO/DATASET --out rom_models
    python examples/train_rom.py --synthetic --out rom_models   # no dataset yet: labelled

``--synthetic`` builds a dataset from the known system of :mod:`rom.synthetic`
(dimensional panel aerodynamics, not CFD): every line it prints says so.
``--all-conditions`` trains the saved models on every condition after the
validation (the models to use in the planner).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

from rom import load_model
from rom.validation import (
    TARGETS,
    evaluate_family,
    load_records,
    split_by_condition,
    synthetic_records_for_validation,
    train_families,
)

FAMILIES = ("volterra", "neural", "quasi_steady")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--dataset", type=Path, help="dataset folder (data.Dataset)")
    src.add_argument(
        "--synthetic", action="store_true", help="synthetic dataset from rom.synthetic (labelled)"
    )
    ap.add_argument(
        "--out", type=Path, default=Path("rom_models"), help="folder for the model files"
    )
    ap.add_argument("--quick", action="store_true", help="smaller models (smoke run)")
    ap.add_argument(
        "--all-conditions",
        action="store_true",
        help="after validating, refit on every condition and save those models",
    )
    ap.add_argument("--held-out-fraction", type=float, default=0.25)
    ap.add_argument(
        "--gaf-holdout",
        type=int,
        default=1,
        help="forced-motion conditions held out for the GAF error when the free responses "
        "have conditions of their own (the reference dataset)",
    )
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    tag = " [SYNTHETIC]" if args.synthetic else ""
    t0 = time.perf_counter()

    def say(msg):
        print(f"{msg}{tag}", flush=True)

    if args.synthetic:
        say("building a synthetic dataset (rom.synthetic: known aerodynamics, not CFD)")
        records = synthetic_records_for_validation(quick=args.quick, seed=args.seed)
    else:
        records = load_records(args.dataset)
    train, test_forced, test_free, held = split_by_condition(
        records, held_out_fraction=args.held_out_fraction, seed=args.seed,
        gaf_holdout=args.gaf_holdout,
    )
    say(
        f"{len(records)} runs ({time.perf_counter() - t0:.0f} s); held-out conditions {held}: "
        f"{len(test_forced)} forced-motion + {len(test_free)} free-response test runs; "
        f"{len(train)} training runs"
    )
    size = "quick" if args.quick else "default"
    fitted = train_families(train, size=size, families=FAMILIES, progress=say)

    args.out.mkdir(parents=True, exist_ok=True)
    probe = test_forced[0] if test_forced else train[0]
    rows = {}
    for fam in FAMILIES:
        model, fit_s = fitted[fam]
        path = model.save(args.out / fam)
        back = load_model(path)
        same = np.array_equal(back.predict(probe), model.predict(probe))
        if not same:
            say(f"ERROR: {fam} reloaded from {path} predicts differently")
            return 1
        rows[fam] = evaluate_family(back, test_forced, test_free, keep_histories=False)["metrics"]
        rows[fam]["fit_s"] = fit_s
        say(f"{fam}: saved to {path}, reloaded, identical predictions")

    print(
        f"\nvalidation table{tag} (targets: delta_mae <= {TARGETS['delta_mae']}, "
        "class agreement >= "
        f"{TARGETS['class_agreement']:.0%}, speedup >= {TARGETS['speedup']:.0e})"
    )
    print(
        f"{'family':<14}{'gaf_nrmse':>10}{'fluct.':>9}{'delta_mae':>11}{'class':>8}{'speedup':>10}"
        f"{'train':>7}{'test':>6}{'fit s':>8}"
    )
    for fam, r in rows.items():
        print(
            f"{fam:<14}{r['gaf_nrmse']:>10.4f}{r['gaf_nrmse_fluctuating']:>9.4f}{r['delta_mae']:>11.4f}"
            f"{r['class_agreement']:>8.1%}{r['speedup']:>10.3g}{r['n_train_runs']:>7d}{r['n_test_runs']:>6d}"
            f"{r['fit_s']:>8.1f}"
        )
    if args.all_conditions:
        every = [r for r in records if r.kind == "forced_motion" and r.status == "completed"]
        final = train_families(every, size=size, families=FAMILIES, progress=say)
        for fam, (model, _) in final.items():
            say(
                f"{fam}: refitted on all {model.n_train_runs_} forced-motion runs "
                f"-> {model.save(args.out / fam)}"
            )
    say(f"done in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
