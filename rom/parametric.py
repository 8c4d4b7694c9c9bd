r"""Linear aerodynamics parametric in (Mach, alpha): common-pole interpolation of identified state-spaces.

Each training condition ``c = (Mach_c, alpha_c)`` has an identified
frequency response of the motion-induced GAF per unit dynamic pressure,
``H_c(i w)`` at its excitation lines with a noise variance per line
(:func:`fsi_core.analysis.frf.identify_gaf`), measured at the condition's
velocity ``V_c``. This module builds from them one model of
``H(s; Mach, alpha)`` that is stable everywhere by construction and answers
``H(i w)``, the :class:`~fsi_core.analysis.statespace.AeroStateSpace` and the
flutter dynamic pressure ``q_f(Mach, alpha, tau)`` with its interval at a new
condition.

Method: pole-residue interpolation on a common basis
----------------------------------------------------
1. **Reduced time.** For an Euler flow at fixed Mach number the GAF per unit
   ``q`` is a function of the reduced Laplace variable ``p = s L / V``
   (:func:`fsi_core.analysis.flutter.aero_at_velocity`;
   the design notes "Dimensional analysis"); the conditions are brought to it
   by ``f -> f L / V_c``, so that a pole common to all conditions is a
   reduced time scale of the flow, not a physical one (which moves with ``V``).
2. **Common poles.** One vector fit of all conditions at once
   (Gustavsen & Semlyen 1999, with the common-pole multi-response form of
   Deschrijver et al. 2008: every (condition, output, input) entry is a
   response sharing the poles; :func:`fsi_core.analysis.rational.vector_fit`
   with the conditions as extra inputs), weighted by the inverse noise
   variance; unstable poles are flipped into the left half-plane. Its order is
   the smallest number of poles whose joint weighted cost is consistent with
   the noise (``z <= z_max``, as :func:`~fsi_core.analysis.rational.fit_rational`
   chooses one condition's), else the one of least AIC.
3. **Residues per condition.** With the poles fixed, each condition's
   residues ``C_c`` and polynomial terms ``D0_c, D1_c, D2_c`` (reduced form)
   are a linear weighted least-squares problem
   (:func:`~fsi_core.analysis.rational.fit_rational` with ``n_iter = 0`` and
   the common poles): all conditions share one realisation ``(A, B)`` of the
   pole set.
4. **Interpolation.** ``C`` and ``D`` are interpolated over (Mach, alpha) by
   the weights of :func:`rom.hull.interpolation_weights` (linear in the data;
   ``"auto"``: the interpolator with the least leave-one-condition-out error of
   ``H`` in the coherent band, ``loco_``). ``A`` and ``B`` do not change, so
   every interpolated model has the same stable poles: **stable at every
   point by construction** (a pole of ``H`` is an eigenvalue of ``A``, whatever
   the residues; Amsallem & Farhat 2008 interpolate on a common basis for the
   same reason).

Uncertainty at a new point
--------------------------
* **Identification:** every condition's bootstrap replicates (the refits of
  :func:`~fsi_core.analysis.frf.identify_gaf`; or, for frequency-response data
  without replicates, ``n_replicates`` draws ``H + e`` with ``e`` complex
  normal of the measured variance) are projected on the common basis (their
  ``H`` at the condition's lines refitted with the common poles) and
  interpolated **replicate-wise**: replicate ``r`` at the new point is
  ``sum_c w_c (C_cr, D_cr)``. Replicates of different conditions are
  independent, so the spread at the new point is that of the weighted sum of
  independent identifications. Propagated through
  :func:`fsi_core.analysis.flutter.eigen_sweep` they give the percentile
  interval of ``q_f`` (``FlutterPoint.ci``).
* **Interpolation:** the leave-one-condition-out error of ``q_f``
  (:meth:`ParametricAero.flutter_loco`: each training condition inside the
  hull of the others predicted from the others, against its own fit on the
  common basis), as an RMS relative error ``eps``. The stated total interval
  (:meth:`ParametricAero.flutter`, ``total_ci``) adds it in quadrature to the
  replicate interval's half-widths, ``z_level eps q_f`` with ``z_level`` the
  normal quantile of the level. The LOCO error also holds the identification
  noise of the left-out condition, so it is conservative.

Other velocities and densities at the same Mach number
------------------------------------------------------
``H`` per unit ``q`` in physical time belongs to the velocity it is evaluated
at. At a fixed Mach number the flow is the same function of ``p = s L / V``
(Euler; viscous runs break it through the Reynolds number): at another
temperature the velocity is ``V' = Mach sqrt(gamma R T')`` and
``H_{V'}(i w) = H_V(i w V / V')``, i.e. the state-space's time axis scales
(``A, B -> (V'/V) A, B``, ``D1 -> D1 V/V'``, ``D2 -> D2 (V/V')^2``): exactly
what :func:`~fsi_core.analysis.flutter.aero_at_velocity` does, and what this
model does when given ``velocity`` or ``temperature``. Density enters only
through ``q`` (a ``q`` sweep at fixed velocity is a density sweep).

The eigen route of any ROM
--------------------------
:func:`rom_statespace` and :func:`eigen_flutter` give every ROM family's
stability answer through the same solver: a family that can write its
first-order (linear(ised)) kernel as a reduced-time state-space
(``linear_statespace(mach, alpha_deg, member)``: the Volterra and
quasi-steady families exactly, the neural family by a small-amplitude
linearisation fitted by vector fitting) is made dimensional by
:func:`rom.scaling.dimensional_statespace` and coupled to the structure by
:func:`fsi_core.analysis.flutter.eigen_sweep`, its ensemble members as the
replicates.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from fsi_core.analysis.statespace import AeroStateSpace
from fsi_core.config import ConfigError

from .hull import (
    ConditionHull,
    check_trusted,
    interpolation_weights,
    left_out_conditions,
)

__all__ = [
    "ConditionFRF",
    "ParametricAero",
    "ParametricFlutterBoundary",
    "BoundaryTable",
    "common_poles",
    "mode_flutter_points",
    "rom_statespace",
    "rom_replicates",
    "eigen_flutter",
    "fit_frequency_response",
    "frf_error",
    "total_interval",
    "COHERENT",
    "AUTO_INTERPOLATORS",
]

log = logging.getLogger(__name__)

#: Lines whose coherence (of every output) is at least this are the "coherent band" of a
#: condition: the motion-driven force dominates the buffet there (1 - coherence is the
#: fraction of the output power that is noise).
COHERENT = 0.9
#: Interpolators tried by ``interpolation="auto"``.
AUTO_INTERPOLATORS = ("linear", "rbf", "quintic")
_D = ("D0", "D1", "D2")


# ---------------------------------------------------------------------------
# Per-condition data
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ConditionFRF:
    """One condition's measured GAF frequency response (column-sample layout of :mod:`fsi_core.analysis.frf`).

    Attributes
    ----------
    mach, alpha_deg : float
    velocity : float
        Free-stream velocity of the run [m/s].
    f_hz : (n,) ndarray
        Line frequencies [Hz] (physical, at ``velocity``).
    input_index : (n,) ndarray of int
        Input (column of ``H``) each line measures.
    H : (n, m) complex ndarray
        ``H[l, i] = H_{i, input_index[l]}(2 pi i f_l)`` per unit q [GAF / Pa].
    variance : (n, m) ndarray
        ``E|H_hat - H|^2`` per line and output.
    coherence : (n, m) ndarray or None
    variance_dof : float or None
        Real degrees of freedom of the variance estimate (``None``: exact).
    replicates : tuple of AeroStateSpace
        Bootstrap refits of the condition (physical time at ``velocity``).
    temperature : float or None
    meta : dict
    """

    mach: float
    alpha_deg: float
    velocity: float
    f_hz: np.ndarray
    input_index: np.ndarray
    H: np.ndarray
    variance: np.ndarray
    coherence: np.ndarray | None = None
    variance_dof: float | None = None
    replicates: tuple = ()
    temperature: float | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        f = np.asarray(self.f_hz, dtype=float).ravel()
        H = np.asarray(self.H, dtype=complex)
        H = H[:, None] if H.ndim == 1 else H
        idx = np.asarray(self.input_index).ravel().astype(np.int64)
        var = np.asarray(self.variance, dtype=float).reshape(H.shape)
        if f.shape[0] != H.shape[0] or idx.shape[0] != H.shape[0]:
            raise ConfigError(f"ConditionFRF at Mach {self.mach}, alpha {self.alpha_deg}: f_hz "
                              f"({f.shape[0]}), input_index ({idx.shape[0]}) and H ({H.shape[0]}) "
                              "need one row per line")
        for name, v in (("mach", self.mach), ("alpha_deg", self.alpha_deg),
                        ("velocity", self.velocity)):
            if not math.isfinite(float(v)):
                raise ConfigError(f"ConditionFRF.{name} = {v!r}: must be finite")
        if not float(self.velocity) > 0:
            raise ConfigError(f"ConditionFRF.velocity = {self.velocity!r}: must be > 0 [m/s]")
        if np.any(~(var > 0)) or not np.all(np.isfinite(var)):
            raise ConfigError(f"ConditionFRF at Mach {self.mach}, alpha {self.alpha_deg}: every "
                              "variance must be finite and > 0")
        coh = None if self.coherence is None else np.asarray(self.coherence, float).reshape(H.shape)
        set_ = object.__setattr__
        set_(self, "f_hz", f)
        set_(self, "H", H)
        set_(self, "input_index", idx)
        set_(self, "variance", var)
        set_(self, "coherence", coh)
        set_(self, "replicates", tuple(self.replicates))
        set_(self, "mach", float(self.mach))
        set_(self, "alpha_deg", float(self.alpha_deg))
        set_(self, "velocity", float(self.velocity))
        set_(self, "meta", dict(self.meta))

    @property
    def n_modes(self) -> int:
        return int(self.H.shape[1])

    def coherent(self, threshold: float = COHERENT) -> np.ndarray:
        """Bool (n, m): the samples (line, output) with coherence >= ``threshold`` (all without one)."""
        if self.coherence is None:
            return np.ones(self.H.shape, dtype=bool)
        return self.coherence >= threshold

    @classmethod
    def from_identification(cls, ident, *, velocity=None, mach=None, alpha_deg=None,
                            temperature=None) -> ConditionFRF:
        """From a :class:`~fsi_core.analysis.frf.GafIdentification` (its condition supplies
        Mach, alpha, velocity and temperature unless given)."""
        cond = dict(ident.condition)
        v = cond.get("velocity") if velocity is None else velocity
        if v is None:
            v = ident.model.meta.get("velocity")
        if v is None and cond.get("temperature") is not None and cond.get("mach") is not None:
            from .scaling import GAMMA_AIR, R_AIR

            v = float(cond["mach"]) * math.sqrt(GAMMA_AIR * R_AIR * float(cond["temperature"]))
        mach = cond.get("mach") if mach is None else mach
        alpha = cond.get("alpha_deg") if alpha_deg is None else alpha_deg
        if v is None or mach is None or alpha is None:
            raise ConfigError(
                f"identification {cond.get('run_id')!r}: condition lacks velocity/mach/alpha_deg "
                f"({sorted(cond)}); pass them")
        frf = ident.frf
        return cls(mach=float(mach), alpha_deg=float(alpha), velocity=float(v),
                   f_hz=frf.frequencies_hz, input_index=frf.input_index, H=frf.H,
                   variance=frf.variance, coherence=frf.coherence,
                   variance_dof=frf.variance_dof, replicates=tuple(ident.replicates),
                   temperature=cond.get("temperature") if temperature is None else temperature,
                   meta={"run_id": cond.get("run_id"), "q_dyn": cond.get("q_dyn"),
                         "fit": {k: ident.fit_report.get(k) for k in ("n_poles", "z",
                                                                         "consistent_with_noise")}})


def _as_conditions(X, identify_kw) -> list[ConditionFRF]:
    """ConditionFRF objects from identifications, records (identified here) or ConditionFRFs."""
    from fsi_core.analysis.frf import GafIdentification, identify_gaf_from_record

    items = list(X) if isinstance(X, (list, tuple)) else [X]
    out = []
    for it in items:
        if isinstance(it, ConditionFRF):
            out.append(it)
        elif isinstance(it, GafIdentification):
            out.append(ConditionFRF.from_identification(it))
        elif getattr(it, "kind", None) == "forced_motion":
            from .scaling import sequence_from_record

            sq = sequence_from_record(it)
            ident = identify_gaf_from_record(
                it, condition={"velocity": sq.velocity, "run_id": sq.run_id}, **identify_kw)
            out.append(ConditionFRF.from_identification(
                ident, velocity=sq.velocity, mach=sq.mach, alpha_deg=sq.alpha_deg,
                temperature=float(it.config["flight"].get("temperature", float("nan")))))
        elif getattr(it, "kind", None) is not None:
            continue  # free responses and other runs are not identification data
        else:
            raise ConfigError(f"ParametricAero.fit: cannot use a {type(it).__name__} (give "
                              "GafIdentification, ConditionFRF or forced-motion run records)")
    if not out:
        raise ConfigError("ParametricAero.fit: no identification data (forced-motion runs)")
    return out


# ---------------------------------------------------------------------------
# Common poles (joint vector fitting)
# ---------------------------------------------------------------------------


def _f_moments(dof):
    if dof is None or not math.isfinite(dof):
        return 1.0, 1.0
    d = float(dof)
    return d / (d - 2.0), d**3 / ((d - 2.0) ** 2 * (d - 4.0))


def common_poles(conds, length: float, *, n_poles=None, max_poles: int = 8, n_poly: int = 3,
                 z_max: float = 3.0, n_iter: int = 30):
    """The pole set common to every condition (reduced units: per unit ``t V / L``), by joint vector fitting.

    Every condition's lines are put on the reduced frequency ``f L / V_c`` and
    its inputs become separate inputs of one multi-response fit (module
    docstring, step 2). Returns ``(poles (n,) complex, report dict)``; the
    report lists every tried order with its cost, ``z`` and AIC.
    """
    from fsi_core.analysis.rational import vector_fit

    m = conds[0].n_modes
    f, idx, H, var = [], [], [], []
    for c, cd in enumerate(conds):
        f.append(cd.f_hz * length / cd.velocity)
        idx.append(cd.input_index + c * m)
        H.append(cd.H)
        var.append(cd.variance)
    f, idx, H, var = (np.concatenate(a) for a in (f, idx, H, var))
    dofs = [cd.variance_dof for cd in conds if cd.variance_dof is not None]
    mu_f, var_f = _f_moments(min(dofs) if dofs else None)
    n_in = m * len(conds)
    n_samples = H.size
    orders = [int(n_poles)] if n_poles is not None else list(range(0, int(max_poles) + 1))
    tried, best, chosen = [], None, None
    for n in orders:
        n_par = n + m * n_in * (n + n_poly)
        dof = 2 * n_samples - n_par
        if dof <= 0:
            break
        res = vector_fit(f, idx, H, var, n_poles=n, n_inputs=n_in, n_poly=n_poly, n_iter=n_iter)
        cost = float(res["cost"])
        exp = 0.5 * dof * mu_f
        z = (cost - exp) / math.sqrt(0.5 * dof * var_f)
        aic = 2.0 * cost + 2.0 * n_par
        row = {"n_poles": n, "cost": cost, "z": float(z), "aic": float(aic), "dof": int(dof)}
        tried.append(row)
        if best is None or aic < best[0]:
            best = (aic, res, row)
        if z <= z_max:
            chosen = (res, row, True)
            break
    if best is None:
        raise ConfigError(f"common_poles: {n_samples} samples are too few for any fit")
    if chosen is None:
        chosen = (best[1], best[2], n_poles is not None)
    res, row, ok = chosen
    poles = np.asarray(res["poles"], dtype=complex)
    report = {"method": "joint vector fitting, common poles in reduced frequency f L / V "
                        "(Gustavsen & Semlyen 1999; Deschrijver et al. 2008), unstable poles flipped",
              "criterion": f"smallest order with z <= {z_max:g} (else least AIC)",
              "n_poles": int(row["n_poles"]), "z": row["z"], "consistent_with_noise": bool(ok and
                                                                                    row["z"] <= z_max),
              "orders": tried, "poles_reduced": [[float(p.real), float(p.imag)] for p in poles]}
    return poles, report


def _residues(cd: ConditionFRF, length, A, B, n_poly, H_sets):
    """Residues and polynomial terms of ``cd`` on the fixed realisation ``(A, B)``, for several
    sample sets at once (the nominal data and its replicates share the weighted design).

    Column ``j`` of ``H(p) = D0 + D1 p + D2 p^2 + C (pI - A)^-1 B`` is linear in
    ``D0[:, j], D1[:, j], D2[:, j]`` and in ``C[:, S_j]`` (``S_j`` the states that
    input ``j`` drives, its block of the common realisation); each (output, input)
    is a weighted least-squares problem (inverse-variance weights, columns scaled
    for conditioning). Returns ``C (R, m, n_x)`` and ``D (R, 3, m, m)``.
    """
    m = cd.n_modes
    nx = A.shape[0]
    p = 2j * np.pi * cd.f_hz * length / cd.velocity
    R = len(H_sets)
    C = np.zeros((R, m, nx))
    D = np.zeros((R, 3, m, m))
    eye = np.eye(nx)
    Phi = (np.linalg.solve(p[:, None, None] * eye[None] - A[None], np.broadcast_to(B, (p.size,) + B.shape))
           if nx else np.zeros((p.size, 0, m)))  # (n, nx, m)
    Ys = np.stack([np.asarray(h, dtype=complex) for h in H_sets])  # (R, n, m)
    for j in range(m):
        sel = np.flatnonzero(cd.input_index == j)
        states = np.flatnonzero(np.abs(B[:, j]) > 0) if nx else np.zeros(0, dtype=int)
        ps = p[sel]
        X = np.concatenate([np.vander(ps, n_poly, increasing=True),
                            Phi[sel][:, states, j]], axis=1)
        for i in range(m):
            w = 1.0 / np.sqrt(cd.variance[sel, i])
            M = X * w[:, None]
            Mr = np.concatenate([M.real, M.imag], axis=0)
            cs = np.linalg.norm(Mr, axis=0)
            cs[cs == 0] = 1.0
            Y = Ys[:, sel, i] * w[None, :]
            Yr = np.concatenate([Y.real, Y.imag], axis=1).T  # (2n, R)
            sol, *_ = np.linalg.lstsq(Mr / cs, Yr, rcond=None)
            sol = sol / cs[:, None]
            D[:, :n_poly, i, j] = sol[:n_poly].T
            C[:, i, states] = sol[n_poly:].T
    return C, D


def _residue_fit(cd: ConditionFRF, length, poles, n_poly, H=None):
    """Condition ``cd`` (or samples ``H`` at its lines) on the common poles: reduced-form AeroStateSpace."""
    from fsi_core.analysis.rational import fit_rational

    f = cd.f_hz * length / cd.velocity
    fit = fit_rational(f, cd.input_index, cd.H if H is None else H, cd.variance,
                       n_inputs=cd.n_modes, n_poles=int(poles.size), n_poly=n_poly,
                       variance_dof=cd.variance_dof, z_max=math.inf, n_iter=0,
                       initial_poles=poles if poles.size else None)
    return fit.model, fit.report


# ---------------------------------------------------------------------------
# The parametric model
# ---------------------------------------------------------------------------


class ParametricAero(BaseEstimator):
    """Motion-induced GAF per unit q over (Mach, alpha): common poles, interpolated residues.

    Parameters
    ----------
    n_poles : int or None
        Number of common poles (real-counted); None chooses it (module docstring).
    max_poles : int
        Largest order tried.
    n_poly : {1, 2, 3}
        Polynomial terms ``D0`` (1), ``+ D1 s`` (2), ``+ D2 s^2`` (3).
    z_max : float
        Order criterion (standardised excess weighted cost).
    interpolation : str
        ``"auto"`` or a key of :data:`rom.hull.condition_interpolators`.
    n_replicates : int or None
        Replicates per condition (None: as many as every condition has; for
        conditions without replicates, this many analytic draws, default 50).
    level : float
        Coverage of the intervals.
    extrapolation : {"warn", "error", "ignore"}
        Policy outside the training hull.
    seed : int
        Random stream of analytic draws.
    identify : dict or None
        Keywords of :func:`fsi_core.analysis.frf.identify_gaf_from_record` when
        ``fit`` is given run records.

    Attributes
    ----------
    conditions_ : (n_cond, 2) ndarray
    hull_ : ConditionHull
    length_ : float
        Reference length of the reduced time [m].
    poles_ : (n,) complex ndarray
        Common poles, reduced units (multiply by ``V / L`` for 1/s).
    A_, B_ : ndarray
        Common realisation (reduced time) of the pole set, per input block.
    C_ : (R + 1, n_cond, m, n_x) ndarray
        Residue matrices per member (0: nominal) and condition.
    D_ : (R + 1, n_cond, 3, m, m) ndarray
        ``D0``, reduced ``D1`` (``D1 V / L``), reduced ``D2`` (``D2 (V / L)^2``).
    velocity_, temperature_ : (n_cond,) ndarray
    interpolation_ : str
    loco_ : dict
        Per interpolator: leave-one-condition-out relative error of ``H`` on the
        coherent lines of each left-out condition (mean over them), and the list.
    fit_report_ : dict
        The common-pole fit and each condition's residue fit (``z``).
    """

    def __init__(self, n_poles=None, max_poles: int = 8, n_poly: int = 3, z_max: float = 3.0,
                 interpolation: str = "auto", n_replicates=None, level: float = 0.95,
                 extrapolation: str = "warn", seed: int = 0, identify=None):
        self.n_poles = n_poles
        self.max_poles = max_poles
        self.n_poly = n_poly
        self.z_max = z_max
        self.interpolation = interpolation
        self.n_replicates = n_replicates
        self.level = level
        self.extrapolation = extrapolation
        self.seed = seed
        self.identify = identify

    # -- fitting ---------------------------------------------------------------------------
    def fit(self, X, y=None, *, length: float | None = None):
        """Fit from GafIdentification objects, ConditionFRF objects or forced-motion records.

        ``length``: reference length of the reduced time (default: the records'
        ``summary.reference.length``, else 1 m; any constant gives the same model).
        """
        if y is not None:
            raise ConfigError("ParametricAero.fit(X, y): y must be None")
        if self.extrapolation not in ("warn", "error", "ignore"):
            raise ConfigError(f"ParametricAero.extrapolation = {self.extrapolation!r}: must be "
                              "one of ['warn', 'error', 'ignore']")
        if not (isinstance(self.level, float) and 0 < self.level < 1):
            raise ConfigError(f"ParametricAero.level = {self.level!r}: must lie in (0, 1)")
        if length is None:
            recs = [r for r in (X if isinstance(X, (list, tuple)) else [X])
                    if getattr(r, "summary", None)]
            refs = [(r.summary.get("reference") or {}).get("length") for r in recs]
            length = float(refs[0]) if refs and refs[0] else 1.0
        if not (math.isfinite(length) and length > 0):
            raise ConfigError(f"length = {length!r}: must be > 0 [m]")
        conds = _as_conditions(X, dict(self.identify or {}))
        m = {c.n_modes for c in conds}
        if len(m) != 1:
            raise ConfigError(f"ParametricAero.fit: conditions have different mode counts {sorted(m)}")
        pts = np.array([[c.mach, c.alpha_deg] for c in conds])
        uniq, counts = np.unique(pts, axis=0, return_counts=True)
        if np.any(counts > 1):
            raise ConfigError(f"ParametricAero.fit: condition {uniq[counts > 1][0].tolist()} "
                              "given twice (one identification per condition)")
        self.length_ = float(length)
        self.conditions_ = pts
        self.hull_ = ConditionHull(pts)
        self.n_modes_ = m.pop()
        self.velocity_ = np.array([c.velocity for c in conds])
        self.temperature_ = np.array([np.nan if c.temperature is None else float(c.temperature)
                                      for c in conds])
        poles, prep = common_poles(conds, self.length_, n_poles=self.n_poles,
                                   max_poles=int(self.max_poles), n_poly=int(self.n_poly),
                                   z_max=float(self.z_max))
        self.poles_ = poles
        nominal, reports = [], []
        for cd in conds:
            mdl, rep = _residue_fit(cd, self.length_, poles, int(self.n_poly))
            nominal.append(mdl)
            reports.append({"mach": cd.mach, "alpha_deg": cd.alpha_deg, "z": rep["z"],
                            "chi2_per_dof": rep["chi2_per_dof"],
                            "own_fit": cd.meta.get("fit")})
        A0, B0 = nominal[0].A, nominal[0].B
        for mdl, cd in zip(nominal, conds, strict=True):
            if not (np.allclose(mdl.A, A0, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(A0).max(initial=0.0))))
                    and np.allclose(mdl.B, B0, rtol=1e-9, atol=1e-12)):
                raise ConfigError(f"internal: the realisation at Mach {cd.mach}, alpha "
                                  f"{cd.alpha_deg} differs from the common one")
        self.A_, self.B_ = A0, B0
        # nominal and replicates on the common basis: one weighted design per condition
        R = self._n_reps(conds)
        rng = np.random.default_rng(self.seed)
        C = np.zeros((R + 1, len(conds)) + nominal[0].C.shape)
        D = np.zeros((R + 1, len(conds), 3, self.n_modes_, self.n_modes_))
        for c, cd in enumerate(conds):
            sets = [cd.H] + list(self._replicate_samples(cd, R, rng))
            C[:, c], D[:, c] = _residues(cd, self.length_, A0, B0, int(self.n_poly), sets)
        self.C_, self.D_ = C, D
        self.fit_report_ = {"common_poles": prep, "conditions": reports, "n_replicates": int(R),
                            "length": self.length_}
        self._conds = conds  # the data (not saved): for loco and validation on the training set
        self._inner = left_out_conditions(pts)
        self.loco_ = self._loco_h(conds)
        if self.interpolation == "auto":
            ok = {k: v["mean"] for k, v in self.loco_.items() if np.isfinite(v["mean"])}
            self.interpolation_ = min(ok, key=ok.get) if ok else "linear"
        else:
            self.interpolation_ = str(self.interpolation)
        return self

    def _n_reps(self, conds) -> int:
        have = [len(c.replicates) for c in conds]
        if self.n_replicates is not None:
            n = int(self.n_replicates)
            if n < 0:
                raise ConfigError(f"ParametricAero.n_replicates = {n!r}: must be >= 0")
            return n
        if all(h > 0 for h in have):
            return int(min(have))
        return 50

    def _replicate_samples(self, cd: ConditionFRF, R, rng):
        """R replicate sample sets of ``cd`` at its lines: its bootstrap refits, else analytic draws."""
        if len(cd.replicates) >= R and R > 0:
            s = 2j * np.pi * cd.f_hz
            for rep in cd.replicates[:R]:
                Hm = rep.transfer(s)  # (n, m, m)
                yield Hm[np.arange(s.size), :, cd.input_index]
        else:
            # H + e, e complex normal of the measured variance (per output; identify_gaf's
            # "analytic" scheme, here without the cross-output covariance), Student-t inflated
            d = cd.variance_dof
            inflate = d / (d - 2.0) if (d is not None and d > 2) else 1.0
            for _ in range(R):
                e = (rng.standard_normal(cd.H.shape) + 1j * rng.standard_normal(cd.H.shape))
                yield cd.H + e * np.sqrt(0.5 * cd.variance * inflate)

    def _loco_h(self, conds) -> dict:
        """Leave-one-condition-out relative error of H on each left-out condition's coherent lines."""
        inner = self._left_out()
        methods = AUTO_INTERPOLATORS if self.interpolation == "auto" else (self.interpolation,)
        out = {}
        for meth in methods:
            errs = []
            for c in inner:
                keep = np.delete(np.arange(len(conds)), c)
                w = interpolation_weights(ConditionHull(self.conditions_[keep]),
                                          self.conditions_[c, 0], self.conditions_[c, 1], meth)[0]
                cd = conds[c]
                errs.append(_frf_error(self._member_reduced(0, keep, w), cd, self.length_))
            out[meth] = {"mean": float(np.mean(errs)) if errs else float("nan"),
                         "per_condition": [{"mach": float(self.conditions_[c, 0]),
                                            "alpha_deg": float(self.conditions_[c, 1]),
                                            "frf_rel_error": e} for c, e in zip(inner, errs,
                                                                                 strict=True)]}
        return out

    # -- evaluation ------------------------------------------------------------------------
    def _left_out(self) -> list:
        if getattr(self, "_inner", None) is None:
            self._inner = left_out_conditions(self.conditions_)
        return self._inner

    def _member_reduced(self, member, idx, w) -> AeroStateSpace:
        C = np.tensordot(w, self.C_[member, idx], axes=(0, 0))
        D = np.tensordot(w, self.D_[member, idx], axes=(0, 0))
        return AeroStateSpace(A=self.A_, B=self.B_, C=C, D0=D[0], D1=D[1], D2=D[2],
                              meta={"velocity": self.length_, "reduced": True})

    def _weights(self, mach, alpha_deg):
        check_is_fitted(self)
        check_trusted(self.hull_, mach, alpha_deg, self.extrapolation, what="ParametricAero")
        return interpolation_weights(self.hull_, mach, alpha_deg, self.interpolation_)[0]

    def velocity_at(self, mach: float, temperature=None) -> float:
        """Velocity of ``mach`` at ``temperature`` [K] (default: the training runs' common one)."""
        from .scaling import GAMMA_AIR, R_AIR

        check_is_fitted(self)
        if temperature is None:
            t = self.temperature_[np.isfinite(self.temperature_)]
            if t.size == 0 or not np.allclose(t, t[0], rtol=1e-9):
                # velocity proportional to Mach (one temperature) from the training points
                ratio = self.velocity_ / self.conditions_[:, 0]
                if not np.allclose(ratio, ratio[0], rtol=1e-6):
                    raise ConfigError("the training runs have different temperatures: give "
                                      "temperature= or velocity=")
                return float(mach * ratio[0])
            temperature = float(t[0])
        if not (math.isfinite(temperature) and temperature > 0):
            raise ConfigError(f"temperature = {temperature!r}: must be > 0 [K]")
        return float(mach) * math.sqrt(GAMMA_AIR * R_AIR * float(temperature))

    def statespace(self, mach: float, alpha_deg: float, *, velocity=None, temperature=None,
                   member: int = 0) -> AeroStateSpace:
        """The interpolated :class:`AeroStateSpace` at (Mach, alpha), physical time at ``velocity``.

        ``velocity`` defaults to :meth:`velocity_at` (``temperature``); member 0
        is the nominal model, 1.. the interpolated replicates.
        """
        if not (isinstance(member, (int, np.integer)) and 0 <= member < self.C_.shape[0]):
            raise ConfigError(f"member = {member!r}: must lie in [0, {self.C_.shape[0] - 1}]")
        return self.members(mach, alpha_deg, velocity=velocity, temperature=temperature,
                            which=[int(member)])[0]

    def members(self, mach, alpha_deg, *, velocity=None, temperature=None, which=None) -> list:
        """Members ``which`` (default all: 0 nominal, 1.. replicates) at (Mach, alpha), one
        interpolation-weight evaluation for all."""
        w = self._weights(mach, alpha_deg)
        v = self.velocity_at(mach, temperature) if velocity is None else float(velocity)
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"velocity = {velocity!r}: must be > 0 [m/s]")
        which = range(self.C_.shape[0]) if which is None else which
        return [_from_reduced(self._member_reduced(k, slice(None), w), v, self.length_,
                              meta={"mach": float(mach), "alpha_deg": float(alpha_deg),
                                    "velocity": v, "source": "rom.parametric.ParametricAero",
                                    "member": int(k), "interpolation": self.interpolation_})
                for k in which]

    def replicates(self, mach, alpha_deg, *, velocity=None, temperature=None) -> list:
        """The interpolated replicates (members 1..) at (Mach, alpha)."""
        return self.members(mach, alpha_deg, velocity=velocity, temperature=temperature)[1:]

    def frequency_response(self, mach, alpha_deg, f_hz, *, velocity=None, temperature=None,
                           member: int = 0) -> np.ndarray:
        """``H(2 pi i f)`` (n_f, m, m) at (Mach, alpha)."""
        return self.statespace(mach, alpha_deg, velocity=velocity, temperature=temperature,
                               member=member).frequency_response(f_hz)

    # -- the eigen route -------------------------------------------------------------------
    def flutter(self, structure, mach, alpha_deg, q_dyn, *, tau: float = 1.0, velocity=None,
                temperature=None, damping_ratios=None, interpolation_error=None):
        """Eigenvalue sweep over ``q_dyn`` at (Mach, alpha, tau), intervals over the replicates.

        ``structure``: the :class:`~fsi_core.structure.modal.ModalModel` (or a
        :class:`~fsi_core.analysis.flutter.ModalStructure`) at ``tau = 1`` in
        the aerodynamics' modal coordinates; ``tau`` by the paper's shortcut
        (:meth:`ModalStructure.with_thickness`); ``damping_ratios`` overrides the
        structural damping (always printed by the solver).
        ``interpolation_error``: the RMS relative ``q_f`` error of the
        interpolation (default: :meth:`flutter_loco` for this structure, tau and
        range, computed once and cached); it widens ``sweep.total_ci``
        (module docstring). Returns the :class:`~fsi_core.analysis.flutter.FlutterSweep`
        with the extra attributes ``total_ci`` and ``interpolation_error``.
        """
        from fsi_core.analysis.flutter import eigen_sweep

        st = _structure(structure, tau, damping_ratios)
        mem = self.members(mach, alpha_deg, velocity=velocity, temperature=temperature)
        aero, reps = mem[0], mem[1:]
        sw = eigen_sweep(st, aero, q_dyn, replicates=reps or None, level=float(self.level))
        if interpolation_error is None:
            interpolation_error = self.flutter_loco(structure, q_dyn, tau=tau,
                                                    damping_ratios=damping_ratios)["rms"]
        sw.interpolation_error = float(interpolation_error)
        sw.total_ci = total_interval(sw.flutter, interpolation_error, self.level)
        return sw

    def flutter_loco(self, structure, q_dyn, *, tau: float = 1.0, damping_ratios=None) -> dict:
        """Leave-one-condition-out ``q_f`` error of the interpolation (cached per set-up).

        Each training condition inside the hull of the others: ``q_f`` of the
        model interpolated from the others against ``q_f`` of its own fit on the
        common basis (no replicates), at the training velocity. A condition
        where either has no flutter in the range counts with ``q_f`` capped at
        the range's top. Returns ``{"rms", "per_condition"}`` (``rms`` NaN when
        no condition can be left out: the interval is then the replicates' only).
        """
        from fsi_core.analysis.flutter import eigen_sweep

        check_is_fitted(self)
        q = np.asarray(q_dyn, dtype=float)
        key = (id(structure), float(tau), None if damping_ratios is None else
               tuple(np.atleast_1d(damping_ratios).tolist()), q.tobytes())
        cache = self.__dict__.setdefault("_loco_cache", {})
        if key in cache:
            return cache[key]
        st = _structure(structure, tau, damping_ratios)
        inner = self._left_out()
        rows = []
        qmax = float(q.max())
        for c in inner:
            keep = np.delete(np.arange(self.conditions_.shape[0]), c)
            w = interpolation_weights(ConditionHull(self.conditions_[keep]),
                                      self.conditions_[c, 0], self.conditions_[c, 1],
                                      self.interpolation_)[0]
            v = float(self.velocity_[c])
            pred = _from_reduced(self._member_reduced(0, keep, w), v, self.length_,
                                 meta={"velocity": v})
            own = _from_reduced(self._member_reduced(0, [c], np.ones(1)), v, self.length_,
                                meta={"velocity": v})
            qp = _qf(eigen_sweep(st, pred, q), qmax)
            qo = _qf(eigen_sweep(st, own, q), qmax)
            rows.append({"mach": float(self.conditions_[c, 0]),
                         "alpha_deg": float(self.conditions_[c, 1]), "q_f_interpolated": qp,
                         "q_f_own": qo, "rel_error": abs(qp - qo) / qo})
        rms = float(np.sqrt(np.mean([r["rel_error"] ** 2 for r in rows]))) if rows else float("nan")
        out = {"rms": rms, "per_condition": rows,
               "method": "leave-one-condition-out, common poles kept, q_f capped at the range top"}
        cache[key] = out
        return out

    # -- files -----------------------------------------------------------------------------
    def save(self, path):
        """Write ``.npz`` through :mod:`rom.io` (checksummed); :meth:`load` reads it."""
        from . import io as rom_io

        check_is_fitted(self)
        from pathlib import Path

        path = Path(path).with_suffix(".npz")
        meta = {"family": "parametric_aero", "hyper_parameters": self.get_params(deep=False),
                "length": self.length_, "interpolation": self.interpolation_,
                "fit_report": self.fit_report_, "loco": self.loco_, "n_modes": self.n_modes_}
        arrays = {"conditions": self.conditions_, "velocity": self.velocity_,
                  "temperature": self.temperature_, "poles_re": self.poles_.real,
                  "poles_im": self.poles_.imag, "A": self.A_, "B": self.B_, "C": self.C_,
                  "D": self.D_}
        return rom_io.write_npz(path, meta, arrays)

    @classmethod
    def load(cls, path) -> ParametricAero:
        from . import io as rom_io

        meta, arrays = rom_io.read_npz(path)
        if meta.get("family") != "parametric_aero":
            raise ConfigError(f"{str(path)!r} holds family {meta.get('family')!r}, not "
                              "'parametric_aero'")
        obj = cls(**meta["hyper_parameters"])
        obj.length_ = float(meta["length"])
        obj.interpolation_ = str(meta["interpolation"])
        obj.fit_report_ = meta["fit_report"]
        obj.loco_ = meta["loco"]
        obj.n_modes_ = int(meta["n_modes"])
        obj.conditions_ = np.asarray(arrays["conditions"], float).reshape(-1, 2)
        obj.hull_ = ConditionHull(obj.conditions_)
        obj.velocity_ = np.asarray(arrays["velocity"], float)
        obj.temperature_ = np.asarray(arrays["temperature"], float)
        obj.poles_ = np.asarray(arrays["poles_re"]) + 1j * np.asarray(arrays["poles_im"])
        obj.A_, obj.B_ = np.asarray(arrays["A"], float), np.asarray(arrays["B"], float)
        obj.C_, obj.D_ = np.asarray(arrays["C"], float), np.asarray(arrays["D"], float)
        return obj


def _from_reduced(red: AeroStateSpace, velocity: float, length: float, meta: dict) -> AeroStateSpace:
    """Reduced-time model (``p = s L / V``) -> physical time at ``velocity`` (time-axis scaling)."""
    r = float(velocity) / float(length)
    return AeroStateSpace(A=r * red.A, B=r * red.B, C=red.C, D0=red.D0, D1=red.D1 / r,
                          D2=red.D2 / r**2, meta=meta)


def _frf_error(model_reduced: AeroStateSpace, cd: ConditionFRF, length: float,
               threshold: float = COHERENT) -> float:
    """:func:`frf_error` of a reduced-time model (``p = s L / V``)."""
    return frf_error(_from_reduced(model_reduced, cd.velocity, length, meta={}), cd, threshold)


def frf_error(aero: AeroStateSpace, cd: ConditionFRF, threshold: float = COHERENT) -> float:
    """Relative FRF error of a physical-time model against ``cd`` where the coherence is high.

    ``sqrt(sum |H_model - H_meas|^2 / sum |H_meas|^2)`` over the samples (line,
    output) whose coherence is at least ``threshold`` (:data:`COHERENT`): the
    band where the motion-driven force dominates, not the buffet. ``aero``
    must belong to ``cd``'s velocity. NaN when no sample is coherent.
    """
    sel = cd.coherent(threshold)
    if not np.any(sel):
        return float("nan")
    s = 2j * np.pi * cd.f_hz
    Hm = aero.transfer(s)[np.arange(s.size), :, cd.input_index]
    Hd = cd.H
    return float(np.sqrt(np.sum(np.abs(Hm - Hd)[sel] ** 2) / np.sum(np.abs(Hd)[sel] ** 2)))


def _structure(structure, tau, damping_ratios):
    from fsi_core.analysis.flutter import ModalStructure

    if isinstance(structure, ModalStructure):
        st = structure if damping_ratios is None else ModalStructure(
            M=structure.M, K=structure.K, damping_ratios=damping_ratios, meta=structure.meta)
    else:
        base = structure if structure.is_mass_normalised else structure.mass_normalised()
        st = ModalStructure.from_modal_model(base, damping_ratios=damping_ratios)
    return st if float(tau) == 1.0 else st.with_thickness(float(tau))


def _qf(sweep, qmax) -> float:
    fp = sweep.flutter
    return float(fp.q_flutter) if fp.found else float(qmax)


def total_interval(fp, eps, level) -> tuple | None:
    """Replicate interval of ``q_f`` widened by the interpolation error (module docstring).

    ``[q - sqrt((q - lo)^2 + (z eps q)^2), q + sqrt((hi - q)^2 + (z eps q)^2)]`` with
    ``z`` the two-sided normal quantile of ``level``; None without a flutter point;
    the replicate interval itself when ``eps`` is NaN.
    """
    from scipy.stats import norm

    if not fp.found:
        return None
    q = float(fp.q_flutter)
    lo, hi = (q, q) if fp.q_flutter_ci is None else fp.q_flutter_ci
    if not math.isfinite(eps):
        return (float(lo), float(hi))
    zq = float(norm.ppf(0.5 + 0.5 * level))
    e = zq * eps * q
    return (max(0.0, q - math.hypot(q - lo, e)),
            q + math.hypot(hi - q, e) if math.isfinite(hi) else math.inf)


# ---------------------------------------------------------------------------
# Per-mode flutter points and the planner's boundary
# ---------------------------------------------------------------------------


def mode_flutter_points(sweep) -> np.ndarray:
    """First ``q`` at which each structural branch becomes unstable: (m,) (``inf``: none in range).

    A branch already unstable at the sweep's first point gets that point (a
    bound: ``q_f <= q_min``), which the solver reports as no crossing.
    """
    m = sweep.n_modes
    out = np.full(m, np.inf)
    fp = sweep.flutter
    crossings = ([{"branch": fp.mode, "value": fp.value, "structural": True}] if fp.found else [])
    crossings += [c for c in fp.other_crossings if c.get("structural")]
    for c in crossings:
        j = int(c["branch"])
        if j < m and c["value"] < out[j]:
            out[j] = float(sweep.q_dyn[np.searchsorted(sweep.values, c["value"])]
                           if sweep.parameter != "q_dyn" else c["value"])
    unstable0 = sweep.roots[0].real > 0
    out[unstable0] = float(sweep.q_dyn[0])
    return out


@dataclass(frozen=True)
class BoundaryTable:
    """``q_f`` per condition and mode with its interval: the fields of
    :class:`planner.protocols.FlutterBoundary` (which the planner reads)."""

    q_f: np.ndarray
    q_f_lower: np.ndarray
    q_f_upper: np.ndarray
    q_max: np.ndarray
    level: float
    structural_damping: float


class ParametricFlutterBoundary:
    """``q_f(Mach, alpha, tau)`` per mode with its interval: the planner's flutter-boundary predictor.

    Per member (nominal and every replicate) the eigen sweep gives each
    mode's first crossing (:func:`mode_flutter_points`); the interval per mode
    is the percentile interval over the replicates, widened by the
    interpolation error (:func:`total_interval`, ``interpolation_error``
    default :meth:`ParametricAero.flutter_loco`). A mode with no crossing has
    ``q_f = inf`` and ``q_f_lower = q_max``.

    Parameters
    ----------
    aero : ParametricAero
    structure : ModalModel or ModalStructure
        At ``tau = 1``.
    q_dyn : array_like
        The dynamic pressures swept [Pa] (increasing).
    structural_damping : float
        Modal damping ratio of every mode (a stated input; 0 is the paper's setting).
    temperature : float, optional
        Of the velocity at each Mach number (default: the training runs').
    """

    def __init__(self, aero: ParametricAero, structure, q_dyn, *, structural_damping: float = 0.0,
                 temperature=None, interpolation_error=None):
        check_is_fitted(aero)
        self.aero = aero
        self.structure = structure
        self.q_dyn = np.asarray(q_dyn, dtype=float)
        self._zeta = float(structural_damping)
        self.temperature = temperature
        self._eps = interpolation_error

    @property
    def n_modes(self) -> int:
        return int(self.aero.n_modes_)

    @property
    def structural_damping(self) -> float:
        return self._zeta

    def trusted(self, mach, alpha_deg):
        return self.aero.hull_.contains(mach, alpha_deg)

    def point(self, mach, alpha_deg, tau=1.0) -> dict:
        """Per-mode ``q_f``, its replicate and total intervals at one condition."""
        from fsi_core.analysis.flutter import eigen_sweep

        a = self.aero
        st = _structure(self.structure, tau, self._zeta)
        v = a.velocity_at(mach, self.temperature)
        per = [mode_flutter_points(eigen_sweep(st, mem, self.q_dyn))
               for mem in a.members(mach, alpha_deg, velocity=v)]
        per = np.array(per)
        qf = per[0]
        eps = self._eps
        if eps is None:
            eps = a.flutter_loco(self.structure, self.q_dyn, tau=tau,
                                 damping_ratios=self._zeta)["rms"]
        lo, hi = qf.copy(), qf.copy()
        if per.shape[0] > 1:
            al = 0.5 * (1.0 - a.level)
            lo = np.quantile(per[1:], al, axis=0, method="inverted_cdf")
            hi = np.quantile(per[1:], 1.0 - al, axis=0, method="inverted_cdf")
        from scipy.stats import norm

        zq = float(norm.ppf(0.5 + 0.5 * a.level))
        e = zq * (eps if math.isfinite(eps) else 0.0) * np.where(np.isfinite(qf), qf, 0.0)
        with np.errstate(invalid="ignore"):
            tlo = np.where(np.isfinite(qf), qf - np.hypot(np.where(np.isfinite(lo), qf - lo, 0), e),
                           self.q_dyn.max())
            tlo = np.where(np.isfinite(lo), tlo, self.q_dyn.max())
            thi = np.where(np.isfinite(qf) & np.isfinite(hi), qf + np.hypot(hi - qf, e), np.inf)
        return {"q_f": qf, "lower": np.maximum(tlo, 0.0), "upper": thi, "replicate_lower": lo,
                "replicate_upper": hi, "interpolation_error": float(eps), "velocity": v}

    def flutter_boundary(self, mach, alpha_deg, tau) -> BoundaryTable:
        m_, a_, t_ = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (mach, alpha_deg,
                                                                                  tau)))
        S = m_.shape
        n = self.n_modes
        qf, lo, hi = (np.empty(S + (n,)) for _ in range(3))
        for ix in np.ndindex(S):
            p = self.point(float(m_[ix]), float(a_[ix]), float(t_[ix]))
            qf[ix], lo[ix], hi[ix] = p["q_f"], p["lower"], p["upper"]
        return BoundaryTable(q_f=qf, q_f_lower=lo, q_f_upper=hi,
                             q_max=np.full(S, float(self.q_dyn.max())), level=float(self.aero.level),
                             structural_damping=self._zeta)


# ---------------------------------------------------------------------------
# The eigen route of any ROM family
# ---------------------------------------------------------------------------


def fit_frequency_response(k, H, *, rtol: float = 1e-3, max_poles: int = 10, n_poly: int = 3):
    """Stable reduced-time state-space of a computed (noise-free) response ``H(ik)`` (nk, m, m).

    Vector fitting (:func:`fsi_core.analysis.rational.fit_rational`) with
    every sample weighted as if its error were ``rtol`` times its entry's
    largest magnitude, so the order criterion picks the fewest poles that
    reproduce ``H`` to about ``rtol``. Returns ``(AeroStateSpace, report)``
    (reduced time: ``p = s L / V``).
    """
    from fsi_core.analysis.rational import fit_rational, samples_from_matrix

    k = np.asarray(k, dtype=float)
    H = np.asarray(H, dtype=complex)
    scale = np.max(np.abs(H), axis=0)  # (m, m)
    scale = np.where(scale > 0, scale, max(float(scale.max()), 1e-300))
    var = np.broadcast_to((rtol * scale) ** 2, H.shape)
    f, idx, cols, vcols = samples_from_matrix(k / (2.0 * np.pi), H, var)
    fit = fit_rational(f, idx, cols, vcols, n_inputs=H.shape[2], max_poles=max_poles,
                       n_poly=n_poly)
    return fit.model, fit.report


def rom_statespace(rom, mach, alpha_deg, *, velocity: float, mode_scale, member: int = 0):
    """A ROM's linear(ised) aerodynamics at one condition as a dimensional AeroStateSpace.

    ``rom.linear_statespace(mach, alpha_deg, member=member)`` gives the
    reduced-time, non-dimensional first-order kernel (``eta`` to ``C``);
    :func:`rom.scaling.dimensional_statespace` turns it into GAF per unit q
    per unit modal coordinate in physical time at ``velocity``. A
    :class:`ParametricAero` is evaluated directly.
    """
    if isinstance(rom, ParametricAero):
        return rom.statespace(mach, alpha_deg, velocity=velocity, member=member)
    from .scaling import dimensional_statespace

    if not hasattr(rom, "linear_statespace"):
        raise ConfigError(f"{type(rom).__name__}: no linear_statespace (the eigen route needs the "
                          "ROM's first-order kernel as a state-space)")
    nd = rom.linear_statespace(mach, alpha_deg, member=member)
    return dimensional_statespace(nd, velocity=velocity, length=rom.ref_length_,
                                  area=rom.ref_area_, mode_scale=mode_scale,
                                  meta={"mach": float(mach), "alpha_deg": float(alpha_deg),
                                        "source": f"rom {rom.name} member {member}"})


def rom_replicates(rom, mach, alpha_deg, *, velocity, mode_scale):
    """``(nominal, replicates)`` of a ROM at one condition (ensemble members as replicates).

    ``central = "first"`` (member 0 the fit to all data, 1.. bootstrap refits):
    nominal member 0, replicates 1..; ``"mean"`` (the neural ensemble): the
    nominal is the members' mean (the linearisation of the mean prediction: the
    states of every member side by side, outputs averaged) and every member is
    a replicate.
    """
    if isinstance(rom, ParametricAero):
        mem = rom.members(mach, alpha_deg, velocity=velocity)
        return mem[0], mem[1:]
    K = rom.n_members_
    mem = [rom_statespace(rom, mach, alpha_deg, velocity=velocity, mode_scale=mode_scale,
                          member=k) for k in range(K)]
    if getattr(rom, "central", "first") == "first":
        return mem[0], mem[1:]
    return _mean_statespace(mem), mem


def _mean_statespace(models) -> AeroStateSpace:
    from scipy.linalg import block_diag

    K = len(models)
    A = block_diag(*[m.A for m in models]) if any(m.n_states for m in models) else np.zeros((0, 0))
    B = np.concatenate([m.B for m in models], axis=0)
    C = np.concatenate([m.C for m in models], axis=1) / K
    D = [sum(getattr(m, k) for m in models) / K for k in _D]
    return AeroStateSpace(A=A, B=B, C=C, D0=D[0], D1=D[1], D2=D[2], meta=dict(models[0].meta))


def eigen_flutter(rom, model, *, mach, alpha_deg, q_dyn, velocity=None, temperature=None,
                  tau: float = 1.0, damping_ratios=None, level: float = 0.95):
    """The eigen route of any ROM: :func:`fsi_core.analysis.flutter.eigen_sweep` of its linear(ised)
    aerodynamics at (Mach, alpha) coupled to ``model`` (``ModalModel`` at tau = 1), replicates from
    its ensemble (:func:`rom_replicates`). ``velocity`` defaults to ``Mach sqrt(gamma R T)``."""
    from fsi_core.analysis.flutter import eigen_sweep

    from .scaling import GAMMA_AIR, R_AIR
    from .scaling import mode_scale as _mode_scale

    if velocity is None:
        if isinstance(rom, ParametricAero):
            velocity = rom.velocity_at(mach, temperature)
        elif temperature is None:
            raise ConfigError("eigen_flutter: give velocity= or temperature=")
        else:
            velocity = float(mach) * math.sqrt(GAMMA_AIR * R_AIR * float(temperature))
    base = model if model.is_mass_normalised else model.mass_normalised()
    nominal, reps = rom_replicates(rom, mach, alpha_deg, velocity=float(velocity),
                                   mode_scale=_mode_scale(base))
    st = _structure(base, tau, damping_ratios)
    if len(reps) < 2:
        reps = None
    return eigen_sweep(st, nominal, q_dyn, replicates=reps, level=level)
