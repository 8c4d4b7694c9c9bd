"""Prescribed generalized-displacement signals for forced-motion runs.

A forced-motion run drives the structure with a prescribed ``q_i(t)`` per mode
instead of solving Eq. 8; the flow answers with the generalized aerodynamic
forces (Eq. 9) that a reduced-order model learns from. Each signal here is a
pure function of time with an exact derivative (the fluid sees ``q`` through
the mesh motion, the record stores ``q`` and ``qdot``), of unit peak before
scaling, starting from rest where the signal kind allows it.

Registry :data:`excitations` (parametrise tests over ``excitations.names()``):

``"random"``
    Band-limited random multisine (Schroeder-like but with random phases):
    the frequency lines ``j / T`` inside the band ``[f_lo, f_hi]`` with
    equal amplitudes and random phases, dealt round-robin to the modes so that
    the inputs of different modes share no frequency (uncorrelated over the
    record). Raised-cosine start-up over ``ramp_fraction * T``.
``"chirp"``
    Swept sine whose instantaneous frequency moves through the band as
    ``f(t) = f_c - df cos(pi k t / T)`` (``f_c``, ``df`` centre and half
    width; mode ``i`` sweeps ``k = i + 1`` half-cosines so modes differ).
``"3211"``
    The 3-2-1-1 multistep input of flight-test system identification
    (Koehler 1977; Jategaonkar, *Flight Vehicle System Identification*,
    2006, Sec. 2.5): pulses of +1, -1, +1, -1 lasting 3, 2, 1, 1 time units
    ``T0 = 1 / (2 f_c)``, edges smoothed by a half-sine of width ``T0 / 3``
    so that ``qdot`` stays finite; staggered by one unit per mode and repeated
    with random signs.
``"harmonic"``
    ``sin(2 pi f t + phase_i)`` at ``frequency_hz`` (forced oscillation, e.g.
    a cylinder forced to oscillate transversely), raised-cosine start-up.

All return ``(x, xdot)`` of shape ``(nt, n_modes)`` for unit amplitude.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError, check_array
from ..registry import Registry

__all__ = ["excitations", "excitation", "raised_cosine_ramp"]

#: Registry of forced-motion signals ``f(t, n_modes, **options) -> (x, xdot)``.
excitations = Registry("forced-motion signal")


def raised_cosine_ramp(t, t_ramp: float):
    """Envelope ``e(t)`` rising from 0 to 1 over ``[0, t_ramp]`` and its derivative.

    ``e = (1 - cos(pi t / t_ramp)) / 2``: value and slope are zero at ``t = 0``,
    so a signal multiplied by it starts from rest.
    """
    t = np.asarray(t, dtype=float)
    if t_ramp <= 0:
        return np.ones_like(t), np.zeros_like(t)
    u = np.clip(t / t_ramp, 0.0, 1.0)
    e = 0.5 * (1.0 - np.cos(np.pi * u))
    de = np.where((t > 0) & (t < t_ramp), 0.5 * np.pi / t_ramp * np.sin(np.pi * u), 0.0)
    return e, de


def _band(band_hz):
    if band_hz is None:
        raise ConfigError(
            "band_hz = None: this signal needs a frequency band [f_low, f_high] in Hz"
        )
    lo, hi = (float(v) for v in band_hz)
    if not (0.0 < lo < hi and math.isfinite(hi)):
        raise ConfigError(f"band_hz = {list(band_hz)!r}: need 0 < f_low < f_high")
    return lo, hi


def _apply_ramp(x, xd, t, ramp):
    e, de = raised_cosine_ramp(t, ramp)
    return x * e[:, None], xd * e[:, None] + x * de[:, None]


@excitations.register("random")
def random_multisine(
    t, n_modes: int, *, band_hz=None, seed: int = 0, ramp_fraction: float = 0.1, **_
):
    """Band-limited random multisine, one disjoint set of frequency lines per mode."""
    lo, hi = _band(band_hz)
    T = float(t[-1] - t[0])
    j = np.arange(max(1, math.ceil(lo * T)), math.floor(hi * T) + 1)
    if j.size < n_modes:
        raise ConfigError(
            f"band_hz = [{lo:g}, {hi:g}]: a {T:g} s record holds only {j.size} "
            f"frequency lines (spacing 1/T = {1 / T:.4g} Hz); need at least one per "
            f"mode ({n_modes}): widen the band or run longer"
        )
    rng = np.random.default_rng(seed)
    f = j / T
    ph = rng.uniform(0.0, 2.0 * np.pi, size=f.size)
    tt = t - t[0]
    x = np.zeros((t.shape[0], n_modes))
    xd = np.zeros_like(x)
    for i in range(n_modes):  # loop over modes (a handful), vectorised over time and lines
        sel = np.arange(i, f.size, n_modes)
        w = 2.0 * np.pi * f[sel]
        arg = np.outer(tt, w) + ph[sel]
        x[:, i] = np.sin(arg).sum(axis=1)
        xd[:, i] = (np.cos(arg) * w).sum(axis=1)
    return _apply_ramp(x, xd, tt, ramp_fraction * T)


@excitations.register("chirp")
def chirp(t, n_modes: int, *, band_hz=None, seed: int = 0, ramp_fraction: float = 0.1, **_):
    """Swept sine through the band, ``f(t) = f_c - df cos(pi (i+1) t / T)`` for mode i."""
    lo, hi = _band(band_hz)
    T = float(t[-1] - t[0])
    tt = t - t[0]
    rng = np.random.default_rng(seed)
    wc, dw = np.pi * (lo + hi), np.pi * (hi - lo)
    x = np.zeros((t.shape[0], n_modes))
    xd = np.zeros_like(x)
    for i in range(n_modes):
        nu = np.pi * (i + 1) / T
        ph = rng.uniform(0.0, 2.0 * np.pi)
        # theta' = omega(t) = wc - dw cos(nu t)
        theta = wc * tt - dw / nu * np.sin(nu * tt) + ph
        omega = wc - dw * np.cos(nu * tt)
        x[:, i] = np.sin(theta)
        xd[:, i] = omega * np.cos(theta)
    return _apply_ramp(x, xd, tt, ramp_fraction * T)


def _smooth_step(t, width):
    """0 -> 1 over [-width/2, width/2] by a half sine, and its derivative."""
    u = np.clip(t / width, -0.5, 0.5)
    s = 0.5 * (1.0 + np.sin(np.pi * u))
    ds = np.where(np.abs(t) < 0.5 * width, 0.5 * np.pi / width * np.cos(np.pi * u), 0.0)
    return s, ds


@excitations.register("3211")
def multistep_3211(t, n_modes: int, *, band_hz=None, seed: int = 0, **_):
    """Smoothed 3-2-1-1 pulse trains, unit ``T0 = 1 / (2 f_c)``, staggered between modes."""
    lo, hi = _band(band_hz)
    t0 = 0.5 / math.sqrt(lo * hi)  # geometric band centre: the 1-unit pulse is half its period
    width = t0 / 3.0
    period = 8.0 * t0
    tt = t - t[0]
    rng = np.random.default_rng(seed)
    # (time in units of T0, jump): 0 -> +1 -> -1 -> +1 -> -1 -> 0
    pattern = ((0.0, 1.0), (3.0, -2.0), (5.0, 2.0), (6.0, -2.0), (7.0, 1.0))
    x = np.zeros((t.shape[0], n_modes))
    xd = np.zeros_like(x)
    for i in range(n_modes):
        start = width + i * t0
        n_trains = 0
        while start + 7.0 * t0 + 0.5 * width <= tt[-1]:
            sign = float(rng.choice((-1.0, 1.0)))
            for at, jump in pattern:
                s, ds = _smooth_step(tt - (start + at * t0), width)
                x[:, i] += sign * jump * s
                xd[:, i] += sign * jump * ds
            start += period
            n_trains += 1
        if n_trains == 0:
            raise ConfigError(
                f"signal '3211': a {tt[-1]:g} s record is shorter than one 3-2-1-1 "
                f"train of mode {i} ({8 * t0 + i * t0:.4g} s at band_hz = "
                f"[{lo:g}, {hi:g}]): run longer or raise the band"
            )
    return x, xd


@excitations.register("harmonic")
def harmonic(
    t,
    n_modes: int,
    *,
    frequency_hz=None,
    seed: int = 0,
    ramp_fraction: float = 0.0,
    phases=None,
    **_,
):
    """``sin(2 pi f t + phase_i)``; phases default to 0 for every mode."""
    if frequency_hz is None or not (float(frequency_hz) > 0 and math.isfinite(float(frequency_hz))):
        raise ConfigError(
            f"frequency_hz = {frequency_hz!r}: the harmonic signal needs a frequency > 0"
        )
    tt = t - t[0]
    T = float(tt[-1])
    w = 2.0 * np.pi * float(frequency_hz)
    ph = (
        np.zeros(n_modes)
        if phases is None
        else np.broadcast_to(np.asarray(phases, dtype=float), (n_modes,))
    )
    arg = w * tt[:, None] + ph[None, :]
    return _apply_ramp(np.sin(arg), w * np.cos(arg), tt, ramp_fraction * T)


def excitation(signal: str, t, n_modes: int, **options):
    """Unit-amplitude signal ``(x, xdot)`` of shape ``(nt, n_modes)`` from the registry.

    Parameters
    ----------
    signal : str
        Name in :data:`excitations`.
    t : (nt,) array_like
        Strictly increasing times [s]; the signal is defined relative to ``t[0]``.
    n_modes : int
    **options
        ``band_hz``, ``frequency_hz``, ``seed``, ``ramp_fraction``, ``phases``.

    Returns
    -------
    x, xdot : ndarray
        Normalised so that ``max |x_i| = 1`` for every mode (the derivative is
        scaled by the same factor, so it stays the exact derivative).
    """
    t = check_array("t", np.atleast_1d(t), shape=(None,))
    if t.shape[0] < 2 or np.any(np.diff(t) <= 0):
        raise ConfigError("t: need at least two strictly increasing times")
    if int(n_modes) < 1:
        raise ConfigError(f"n_modes = {n_modes!r}: must be >= 1")
    x, xd = excitations.get(signal)(t, int(n_modes), **options)
    peak = np.abs(x).max(axis=0)
    if np.any(~(peak > 0)):
        bad = int(np.flatnonzero(~(peak > 0))[0])
        raise ConfigError(
            f"signal {signal!r}: mode {bad} is identically zero over the record "
            f"({t[-1] - t[0]:g} s); check the band and the run length"
        )
    return x / peak, xd / peak
