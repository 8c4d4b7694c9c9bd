r"""Flutter analysis from identified aerodynamics: coupled eigenvalues, p-k, q_f with its interval.

The coupled aeroelastic system
------------------------------
The modal structure (mass ``M``, damping ``C``, stiffness ``K``; general
symmetric matrices, ``M = I`` for mass-normalised modes) loaded by the
motion-induced generalized aerodynamic force of an
:class:`~fsi_core.analysis.statespace.AeroStateSpace`
``H(s) = D0 + D1 s + D2 s^2 + C_a (sI - A)^{-1} B`` per unit dynamic pressure
``q`` obeys

.. math::

    M \ddot\eta + C \dot\eta + K \eta = q (D_0 \eta + D_1 \dot\eta + D_2 \ddot\eta + C_a x),
    \qquad \dot x = A x + B \eta .

With ``M_q = M - q D2``, ``C_q = C - q D1``, ``K_q = K - q D0`` it is the
first-order system ``z' = S(q) z`` in ``z = [eta, eta', x]``::

    S(q) = [[ 0,             I,              0            ],
            [ -M_q^-1 K_q,  -M_q^-1 C_q,    q M_q^-1 C_a   ],
            [ B,             0,              A            ]]

(the "p method" of the textbooks on a rational aerodynamic model: Roger 1977;
Karpel 1982; Hodges & Pierce, *Introduction to Structural Dynamics and
Aeroelasticity*, 2nd ed., Sec. 5.5-5.6). Its eigenvalues ``p = sigma + i omega``
against ``q`` at fixed Mach number and angle of attack are the aeroelastic
roots; the ``m`` branches that start (at ``q = 0``) at the structural roots
``+i omega_j`` are the aeroelastic modes.

Per root this module reports

* the frequency ``f = |omega| / 2 pi`` [Hz];
* the damping ratio ``zeta = -sigma / |p|`` (> 0 decays);
* the decay rate per cycle ``delta = 2 pi sigma / |omega|`` (> 0 grows): the
  amplitude ratio over one period is ``exp(delta)``, the paper's Eq. 23 for a
  single mode, ``ln(x_n / x_0) / n``;
* the V-g damping ``g = 2 sigma / |omega|`` (NASTRAN's ``g``; ``g = delta / pi``).

Mode tracking
-------------
Roots are followed in ``q`` by continuation, not by sorting: between two
parameter values the eigenpairs are matched by the modal assurance criterion
of the state eigenvectors, ``MAC = |v_a^H v_b|^2 / (|v_a|^2 |v_b|^2)``, plus
the eigenvalue distance (an assignment problem, solved exactly); where a match
is not clear (MAC below :data:`MAC_ACCEPT` or a root jumping by more than
:data:`JUMP_ACCEPT` of the frequency scale) the step is halved, down to
``2^-MAX_HALVINGS`` of it. Two modes whose frequencies cross therefore keep
their identity (a sort by frequency would swap them).

Flutter point
-------------
``q_f`` is the smallest ``q`` in the range where a branch's growth rate
``sigma`` crosses from ``<= 0`` to ``> 0`` (threshold
``SIGMA_TOL * omega_max``, round-off): the sign change is bracketed on the
grid and refined by Brent's method, each evaluation continued from the
bracket's left end. A range without a crossing is a result ("no flutter in
range", with the range), never an error and never a made-up number.

p-k method
----------
As in NASTRAN SOL 145 (``METHOD = PK``; Rodden & Johnson, *MSC.Nastran
Aeroelastic Analysis User's Guide*, Sec. 2.6; Hassig 1971), the aerodynamics
is evaluated on the imaginary axis only, at the current frequency ``omega``,
and split into its real part (a stiffness) and its imaginary part divided by
``omega`` (a damping)::

    [M p^2 + (C - q Im H(i omega) / omega) p + (K - q Re H(i omega))] u = 0 ,

a real quadratic eigenproblem; for each mode ``omega`` is iterated to
``omega = Im p`` of that mode's root. At ``sigma = 0`` the split is exact,
so the p-k flutter point equals the eigenvalue route's on the same ``H``;
away from it the p-k damping is an approximation (first order in ``sigma``).
The p-k needs ``H`` only at ``s = i omega``: a rational model, any callable
``H(omega)``, or tabulated values (:class:`TabulatedGAF`), so it checks the
rational fit against the measured frequency response itself.

Confidence intervals
--------------------
Given bootstrap replicates of the aerodynamics (``AeroStateSpace`` objects
refitted to resampled data), every quantity is recomputed per replicate with
the same structure (so mode ``j`` is the branch from the same structural
root) and its percentile interval reported (Efron & Tibshirani 1993, Ch. 13).
A replicate without a crossing in the range has ``q_f = +inf``, so the
interval of ``q_f`` can be open above ("q_f > q_max"). The verdict at a given
``q`` is :func:`fsi_core.analysis.verdict.classify_interval` of the interval
of ``delta``: divergent only when the whole interval is above zero.

Velocity sweeps
---------------
For an Euler flow at a fixed Mach number the aerodynamics is a function of
reduced frequency ``s L / V``; moving the velocity at the same Mach number
(another temperature) rescales time: ``H_V(s) = H_{V0}(s V0 / V)``
(:func:`aero_at_velocity`). A sweep in velocity at a fixed density is the
classical typical-section flutter-speed problem (``q = rho V^2 / 2``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import eig, eigh
from scipy.optimize import brentq, linear_sum_assignment

from ..config import ConfigError, check_array
from .statespace import AeroStateSpace
from .verdict import Verdict, classify_interval

__all__ = [
    "coupled_matrices",
    "ModalStructure",
    "FlutterSweep",
    "FlutterPoint",
    "TabulatedGAF",
    "state_matrix",
    "aero_at_velocity",
    "eigen_sweep",
    "pk_sweep",
    "damping_measures",
    "plot_vg",
    "MAC_ACCEPT",
    "JUMP_ACCEPT",
    "MAX_HALVINGS",
    "SIGMA_TOL",
]

log = logging.getLogger(__name__)

#: A continuation step is accepted when every tracked branch matches with MAC >= this.
MAC_ACCEPT = 0.9
#: ... and no tracked root moves by more than this fraction of the frequency scale.
JUMP_ACCEPT = 0.15
#: Largest number of step halvings between two parameter values.
MAX_HALVINGS = 14
#: Weight of the change of structural participation in the matching cost.
PARTICIPATION_WEIGHT = 5.0
#: Growth-rate threshold of a crossing, relative to the largest structural frequency
#: (round-off of an eigenvalue of a neutral undamped system).
SIGMA_TOL = 1e-9


# ---------------------------------------------------------------------------
# Structure
# ---------------------------------------------------------------------------


def _sym_pd(name, a, m=None):
    a = check_array(name, np.atleast_2d(np.asarray(a, dtype=float)), shape=(m, m) if m else None)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ConfigError(f"{name}: expected a square matrix, got shape {a.shape}")
    scale = max(float(np.abs(a).max()), 1e-300)
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-10 * scale):
        raise ConfigError(f"{name}: must be symmetric (max |{name} - {name}^T| = "
                          f"{float(np.abs(a - a.T).max()):.3g})")
    return 0.5 * (a + a.T)


@dataclass(frozen=True, eq=False)
class ModalStructure:
    """Structural matrices of the flutter problem in the aerodynamics' coordinates.

    Parameters
    ----------
    M, K : (m, m) array_like
        Symmetric mass (positive definite) and stiffness (positive
        semi-definite) matrices. ``M = I`` and ``K = diag(omega^2)`` for
        mass-normalised modes; a re-analysed structure projected on the
        baseline modes (:func:`fsi_core.structure.thickness.project_structure`)
        gives full matrices.
    damping_ratios : float or (m,) array_like
        Modal viscous damping ratios ``zeta_i`` of the undamped modes of
        ``(M, K)``: ``C = M Phi diag(2 zeta_i omega_i) Phi^T M`` with
        ``Phi^T M Phi = I`` (classical damping). Default 0 (the paper's
        setting). Ignored when ``C`` is given.
    C : (m, m) array_like, optional
        An explicit damping matrix instead.
    meta : dict
        Provenance (source, thickness factor and method ...).
    """

    M: np.ndarray
    K: np.ndarray
    damping_ratios: np.ndarray | float = 0.0
    C: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        M = _sym_pd("M", self.M)
        m = M.shape[0]
        K = _sym_pd("K", self.K, m)
        try:
            w2, phi = eigh(K, M)
        except np.linalg.LinAlgError:
            raise ConfigError("M: must be positive definite") from None
        if np.any(np.linalg.eigvalsh(M) <= 0):
            raise ConfigError("M: must be positive definite")
        if np.any(w2 < -1e-10 * max(abs(w2).max(), 1e-300)):
            raise ConfigError(f"K: not positive semi-definite (eigenvalue {w2.min():.4g})")
        w = np.sqrt(np.clip(w2, 0.0, None))
        if self.C is None:
            z = check_array("damping_ratios",
                            np.broadcast_to(np.asarray(self.damping_ratios, float), (m,)).copy(),
                            shape=(m,))
            if np.any((z < 0) | (z >= 1)):
                raise ConfigError(f"damping_ratios = {z.tolist()!r}: must lie in [0, 1)")
            Mphi = M @ phi
            C = Mphi @ np.diag(2.0 * z * w) @ Mphi.T
        else:
            C = _sym_pd("C", self.C, m)
            cm = phi.T @ C @ phi
            z = np.where(w > 0, np.diag(cm) / (2.0 * np.where(w > 0, w, 1.0)), 0.0)
        set_ = object.__setattr__
        set_(self, "M", M)
        set_(self, "K", K)
        set_(self, "C", 0.5 * (C + C.T))
        set_(self, "damping_ratios", z)
        set_(self, "meta", dict(self.meta))
        set_(self, "_omega", w)

    @property
    def n_modes(self) -> int:
        return self.M.shape[0]

    @property
    def omega(self) -> np.ndarray:
        """Undamped natural circular frequencies of ``(M, K)`` [rad/s], ascending."""
        return self._omega.copy()

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self._omega / (2.0 * np.pi)

    @property
    def omega_by_mode(self) -> np.ndarray:
        """Natural frequencies in the order of the coordinates they live on.

        For (nearly) modal matrices mode ``j`` is the one dominated by
        coordinate ``j`` (the aeroelastic branches are numbered like the
        model's modes, whatever their frequency order); otherwise ascending.
        """
        _, phi = eigh(self.K, self.M)
        dom = np.argmax(np.abs(phi), axis=0)
        if np.unique(dom).size == dom.size:
            out = np.empty_like(self._omega)
            out[dom] = self._omega
            return out
        return self._omega.copy()

    @classmethod
    def from_modal_model(cls, model, damping_ratios=None, **meta) -> ModalStructure:
        """``M = diag(mu)``, ``K = diag(mu omega^2)`` of a
        :class:`~fsi_core.structure.modal.ModalModel`.

        ``damping_ratios`` overrides the model's (default: the model's own).
        """
        mu = np.asarray(model.generalized_masses, dtype=float)
        z = model.damping_ratios if damping_ratios is None else damping_ratios
        info = {"source": "ModalModel", "tau": float(model.metadata.get("tau", 1.0))}
        info.update(meta)
        return cls(M=np.diag(mu), K=np.diag(mu * model.omega**2), damping_ratios=z, meta=info)

    def with_thickness(self, tau: float) -> ModalStructure:
        """The paper's shortcut (Sec. 6.1): ``M tau``, ``K tau^3``, damping ratios kept.

        Same coordinates (the aerodynamics stays valid; see
        :func:`fsi_core.structure.thickness.thickness_matrices`).
        """
        from ..structure.thickness import thickness_matrices

        M, K = thickness_matrices(self.M, self.K, tau)
        meta = dict(self.meta)
        meta["tau"] = float(meta.get("tau", 1.0)) * float(tau)
        meta["thickness_method"] = "shortcut: M x tau, K x tau^3 (paper Sec. 6.1)"
        return ModalStructure(M=M, K=K, damping_ratios=self.damping_ratios, meta=meta)

    def describe(self) -> str:
        """One line for logs and reports: frequencies and the damping that is used."""
        f = ", ".join(f"{v:.4g}" for v in self.frequencies_hz)
        z = ", ".join(f"{v:.4g}" for v in self.damping_ratios)
        return f"structure: {self.n_modes} modes, f = [{f}] Hz, structural damping zeta = [{z}]"

    def to_dict(self) -> dict:
        return {"M": self.M.tolist(), "K": self.K.tolist(), "C": self.C.tolist(),
                "frequencies_hz": self.frequencies_hz.tolist(),
                "damping_ratios": np.asarray(self.damping_ratios).tolist(), "meta": self.meta}


def _as_structure(structure) -> ModalStructure:
    if isinstance(structure, ModalStructure):
        return structure
    if hasattr(structure, "mode_shapes") and hasattr(structure, "generalized_masses"):
        return ModalStructure.from_modal_model(structure)
    raise ConfigError(
        f"structure: expected a ModalStructure or a ModalModel, got {type(structure).__name__}"
    )


# ---------------------------------------------------------------------------
# Aerodynamics
# ---------------------------------------------------------------------------


def aero_at_velocity(aero: AeroStateSpace, velocity: float,
                     reference_velocity=None) -> AeroStateSpace:
    """The same aerodynamics (same Mach number) at another free-stream velocity.

    For a fixed Mach number the GAF per unit ``q`` is a function of the reduced
    frequency ``s L / V`` only (inviscid flow; the design notes "Dimensional
    analysis"), so ``H_V(s) = H_{V0}(s V0 / V)``: with ``r = V / V0``,
    ``A -> r A``, ``B -> r B``, ``D1 -> D1 / r``, ``D2 -> D2 / r^2``.
    ``reference_velocity`` defaults to ``aero.meta["velocity"]``.
    """
    v0 = aero.meta.get("velocity") if reference_velocity is None else reference_velocity
    if v0 is None:
        raise ConfigError("aero.meta['velocity'] = None: give reference_velocity (the "
                          "velocity the aerodynamics was identified at)")
    v0, v = float(v0), float(velocity)
    for name, x in (("velocity", v), ("reference_velocity", v0)):
        if not (math.isfinite(x) and x > 0):
            raise ConfigError(f"{name} = {x!r}: must be finite and > 0")
    r = v / v0
    meta = dict(aero.meta)
    meta["velocity"] = v
    return AeroStateSpace(A=r * aero.A, B=r * aero.B, C=aero.C, D0=aero.D0, D1=aero.D1 / r,
                          D2=aero.D2 / r**2, meta=meta, allow_unstable=aero.allow_unstable)


class TabulatedGAF:
    """``H(i omega)`` known at frequency lines only (a measured FRF), for the p-k method.

    Real and imaginary parts are interpolated by cubic splines in ``omega``
    (not-a-knot); the value at ``omega = 0`` is taken from the lowest line
    when ``f_hz[0] > 0`` is not given. A frequency outside the tabulated range
    is refused (:class:`~fsi_core.config.ConfigError` naming it) rather than
    extrapolated.

    Parameters
    ----------
    f_hz : (n,) array_like
        Increasing frequencies [Hz].
    H : (n, m, m) array_like of complex
        GAF per unit q per unit modal displacement at those frequencies.
    velocity : float, optional
        Velocity they were measured at (for velocity sweeps).
    """

    def __init__(self, f_hz, H, velocity=None):
        from scipy.interpolate import CubicSpline

        f = check_array("f_hz", f_hz, shape=(None,))
        Hc = np.asarray(H, dtype=complex)
        if Hc.ndim != 3 or Hc.shape[0] != f.size or Hc.shape[1] != Hc.shape[2]:
            raise ConfigError(f"H: expected shape ({f.size}, m, m), got {Hc.shape}")
        if f.size < 4 or np.any(np.diff(f) <= 0) or f[0] < 0:
            raise ConfigError(
                f"f_hz: need >= 4 increasing frequencies >= 0, got {f.tolist()[:6]!r}")
        if not np.all(np.isfinite(Hc)):
            raise ConfigError("H: contains non-finite values")
        self.f_hz = f
        self.H = Hc
        self.velocity = velocity
        w = 2.0 * np.pi * f
        self._re = CubicSpline(w, Hc.real, axis=0)
        self._im = CubicSpline(w, Hc.imag, axis=0)
        self.omega_range = (float(w[0]), float(w[-1]))

    @property
    def n_modes(self) -> int:
        return self.H.shape[1]

    def __call__(self, omega) -> np.ndarray:
        w = float(omega)
        lo, hi = self.omega_range
        if not (lo - 1e-12 * hi <= w <= hi * (1 + 1e-12)):
            raise ConfigError(
                f"omega = {w:.6g} rad/s ({w / (2 * np.pi):.6g} Hz): outside the tabulated "
                f"frequency range [{lo / (2 * np.pi):.6g}, {hi / (2 * np.pi):.6g}] Hz of the "
                "frequency response; measure it over the flutter frequency"
            )
        return self._re(w) + 1j * self._im(w)


def coupled_matrices(M, C, K, aero: AeroStateSpace | None, q: float) -> tuple[np.ndarray, np.ndarray]:
    """``(S, B)`` of the coupled system ``z' = S z + B f``, ``z = (eta, eta', x)`` (module docstring).

    ``(M - q D2) eta'' + (C - q D1) eta' + (K - q D0) eta = q C_a x + f`` and
    ``x' = A x + B_a eta``; ``f`` is an external generalized force (the buffet).
    ``aero = None`` is the structure in vacuo. The one assembly of the coupled
    matrices: the eigen route and the linear simulations of
    :mod:`fsi_core.analysis.calibration` both use it.
    """
    m = M.shape[0]
    nx = aero.n_states if aero is not None else 0
    if aero is not None and aero.n_modes != m:
        raise ConfigError(f"structure has {m} modes, the aerodynamics {aero.n_modes}")
    zero = np.zeros((m, m))
    D0, D1, D2 = (aero.D0, aero.D1, aero.D2) if aero is not None else (zero, zero, zero)
    Mq = M - q * D2
    try:
        Mi = np.linalg.inv(Mq)
        if np.any(np.linalg.eigvalsh(0.5 * (Mq + Mq.T)) <= 0):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        raise ConfigError(
            f"q = {q!r}: the aerodynamic apparent mass makes M - q D2 singular or indefinite"
        ) from None
    n = 2 * m + nx
    S = np.zeros((n, n))
    S[:m, m:2 * m] = np.eye(m)
    S[m:2 * m, :m] = -Mi @ (K - q * D0)
    S[m:2 * m, m:2 * m] = -Mi @ (C - q * D1)
    if nx:
        S[m:2 * m, 2 * m:] = q * Mi @ aero.C
        S[2 * m:, :m] = aero.B
        S[2 * m:, 2 * m:] = aero.A
    B = np.zeros((n, m))
    B[m:2 * m] = Mi
    return S, B


def state_matrix(structure, aero: AeroStateSpace, q: float) -> np.ndarray:
    """The first-order matrix ``S(q)`` of the coupled system (module docstring)."""
    st = _as_structure(structure)
    if st.n_modes != aero.n_modes:
        raise ConfigError(f"structure has {st.n_modes} modes, the aerodynamics {aero.n_modes}")
    return coupled_matrices(st.M, st.C, st.K, aero, q)[0]


def damping_measures(p) -> dict:
    """Frequency [Hz], damping ratio, ``delta`` per cycle and V-g ``g`` of roots ``p``.

    ``delta = 2 pi sigma / |omega|`` (> 0 grows; ``+-inf`` for a real root);
    ``zeta = -sigma / |p|``; ``g = 2 sigma / |omega|``.
    """
    p = np.asarray(p, dtype=complex)
    sig, w = p.real, np.abs(p.imag)
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(w > 0, 2.0 * np.pi * sig / np.where(w > 0, w, 1.0),
                         np.sign(sig) * np.inf)
        zeta = np.where(np.abs(p) > 0, -sig / np.where(np.abs(p) > 0, np.abs(p), 1.0), 0.0)
    return {"frequency_hz": w / (2 * np.pi), "damping_ratio": zeta, "delta": delta,
            "g": delta / np.pi, "growth_rate": sig}


# ---------------------------------------------------------------------------
# Continuation (mode tracking)
# ---------------------------------------------------------------------------


def _eig(S):
    lam, V = eig(S)
    nrm = np.linalg.norm(V, axis=0)
    return lam, V / np.where(nrm > 0, nrm, 1.0)


def _match(lam0, V0, lam1, V1, scale, n_struct=None):
    """Assignment of the roots at the new point to the old branches: (perm, mac, jump).

    Cost: ``(1 - MAC) + |Delta lambda| / scale + |Delta P|`` with ``P`` the
    share of the eigenvector in the structural states ``(eta, eta')``: where
    a structural root passes a lightly damped aerodynamic root with a tiny
    gap (their vectors swap within a step the halving cannot resolve) the
    root keeps its character.
    """
    mac = np.abs(V0.conj().T @ V1) ** 2  # unit vectors
    dist = np.abs(lam0[:, None] - lam1[None, :]) / scale
    cost = (1.0 - mac) + dist
    if n_struct:
        p0 = np.sum(np.abs(V0[:n_struct]) ** 2, axis=0)
        p1 = np.sum(np.abs(V1[:n_struct]) ** 2, axis=0)
        cost = cost + PARTICIPATION_WEIGHT * np.abs(p0[:, None] - p1[None, :])
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(lam0.size, dtype=int)
    perm[rows] = cols
    idx = np.arange(lam0.size)
    return perm, mac[idx, perm], dist[idx, perm]


class _Tracker:
    """Follows all roots of ``S(t)`` along a path ``t`` by continuation."""

    def __init__(self, smat, scale, watch):
        self.smat = smat  # t -> S
        self.scale = float(scale)
        self.watch = np.asarray(watch)  # branch indices that must match cleanly
        self.n_struct = 2 * len(self.watch)  # (eta, eta') rows of the state vector
        self.n_forced = 0

    def step(self, ta, lam_a, V_a, tb, depth=0):
        lam_b, V_b = _eig(self.smat(tb))
        perm, mac, jump = _match(lam_a, V_a, lam_b, V_b, self.scale, self.n_struct)
        w = self.watch
        ok = np.all(mac[w] >= MAC_ACCEPT) and np.all(jump[w] <= JUMP_ACCEPT)
        if ok or depth >= MAX_HALVINGS:
            if not ok:
                self.n_forced += 1
            return lam_b[perm], V_b[:, perm]
        tm = 0.5 * (ta + tb)
        lam_m, V_m = self.step(ta, lam_a, V_a, tm, depth + 1)
        return self.step(tm, lam_m, V_m, tb, depth + 1)


# ---------------------------------------------------------------------------
# Sweep results
# ---------------------------------------------------------------------------


@dataclass
class FlutterPoint:
    """Where a branch's growth rate crosses zero (or that none does in the range).

    ``found`` is False for "no flutter in range": then ``q_flutter`` etc. are
    None and ``bound`` says ``"q_f > q_max"`` with the range, or, when a mode
    already grows at the first value (``unstable_at_start``, ``status``),
    ``"q_f < q_min"``. ``kind`` is
    ``"flutter"`` (an oscillatory root, frequency > 0) or ``"divergence"`` (a
    real root). ``ci``: percentile interval over the bootstrap replicates of
    the sweep parameter at flutter (``q_flutter_ci`` in dynamic pressure), its
    upper end ``inf`` when some replicates do not cross in the range.
    ``mode`` is the 0-based index of the branch (text and plots count from 1).
    ``failed_replicates``: replicates that could not be analysed (e.g. their
    apparent mass makes ``M - q D2`` indefinite), left out of the intervals
    and listed with the reason.
    """

    found: bool
    parameter: str
    range: tuple
    value: float | None = None
    q_flutter: float | None = None
    velocity: float | None = None
    mode: int | None = None
    frequency_hz: float | None = None
    kind: str | None = None
    ci: tuple | None = None
    q_flutter_ci: tuple | None = None
    frequency_ci: tuple | None = None
    n_replicates: int = 0
    level: float | None = None
    other_crossings: list = field(default_factory=list)
    failed_replicates: list = field(default_factory=list)
    unstable_at_start: list = field(default_factory=list)

    @property
    def status(self) -> str:
        """``"flutter"``, ``"unstable_at_start"`` (a mode already grows at the first value:
        the crossing lies below the range) or ``"no_flutter_in_range"``."""
        if self.found:
            return "flutter"
        return "unstable_at_start" if self.unstable_at_start else "no_flutter_in_range"

    @property
    def bound(self) -> str | None:
        if self.found:
            return None
        lo, hi = self.range
        if self.unstable_at_start:
            return (f"{self.parameter}_f < {lo:.6g} (mode {self.unstable_at_start[0] + 1} "
                    f"already grows at the start of [{lo:.6g}, {hi:.6g}])")
        return f"{self.parameter}_f > {hi:.6g} (no crossing in [{lo:.6g}, {hi:.6g}])"

    def describe(self) -> str:
        if not self.found:
            what = ("unstable over the whole range" if self.unstable_at_start
                    else "no flutter in range")
            return f"{what}: {self.bound}"
        s = (f"{self.kind} of mode {self.mode + 1} at {self.parameter} = {self.value:.6g}"
             f" (q = {self.q_flutter:.6g} Pa), f = {self.frequency_hz:.5g} Hz")
        if self.ci is not None:
            s += f"; {100 * self.level:.0f} % interval [{self.ci[0]:.6g}, {self.ci[1]:.6g}]"
        return s

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("found", "parameter", "value", "q_flutter", "velocity",
                                             "mode", "frequency_hz", "kind", "n_replicates",
                                             "level")}
        d["range"] = list(self.range)
        d["bound"] = self.bound
        d["status"] = self.status
        d["unstable_at_start"] = list(self.unstable_at_start)
        for k in ("ci", "q_flutter_ci", "frequency_ci"):
            v = getattr(self, k)
            d[k] = None if v is None else [float(x) for x in v]
        d["other_crossings"] = self.other_crossings
        d["failed_replicates"] = self.failed_replicates
        return d


@dataclass
class FlutterSweep:
    """Roots of the coupled system along a sweep, tracked per mode.

    Attributes
    ----------
    method : str
        ``"eigen"`` or ``"pk"``.
    parameter : str
        ``"q_dyn"`` [Pa] or ``"velocity"`` [m/s].
    values : (n,) ndarray
        The sweep (ascending).
    q_dyn, velocity : (n,) ndarray
        Dynamic pressure and velocity at each point.
    roots : (n, m) complex ndarray
        Root of each aeroelastic mode (branch from structural mode ``j``).
    frequency_hz, damping_ratio, delta, g : (n, m) ndarray
        :func:`damping_measures` of ``roots``.
    other_roots : (n, k) complex ndarray
        The remaining roots (conjugates, aerodynamic lag roots); eigen route only.
    delta_ci : (2, n, m) ndarray or None
        Percentile interval of ``delta`` over the replicates.
    flutter : FlutterPoint
    structure : ModalStructure
    level : float
        Coverage of the intervals.
    """

    method: str
    parameter: str
    values: np.ndarray
    q_dyn: np.ndarray
    velocity: np.ndarray
    roots: np.ndarray
    other_roots: np.ndarray | None
    flutter: FlutterPoint
    structure: ModalStructure
    delta_ci: np.ndarray | None = None
    frequency_ci: np.ndarray | None = None
    replicate_delta: np.ndarray | None = None
    level: float = 0.95
    n_forced_matches: int = 0
    _evaluator: object = None

    def __post_init__(self):
        d = damping_measures(self.roots)
        self.frequency_hz = d["frequency_hz"]
        self.damping_ratio = d["damping_ratio"]
        self.delta = d["delta"]
        self.g = d["g"]

    @property
    def n_modes(self) -> int:
        return self.roots.shape[1]

    def verdicts(self, index: int) -> list[Verdict]:
        """Per-mode verdict on ``delta`` at sweep point ``index`` (needs replicates)."""
        if self.delta_ci is None:
            raise ConfigError("verdicts: the sweep has no replicates, so no interval (a verdict "
                              "needs one; pass replicates=)")
        return [Verdict(self.delta[index, j], self.delta_ci[0, index, j],
                        self.delta_ci[1, index, j], what="delta_per_cycle")
                for j in range(self.n_modes)]

    def damping_at(self, value: float) -> dict:
        """Roots, ``delta`` and ``frequency_hz`` at one value, with replicates also their intervals.

        With replicates the dict also holds ``delta_ci``, ``frequency_ci`` (each ``(2, m)``,
        the sweep's level) and ``verdicts``.

        Computed exactly at ``value`` (continued from the nearest sweep point
        below), not interpolated.
        """
        if self._evaluator is None:
            raise ConfigError("damping_at: this sweep cannot be re-evaluated")
        return self._evaluator(float(value))

    def to_dict(self) -> dict:
        out = {
            "method": self.method, "parameter": self.parameter, "values": self.values,
            "q_dyn": self.q_dyn, "velocity": self.velocity,
            "frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio,
            "delta": self.delta, "g": self.g, "flutter": self.flutter.to_dict(),
            "structure": self.structure.to_dict(), "level": self.level,
            "n_forced_matches": self.n_forced_matches,
        }
        if self.delta_ci is not None:
            out["delta_ci"] = self.delta_ci
            out["class"] = classify_interval(self.delta_ci[0], self.delta_ci[1]).tolist()
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in out.items()}


# ---------------------------------------------------------------------------
# The sweep path: (q, aero) along q or V
# ---------------------------------------------------------------------------


def _check_sweep(name, values):
    try:
        v = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {values!r}: must be numbers") from None
    if v.size == 0:
        raise ConfigError(f"{name} = {list(v)!r}: the sweep is empty")
    bad = ~np.isfinite(v)
    if bad.any():
        raise ConfigError(f"{name}: non-finite value {v[bad][0]!r} in the sweep")
    bad = v <= 0
    if bad.any():
        raise ConfigError(f"{name} = {v[bad][0]!r}: sweep values must be > 0")
    if v.size > 1 and np.any(np.diff(v) <= 0):
        raise ConfigError(f"{name}: the sweep must be strictly increasing, got {v.tolist()[:8]!r}")
    return v


class _Path:
    """Maps the sweep parameter to (q, aero): fixed velocity (q sweep) or fixed density (V)."""

    def __init__(self, aero, q_dyn, velocity, density):
        if not isinstance(aero, AeroStateSpace):
            raise ConfigError(f"aero: expected an AeroStateSpace, got {type(aero).__name__}")
        self.aero = aero
        if (q_dyn is None) == (velocity is None):
            raise ConfigError("give exactly one of q_dyn (a q sweep at the aerodynamics' "
                              "velocity) and velocity (with density)")
        if q_dyn is not None:
            if density is not None:
                raise ConfigError("density: only a velocity sweep takes a density")
            self.parameter = "q_dyn"
            self.values = _check_sweep("q_dyn", q_dyn)
            self.density = None
            v = aero.meta.get("velocity")
            self.v0 = float(v) if v is not None else float("nan")
        else:
            self.parameter = "velocity"
            self.values = _check_sweep("velocity", velocity)
            if density is None or not (math.isfinite(float(density)) and float(density) > 0):
                raise ConfigError(f"density = {density!r}: a velocity sweep needs a density > 0")
            self.density = float(density)
            self.v0 = aero.meta.get("velocity")
            if self.v0 is None:
                raise ConfigError("aero.meta['velocity'] = None: a velocity sweep needs the "
                                  "velocity the aerodynamics was identified at")
            self.v0 = float(self.v0)

    def at(self, value, aero=None):
        aero = self.aero if aero is None else aero
        if self.parameter == "q_dyn":
            return float(value), aero, self.v0
        v = float(value)
        return 0.5 * self.density * v * v, aero_at_velocity(aero, v, self.v0), v

    def q_and_v(self):
        qv = [self.at(x)[::2] for x in self.values]
        return np.array([a for a, _ in qv]), np.array([b for _, b in qv])


# ---------------------------------------------------------------------------
# Eigenvalue route
# ---------------------------------------------------------------------------


class _EigenBranches:
    """All roots along the path for one aerodynamic model; branches 0..m-1 are the modes."""

    def __init__(self, st: ModalStructure, path: _Path, aero: AeroStateSpace):
        self.st, self.path, self.aero = st, path, aero
        m = st.n_modes
        self.m = m
        w = st.omega
        self.scale = max(float(w.max()), 1e-12)  # frequency scale of the tracking tolerances
        self.sig_tol = SIGMA_TOL * self.scale
        # seed: q = 0 at the first point's aerodynamics (structure + uncoupled lag roots)
        v_first = path.values[0]
        q1, a1, _ = path.at(v_first, aero)
        lam0, V0 = _eig(state_matrix(st, a1, 0.0))
        # structural roots: the m roots with Im > 0 nearest i*omega_j of the damped structure
        order = self._structural_order(lam0, V0)
        rest = [k for k in range(lam0.size) if k not in order]
        idx = np.array(order + rest)
        lam0, V0 = lam0[idx], V0[:, idx]
        self.tracker = _Tracker(lambda t: self._S(t), self.scale, np.arange(m))
        # continue in q from 0 to q1 at the first aerodynamics (homotopy parameter s in [0, 1])
        seed = _Tracker(lambda s: state_matrix(st, a1, s * q1), self.scale, np.arange(m))
        lam, V = lam0, V0
        for s in np.linspace(0.0, 1.0, 9)[1:]:
            lam, V = seed.step(s - 0.125, lam, V, s)
        self.n_forced = seed.n_forced
        self.lam = [lam]
        self.V = [V]
        for a, b in zip(path.values[:-1], path.values[1:], strict=True):
            lam, V = self.tracker.step(a, lam, V, b)
            self.lam.append(lam)
            self.V.append(V)
        self.n_forced += self.tracker.n_forced
        self.lam = np.array(self.lam)

    def _structural_order(self, lam0, V0):
        """Indices of the roots at q = 0 that are the structural modes, in mode order."""
        st, m = self.st, self.m
        w = st.omega_by_mode
        taken: list[int] = []
        for j in range(m):
            d = np.abs(lam0 - 1j * w[j])
            d = np.where(lam0.imag >= -1e-12 * self.scale, d, np.inf)
            d[taken] = np.inf
            # a lag root coinciding with a structural root is resolved by the eigenvector:
            # prefer the root whose displacement part is largest
            cand = np.flatnonzero(d <= d.min() + 1e-9 * self.scale)
            if cand.size > 1:
                wgt = np.linalg.norm(V0[: 2 * m, cand], axis=0)
                k = int(cand[np.argmax(wgt)])
            else:
                k = int(np.argmin(d))
            taken.append(k)
        return taken

    def _S(self, t):
        q, a, _ = self.path.at(t, self.aero)
        return state_matrix(self.st, a, q)

    def at(self, t, vectors: bool = False):
        """Roots (all, branch order) at an arbitrary ``t`` inside the path's range."""
        vals = self.path.values
        i = int(np.searchsorted(vals, t, side="right") - 1)
        i = min(max(i, 0), vals.size - 1)
        if t == vals[i]:
            return (self.lam[i], self.V[i]) if vectors else self.lam[i]
        lam, V = self.tracker.step(vals[i], self.lam[i], self.V[i], t)
        return (lam, V) if vectors else lam

    def aligned_to(self, lam_ref, V_ref, lam, V):
        """The ``m`` roots of this (replicate) system that correspond to the reference's modes.

        Matched at the same parameter value by eigenvector correlation and eigenvalue
        distance (:func:`_match`), so a replicate's mode is the root next to the nominal
        one even where its own continuation went another way (a veering with a fitted
        lag root); the intervals of a mode then are those of one root.
        """
        m = self.m

        def unit(X):  # the structural part (eta, eta'): the lag states of two fits differ
            X = X[: 2 * m]
            n = np.linalg.norm(X, axis=0)
            return X / np.where(n > 0, n, 1.0)

        perm, _, _ = _match(lam_ref[:m], unit(V_ref[:, :m]), lam, unit(V), self.scale)
        return lam[perm]

    def crossings(self):
        """Where the system first becomes unstable, then every later branch crossing.

        The first crossing is that of the largest growth rate over *all* roots,
        ``g(t) = max Re eig S(t)``: a continuous function whatever the branch
        assignment (at a coalescence the two merging branches are
        interchangeable), refined by Brent's method without tracking. Its mode
        is the tracked branch that grows at the bracket's right end. Later
        crossings (other modes, re-stabilisation is not a crossing) are found
        per tracked branch.
        """
        vals = self.path.values
        tol = self.sig_tol
        gmax = self.lam.real.max(axis=1) - tol
        out = []
        first = np.flatnonzero((gmax[:-1] <= 0) & (gmax[1:] > 0))
        t_first = None
        if first.size:
            i = int(first[0])
            a, b = vals[i], vals[i + 1]

            def g(t):
                return float(np.linalg.eigvals(self._S(t)).real.max()) - tol

            tf = brentq(g, a, b, xtol=1e-12 * b, rtol=1e-15, maxiter=200)
            j = int(np.argmax(self.lam[i + 1].real))
            if j >= self.m and self.lam[i + 1, j].imag < 0:  # the conjugate of a branch
                conj = np.argmin(np.abs(self.lam[i + 1] - np.conj(self.lam[i + 1, j])))
                j = int(conj)
            lam_f = np.linalg.eigvals(self._S(tf))
            up = lam_f[lam_f.imag >= -1e-12 * self.scale]
            p = up[np.argmax(up.real)]
            out.append({"value": float(tf), "branch": j,
                        "frequency_hz": float(abs(p.imag) / (2 * np.pi)),
                        "kind": "flutter" if abs(p.imag) > 1e-6 * self.scale else "divergence",
                        "structural": j < self.m})
            t_first = (a, b, j)
        sig = self.lam.real - tol
        for j in range(self.lam.shape[1]):
            # conjugate branches duplicate their partner: keep Im >= 0 ones and real roots
            if j >= self.m and np.all(self.lam[:, j].imag < -1e-12 * self.scale):
                continue
            s = sig[:, j]
            for i in np.flatnonzero((s[:-1] <= 0) & (s[1:] > 0)):
                a, b = vals[i], vals[i + 1]
                if t_first is not None and (a, b, j) == t_first:
                    continue
                if j >= self.m and self.lam[i + 1, j].imag < -1e-9 * self.scale:
                    continue  # the conjugate of a root with Im > 0 (counted once)
                lam_a, V_a = self.lam[i], self.V[i]

                def f(t, j=j, a=a, lam_a=lam_a, V_a=V_a):
                    if t == a:
                        return float(lam_a[j].real) - tol
                    lam, _ = self.tracker.step(a, lam_a, V_a, t)
                    return float(lam[j].real) - tol

                try:
                    tf = brentq(f, a, b, xtol=1e-10 * b, rtol=1e-12, maxiter=200)
                except ValueError:  # the branch assignment changed inside the bracket
                    tf = 0.5 * (a + b)
                p = self.at(tf)[j]
                out.append({"value": float(tf), "branch": int(j),
                            "frequency_hz": float(abs(p.imag) / (2 * np.pi)),
                            "kind": "flutter" if abs(p.imag) > 1e-6 * self.scale else
                            "divergence", "structural": j < self.m})
        out[1:] = sorted(out[1:], key=lambda c: c["value"]) if first.size else \
            sorted(out, key=lambda c: c["value"])
        return out


def _flutter_point(crossings, path, replicate_points=None, level=0.95) -> FlutterPoint:
    rng = (float(path.values[0]), float(path.values[-1]))
    struct = [c for c in crossings if c["structural"]]
    others = [c for c in crossings if not c["structural"]]
    if others:
        log.warning("flutter: an aerodynamic (lag) root becomes unstable at %s = %.6g",
                    path.parameter, others[0]["value"])
    fp = FlutterPoint(found=bool(struct), parameter=path.parameter, range=rng,
                      other_crossings=[dict(c) for c in crossings
                                       if not (struct and c is struct[0])])
    if struct:
        c = struct[0]
        q, _, v = path.at(c["value"])
        fp.value, fp.q_flutter, fp.velocity = c["value"], q, v
        fp.mode, fp.frequency_hz, fp.kind = c["branch"], c["frequency_hz"], c["kind"]
    if replicate_points is not None and len(replicate_points):
        vals = np.array([r[0] for r in replicate_points], dtype=float)
        freqs = np.array([r[1] for r in replicate_points], dtype=float)
        a = 0.5 * (1.0 - level)
        fp.ci = _quantiles(vals, a)
        if path.parameter == "velocity":
            fp.q_flutter_ci = tuple(0.5 * path.density * x * x for x in fp.ci)
        else:
            fp.q_flutter_ci = fp.ci
        fin = np.isfinite(freqs)
        fp.frequency_ci = _quantiles(freqs[fin], a) if fin.any() else None
        fp.n_replicates = vals.size
        fp.level = level
    return fp


def _quantiles(x, a):
    """Percentile interval without interpolation across infinite values."""
    x = np.sort(np.asarray(x, dtype=float))
    lo = np.quantile(x, a, method="inverted_cdf")
    hi = np.quantile(x, 1.0 - a, method="inverted_cdf")
    return (float(lo), float(hi))


def _check_level(level):
    if not (isinstance(level, (int, float)) and 0.0 < level < 1.0):
        raise ConfigError(f"level = {level!r}: the interval's coverage must lie in (0, 1)")
    return float(level)


def _check_replicates(aero, replicates):
    reps = list(replicates or [])
    for k, r in enumerate(reps):
        if not isinstance(r, AeroStateSpace):
            raise ConfigError(
                f"replicates[{k}]: expected an AeroStateSpace, got {type(r).__name__}")
        if r.n_modes != aero.n_modes:
            raise ConfigError(
                f"replicates[{k}]: {r.n_modes} modes, the aerodynamics {aero.n_modes}")
    if reps and len(reps) < 10:
        log.warning("flutter: only %d bootstrap replicates; percentile intervals need more "
                    "(>= 100 is usual)", len(reps))
    return reps


def eigen_sweep(structure, aero: AeroStateSpace, q_dyn=None, *, velocity=None, density=None,
                replicates=None, level: float = 0.95) -> FlutterSweep:
    """Aeroelastic roots along a sweep of ``q`` (or of velocity at fixed density), tracked per mode.

    Parameters
    ----------
    structure : ModalStructure or ModalModel
        The structure (its damping is used as given, and logged).
    aero : AeroStateSpace
        Motion-induced GAF per unit ``q`` at the condition (its velocity in
        ``meta["velocity"]`` for velocity sweeps).
    q_dyn : (n,) array_like
        Dynamic pressures [Pa], > 0, increasing: a sweep at the aerodynamics'
        velocity (fixed Mach number and temperature, the density varies).
    velocity, density : array_like, float
        Instead of ``q_dyn``: velocities [m/s] at a fixed density [kg/m^3]
        (same Mach number, see :func:`aero_at_velocity`).
    replicates : sequence of AeroStateSpace, optional
        Bootstrap replicates of ``aero``: percentile intervals of ``delta`` at
        every point and of the flutter point.
    level : float
        Coverage of the intervals (default 0.95).

    Returns
    -------
    FlutterSweep
    """
    st = _as_structure(structure)
    level = _check_level(level)
    path = _Path(aero, q_dyn, velocity, density)
    if st.n_modes != aero.n_modes:
        raise ConfigError(f"structure has {st.n_modes} modes, the aerodynamics {aero.n_modes}")
    log.info("flutter (eigen): %s", st.describe())
    reps = _check_replicates(aero, replicates)
    br = _EigenBranches(st, path, aero)
    m = st.n_modes
    cross = br.crossings()
    rep_br, failed = [], []
    for k, r in enumerate(reps):
        try:
            rep_br.append(_EigenBranches(st, path, r))
        except ConfigError as exc:  # e.g. M - q D2 indefinite for this replicate
            failed.append({"replicate": k, "reason": str(exc)})
    if failed:
        log.warning("flutter: %d of %d replicates cannot be analysed over the sweep and are left "
                    "out of the intervals (first: %s)", len(failed), len(reps),
                    failed[0]["reason"])
    if reps and not rep_br:
        raise ConfigError(f"replicates: none of the {len(reps)} can be analysed over the sweep "
                          f"({failed[0]['reason']})")
    rep_points, rep_delta, rep_freq = [], [], []
    for rb in rep_br:
        c = [x for x in rb.crossings() if x["structural"]]
        rep_points.append((c[0]["value"], c[0]["frequency_hz"]) if c else (math.inf, math.nan))
        lam_al = np.array([rb.aligned_to(br.lam[i], br.V[i], rb.lam[i], rb.V[i])
                           for i in range(path.values.size)])
        d = damping_measures(lam_al)
        rep_delta.append(d["delta"])
        rep_freq.append(d["frequency_hz"])
    fp = _flutter_point(cross, path, rep_points if rep_br else None, level)
    fp.unstable_at_start = [int(j) for j in np.flatnonzero(br.lam[0, :m].real > br.sig_tol)]
    fp.failed_replicates = failed
    qv, vv = path.q_and_v()
    delta_ci = freq_ci = rep_delta_arr = None
    if rep_br:
        a = 0.5 * (1.0 - level)
        rep_delta_arr = np.array(rep_delta)
        delta_ci = np.quantile(rep_delta_arr, [a, 1.0 - a], axis=0, method="inverted_cdf")
        freq_ci = np.quantile(np.array(rep_freq), [a, 1.0 - a], axis=0, method="inverted_cdf")

    def evaluate(t):
        if not (path.values[0] <= t <= path.values[-1]):
            raise ConfigError(f"{path.parameter} = {t!r}: outside the sweep "
                              f"[{path.values[0]:.6g}, {path.values[-1]:.6g}]")
        lam = br.at(t)[:m]
        d = damping_measures(lam)
        out = {"roots": lam, **d}
        if rep_br:
            lam_n, V_n = br.at(t, vectors=True)
            rm = [damping_measures(rb.aligned_to(lam_n, V_n, *rb.at(t, vectors=True)))
                  for rb in rep_br]
            rd = np.array([r["delta"] for r in rm])
            a = 0.5 * (1.0 - level)
            lo, hi = np.quantile(rd, [a, 1.0 - a], axis=0, method="inverted_cdf")
            out["delta_ci"] = np.stack([lo, hi])
            out["frequency_ci"] = np.quantile(np.array([r["frequency_hz"] for r in rm]),
                                              [a, 1.0 - a], axis=0, method="inverted_cdf")
            out["verdicts"] = [Verdict(d["delta"][j], lo[j], hi[j], what="delta_per_cycle")
                               for j in range(m)]
        return out

    n_forced = br.n_forced + sum(r.n_forced for r in rep_br)
    if n_forced:
        log.warning("flutter: %d continuation steps matched roots without a clear eigenvector "
                    "correlation (repeated roots?)", n_forced)
    return FlutterSweep(
        method="eigen", parameter=path.parameter, values=path.values, q_dyn=qv, velocity=vv,
        roots=br.lam[:, :m], other_roots=br.lam[:, m:], flutter=fp, structure=st,
        delta_ci=delta_ci, frequency_ci=freq_ci, replicate_delta=rep_delta_arr, level=level,
        n_forced_matches=n_forced, _evaluator=evaluate,
    )


# ---------------------------------------------------------------------------
# p-k method
# ---------------------------------------------------------------------------


def _aero_function(aero, path_parameter, v0):
    """``h(omega, velocity) -> H(i omega)`` of a state-space, a table or a callable."""
    if isinstance(aero, AeroStateSpace):
        def h(omega, v):
            return aero.transfer(1j * omega * (v0 / v if path_parameter == "velocity" else 1.0))
        return h, aero.n_modes
    if isinstance(aero, TabulatedGAF) or callable(aero):
        n = getattr(aero, "n_modes", None)
        if n is None:
            n = np.asarray(aero(1.0)).shape[0]

        def h(omega, v):
            w = omega * (v0 / v if path_parameter == "velocity" else 1.0)
            return np.asarray(aero(w), dtype=complex)
        return h, n
    raise ConfigError(f"aero: expected an AeroStateSpace, a TabulatedGAF or a callable H(omega), "
                      f"got {type(aero).__name__}")


class _PK:
    """p-k iteration for every mode along the path."""

    def __init__(self, st, h, q_of, v_of, tol=1e-9, max_iter=100):
        self.st, self.h, self.q_of, self.v_of = st, h, q_of, v_of
        self.tol, self.max_iter = tol, max_iter
        self.m = st.n_modes
        self.Mi = np.linalg.inv(st.M)
        self.scale = max(float(st.omega.max()), 1e-12)
        self.n_unconverged = 0

    def roots(self, q, v, omega, u):
        """QEP at frequency omega: all roots (Im >= 0 half) and their displacement vectors."""
        st, m = self.st, self.m
        w = max(omega, 1e-9 * self.scale)
        H = self.h(w, v)
        Keff = st.K - q * H.real
        Ceff = st.C - q * H.imag / w
        comp = np.block([[np.zeros((m, m)), np.eye(m)], [-self.Mi @ Keff, -self.Mi @ Ceff]])
        lam, V = _eig(comp)
        return lam, V[:m]

    def solve_mode(self, q, v, omega0, u0):
        """Converged root of the mode that continues (omega0, u0)."""
        omega, u = float(omega0), u0
        p = None
        for _ in range(self.max_iter):
            lam, U = self.roots(q, v, omega, u)
            keep = lam.imag >= -1e-12 * self.scale
            lam, U = lam[keep], U[:, keep]
            nu = np.linalg.norm(U, axis=0)
            mac = np.abs(u.conj() @ U) ** 2 / (
                np.linalg.norm(u) ** 2 * np.where(nu > 0, nu, 1) ** 2)
            cost = (1.0 - mac) + np.abs(lam.imag - omega) / self.scale
            # ties (a coalesced pair: same frequency, same vector) go to the growing root
            tie = np.flatnonzero(cost <= cost.min() + 1e-6)
            k = int(tie[np.argmax(lam.real[tie])])
            p, u_new = lam[k], U[:, k]
            w_new = abs(p.imag)
            done = abs(w_new - omega) <= self.tol * max(omega, self.scale * 1e-3)
            omega, u = w_new, u_new
            if done or w_new == 0.0:
                return p, u, True
        self.n_unconverged += 1
        return p, u, False

    def sweep(self, values):
        st, m = self.st, self.m
        w0 = st.omega_by_mode
        _, phi = eigh(st.K, st.M)
        phi = phi[:, [int(np.argmin(np.abs(st.omega - wj))) for wj in w0]]
        state = [(max(w0[j], 1e-6 * self.scale), phi[:, j].astype(complex)) for j in range(m)]
        roots = np.empty((len(values), m), dtype=complex)
        states = []
        for i, t in enumerate(values):
            q, v = self.q_of(t), self.v_of(t)
            new = []
            for j in range(m):
                p, u, _ = self.solve_mode(q, v, *state[j])
                roots[i, j] = p
                new.append((abs(p.imag), u))
            state = new
            states.append(list(state))
        return roots, states


def pk_sweep(structure, aero, q_dyn=None, *, velocity=None, density=None,
             reference_velocity=None, tol: float = 1e-9, max_iter: int = 100) -> FlutterSweep:
    """p-k solution (NASTRAN SOL 145 ``PK``) along a sweep of ``q`` or velocity.

    Parameters
    ----------
    structure : ModalStructure or ModalModel
    aero : AeroStateSpace, TabulatedGAF or callable
        ``H(i omega)`` per unit ``q``: a rational model (evaluated on the
        imaginary axis only), tabulated frequency-response values, or any
        ``callable(omega) -> (m, m) complex``.
    q_dyn, velocity, density
        As in :func:`eigen_sweep`.
    reference_velocity : float, optional
        Velocity of a tabulated/callable ``H`` for velocity sweeps (default:
        ``aero.meta["velocity"]`` or ``aero.velocity``).
    tol, max_iter
        Convergence of the frequency iteration (relative change of ``omega``).

    Returns
    -------
    FlutterSweep
        ``method = "pk"``; ``other_roots`` is None; no replicate intervals.
    """
    st = _as_structure(structure)
    if q_dyn is not None and velocity is None:
        parameter, values = "q_dyn", _check_sweep("q_dyn", q_dyn)
        if density is not None:
            raise ConfigError("density: only a velocity sweep takes a density")
    elif velocity is not None and q_dyn is None:
        parameter, values = "velocity", _check_sweep("velocity", velocity)
        if density is None or not (math.isfinite(float(density)) and float(density) > 0):
            raise ConfigError(f"density = {density!r}: a velocity sweep needs a density > 0")
    else:
        raise ConfigError("give exactly one of q_dyn and velocity (with density)")
    v0 = reference_velocity
    if v0 is None:
        v0 = (aero.meta.get("velocity") if isinstance(aero, AeroStateSpace)
              else getattr(aero, "velocity", None))
    if parameter == "velocity" and v0 is None:
        raise ConfigError("reference_velocity = None: a velocity sweep needs the velocity "
                          "the aerodynamics belongs to")
    v0f = float(v0) if v0 is not None else float("nan")
    h, n = _aero_function(aero, parameter, v0f)
    if n != st.n_modes:
        raise ConfigError(f"structure has {st.n_modes} modes, the aerodynamics {n}")
    if parameter == "q_dyn":
        def q_of(t):
            return float(t)

        def v_of(t):
            return v0f
    else:
        rho = float(density)

        def q_of(t):
            return 0.5 * rho * t * t

        def v_of(t):
            return float(t)
    log.info("flutter (p-k): %s", st.describe())
    pk = _PK(st, h, q_of, v_of, tol=tol, max_iter=max_iter)
    roots, states = pk.sweep(values)
    m = st.n_modes
    sig_tol = SIGMA_TOL * pk.scale
    cross = []
    # first crossing: of the largest growth rate over the modes (robust at a coalescence,
    # where the two merging modes are interchangeable), then later crossings per mode
    gmax = roots.real.max(axis=1) - sig_tol
    first = np.flatnonzero((gmax[:-1] <= 0) & (gmax[1:] > 0))
    skip = None
    if first.size:
        i = int(first[0])
        a, b = values[i], values[i + 1]

        def g(t, i=i):
            ps = [pk.solve_mode(q_of(t), v_of(t), *states[i][j])[0] for j in range(m)]
            return max(float(p.real) for p in ps) - sig_tol

        tf = brentq(g, a, b, xtol=1e-12 * b, rtol=1e-15, maxiter=200)
        j = int(np.argmax(roots[i + 1].real))
        p, _, _ = pk.solve_mode(q_of(tf), v_of(tf), *states[i][j])
        cross.append({"value": float(tf), "branch": j,
                      "frequency_hz": float(abs(p.imag) / (2 * np.pi)),
                      "kind": "flutter" if abs(p.imag) > 1e-6 * pk.scale else "divergence",
                      "structural": True})
        skip = (i, j)
    for j in range(m):
        s = roots[:, j].real - sig_tol
        for i in np.flatnonzero((s[:-1] <= 0) & (s[1:] > 0)):
            if skip == (int(i), j):
                continue
            a, b = values[i], values[i + 1]
            w_a, u_a = states[i][j]

            def f(t, w_a=w_a, u_a=u_a):
                p, _, _ = pk.solve_mode(q_of(t), v_of(t), w_a, u_a)
                return float(p.real) - sig_tol

            try:
                tf = brentq(f, a, b, xtol=1e-10 * b, rtol=1e-12, maxiter=200)
            except ValueError:
                tf = 0.5 * (a + b)
            p, _, _ = pk.solve_mode(q_of(tf), v_of(tf), w_a, u_a)
            cross.append({"value": float(tf), "branch": j,
                          "frequency_hz": float(abs(p.imag) / (2 * np.pi)),
                          "kind": "flutter" if abs(p.imag) > 1e-6 * pk.scale else "divergence",
                          "structural": True})
    cross[1 if first.size else 0:] = sorted(cross[1 if first.size else 0:],
                                            key=lambda c: c["value"])
    rng = (float(values[0]), float(values[-1]))
    fp = FlutterPoint(found=bool(cross), parameter=parameter, range=rng,
                      other_crossings=cross[1:],
                      unstable_at_start=[int(j) for j in np.flatnonzero(roots[0].real > sig_tol)])
    if cross:
        c = cross[0]
        fp.value, fp.q_flutter = c["value"], q_of(c["value"])
        fp.velocity = v_of(c["value"])
        fp.mode, fp.frequency_hz, fp.kind = c["branch"], c["frequency_hz"], c["kind"]
    if pk.n_unconverged:
        log.warning("p-k: %d frequency iterations did not converge in %d iterations",
                    pk.n_unconverged, max_iter)
    qv = np.array([q_of(t) for t in values])
    vv = np.array([v_of(t) for t in values])

    def evaluate(t):
        i = int(np.clip(np.searchsorted(values, t, side="right") - 1, 0, values.size - 1))
        ps = np.array([pk.solve_mode(q_of(t), v_of(t), *states[i][j])[0] for j in range(m)])
        return {"roots": ps, **damping_measures(ps)}

    return FlutterSweep(method="pk", parameter=parameter, values=values, q_dyn=qv, velocity=vv,
                        roots=roots, other_roots=None, flutter=fp, structure=st,
                        n_forced_matches=pk.n_unconverged, _evaluator=evaluate)


# ---------------------------------------------------------------------------
# Plot
# ---------------------------------------------------------------------------


def plot_vg(sweeps, path=None, *, mode_names=None, title=None, reference=None, labels=None,
            scale=1.0, xlabel=None):
    """V-g / V-f plot: ``delta`` per cycle (with its interval) and frequency against the sweep.

    Parameters
    ----------
    sweeps : FlutterSweep or sequence of FlutterSweep
        Drawn together (e.g. the eigen route solid, the p-k dashed).
    path : path-like, optional
        Write a PNG there.
    reference : float, optional
        A reference flutter value drawn as a vertical line (in plotted units).
    labels : sequence of str, optional
        One name per sweep (default: its method); styles cycle solid, dashed,
        dotted, dash-dot.
    scale, xlabel : float, str
        The abscissa is ``values / scale`` (e.g. ``b omega_alpha`` for a
        reduced speed) with this label.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    sw = [sweeps] if isinstance(sweeps, FlutterSweep) else list(sweeps)
    if not sw:
        raise ConfigError("plot_vg: no sweep given")
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 7))
    styles = ["-", "--", ":", "-."]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    names = list(labels) if labels is not None else [s.method for s in sw]
    if len(names) != len(sw):
        raise ConfigError(f"labels: {len(names)} given for {len(sw)} sweeps")
    for k, s in enumerate(sw):
        x = s.values / scale
        ls = styles[k % len(styles)]
        for j in range(s.n_modes):
            c = colors[j % len(colors)]
            name = mode_names[j] if mode_names else f"mode {j + 1}"
            d = np.where(np.isfinite(s.delta[:, j]), s.delta[:, j], np.nan)
            ax1.plot(x, d, ls, color=c, label=f"{name} ({names[k]})")
            ax2.plot(x, s.frequency_hz[:, j], ls, color=c)
            if s.delta_ci is not None:
                ax1.fill_between(x, s.delta_ci[0, :, j], s.delta_ci[1, :, j], color=c, alpha=0.2,
                                 lw=0)
        if s.flutter.found:
            ax1.axvline(s.flutter.value / scale, color="k", ls=ls, lw=0.8)
    if reference is not None:
        ax1.axvline(reference, color="r", lw=1.0, label="reference")
    ax1.axhline(0.0, color="k", lw=0.5)
    # an over-damped root (frequency -> 0) sends delta to -inf: keep the axis on the bulk
    dall = np.concatenate([s.delta.ravel() for s in sw])
    dall = dall[np.isfinite(dall)]
    if dall.size:
        lo, hi = np.percentile(dall, [5.0, 100.0])
        span = max(hi - lo, 1e-3)
        ax1.set_ylim(lo - 0.1 * span, hi + 0.1 * span)
    ax1.set_ylabel("decay rate delta per cycle (> 0 grows)")
    ax2.set_ylabel("frequency [Hz]")
    ax2.set_xlabel(xlabel or ("dynamic pressure q [Pa]" if sw[0].parameter == "q_dyn"
                              else "velocity [m/s]"))
    ax1.legend(fontsize=7, ncol=2)
    zeta = np.asarray(sw[0].structure.damping_ratios)
    ax1.set_title(title or f"V-g (structural damping zeta = {np.array2string(zeta, precision=3)})",
                  fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
