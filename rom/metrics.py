"""Error measures of the ROM validation (issue 7)."""

from __future__ import annotations

import numpy as np

__all__ = ["nrmse", "delta_mae", "class_agreement"]


def nrmse(pred, true) -> np.ndarray:
    """Normalised RMS error per mode: ``rms(pred - true) / std(true)``.

    Normalised by the standard deviation of the truth about its mean, so a
    model that predicts only the correct mean (static) part scores 1 and an
    error in the static part counts against the dynamic amplitude. A mode with
    a constant true GAF is normalised by ``|mean|`` instead.
    """
    p = np.asarray(pred, dtype=float)
    t = np.asarray(true, dtype=float)
    if p.shape != t.shape:
        raise ValueError(f"nrmse: prediction shape {p.shape} differs from truth {t.shape}")
    p2, t2 = p.reshape(p.shape[0], -1), t.reshape(t.shape[0], -1)
    sd = t2.std(axis=0)
    ref = np.where(sd > 0, sd, np.maximum(np.abs(t2.mean(axis=0)), np.finfo(float).tiny))
    return np.sqrt(np.mean((p2 - t2) ** 2, axis=0)) / ref


def delta_mae(pred, true) -> float:
    """Mean absolute error of the decay rate (per cycle) over all finite entries."""
    p, t = np.asarray(pred, dtype=float), np.asarray(true, dtype=float)
    ok = np.isfinite(p) & np.isfinite(t)
    return float(np.mean(np.abs(p[ok] - t[ok]))) if ok.any() else float("nan")


def class_agreement(pred, true) -> float:
    """Fraction of (run, mode) entries whose stability class agrees."""
    p, t = np.asarray(pred, dtype=object).ravel(), np.asarray(true, dtype=object).ravel()
    if p.shape != t.shape:
        raise ValueError(f"class_agreement: {p.shape} predictions for {t.shape} truths")
    return float(np.mean(p == t)) if p.size else float("nan")
