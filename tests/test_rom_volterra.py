"""Volterra GAF model: identification recovers a known system (rom.volterra, rom.basis)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from rom import testing as T
from rom.basis import discretize_foh, kernel_bases, make_basis
from rom.metrics import nrmse
from rom.scaling import sequence_from_record
from rom.synthetic import SyntheticAero, forced_motion_record
from rom.volterra import QuasiSteadyGAF, VolterraGAF, ridge_gcv


@pytest.mark.parametrize("name", kernel_bases.names())
def test_foh_discretisation_is_exact_for_linear_input(name):
    A, B = make_basis(name, 4, 0.7)
    h, x0, u0, u1 = 0.13, np.linspace(0.1, 0.4, 4), 0.3, -0.5
    phi, g0, g1 = discretize_foh(A, B, h)
    ref = solve_ivp(
        lambda t, x: A @ x + B * (u0 + (u1 - u0) * t / h), (0, h), x0, rtol=1e-12, atol=1e-14
    )
    # tolerance: the ODE solver's own accuracy (rtol 1e-12)
    np.testing.assert_allclose(phi @ x0 + g0 * u0 + g1 * u1, ref.y[:, -1], atol=1e-11)


def test_laguerre_functions_are_orthonormal():
    A, B = make_basis("laguerre", 5, 0.9)
    h = 2e-3
    s = np.arange(0.0, 60.0, h)
    E = expm(A * h)
    L = np.empty((s.size, 5))
    x = B.copy()
    for i in range(s.size):
        L[i], x = x, E @ x
    w = np.full(s.size, h)
    w[0] = h / 2
    # tolerance: trapezoidal quadrature error O(h^2 a^3) plus the tail beyond s = 60
    np.testing.assert_allclose((L.T * w) @ L, np.eye(5), atol=1e-4)


def test_ridge_gcv_recovers_exact_coefficients_and_shrinks_noise():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((400, 6)) * [1.0, 10.0, 0.1, 1.0, 2.0, 1e-3]
    beta = np.array([[1.0, -0.2, 3.0, 0.5, 0.0, 400.0]])
    y = 0.7 + X @ beta.T
    coef, icpt, pen, _ = ridge_gcv(X, y, np.logspace(-10, 1, 23))
    # noise-free: GCV picks ~no penalty (relative 1e-10: bias ~ 1e-10 of each coefficient)
    np.testing.assert_allclose(coef, beta, rtol=1e-6, atol=1e-9)
    assert icpt[0] == pytest.approx(0.7, rel=1e-8)
    noise = rng.standard_normal((400, 1))  # unrelated target: heavy shrinkage
    coef_n, _, pen_n, _ = ridge_gcv(X, noise, np.logspace(-10, 1, 23))
    assert pen_n[0, 0] > 1e-2 > pen[0, 0]
    assert np.linalg.norm(coef_n * X.std(axis=0)) < 0.1


def test_recovers_the_linear_system():
    """First-order kernels: the identified GAF matrix H(ik) matches the exact one.

    The truth's lags have poles b = 0.25 and 1.2; a Laguerre expansion with pole
    a = 0.8 converges like |(b - a)/(b + a)|^n, 0.52^6 = 2 % of the slow lag's
    part for n = 6 functions: hence the 3 % tolerance on the whole response.
    """
    aero = SyntheticAero(T.shell(), quadratic_gain=0.0)
    runs = [
        forced_motion_record(
            aero, mach=0.6, q_dyn=800.0, alpha_deg=45.0, signal=s, seed=i, duration=2.5
        )
        for i, s in enumerate(("random", "chirp"))
    ]
    rom = VolterraGAF(n_basis=6, pole=0.8, quadratic=False).fit(runs)
    k = np.linspace(0.1, 3.0, 30)  # structural reduced frequencies 0.7-3.6
    H = rom.frequency_response(0.6, 45.0, k)
    Ht = aero.frequency_response(0.6, 45.0, T.shell().model, k)
    assert np.linalg.norm(H - Ht) / np.linalg.norm(Ht) < 0.03
    # the modes are coupled (non-diagonal H) and the coupling is recovered too
    off = ~np.eye(4, dtype=bool)
    assert np.linalg.norm(Ht[:, off]) > 0.1 * np.linalg.norm(Ht)
    assert np.linalg.norm((H - Ht)[:, off]) / np.linalg.norm(Ht[:, off]) < 0.05


def test_recovers_the_quadratic_and_static_parts():
    """Second-order kernel and static part, held-out run (training condition, other q, tau)."""
    aero = T.aero()
    rom = T.tiny_model("volterra")
    held = forced_motion_record(
        aero,
        mach=0.55,
        alpha_deg=45.0,
        q_dyn=700.0,
        tau=1.2,
        signal="random",
        seed=77,
        duration=T.DURATION,
    )
    sq = sequence_from_record(held)
    sysm = aero.modal_system(sq.mach, sq.alpha_deg, T.shell().model)
    terms = rom.predict_terms(held)
    quad_true = np.einsum("iab,ta,tb->ti", sysm["N"], sq.eta, sq.eta)
    # the quadratic part is ~1 % of the fluctuations ("mild") ...
    assert np.linalg.norm(quad_true) > 0.005 * np.linalg.norm(sq.coeff - sq.coeff.mean(axis=0))
    # ... and is recovered to 10 % of itself, i.e. 0.1 % of the signal: the level at which
    # the linear kernels' truncation error (NRMSE ~ 1e-3) leaks into the quadratic block
    assert np.linalg.norm(terms["quadratic"] - quad_true) / np.linalg.norm(quad_true) < 0.1
    # static part C0 (eta = 0): to 1e-4 of itself (it is 100x the fluctuations)
    np.testing.assert_allclose(
        terms["static"][0], sysm["C0"], rtol=0, atol=1e-4 * np.abs(sysm["C0"]).max()
    )
    assert (
        nrmse(
            terms["static"] + terms["linear"] + terms["quadratic"], rom.predict_coefficients(held)
        ).max()
        < 1e-12
    )


def test_beats_quasi_steady_on_held_out_runs():
    """Issue 7's CI check: held-out forced motions at training conditions (other q, tau)."""
    vol = T.tiny_model("volterra")
    qs = T.tiny_model("quasi_steady")
    held = T.held_out_records()[:2]
    e_vol = np.array([vol.nrmse(r) for r in held])
    e_qs = np.array([qs.nrmse(r) for r in held])
    assert np.all(e_vol < 0.2 * e_qs), (e_vol, e_qs)
    assert e_vol.max() < 0.05


@pytest.mark.parametrize("method", ["linear", "rbf"])
def test_interpolated_model_blends_neighbouring_conditions(method):
    rom = T.tiny_model("volterra", interpolation=method)
    c, i = rom.coefficients_at([0.4, 0.55], [0.0, 22.5])
    j = {tuple(p): n for n, p in enumerate(rom.conditions_.tolist())}
    # at a training condition: that condition's kernels (to the round-off of the RBF solve)
    own = rom.coef_[0, j[(0.4, 0.0)]]
    np.testing.assert_allclose(c[0, 0], own, rtol=1e-9, atol=1e-9 * np.abs(own).max())
    if method == "linear":
        # (0.55, 22.5) lies in the triangle (0.4, 0), (0.7, 0), (0.55, 45) of the hull with
        # barycentric weights 1/4, 1/4, 1/2: the kernels are blended with those weights
        w = np.zeros(5)
        w[[j[(0.4, 0.0)], j[(0.7, 0.0)], j[(0.55, 45.0)]]] = (0.25, 0.25, 0.5)
    else:
        from rom.hull import interpolation_weights

        w = interpolation_weights(rom.hull_, [0.55], [22.5], "rbf")[0]
        assert w.sum() == pytest.approx(1.0, abs=1e-12) and np.count_nonzero(np.abs(w) > 1e-12) > 3
    blend = np.tensordot(w, rom.coef_[0], axes=(0, 0))
    np.testing.assert_allclose(c[0, 1], blend, rtol=1e-12, atol=1e-12 * np.abs(blend).max())


def test_bootstrap_sigma_grows_with_the_noise():
    """Bootstrap spread is ~ proportional to the measurement noise (linear least squares)."""
    rec = T.held_out_records()[1]
    sig = []
    for noise in (0.02, 0.04):
        runs = list(
            T.training_records(
                conditions=((0.4, 90.0),),
                signals=("random", "chirp", "random"),
                noise=noise,
                seed=40,
            )
        )
        rom = VolterraGAF(n_basis=4, pole=0.8, n_bootstrap=6, random_state=3).fit(runs)
        _, s = rom.predict_coefficients(rec, return_std=True)
        sig.append(float(np.sqrt(np.mean(s**2))))
    assert sig[0] > 0
    # doubling the noise doubles the spread; the bootstrap of 6 refits scatters by ~30 %
    assert 1.4 < sig[1] / sig[0] < 2.8, sig
    clean = VolterraGAF(n_basis=4, pole=0.8).fit(
        list(T.training_records(conditions=((0.4, 90.0),)))
    )
    assert np.all(clean.predict_coefficients(rec, return_std=True)[1] == 0.0)


def test_interpolator_is_chosen_by_leave_one_condition_out():
    rom = T.tiny_model("volterra")
    cv = rom.interpolation_cv_
    assert set(cv) == {"linear", "rbf", "quintic"}
    finite = {k: v for k, v in cv.items() if np.isfinite(v)}
    assert rom.interpolation_ == min(finite, key=finite.get)
    fixed = T.tiny_model("volterra", interpolation="linear")
    assert fixed.interpolation_ == "linear" and set(fixed.interpolation_cv_) == {"linear"}


def test_quasi_steady_has_no_memory_or_quadratic_terms():
    qs = QuasiSteadyGAF().fit(list(T.training_records()[:2]))
    assert qs.feature_names() == [f"eta[{j}]" for j in range(4)] + [f"eta'[{j}]" for j in range(4)]
    assert qs.pole_ is None


def test_apparent_mass_term_is_recovered_and_needed():
    """A GAF with an apparent-mass part, C = C0 + D eta + M eta'' (eta'' the backward
    second difference the model uses, so the truth is in the model class): the
    identified transfer matrix is D - k^2 M to the ridge bias (GCV picks r = 1e-10 on
    noise-free data: measured relative error 1e-9, tolerance 1e-6), and a model without
    the term misses it by far (measured 38 %, asserted > 10 %) even with six lag states."""
    import dataclasses

    from rom.volterra import second_difference

    aero = SyntheticAero(T.shell(), quadratic_gain=0.0)
    rng = np.random.default_rng(7)
    D = rng.normal(size=(4, 4))
    M = 0.05 * rng.normal(size=(4, 4))
    seqs = []
    for i, sig in enumerate(("random", "chirp")):
        rec = forced_motion_record(
            aero, mach=0.6, q_dyn=800.0, alpha_deg=45.0, signal=sig, seed=i, duration=2.5
        )
        sq = sequence_from_record(rec)
        coeff = 0.1 + sq.eta @ D.T + second_difference(sq.eta, sq.ds) @ M.T
        seqs.append(dataclasses.replace(sq, coeff=coeff))
    k = np.linspace(0.1, 3.0, 30)
    exact = D[None] - (k**2)[:, None, None] * M[None]
    rom = VolterraGAF(n_basis=2, pole=0.8, quadratic=False, n_basis2=0).fit(seqs)
    H = rom.frequency_response(0.6, 45.0, k)
    assert np.linalg.norm(H - exact) / np.linalg.norm(exact) < 1e-6
    assert nrmse(rom.predict(seqs[1]), seqs[1].gaf()).max() < 1e-6
    without = VolterraGAF(n_basis=6, pole=0.8, quadratic=False, n_basis2=0, acceleration=False)
    Hw = without.fit(seqs).frequency_response(0.6, 45.0, k)
    assert np.linalg.norm(Hw - exact) / np.linalg.norm(exact) > 0.1
