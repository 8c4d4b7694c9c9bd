"""Validation of ROM families against full-solver runs (issue 7): example and benchmark.

Protocol (the held-out runs are never used in training):

1. :func:`split_by_condition` holds out whole flight conditions (Mach, alpha):
   about ``held_out_fraction`` of the conditions, drawn in a seeded order
   among those that stay inside the convex hull of the remaining ones (so
   the test is interpolation, which is what the ROM is trusted for). The
   models train on the forced-motion runs of the other conditions.
2. GAF error: NRMSE (:func:`rom.metrics.nrmse`, normalised by the standard
   deviation of the true GAF) of the predicted GAF histories of the held-out
   forced-motion runs, static part included (``gaf_nrmse``), and of the
   fluctuations alone (``gaf_nrmse_fluctuating``: each run's mean removed from
   both), averaged over modes and runs.
3. Stability: every held-out free-response run is replayed with the ROM
   (:func:`rom.coupled.simulate_like`: same structure, flight condition,
   release and judging window); ``delta_mae`` is the mean |delta error| per
   cycle over runs and modes, ``class_agreement`` the fraction of equal classes.
4. ``speedup``: median full-solver wall time of those runs (summary
   ``wall_s``) over the median wall time of one ROM stability evaluation
   (simulation plus decay analysis of all modes).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from fsi_core.config import ConfigError

from .hull import ConditionHull
from .metrics import class_agreement, delta_mae, nrmse
from .scaling import sequence_from_record

__all__ = [
    "split_by_condition",
    "evaluate_family",
    "load_records",
    "train_families",
    "synthetic_records_for_validation",
    "TARGETS",
    "FAMILY_PARAMS",
]

log = logging.getLogger(__name__)

#: Issue 7's targets.
TARGETS = {"delta_mae": 0.01, "class_agreement": 0.9, "speedup": 1e4}


def _condition(rec) -> tuple[float, float]:
    f = rec.config["flight"]
    return (float(f["mach"]), float(f["alpha_deg"]))


def load_records(source) -> list:
    """All completed and divergent-result records of a dataset folder / ``data.Dataset`` / list."""
    if isinstance(source, (list, tuple)):
        return list(source)
    from data import Dataset

    ds = source if hasattr(source, "runs") else Dataset(source)
    rows = ds.runs
    rows = rows[rows["status"].isin(["completed", "mesh_inverted"])]
    return [ds.record(rid) for rid in rows["run_id"]]


def split_by_condition(records, *, held_out_fraction: float = 0.25, seed: int = 0):
    """Split records into (train_forced, test_forced, test_free, held_out_conditions).

    About ``held_out_fraction`` of the conditions that have a free-response
    run (of all conditions if none has) are held out, drawn in a seeded order
    that alternates conditions with and without a divergent free response,
    each kept inside the hull of the training conditions.
    """
    if not 0 < held_out_fraction < 1:
        raise ConfigError(f"held_out_fraction = {held_out_fraction!r}: must lie in (0, 1)")
    conds = sorted({_condition(r) for r in records})
    with_free = {_condition(r) for r in records if r.kind == "free_response"}
    divergent = {
        _condition(r) for r in records if r.kind == "free_response" and r.is_divergent_result
    }
    # a fraction of the conditions that can be judged (have free responses), else of all
    want = max(1, int(round(held_out_fraction * (len(with_free) or len(conds)))))
    rng = np.random.default_rng(seed)
    order = [conds[i] for i in rng.permutation(len(conds))]
    # candidates with a divergent and with no divergent free response alternate, so the
    # test holds both classes where the data allow it
    div = [c for c in order if c in divergent]
    conv = [c for c in order if c in with_free and c not in divergent]
    alt = [c for pair in zip(div, conv, strict=False) for c in pair]
    alt += div[len(alt) // 2 :] + conv[len(alt) // 2 :]
    order = alt + [c for c in order if c not in with_free]
    held: list = []
    for c in order:
        if len(held) == want:
            break
        trial = held + [c]
        rest = np.array([x for x in conds if x not in trial])
        if rest.shape[0] < 1:
            continue
        hull = ConditionHull(rest)
        if np.all(hull.contains(np.array(trial)[:, 0], np.array(trial)[:, 1], tol=1e-6)):
            held = trial
    if not held:
        raise ConfigError(
            "no condition can be held out inside the hull of the others "
            f"({len(conds)} conditions); add conditions or validate on other runs"
        )
    hs = set(held)
    train = [
        r
        for r in records
        if r.kind == "forced_motion" and _condition(r) not in hs and r.status == "completed"
    ]
    test_forced = [r for r in records if r.kind == "forced_motion" and _condition(r) in hs]
    test_free = [r for r in records if r.kind == "free_response" and _condition(r) in hs]
    return train, test_forced, test_free, sorted(held)


def evaluate_family(rom, test_forced, test_free, *, keep_histories: bool = True) -> dict:
    """Issue 7's metrics of one fitted ROM on held-out runs (see the module docstring)."""
    gaf, gaf_fl, details_forced = [], [], []
    for rec in test_forced:
        sq = sequence_from_record(rec)
        pred = rom.predict(rec)
        true = rec.histories["gaf"]
        gaf.append(float(nrmse(pred, true).mean()))
        gaf_fl.append(float(nrmse(pred - pred.mean(axis=0), true - true.mean(axis=0)).mean()))
        if keep_histories:
            details_forced.append(
                {
                    "run_id": rec.run_id,
                    "condition": sq.condition,
                    "t": rec.histories["t"],
                    "true": true,
                    "pred": pred,
                }
            )
    from .coupled import simulate_like

    d_rom, d_full, c_rom, c_full, walls, rom_s, details_free = [], [], [], [], [], [], []
    for rec in test_free:
        t0 = time.perf_counter()
        out = simulate_like(rom, rec)
        rom_s.append(time.perf_counter() - t0)
        d = out["delta"].mean(axis=0) if rom.central == "mean" else out["delta"][0]
        if rom.central == "mean":
            from fsi_core.analysis import classify

            tol = 1e-3
            cl = np.where(np.isinf(out["delta"]).any(axis=0), "divergent", classify(d, tol))
        else:
            cl = out["class"][0]
        d_rom.append(d)
        c_rom.append(list(cl))
        d_full.append(np.asarray(rec.summary.get("delta", [np.nan] * rom.n_modes_), dtype=float))
        c_full.append(list(rec.summary.get("class", ["undetermined"] * rom.n_modes_)))
        walls.append(float(rec.summary.get("wall_s", np.nan)))
        if keep_histories:
            details_free.append(
                {
                    "run_id": rec.run_id,
                    "condition": _condition(rec),
                    "q_dyn": float(rec.config["flight"]["q_dyn"]),
                    "tau": float((rec.config.get("structure") or {}).get("tau", 1.0)),
                    "t": out["t"],
                    "q_rom": out["q"].mean(axis=1) if rom.central == "mean" else out["q"][:, 0],
                    "t_full": rec.histories["t"],
                    "q_full": rec.histories["q"],
                    "delta_rom": d,
                    "delta_full": d_full[-1],
                }
            )
    res = {
        "gaf_nrmse": float(np.mean(gaf)) if gaf else float("nan"),
        "gaf_nrmse_fluctuating": float(np.mean(gaf_fl)) if gaf_fl else float("nan"),
        "delta_mae": delta_mae(np.array(d_rom), np.array(d_full)) if d_rom else float("nan"),
        "class_agreement": class_agreement(
            np.array(c_rom, dtype=object), np.array(c_full, dtype=object)
        )
        if c_rom
        else float("nan"),
        "speedup": float(np.nanmedian(walls) / np.median(rom_s)) if rom_s else float("nan"),
        "rom_eval_s": float(np.median(rom_s)) if rom_s else float("nan"),
        "full_wall_s": float(np.nanmedian(walls)) if walls else float("nan"),
        "n_train_runs": int(rom.n_train_runs_),
        "n_test_runs": len(test_forced) + len(test_free),
        "n_test_forced": len(test_forced),
        "n_test_free": len(test_free),
    }
    return {"metrics": res, "forced": details_forced, "free": details_free}


#: Hyper-parameters of the validation/example training, per size. "default" is
#: for the reference dataset (both families in a few minutes on 2 cores);
#: "quick" for smoke runs.
FAMILY_PARAMS = {
    "default": {
        "volterra": dict(n_basis=6, n_bootstrap=8, random_state=0),
        "neural": dict(
            n_lags=48,
            window=10.0,
            max_epochs=60,
            batch_size=512,
            patience=10,
            n_members=3,
            seed=0,
            max_time_s=120.0,
        ),
    },
    "quick": {
        "volterra": dict(n_basis=6, n_bootstrap=4, random_state=0),
        "neural": dict(
            n_lags=24,
            window=8.0,
            channels=6,
            hidden=24,
            max_epochs=20,
            batch_size=512,
            patience=5,
            n_members=2,
            seed=0,
            max_time_s=60.0,
        ),
    },
}


def train_families(
    train, *, size: str = "default", families=("volterra", "neural"), progress=None
) -> dict:
    """Fit each family with :data:`FAMILY_PARAMS`; returns name -> (model, fit seconds)."""
    from . import load_families

    if size not in FAMILY_PARAMS:
        raise ConfigError(f"size = {size!r}: must be one of {sorted(FAMILY_PARAMS)}")
    reg = load_families()
    out = {}
    for name in families:
        params = FAMILY_PARAMS[size].get(name, {})
        t0 = time.perf_counter()
        model = reg.get(name)(**params).fit(train)
        out[name] = (model, time.perf_counter() - t0)
        if progress:
            progress(f"{name}: fitted on {model.n_train_runs_} runs in {out[name][1]:.1f} s")
    return out


def synthetic_records_for_validation(*, quick: bool = False, seed: int = 0, progress=None) -> list:
    """A synthetic dataset (rom.synthetic) shaped like the reference dataset.

    Forced motions (random and swept-sine, q = 800 Pa, tau = 1) on a Mach x
    alpha grid; free responses at the interior conditions at two dynamic
    pressures and two thickness factors. Records are marked
    ``solver.kind = "synthetic"``.
    """
    from .synthetic import (
        SyntheticAero,
        forced_motion_record,
        free_response_record,
        synthetic_shell,
    )

    aero = SyntheticAero(synthetic_shell())
    machs = (0.3, 0.45, 0.6, 0.75) if quick else (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
    alphas = (0.0, 45.0, 90.0) if quick else (0.0, 30.0, 60.0, 90.0)
    duration = 5.0
    recs = []
    k = seed
    for m in machs:
        for a in alphas:
            for sig in ("random", "chirp"):
                recs.append(
                    forced_motion_record(
                        aero,
                        mach=m,
                        alpha_deg=a,
                        q_dyn=800.0,
                        signal=sig,
                        seed=k,
                        duration=duration,
                    )
                )
                k += 1
    interior = [(m, a) for m in machs[1:-1] for a in alphas[1:-1]]
    for m, a in interior:
        recs.append(
            forced_motion_record(
                aero, mach=m, alpha_deg=a, q_dyn=800.0, signal="3211", seed=k, duration=duration
            )
        )
        k += 1
        for q in (600.0, 1000.0):
            for tau in (1.0,) if quick else (1.0, 1.4):
                recs.append(
                    free_response_record(
                        aero, mach=m, alpha_deg=a, q_dyn=q, tau=tau, duration=duration
                    )
                )
        if progress:
            progress(f"synthetic runs at Mach {m}, alpha {a}")
    return recs
