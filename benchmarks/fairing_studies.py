"""The fairing studies' run plan: one working dataset, sweeps that share runs, priority order.

Every fairing study of the paper (Sections 4-6) and the shipped reference
dataset are sweeps of the ``"fairing"`` runner over flight conditions on the
coarse preset. They all write into **one** working dataset (default
``runs/fairing_studies`` in the repository, which git ignores; set
``FAIRING_STUDY_DATASET`` to move it), so a condition needed by two studies is
the same config, hence the same run id, and runs once: e.g. Ma 0.6 / 800 Pa /
90 deg is a point of the stability map, of Fig. 20 and the coarse grid of the
grid study.

Studies (all at T = 220 K, beta = 0, coarse mesh, free response unless noted)

=============  ===============================================================
``reference``  the shipped dataset: forced motion at Mach {0.2, 0.4, 0.6,
               0.85} x alpha {0, 45, 90} deg, q = 800 Pa, plus a second dynamic
               pressure (500 Pa) at Ma 0.6 / 45 deg (scaling check); free
               responses at q = 800 Pa at the held-out conditions Mach {0.3,
               0.5, 0.7} x alpha {20, 45, 70}
``map``        Fig. 21: Mach {0.2, 0.3, ..., 0.8, 0.85} x alpha {0, 20, 45, 70,
               90}, q = 800 Pa (its alpha = 45 column is Fig. 18)
``fig17``      delta vs Mach at q = 600 Pa, alpha = 90 deg
``fig20``      delta vs q at Ma 0.6, alpha = 90: q = 400 ... 1200 Pa
``fig19``      delta vs q at Ma 0.4, alpha = 45: q = 400 ... 1200 Pa
``thickness``  Figs. 22-23: Ma 0.6, 600 Pa, 90 deg, tau 1.0 / 1.2 / 1.5 / 1.8
``grid``       Table 3 / Fig. 7: Ma 0.6, 800 Pa, 90 deg on size factors 1.26,
               1.0 (coarse), 0.79; plus coarse with 20 inner iterations
=============  ===============================================================

``python benchmarks/fairing_studies.py plan`` lists the runs (shared ones
once) with their state and an estimated cost; ``... run [study ...]`` runs the
missing runs in the order above (resumable: kill it at any time, run it again).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: Mach numbers of the studies (the paper's band 0.2-0.85 in steps of 0.1).
MACHS = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85]
ALPHAS = [0.0, 20.0, 45.0, 70.0, 90.0]
Q_SWEEP = [400.0, 600.0, 800.0, 1000.0, 1200.0]
TAUS = [1.0, 1.2, 1.5, 1.8]
MAP_Q = 800.0
TEMPERATURE = 220.0
#: Forced-motion training grid of the reference dataset and the held-out free responses.
TRAIN_MACHS = [0.2, 0.4, 0.6, 0.85]
TRAIN_ALPHAS = [0.0, 45.0, 90.0]
HELD_OUT = [(m, a) for m in (0.3, 0.5, 0.7) for a in (20.0, 45.0, 70.0)]
SCALING_POINT = (0.6, 45.0, 500.0)
#: Grid study: condition and size factors (coarse = 1; each step ~2x the near-field cells).
GRID_CONDITION = (0.6, 800.0, 90.0)
GRID_FACTORS = [1.26, 1.0, 0.79]

ORDER = ("reference", "map", "fig17", "fig20", "fig19", "thickness", "grid")


def study_dataset() -> Path:
    """The studies' working dataset (``$FAIRING_STUDY_DATASET`` or ``runs/fairing_studies``)."""
    return Path(os.environ.get("FAIRING_STUDY_DATASET") or ROOT / "runs" / "fairing_studies")


def _base(kind: str = "free_response") -> dict:
    return {
        "mesh": {"preset": "coarse"},
        "flight": {"temperature": TEMPERATURE, "beta_deg": 0.0},
        "run": {"kind": kind},
    }


def _spec(name: str, description: str, points: list[dict], base: dict | None = None) -> dict:
    return {
        "sweep": {"name": name, "runner": "fairing", "description": description},
        "base": base or _base(),
        "points": points,
    }


def _p(mach, alpha, q, **extra) -> dict:
    return {"mach": float(mach), "alpha_deg": float(alpha), "q_dyn": float(q), **extra}


#: The reference dataset's spec (the single source of its run list).
REFERENCE_SPEC = ROOT / "data" / "reference" / "spec.toml"


def reference_spec():
    """The shipped reference dataset's sweep spec (``data/reference/spec.toml``)."""
    from data.spec import SweepSpec

    return SweepSpec.from_toml(REFERENCE_SPEC)


def _reference_points() -> dict:
    """The reference run list built from the constants above (a test checks it equals the TOML)."""
    pts = [_p(m, a, MAP_Q, kind="forced_motion") for m in TRAIN_MACHS for a in TRAIN_ALPHAS]
    pts.append(_p(*SCALING_POINT[:2], SCALING_POINT[2], kind="forced_motion"))
    pts += [_p(m, a, MAP_Q, kind="free_response") for m, a in HELD_OUT]
    return _spec(
        "fairing_reference",
        "reference dataset: forced motion (all modes) on a Mach x alpha grid, a second q for the "
        "scaling check, free responses at held-out conditions; coarse mesh",
        pts,
        base={
            "mesh": {"preset": "coarse"},
            "flight": {"temperature": TEMPERATURE, "beta_deg": 0.0},
        },
    )


def study_specs() -> dict:
    """All study specs by name (see the module docstring)."""
    g_m, g_q, g_a = GRID_CONDITION
    grid_pts = [_p(g_m, g_a, g_q, **{"mesh.size_factor": f}) for f in GRID_FACTORS if f != 1.0]
    grid_pts += [_p(g_m, g_a, g_q), _p(g_m, g_a, g_q, **{"solver.time.inner_iterations": 20})]
    return {
        "reference": reference_spec(),
        "map": _spec(
            "fairing_map",
            "Fig. 21 safe/critical/dangerous map, q = 800 Pa",
            [_p(m, a, MAP_Q) for m in MACHS for a in ALPHAS],
        ),
        "fig17": _spec(
            "fairing_fig17",
            "Fig. 17 delta vs Mach, q = 600 Pa, alpha = 90 deg",
            [_p(m, 90.0, 600.0) for m in MACHS],
        ),
        "fig20": _spec(
            "fairing_fig20",
            "Fig. 20 delta vs q, Ma 0.6, alpha = 90 deg",
            [_p(0.6, 90.0, q) for q in Q_SWEEP],
        ),
        "fig19": _spec(
            "fairing_fig19",
            "Fig. 19 delta vs q, Ma 0.4, alpha = 45 deg",
            [_p(0.4, 45.0, q) for q in Q_SWEEP],
        ),
        "thickness": _spec(
            "fairing_thickness",
            "Figs. 22-23 thickness factor, Ma 0.6, 600 Pa, 90 deg",
            [_p(0.6, 90.0, 600.0, tau=t) for t in TAUS],
        ),
        "grid": _spec(
            "fairing_grid", "Table 3 / Fig. 7 grid study, Ma 0.6, 800 Pa, 90 deg", grid_pts
        ),
    }


def _copy(spec):
    return spec if not isinstance(spec, dict) else copy.deepcopy(spec)


def _cost_weight(cfg: dict) -> float:
    """Cost relative to a coarse run: near-field cells ~ size_factor^-3, inner iterations."""
    from fsi_core.mesh.fairing import PRESETS

    m = cfg["mesh"]
    f = m["size_factor"] if m.get("size_factor") is not None else PRESETS[m["preset"]]
    inner = cfg["solver"]["time"]["inner_iterations"]
    return (0.4 + 0.6 * f**-3) * (inner + 1) / 11.0


def plan(names=ORDER, *, dataset=None, per_run_cpu_min: float | None = None) -> dict:
    """The union of the studies' runs: ``{"runs": [...], "n_runs", "n_done", "cost"}``."""
    from data import Dataset
    from data.schema import run_id_for
    from data.spec import load_spec

    specs = study_specs()
    ds_path = Path(dataset or study_dataset())
    statuses = Dataset(ds_path).statuses() if (ds_path / "dataset.json").exists() else {}
    seen, rows = {}, []
    for name in names:
        for cfg in load_spec(_copy(specs[name])).expand():
            rid = run_id_for(cfg)
            if rid in seen:
                seen[rid]["studies"].append(name)
                continue
            row = {
                "run_id": rid,
                "studies": [name],
                "kind": cfg["run"]["kind"],
                **cfg["flight"],
                "tau": cfg["structure"]["tau"],
                "weight": _cost_weight(cfg),
                "status": statuses.get(rid, "to run"),
            }
            seen[rid] = row
            rows.append(row)
    todo = [r for r in rows if r["status"] not in ("completed", "mesh_inverted", "diverged")]
    out = {
        "dataset": str(ds_path),
        "n_runs": len(rows),
        "n_done": len(rows) - len(todo),
        "coarse_equivalents_to_run": sum(r["weight"] for r in todo),
        "runs": rows,
    }
    if per_run_cpu_min:
        out["cpu_hours_to_run"] = out["coarse_equivalents_to_run"] * per_run_cpu_min / 60.0
    return out


def select(spec, machs=None, alphas=None):
    """The spec with only its points at the given Mach numbers / angles (``None``: all).

    The run ids do not change (they come from each run's config), so a selected
    sweep fills the same dataset as the whole one.
    """
    if machs is None and alphas is None:
        return _copy(spec)
    if not isinstance(spec, dict):
        raise ValueError(f"{spec.name!r}: only the benchmark studies' point lists can be selected")
    out = _copy(spec)
    out["points"] = [
        pt
        for pt in spec["points"]
        if (machs is None or any(abs(pt["mach"] - m) < 1e-9 for m in machs))
        and (alphas is None or any(abs(pt["alpha_deg"] - a) < 1e-9 for a in alphas))
    ]
    return out


def run_studies(
    names=ORDER, *, dataset=None, backend="local", n_workers=2, machs=None, alphas=None, **opts
):
    """Run the missing runs of the studies, one sweep per study in ``names`` order.

    ``machs`` / ``alphas`` restrict every study to those Mach numbers / angles.
    """
    from data.sweep import run_sweep

    specs = study_specs()
    results = {}
    for name in names:
        spec = select(specs[name], machs, alphas)
        if isinstance(spec, dict) and not spec["points"]:
            continue
        t0 = time.perf_counter()
        res = run_sweep(
            spec,
            dataset or study_dataset(),
            backend=backend,
            n_workers=n_workers,
            **opts,
        )
        results[name] = res
        print(
            f"[{time.strftime('%H:%M:%S')}] {name}: {res} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    return results


# ---------------------------------------------------------------------------
# Helpers of the benchmark scripts
# ---------------------------------------------------------------------------


def study_runs(
    name: str, *, run: bool = True, dataset=None, backend: str = "local", n_workers: int = 2
):
    """Run (if asked and the dataset is free) and collect one study's runs.

    Returns ``(dataset, rows, missing, info)``: the :class:`data.Dataset`, the
    study's rows of its index (DataFrame), the run ids not in the dataset yet,
    and what happened (``ran``, ``locked``, ``sweep``).
    """
    from data import Dataset
    from data.spec import load_spec
    from data.store import DatasetLocked
    from data.sweep import run_sweep

    spec = study_specs()[name]
    ids = load_spec(_copy(spec)).run_ids()
    path = Path(dataset or study_dataset())
    info = {"ran": False}
    if run:
        try:
            res = run_sweep(_copy(spec), path, backend=backend, n_workers=n_workers)
            info.update(ran=True, sweep=str(res), sweep_wall_s=res.wall_s)
        except DatasetLocked as exc:
            info["locked"] = f"{exc}; reporting the runs already there"
            print(info["locked"], flush=True)
    if not (path / "dataset.json").exists():
        return None, None, ids, info
    ds = Dataset(path)
    runs = ds.runs
    rows = runs[runs["run_id"].isin(ids)].reset_index(drop=True)
    have = set(rows["run_id"])
    return ds, rows, [i for i in ids if i not in have], info


def run_results(ds, rows) -> list[dict]:
    """Per-run results for benchmark JSON: condition, status, delta/class per mode, wall time."""
    import math

    out = []
    for _, r in rows.iterrows():
        rec = ds.record(r["run_id"], histories=False)
        s = rec.summary
        cfg = rec.config

        def fl(v):
            return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v

        out.append(
            {
                "run_id": r["run_id"],
                "kind": rec.kind,
                "status": rec.status,
                "reason": rec.reason[:300],
                "mach": cfg["flight"]["mach"],
                "q": cfg["flight"]["q_dyn"],
                "alpha": cfg["flight"]["alpha_deg"],
                "tau": cfg["structure"]["tau"],
                "mesh_preset": cfg["mesh"]["preset"],
                "size_factor": cfg["mesh"].get("size_factor"),
                "inner_iterations": cfg["solver"]["time"]["inner_iterations"],
                "delta": [fl(d) for d in s.get("delta", [])],
                "delta_stderr": [fl(d) for d in s.get("delta_stderr", [])],
                "class": s.get("class", []),
                "delta_error": s.get("delta_error"),
                "frequency_hz": s.get("frequency_hz"),
                "amplitude": s.get("amplitude"),
                "mode_frequencies_hz": s.get("mode_frequencies_hz"),
                "mode_names": s.get("mode_names"),
                "cd": fl(s.get("cd")),
                "cl": fl(s.get("cl")),
                "cm": fl(s.get("cm")),
                "n_cells": (s.get("mesh") or {}).get("n_cells"),
                "wall_s": fl(s.get("wall_s")),
                "n_steps_done": s.get("n_steps_done"),
                "stop": s.get("stop"),
            }
        )
    return out


def governing(result: dict) -> tuple:
    """(delta, 1-based mode, class) of a run's least stable mode; mesh inverted = divergent."""
    ds = [(d, i + 1) for i, d in enumerate(result["delta"]) if d is not None]
    cls = result["class"]
    if result["status"] == "mesh_inverted":
        d, m = max(ds) if ds else (None, None)
        return d, m, "divergent"
    if not ds:
        return None, None, None
    d, m = max(ds)
    if "divergent" in cls:
        c = "divergent"
    elif "critical" in cls:
        c = "critical"
    elif cls and all(x == "convergent" for x in cls):
        c = "convergent"
    else:
        c = None
    return d, m, c


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("action", choices=("plan", "run"))
    p.add_argument("studies", nargs="*", default=list(ORDER))
    p.add_argument("--dataset", default=None)
    p.add_argument("--backend", default="local")
    p.add_argument("--n-workers", type=int, default=2)
    p.add_argument("--mach", default=None, help="run only these Mach numbers (comma list)")
    p.add_argument("--alpha", default=None, help="run only these angles in deg (comma list)")
    p.add_argument(
        "--cpu-min-per-run",
        type=float,
        default=None,
        help="measured CPU minutes of one coarse run (for the estimate)",
    )
    args = p.parse_args(argv)
    bad = [s for s in args.studies if s not in ORDER]
    if bad:
        p.error(f"unknown studies {bad}; choose from {list(ORDER)}")
    if args.action == "plan":
        pl = plan(args.studies, dataset=args.dataset, per_run_cpu_min=args.cpu_min_per_run)
        for r in pl["runs"]:
            print(
                f"{r['run_id']}  {r['kind']:<14} M={r['mach']:<5} q={r['q_dyn']:<6g} "
                f"a={r['alpha_deg']:<4g} "
                f"tau={r['tau']:<4g} x{r['weight']:.2f}  {r['status']:<10} {','.join(r['studies'])}"
            )
        print(json.dumps({k: v for k, v in pl.items() if k != "runs"}, indent=1))
        return 0
    try:
        machs = None if args.mach is None else [float(v) for v in args.mach.split(",")]
        alphas = None if args.alpha is None else [float(v) for v in args.alpha.split(",")]
    except ValueError as exc:
        p.error(f"--mach / --alpha: {exc}")
    run_studies(
        args.studies,
        dataset=args.dataset,
        backend=args.backend,
        n_workers=args.n_workers,
        machs=machs,
        alphas=alphas,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
