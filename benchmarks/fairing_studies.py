"""Run or list the fairing studies' runs (the plan: :mod:`fsi_core.cases.fairing.studies`).

All studies write into one working dataset (default ``runs/fairing_studies``
in the repository, which git ignores; ``$FAIRING_STUDY_DATASET`` moves it), so
a condition two studies share runs once.

``python benchmarks/fairing_studies.py plan`` lists the runs with their state
and an estimated cost (in coarse identification runs); ``... run [study ...]``
runs the missing runs in the plan's order (resumable: kill it at any time, run
it again). The default studies are the flutter studies (identification runs);
the earlier free-response studies can be named.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from data import study  # noqa: E402
from fsi_core.cases.fairing import studies  # noqa: E402


def study_dataset() -> Path:
    """The studies' working dataset (``$FAIRING_STUDY_DATASET`` or ``runs/fairing_studies``)."""
    return Path(os.environ.get("FAIRING_STUDY_DATASET") or ROOT / "runs" / "fairing_studies")


def study_runs(name: str, *, run: bool = True, dataset=None, backend: str = "local", n_workers: int = 2):
    """:func:`data.study.study_runs` of one study of the plan, in the working dataset."""
    return study.study_runs(studies.study_specs()[name], dataset or study_dataset(), run=run,
                            backend=backend, n_workers=n_workers)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("action", choices=("plan", "run"))
    p.add_argument("studies", nargs="*", default=list(studies.FLUTTER_ORDER),
                   help="studies to plan or run (default: the flutter studies, "
                        f"{list(studies.FLUTTER_ORDER)}; the earlier free-response studies: "
                        f"{list(studies.ORDER)})")
    p.add_argument("--dataset", default=None)
    p.add_argument("--backend", default="local")
    p.add_argument("--n-workers", type=int, default=2)
    p.add_argument("--mach", default=None, help="run only these Mach numbers (comma list)")
    p.add_argument("--alpha", default=None, help="run only these angles in deg (comma list)")
    p.add_argument("--cpu-min-per-run", type=float, default=None,
                   help="measured CPU minutes of one coarse identification run (4000 steps; "
                        "for the estimate)")
    args = p.parse_args(argv)
    specs = {**studies.study_specs(), **studies.flutter_specs()}
    bad = [s for s in args.studies if s not in specs]
    if bad:
        p.error(f"unknown studies {bad}; choose from {list(specs)}")
    dataset = args.dataset or study_dataset()
    if args.action == "plan":
        pl = study.plan_runs(specs, args.studies, dataset, cost_weight=studies.cost_weight,
                             per_run_cpu_min=args.cpu_min_per_run)
        for r in pl["runs"]:
            print(f"{r['run_id']}  {r['kind']:<14} M={r['mach']:<5} q={r['q_dyn']:<6g} a={r['alpha_deg']:<4g} "
                  f"tau={r['tau']:<4g} x{r['weight']:.2f}  {r['status']:<10} {','.join(r['studies'])}")
        print(json.dumps({k: v for k, v in pl.items() if k != "runs"}, indent=1))
        return 0
    try:
        machs = None if args.mach is None else [float(v) for v in args.mach.split(",")]
        alphas = None if args.alpha is None else [float(v) for v in args.alpha.split(",")]
    except ValueError as exc:
        p.error(f"--mach / --alpha: {exc}")
    study.run_studies(specs, args.studies, dataset, backend=args.backend, n_workers=args.n_workers,
                      select=partial(studies.select, machs=machs, alphas=alphas))
    return 0


if __name__ == "__main__":
    sys.exit(main())
