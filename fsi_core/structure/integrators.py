"""Time integration of the modal equations (Eq. 8 of the paper).

Each retained mode obeys, per unit generalized mass ``mu_i``,

    q_i'' + 2 zeta_i omega_i q_i' + omega_i^2 q_i = F_i(t) / mu_i        (Eq. 8)

(``I q'' + C_p q' + Omega q = F`` for mass-normalised shapes, ``mu_i = 1``).
The modes are uncoupled on the structural side, so every integrator here is
vectorised over the modes (and over any leading batch axes: ``q`` may have
shape ``(..., m)`` and the stiffness/damping arrays broadcast against it, e.g.
to march a whole grid of flight conditions at once).

Over one step the generalized force is taken to vary *linearly* in time, from
``f0`` at ``t`` to ``f1`` at ``t + dt``; ``f1 = f0`` is a zero-order hold, the
paper's weak (staggered) coupling where the aerodynamic force of step ``n`` is
computed with the structure at ``q_n`` and held over the step.

Schemes (Registry :data:`integrators`)
--------------------------------------
``"rk4"``
    Classical fourth-order Runge-Kutta on the first-order form, as in the paper.
    Conditionally stable: for an undamped mode ``omega dt <= 2 sqrt(2)``.
``"exact"``
    The exact discrete-time solution of Eq. 8 for a piecewise-linear force
    (first-order-hold discretisation): ``y_{n+1} = e^{A dt} y_n + G0 f0 + G1 f1``
    with the gains from one matrix exponential of an augmented system (Van Loan
    1978). Exact for free vibration and for piecewise-linear forces whatever
    ``dt``; unconditionally stable (spectral radius ``exp(-zeta omega dt) <= 1``).
``"newmark"``
    Newmark's average-acceleration (trapezoidal) rule, ``beta = 1/4``,
    ``gamma = 1/2`` (Newmark 1959): second order, unconditionally stable,
    energy-conserving for an undamped mode (with period elongation).

Every scheme is a linear one-step map, so all of them expose
:meth:`ModalIntegrator.coefficients` (transition matrix and force gains for a
given ``dt``) besides :meth:`ModalIntegrator.step`.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from scipy.linalg import expm

from ..config import ConfigError, check_array
from ..registry import Registry
from .kernels import march_linear
from .modal import ModalModel

__all__ = [
    "integrators",
    "ModalIntegrator",
    "RK4",
    "ExactFOH",
    "free_transition",
    "NewmarkAverageAcceleration",
    "StabilityWarning",
    "make_integrator",
    "simulate",
    "SimulationResult",
]

#: Registry of modal time integrators (names: ``"rk4"``, ``"exact"``, ``"newmark"``).
integrators = Registry("modal integrator")


class StabilityWarning(RuntimeWarning):
    """A conditionally stable scheme is used beyond its stability limit."""


def _as_float_array(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: non-finite value in {arr!r}")
    return arr


class ModalIntegrator:
    """Base class: a one-step integrator of Eq. 8 for uncoupled modes.

    Parameters
    ----------
    stiffness : array_like, shape (m,) or broadcastable to (..., m)
        ``omega_i^2`` [rad^2/s^2] (diagonal of Omega), >= 0.
    damping : array_like, same broadcast shape
        ``2 zeta_i omega_i`` [1/s] (diagonal of C_p), >= 0.
    mass : array_like, optional
        Generalized masses ``mu_i`` (default 1: mass-normalised shapes). The
        force is divided by it: ``q'' + c q' + k q = F / mu``.
    """

    #: registry name
    name: str = ""
    #: order of accuracy for smooth forces (``None``: exact for piecewise-linear force)
    order: int | None = None
    #: True if stable for every dt (for k >= 0, c >= 0)
    unconditionally_stable: bool = False

    def __init__(self, stiffness, damping, mass=None):
        k = _as_float_array("stiffness", stiffness)
        c = _as_float_array("damping", damping)
        mu = np.ones(np.broadcast(k, c).shape) if mass is None else _as_float_array("mass", mass)
        try:
            shape = np.broadcast_shapes(k.shape, c.shape, mu.shape)
        except ValueError:
            raise ConfigError(
                f"stiffness {k.shape}, damping {c.shape} and mass {mu.shape} do not broadcast"
            ) from None
        if len(shape) == 0:
            shape = (1,)
        if np.any(k < 0):
            raise ConfigError(f"stiffness: omega^2 must be >= 0, got {k[k < 0].ravel()[0]!r}")
        if np.any(c < 0):
            raise ConfigError(f"damping: 2 zeta omega must be >= 0, got {c[c < 0].ravel()[0]!r}")
        if np.any(mu <= 0):
            raise ConfigError(f"mass: generalized masses must be > 0, got {mu[mu <= 0].ravel()[0]!r}")
        self.stiffness = np.broadcast_to(k, shape).copy()
        self.damping = np.broadcast_to(c, shape).copy()
        self.mass = np.broadcast_to(mu, shape).copy()
        self.inv_mass = 1.0 / self.mass
        self.shape = shape
        self._cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    @property
    def n_modes(self) -> int:
        return self.shape[-1]

    # -- interface ---------------------------------------------------------
    def step(self, q, qdot, dt: float, f0, f1=None) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``(q, qdot)`` from ``t`` to ``t + dt``.

        Parameters
        ----------
        q, qdot : array_like, shape (..., m)
            Generalized displacement and velocity at ``t``.
        dt : float
            Step size [s], > 0.
        f0, f1 : array_like, shape (..., m)
            Generalized force at ``t`` and at ``t + dt``; it varies linearly in
            between. ``f1=None`` means ``f1 = f0`` (zero-order hold).

        Returns
        -------
        q_new, qdot_new : ndarray, shape (..., m)
        """
        dt = self._check_dt(dt)
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        f0 = np.asarray(f0, dtype=float)
        f1 = f0 if f1 is None else np.asarray(f1, dtype=float)
        return self._step(q, qdot, dt, f0, f1)

    def coefficients(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Linear one-step map of the scheme for step ``dt``.

        Returns ``(Phi, G0, G1)`` with shapes ``(..., m, 2, 2)``, ``(..., m, 2)``,
        ``(..., m, 2)`` such that, with ``y = (q, qdot)`` per mode,
        ``y_{n+1} = Phi y_n + G0 f0 + G1 f1`` (forces in physical units, i.e.
        the division by the generalized mass is inside the gains). Cached per dt.
        """
        dt = self._check_dt(dt)
        key = float(dt)
        coef = self._cache.get(key)
        if coef is None:
            coef = self._coefficients(key)
            if len(self._cache) > 64:  # nonuniform steps: keep the cache bounded
                self._cache.clear()
            self._cache[key] = coef
        return coef

    def spectral_radius(self, dt: float) -> np.ndarray:
        """Spectral radius of the transition matrix per mode (<= 1: stable)."""
        phi, _, _ = self.coefficients(dt)
        return np.max(np.abs(np.linalg.eigvals(phi)), axis=-1)

    # -- helpers -----------------------------------------------------------
    @staticmethod
    def _check_dt(dt) -> float:
        dt = float(dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError(f"dt = {dt!r}: the time step must be finite and > 0")
        return dt

    def _apply_coefficients(self, q, qdot, dt, f0, f1):
        # y_{n+1} = Phi y_n + G0 f0 + G1 f1, per mode (2x2 + gains)
        phi, g0, g1 = self.coefficients(dt)
        q_new = phi[..., 0, 0] * q + phi[..., 0, 1] * qdot + g0[..., 0] * f0 + g1[..., 0] * f1
        v_new = phi[..., 1, 0] * q + phi[..., 1, 1] * qdot + g0[..., 1] * f0 + g1[..., 1] * f1
        return q_new, v_new

    def _step(self, q, qdot, dt, f0, f1):
        return self._apply_coefficients(q, qdot, dt, f0, f1)

    def check_step(self, dt: float) -> None:
        """Hook called before marching with step dt (stability warnings)."""

    def _coefficients(self, dt):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_modes={self.n_modes}, shape={self.shape})"


@integrators.register("rk4")
class RK4(ModalIntegrator):
    """Classical fourth-order Runge-Kutta for Eq. 8, as used in the paper.

    First-order form ``y = (q, v)``, ``y' = (v, F(t)/mu - c v - k q)`` with
    ``F(t + s dt) = f0 + s (f1 - f0)``; stages (Butcher 2008, Sec. 235)::

        k1 = g(t, y),  k2 = g(t + dt/2, y + dt/2 k1),
        k3 = g(t + dt/2, y + dt/2 k2),  k4 = g(t + dt, y + dt k3)
        y_{n+1} = y_n + dt/6 (k1 + 2 k2 + 2 k3 + k4)

    Stable for an undamped mode when ``omega dt <= 2 sqrt(2)``; a
    :class:`StabilityWarning` is issued once per integrator when a step exceeds
    the stability limit of any mode (the run is not stopped: a blow-up is then
    classified by the analysis as divergent).
    """

    name = "rk4"
    order = 4
    unconditionally_stable = False

    def __init__(self, stiffness, damping, mass=None):
        super().__init__(stiffness, damping, mass)
        self._warned = False
        self._checked_dt: set[float] = set()

    def max_stable_dt(self) -> float:
        """Largest dt for which every mode's RK4 transition has spectral radius <= 1.

        Found by bisection on the exact amplification polynomial (it is
        ``2 sqrt(2) / omega`` for an undamped mode).
        """
        omega = np.sqrt(self.stiffness)
        wmax = float(np.max(omega)) if omega.size else 0.0
        cmax = float(np.max(self.damping)) if self.damping.size else 0.0
        rate = max(wmax, cmax)
        if rate == 0.0:
            return math.inf
        lo, hi = 0.0, 3.0 / rate
        while np.all(self._rho(hi) <= 1.0 + 1e-12):
            lo, hi = hi, 2.0 * hi
            if hi > 1e6 / rate:
                return math.inf
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if np.all(self._rho(mid) <= 1.0 + 1e-12):
                lo = mid
            else:
                hi = mid
        return lo

    def _rho(self, dt):
        # amplification matrix R(dt A) = I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24
        a = self._system_matrix() * dt
        eye = np.broadcast_to(np.eye(2), a.shape)
        a2 = a @ a
        r = eye + a + a2 / 2 + a2 @ a / 6 + a2 @ a2 / 24
        return np.max(np.abs(np.linalg.eigvals(r)), axis=-1)

    def _system_matrix(self):
        a = np.zeros(self.shape + (2, 2))
        a[..., 0, 1] = 1.0
        a[..., 1, 0] = -self.stiffness
        a[..., 1, 1] = -self.damping
        return a

    def check_step(self, dt: float) -> None:
        self._check_stability(float(dt))

    def _check_stability(self, dt):
        if self._warned or dt in self._checked_dt:
            return
        self._checked_dt.add(dt)
        if len(self._checked_dt) > 64:
            self._checked_dt.clear()
        rho = self._rho(dt)
        if np.any(rho > 1.0 + 1e-12):
            self._warned = True
            warnings.warn(
                f"rk4: dt = {dt:g} s exceeds the stability limit (spectral radius "
                f"{float(np.max(rho)):.4g} > 1; max stable dt = {self.max_stable_dt():.4g} s); "
                "the response will grow spuriously. Use a smaller dt or the 'exact' scheme.",
                StabilityWarning, stacklevel=3,
            )

    def _step(self, q, qdot, dt, f0, f1):
        self._check_stability(dt)
        return self._stages(q, qdot, dt, f0, f1)

    def _stages(self, q, qdot, dt, f0, f1):
        k, c, w = self.stiffness, self.damping, self.inv_mass
        fm = 0.5 * (f0 + f1)  # linear force at the midpoint

        # g(t, q, v) = (v, F/mu - c v - k q)
        def acc(qq, vv, ff):
            return ff * w - c * vv - k * qq

        k1q, k1v = qdot, acc(q, qdot, f0)
        q2, v2 = q + 0.5 * dt * k1q, qdot + 0.5 * dt * k1v
        k2q, k2v = v2, acc(q2, v2, fm)
        q3, v3 = q + 0.5 * dt * k2q, qdot + 0.5 * dt * k2v
        k3q, k3v = v3, acc(q3, v3, fm)
        q4, v4 = q + dt * k3q, qdot + dt * k3v
        k4q, k4v = v4, acc(q4, v4, f1)
        q_new = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        v_new = qdot + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        return q_new, v_new

    def _coefficients(self, dt):
        # RK4 is linear in (y, f0, f1): obtain its map by stepping unit vectors.
        shp = self.shape
        zero, one = np.zeros(shp), np.ones(shp)
        cols = [self._stages(one, zero, dt, zero, zero), self._stages(zero, one, dt, zero, zero)]
        g0 = np.stack(self._stages(zero, zero, dt, one, zero), axis=-1)
        g1 = np.stack(self._stages(zero, zero, dt, zero, one), axis=-1)
        phi = np.stack([np.stack(cols[0], axis=-1), np.stack(cols[1], axis=-1)], axis=-1)
        return phi, g0, g1


def free_transition(k, c, h) -> np.ndarray:
    """Closed-form e^{A h} for q'' + c q' + k q = 0, ``A = [[0, 1], [-k, -c]]``.

    With ``a = c/2`` and ``wd^2 = k - a^2`` (Chopra, Dynamics of Structures,
    Eq. 2.2.4), writing ``C = cos(wd h)`` and ``S = sin(wd h) / (wd h)``::

        e^{A h} = e^{-a h} [[C + a h S,  h S],
                            [-k h S,     C - a h S]]

    For ``wd^2 < 0`` (overdamped, or a rigid mode with damping) ``cos`` and
    ``sin(x)/x`` become ``cosh`` and ``sinh(x)/x`` of ``nu h``, ``nu^2 = -wd^2``;
    the products with ``e^{-a h}`` are formed from ``exp(-(a -+ nu) h)`` so that
    nothing overflows. Valid for every k >= 0, c >= 0 (incl. k = c = 0).
    Returns shape ``broadcast(k, c) + (2, 2)``.
    """
    k, c = np.broadcast_arrays(np.asarray(k, dtype=float), np.asarray(c, dtype=float))
    a = 0.5 * c
    wd2 = k - a * a
    under = wd2 >= 0
    wd = np.sqrt(np.where(under, wd2, 0.0))
    nu = np.sqrt(np.where(under, 0.0, -wd2))
    ea = np.exp(-a * h)
    x = wd * h
    # underdamped: e^{-ah} cos, e^{-ah} sin(x)/x
    ec_u = ea * np.cos(x)
    es_u = ea * np.sinc(x / np.pi)
    # overdamped: e^{-ah} cosh(nu h), e^{-ah} sinh(nu h)/(nu h), stably
    y = nu * h
    em = np.exp(-(a - nu) * h)  # a >= nu, so both exponents are <= 0
    ep = np.exp(-(a + nu) * h)
    ec_o = 0.5 * (em + ep)
    with np.errstate(divide="ignore", invalid="ignore"):
        es_big = (em - ep) / (2.0 * y)
    # sinh(y)/y series for small y: e^{-ah} (1 + y^2/6 + y^4/120)
    es_small = ea * (1.0 + y * y / 6.0 + y**4 / 120.0)
    es_o = np.where(y > 1e-3, es_big, es_small)
    ec = np.where(under, ec_u, ec_o)
    es = np.where(under, es_u, es_o)
    out = np.empty(k.shape + (2, 2))
    out[..., 0, 0] = ec + a * h * es
    out[..., 0, 1] = h * es
    out[..., 1, 0] = -k * h * es
    out[..., 1, 1] = ec - a * h * es
    return out


@integrators.register("exact")
class ExactFOH(ModalIntegrator):
    """Exact discrete-time solution of Eq. 8 for a piecewise-linear force.

    With ``y = (q, v)``, ``y' = A y + b F(t)``, ``A = [[0, 1], [-k, -c]]``,
    ``b = (0, 1/mu)`` and ``F(t + s) = f0 + s (f1 - f0) / dt`` the solution over
    a step is (first-order hold; Franklin, Powell & Workman, *Digital Control of
    Dynamic Systems*, Sec. 6.3.2)::

        y(t + dt) = e^{A dt} y(t) + Gamma_1 f0 + Gamma_2 (f1 - f0) / dt,
        Gamma_1 = int_0^dt e^{A s} b ds,  Gamma_2 = int_0^dt e^{A s} b (dt - s) ds

    All three blocks come from one exponential of the augmented matrix
    ``[[A, b, 0], [0, 0, 1], [0, 0, 0]] dt`` (Van Loan 1978). The scheme is exact
    for any dt (no stability limit, no period error); for a smooth force only
    its piecewise-linear sampling error remains (second order in dt).
    """

    name = "exact"
    order = None
    unconditionally_stable = True

    def _coefficients(self, dt):
        shp = self.shape
        # Balance the state as (omega q, v): then A = [[0, w], [-w, -c]] is normal
        # for an undamped mode and expm is accurate to round-off even at w dt >> 1
        # (with (q, v) the off-diagonal entries 1 and -w^2 differ by w^2 and the
        # transition matrix loses ~ w dt * eps relative accuracy).
        w = np.sqrt(self.stiffness)
        d = np.where(w > 0, w, 1.0)
        aug = np.zeros(shp + (4, 4))
        aug[..., 0, 1] = d
        aug[..., 1, 0] = -self.stiffness / d
        aug[..., 1, 1] = -self.damping
        aug[..., 1, 2] = self.inv_mass  # b column driven by the force state w(t)
        aug[..., 2, 3] = 1.0  # w' = s (force slope), s' = 0
        e = expm(aug * dt)
        # The transition matrix itself in closed form: exact to round-off for any
        # w dt (expm's repeated squaring loses ~ w dt * eps, which would show as a
        # spurious growth of 1e-11 per step at w dt = 1e4).
        phi = free_transition(self.stiffness, self.damping, dt)
        gam1 = e[..., :2, 2].copy()  # response to w(0) = f0
        gam2 = e[..., :2, 3].copy()  # response to the slope s = (f1 - f0) / dt
        gam1[..., 0] /= d
        gam2[..., 0] /= d
        # y1 = phi y0 + gam1 f0 + gam2 (f1 - f0) / dt
        g1 = gam2 / dt
        g0 = gam1 - g1
        return phi, g0, g1


@integrators.register("newmark")
class NewmarkAverageAcceleration(ModalIntegrator):
    """Newmark's average-acceleration rule (beta = 1/4, gamma = 1/2).

    Newmark (1959); Chopra, *Dynamics of Structures*, Table 5.4.2::

        q_{n+1} = q_n + dt v_n + dt^2 [(1/2 - beta) a_n + beta a_{n+1}]
        v_{n+1} = v_n + dt [(1 - gamma) a_n + gamma a_{n+1}]
        a = F/mu - c v - k q  at t_n and t_{n+1}

    The start acceleration is recomputed from Eq. 8 with ``f0`` each step, so
    the state is ``(q, v)`` alone. Unconditionally stable, second order; for an
    undamped mode it conserves ``v^2 + k q^2`` exactly (with a period error).
    """

    name = "newmark"
    order = 2
    unconditionally_stable = True
    beta = 0.25
    gamma = 0.5

    def _coefficients(self, dt):
        k, c, w = self.stiffness, self.damping, self.inv_mass
        b, g = self.beta, self.gamma
        # Solve the 2x2 implicit update for the unit inputs (q0, v0, f0, f1).
        # Unknowns (q1, v1), with a0 = w f0 - c v0 - k q0 and a1 = w f1 - c v1 - k q1:
        #   q1 + b dt^2 (k q1 + c v1) = q0 + dt v0 + dt^2 (1/2 - b) a0 + b dt^2 w f1
        #   v1 + g dt (k q1 + c v1)   = v0 + dt (1 - g) a0 + g dt w f1
        m11 = 1.0 + b * dt**2 * k
        m12 = b * dt**2 * c
        m21 = g * dt * k
        m22 = 1.0 + g * dt * c
        det = m11 * m22 - m12 * m21

        def solve(r1, r2):
            return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m21 * r1) / det

        def rhs(q0, v0, f0, f1):
            a0 = w * f0 - c * v0 - k * q0
            r1 = q0 + dt * v0 + dt**2 * (0.5 - b) * a0 + b * dt**2 * w * f1
            r2 = v0 + dt * (1.0 - g) * a0 + g * dt * w * f1
            return solve(r1, r2)

        z, o = np.zeros(self.shape), np.ones(self.shape)
        cq = rhs(o, z, z, z)
        cv = rhs(z, o, z, z)
        phi = np.stack([np.stack(cq, axis=-1), np.stack(cv, axis=-1)], axis=-1)
        g0 = np.stack(rhs(z, z, o, z), axis=-1)
        g1 = np.stack(rhs(z, z, z, o), axis=-1)
        return phi, g0, g1


def make_integrator(name: str, model_or_kc: Any, damping=None, mass=None) -> ModalIntegrator:
    """Build a registered integrator for a modal model.

    Parameters
    ----------
    name : str
        Registry name (``integrators.names()``): ``"rk4"``, ``"exact"``, ``"newmark"``.
    model_or_kc : ModalModel or (stiffness, damping) tuple
        A :class:`~fsi_core.structure.modal.ModalModel` (its ``stiffness``
        ``omega^2``, ``damping`` ``2 zeta omega`` and generalized masses are
        used), or a tuple ``(stiffness, damping)`` / ``(stiffness, damping,
        mass)`` of arrays; or the stiffness array with ``damping=`` given.
    """
    cls = integrators.get(name)
    if isinstance(model_or_kc, ModalModel):
        return cls(model_or_kc.stiffness, model_or_kc.damping, model_or_kc.generalized_masses)
    if isinstance(model_or_kc, tuple) and damping is None:
        if len(model_or_kc) == 2:
            return cls(model_or_kc[0], model_or_kc[1], mass)
        if len(model_or_kc) == 3:
            return cls(*model_or_kc)
        raise ConfigError(f"model_or_kc: expected (stiffness, damping[, mass]), got {len(model_or_kc)} items")
    if damping is None:
        raise ConfigError("make_integrator: give a ModalModel or (stiffness, damping)")
    return cls(model_or_kc, damping, mass)


class SimulationResult:
    """Time history from :func:`simulate`.

    Attributes
    ----------
    t : (nt,) ndarray
    q, qdot, force : (nt, ...) ndarray
        Generalized displacement, velocity and the force used at each time
        (for a callable force: the value evaluated at ``(t_n, q_n, qdot_n)``).
    scheme : str
    """

    def __init__(self, t, q, qdot, force, scheme):
        self.t, self.q, self.qdot, self.force, self.scheme = t, q, qdot, force, scheme

    @property
    def diverged(self) -> bool:
        """True if the state became non-finite (the march stops there)."""
        return not bool(np.all(np.isfinite(self.q)))

    def __repr__(self) -> str:
        return f"SimulationResult(scheme={self.scheme!r}, nt={self.t.shape[0]}, q.shape={self.q.shape})"


def simulate(model, t, force, q0, qdot0, scheme: str = "rk4", *,
             hold: str = "zero") -> SimulationResult:
    """Integrate Eq. 8 over the time grid ``t``.

    Parameters
    ----------
    model : ModalModel or (stiffness, damping[, mass]) tuple, or ModalIntegrator
    t : (nt,) array_like
        Strictly increasing times [s] (need not be uniform).
    force : None, array_like (nt, ...) or callable
        Generalized force. An array gives the force at every ``t``; it is taken
        piecewise linear in between (exact for the ``"exact"`` scheme). A
        callable ``force(t_n, q_n, qdot_n) -> (..., m)`` is evaluated once per
        step with the current state (the paper's weak coupling), and the value
        is held over the step (``hold="zero"``) or linearly extrapolated from
        the last two values (``hold="linear"``: ``f1 = 2 F_n - F_{n-1}``).
        ``None`` is free vibration.
    q0, qdot0 : array_like (..., m)
        Initial generalized displacement and velocity.
    scheme : str
        Integrator name (ignored when ``model`` is already an integrator).

    Returns
    -------
    SimulationResult
        If the state becomes non-finite the remaining samples are NaN and
        :attr:`SimulationResult.diverged` is True (no exception).
    """
    integ = model if isinstance(model, ModalIntegrator) else make_integrator(scheme, model)
    t = check_array("t", np.atleast_1d(t), shape=(None,))
    nt = t.shape[0]
    if nt < 1:
        raise ConfigError("t: empty time grid")
    dts = np.diff(t)
    if np.any(dts <= 0):
        bad = int(np.flatnonzero(dts <= 0)[0])
        raise ConfigError(f"t: times must be strictly increasing (t[{bad}] = {t[bad]!r}, t[{bad + 1}] = {t[bad + 1]!r})")
    if hold not in ("zero", "linear"):
        raise ConfigError(f"hold = {hold!r}: must be one of ['zero', 'linear']")
    q = np.broadcast_to(np.asarray(q0, dtype=float), np.broadcast_shapes(np.shape(q0), integ.shape)).copy()
    v = np.broadcast_to(np.asarray(qdot0, dtype=float), q.shape).copy()
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise ConfigError("q0/qdot0: non-finite initial state")
    shape = q.shape
    q_hist = np.full((nt,) + shape, np.nan)
    v_hist = np.full((nt,) + shape, np.nan)
    f_hist = np.full((nt,) + shape, np.nan)
    q_hist[0], v_hist[0] = q, v

    callable_force = callable(force)
    if force is None:
        farr = np.zeros((nt,) + shape)
    elif not callable_force:
        farr = np.asarray(force, dtype=float)
        try:
            farr = np.broadcast_to(farr, (nt,) + shape)
        except ValueError:
            raise ConfigError(f"force: expected shape ({nt}, ...{shape}), got {np.shape(force)}") from None
        if not np.all(np.isfinite(farr)):
            raise ConfigError("force: non-finite values in the force history")

    if not callable_force and nt > 1 and np.allclose(dts, dts[0], rtol=1e-9, atol=0.0):
        # array force on a uniform grid: every scheme is a fixed linear one-step
        # map y_{n+1} = Phi y_n + G0 f_n + G1 f_{n+1} (for RK4 identical to its
        # stages on this linear system), marched in a compiled loop
        integ.check_step(dts[0])
        phi, g0, g1 = integ.coefficients(dts[0])
        nflat = int(np.prod(shape))
        bshape = shape[:-1] + (integ.shape[-1],)
        phi = np.ascontiguousarray(np.broadcast_to(phi, bshape + (2, 2)).reshape(nflat, 2, 2))
        g0 = np.ascontiguousarray(np.broadcast_to(g0, bshape + (2,)).reshape(nflat, 2))
        g1 = np.ascontiguousarray(np.broadcast_to(g1, bshape + (2,)).reshape(nflat, 2))
        f2 = np.ascontiguousarray(farr.reshape(nt, nflat))
        qf = q_hist.reshape(nt, nflat)
        vf = v_hist.reshape(nt, nflat)
        written = march_linear(phi, g0, g1, f2, q.reshape(nflat), v.reshape(nflat), qf, vf)
        if written < nt:  # diverged: the last row is non-finite, the rest stays NaN
            q_hist[written:] = np.nan
            v_hist[written:] = np.nan
        f_hist[:] = farr
        return SimulationResult(t, q_hist, v_hist, f_hist, integ.name)

    f_prev = None
    for n in range(nt):
        if callable_force:
            fn = np.broadcast_to(np.asarray(force(t[n], q, v), dtype=float), shape)
        else:
            fn = farr[n]
        f_hist[n] = fn
        if n == nt - 1:
            break
        if callable_force:
            f1 = fn if (hold == "zero" or f_prev is None) else 2.0 * fn - f_prev
            f_prev = fn
        else:
            f1 = farr[n + 1]
        with np.errstate(over="ignore", invalid="ignore"):  # divergence is reported, not raised
            q, v = integ.step(q, v, dts[n], fn, f1)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            break  # diverged: the rest stays NaN
        q_hist[n + 1], v_hist[n + 1] = q, v
    return SimulationResult(t, q_hist, v_hist, f_hist, integ.name)

