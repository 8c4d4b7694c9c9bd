"""Modal integrators (Eq. 8): closed-form checks, observed orders, stability.

Closed forms for x'' + 2 zeta w x' + w^2 x = F(t) (Chopra, Dynamics of
Structures, Ch. 2-3): homogeneous e^{-zeta w t}(C1 cos wd t + C2 sin wd t) plus
the particular solution of each force term.
"""

import math
import warnings

import numpy as np
import pytest
from scipy.linalg import expm

from fsi_core.config import ConfigError
from fsi_core.structure.integrators import (
    RK4,
    free_transition,
    StabilityWarning,
    integrators,
    make_integrator,
    simulate,
)
from fsi_core.structure.modal import ModalModel

SCHEMES = integrators.names()

# Phase-error constants of the schemes for an undamped mode: per step the phase
# error is (w dt)^(p+1) / C_p, so after time t it is w t (w dt)^p / C_p
# (RK4: C_4 = 120; trapezoidal/Newmark: C_2 = 12). Tolerances below are twice
# this bound (the factor 2 covers the amplitude error, of the same order).
PHASE_CONSTANT = {4: 120.0, 2: 12.0}
# The exact scheme is exact to round-off: 1e-10 relative allows ~1e4 steps of
# accumulated rounding at 1e-14 per step.
EXACT_TOL = 1e-10


def closed_form(t, w, zeta, x0, v0, *, f_cos=0.0, big_omega=None, f_const=0.0, f_ramp=0.0):
    """Exact response to f_cos cos(big_omega t) + f_const + f_ramp t."""
    t = np.asarray(t, dtype=float)
    wd = w * math.sqrt(1.0 - zeta**2)
    xp = np.zeros_like(t)
    vp = np.zeros_like(t)
    if f_cos:
        if zeta == 0.0 and big_omega == w:  # resonance: x_p = F t sin(w t) / (2 w)
            xp += f_cos * t * np.sin(w * t) / (2 * w)
            vp += f_cos * (np.sin(w * t) + w * t * np.cos(w * t)) / (2 * w)
        else:
            h = 1.0 / (w**2 - big_omega**2 + 2j * zeta * w * big_omega)
            z = f_cos * h * np.exp(1j * big_omega * t)
            xp += z.real
            vp += (1j * big_omega * z).real
    xp += f_const / w**2 + f_ramp * (t / w**2 - 2 * zeta / w**3)
    vp += f_ramp / w**2
    c1 = x0 - xp[0]
    c2 = (v0 - vp[0] + zeta * w * c1) / wd
    e = np.exp(-zeta * w * t)
    xh = e * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))
    vh = e * ((-zeta * w * c1 + wd * c2) * np.cos(wd * t) + (-zeta * w * c2 - wd * c1) * np.sin(wd * t))
    return xh + xp, vh + vp


# three modes: undamped, lightly and moderately damped
W = 2 * np.pi * np.array([2.2, 5.8, 11.5])
ZETA = np.array([0.0, 0.02, 0.3])
Q0 = np.array([1.0, -0.5, 0.2])
V0 = np.array([0.3, 2.0, -1.0])


def kc():
    return W**2, 2 * ZETA * W


def multi_closed_form(t, **forces):
    xs, vs = [], []
    for i in range(W.size):
        f = {k: (v[i] if isinstance(v, np.ndarray) else v) for k, v in forces.items()}
        x, v = closed_form(t, W[i], ZETA[i], Q0[i], V0[i], **f)
        xs.append(x)
        vs.append(v)
    return np.stack(xs, axis=1), np.stack(vs, axis=1)


def run_error(name, dt, t_end, force_fn=None, **forces):
    t = np.arange(0.0, t_end + 0.5 * dt, dt)
    f = None if force_fn is None else force_fn(t)
    res = simulate(kc(), t, f, Q0, V0, scheme=name)
    x, v = multi_closed_form(t, **forces)
    return np.max(np.abs(res.q - x)) / np.max(np.abs(x))


def scheme_tol(name, dt, t_end):
    integ = integrators.get(name)
    if integ.order is None:
        return EXACT_TOL
    wmax = W.max()
    return 2.0 * wmax * t_end * (wmax * dt) ** integ.order / PHASE_CONSTANT[integ.order]


@pytest.mark.parametrize("name", SCHEMES)
def test_free_decay_multimode_matches_closed_form(name):
    dt, t_end = 1.0 / (11.5 * 100), 3.0 / 2.2  # 100 steps per fastest period, 3 slow periods
    err = run_error(name, dt, t_end)
    assert err < scheme_tol(name, dt, t_end), (name, err)


@pytest.mark.parametrize("name", SCHEMES)
def test_observed_order_free_decay(name):
    """Error ratio on halving dt: 16 for RK4, 4 for Newmark; round-off for 'exact'."""
    integ = integrators.get(name)
    t_end = 1.0
    if integ.order is None:  # exact: round-off at any dt, nothing to converge
        assert run_error(name, 1 / 400, t_end) < EXACT_TOL
        return
    errs = [run_error(name, dt, t_end) for dt in (1 / 400, 1 / 800, 1 / 1600)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    # asymptotic range: w dt <= 0.18; observed order within 0.15 of the theory
    assert np.all(np.abs(orders - integ.order) < 0.15), (name, orders)


def test_rk4_fourth_order_with_linear_force():
    """A force linear in time is represented exactly, so RK4 keeps 4th order."""
    t_end = 1.0
    ramp = np.array([3.0, -1.0, 10.0])
    const = np.array([1.0, 2.0, 0.0])

    def ffn(t):
        return const + ramp * t[:, None]

    errs = [run_error("rk4", dt, t_end, ffn, f_const=const, f_ramp=ramp)
            for dt in (1 / 400, 1 / 800, 1 / 1600)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 4) < 0.15), orders
    # and the exact scheme is exact for it at any dt, here 20 steps per second
    assert run_error("exact", 1 / 20, t_end, ffn, f_const=const, f_ramp=ramp) < EXACT_TOL


@pytest.mark.parametrize("name", SCHEMES)
def test_harmonic_forcing_damped_multimode(name):
    """Off-resonance forcing of damped modes. The force is sampled at the steps
    and taken piecewise linear, so every scheme is limited to second order by
    that sampling (interpolation error (Omega dt)^2 / 8 of the force)."""
    big_omega = 2 * np.pi * np.array([3.0, 5.0, 9.0])
    amp = np.array([50.0, 200.0, 1000.0])

    def ffn(t):
        return amp * np.cos(big_omega * t[:, None])

    errs = [run_error(name, dt, 2.0, ffn, f_cos=amp, big_omega=big_omega)
            for dt in (1 / 1000, 1 / 2000)]
    ratio_order = math.log2(errs[0] / errs[1])
    # tolerance: force-sampling error (Omega dt)^2/8 times a dynamic amplification
    # of at most 1/(2 zeta) ~ 25 for the lightly damped mode, at dt = 1/2000
    tol = 25 * (big_omega.max() / 2000) ** 2 / 8
    assert errs[1] < tol, (name, errs)
    assert abs(ratio_order - 2.0) < 0.25, (name, ratio_order)


@pytest.mark.parametrize("name", SCHEMES)
def test_undamped_resonance(name):
    """x'' + w^2 x = F cos(w t), from rest: x = F t sin(w t) / (2 w), growing linearly."""
    w, f = 2 * np.pi * 2.2, 10.0
    dt = 1 / 2000
    t = np.arange(0.0, 5.0 + dt / 2, dt)
    res = simulate((np.array([w**2]), np.array([0.0])), t, f * np.cos(w * t)[:, None], 0.0, 0.0, name)
    x, _ = closed_form(t, w, 0.0, 0.0, 0.0, f_cos=f, big_omega=w)
    err = np.max(np.abs(res.q[:, 0] - x)) / np.max(np.abs(x))
    # second-order force sampling error (w dt)^2 / 8 accumulates secularly over
    # w t_end ~ 70 rad at resonance; 1e-3 is ~ 10x that bound's magnitude
    assert err < 1e-3, (name, err)


@pytest.mark.parametrize("name", [n for n in SCHEMES if integrators.get(n).unconditionally_stable])
def test_unconditional_stability(name):
    """w dt up to 1e4: spectral radius <= 1 and energy never grows."""
    w = np.array([1.0, 10.0, 100.0, 1000.0, 1.0e4])
    for zeta in (0.0, 0.05, 0.5, 0.99):
        integ = make_integrator(name, (w**2, 2 * zeta * w))
        rho = integ.spectral_radius(1.0)
        assert np.all(rho <= 1.0 + 1e-12), (zeta, rho)
        q, v = np.ones_like(w), np.zeros_like(w)
        e0 = 0.5 * (v**2 + w**2 * q**2)
        for _ in range(500):
            q, v = integ.step(q, v, 1.0, np.zeros_like(w), np.zeros_like(w))
        e = 0.5 * (v**2 + w**2 * q**2)
        assert np.all(np.isfinite(e))
        # energy: conserved (undamped, to round-off) or dissipated (damped)
        assert np.all(e <= e0 * (1 + 1e-9)), (zeta, e / e0)
        if zeta == 0.0:
            assert np.allclose(e, e0, rtol=1e-8), e / e0


def test_rk4_stability_limit_and_warning():
    w = 2 * np.pi * 11.5
    integ = RK4(np.array([w**2]), np.array([0.0]))
    # undamped RK4 limit: |R(i w dt)| = 1 at w dt = 2 sqrt(2)
    assert integ.max_stable_dt() == pytest.approx(2 * math.sqrt(2) / w, rel=1e-9)
    assert integ.spectral_radius(0.99 * integ.max_stable_dt())[0] <= 1.0
    assert integ.spectral_radius(1.01 * integ.max_stable_dt())[0] > 1.0
    with pytest.warns(StabilityWarning, match="exceeds the stability limit"):
        integ.step(np.ones(1), np.zeros(1), 0.05, np.zeros(1), np.zeros(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error", StabilityWarning)
        RK4(np.array([w**2]), np.array([0.0])).step(np.ones(1), np.zeros(1), 0.005, np.zeros(1))


@pytest.mark.parametrize("name", SCHEMES)
def test_coefficients_reproduce_step(name):
    integ = make_integrator(name, kc())
    rng = np.random.default_rng(1)
    q, v, f0, f1 = rng.normal(size=(4, 3))
    phi, g0, g1 = integ.coefficients(0.01)
    y = np.stack([q, v], -1)
    lin = np.einsum("mij,mj->mi", phi, y) + g0 * f0[:, None] + g1 * f1[:, None]
    qs, vs = integ.step(q, v, 0.01, f0, f1)
    assert np.allclose(lin, np.stack([qs, vs], -1), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", SCHEMES)
def test_batched_matches_single(name):
    """Leading batch axes broadcast: a (4, m) batch equals four separate runs."""
    k = np.array([[1.0, 4.0], [9.0, 16.0], [25.0, 36.0], [0.5, 2.0]])
    c = 0.1 * np.sqrt(k)
    integ = make_integrator(name, (k, c))
    q = np.ones((4, 2))
    v = np.zeros((4, 2))
    f = np.full((4, 2), 0.3)
    qb, vb = integ.step(q, v, 0.05, f, 2 * f)
    for i in range(4):
        qs, vs = make_integrator(name, (k[i], c[i])).step(q[i], v[i], 0.05, f[i], 2 * f[i])
        assert np.allclose(qb[i], qs, rtol=1e-13) and np.allclose(vb[i], vs, rtol=1e-13)


def test_generalized_mass_divides_force():
    """Non-normalised shapes: mu q'' + mu c q' + mu k q = F, static q = F / (mu w^2)."""
    x = np.zeros((1, 3))
    model = ModalModel(node_coords=x, frequencies_hz=[1.0, 2.0], damping_ratios=[0.1, 0.2],
                       mode_shapes=np.ones((2, 1, 3)), generalized_masses=[4.0, 0.5])
    integ = make_integrator("exact", model)
    dt = 0.01
    t = np.arange(0, 1.0 + dt / 2, dt)
    f = np.array([2.0, 3.0])
    res = simulate(integ, t, np.broadcast_to(f, (t.size, 2)), 0.0, 0.0)
    for i in range(2):
        w, z, mu = model.omega[i], model.damping_ratios[i], model.generalized_masses[i]
        x_ref, _ = closed_form(t, w, z, 0.0, 0.0, f_const=f[i] / mu)
        assert np.allclose(res.q[:, i], x_ref, rtol=EXACT_TOL, atol=EXACT_TOL * abs(x_ref).max())


@pytest.mark.parametrize("hold,order", [("zero", 1), ("linear", 2)])
def test_callable_force_weak_coupling_order(hold, order):
    """State-dependent force F = -kappa q evaluated at q_n (weak coupling): the
    staggered error is first order with a held force, second with the linear
    predictor, on top of the (exact) structural step."""
    w, kappa = 2 * np.pi * 1.0, 20.0
    w_eff = math.sqrt(w**2 + kappa)
    errs = []
    for dt in (1 / 200, 1 / 400):
        t = np.arange(0, 2.0 + dt / 2, dt)
        res = simulate((np.array([w**2]), np.array([0.0])), t, lambda tt, q, v: -kappa * q,
                       1.0, 0.0, scheme="exact", hold=hold)
        errs.append(np.max(np.abs(res.q[:, 0] - np.cos(w_eff * t))))
    observed = math.log2(errs[0] / errs[1])
    assert abs(observed - order) < 0.2, (hold, errs, observed)


def test_divergent_run_is_flagged_not_raised():
    w = 2 * np.pi
    t = np.arange(0, 200.0, 0.01)
    # strong negative aerodynamic damping F = +40 qdot: growth e^{20 t} overflows
    res = simulate((np.array([w**2]), np.array([0.0])), t, lambda tt, q, v: 40.0 * v, 1e-3, 0.0)
    assert res.diverged
    assert np.isfinite(res.q[0, 0]) and np.isnan(res.q[-1, 0])


def test_bad_input_errors():
    with pytest.raises(ConfigError, match="dt"):
        make_integrator("rk4", kc()).step(Q0, V0, -0.1, Q0)
    with pytest.raises(ConfigError, match="strictly increasing"):
        simulate(kc(), [0.0, 0.1, 0.1], None, Q0, V0)
    with pytest.raises(ConfigError, match="stiffness"):
        make_integrator("exact", (np.array([-1.0]), np.array([0.0])))
    with pytest.raises(KeyError, match="unknown modal integrator"):
        make_integrator("euler", kc())
    with pytest.raises(ConfigError, match="force"):
        simulate(kc(), np.arange(5.0), np.zeros((4, 3)), Q0, V0)


@pytest.mark.parametrize("k,c", [(4.0, 0.3), (4.0, 4.0), (4.0, 10.0), (0.0, 0.0), (0.0, 2.0),
                                 (1.0, 2.0 + 1e-7), (1.0, 2.0 - 1e-7), (1e6, 0.0)])
def test_free_transition_matches_expm(k, c):
    """Closed-form e^{Ah} against scipy's expm (under-, critically, over-damped, rigid)."""
    h = 0.37 if k < 1e3 else 1e-3  # keep |A h| moderate where expm itself is exact
    ref = expm(np.array([[0.0, 1.0], [-k, -c]]) * h)
    # 1e-13: a few ulps of the O(1..sqrt(k)) entries
    assert np.allclose(free_transition(k, c, h), ref, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("name", SCHEMES)
def test_simulate_compiled_march_equals_step_loop(name):
    """simulate() marches an array force with the compiled one-step map; it must
    equal stepping the scheme itself (RK4: its four stages) step by step."""
    integ = make_integrator(name, kc())
    dt = 0.004
    t = np.arange(0.0, 1.0, dt)
    f = np.stack([30 * np.sin(7 * t), 5 + t, np.cos(20 * t)], axis=1)
    res = simulate(integ, t, f, Q0, V0)
    q, v = Q0.copy(), V0.copy()
    for n in range(t.size - 1):
        q, v = integ.step(q, v, dt, f[n], f[n + 1])
    assert np.allclose(res.q[-1], q, rtol=1e-11, atol=1e-12) and np.allclose(res.qdot[-1], v, rtol=1e-11, atol=1e-12)


def test_unstable_rk4_array_march_is_flagged():
    """RK4 beyond its limit: a StabilityWarning, then a run that ends flagged as
    diverged (NaN after the first non-finite state), not an exception."""
    w = 2 * np.pi * 11.5
    integ = RK4(np.array([w**2]), np.array([0.0]))
    dt = 2.0 * integ.max_stable_dt()
    t = np.arange(0, 5000) * dt
    with pytest.warns(StabilityWarning):
        res = simulate(integ, t, np.zeros((t.size, 1)), 1.0, 0.0)
    assert res.diverged and np.isfinite(res.q[10, 0]) and np.isnan(res.q[-1, 0])
