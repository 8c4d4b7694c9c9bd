"""A small fairing sweep on the local pool and on a Dask cluster: dataset, delta table, plots.

The same sweep spec runs on either backend; the dataset is the only shared
state, every run is written atomically and a re-run skips finished runs, so
the script can be killed and restarted at any time. With ``--backend both``
the sweep first runs on the local pool into one dataset and then on a
``distributed.LocalCluster`` into a second one, and the two are compared run
by run (same run ids, same deltas: the runs are deterministic).

Usage::

    python examples/small_sweep.py --quick                 # tiny mesh, 1 s responses (minutes)
    python examples/small_sweep.py                 # coarse mesh, 3 Mach x 2 alpha (hours)
    python examples/small_sweep.py --backend dask --scheduler tcp://HOST:8786  # a running cluster

Edit ``GRID`` / ``BASE`` below to sweep something else (any config path works,
e.g. ``"structure.tau"`` or ``"solver.time.inner_iterations"``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from data import Dataset, class_table, delta_table, plot_delta_curves, plot_stability_map  # noqa: E402
from data.sweep import run_sweep  # noqa: E402

GRID = {"mach": [0.4, 0.5, 0.6], "alpha_deg": [45.0, 90.0]}
BASE = {
    "flight": {"q_dyn": 800.0, "temperature": 220.0},
    "mesh": {"preset": "coarse"},
    "run": {"kind": "free_response"},
}
QUICK = {
    "flight": {"q_dyn": 800.0, "temperature": 220.0},
    "mesh": {"preset": "tiny"},
    "structure": {"model": {"mesh_size": 0.3}},
    # 1 s of response: the earlier 0.5 s left every mode too short to judge (delta NaN)
    "run": {"kind": "free_response", "n_steps": 200, "steady_iterations": 30, "frozen_steps": 10},
}


def spec(quick: bool) -> dict:
    grid = {"mach": [0.4, 0.6], "alpha_deg": [90.0]} if quick else GRID
    return {
        "sweep": {
            "name": "small_sweep_quick" if quick else "small_sweep",
            "runner": "fairing",
            "description": "small fairing sweep over Mach and angle of attack",
        },
        "base": QUICK if quick else BASE,
        "grid": grid,
    }


def report(ds: Dataset, out: Path, tag: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = ds.runs
    print(f"\n[{tag}] {len(runs)} runs in {ds.path}")
    if "delta_1" in runs:
        print("delta of the governing (least stable) mode:")
        print(delta_table(ds, index="mach", columns="alpha_deg").round(4).to_string())
        print("zones:")
        print(class_table(ds, index="mach", columns="alpha_deg").to_string())
        ax = plot_delta_curves(ds, x="mach", by="alpha_deg", modes=[1])
        ax.set_title(f"delta of mode 1 vs Mach ({tag})")
        ax.figure.savefig(out / f"delta_vs_mach_{tag}.png", dpi=110)
        plt.close(ax.figure)
        ax = plot_stability_map(ds)
        ax.set_title(f"stability map ({tag})")
        ax.figure.savefig(out / f"stability_map_{tag}.png", dpi=110)
        plt.close(ax.figure)
    else:
        print("no delta yet (records too short to judge; see the runs' summaries)")
    print(runs[["run_id", "mach", "alpha_deg", "status", "cd", "wall_s"]].to_string(index=False))


def compare(local: pd.DataFrame, dask: pd.DataFrame) -> str:
    """How the two backends' runs tables agree: run ids, statuses, classes, judged deltas."""
    a, b = (df.set_index("run_id").sort_index() for df in (local, dask))
    if list(a.index) != list(b.index):
        return f"different run ids ({len(a)} local, {len(b)} dask)"
    cls = ["status"] + [c for c in a.columns if c.startswith("class_")]
    same_cls = bool((a[cls].astype(str) == b[cls].astype(str)).all().all())
    cols = [c for c in a.columns if c.startswith("delta_")]
    da, db = a[cols].to_numpy(float), b[cols].to_numpy(float)
    judged = np.isfinite(da) & np.isfinite(db)
    same_nan = bool(np.array_equal(np.isfinite(da), np.isfinite(db)))
    if not judged.any():
        dtxt = "no delta judged by either (the responses are too short for these modes)"
    else:
        dtxt = (f"largest delta difference {np.max(np.abs(da - db)[judged]):.3g} "
                f"over {int(judged.sum())} judged deltas")
    return (f"same run ids True, same statuses and classes {same_cls}, "
            f"same judged/unjudged modes {same_nan}, {dtxt}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--backend", default="both", choices=["local", "dask", "both"])
    ap.add_argument("--n-workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None, help="dask: address of a running scheduler")
    ap.add_argument(
        "--dataset", default=None, help="dataset folder prefix (default runs/small_sweep[_quick])"
    )
    args = ap.parse_args(argv)
    sp = spec(args.quick)
    prefix = Path(args.dataset or ROOT / "runs" / sp["sweep"]["name"])
    out = prefix.parent / f"{prefix.name}_plots"
    out.mkdir(parents=True, exist_ok=True)
    done = {}
    if args.backend in ("local", "both"):
        t0 = time.perf_counter()
        res = run_sweep(
            sp, prefix.with_name(prefix.name + "_local"), backend="local", n_workers=args.n_workers
        )
        print(f"local pool: {res} ({time.perf_counter() - t0:.0f} s)")
        report(res.dataset, out, "local")
        done["local"] = res
    if args.backend in ("dask", "both"):
        t0 = time.perf_counter()
        opts = (
            {"scheduler": args.scheduler}
            if args.scheduler
            else {"local_cluster": True, "n_workers": args.n_workers}
        )
        res = run_sweep(sp, prefix.with_name(prefix.name + "_dask"), backend="dask", **opts)
        print(f"dask: {res} ({time.perf_counter() - t0:.0f} s)")
        report(res.dataset, out, "dask")
        done["dask"] = res
    if len(done) == 2:
        print("\nlocal vs dask: " + compare(done["local"].runs, done["dask"].runs))
    print(f"plots in {out}")
    return 0 if all(r.complete for r in done.values()) else 3


if __name__ == "__main__":
    sys.exit(main())
