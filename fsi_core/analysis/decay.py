"""Logarithmic decay rate of a response (Eq. 23 of the paper), done robustly.

The paper defines ``delta = ln(x_n / x_0) / n`` from the n-th and the initial
spike of the generalized displacement: delta > 0 diverges, delta < 0
converges. Taken literally on a CFD response this is fragile: the response
oscillates about a non-zero (often drifting) mean under the steady aerodynamic
load, it carries noise, and two spikes use two samples of the whole record.
:func:`decay_rate` therefore

1. finds the dominant frequency ``f_0`` (periodogram peak refined below the
   bin) and removes the static offset and its drift with a running mean over
   exactly one period ``T = 1 / f_0``. The running mean is a linear
   time-invariant (LTI) filter, and ``e^{s t}`` (``s = sigma + i omega``) is an
   eigenfunction of every LTI filter, so a damped or growing oscillation passes
   with its decay rate intact while constant and linear trends are removed
   exactly;
2. if other frequencies carry more than 10 % of the power (several modes in
   one signal), isolates the dominant one with a linear-phase FIR band-pass
   (again LTI: only the exact "valid" part of the convolution is kept);
3. identifies the cycles from the extrema of a Savitzky-Golay-smoothed copy
   (quarter-period window; minimum spacing 0.6 T so noise cannot create
   spurious peaks; the longest run of alternating extrema above the noise,
   whose spacings must be odd multiples of T/2, else "not a regular
   oscillation");
4. measures the amplitude of each cycle by least squares over one period
   centred at its maximum, ``x ~ c0 + c1 s + a cos(omega s) + b sin(omega s)``
   (local offset and drift fitted away; noise averaged over the whole cycle
   rather than picked at a noisy maximum; first-order Rician bias removed),
   and keeps the longest run of cycles whose amplitude exceeds ``snr_min``
   standard errors (a tail decayed into noise biases ln A);
5. fits ``ln A_n = c + delta n`` over the cycle index n by least squares (Eq.
   23 over all spikes instead of two), with a heteroskedasticity-and-
   autocorrelation-consistent standard error (Newey & West 1987, Bartlett
   weights, 3 lags);
6. classifies ``divergent`` (delta > tol), ``critical`` (|delta| <= tol) or
   ``convergent`` (delta < -tol).

``DEFAULT_TOL = 1e-3`` per cycle: it is the accuracy to which the estimator is
verified on noisy synthetic signals (tests), so a smaller |delta| cannot be
told from zero; it is an amplitude change of 0.1 % per cycle (10 % over 100
cycles), a net damping ratio of about ``tol / (2 pi) = 1.6e-4``.

A flat, too short, too coarsely sampled, non-finite or non-oscillating signal
raises :class:`AnalysisError` (a :class:`~fsi_core.config.ConfigError`) that
says which, never a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal
from scipy.integrate import cumulative_trapezoid

from ..config import Config, ConfigError, nonnegative, one_of, positive
from .spectral import AnalysisError, _signal, dominant_frequency, sampling_interval

__all__ = [
    "DEFAULT_TOL",
    "CLASSES",
    "DecayOptions",
    "DecayResult",
    "decay_rate",
    "classify",
    "modal_decay_rates",
    "decay_summary",
]

#: Default critical band |delta| <= DEFAULT_TOL per cycle (see the module docstring).
DEFAULT_TOL = 1e-3
#: Extrema of the smoothed signal below this many noise standard deviations do
#: not count as oscillation (they only identify cycles; amplitudes use snr_min).
DETECT_SNR = 4.0
#: Below this fraction of the power within a factor 1.25 of the spectral peak
#: there is no dominant oscillation (white noise over 0..Nyquist puts ~10-30 %
#: there; one mode among three equal ones still ~33 %).
MIN_BAND_FRACTION = 0.25
#: Largest RMS scatter of ln(amplitude) about the fitted line: a genuine
#: oscillation at the required snr_min >= 10 scatters by <= ~0.1.
MAX_LN_SCATTER = 0.35
#: The classes of a response.
CLASSES = ("convergent", "critical", "divergent")


@dataclass(frozen=True)
class DecayOptions(Config):
    """Settings of :func:`decay_rate` (TOML section e.g. ``[analysis]``).

    Attributes
    ----------
    tol : float
        Critical band [1/cycle]: |delta| <= tol is "critical".
    min_cycles : float
        Fewest cycles the fitted amplitudes must span.
    t_start, t_end : float or None
        Analysis window [s] (skip the initial transient with ``t_start``).
    frequency_hz : float or None
        Oscillation frequency, if known; detected from the spectrum otherwise.
    fmin, fmax : float or None
        Band [Hz] in which the dominant frequency is searched.
    snr_min : float
        Extrema whose half-amplitude is below ``snr_min`` times the noise
        standard deviation of the smoothed signal are not used.
    min_samples_per_cycle : float
        Coarser sampling is refused (the extrema cannot be located).
    isolate : {"auto", "always", "never"}
        Band-pass the record around the dominant frequency before the
        analysis (FIR, pass band 0.9-1.1 f0, 40 dB beyond 0.8/1.2 f0; the
        'valid' part of the convolution is an exact LTI filter, so delta is
        unchanged, but ~20 cycles of record are used up). "auto" does it when
        less than 90 % of the power lies within a factor 1.25 of f0 (several
        modes in one signal).
    """

    tol: float = field(default=DEFAULT_TOL, metadata={"check": nonnegative})
    min_cycles: float = field(default=3.0, metadata={"check": positive})
    t_start: float | None = None
    t_end: float | None = None
    frequency_hz: float | None = field(default=None, metadata={"check": positive})
    fmin: float | None = field(default=None, metadata={"check": nonnegative})
    fmax: float | None = field(default=None, metadata={"check": positive})
    snr_min: float = field(default=10.0, metadata={"check": positive})
    min_samples_per_cycle: float = field(default=8.0, metadata={"check": positive})
    isolate: str = field(default="auto", metadata={"check": one_of("auto", "always", "never")})

    def check(self) -> None:
        if self.t_start is not None and self.t_end is not None and not self.t_end > self.t_start:
            raise ConfigError(f"DecayOptions.t_end = {self.t_end!r}: must be > t_start = {self.t_start!r}")


@dataclass(frozen=True, eq=False)
class DecayResult:
    """Outcome of :func:`decay_rate`.

    Attributes
    ----------
    delta : float
        Logarithmic decay rate per cycle (Eq. 23), > 0 growing.
    stderr : float
        Its standard error (HAC least squares).
    n_cycles : float
        Cycles spanned by the amplitudes used in the fit.
    cls : str
        "convergent", "critical" or "divergent" ("undetermined" only from
        :func:`modal_decay_rates` with ``on_error="record"``).
    window : (float, float)
        Time span [s] of the amplitudes used in the fit.
    peaks : (n, 2) ndarray
        ``(time, half-amplitude)`` of the extrema used.
    frequency_hz : float
        Oscillation frequency from the extrema spacing.
    offset : float
        Mean level (static offset) over the analysed record.
    tol : float
        Critical band used for ``cls``.
    error : str or None
        Why the analysis failed (``on_error="record"`` only).
    """

    delta: float
    stderr: float
    n_cycles: float
    cls: str
    window: tuple
    peaks: np.ndarray
    frequency_hz: float
    offset: float
    tol: float
    error: str | None = None

    @property
    def n_peaks(self) -> int:
        return int(self.peaks.shape[0])

    def to_dict(self) -> dict:
        return {"delta": self.delta, "delta_stderr": self.stderr, "n_cycles": self.n_cycles,
                "class": self.cls, "window": list(self.window), "frequency_hz": self.frequency_hz,
                "offset": self.offset, "tol": self.tol, "n_peaks": self.n_peaks, "error": self.error}


def classify(delta, tol: float = DEFAULT_TOL):
    """Class of a decay rate (scalar -> str, array -> array of str)."""
    d = np.asarray(delta, dtype=float)
    out = np.where(d > tol, "divergent", np.where(d < -tol, "convergent", "critical"))
    out = np.where(np.isnan(d), "undetermined", out)
    return str(out) if out.ndim == 0 else out


def _ols_hac(x, y, lags: int = 3):
    """Least-squares line y = c + b x with a Newey-West standard error of b."""
    n = x.shape[0]
    xm = x - x.mean()
    sxx = float(xm @ xm)
    b = float(xm @ (y - y.mean())) / sxx
    c = float(y.mean() - b * x.mean())
    e = y - (c + b * x)
    u = xm * e  # score of the slope
    s = float(u @ u)
    for lag in range(1, min(lags, n - 1) + 1):
        s += 2.0 * (1.0 - lag / (lags + 1.0)) * float(u[lag:] @ u[:-lag])
    var = max(s, float(u @ u)) / sxx**2 * n / max(n - 2, 1)  # small-sample factor n/(n-2)
    return b, c, math.sqrt(var)


def _extrema(xs, dt, n_period):
    """Extrema of the smoothed signal: (times, values, signs), alternating."""
    dist = max(1, int(0.6 * n_period))
    imax, _ = signal.find_peaks(xs, distance=dist)
    imin, _ = signal.find_peaks(-xs, distance=dist)
    idx = np.concatenate([imax, imin])
    sgn = np.concatenate([np.ones(imax.size), -np.ones(imin.size)])
    order = np.argsort(idx)
    idx, sgn = idx[order], sgn[order]
    # parabola through three samples: vertex offset and value
    ym, y0, yp = xs[idx - 1], xs[idx], xs[idx + 1]
    den = ym - 2.0 * y0 + yp
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(den != 0.0, 0.5 * (ym - yp) / den, 0.0)
    off = np.clip(off, -0.5, 0.5)
    val = y0 - 0.25 * (ym - yp) * off
    tpk = (idx + off) * dt
    # enforce alternation: of two same-sign neighbours keep the larger excursion
    keep = []
    for j in range(idx.size):
        if keep and sgn[keep[-1]] == sgn[j]:
            if sgn[j] * val[j] > sgn[keep[-1]] * val[keep[-1]]:
                keep[-1] = j
        else:
            keep.append(j)
    keep = np.asarray(keep, dtype=np.int64)
    return tpk[keep], val[keep], sgn[keep]


def _running_mean(t, x, period):
    """Centred running mean over one period where the window fits: (times, mean)."""
    integral = cumulative_trapezoid(x, t, initial=0.0)
    inner = (t >= t[0] + 0.5 * period) & (t <= t[-1] - 0.5 * period)
    tc = t[inner]
    mean = (np.interp(tc + 0.5 * period, t, integral) - np.interp(tc - 0.5 * period, t, integral)) / period
    return tc, mean


def _in_band_fraction(xd, dt, f0, ratio=1.25, lo=None, hi=None):
    """Fraction of the (Hann periodogram) power within [f0 / ratio, f0 * ratio],
    relative to the power in [lo, hi] (default: all frequencies above 0)."""
    f, pxx = signal.periodogram(xd, fs=1.0 / dt, window="hann", detrend=False)
    sel = f > 0
    if lo is not None:
        sel &= f >= lo
    if hi is not None:
        sel &= f <= hi
    total = float(pxx[sel].sum())
    if total == 0.0:
        return 0.0
    band = (f >= f0 / ratio) & (f <= f0 * ratio)
    return float(pxx[band].sum()) / total


def _bandpass_fir(f0, dt):
    """Linear-phase Kaiser band-pass: pass 0.9-1.1 f0, stop beyond 0.8 / 1.2 f0, 40 dB."""
    nyq = 0.5 / dt
    hi = min(1.15 * f0, 0.98 * nyq)
    numtaps, beta = signal.kaiserord(40.0, 0.1 * f0 / nyq)
    numtaps |= 1  # odd: integer group delay
    return signal.firwin(numtaps, [0.85 * f0, hi], window=("kaiser", beta), pass_zero=False, fs=1.0 / dt)


def _cycle_amplitudes(t, x, centres, omega, period):
    """Amplitude of the oscillation in one-period windows centred at ``centres``.

    In each window, least squares of ``x ~ c0 + c1 s + a cos(omega s) + b sin(omega s)``,
    ``s = t - t_j`` (the local offset and drift are fitted away). The fitted
    amplitude of a damped sinusoid is ``A(t_j)`` times a factor that is the same
    for every window (same shape relative to its centre), so ln A keeps the
    slope. Noise enters ``a, b`` linearly; the Rician bias of
    ``sqrt(a^2 + b^2)`` is removed to first order with
    ``E[a^2 + b^2] = A^2 + var(a) + var(b)``. Returns (amplitude, its std. error).
    """
    amp = np.empty(centres.shape[0])
    se = np.empty(centres.shape[0])
    for j, tj in enumerate(centres):  # one small (n_period x 4) fit per cycle
        i0, i1 = np.searchsorted(t, [tj - 0.5 * period, tj + 0.5 * period])
        s = t[i0:i1] - tj
        basis = np.stack([np.ones_like(s), s, np.cos(omega * s), np.sin(omega * s)], axis=1)
        coef, res, _, _ = np.linalg.lstsq(basis, x[i0:i1], rcond=None)
        dof = max(s.shape[0] - 4, 1)
        s2 = float(res[0]) / dof if res.size else 0.0
        cov_ab = np.linalg.inv(basis.T @ basis)[2:, 2:] * s2
        var = float(cov_ab[0, 0] + cov_ab[1, 1])
        rho2 = float(coef[2] ** 2 + coef[3] ** 2) - var
        amp[j] = math.sqrt(rho2) if rho2 > 0 else 0.0
        se[j] = math.sqrt(0.5 * var)
    return amp, se


def _longest_run(mask) -> slice:
    """Slice of the longest run of True in a boolean array (empty slice if none)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if starts.size == 0:
        return slice(0, 0)
    j = int(np.argmax(stops - starts))
    return slice(int(starts[j]), int(stops[j]))


def decay_rate(t, x, *, options: DecayOptions | None = None, **kw) -> DecayResult:
    """Logarithmic decay rate delta per cycle (Eq. 23) of an oscillating response.

    Parameters
    ----------
    t, x : (n,) array_like
        Uniformly sampled times [s] and response (e.g. one generalized
        displacement q_i).
    options : DecayOptions, optional
    **kw
        :class:`DecayOptions` fields (``tol``, ``t_start``, ``t_end``,
        ``min_cycles``, ``frequency_hz``, ``fmin``, ``fmax``, ``snr_min`` ...),
        overriding ``options``.

    Returns
    -------
    DecayResult

    Raises
    ------
    AnalysisError
        Flat, too short, coarsely sampled, non-finite or non-oscillating signal.
    """
    opts = DecayOptions(**kw) if options is None else (options.replace(**kw) if kw else options)
    t, x = _signal(t, x, min_samples=16)
    sel = np.ones(t.shape[0], dtype=bool)
    if opts.t_start is not None:
        sel &= t >= opts.t_start
    if opts.t_end is not None:
        sel &= t <= opts.t_end
    tw, xw = t[sel], x[sel]
    if tw.shape[0] < 16:
        raise AnalysisError(f"signal too short: {tw.shape[0]} samples in the window "
                            f"[{opts.t_start}, {opts.t_end}], need at least 16")
    dt = sampling_interval(tw)
    scale = float(np.max(np.abs(xw)))
    xd = signal.detrend(xw, type="linear")
    if scale == 0.0 or float(np.ptp(xd)) <= 1e-12 * scale:
        raise AnalysisError(f"signal is flat (peak-to-peak {float(np.ptp(xd)):.3g} about its trend, "
                            f"level {scale:.3g}); nothing oscillates")
    duration = tw[-1] - tw[0]
    # quadratic detrend for the spectrum: a curving mean must not pose as a peak
    sc = (tw - tw.mean()) / max(duration, 1e-300)
    xd = xw - np.polyval(np.polyfit(sc, xw, 2), sc)
    f0 = opts.frequency_hz or dominant_frequency(tw, xd, fmin=opts.fmin, fmax=opts.fmax)
    frac = _in_band_fraction(xd, dt, f0)  # of all the power: decides the isolation
    # dominance is judged within the search band, if one is given
    frac_band = _in_band_fraction(xd, dt, f0, lo=opts.fmin, hi=opts.fmax)
    if f0 * duration < 2.5:
        raise AnalysisError(f"signal does not oscillate: its spectrum peaks at {f0:.4g} Hz, fewer than "
                            "2.5 cycles over the record (a trend or a transient, or a far too short record)")
    if frac_band < MIN_BAND_FRACTION:
        raise AnalysisError(
            f"signal does not oscillate at a dominant frequency: only {100 * frac_band:.0f} % of its power "
            f"lies within a factor 1.25 of the spectral peak at {f0:.4g} Hz (broadband noise?)"
        )
    period = 1.0 / f0
    n_period = period / dt
    if n_period < opts.min_samples_per_cycle:
        raise AnalysisError(f"signal too coarsely sampled: {n_period:.1f} samples per cycle at "
                            f"{f0:.4g} Hz, need at least {opts.min_samples_per_cycle:g}")
    # one period is lost to the running mean, about one more to the per-cycle fits
    if duration < (opts.min_cycles + 2.0) * period:
        raise AnalysisError(f"signal too short: {duration:.4g} s is {duration / period:.2f} cycles of "
                            f"{f0:.4g} Hz; need at least min_cycles + 2 = {opts.min_cycles + 2:g}")

    # 1. offset and drift: running mean over one period (LTI; keeps e^{st} shape)
    tc, running_mean = _running_mean(tw, xw, period)
    offset = float(np.mean(running_mean))
    # 1b. other frequencies present (other modes in q_i): isolate the dominant one
    #     with a linear-phase FIR band-pass, 'valid' part only (exactly LTI there)
    if opts.isolate == "always" or (opts.isolate == "auto" and frac < 0.9):
        taps = _bandpass_fir(f0, dt)
        if xw.shape[0] - taps.shape[0] < (opts.min_cycles + 2.0) * n_period:
            raise AnalysisError(
                f"only {100 * frac:.0f} % of the power lies near {f0:.4g} Hz, and the record "
                f"({duration / period:.1f} cycles) is too short for the {taps.shape[0] * dt / period:.1f}-cycle "
                "band-pass that isolates it; give a longer record or a frequency band (fmin/fmax), "
                "or isolate='never'"
            )
        xw = np.convolve(xw, taps, mode="valid")
        half = taps.shape[0] // 2
        tw = tw[half:half + xw.shape[0]]
        duration = tw[-1] - tw[0]
        tc, running_mean = _running_mean(tw, xw, period)
    inner = (tw >= tc[0]) & (tw <= tc[-1])
    xo = xw[inner] - running_mean

    # 2. Savitzky-Golay smoothing over about a quarter period (LTI)
    win = max(5, int(round(n_period / 4)) | 1)
    if win >= xo.shape[0]:
        raise AnalysisError("signal too short for the smoothing window")
    xs = signal.savgol_filter(xo, win, 2, mode="interp")
    h0 = float(signal.savgol_coeffs(win, 2)[win // 2])  # centre weight = sum of squared weights
    resid = xo - xs
    sigma = 1.4826 * float(np.median(np.abs(resid - np.median(resid)))) / math.sqrt(max(1.0 - h0, 1e-12))
    sigma_smooth = sigma * math.sqrt(h0)
    edge = win // 2 + 1
    core = xs[edge:-edge] if xs.shape[0] > 2 * edge + 3 else xs[:0]
    t_core0 = tc[edge] if core.size else tc[0]
    if core.size < 3:
        raise AnalysisError("signal too short after removing the filter edges")

    # 3. extrema (cycle identification): alternating, 0.6 T apart, above the noise
    tpk, val, sgn = _extrema(core, dt, n_period)
    tpk = tpk + t_core0
    if tpk.size < 5:
        raise AnalysisError(f"signal does not oscillate: {tpk.size} extrema found at the dominant "
                            f"frequency {f0:.4g} Hz")
    # keep the longest run of consecutive extrema clearly above the noise (a decayed
    # tail or a growing start buried in noise has spurious, irregular extrema)
    run = _longest_run(sgn * val > DETECT_SNR * sigma_smooth)
    if run.stop - run.start < 5:
        raise AnalysisError(
            f"signal does not oscillate above its noise: at most {run.stop - run.start} consecutive "
            f"extrema exceed {DETECT_SNR:g} x the noise level {sigma_smooth:.3g} (need 5)"
        )
    tpk, val, sgn = tpk[run], val[run], sgn[run]
    gaps = np.diff(tpk) / (0.5 * period)
    steps = np.maximum(1, np.rint(gaps)).astype(np.int64)
    # consecutive extrema alternate in sign, so they must be an odd number of half cycles apart
    irregular = (np.abs(gaps - steps) > 0.35) | (steps % 2 == 0)
    if np.mean(irregular) > 0.2:
        raise AnalysisError(f"signal is not a regular oscillation: {int(irregular.sum())} of {gaps.size} "
                            f"extremum spacings are not odd multiples of half a period ({0.5 * period:.4g} s)")
    k = np.concatenate([[0], np.cumsum(steps)])

    # 4. amplitude per cycle: least-squares fit over one period centred at each maximum
    tmax, kmax = tpk[sgn > 0], k[sgn > 0]
    inside = (tmax - 0.5 * period >= tw[0]) & (tmax + 0.5 * period <= tw[-1])
    tmax, kmax = tmax[inside], kmax[inside]
    amp, amp_se = _cycle_amplitudes(tw, xw, tmax, 2.0 * np.pi * f0, period)
    good = np.zeros(amp.shape, dtype=bool)
    good[_longest_run(amp > opts.snr_min * amp_se)] = True
    if good.sum() < 4:
        raise AnalysisError(
            f"signal does not oscillate above its noise: {int(good.sum())} consecutive cycles with an "
            f"amplitude above snr_min = {opts.snr_min:g} standard errors (need 4)"
        )
    kk, tt, amp = kmax[good], tmax[good], amp[good]
    cycles = kk / 2.0  # k counts half cycles
    n_cycles = float(cycles[-1] - cycles[0])
    if n_cycles < opts.min_cycles:
        raise AnalysisError(f"signal too short: the usable cycles span {n_cycles:.2f} cycles, "
                            f"min_cycles = {opts.min_cycles:g}")

    # 5. ln A_n = c + delta n: delta per full cycle (Eq. 23 fitted over all spikes)
    delta, c0, se = _ols_hac(cycles, np.log(amp))
    scatter = float(np.sqrt(np.mean((np.log(amp) - c0 - delta * cycles) ** 2)))
    if scatter > MAX_LN_SCATTER:
        raise AnalysisError(
            f"the cycle amplitudes do not follow one exponential law (ln-amplitude scatter {scatter:.2f} "
            f"about the fit, limit {MAX_LN_SCATTER}): beating, a narrow-band random signal, or growth "
            "that saturates; choose a window (t_start/t_end) where the response grows or decays steadily"
        )
    slope_t = np.polyfit(k.astype(float), tpk, 1)[0]  # half period from all extremum times
    return DecayResult(
        delta=float(delta), stderr=float(se), n_cycles=n_cycles, cls=classify(delta, opts.tol),
        window=(float(tt[0] - 0.5 * period), float(tt[-1] + 0.5 * period)),
        peaks=np.stack([tt, amp], axis=1), frequency_hz=float(0.5 / slope_t), offset=offset,
        tol=float(opts.tol),
    )


def modal_decay_rates(t, q, *, t_start: float | None = None, on_error: str = "raise",
                      **kw) -> list[DecayResult]:
    """:func:`decay_rate` per mode of a modal response ``q`` (n_t, n_modes).

    Parameters
    ----------
    t : (n_t,) array_like
    q : (n_t, n_modes) array_like
    t_start : float, optional
        Skip the initial transient before this time.
    on_error : {"raise", "record"}
        "record" returns, for a mode that cannot be analysed, a result with
        ``delta = nan``, ``cls = "undetermined"`` and the reason in ``error``.
    **kw
        Further :class:`DecayOptions` fields.
    """
    if on_error not in ("raise", "record"):
        raise ConfigError(f"on_error = {on_error!r}: must be 'raise' or 'record'")
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    if q.ndim != 2 or q.shape[0] != np.shape(t)[0]:
        raise ConfigError(f"q: expected shape ({np.shape(t)[0]}, n_modes), got {q.shape}")
    out = []
    for i in range(q.shape[1]):
        try:
            out.append(decay_rate(t, q[:, i], t_start=t_start, **kw))
        except AnalysisError as exc:
            if on_error == "raise":
                raise AnalysisError(f"mode {i}: {exc}") from None
            tol = kw.get("tol", DEFAULT_TOL)
            out.append(DecayResult(delta=math.nan, stderr=math.nan, n_cycles=0.0, cls="undetermined",
                                   window=(math.nan, math.nan), peaks=np.zeros((0, 2)),
                                   frequency_hz=math.nan, offset=math.nan, tol=float(tol), error=str(exc)))
    return out


def decay_summary(results: list[DecayResult]) -> dict:
    """Run-record summary keys from per-mode results: ``delta``, ``delta_stderr``,
    ``class`` (lists per mode) and ``window`` ([first start, last end] of the fits)."""
    starts = [r.window[0] for r in results if np.isfinite(r.window[0])]
    ends = [r.window[1] for r in results if np.isfinite(r.window[1])]
    return {
        "delta": [r.delta for r in results],
        "delta_stderr": [r.stderr for r in results],
        "class": [r.cls for r in results],
        "window": [min(starts), max(ends)] if starts else [math.nan, math.nan],
    }
