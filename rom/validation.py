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
5. Dynamic-pressure scaling (:func:`dynamic_pressure_check`): forced-motion
   runs at one (Mach, alpha) and two dynamic pressures with the same
   non-dimensional motion must give the same GAF coefficients
   (:func:`rom.scaling.scaling_collapse` on the full-solver runs), and a ROM
   must predict both equally well.
"""

from __future__ import annotations

import math
import logging
import time

import numpy as np

from fsi_core.analysis.verdict import mode_verdicts
from fsi_core.config import ConfigError

from .coupled import ensemble_verdict
from .hull import ConditionHull
from .metrics import class_agreement, delta_mae, nrmse
from .scaling import sequence_from_record

__all__ = [
    "split_by_condition",
    "evaluate_family",
    "dynamic_pressure_check",
    "load_records",
    "train_families",
    "synthetic_records_for_validation",
    "flutter_reference",
    "flutter_validation",
    "screen_identification",
    "one_per_condition",
    "synthetic_identification_records",
    "EIGEN_FAMILY_PARAMS",
    "FLUTTER_TARGETS",
    "TARGETS",
    "FAMILY_PARAMS",
]

log = logging.getLogger(__name__)

#: Issue 7's targets.
TARGETS = {"delta_mae": 0.01, "class_agreement": 0.9, "speedup": 1e4}
#: Issue 13's targets of the eigen route: held-out q_f error, lower than the quasi-steady
#: baseline's, and the speed-up of a whole q_f map over the full-solver runs it replaces.
FLUTTER_TARGETS = {"q_flutter_rel_error": 0.10, "beats_quasi_steady": True, "map_speedup": 1e4}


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


def _strictly_inside(points: np.ndarray, c) -> bool:
    """``c`` lies inside the convex hull of ``points`` and off its boundary (unit-box coordinates)."""
    from scipy.spatial import ConvexHull, QhullError

    hull = ConditionHull(points)
    if hull.dim < 2:
        return False
    u = hull.to_unit(np.asarray(points, dtype=float))
    p = hull.to_unit(np.asarray([c], dtype=float))[0]
    try:
        eq = ConvexHull(u).equations  # rows (n, d): n . x + d <= 0 inside
    except QhullError:
        return False
    return bool(np.max(eq[:, :-1] @ p + eq[:, -1]) < -1e-6)


def split_by_condition(records, *, held_out_fraction: float = 0.25, seed: int = 0,
                       gaf_holdout: int = 1):
    """Split records into (train_forced, test_forced, test_free, held_out_conditions).

    Whole flight conditions (Mach, alpha) are held out, each inside the hull
    of the training conditions (interpolation, which is what a ROM is trusted
    for), so no run of a held-out condition is used in training:

    * free responses at conditions that have no forced-motion run (the
      reference dataset's design: its validation conditions) are test runs as
      they are. So that the GAF error is measured too, ``gaf_holdout``
      forced-motion conditions are held out as well, drawn in a seeded order
      among those strictly inside the hull of the other forced conditions
      first (then on its boundary), keeping every free-response condition
      inside the training hull;
    * where free responses share conditions with forced-motion runs (e.g. the
      synthetic datasets), about ``held_out_fraction`` of those conditions are
      held out, drawn in a seeded order that alternates conditions with and
      without a divergent free response;
    * without free responses, about ``held_out_fraction`` of all conditions.

    ``held_out_conditions`` lists every condition of a test run.
    """
    if not 0 < held_out_fraction < 1:
        raise ConfigError(f"held_out_fraction = {held_out_fraction!r}: must lie in (0, 1)")
    if not (isinstance(gaf_holdout, (int, np.integer)) and gaf_holdout >= 0):
        raise ConfigError(f"gaf_holdout = {gaf_holdout!r}: must be an integer >= 0")
    forced = sorted({_condition(r) for r in records
                     if r.kind == "forced_motion" and r.status == "completed"})
    with_free = {_condition(r) for r in records if r.kind == "free_response"}
    free_only = sorted(with_free - set(forced))
    shared = with_free & set(forced)
    divergent = {
        _condition(r) for r in records if r.kind == "free_response" and r.is_divergent_result
    }
    rng = np.random.default_rng(seed)
    order = [forced[i] for i in rng.permutation(len(forced))]
    if shared:
        want = max(1, int(round(held_out_fraction * len(shared))))
        # candidates with a divergent and with no divergent free response alternate, so the
        # test holds both classes where the data allow it
        div = [c for c in order if c in shared and c in divergent]
        conv = [c for c in order if c in shared and c not in divergent]
        alt = [c for pair in zip(div, conv, strict=False) for c in pair]
        alt += div[len(alt) // 2 :] + conv[len(alt) // 2 :]
        order = alt + [c for c in order if c not in shared]
    elif free_only:
        want = int(gaf_holdout)
        # interior conditions first: their GAFs are interpolated from all sides
        inner = [c for c in order
                 if _strictly_inside(np.array([x for x in forced if x != c]), c)]
        order = inner + [c for c in order if c not in inner]
    else:
        want = max(1, int(round(held_out_fraction * len(forced))))
    held: list = []
    for c in order:
        if len(held) == want:
            break
        trial = held + [c]
        rest = np.array([x for x in forced if x not in trial])
        if rest.shape[0] < 1:
            continue
        hull = ConditionHull(rest)
        must = np.array(trial + free_only)
        if np.all(hull.contains(must[:, 0], must[:, 1], tol=1e-6)):
            held = trial
    if not held and not free_only:
        raise ConfigError(
            "no condition can be held out inside the hull of the others "
            f"({len(forced)} forced-motion conditions); add conditions or validate on other runs"
        )
    hs = set(held) | set(free_only)
    train = [
        r
        for r in records
        if r.kind == "forced_motion" and _condition(r) not in hs and r.status == "completed"
    ]
    test_forced = [r for r in records if r.kind == "forced_motion" and _condition(r) in hs]
    test_free = [r for r in records if r.kind == "free_response" and _condition(r) in hs]
    return train, test_forced, test_free, sorted(hs)


def dynamic_pressure_check(records, models: dict | None = None) -> list[dict]:
    """The dynamic-pressure scaling of :mod:`rom.scaling` checked on full-solver runs.

    For every (Mach, alpha) with completed forced-motion runs at two or more
    dynamic pressures, each run is compared with the run at the most common
    dynamic pressure there (the reference): ``collapse`` is
    :func:`rom.scaling.scaling_collapse` of their non-dimensional sequences
    (input mismatch, coefficient NRMSE, static offset: ~0 when the scaling
    holds and the motions agree), and, per model in ``models`` (name ->
    fitted ROM), the GAF NRMSE of its prediction of each run (static part
    included) with ``in_training`` telling whether the run was used to fit it.
    """
    from collections import defaultdict

    from .scaling import scaling_collapse

    groups = defaultdict(list)
    for r in records:
        if r.kind == "forced_motion" and r.status == "completed":
            groups[_condition(r)].append(r)
    out = []
    for cond, runs in sorted(groups.items()):
        qs = [float(r.config["flight"]["q_dyn"]) for r in runs]
        if len(set(qs)) < 2:
            continue
        q_ref = max(set(qs), key=lambda q: (qs.count(q), q))
        ref = runs[qs.index(q_ref)]
        sa = sequence_from_record(ref)
        for r, q in zip(runs, qs, strict=True):
            if q == q_ref:
                continue
            entry = {
                "condition": list(cond),
                "q_dyn": [q_ref, q],
                "run_ids": [ref.run_id, r.run_id],
                "collapse": scaling_collapse(sa, sequence_from_record(r)),
                "models": {},
            }
            for name, rom in (models or {}).items():
                entry["models"][name] = {
                    "gaf_nrmse": [float(nrmse(rom.predict(x), x.histories["gaf"]).mean())
                                  for x in (ref, r)],
                    "in_training": [x.run_id in set(rom.train_run_ids_) for x in (ref, r)],
                }
            out.append(entry)
    return out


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
        ev = ensemble_verdict(out["delta"], out["stderr"], out["tripped"], rom.central)
        d, cl = ev["delta"], ev["class"]
        d_rom.append(d)
        c_rom.append(list(cl))
        s = rec.summary
        d_full.append(np.asarray(s.get("delta", [np.nan] * rom.n_modes_), dtype=float))
        # the full run's verdicts under the same rule (classes stored by an older rule re-judged)
        c_full.append(list(mode_verdicts(s.get("class"), d_full[-1], s.get("delta_stderr"))
                           if s.get("class") is not None else ["undetermined"] * rom.n_modes_))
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
                    "class_rom": c_rom[-1],
                    "class_full": c_full[-1],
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


# ---------------------------------------------------------------------------
# Issue 13: the eigen route on held-out conditions
# ---------------------------------------------------------------------------


def screen_identification(records, *, identify=None) -> tuple[list, list]:
    """Split forced-motion records into those the identification accepts and those it refuses.

    A refused run (e.g. a mode's band coherence below the threshold: the buffet dominates
    the motion-driven force there) is no training or reference data. Returns ``(usable,
    refused)`` with ``refused`` = ``[{"run_id", "mach", "alpha_deg", "reason"}]``. The check
    is the identification itself with two replicates (the fit's acceptance tests all run).
    """
    from fsi_core.analysis.frf import IdentificationError, identify_gaf_from_record

    kw = dict(identify or {})
    kw["n_replicates"] = 2
    usable, refused = [], []
    for rec in records:
        try:
            identify_gaf_from_record(rec, **kw)
        except IdentificationError as exc:
            fl = rec.config.get("flight") or {}
            refused.append({"run_id": rec.run_id, "mach": fl.get("mach"),
                            "alpha_deg": fl.get("alpha_deg"), "reason": str(exc)})
            continue
        usable.append(rec)
    return usable, refused


def one_per_condition(records) -> tuple[list, list]:
    """One identification run per (Mach, alpha): the smallest time step, then the first seed.

    A parametric model takes one identification per condition; repeats (another multisine
    realisation, another step) are left out and returned as ``[{"run_id", "mach",
    "alpha_deg", "reason"}]``.
    """
    def key(rec):
        run = rec.config.get("run") or {}
        ex = run.get("excitation") or {}
        return (float(run.get("dt", math.inf)), int(ex.get("seed") or 0), rec.run_id)

    by = {}
    for rec in records:
        fl = rec.config.get("flight") or {}
        by.setdefault((float(fl.get("mach")), float(fl.get("alpha_deg"))), []).append(rec)
    kept, left = [], []
    for (m, a), recs in by.items():
        recs = sorted(recs, key=key)
        kept.append(recs[0])
        for r in recs[1:]:
            left.append({"run_id": r.run_id, "mach": m, "alpha_deg": a,
                         "reason": f"a repeat at this condition; run {recs[0].run_id} (smallest time "
                                   "step, then first seed) is used"})
    return kept, left


def flutter_reference(records, *, identify=None, progress=None) -> list[dict]:
    """The eigen route on held-out full runs: each forced-motion record identified on its own.

    Returns per record ``{"mach", "alpha_deg", "velocity", "aero", "replicates", "frf",
    "run_id", "wall_s"}`` (``frf`` a :class:`rom.parametric.ConditionFRF`), from
    :func:`fsi_core.analysis.frf.identify_gaf_from_record` (``identify``: its keywords).
    """
    from fsi_core.analysis.frf import identify_gaf_from_record

    from .parametric import ConditionFRF

    out = []
    for rec in records:
        if rec.kind != "forced_motion":
            continue
        sq = sequence_from_record(rec)
        ident = identify_gaf_from_record(
            rec, condition={"velocity": sq.velocity, "run_id": sq.run_id}, **dict(identify or {}))
        from fsi_core.analysis.statespace import AeroStateSpace

        meta = dict(ident.model.meta, velocity=sq.velocity)
        aero = AeroStateSpace(A=ident.model.A, B=ident.model.B, C=ident.model.C, D0=ident.model.D0,
                              D1=ident.model.D1, D2=ident.model.D2, meta=meta)
        out.append({"mach": sq.mach, "alpha_deg": sq.alpha_deg, "velocity": sq.velocity,
                    "aero": aero, "replicates": list(ident.replicates), "run_id": sq.run_id,
                    "frf": ConditionFRF.from_identification(ident, velocity=sq.velocity,
                                                            mach=sq.mach, alpha_deg=sq.alpha_deg),
                    "wall_s": float(rec.summary.get("wall_s", float("nan")))})
        if progress:
            progress(f"reference: identified Mach {sq.mach:g}, alpha {sq.alpha_deg:g}")
    return out


def _qf_capped(fp, qmin, qmax) -> float:
    """q_f, or the end of the swept range it lies beyond (censored): the bottom when a mode
    already grows at the first q (``unstable_at_start``), else the top."""
    if fp.found:
        return float(fp.q_flutter)
    return float(qmin) if fp.unstable_at_start else float(qmax)


def _governing_class(verdicts) -> str:
    from fsi_core.analysis.verdict import governing

    d = np.array([v.value for v in verdicts])
    c = np.array([v.cls for v in verdicts], dtype=object)
    return governing(d, c)[1]


def flutter_validation(models: dict, reference: list, model, q_dyn, *, free_records=(),
                       q_damping: float = 800.0, damping_ratios=None, truth=None,
                       baseline: str = "quasi_steady", progress=None) -> dict:
    """Issue 13's metrics of the eigen route of each ROM on held-out conditions.

    Parameters
    ----------
    models : dict
        Name -> fitted ROM with an eigen route (:func:`rom.parametric.rom_replicates`:
        :class:`~rom.parametric.ParametricAero`, the Volterra and quasi-steady families,
        anything with ``linear_statespace``).
    reference : list of dict
        :func:`flutter_reference` of the held-out forced-motion runs (never trained on).
    model : ModalModel
        The structure at tau = 1 (``damping_ratios`` overrides its damping).
    q_dyn : array_like
        The dynamic pressures of every sweep [Pa]; a ``q_f`` outside it counts as its top.
    free_records : list of RunRecord
        Held-out free responses: the decisive ones (class not ``undetermined`` under
        the one verdict rule: interval of delta excludes 0) are the class check.
    q_damping : float
        Dynamic pressure of the mode-1 damping comparison [Pa].
    truth : callable, optional
        ``truth(mach, alpha_deg, velocity) -> AeroStateSpace`` (synthetic data): the
        errors against the known system are reported too (``*_vs_truth``).
    baseline : str
        The name in ``models`` of the quasi-steady control.

    Returns
    -------
    dict
        Per family: ``q_flutter_rel_error`` (mean over held-out conditions of
        ``|q_f - q_f,ref| / q_f,ref``; a q_f beyond the sweep counts as the end it lies
        beyond: the top for no crossing, the bottom when a mode already grows at the
        first q), its max, ``n_reference_crossing`` (held-out conditions whose
        reference crosses inside the sweep) and ``n_both_censored`` (model and
        reference beyond the same end: error 0 by censoring, not a measured agreement),
        ``mode1_damping_mae`` (mean ``|delta_1 - delta_1,ref|`` per cycle at
        ``q_damping``), ``frf_rel_error`` (:func:`rom.parametric.frf_error` on the
        reference's coherent samples, mean), ``class_agreement_decisive`` (fraction of
        decisive free responses whose class the eigen route reproduces at the run's
        q and tau; an ``undetermined`` eigen verdict counts as a miss; NaN without
        decisive runs), ``n_decisive``, ``beats_quasi_steady``, ``points`` (per
        condition), ``eval_s`` (median seconds of one condition's nominal sweep).
    """
    from fsi_core.analysis.flutter import eigen_sweep
    from fsi_core.analysis.verdict import governing, mode_verdicts

    from .parametric import _structure, eigen_flutter, frf_error, rom_replicates
    from .scaling import mode_scale as _mode_scale

    q = np.asarray(q_dyn, dtype=float)
    qmin, qmax = float(q.min()), float(q.max())
    base = model if model.is_mass_normalised else model.mass_normalised()
    s = _mode_scale(base)
    st = _structure(base, 1.0, damping_ratios)
    ref_rows = []
    for r in reference:
        sw = eigen_sweep(st, r["aero"], q, replicates=r["replicates"] or None)
        true_qf = None
        if truth is not None:
            true_qf = _qf_capped(eigen_sweep(st, truth(r["mach"], r["alpha_deg"], r["velocity"]),
                                             q).flutter, qmin, qmax)
        ref_rows.append({"qf": _qf_capped(sw.flutter, qmin, qmax), "ci": sw.flutter.q_flutter_ci,
                         "status": sw.flutter.status,
                         "delta1": float(sw.damping_at(q_damping)["delta"][0]),
                         "true_qf": true_qf})
    decisive = []
    for rec in free_records:
        sm = rec.summary
        cl = mode_verdicts(sm.get("class"), sm.get("delta"), sm.get("delta_stderr"))
        d = np.asarray(sm.get("delta", [np.nan] * len(cl)), dtype=float)
        _, c = governing(d, np.asarray(cl, dtype=object), divergent=bool(rec.is_divergent_result))
        if c != "undetermined":
            decisive.append((rec, c))
    out = {}
    for name, rom in models.items():
        pts, errs, dmae, frf, evs, errs_t = [], [], [], [], [], []
        both_censored = 0
        for r, rr in zip(reference, ref_rows, strict=True):
            t0 = time.perf_counter()
            nominal, _ = rom_replicates(rom, r["mach"], r["alpha_deg"], velocity=r["velocity"],
                                        mode_scale=s)
            try:
                sw = eigen_sweep(st, nominal, q)
            except ConfigError as exc:  # e.g. its apparent mass makes M - q D2 indefinite in range
                errs.append(math.inf)
                pts.append({"mach": r["mach"], "alpha_deg": r["alpha_deg"], "q_flutter_ref_pa": rr["qf"],
                            "failed": f"the model's eigen sweep over [{q[0]:g}, {q[-1]:g}] Pa "
                                      f"fails: {exc}", "rel_error": math.inf})
                continue
            evs.append(time.perf_counter() - t0)
            qf = _qf_capped(sw.flutter, qmin, qmax)
            e = abs(qf - rr["qf"]) / rr["qf"]
            if sw.flutter.status == rr["status"] != "flutter":
                both_censored += 1  # both beyond the same end of the range: error 0 by censoring
            d1 = float(sw.damping_at(q_damping)["delta"][0])
            fe = frf_error(nominal, r["frf"])
            errs.append(e)
            dmae.append(abs(d1 - rr["delta1"]))
            frf.append(fe)
            row = {"mach": r["mach"], "alpha_deg": r["alpha_deg"], "q_flutter_pa": qf,
                   "status": sw.flutter.status, "q_flutter_ref_pa": rr["qf"],
                   "q_flutter_ref_ci": rr["ci"], "reference_status": rr["status"], "rel_error": e,
                   "mode1_delta": d1, "mode1_delta_ref": rr["delta1"], "frf_rel_error": fe}
            if rr["true_qf"] is not None:
                row["q_flutter_true_pa"] = rr["true_qf"]
                row["rel_error_vs_truth"] = abs(qf - rr["true_qf"]) / rr["true_qf"]
                errs_t.append(row["rel_error_vs_truth"])
            pts.append(row)
        agree = []
        for rec, c_full in decisive:
            f = rec.config["flight"]
            tau = float((rec.config.get("structure") or {}).get("tau", 1.0))
            try:
                sw = eigen_flutter(rom, model, mach=float(f["mach"]), alpha_deg=float(f["alpha_deg"]),
                                   q_dyn=[float(f["q_dyn"])],
                                   temperature=float(f.get("temperature", 288.15)),
                                   tau=tau, damping_ratios=damping_ratios)
            except ConfigError:  # the model cannot be analysed there: it does not agree
                agree.append(False)
                continue
            ev = sw.damping_at(float(f["q_dyn"]))
            if "verdicts" in ev:
                c_rom = _governing_class(ev["verdicts"])
            else:  # a single-member ROM: its eigenvalue is exact for the model (stderr 0)
                from fsi_core.analysis.verdict import classify_estimate

                c_rom = governing(ev["delta"], classify_estimate(ev["delta"],
                                                                 np.zeros_like(ev["delta"])))[1]
            agree.append(c_rom == c_full)
        failed = [p["failed"] for p in pts if "failed" in p]
        out[name] = {
            "n_failed": len(failed),
            "failures": failed,
            "q_flutter_rel_error": float(np.mean(errs)) if errs else float("nan"),
            "q_flutter_rel_error_max": float(np.max(errs)) if errs else float("nan"),
            "mode1_damping_mae": float(np.mean(dmae)) if dmae else float("nan"),
            "frf_rel_error": float(np.nanmean(frf)) if frf else float("nan"),
            "class_agreement_decisive": float(np.mean(agree)) if agree else float("nan"),
            "n_decisive": len(agree),
            "n_reference_crossing": sum(rr["status"] == "flutter" for rr in ref_rows),
            "n_both_censored": both_censored,
            "eval_s": float(np.median(evs)) if evs else float("nan"),
            "points": pts,
        }
        if errs_t:
            out[name]["q_flutter_rel_error_vs_truth"] = float(np.mean(errs_t))
        if progress:
            progress(f"{name}: held-out q_f error {out[name]['q_flutter_rel_error']:.3f}")
    qs = out.get(baseline, {}).get("q_flutter_rel_error", float("nan"))
    for name, v in out.items():
        v["beats_quasi_steady"] = (None if name == baseline or not np.isfinite(qs)
                                   else bool(v["q_flutter_rel_error"] < qs))
    return out


#: Hyper-parameters of the eigen-route families (trained on identification runs): the
#: Volterra and quasi-steady families with per-condition GCV (no common shrinkage,
#: VolterraGAF.ridge_selection), the parametric model with the identification's replicates
#: and no apparent-mass term (``n_poly = 2``): a light fluid on a heavy shell has an added
#: mass far below what band-limited data resolve (on the fairing |q D2| ~ 0.004 of the modal
#: mass at 800 Pa), and fitted on common poles it took the unphysical sign and, at the
#: interpolated and even at a training condition, made M - q D2 indefinite inside the q range
#: (measured on the coarse fairing's identification runs: at 8.0 kPa, Ma 0.6 / 70 deg,
#: held out, and 3.2 kPa, Ma 0.8 / 70 deg); without it every condition sweeps.
EIGEN_FAMILY_PARAMS = {
    "default": {
        "parametric_aero": dict(identify={"n_replicates": 50}, n_poly=2),
        "volterra": dict(n_basis=6, n_bootstrap=8, random_state=0, ridge_selection="gcv"),
        "quasi_steady": dict(ridge_selection="gcv"),
    },
    "quick": {
        "parametric_aero": dict(identify={"n_replicates": 20}, max_poles=4, n_poly=2),
        "volterra": dict(n_basis=4, n_bootstrap=4, random_state=0, ridge_selection="gcv",
                         pole_grid=(0.2, 0.8, 3.2)),
        "quasi_steady": dict(ridge_selection="gcv"),
    },
}


def synthetic_identification_records(*, quick: bool = False, seed: int = 0, progress=None) -> list:
    """Synthetic identification runs (periodic multisine + coloured buffet) and free responses.

    :func:`rom.synthetic.identification_record` on a Mach x alpha grid (quick: 2 modes,
    Mach 0.3-0.7 by 0.1 x alpha 0/30/60/90; else 4 modes on the issue's map grid Mach
    0.2-0.8 by 0.1 x alpha 0/20/45/70/90) at 800 Pa, buffet RMS 0.3 (mode 1) and 0.1 (others)
    of the motion-driven GAF; free responses (no buffet) at the interior conditions at
    600 and 1000 Pa. Records are marked ``solver.kind = "synthetic"``.
    """
    from .synthetic import SyntheticAero, free_response_record, identification_record, synthetic_shell

    aero = SyntheticAero(synthetic_shell())
    nm = 2 if quick else 4
    machs = (0.3, 0.4, 0.5, 0.6, 0.7) if quick else (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
    alphas = (0.0, 30.0, 60.0, 90.0) if quick else (0.0, 20.0, 45.0, 70.0, 90.0)
    buffet = (0.3,) + (0.1,) * (nm - 1)
    recs = []
    k = seed
    for m in machs:
        for a in alphas:
            recs.append(identification_record(aero, mach=m, alpha_deg=a, q_dyn=800.0, buffet=buffet,
                                              n_modes=nm, seed=k))
            k += 1
        if progress:
            progress(f"synthetic identification runs at Mach {m}")
    for m in machs[1:-1]:
        for a in alphas[1:-1]:
            for q in (600.0, 1000.0):
                recs.append(free_response_record(aero, mach=m, alpha_deg=a, q_dyn=q, n_modes=nm,
                                                 duration=5.0))
    return recs
