"""Start-up drift of the GAFs (rom.drift) and the separate static interpolation.

The drift of a coarse full-solver run (a flow converged to ~1.6 of 3 orders before the
motion starts) is a slow signal in F(t) that the motion does not explain. These tests put
a known drift on top of a known quasi-steady system and check that the per-run nuisance
terms recover the kernels where the old fit (no drift terms) is biased.
"""

import dataclasses

import numpy as np
import pytest

from fsi_core.config import ConfigError
from rom import testing as T
from rom.drift import drift_basis, remove_drift
from rom.scaling import sequence_from_record
from rom.synthetic import forced_motion_record
from rom.volterra import QuasiSteadyGAF, VolterraGAF


def test_drift_basis_is_orthonormal_and_orthogonal_to_the_mean():
    Q = drift_basis(301, 4)
    assert Q.shape == (301, 4)
    # tolerance: round-off of a QR factorisation of a 301 x 5 matrix
    np.testing.assert_allclose(Q.T @ Q, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(Q.sum(axis=0), 0.0, atol=1e-12)
    assert drift_basis(10, 0).shape == (10, 0)
    with pytest.raises(ConfigError, match="drift order"):
        drift_basis(10, -1)
    with pytest.raises(ConfigError, match="more than 3 samples"):
        drift_basis(3, 3)


def test_remove_drift_removes_polynomials_and_keeps_the_mean():
    t = np.linspace(0.0, 5.0, 401)
    tau = 2.0 * t / t[-1] - 1.0
    rng = np.random.default_rng(0)
    x = rng.standard_normal((401, 2))
    poly = np.column_stack([3.0 + 2.0 * tau - 5.0 * tau**3, -1.0 + 0.5 * tau**4])
    out = remove_drift(x + poly, 4)
    # a polynomial of order <= 4 goes, up to its mean (the constant is not a drift column)
    ref = remove_drift(x, 4)
    np.testing.assert_allclose(out - out.mean(0), ref - ref.mean(0), atol=1e-11)
    np.testing.assert_allclose(out.mean(0), (x + poly).mean(0), atol=1e-12)
    # order 0 is the identity
    assert np.array_equal(remove_drift(x, 0), x)


def _qs_truth(sq, C0, D, E):
    return C0 + sq.eta @ D.T + sq.eta_dot @ E.T


def _drifting_runs(amplitude):
    """Quasi-steady truth C = C0 + D eta + E eta' on a synthetic forced motion, plus a
    start-up transient (decaying exponential) and a slow wander that no eta explains."""
    rec = forced_motion_record(T.aero(), mach=0.6, q_dyn=800.0, alpha_deg=45.0,
                               signal="random", seed=3, duration=5.0)
    sq = sequence_from_record(rec)
    m = sq.n_modes
    rng = np.random.default_rng(5)
    D = rng.normal(0.0, 1.0, (m, m)) + 3.0 * np.eye(m)
    E = rng.normal(0.0, 0.3, (m, m))
    C0 = rng.normal(0.0, 0.1, m)
    clean = _qs_truth(sq, C0, D, E)
    s = sq.s / sq.s[-1]
    sd = (clean - clean.mean(0)).std(0)
    drift = amplitude * sd * (np.exp(-s / 0.15)[:, None] * np.array([1.0, -0.7, 0.5, 0.9])
                              + 0.5 * np.sin(np.pi * s)[:, None] * np.array([0.4, 1.0, -0.8, 0.3]))
    return dataclasses.replace(sq, coeff=clean + drift), D, E, C0, drift


def test_drift_terms_recover_the_kernels_that_the_plain_fit_misses():
    """Drift 3x the fluctuations (the reference runs: C1 wanders by about the size of its
    fluctuations). With order-4 drift terms the stiffness D is recovered to 2 % (what an
    order-4 polynomial leaves of an exponential of time constant 0.15 record lengths,
    correlated with the motion over a finite record: measured 0.2 %); the plain fit of
    the same data is off by far more (measured 10 %, asserted > 3x the new error)."""
    sq, D, E, C0, drift = _drifting_runs(3.0)
    new = QuasiSteadyGAF(drift_order=4).fit([sq])
    old = QuasiSteadyGAF(drift_order=0).fit([sq])
    m = sq.n_modes

    def err(model):
        return np.linalg.norm(model.coef_[0, 0][:, :m] - D) / np.linalg.norm(D)

    assert new.drift_order_ == 4 and old.drift_order_ == 0
    assert err(new) < 0.02, err(new)
    assert err(old) > 3.0 * err(new), (err(old), err(new))
    # the static part is the settled mean: the run's mean minus its drift's projection on
    # the constant (the drift columns have zero mean), within the same 2 % of the drift
    truth0 = C0 + drift.mean(0)
    sc = (sq.coeff - sq.coeff.mean(0)).std(0)
    assert np.all(np.abs(new.intercept_[0, 0] - truth0) < 0.02 * 3.0 * sc)


def test_drift_order_does_not_bias_a_drift_free_fit():
    """No drift: the drift terms cost a little low-frequency information only, no bias."""
    sq, D, E, C0, _ = _drifting_runs(0.0)
    fit = QuasiSteadyGAF(drift_order=4).fit([sq])
    m = sq.n_modes
    # the truth is in the model class and noise-free: only the GCV ridge bias remains
    # (relative penalty 1e-10: measured 1e-10 of max |D|; tolerance 1e-6)
    np.testing.assert_allclose(fit.coef_[0, 0][:, :m], D, rtol=0, atol=1e-6 * np.abs(D).max())
    np.testing.assert_allclose(fit.coef_[0, 0][:, m:], E, rtol=0, atol=1e-6 * np.abs(D).max())


def test_drift_order_and_interpolators_are_chosen_by_leave_one_condition_out():
    """On a 3 x 3 grid (5 conditions inside the hull of the others) 'auto' chooses the drift
    order, the kernel and the static interpolators by their own cross-validation scores."""
    conds = tuple((m, a) for m in (0.4, 0.55, 0.7) for a in (0.0, 45.0, 90.0))
    runs = list(T.training_records(conditions=conds, signals=("random",), seed=11))
    rom = QuasiSteadyGAF().fit(runs)
    assert rom.drift_order_ in (0, 2, 4) and rom.cv_drift_order_ == 4
    cv, scv = rom.interpolation_cv_, rom.static_interpolation_cv_
    assert set(cv) == set(scv) == {"linear", "rbf", "quintic"}
    assert rom.interpolation_ == min(cv, key=cv.get)
    assert rom.static_interpolation_ == min(scv, key=scv.get)
    # the intercepts are interpolated with the static interpolator, the kernels with theirs
    from rom.hull import interpolation_weights

    c, i = rom.coefficients_at([0.5], [30.0])
    ws = interpolation_weights(rom.hull_, [0.5], [30.0], rom.static_interpolation_)[0]
    wk = interpolation_weights(rom.hull_, [0.5], [30.0], rom.interpolation_)[0]
    np.testing.assert_allclose(i[0, 0], ws @ rom.intercept_[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(c[0, 0], np.tensordot(wk, rom.coef_[0], axes=(0, 0)),
                               rtol=1e-12, atol=1e-14)


def test_drift_settings_survive_save_and_load(tmp_path):
    sq, *_ = _drifting_runs(1.0)
    rom = QuasiSteadyGAF(drift_order=2, static_interpolation="linear").fit([sq])
    back = VolterraGAF.load(rom.save(tmp_path / "qs"))
    assert back.drift_order_ == 2 and back.static_interpolation_ == "linear"
    np.testing.assert_array_equal(back.predict_coefficients(sq), rom.predict_coefficients(sq))


@pytest.mark.parametrize("bad", [-1, 9, 2.5, "high", True])
def test_bad_drift_order_is_refused(bad):
    with pytest.raises(ConfigError, match="drift_order"):
        QuasiSteadyGAF(drift_order=bad).fit(list(T.training_records()[:1]))
