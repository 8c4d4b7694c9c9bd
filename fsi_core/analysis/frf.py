"""Frequency response of the GAFs from a periodic forced-motion run, its noise, and the buffet.

A forced-motion run driven by the periodic multisine of
:func:`fsi_core.coupling.signals.multisine_design` records the modal
displacement ``eta(t)`` (input, ``m`` modes) and the generalized aerodynamic
force ``F(t)`` (output). Over whole periods of a periodic input there is no
leakage, and the force is

    F_p(k) = q H(i w_k) eta_p(k) + N_p(k),   p = 1 .. N periods, w_k = 2 pi k / T_p,

with ``N`` the motion-independent force (buffet), different in every period.
:func:`estimate_frf` is the nonparametric estimate for periodic excitation of
Pintelon & Schoukens (*System Identification: A Frequency Domain Approach*,
2nd ed., Wiley-IEEE 2012, Ch. 2, FRF measurement with periodic excitations):

1. discard the start-up (``n_transient_periods``, which hold the raised-cosine
   ramp and the decay of the flow's transient) and remove a linear drift of
   the force, estimated from the per-period means only (the excited lines
   ``k >= 1`` add nothing to a period's mean, so the drift estimate is not
   biased by the response);
2. DFT of every period at the harmonics ``k / T_p``; sample means
   ``U(k), Y(k)`` over the ``N`` periods (the mean is the DFT of the whole
   ``N``-period record at its bin ``N k``);
3. each excited line carries one input ``j`` (zippered design), so column
   ``j`` of ``H`` at that line is ``H[:, j] = Y(k) / (q U_j(k))``, no matrix
   inversion;
4. the noise covariance of ``Y(k)``: in the DFT of the whole analysed record
   the periodic response lives only on the bins ``N k``; the bins between
   them hold noise alone, with the same window (and so the same leakage) as
   the bin ``N k``. The covariance is their sample covariance over the bins
   within ``pool_lines`` line spacings of ``N k`` (``2 pool_lines (N - 1)``
   bins, the noise being smooth on that scale). The per-period scatter
   ``Y_p(k) - Y(k)`` would measure the same noise but overrate it wherever a
   strong narrow buffet peak leaks into distant lines: the leakage of
   consecutive periods cancels in their mean, not in their scatter. The
   covariance of the estimate is ``cov H[:, j] = S(k) / (q^2 |U_j(k)|^2)``
   (the input is the prescribed motion, exact: its period-to-period scatter
   is checked to be round-off);
5. the coherence of output ``i`` at line ``k`` with the line's one input is
   ``|Y|^2 / (|Y|^2 + (N - 1) var Y)`` (the ordinary coherence over the
   ``N`` periods, with the per-period noise power ``N var Y``); as no other
   input is present at that line it is also the multiple coherence of that
   output;
6. the buffet is the part of ``F`` that is not periodic: the residual after
   subtracting the period-averaged force, whose Welch cross-spectral density
   (Hann, one-period segments, half overlap) times ``N / (N - 1)`` (the mean
   over ``N`` periods removes ``1/N`` of the noise power at every harmonic)
   is the buffet CSD at the run's condition; no extra run is needed.

Normalised by the run's ``q`` the response serves every dynamic pressure at
that Mach number (the Euler flow scales with ``q``); the buffet scales as
``q^2`` (:meth:`FrfEstimate.buffet_csd_at`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal
from threadpoolctl import threadpool_limits

from ..config import ConfigError, check_array
from .rational import RationalFitError, fit_rational
from .spectral import AnalysisError, sampling_interval
from .statespace import AeroStateSpace

__all__ = [
    "FrfEstimate",
    "estimate_frf",
    "GafIdentification",
    "identify_gaf",
    "identify_gaf_from_record",
    "IdentificationError",
]


class IdentificationError(AnalysisError):
    """A forced-motion record cannot identify the GAFs (too short, incoherent, not periodic ...)."""


# ---------------------------------------------------------------------------
# Per-period spectra
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Periods:
    U: np.ndarray  # (N, K, m_in) complex, DFT x 2/P of each period, harmonics 0..K-1
    Y: np.ndarray  # (N, K, n_out)
    Z: np.ndarray  # (N P // 2 + 1, n_out) DFT x 2/(N P) of the whole analysed force record
    residual: np.ndarray  # (N P, n_out) force minus its period average (analysed periods)
    dt: float
    P: int
    n_transient: int


def _period_spectra(t, eta, force, period_s, n_transient_periods, detrend):
    t = check_array("t", np.atleast_1d(t), shape=(None,))
    dt = sampling_interval(t)
    eta = np.asarray(eta, dtype=float)
    force = np.asarray(force, dtype=float)
    if eta.ndim == 1:
        eta = eta[:, None]
    if force.ndim == 1:
        force = force[:, None]
    eta = check_array("eta", eta, shape=(t.shape[0], None))
    force = check_array("force", force, shape=(t.shape[0], None))
    if not (
        isinstance(period_s, (int, float, np.floating)) and math.isfinite(period_s) and period_s > 0
    ):
        raise IdentificationError(
            f"period_s = {period_s!r}: the excitation period must be a number > 0 [s]"
        )
    steps = period_s / dt
    P = int(round(steps))
    if abs(steps - P) > 1e-6 * max(1.0, steps) or P < 4:
        raise IdentificationError(
            f"period_s = {period_s!r}: not a whole number of samples (dt = {dt:.6g} s gives {steps:.4f}); "
            "the periods must be sample-aligned (use the run's excitation period)"
        )
    n_tr = int(n_transient_periods)
    if n_tr < 0 or n_tr != n_transient_periods:
        raise IdentificationError(
            f"n_transient_periods = {n_transient_periods!r}: must be an integer >= 0"
        )
    n_whole = t.shape[0] // P
    N = n_whole - n_tr
    if N < 2:
        raise IdentificationError(
            f"run too short: {t[-1] - t[0]:.6g} s holds {n_whole} whole period(s) of period_s = {period_s:g} s; "
            f"after the n_transient_periods = {n_tr} start-up period(s) {max(N, 0)} remain, and the noise is "
            "measured between periods: at least 2 are needed (run longer)"
        )
    a = n_tr * P
    b = a + N * P
    y = force[a:b].copy()
    u = eta[a:b]
    if detrend == "linear":
        # drift from the per-period means (the excited lines k >= 1 have zero mean over a period)
        means = y.reshape(N, P, -1).mean(axis=1)
        if N >= 2:
            pc = np.arange(N) - 0.5 * (N - 1)
            slope = (pc @ (means - means.mean(axis=0))) / (pc @ pc)  # per period
            n_idx = (np.arange(N * P) - 0.5 * (N * P - 1)) / P
            y -= n_idx[:, None] * slope[None, :]
    elif detrend != "none":
        raise ConfigError(f"detrend = {detrend!r}: must be 'linear' or 'none'")
    K = P // 2 + 1 if P % 2 else P // 2  # harmonics below Nyquist
    U = np.fft.rfft(u.reshape(N, P, -1), axis=1)[:, :K] * (2.0 / P)
    Y = np.fft.rfft(y.reshape(N, P, -1), axis=1)[:, :K] * (2.0 / P)
    Z = np.fft.rfft(y, axis=0) * (2.0 / (N * P))
    yp = y.reshape(N, P, -1)
    residual = (yp - yp.mean(axis=0, keepdims=True)).reshape(N * P, -1)
    return _Periods(U=U, Y=Y, Z=Z, residual=residual, dt=dt, P=P, n_transient=n_tr)


def _excited_lines(U, input_periodicity_tol):
    """Lines (k >= 1) and their one input, from the period-averaged input spectrum."""
    Um = U.mean(axis=0)  # (K, m)
    pw = np.abs(Um) ** 2
    pw[0] = 0.0
    peak = pw.max(axis=0)
    if np.any(peak <= 0):
        j = int(np.flatnonzero(peak <= 0)[0])
        raise IdentificationError(
            f"eta[:, {j}]: input {j} excites no line (the mode is not driven)"
        )
    on = pw > 1e-10 * peak[None, :]
    # periodic input first (a wrong period smears every input over every line)
    kk, jj = np.nonzero(on)
    scatter = np.abs(U[:, kk, jj] - Um[kk, jj][None, :]) / np.abs(Um[kk, jj])[None, :]
    worst = float(scatter.max()) if scatter.size else 0.0
    if worst > input_periodicity_tol:
        i = int(np.unravel_index(np.argmax(scatter), scatter.shape)[1])
        raise IdentificationError(
            f"eta is not periodic with the given period: line {kk[i]} of input {jj[i]} varies by "
            f"{worst:.3g} (relative) between periods (tolerance {input_periodicity_tol:g}); a wrong period_s, "
            "or start-up periods not discarded (n_transient_periods)"
        )
    n_on = on.sum(axis=1)
    if np.any(n_on > 1):
        k = int(np.flatnonzero(n_on > 1)[0])
        raise IdentificationError(
            f"line {k} (harmonic of the period) is excited by inputs {np.flatnonzero(on[k]).tolist()}: one run "
            "identifies H only when each line carries one input (the 'periodic_multisine' signal's zippered lines)"
        )
    lines = np.flatnonzero(n_on == 1)
    owner = np.argmax(on[lines], axis=1)
    return lines, owner


# ---------------------------------------------------------------------------
# The estimate
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FrfEstimate:
    """Nonparametric GAF frequency response per unit q from a periodic forced run (:func:`estimate_frf`).

    Column-sample layout: line ``l`` measures column ``input_index[l]`` of
    ``H`` at ``frequencies_hz[l]``, ``H[l, i] = H_{i, input_index[l]}``.

    Attributes
    ----------
    frequencies_hz : (n_l,) ndarray
        Excited lines [Hz], increasing.
    lines : (n_l,) ndarray of int
        Harmonic numbers of the lines (``f = k / period_s``).
    input_index : (n_l,) ndarray of int
        The input (mode) that excites each line.
    H : (n_l, n_out) complex ndarray
        GAF per unit dynamic pressure per unit modal displacement [GAF / Pa].
    variance : (n_l, n_out) ndarray
        ``E|H_hat - H|^2`` from the period-to-period noise [(GAF / Pa)^2].
    covariance : (n_l, n_out, n_out) complex ndarray
        Covariance of ``H[l, :]`` across outputs (the buffet of different
        modes is correlated).
    coherence : (n_l, n_out) ndarray
        (Multiple) coherence of each output at each line, in [0, 1].
    input_spectrum : (n_l,) complex ndarray
        Period-averaged amplitude spectrum of the exciting input at each line.
    noise_psd : (n_k, n_out) ndarray
        Output noise PSD at every harmonic ``k = 1 .. n_k`` from the noise
        bins around it (the variance model of step 4) [GAF^2 / Hz at the run's q].
    buffet_frequencies_hz : (n_f,) ndarray
    buffet_csd : (n_f, n_out, n_out) complex ndarray
        One-sided cross-spectral density of the motion-independent force at
        the run's ``q`` [GAF^2 / Hz].
    nonlinear_ratio : float
        Mean periodic power at the non-excited harmonics over its noise
        level (about 1 for a linear response; well above 1 flags nonlinear
        distortion, Pintelon & Schoukens Sec. 3.4).
    n_periods, n_transient_periods : int
    period_s, dt, q_dyn : float
    variance_dof : float
        Real degrees of freedom of the variance estimate (2 per noise bin).
    band_checks : list of dict
        Per mode band: lines per input, mean coherence of the mode's own GAF.
    """

    frequencies_hz: np.ndarray
    lines: np.ndarray
    input_index: np.ndarray
    H: np.ndarray
    variance: np.ndarray
    covariance: np.ndarray
    coherence: np.ndarray
    input_spectrum: np.ndarray
    noise_psd: np.ndarray
    buffet_frequencies_hz: np.ndarray
    buffet_csd: np.ndarray
    nonlinear_ratio: float
    n_periods: int
    n_transient_periods: int
    period_s: float
    dt: float
    q_dyn: float
    variance_dof: float
    band_checks: list = field(default_factory=list)

    @property
    def n_inputs(self) -> int:
        return int(self.input_index.max()) + 1

    @property
    def n_outputs(self) -> int:
        return int(self.H.shape[1])

    @property
    def buffet_psd(self) -> np.ndarray:
        """(n_f, n_out) auto-spectra of the buffet [GAF^2 / Hz at the run's q]."""
        return np.real(np.einsum("fii->fi", self.buffet_csd))

    def buffet_csd_at(self, q_dyn: float) -> np.ndarray:
        """Buffet CSD at another dynamic pressure of the same Mach number: ``(q / q_run)^2`` scaling."""
        if not (q_dyn > 0 and math.isfinite(q_dyn)):
            raise ConfigError(f"q_dyn = {q_dyn!r}: must be > 0 [Pa]")
        return self.buffet_csd * (q_dyn / self.q_dyn) ** 2

    def column(self, j: int):
        """``(f_hz, H[:, :, j] samples (n, n_out), variance (n, n_out))`` of input ``j``."""
        sel = self.input_index == j
        return self.frequencies_hz[sel], self.H[sel], self.variance[sel]

    def matrix(self, f_hz=None) -> np.ndarray:
        """``H`` as (n_f, n_out, n_in) on one grid (default: every line), each column
        interpolated linearly (real and imaginary parts) between its own lines; NaN
        outside a column's measured range."""
        f = self.frequencies_hz if f_hz is None else np.atleast_1d(np.asarray(f_hz, dtype=float))
        out = np.full((f.size, self.n_outputs, self.n_inputs), np.nan, dtype=complex)
        for j in range(self.n_inputs):
            fj, Hj, _ = self.column(j)
            inside = (f >= fj[0]) & (f <= fj[-1])
            for i in range(self.n_outputs):
                out[inside, i, j] = np.interp(f[inside], fj, Hj[:, i].real) + 1j * np.interp(
                    f[inside], fj, Hj[:, i].imag
                )
        return out


def _pooled(S, pool):
    """Running mean over ``2 pool + 1`` harmonics (truncated at the ends) of (K, ...) arrays."""
    if pool <= 0:
        return S.copy()
    K = S.shape[0]
    c = np.cumsum(np.concatenate([np.zeros((1,) + S.shape[1:], dtype=S.dtype), S], axis=0), axis=0)
    lo = np.clip(np.arange(K) - pool, 0, K)
    hi = np.clip(np.arange(K) + pool + 1, 0, K)
    n = (hi - lo).reshape((K,) + (1,) * (S.ndim - 1))
    return (c[hi] - c[lo]) / n


def _pool(pool_lines, N):
    """Noise window half-width in lines: default the smallest giving >= 12 real degrees of freedom."""
    if pool_lines is None:
        return max(1, math.ceil(3 / (N - 1)))
    if int(pool_lines) != pool_lines or int(pool_lines) < 1:
        raise ConfigError(f"pool_lines = {pool_lines!r}: must be an integer >= 1 (line spacings)")
    return int(pool_lines)


def _noise_covariance(per: _Periods, N, pool):
    """Covariance of the period-averaged output DFT at every harmonic k (K, n, n), from the
    non-harmonic bins of the whole-record DFT within ``pool`` line spacings of bin ``N k``."""
    Z = per.Z
    K = per.Y.shape[1]
    nb = Z.shape[0]
    b = np.arange(nb)
    noise = (b % N) != 0
    ZZ = np.einsum("bi,bl->bil", Z, Z.conj())
    ZZ[~noise] = 0.0
    c = np.concatenate(
        [np.zeros((1,) + ZZ.shape[1:], dtype=complex), np.cumsum(ZZ, axis=0)], axis=0
    )
    cn = np.concatenate([[0], np.cumsum(noise)])
    k = np.arange(K)
    lo = np.clip(N * k - N * pool, 0, nb)
    hi = np.clip(N * k + N * pool + 1, 0, nb)
    cnt = (cn[hi] - cn[lo]).astype(float)
    S = (c[hi] - c[lo]) / np.maximum(cnt, 1.0)[:, None, None]
    return S, cnt


def _estimate(
    per: _Periods, q_dyn, *, pool_lines, input_periodicity_tol, idx_periods=None, lines_owner=None
):
    U, Y = per.U, per.Y
    resampled = idx_periods is not None
    if resampled:
        U, Y = U[idx_periods], Y[idx_periods]
    N = U.shape[0]
    if lines_owner is None:
        lines, owner = _excited_lines(U, input_periodicity_tol)
    else:
        lines, owner = lines_owner
    Um = U.mean(axis=0)
    Ym = Y.mean(axis=0)
    if resampled:
        # bootstrap over periods: the per-period scatter (leakage of each period included)
        E = Y - Ym[None]
        S_mean = _pooled(np.einsum("pki,pkl->kil", E, E.conj()) / (N - 1), pool_lines) / N
        n_bins = np.full(Y.shape[1], (N - 1) * (2 * pool_lines + 1), dtype=float)
    else:
        S_mean, n_bins = _noise_covariance(per, N, pool_lines)
    S_mean[0] = 0.0
    Ul = Um[lines, owner]
    Hl = Ym[lines] / Ul[:, None] / q_dyn
    cov = S_mean[lines] / (np.abs(Ul) ** 2 * q_dyn**2)[:, None, None]
    var = np.real(np.einsum("lii->li", cov))
    # coherence of output i with the line's one input over the N periods: |Y|^2 / (|Y|^2 + (N-1) var(Y))
    sig = np.abs(Ym[lines]) ** 2
    noise = np.real(np.einsum("lii->li", S_mean[lines]))
    coh = sig / np.maximum(sig + (N - 1) * noise, 1e-300)
    return {
        "lines": lines,
        "owner": owner,
        "H": Hl,
        "cov": cov,
        "var": var,
        "coh": coh,
        "U": Ul,
        "S_mean": S_mean,
        "Ym": Ym,
        "N": N,
        "n_bins": n_bins,
    }


@threadpool_limits.wrap(limits=1, user_api="blas")  # small dense algebra: one thread
def estimate_frf(
    t,
    eta,
    force,
    q_dyn: float,
    *,
    period_s: float,
    n_transient_periods: int = 1,
    mode_bands_hz=None,
    coherence_min: float = 0.5,
    min_lines_per_band: int = 2,
    pool_lines: int | None = None,
    detrend: str = "linear",
    input_periodicity_tol: float = 1e-6,
) -> FrfEstimate:
    """GAF frequency response per unit q, its noise variance and coherence, and the buffet CSD.

    Parameters
    ----------
    t : (n_t,) array_like
        Uniformly sampled times [s]; period ``p`` covers samples
        ``[p P, (p + 1) P)`` with ``P = period_s / dt``.
    eta : (n_t, m) array_like
        Modal displacement (the prescribed periodic motion).
    force : (n_t, n_out) array_like
        Generalized aerodynamic force history.
    q_dyn : float
        Dynamic pressure of the run [Pa] (``H`` is per unit q).
    period_s : float
        Excitation period [s], a whole number of samples.
    n_transient_periods : int
        Leading periods discarded (start-up ramp and flow transient).
    mode_bands_hz : list of (f_low, f_high), optional
        One band per input mode (around its natural frequency): each must
        hold ``min_lines_per_band`` lines of every input, and the mode's own
        GAF (output ``i`` on the lines of input ``i`` in band ``i``) must have
        a mean coherence of at least ``coherence_min``.
    coherence_min : float
        Threshold of the band coherence check, in [0, 1).
    pool_lines : int, optional
        Half-width (line spacings) of the noise window around each line
        (default: the smallest giving at least 12 real degrees of freedom).
    detrend : {"linear", "none"}
        Linear drift of the force removed (from the per-period means).
    input_periodicity_tol : float
        Largest relative period-to-period change of an excited input line.

    Returns
    -------
    FrfEstimate

    Raises
    ------
    IdentificationError
        Non-uniform sampling, a period that is not whole samples, fewer than
        2 usable periods, a band with too few lines (the period too short to
        resolve a mode), a band whose coherence is below ``coherence_min``,
        an input that is not periodic or lines shared between inputs.
    """
    if not (isinstance(q_dyn, (int, float, np.floating)) and math.isfinite(q_dyn) and q_dyn > 0):
        raise IdentificationError(f"q_dyn = {q_dyn!r}: the run's dynamic pressure must be > 0 [Pa]")
    if not (0.0 <= coherence_min < 1.0):
        raise ConfigError(f"coherence_min = {coherence_min!r}: must lie in [0, 1)")
    per = _period_spectra(t, eta, force, float(period_s), n_transient_periods, detrend)
    pool_lines = _pool(pool_lines, per.U.shape[0])
    est = _estimate(
        per, float(q_dyn), pool_lines=int(pool_lines), input_periodicity_tol=input_periodicity_tol
    )
    return _finish(
        per,
        est,
        float(q_dyn),
        float(period_s),
        mode_bands_hz,
        coherence_min,
        int(min_lines_per_band),
        int(pool_lines),
    )


def _finish(
    per, est, q_dyn, period_s, mode_bands_hz, coherence_min, min_lines_per_band, pool_lines
):
    N = est["N"]
    lines, owner = est["lines"], est["owner"]
    f_lines = lines / period_s
    m_in = int(per.U.shape[2])
    n_out = int(per.Y.shape[2])
    # noise PSD per harmonic: E|Y(k)|^2 = 4 s^2 / P for white noise of variance s^2 <-> S = 2 s^2 dt
    K = per.Y.shape[1]
    # E|Ybar(k)|^2 = 2 S(f_k) / (N P dt) for noise of one-sided PSD S
    noise_psd = np.real(np.einsum("kii->ki", est["S_mean"][1:])) * N * per.P * per.dt / 2.0
    # nonlinear distortion check at the non-excited harmonics (k >= 1): periodic power vs its noise
    non = np.setdiff1d(np.arange(1, K), lines)
    if non.size:
        pw = np.abs(est["Ym"][non]) ** 2
        lvl = np.real(np.einsum("kii->ki", est["S_mean"][non]))
        nonlinear_ratio = float(np.mean(pw / np.maximum(lvl, 1e-300)))
    else:
        nonlinear_ratio = float("nan")
    # buffet CSD: Welch of the aperiodic residual, corrected for the removed period mean
    fb, csd = _welch_csd(per.residual, per.dt, per.P)
    csd *= N / (N - 1.0)
    checks = []
    if mode_bands_hz is not None:
        bands = _bands(mode_bands_hz, m_in)
        for b, (lo, hi) in enumerate(bands):
            inb = (f_lines >= lo) & (f_lines <= hi)
            per_input = [int(np.sum(inb & (owner == j))) for j in range(m_in)]
            if min(per_input) < min_lines_per_band:
                j = int(np.argmin(per_input))
                raise IdentificationError(
                    f"run cannot resolve mode {b}: its band [{lo:g}, {hi:g}] Hz holds {per_input[j]} line(s) of "
                    f"input {j} at the line spacing 1/period_s = {1 / period_s:.4g} Hz ({m_in} inputs share the "
                    f"lines); need {min_lines_per_band}: lengthen the period (a longer run) or widen the band"
                )
            own = inb & (owner == b)
            coh = float(np.mean(est["coh"][own, b])) if b < n_out else float("nan")
            checks.append(
                {
                    "mode": b,
                    "band_hz": [lo, hi],
                    "lines_per_input": per_input,
                    "coherence_mean": coh,
                    "coherence_min_line": float(np.min(est["coh"][own, b])) if b < n_out else None,
                }
            )
            if b < n_out and coh < coherence_min:
                raise IdentificationError(
                    f"coherence too low for mode {b}: its GAF in the band [{lo:g}, {hi:g}] Hz has a mean "
                    f"coherence {coh:.3f} with the motion (threshold coherence_min = {coherence_min:g}); the "
                    "buffet dominates the motion-driven force there: raise the amplitude of that mode, or run "
                    "more periods"
                )
    return FrfEstimate(
        frequencies_hz=f_lines,
        lines=lines,
        input_index=owner,
        H=est["H"],
        variance=est["var"],
        covariance=est["cov"],
        coherence=est["coh"],
        input_spectrum=est["U"],
        noise_psd=noise_psd,
        buffet_frequencies_hz=fb,
        buffet_csd=csd,
        nonlinear_ratio=nonlinear_ratio,
        n_periods=N,
        n_transient_periods=per.n_transient,
        period_s=period_s,
        dt=per.dt,
        q_dyn=q_dyn,
        variance_dof=float(2 * np.min(est["n_bins"][lines])),
        band_checks=checks,
    )


def _bands(mode_bands_hz, m_in):
    try:
        bands = [(float(a), float(b)) for a, b in mode_bands_hz]
    except (TypeError, ValueError):
        raise ConfigError(
            f"mode_bands_hz = {mode_bands_hz!r}: expected [f_low, f_high] pairs in Hz"
        ) from None
    if len(bands) != m_in:
        raise ConfigError(
            f"mode_bands_hz = {mode_bands_hz!r}: give one band per input mode ({m_in})"
        )
    for lo, hi in bands:
        if not (0 < lo < hi):
            raise ConfigError(
                f"mode_bands_hz = {mode_bands_hz!r}: band [{lo!r}, {hi!r}] needs 0 < f_low < f_high"
            )
    return bands


def _welch_csd(r, dt, P):
    """One-sided Welch CSD matrix (n_f, n, n) of the columns of ``r``: Hann, segments of one period."""
    n = r.shape[1]
    nperseg = min(P, r.shape[0])
    f, _ = signal.welch(r[:, 0], fs=1.0 / dt, nperseg=nperseg, detrend=False)
    out = np.zeros((f.size, n, n), dtype=complex)
    for i in range(n):
        for k in range(i, n):
            _, s = signal.csd(r[:, i], r[:, k], fs=1.0 / dt, nperseg=nperseg, detrend=False)
            # scipy's csd(x, y) is E[conj(X) Y]; the matrix convention here is S_ik = E[X_i conj(X_k)]
            out[:, i, k] = np.conj(s)
            out[:, k, i] = s
    return f, out


# ---------------------------------------------------------------------------
# Identification: FRF + rational fit + uncertainty
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GafIdentification:
    """Identified motion-induced GAFs of one condition, with their uncertainty and the buffet.

    Attributes
    ----------
    frf : FrfEstimate
        The nonparametric estimate (frequencies, H, coherence, variance, buffet).
    model : AeroStateSpace
        The nominal stable rational fit (``model.meta["fit"]``: the residual report).
    replicates : list of AeroStateSpace
        Refits of resampled data (``uncertainty``): propagate each through the
        flutter analysis for confidence intervals (same order as the nominal).
    fit_report : dict
        :attr:`RationalFit.report` of the nominal fit.
    condition : dict
        ``q_dyn`` of the run and whatever the caller gave (Mach, alpha, run id ...),
        ``period_s``, ``n_periods``, ``uncertainty``.
    """

    frf: FrfEstimate
    model: AeroStateSpace
    replicates: list
    fit_report: dict
    condition: dict

    # convenience views of the estimate ------------------------------------------
    @property
    def frequencies_hz(self):
        return self.frf.frequencies_hz

    @property
    def H(self):
        return self.frf.H

    @property
    def input_index(self):
        return self.frf.input_index

    @property
    def coherence(self):
        return self.frf.coherence

    @property
    def variance(self):
        return self.frf.variance

    @property
    def buffet_frequencies_hz(self):
        return self.frf.buffet_frequencies_hz

    @property
    def buffet_psd(self):
        """(n_f, m) buffet auto-spectra at the run's q [GAF^2 / Hz]."""
        return self.frf.buffet_psd

    @property
    def buffet_csd(self):
        return self.frf.buffet_csd

    def buffet_csd_at(self, q_dyn: float):
        """Buffet CSD (n_f, m, m) at dynamic pressure ``q_dyn`` of the same Mach number."""
        return self.frf.buffet_csd_at(q_dyn)

    def summary(self) -> dict:
        """JSON-ready summary (no arrays of samples)."""
        return {
            "condition": self.condition,
            "fit": {k: v for k, v in self.fit_report.items() if k != "orders"},
            "n_replicates": len(self.replicates),
            "coherence_min": float(np.min(self.frf.coherence)),
            "band_checks": self.frf.band_checks,
            "nonlinear_ratio": self.frf.nonlinear_ratio,
        }


@threadpool_limits.wrap(limits=1, user_api="blas")  # small dense algebra: one thread
def identify_gaf(
    t,
    eta,
    force,
    q_dyn: float,
    *,
    period_s: float,
    n_transient_periods: int = 1,
    mode_bands_hz=None,
    coherence_min: float = 0.5,
    max_poles: int = 8,
    n_poles: int | None = None,
    n_poly: int = 3,
    z_max: float = 3.0,
    uncertainty: str = "analytic",
    n_replicates: int = 50,
    seed=0,
    pool_lines: int | None = None,
    detrend: str = "linear",
    condition: dict | None = None,
) -> GafIdentification:
    """Identify ``H(s)`` per unit q from one periodic forced-motion run, with replicates.

    :func:`estimate_frf` gives ``H`` at the excited lines with its noise
    covariance; :func:`fsi_core.analysis.rational.fit_rational` fits the stable
    rational model weighted by the inverse variance (order by the noise
    criterion); the uncertainty is carried by ``n_replicates`` refits (same
    order, started from the nominal poles) of

    * ``"analytic"``: ``H + e`` with ``e`` complex normal of the estimated
      covariance per line (the buffet of different modes correlated), scaled
      by ``d / (d - 2)`` (the variance of a Student-t mean with a variance
      estimated from ``d`` real degrees of freedom);
    * ``"periods"``: the periods resampled with replacement (bootstrap over
      periods; Efron & Tibshirani 1993), ``H`` and its variance re-estimated.
      With few periods the bootstrap spread is short by ``sqrt((N-1)/N)`` and
      takes few distinct values, and each resampled period's leakage enters
      its scatter in full (conservative where a narrow buffet peak leaks);
      prefer ``"analytic"``, certainly below about 8 periods.

    Parameters
    ----------
    t, eta, force, q_dyn, period_s, n_transient_periods, mode_bands_hz, coherence_min, pool_lines, detrend
        As in :func:`estimate_frf`.
    max_poles, n_poles, n_poly, z_max
        As in :func:`fsi_core.analysis.rational.fit_rational`.
    uncertainty : {"analytic", "periods", "none"}
    n_replicates : int
    seed : int or numpy.random.Generator
        Random stream of the replicates (no global state).
    condition : dict, optional
        Metadata of the flight condition stored with the result and the models.

    Returns
    -------
    GafIdentification
    """
    if uncertainty not in ("analytic", "periods", "none"):
        raise ConfigError(f"uncertainty = {uncertainty!r}: must be 'analytic', 'periods' or 'none'")
    if uncertainty != "none" and int(n_replicates) < 2:
        raise ConfigError(f"n_replicates = {n_replicates!r}: need at least 2 for an uncertainty")
    if not (isinstance(q_dyn, (int, float, np.floating)) and math.isfinite(q_dyn) and q_dyn > 0):
        raise IdentificationError(f"q_dyn = {q_dyn!r}: the run's dynamic pressure must be > 0 [Pa]")
    per = _period_spectra(t, eta, force, float(period_s), n_transient_periods, detrend)
    pool_lines = _pool(pool_lines, per.U.shape[0])
    est = _estimate(per, float(q_dyn), pool_lines=int(pool_lines), input_periodicity_tol=1e-6)
    frf = _finish(
        per, est, float(q_dyn), float(period_s), mode_bands_hz, coherence_min, 2, int(pool_lines)
    )
    cond = {
        "q_dyn": float(q_dyn),
        **(condition or {}),
        "period_s": float(period_s),
        "n_periods": int(frf.n_periods),
        "n_transient_periods": int(frf.n_transient_periods),
        "uncertainty": uncertainty,
    }
    m = frf.n_inputs
    if frf.n_outputs != m:
        raise IdentificationError(
            f"force has {frf.n_outputs} columns and eta {m}: the GAF matrix is square (one force per mode)"
        )
    fit = fit_rational(
        frf.frequencies_hz,
        frf.input_index,
        frf.H,
        frf.variance,
        n_inputs=m,
        max_poles=max_poles,
        n_poles=n_poles,
        n_poly=n_poly,
        variance_dof=frf.variance_dof,
        z_max=z_max,
        meta={"condition": cond, "source": "identify_gaf"},
    )
    n_nom = fit.report["n_poles"]
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    replicates = []
    if uncertainty != "none":
        d = frf.variance_dof
        inflate = d / (d - 2.0) if d > 2 else 1.0
        # Cholesky factors of the per-line covariance (outputs correlated through the buffet)
        L = _chol(frf.covariance * inflate)
        N = frf.n_periods
        for r in range(int(n_replicates)):
            if uncertainty == "analytic":
                z = (
                    rng.standard_normal(frf.H.shape) + 1j * rng.standard_normal(frf.H.shape)
                ) / math.sqrt(2.0)
                Hr = frf.H + np.einsum("lij,lj->li", L, z)
                var_r = frf.variance
            else:
                pick = rng.integers(0, N, size=N)
                if np.unique(pick).size < 2:  # no noise estimate from one distinct period
                    pick[0] = (pick[1] + 1) % N
                e = _estimate(
                    per,
                    float(q_dyn),
                    pool_lines=int(pool_lines),
                    input_periodicity_tol=1e-6,
                    idx_periods=pick,
                    lines_owner=(frf.lines, frf.input_index),
                )
                Hr, var_r = e["H"], np.maximum(e["var"], 1e-300)
            try:
                rf = fit_rational(
                    frf.frequencies_hz,
                    frf.input_index,
                    Hr,
                    var_r,
                    n_inputs=m,
                    n_poles=n_nom,
                    n_poly=n_poly,
                    variance_dof=frf.variance_dof,
                    z_max=math.inf,
                    initial_poles=fit.poles if n_nom else None,
                    meta={"condition": cond, "source": f"identify_gaf replicate {r}"},
                )
            except RationalFitError:  # pragma: no cover - a flipped fit is stable; kept for safety
                continue
            replicates.append(rf.model)
    return GafIdentification(
        frf=frf, model=fit.model, replicates=replicates, fit_report=fit.report, condition=cond
    )


def _chol(cov):
    """Per-line factors ``L L^H = cov`` of (n_l, n, n) Hermitian PSD matrices (eigen, clipped)."""
    w, V = np.linalg.eigh(cov)
    return V * np.sqrt(np.clip(w, 0.0, None))[:, None, :]


def identify_gaf_from_record(
    record, *, n_transient_periods: int | None = None, **kw
) -> GafIdentification:
    """:func:`identify_gaf` of a forced-motion :class:`~fsi_core.coupling.record.RunRecord`.

    Reads the histories ``t``, ``q`` (modal displacement) and ``gaf``
    (generalized aerodynamic force), the run's ``flight.q_dyn`` and, for a
    ``"periodic_multisine"`` excitation, its ``period_s``, ``bands_hz`` (the
    mode bands, when there is one per driven mode) and ``ramp_periods`` (the
    start-up periods discarded: ``ceil(ramp_periods)`` unless given). Only the
    driven modes (``excitation.modes``) enter the square GAF matrix. Other
    keywords go to :func:`identify_gaf` (``period_s`` must then be given for
    another signal).
    """
    if getattr(record, "kind", None) != "forced_motion":
        raise IdentificationError(
            f"record kind = {getattr(record, 'kind', None)!r}: identification needs a forced_motion run"
        )
    h = record.histories
    for k in ("t", "q", "gaf"):
        if k not in h:
            raise IdentificationError(
                f"record {record.run_id!r}: history {k!r} missing (have {sorted(h)})"
            )
    cfg = record.config or {}
    ex = ((cfg.get("run") or {}).get("excitation")) or {}
    flight = cfg.get("flight") or {}
    q_dyn = kw.pop("q_dyn", flight.get("q_dyn"))
    if q_dyn is None:
        raise IdentificationError(f"record {record.run_id!r}: flight.q_dyn missing; pass q_dyn=")
    modes = ex.get("modes")
    q = np.asarray(h["q"], dtype=float)
    F = np.asarray(h["gaf"], dtype=float)
    if modes is not None:
        q, F = q[:, list(modes)], F[:, list(modes)]
    if ex.get("signal") == "periodic_multisine":
        kw.setdefault("period_s", ex.get("period_s"))
        bands = ex.get("bands_hz")
        if bands is not None and len(bands) == q.shape[1]:
            kw.setdefault("mode_bands_hz", bands)
        if n_transient_periods is None:
            n_transient_periods = int(math.ceil(float(ex.get("ramp_periods", 1.0)) - 1e-9))
    if kw.get("period_s") is None:
        raise IdentificationError(
            f"record {record.run_id!r}: excitation signal {ex.get('signal')!r} is not the periodic multisine; "
            "pass period_s= (the record must be periodic)"
        )
    cond = {
        "run_id": record.run_id,
        "mach": flight.get("mach"),
        "alpha_deg": flight.get("alpha_deg"),
        "beta_deg": flight.get("beta_deg"),
        "temperature": flight.get("temperature"),
        "modes": None if modes is None else list(modes),
    }
    cond.update(kw.pop("condition", None) or {})
    try:
        return identify_gaf(
            h["t"],
            q,
            F,
            float(q_dyn),
            n_transient_periods=1 if n_transient_periods is None else n_transient_periods,
            condition=cond,
            **kw,
        )
    except IdentificationError as exc:  # name the run: a dataset holds many
        raise IdentificationError(
            f"record {record.run_id!r} (Mach {flight.get('mach')}, alpha {flight.get('alpha_deg')} deg): "
            f"{exc}"
        ) from None
