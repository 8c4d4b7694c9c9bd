"""Stability of a response: logarithmic decay rate (Eq. 23), PSD and dominant frequency."""

from .decay import (
    CLASSES,
    DEFAULT_TOL,
    DecayBatch,
    DecayOptions,
    DecayResult,
    classify,
    decay_rate,
    decay_rates_batch,
    decay_summary,
    modal_decay_rates,
)
from .spectral import AnalysisError, dominant_frequency, psd, sampling_interval

__all__ = [
    "CLASSES",
    "DEFAULT_TOL",
    "AnalysisError",
    "DecayBatch",
    "DecayOptions",
    "DecayResult",
    "classify",
    "decay_rate",
    "decay_rates_batch",
    "decay_summary",
    "modal_decay_rates",
    "psd",
    "dominant_frequency",
    "sampling_interval",
]
