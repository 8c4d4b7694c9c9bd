"""The compiled fast paths against their references.

* :func:`fsi_core.analysis.decay_rate` / :func:`dominant_frequency` (numba
  kernels) against the original SciPy implementation kept in
  :mod:`fsi_core.analysis._reference`, on every branch: growing, decaying,
  neutral, noisy, drifting, two-mode (band-pass isolation), given frequency,
  search band, analysis window, non-uniform-to-round-off sampling, and every
  error the analysis raises;
* :func:`decay_rates_batch` against one :func:`decay_rate` call per signal;
* the fused ROM-coupled march (``rom.kernels.march_volterra`` /
  ``march_neural``) against the step-by-step coupling loop.
"""

import math
import re

import numpy as np
import pytest

from fsi_core.analysis import (
    AnalysisError,
    DecayOptions,
    decay_rate,
    decay_rates_batch,
    dominant_frequency,
    modal_decay_rates,
)
from fsi_core.analysis._reference import decay_rate_reference, dominant_frequency_reference
from fsi_core.config import ConfigError

DT = 0.005  # the paper's physical step

#: delta is a least-squares slope of ln A over <= ~100 cycles: round-off of the
#: two implementations' sums (different order) moves it by ~1e-16; 1e-12 per
#: cycle is round-off with four orders of margin, and 1e-9 of DEFAULT_TOL.
DELTA_ROUNDOFF = 1e-12
#: Relative agreement of the other outputs (times, amplitudes, offset,
#: standard error). Measured: <= 3e-10 relative (the standard error of a
#: clean, exactly exponential signal is itself round-off, ~1e-14, so it is
#: compared with an absolute floor, STDERR_FLOOR).
RTOL = 1e-8
STDERR_FLOOR = 1e-12
#: The sub-bin frequency refinement is a bounded Brent search stopped at
#: xatol = 1e-7 of a bin in both implementations; on a flat-topped peak
#: round-off can move the last iterate anywhere within that.
FREQ_BIN_FRACTION = 1e-7


def damped(delta, f, duration, *, noise=0.0, offset=0.0, drift=0.0, quad=0.0, phase=0.3, seed=0):
    """exp(delta f t) cos(2 pi f t + phase) (+ trend, noise): delta per cycle."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, DT)
    x = np.exp(delta * f * t) * np.cos(2 * np.pi * f * t + phase) + offset + drift * t + quad * t**2
    return t, x + noise * rng.normal(size=t.size)


def _bin(t):
    """Width [Hz] of the 8x zero-padded periodogram bin of a record (the refinement's scale)."""
    return 1.0 / (8 * t.shape[0] * (t[1] - t[0]))


def assert_same_result(a, b, t):
    assert abs(a.delta - b.delta) <= DELTA_ROUNDOFF, (a.delta, b.delta)
    assert a.stderr == pytest.approx(b.stderr, rel=RTOL, abs=STDERR_FLOOR)
    assert a.n_cycles == b.n_cycles
    assert a.cls == b.cls
    np.testing.assert_allclose(a.window, b.window, rtol=0, atol=RTOL * t[-1])
    assert a.peaks.shape == b.peaks.shape
    np.testing.assert_allclose(a.peaks[:, 0], b.peaks[:, 0], rtol=0, atol=RTOL * t[-1])
    np.testing.assert_allclose(a.peaks[:, 1], b.peaks[:, 1], rtol=RTOL, atol=0)
    assert abs(a.frequency_hz - b.frequency_hz) <= FREQ_BIN_FRACTION * _bin(t)
    scale = max(1.0, abs(b.offset))
    assert abs(a.offset - b.offset) <= RTOL * scale


def _jittered(duration):
    """A time axis uniform to 1e-9 of a step: accepted as uniform by sampling_interval
    (rtol 1e-6) but not by the kernels' exact test, so the exact-phase branches run."""
    t = np.arange(0.0, duration, DT)
    return t + 1e-9 * DT * np.sin(np.arange(t.size))


def _growing_with_offset():
    return damped(0.08, 9.1, 6.0, offset=-2.0, drift=0.3)


def _two_modes():
    t = np.arange(0.0, 15.0, DT)
    return t, (
        np.exp(-0.05 * 2.2 * t) * np.cos(2 * np.pi * 2.2 * t)
        + 0.8 * np.exp(-0.02 * 5.8 * t) * np.cos(2 * np.pi * 5.8 * t + 1.0)
    )


def _jitter_case():
    t = _jittered(8.0)
    return t, np.exp(-0.03 * 5.8 * t) * np.cos(2 * np.pi * 5.8 * t) + 0.5


#: (id, signal factory, options): each one analysed successfully by both implementations.
SUCCESS = [
    ("decaying clean", lambda: damped(-0.10, 2.2, 20.0, offset=-1.0), {}),
    (
        "decaying noisy drifting",
        lambda: damped(-0.02, 5.8, 8.0, noise=0.01, offset=3.0, drift=0.4, quad=-0.02, seed=11),
        {},
    ),
    ("neutral clean", lambda: damped(0.0, 9.1, 5.0), {}),
    ("neutral noisy", lambda: damped(0.0, 2.2, 15.0, noise=0.02, offset=3.0, seed=3), {}),
    ("growing clean", lambda: damped(0.10, 2.2, 12.0), {}),
    ("growing noisy", lambda: damped(0.02, 11.5, 5.0, noise=0.01, seed=5), {}),
    ("growing, offset, drift", _growing_with_offset, {}),
    ("two modes: band-pass isolation", _two_modes, {}),
    ("two modes: fmin picks the second", _two_modes, {"fmin": 4.0}),
    ("two modes: fmax band", _two_modes, {"fmax": 4.0}),
    (
        "isolate always",
        lambda: damped(-0.03, 5.8, 12.0, noise=0.005, seed=2),
        {"isolate": "always"},
    ),
    (
        "frequency given",
        lambda: damped(-0.03, 5.8, 8.0, noise=0.005, seed=4),
        {"frequency_hz": 5.8},
    ),
    (
        "t_start / t_end window",
        lambda: damped(-0.05, 2.2, 15.0, noise=0.01, seed=6),
        {"t_start": 2.0, "t_end": 13.0},
    ),
    (
        "snr_min and tol",
        lambda: damped(-0.004, 5.8, 10.0, noise=0.01, seed=7),
        {"snr_min": 30.0, "tol": 0.01},
    ),
    ("jittered time axis (exact phases)", _jitter_case, {}),
]


@pytest.mark.parametrize("make,opts", [c[1:] for c in SUCCESS], ids=[c[0] for c in SUCCESS])
def test_decay_rate_equals_reference(make, opts):
    t, x = make()
    a = decay_rate(t, x, **opts)
    b = decay_rate_reference(t, x, **opts)
    assert_same_result(a, b, t)
    # and it is a real analysis of the signal (not two equal failures to measure)
    assert a.n_cycles >= 3 and np.isfinite(a.delta)


def _template(msg: str) -> str:
    """An error message with its numbers replaced (they may differ at round-off,
    e.g. the peak-to-peak 0 vs 4e-16 of a detrended constant)."""
    return re.sub(r"[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?", "#", msg)


def _fails(t, x, opts):
    out = []
    for f in (decay_rate, decay_rate_reference):
        with pytest.raises(AnalysisError) as exc:
            f(t, x, **opts)
        out.append(str(exc.value))
    return out


_T10 = np.arange(0.0, 10.0, DT)
_T20 = np.arange(0.0, 20.0, DT)

#: (id, t, x, options, message fragment): each one refused by both implementations.
FAILURES = [
    ("flat", _T10, np.full(_T10.size, 3.0), {}, "is flat"),
    ("ramp", _T10, 2.0 + 0.5 * _T10, {}, "is flat"),
    ("step: no oscillation", _T10, (_T10 > 5.0) * 1.0, {}, "fewer than 2.5 cycles"),
    (
        "white noise: no dominant frequency",
        _T10,
        np.random.default_rng(1).normal(size=_T10.size),
        {},
        "dominant frequency",
    ),
    ("coarse sampling", _T10, np.cos(2 * np.pi * 30.0 * _T10), {}, "coarsely sampled"),
    ("record too short in cycles", *damped(-0.05, 2.2, 1.5), {}, "cycles of"),
    (
        "too few samples in the window",
        *damped(-0.05, 2.2, 10.0),
        {"t_start": 9.95},
        "samples in the window",
    ),
    (
        "too short for the band-pass",
        *damped(-0.6, 2.2, 3.0, noise=0.05, seed=600),
        {},
        "too short for the",
    ),
    (
        "beating: not one exponential",
        _T10,
        np.cos(2 * np.pi * 5.0 * _T10) + np.cos(2 * np.pi * 5.3 * _T10),
        {},
        "exponential law",
    ),
    ("step in a band: too few extrema", _T10, np.exp(0.3 * _T10), {"fmin": 6.0}, "extrema found"),
    (
        "irregular extrema",
        _T10,
        np.tanh(0.05 * np.exp(0.5 * _T10)) * np.cos(2 * np.pi * 4.0 * _T10),
        {"fmin": 6.0},
        "not a regular oscillation",
    ),
    (
        "cycles below snr_min",
        _T20[:600],
        (np.cos(2 * np.pi * 2.2 * _T20[:600]) + 0.2 * np.random.default_rng(20).normal(size=600)),
        {"snr_min": 30.0},
        "standard errors",
    ),
    (
        "usable cycles span too few",
        *damped(-0.1, 5.8, 3.0, noise=0.05, seed=105),
        {"min_cycles": 6.0, "snr_min": 30.0},
        "usable cycles span",
    ),
    (
        "not finite",
        _T10,
        np.where(_T10 < 1.5, np.cos(2 * np.pi * 2.2 * _T10), np.nan),
        {},
        "not finite",
    ),
    (
        "non-uniform sampling",
        np.sort(np.random.default_rng(0).uniform(0, 10, _T10.size)),
        np.cos(2 * np.pi * 2.2 * _T10),
        {},
        "uniformly sampled",
    ),
    ("decreasing times", _T10[::-1], np.cos(2 * np.pi * 2.2 * _T10), {}, "strictly increasing"),
]


@pytest.mark.parametrize("t,x,opts,match", [c[1:] for c in FAILURES], ids=[c[0] for c in FAILURES])
def test_decay_rate_errors_equal_reference(t, x, opts, match):
    fast, ref = _fails(t, x, opts)
    assert match in fast, fast
    assert _template(fast) == _template(ref), (fast, ref)


def test_every_error_branch_of_the_cycle_kernel_is_exercised():
    """The failure list reaches every check of kernels.analyse_cycles that a
    signal can reach once the upstream checks have passed (so a new branch
    without a reference comparison shows up here). Codes 1, 2 (record too short
    for the smoothing window / the filter edges) and 4 (extrema below the noise)
    are guarded by the duration and band-fraction checks before them: a search
    over 1000 synthetic signals (decay rates, noise levels, durations, bursts,
    given frequencies) never reached them."""
    from fsi_core.analysis import decay as decay_mod
    from fsi_core.analysis import kernels

    codes = set()
    real = kernels.analyse_cycles

    def spy(*args):
        out = real(*args)
        codes.add(int(out[0]))
        return out

    try:
        decay_mod.kernels.analyse_cycles = spy
        for _, t, x, opts, _ in FAILURES:
            with pytest.raises(AnalysisError):
                decay_rate(t, x, **opts)
        decay_rate(*damped(-0.05, 2.2, 10.0))
    finally:
        decay_mod.kernels.analyse_cycles = real
    assert codes >= {
        kernels.CYCLES_OK,
        kernels.CYCLES_FEW_EXTREMA,
        kernels.CYCLES_IRREGULAR,
        kernels.CYCLES_NOISE_AMPLITUDES,
        kernels.CYCLES_TOO_FEW_CYCLES,
        kernels.CYCLES_NOT_EXPONENTIAL,
    }, codes


FREQ_CASES = [
    ("clean with offset", lambda t: np.cos(2 * np.pi * 9.1234 * t + 0.4) + 5.0, {}),
    (
        "noisy",
        lambda t: (
            2.0 * np.sin(2 * np.pi * 5.8 * t) + 0.1 * np.random.default_rng(3).normal(size=t.size)
        ),
        {},
    ),
    (
        "band",
        lambda t: np.sin(2 * np.pi * 5.8 * t) + 3 * np.sin(2 * np.pi * 1.1 * t),
        {"fmin": 3.0},
    ),
    (
        "band top",
        lambda t: np.sin(2 * np.pi * 5.8 * t) + 0.3 * np.sin(2 * np.pi * 1.1 * t),
        {"fmax": 3.0},
    ),
    ("constant detrend", lambda t: np.cos(2 * np.pi * 2.2 * t) + 0.2 * t, {"detrend": "constant"}),
    ("jittered axis", None, {}),
]


@pytest.mark.parametrize("make,opts", [c[1:] for c in FREQ_CASES], ids=[c[0] for c in FREQ_CASES])
def test_dominant_frequency_equals_reference(make, opts):
    if make is None:
        t = _jittered(12.0)
        x = np.cos(2 * np.pi * 3.3 * t)
    else:
        t = np.arange(0.0, 12.0, DT)
        x = make(t)
    a = dominant_frequency(t, x, **opts)
    b = dominant_frequency_reference(t, x, **opts)
    assert abs(a - b) <= FREQ_BIN_FRACTION * _bin(t), (a, b)


def test_dominant_frequency_errors_equal_reference():
    t = np.arange(0.0, 12.0, DT)
    for x, opts, match in [
        (np.ones(t.size), {}, "flat"),
        (np.cos(2 * np.pi * 3.0 * t), {"fmin": 150.0}, "search band"),
    ]:
        msgs = []
        for f in (dominant_frequency, dominant_frequency_reference):
            with pytest.raises(AnalysisError, match=match) as exc:
                f(t, x, **opts)
            msgs.append(str(exc.value))
        assert _template(msgs[0]) == _template(msgs[1])
    with pytest.raises(ConfigError, match="detrend"):
        dominant_frequency(t, np.cos(t), detrend="quadratic")


# -- batch ---------------------------------------------------------------------------


def _batch_signals():
    """Signals on one axis, with lengths that make some of them fail."""
    t = np.arange(0.0, 12.0, DT)
    rows, nv = [], []
    for k, (d, f) in enumerate([(-0.05, 2.2), (0.03, 5.8), (0.0, 9.1), (-0.1, 11.5), (0.02, 2.2)]):
        x = np.exp(d * f * t) * np.cos(2 * np.pi * f * t + 0.2 * k) + 0.5 * k
        x += 0.01 * np.random.default_rng(k).normal(size=t.size)
        rows.append(x)
        nv.append(t.size - 150 * k)
    rows.append(np.full(t.size, 2.0))  # flat: fails
    nv.append(t.size)
    short = np.cos(2 * np.pi * 2.2 * t)
    short[200:] = np.nan  # a stopped run: NaN after its last valid sample
    rows.append(short)
    nv.append(200)  # 1 s of 2.2 Hz: too short
    rows.append(short)
    nv.append(10)  # fewer than 16 samples
    return t, np.array(rows), np.array(nv)


def test_batch_equals_one_call_per_signal():
    """Bit-identical: the batch runs the same kernels in the same order."""
    t, X, nv = _batch_signals()
    out = decay_rates_batch(t, X, n_valid=nv, t_start=0.5)
    assert len(out) == X.shape[0]
    n_ok = 0
    for i in range(X.shape[0]):
        n = int(nv[i])
        try:
            ref = decay_rate(t[:n], X[i, :n], t_start=0.5)
        except AnalysisError as exc:
            assert out.error[i] == str(exc)
            assert math.isnan(out.delta[i]) and out.cls[i] == "undetermined" and not out.ok[i]
            continue
        n_ok += 1
        r = out.result(i)
        assert out.ok[i] and r.error is None
        for name in (
            "delta",
            "stderr",
            "n_cycles",
            "cls",
            "window",
            "frequency_hz",
            "offset",
            "tol",
        ):
            assert getattr(r, name) == getattr(ref, name), name
        np.testing.assert_array_equal(r.peaks, ref.peaks)
    assert n_ok == 5 and (~out.ok).sum() == 3


def test_batch_options_object_and_errors():
    t, X, nv = _batch_signals()
    opts = DecayOptions(tol=0.01, min_cycles=4.0)
    a = decay_rates_batch(t, X[:3], options=opts)
    b = [decay_rate(t, x, options=opts) for x in X[:3]]
    np.testing.assert_array_equal(a.delta, [r.delta for r in b])
    assert list(a.cls) == [r.cls for r in b] and a.tol == 0.01
    with pytest.raises(AnalysisError, match="^signal 5: signal is flat"):
        decay_rates_batch(t, X, n_valid=nv, on_error="raise")
    with pytest.raises(ConfigError, match="n_valid"):
        decay_rates_batch(t, X, n_valid=np.full(X.shape[0], t.size + 1))
    with pytest.raises(ConfigError, match="n_valid"):
        decay_rates_batch(t, X, n_valid=np.full(X.shape[0], 100.5))
    with pytest.raises(ConfigError, match="on_error"):
        decay_rates_batch(t, X, on_error="ignore")
    with pytest.raises(ConfigError, match="X"):
        decay_rates_batch(t, X[:, :-1])
    tb = t.copy()
    tb[50] = np.inf
    bad = decay_rates_batch(tb, X[:2], n_valid=[40, 100])
    assert bad.error[0] is not None and "too short" in bad.error[0]  # t[50] not in its part
    assert "times must be finite" in bad.error[1]


def test_modal_decay_rates_is_the_batch():
    t, X, _ = _batch_signals()
    q = X[:5].T
    res = modal_decay_rates(t, q, t_start=0.5)
    for i, r in enumerate(res):
        assert r.delta == decay_rate(t, q[:, i], t_start=0.5).delta


# -- fused ROM-coupled march -----------------------------------------------------------

#: The fused kernels reassociate sums (fastmath "reassoc", "contract"): round-off
#: per step, carried by the coupled march (1000 steps, stable or growing at
#: <= 0.13 per cycle). Measured difference ~1e-13 of each history's scale; 1e-9
#: leaves margin and is still far below anything the decay analysis resolves.
MARCH_RTOL = 1e-9
#: The neural step loop evaluates the network in float32 (torch), the fused kernel in
#: float64 with the same weights: the difference is float32 round-off (eps 1.2e-7)
#: of the network's terms, which partly cancel in the GAF (measured up to 1e-6 of the
#: force's scale, 2e-8 of q's); 1e-5 is that with margin, while a wrong weight or lag
#: in the kernel changes the histories by > 1e-3.
MARCH_RTOL_FLOAT32 = 1e-5


@pytest.mark.parametrize("family", ["volterra", "neural"])
@pytest.mark.parametrize("hold", ["zero", "linear"])
def test_fused_march_equals_step_loop(family, hold):
    from rom import testing as T
    from rom.coupled import simulate_rom

    rom = T.tiny_model(family)
    t = np.arange(801) * DT
    mach = np.array([0.45, 0.6, 0.4])
    alpha = np.array([10.0, 80.0, 0.0])
    q = np.array([700.0, 900.0, 1000.0])
    tau = np.array([1.2, 1.0, 1.0])
    kw = dict(
        mach=mach,
        alpha_deg=alpha,
        q_dyn=q,
        temperature=220.0,
        tau=tau,
        t=t,
        hold=hold,
        amplitude_guard=2.0,
    )
    fast = simulate_rom(rom, T.shell().model, **kw)
    slow = simulate_rom(rom, T.shell().model, **kw, fused=False)
    np.testing.assert_array_equal(fast.n_valid, slow.n_valid)
    np.testing.assert_array_equal(fast.status, slow.status)
    np.testing.assert_array_equal(fast.tripped, slow.tripped)
    rtol = MARCH_RTOL_FLOAT32 if family == "neural" else MARCH_RTOL
    for name in ("q", "qdot", "force"):
        a, b = getattr(fast, name), getattr(slow, name)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        scale = np.nanmax(np.abs(b), axis=0, keepdims=True)
        err = np.nanmax(np.abs(a - b) / scale)
        assert err <= rtol, (name, err)
    # the comparison covers a row that the amplitude guard stopped (Mach 0.4, alpha 0, q 1000)
    assert (fast.status == "amplitude_limit").any() and (fast.status == "completed").any()
