"""Coupling-loop pieces without CFD: predictors, accelerators, signals, rigid sections,
and the time loop with an analytic fluid (zero load, energy balance per scheme)."""

import math

import numpy as np
import pytest

from fsi_core.config import ConfigError
from fsi_core.coupling import (
    AmplitudeLimitReached,
    CouplingDriver,
    CouplingSettings,
    Loads,
    accelerators,
    excitation,
    excitations,
    mass_from_mass_ratio,
    predictors,
    rigid_mode_field,
    rigid_section_model,
)
from fsi_core.coupling.schemes import History, make_accelerator, make_predictor
from fsi_core.structure.integrators import integrators

# ---------------------------------------------------------------------------
# predictors
# ---------------------------------------------------------------------------


def _history(fn, dfn, times):
    h = History()
    for t in times:
        h.push(t, fn(t), dfn(t), fn(t))
    return h


@pytest.mark.parametrize("name", predictors.names())
def test_predictor_is_exact_for_polynomials_of_its_order(name):
    """Each predictor extrapolates a polynomial of its order exactly (non-uniform steps)."""
    p = make_predictor(name)
    times = [0.0, 0.3, 0.7]  # unequal steps: the variable-step formulas are exercised
    t_next = 1.2
    coef = np.array([0.4, -1.3, 0.7])
    order = p.order

    def f(t):
        return np.array([sum(coef[k] * t**k for k in range(order + 1))])

    def df(t):
        return np.array([sum(k * coef[k] * t ** (k - 1) for k in range(1, order + 1))])

    h = _history(f, df, times)
    if p.kind == "force":
        got, want = p.force(t_next, h), f(t_next)
    else:
        # a displacement predictor of order k integrates a velocity polynomial of degree k - 1
        # exactly, i.e. positions of degree k
        got, want = p.displacement(t_next, h), f(t_next)
    # round-off of a few operations on O(1) numbers
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)


def test_predictor_orders_of_accuracy():
    """On a smooth force the extrapolation error falls as h^(order+1)."""
    for name in ("none", "force_linear", "force_quadratic"):
        p = make_predictor(name)
        errs = []
        for h in (0.1, 0.05):
            hist = _history(
                lambda t: np.array([np.sin(t)]),
                lambda t: np.array([np.cos(t)]),
                [1.0 - 2 * h, 1.0 - h, 1.0],
            )
            errs.append(abs(p.force(1.0 + h, hist)[0] - np.sin(1.0 + h)))
        observed = math.log2(errs[0] / errs[1])
        # local extrapolation error O(h^(p+1)); +-0.3 covers the pre-asymptotic range at h = 0.1
        assert abs(observed - (p.order + 1)) < 0.3, (name, observed)


# ---------------------------------------------------------------------------
# accelerators on a linear fixed-point problem
# ---------------------------------------------------------------------------


def _affine_problem(m, seed, rho):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((m, m)))
    lam = rho * np.linspace(-1.0, 1.0, m)  # eigenvalues of the map in [-rho, rho]
    A = q @ np.diag(lam) @ q.T
    b = rng.standard_normal(m)
    x_star = np.linalg.solve(np.eye(m) - A, b)
    return (lambda x: A @ x + b), x_star


@pytest.mark.parametrize("name", accelerators.names())
def test_accelerator_converges_on_contractive_affine_map(name):
    """Every accelerator finds the fixed point of x -> A x + b (spectral radius 0.6)."""
    H, x_star = _affine_problem(3, 1, 0.6)
    acc = make_accelerator(name, omega=0.5)
    acc.start_step()
    x = np.zeros(3)
    for _ in range(200):
        hx = H(x)
        if np.linalg.norm(hx - x) < 1e-12:
            break
        x = acc.update(x, hx)
    # 1e-12 residual -> error <= 1e-12 / (1 - 0.6)
    np.testing.assert_allclose(x, x_star, atol=3e-12)


def test_iqn_ils_solves_affine_problem_in_m_plus_one_iterations():
    """IQN-ILS is exact on an affine map after m secant pairs, even for a divergent map."""
    m = 3
    H, x_star = _affine_problem(m, 2, 1.8)  # plain fixed-point iteration diverges
    acc = make_accelerator("iqn_ils", omega=0.1)
    acc.start_step()
    x = np.zeros(m)
    for _ in range(m + 1):
        x = acc.update(x, H(x))
    # after m + 1 updates the secant model is the exact Jacobian: round-off only
    np.testing.assert_allclose(x, x_star, atol=1e-10)


def test_iqn_ils_reuses_previous_steps():
    """With reuse, a new step of the same affine problem converges in one update."""
    m = 2
    H, x_star = _affine_problem(m, 3, 0.9)
    acc = make_accelerator("iqn_ils", omega=0.3, reuse=4)
    acc.start_step()
    x = np.zeros(m)
    for _ in range(m + 1):
        x = acc.update(x, H(x))
    acc.end_step()
    acc.start_step()
    x = np.ones(m) * 5.0
    x = acc.update(x, H(x))
    np.testing.assert_allclose(x, x_star, atol=1e-9)


# ---------------------------------------------------------------------------
# forced-motion signals
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", excitations.names())
def test_signal_unit_peak_and_exact_derivative(name):
    t = np.linspace(0.0, 20.0, 20001)
    x, xd = excitation(name, t, 3, band_hz=(0.2, 1.5), frequency_hz=0.7, seed=4)
    assert x.shape == (t.size, 3)
    np.testing.assert_allclose(np.abs(x).max(axis=0), 1.0, rtol=0, atol=1e-15)
    h = t[1] - t[0]
    fd = (x[2:] - x[:-2]) / (2 * h)
    err = np.abs(fd - xd[1:-1]).max(axis=0)
    if name == "3211":
        # half-sine edges: x' is only Lipschitz (x'' jumps), central-difference error <= L h / 2
        lip = np.abs(np.diff(xd, axis=0)).max(axis=0) / h
        assert np.all(err <= 0.5 * lip * h * 1.01)
    else:
        # smooth: error h^2 |x'''| / 6 <= 1e-6 * (2 pi 1.5)^3 ~ 1e-3 of the unit peak
        assert np.all(err < 1e-3 * np.abs(xd).max(axis=0))
    if name != "harmonic":  # started from rest (harmonic without ramp starts at sin(phase))
        np.testing.assert_allclose(x[0], 0.0, atol=1e-12)


def test_random_signal_modes_are_uncorrelated_and_in_band():
    T = 50.0
    t = np.linspace(0.0, T, 5001)
    x, _ = excitation("random", t, 2, band_hz=(0.2, 1.0), seed=0, ramp_fraction=0.0)
    # disjoint frequency lines j/T over exactly the record: orthogonal to quadrature error
    c = np.sum(x[:-1, 0] * x[:-1, 1]) / np.sqrt(np.sum(x[:-1, 0] ** 2) * np.sum(x[:-1, 1] ** 2))
    assert abs(c) < 1e-3
    f = np.fft.rfftfreq(t.size - 1, t[1] - t[0])
    p = np.abs(np.fft.rfft(x[:-1, 0])) ** 2
    inside = (f >= 0.2 - 1e-9) & (f <= 1.0 + 1e-9)
    assert p[inside].sum() > 0.999 * p.sum()


def test_signal_bad_input_is_refused():
    t = np.linspace(0.0, 5.0, 101)
    with pytest.raises(ConfigError, match="band_hz"):
        excitation("random", t, 2, band_hz=(2.0, 1.0))
    with pytest.raises(ConfigError, match="frequency lines"):
        excitation("random", t, 4, band_hz=(0.1, 0.5))
    with pytest.raises(KeyError, match="unknown forced-motion signal"):
        excitation("sawtooth", t, 1)


# ---------------------------------------------------------------------------
# rigid sections
# ---------------------------------------------------------------------------


def test_rigid_translation_section_is_mass_normalised():
    m = mass_from_mass_ratio(10.0, 1.0, 1.0, 1.0)
    assert m == pytest.approx(10.0 * math.pi / 4.0, rel=1e-15)
    model = rigid_section_model(
        mass=m, dofs=("inline", "transverse"), frequencies_hz=0.2, damping_ratios=0.01
    )
    np.testing.assert_allclose(model.frequencies_hz, [0.2, 0.2], rtol=1e-14)
    np.testing.assert_allclose(model.damping_ratios, [0.01, 0.01], rtol=1e-12)
    assert model.mode_names == ("x", "y")
    # phi = e / sqrt(m) at every node: kinetic energy (1/2) m |phi|^2 = 1/2
    np.testing.assert_allclose(
        model.mode_shapes[0], np.tile([1 / math.sqrt(m), 0, 0], (model.n_nodes, 1))
    )
    np.testing.assert_allclose(
        model.mode_shapes[1], np.tile([0, 1 / math.sqrt(m), 0], (model.n_nodes, 1))
    )


def test_plunge_pitch_with_static_unbalance_matches_analytic_eigenvalues():
    """Typical section: m h'' + S a'' + k_h h = 0, S h'' + I_p a'' + k_a a = 0."""
    m, ic, xa = 2.0, 0.05, 0.1  # mass, inertia about the CG, CG aft of the axis
    kh, ka = 800.0, 30.0
    model = rigid_section_model(
        mass=m,
        dofs=("plunge", "pitch"),
        stiffness=(kh, ka),
        inertia=ic,
        centre_of_mass=(xa, 0.0, 0.0),
    )
    S = m * xa
    ip = ic + m * xa**2
    # plunge = +y, pitch = +rz: a rotation theta moves the CG by +xa theta in y -> coupling +S
    M = np.array([[m, S], [S, ip]])
    K = np.diag([kh, ka])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    np.testing.assert_allclose((2 * np.pi * model.frequencies_hz) ** 2, w2, rtol=1e-12)
    # mass normalisation in the DOF coordinates: Phi^T M Phi = I
    phi = np.array(model.metadata["modal_matrix"])
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(2), atol=1e-12)
    # the stored shapes are rigid fields of those DOF amplitudes
    unit = rigid_mode_field(model.node_coords, ("y", "rz"))
    np.testing.assert_allclose(
        model.mode_shapes, np.tensordot(phi.T, unit, axes=(1, 0)), atol=1e-14
    )


def test_rigid_section_bad_input():
    with pytest.raises(ConfigError, match="unknown DOF"):
        rigid_section_model(mass=1.0, dofs=("wobble",), frequencies_hz=1.0)
    with pytest.raises(ConfigError, match="inertia"):
        rigid_section_model(mass=1.0, dofs=("pitch",), frequencies_hz=1.0)
    with pytest.raises(ConfigError, match="exactly one"):
        rigid_section_model(mass=1.0, dofs=("y",))
    with pytest.raises(ConfigError, match="mass"):
        rigid_section_model(mass=-1.0, dofs=("y",), frequencies_hz=1.0)


# ---------------------------------------------------------------------------
# the loop with an analytic fluid
# ---------------------------------------------------------------------------


class SpringDamperFluid:
    """A 'fluid' whose force on the interface is F = -kappa q_f - beta v_f.

    It only sees the interface position at the end of each of its steps (as the
    CFD does through the mesh) and differentiates it with BDF2 (BDF1 first).
    The coupled continuous system is q'' + beta q' + (omega^2 + kappa) q = 0.
    """

    def __init__(self, kappa, beta, q0=0.0, v0=0.0, dt=0.01):
        self.n_modes = 1
        self.kappa, self.beta = kappa, beta
        self.qs = [np.array([q0])]
        self.v = np.array([v0])
        self.dt = dt
        self.advances = 0

    def loads(self):
        return Loads(-self.kappa * self.qs[-1] - self.beta * self.v, np.zeros(3), np.zeros(3))

    def advance(self, dt, q_next):
        q_next = np.array(q_next, dtype=float)
        if len(self.qs) >= 2:
            self.v = (3 * q_next - 4 * self.qs[-1] + self.qs[-2]) / (2 * dt)
        else:
            self.v = (q_next - self.qs[-1]) / dt
        self.qs = (self.qs + [q_next])[-2:]
        self.advances += 1
        return {"cfd": 0.0}

    def snapshot(self):
        return ([q.copy() for q in self.qs], self.v.copy())

    def restore(self, snap):
        self.qs = [q.copy() for q in snap[0]]
        self.v = snap[1].copy()

    def max_displacement(self, q):
        return float(np.abs(q).max())

    def monitor(self, q):
        return np.array([float(q[0]), 0.0, 0.0])


def _one_dof(f_hz=1.0, zeta=0.0):
    return rigid_section_model(mass=1.0, dofs=("y",), frequencies_hz=f_hz, damping_ratios=zeta)


@pytest.mark.parametrize("scheme", integrators.names())
def test_zero_load_reproduces_exact_free_vibration(scheme):
    """A spring-mounted body with no fluid load: the loop gives the closed-form damped response."""
    model = _one_dof(1.0, 0.05)
    w, z = 2 * np.pi, 0.05
    wd = w * math.sqrt(1 - z * z)
    fluid = SpringDamperFluid(0.0, 0.0)
    errs = []
    for dt in (0.02, 0.01):
        fluid = SpringDamperFluid(0.0, 0.0)
        drv = CouplingDriver(fluid, model, CouplingSettings(integrator=scheme), dt=dt)
        drv.release([0.0], [1.0])
        n = int(round(3.0 / dt))
        for _ in range(n):
            drv.step()
        t = drv.histories()["t"]
        q = drv.histories()["q"][:, 0]
        exact = np.exp(-z * w * t) * np.sin(wd * t) / wd
        errs.append(np.abs(q - exact).max())
    if scheme == "exact":
        assert errs[1] < 1e-13  # exact discrete solution: round-off over 300 steps
    else:
        order = integrators.get(scheme).order
        observed = math.log2(errs[0] / errs[1])
        assert abs(observed - order) < 0.25, (scheme, observed)  # asymptotic at w dt <= 0.13


SCHEMES = [
    ("weak", "none", "aitken"),
    ("weak", "force_linear", "aitken"),
    ("weak", "displacement_second_order", "aitken"),
    ("strong", "none", "constant"),
    ("strong", "force_linear", "aitken"),
    ("strong", "none", "iqn_ils"),
]


def _energy_run(scheme, predictor, accelerator, dt, periods=2.0, tol=1e-10):
    model = _one_dof(1.0, 0.0)
    fluid = SpringDamperFluid(kappa=20.0, beta=0.3, q0=0.1)  # the fluid sits at q0 at release
    # omega = 0.9: the force fixed point of this fluid contracts strongly at small dt
    s = CouplingSettings(
        scheme=scheme,
        predictor=predictor,
        accelerator=accelerator,
        integrator="exact",
        tolerance=tol,
        max_subiterations=50,
        omega=0.9,
    )
    drv = CouplingDriver(fluid, model, s, dt=dt)
    drv.release([0.1], [0.0])
    for _ in range(int(round(periods / dt))):
        drv.step()
    h = drv.histories()
    interface = h["work_input"][-1, 0] - h["work_fluid"][-1, 0]
    total = h["work_structure"][-1, 0] - h["work_fluid"][-1, 0]
    return drv, h, interface, total


E0 = 0.5 * (2 * np.pi) ** 2 * 0.1**2  # initial structural energy


@pytest.mark.parametrize("scheme,predictor,accelerator", SCHEMES)
def test_energy_balance_per_scheme(scheme, predictor, accelerator):
    """Energy created at the interface per scheme (work given to the structure - work of the fluid).

    Zero-order hold: first order in dt; with a predictor: at least second
    order; strong coupling: zero to the sub-iteration tolerance. The total
    error (structural energy change minus fluid work) adds the exact
    integrator's quadrature error, second order, for every scheme.
    """
    inter, total = [], []
    for dt in (0.008, 0.004):
        drv, h, e_int, e_tot = _energy_run(scheme, predictor, accelerator, dt)
        inter.append(abs(e_int) / E0)
        total.append(abs(e_tot) / E0)
        assert np.all(np.isfinite(h["q"]))
    if scheme == "strong":
        # force residual 1e-10 (relative) per step, 500 steps: <= ~1e-8 of the energy
        assert inter[1] < 1e-7, inter
        assert drv.n_unconverged == 0
        assert math.log2(total[0] / total[1]) > 1.7  # second order overall
        return
    observed = math.log2(inter[0] / inter[1])
    if predictor == "none":
        assert abs(observed - 1.0) < 0.3, (predictor, observed, inter)  # first order
        assert math.log2(total[0] / total[1]) == pytest.approx(1.0, abs=0.3)
    else:
        # at least second order (the displacement predictor's position mismatch is O(h^3)
        # per step and partly telescopes, so its observed order lies between 2 and 3)
        assert observed > 1.7, (predictor, observed, inter)
        zoh = abs(_energy_run(scheme, "none", accelerator, 0.004)[2]) / E0
        assert inter[1] < 0.05 * zoh


def test_strong_coupling_converges_to_the_coupled_ode():
    """Strong coupling: the response converges (2nd order, BDF2 fluid) to the exact solution,
    where the zero-order-hold weak scheme is only first order."""
    kappa, beta = 20.0, 0.3
    w2 = (2 * np.pi) ** 2 + kappa
    a = beta / 2
    wd = math.sqrt(w2 - a * a)

    def exact(t):  # q(0) = 0.1, q'(0) = 0
        return 0.1 * np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))

    def err(scheme, predictor, accelerator, dt):
        _, h, _, _ = _energy_run(scheme, predictor, accelerator, dt, periods=2.0)
        return np.abs(h["q"][:, 0] - exact(h["t"])).max()

    strong = [err("strong", "force_linear", "iqn_ils", dt) for dt in (0.008, 0.004)]
    weak = [err("weak", "none", "aitken", dt) for dt in (0.008, 0.004)]
    assert abs(math.log2(strong[0] / strong[1]) - 2.0) < 0.3
    assert abs(math.log2(weak[0] / weak[1]) - 1.0) < 0.3
    assert strong[1] < 0.1 * weak[1]


def test_iqn_ils_needs_fewer_subiterations_than_constant_relaxation():
    drv_c = _energy_run("strong", "none", "constant", 0.004, periods=1.0, tol=1e-8)[0]
    drv_q = _energy_run("strong", "none", "iqn_ils", 0.004, periods=1.0, tol=1e-8)[0]
    sc = drv_c.histories()["subiterations"][1:].mean()
    sq = drv_q.histories()["subiterations"][1:].mean()
    assert sq < sc
    assert sq <= 3.0  # one DOF: a secant step is exact for the linear fluid


def test_amplitude_limit_stops_a_growing_response():
    """Negative fluid damping: the response grows and the loop stops at the limit."""
    model = _one_dof(1.0, 0.0)
    fluid = SpringDamperFluid(kappa=0.0, beta=-2.0)
    drv = CouplingDriver(
        fluid, model, CouplingSettings(integrator="exact"), dt=0.01, max_displacement=1.0
    )
    drv.release([0.0], [0.5])
    with pytest.raises(AmplitudeLimitReached, match="max_displacement = 1"):
        for _ in range(5000):
            drv.step()
    h = drv.histories()
    assert np.abs(h["q"]).max() <= 1.0  # the offending step was not accepted
    assert np.abs(h["q"]).max() > 0.9
    # released at 0.5 (omega = 2 pi): undamped it would swing 0.08 < 1, so it grew
    assert drv.release_envelope() == pytest.approx(0.5 / (2 * np.pi))


def test_a_limit_reached_within_the_release_envelope_is_not_divergence():
    """A neutrally stable response released above the limit: the limit is reached, but by
    the release alone (envelope 0.5 / omega = 0.08 > 0.05): flagged, not 'diverging'."""
    model = _one_dof(1.0, 0.0)
    drv = CouplingDriver(SpringDamperFluid(kappa=0.0, beta=0.0), model,
                         CouplingSettings(integrator="exact"), dt=0.01, max_displacement=0.05)
    drv.release([0.0], [0.5])
    with pytest.raises(AmplitudeLimitReached) as info:
        for _ in range(200):
            drv.step()
    exc = info.value
    assert exc.within_release_envelope and exc.release_envelope == pytest.approx(0.5 / (2 * np.pi))
    assert "diverging" not in str(exc) and "release" in str(exc)
    # the same release under a limit above its envelope runs through
    drv = CouplingDriver(SpringDamperFluid(kappa=0.0, beta=0.0), model,
                         CouplingSettings(integrator="exact"), dt=0.01, max_displacement=0.1)
    drv.release([0.0], [0.5])
    for _ in range(200):
        drv.step()


def test_driver_state_roundtrip_continues_identically():
    model = _one_dof(1.0, 0.0)
    s = CouplingSettings(scheme="strong", accelerator="iqn_ils", integrator="rk4", tolerance=1e-9)
    fluid = SpringDamperFluid(20.0, 0.3, q0=0.1)
    ref = CouplingDriver(fluid, model, s, dt=0.01)
    ref.release([0.1], [0.0])
    for _ in range(40):
        ref.step()
    fluid2 = SpringDamperFluid(20.0, 0.3, q0=0.1)
    a = CouplingDriver(fluid2, model, s, dt=0.01)
    a.release([0.1], [0.0])
    for _ in range(20):
        a.step()
    state, fstate = a.state_dict(), fluid2.snapshot()
    fluid3 = SpringDamperFluid(20.0, 0.3)
    fluid3.restore(fstate)
    b = CouplingDriver(fluid3, model, s, dt=0.01)
    b.load_state(state)
    for _ in range(20):
        b.step()
    hb = b.histories()
    for k, v in ref.histories().items():
        if not k.startswith("cost_"):  # wall-clock timings differ, everything else is bitwise equal
            np.testing.assert_array_equal(hb[k], v, err_msg=k)


def test_coupling_settings_refuse_bad_values():
    with pytest.raises(ConfigError, match="scheme"):
        CouplingSettings(scheme="monolithic")
    with pytest.raises(ConfigError, match="predictor"):
        CouplingSettings(predictor="cubic")
    with pytest.raises(ConfigError, match="force predictor"):
        CouplingSettings(scheme="strong", predictor="displacement_second_order")
    with pytest.raises(ConfigError, match="tolerance"):
        CouplingSettings(tolerance=-1.0)
