"""Power spectral density and dominant frequency of a response (paper Fig. 14)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import signal
from scipy.fft import next_fast_len, rfft, rfftfreq

from ..config import ConfigError, check_array
from . import kernels

__all__ = ["AnalysisError", "psd", "dominant_frequency", "sampling_interval"]


class AnalysisError(ConfigError):
    """A signal cannot be analysed (flat, too short, not oscillating, non-finite ...)."""


def _signal(t, x, min_samples: int = 8) -> tuple[np.ndarray, np.ndarray]:
    t = check_array("t", np.atleast_1d(t), shape=(None,), finite_values=False)
    x = check_array("x", np.atleast_1d(x), shape=(t.shape[0],), finite_values=False)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise AnalysisError(f"t[{bad[0]}] = {t[bad[0]]!r}: times must be finite")
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise AnalysisError(
            f"x[{bad[0]}] = {x[bad[0]]!r} at t = {t[bad[0]]:.6g}: the signal is not finite there "
            "(a run that blew up); analyse a window that ends before it"
        )
    if t.shape[0] < min_samples:
        raise AnalysisError(f"signal too short: {t.shape[0]} samples, need at least {min_samples}")
    return t, x


def sampling_interval(t, rtol: float = 1e-6) -> float:
    """The uniform sampling interval of ``t``; refuses non-uniform or decreasing times."""
    t = np.asarray(t, dtype=float)
    dts = np.diff(t)
    if np.any(dts <= 0):
        i = int(np.flatnonzero(dts <= 0)[0])
        raise AnalysisError(f"t must be strictly increasing (t[{i}] = {t[i]!r}, t[{i + 1}] = {t[i + 1]!r})")
    dt = (t[-1] - t[0]) / (t.shape[0] - 1)
    dev = np.max(np.abs(dts - dt))
    if dev > rtol * dt + 1e-12 * max(abs(t[0]), abs(t[-1])):
        raise AnalysisError(f"t is not uniformly sampled (step deviates by {dev:.3g} from the mean {dt:.6g}); "
                            "resample the signal onto a uniform grid first")
    return float(dt)


def psd(t, x, *, nperseg: int | None = None, detrend: str = "linear", window: str = "hann",
        **welch_kw) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density by Welch's method (scipy.signal.welch).

    Parameters
    ----------
    t, x : (n,) array_like
        Uniformly sampled times [s] and signal.
    nperseg : int, optional
        Segment length; default the power of two nearest to n/4 (at least 64,
        at most n), i.e. about 7 half-overlapping segments.
    detrend, window :
        Passed to ``scipy.signal.welch`` (default: remove a linear trend per
        segment, Hann window).

    Returns
    -------
    f : ndarray [Hz]
    pxx : ndarray [x^2 / Hz]
    """
    t, x = _signal(t, x)
    dt = sampling_interval(t)
    n = x.shape[0]
    if nperseg is None:
        nperseg = int(min(n, max(64, 2 ** round(np.log2(max(n / 4, 1))))))
    return signal.welch(x, fs=1.0 / dt, nperseg=int(nperseg), detrend=detrend, window=window, **welch_kw)


@dataclass(frozen=True)
class _Spectral:
    """Per (length, step) set-up of the spectra: Hann window, padded length, frequencies."""

    window: np.ndarray  # periodic Hann of n samples (scipy.signal.windows.hann(n, sym=False))
    nfft: int  # zero-padded length of the peak search (8 n, FFT-friendly)
    f_pad: np.ndarray  # rfftfreq(nfft, dt)
    f: np.ndarray  # rfftfreq(n, dt): the periodogram's frequencies


@lru_cache(maxsize=64)
def _spectral(n: int, dt: float) -> _Spectral:
    nfft = next_fast_len(8 * n)
    return _Spectral(window=signal.windows.hann(n, sym=False), nfft=nfft,
                     f_pad=rfftfreq(nfft, dt), f=rfftfreq(n, dt))


def _peak_frequency(t, x, dt, sp: _Spectral, fmin, fmax, detrend: str) -> float:
    """Body of :func:`dominant_frequency` for checked, uniformly sampled ``t, x``."""
    n = x.shape[0]
    if detrend == "linear":
        xd = np.empty(n)
        kernels.linear_detrend(x, xd)
    elif detrend == "constant":
        xd = x - x.mean()
    else:
        raise ConfigError(f"detrend = {detrend!r}: must be 'linear' or 'constant'")
    scale, _ = kernels.max_abs_and_ptp(x)
    if kernels.max_abs_and_ptp(xd)[1] <= 1e-12 * scale:
        raise AnalysisError("signal is flat (nothing left after removing its trend)")
    wx = sp.window * xd
    spec = np.abs(rfft(wx, n=sp.nfft)) ** 2
    f = sp.f_pad
    lo = 1.5 / (n * dt) if fmin is None else float(fmin)
    hi = 0.5 / dt if fmax is None else float(fmax)
    band = (f >= lo) & (f <= hi)
    if not np.any(band):
        raise AnalysisError(f"no frequency in the search band [{lo:.4g}, {hi:.4g}] Hz for this signal")
    k = int(np.flatnonzero(band)[np.argmax(spec[band])])
    df = f[1] - f[0]
    # refine: maximise |sum_n w_n x_n exp(-2 pi i f t_n)|^2 on the neighbouring bins
    a, b = max(f[k] - df, lo, 0.0), min(f[k] + df, hi)
    if b <= a:
        return float(f[k])
    return float(kernels.refine_peak(t - t[0], wx, a, b, 1e-7 * df, 500, kernels.is_uniform(t)))


def dominant_frequency(t, x, *, fmin: float | None = None, fmax: float | None = None,
                       detrend: str = "linear") -> float:
    """Frequency [Hz] of the largest spectral peak, refined below the FFT bin.

    A Hann-windowed periodogram zero-padded 8 times locates the peak; the
    frequency is then refined by maximising the windowed discrete-time Fourier
    transform ``|sum_n w_n x_n exp(-2 pi i f t_n)|^2`` on the neighbouring bins
    (bounded Brent search, :func:`fsi_core.analysis.kernels.refine_peak`),
    which resolves a clean sinusoid's frequency to ~1e-6 of a bin.

    Parameters
    ----------
    fmin, fmax : float, optional
        Search band [Hz]; default from 1.5 cycles per record to Nyquist
        (below 1.5 cycles per record a "peak" is a trend, not an oscillation).
    detrend : {"linear", "constant"}
        Trend removed before the transform.
    """
    t, x = _signal(t, x)
    dt = sampling_interval(t)
    return _peak_frequency(t, x, dt, _spectral(x.shape[0], dt), fmin, fmax, detrend)
