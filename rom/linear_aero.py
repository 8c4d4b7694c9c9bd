r"""One condition's identified linear aerodynamics as a ROM: time stepping and the eigen route.

:class:`LinearAeroGAF` wraps the :class:`~fsi_core.analysis.statespace.AeroStateSpace`
identified from one periodic forced-motion run (:mod:`fsi_core.analysis.frf`),
with its bootstrap replicates as ensemble members, in the estimator contract
of :mod:`rom.base`, so that

* the existing ROM machinery uses it: :func:`rom.coupled.simulate_rom`, the
  :class:`rom.stability.ROMStabilityPredictor` (free-response-like decay
  rates, the planner's interface), ``save``/``load``;
* it answers the eigenvalue route directly: :meth:`LinearAeroGAF.flutter`
  (``q_f`` with its interval) and :meth:`LinearAeroGAF.damping_at`
  (per-mode ``delta`` with its interval and verdict) through
  :func:`fsi_core.analysis.flutter.eigen_sweep`.

Non-dimensional form (the contract of :mod:`rom.scaling`)
---------------------------------------------------------
The identified ``H(s) = D0 + D1 s + D2 s^2 + C (sI - A)^{-1} B`` maps the
run's modal coordinate ``q`` to ``F / q_dyn`` in physical time at the run's
velocity ``V0``. With ``eta = s_i q_i / L``, reduced time ``tau_r = t V0 / L``
and ``C = F / (q_dyn S s_i)``, write ``Sc = diag(1 / (S s_i))``,
``Lq = diag(L / s_j)`` and ``r = L / V0``; then in reduced time

    x' = (r A) x + (r B Lq) eta,
    C  = Sc D0 Lq eta + Sc D1 Lq eta' / r + Sc D2 Lq eta'' / r^2 + Sc C x

(``'`` is ``d / d tau_r``). At a fixed Mach number this is the same for any
velocity and dynamic pressure (the design notes, "Dimensional analysis of the surrogate"). The
stepper advances ``x`` exactly for an ``eta`` linear over the step
(first-order hold, Franklin, Powell & Workman, Sec. 6.3.2), takes ``eta'``
from the caller and ``eta''`` as the backward difference of ``eta'``; the
state starts at rest at ``eta0`` (``x = -A^{-1} B q0``). The static GAF of the
steady flow at ``eta = 0`` (the intercept) is ``static_coeff_``.

The model knows one condition: its hull is that point, and other conditions
extrapolate (``extrapolation`` policy). It is not a ROM *family* of
:data:`rom.base.families` (those are fitted to many conditions' records and
interpolate between them); read its files with :meth:`LinearAeroGAF.load`.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from scipy.linalg import expm
from sklearn.utils.validation import check_is_fitted

from fsi_core.analysis.statespace import AeroStateSpace
from fsi_core.config import ConfigError

from . import io as rom_io
from .base import GAFModel
from .hull import ConditionHull
from .scaling import mode_scale as model_mode_scale

__all__ = ["LinearAeroGAF"]

log = logging.getLogger(__name__)

_KEYS = ("A", "B", "C", "D0", "D1", "D2")


def _foh(A, B, h):
    """``x1 = Phi x0 + G0 u0 + G1 u1`` for ``x' = A x + B u`` with ``u`` linear over ``h``."""
    n, m = B.shape
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, m)), np.zeros((0, m))
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A * h
    M[:n, n:n + m] = B * h
    M[n:n + m, n + m:] = np.eye(m)
    E = expm(M)
    phi, g1, g2 = E[:n, :n], E[:n, n:n + m], E[:n, n + m:]
    return phi, g1 - g2, g2


class LinearAeroGAF(GAFModel):
    """Linear state-space GAF model of one condition, with bootstrap members.

    Parameters
    ----------
    n_replicates : int
        Bootstrap replicates of the identification (ensemble members 1..).
    uncertainty : {"analytic", "periods"}
        How :func:`fsi_core.analysis.frf.identify_gaf` draws them.
    max_poles : int
        Largest rational-fit order tried.
    coherence_min : float
        Coherence threshold of the identification's band check.
    seed : int
        Random stream of the replicates.
    extrapolation : {"warn", "error", "ignore"}
        Policy outside the single training condition.
    level : float
        Coverage of the eigen route's intervals.

    Attributes
    ----------
    members_ : list of dict
        Per member the dimensional matrices ``A, B, C, D0, D1, D2`` (member 0
        the nominal fit).
    velocity_ : float
        Velocity the aerodynamics belongs to [m/s].
    mode_scale_ : (m,) ndarray
        Shape scales ``s_i`` of the modes it was identified with.
    static_coeff_ : (m,) ndarray
        GAF coefficient of the steady flow at ``eta = 0``.
    condition_ : dict
        Mach number, angle of attack and provenance.
    """

    name = "linear_aero"
    central = "first"

    def __init__(self, n_replicates: int = 50, uncertainty: str = "analytic", max_poles: int = 8,
                 coherence_min: float = 0.5, seed: int = 0, extrapolation: str = "warn",
                 level: float = 0.95):
        self.n_replicates = n_replicates
        self.uncertainty = uncertainty
        self.max_poles = max_poles
        self.coherence_min = coherence_min
        self.seed = seed
        self.extrapolation = extrapolation
        self.level = level

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_statespace(cls, aero: AeroStateSpace, replicates=(), *, model, mach: float,
                        alpha_deg: float, length: float, area: float, velocity=None,
                        static_coeff=None, **params) -> LinearAeroGAF:
        """Wrap an identified model (and replicates) without fitting.

        ``model`` is the :class:`~fsi_core.structure.modal.ModalModel` whose
        modal coordinates the aerodynamics is written in (its shape scales
        enter the non-dimensional form); ``length``/``area`` the reference
        length and area of the coefficients; ``velocity`` defaults to
        ``aero.meta["velocity"]``.
        """
        obj = cls(**params)
        obj._check_policy()
        v = aero.meta.get("velocity") if velocity is None else velocity
        if v is None or not (math.isfinite(float(v)) and float(v) > 0):
            raise ConfigError(f"velocity = {v!r}: the velocity the aerodynamics belongs to (> 0)")
        for name, x in (("length", length), ("area", area)):
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise ConfigError(f"{name} = {x!r}: must be > 0")
        s = model_mode_scale(model)
        if s.size != aero.n_modes:
            raise ConfigError(f"model has {s.size} modes, the aerodynamics {aero.n_modes}")
        members = [aero] + list(replicates)
        for k, r in enumerate(members):
            if not isinstance(r, AeroStateSpace):
                raise ConfigError(f"replicates[{k - 1}]: expected an AeroStateSpace")
            if r.n_modes != aero.n_modes or r.n_states != aero.n_states:
                raise ConfigError(
                    f"replicates[{k - 1}]: {r.n_modes} modes / {r.n_states} states, the nominal "
                    f"model {aero.n_modes} / {aero.n_states} (members must share the order)")
        m = aero.n_modes
        obj.members_ = [{k: np.asarray(getattr(r, k), float) for k in _KEYS} for r in members]
        obj.velocity_ = float(v)
        obj.mode_scale_ = s.astype(float)
        obj.static_coeff_ = np.zeros(m) if static_coeff is None else np.asarray(static_coeff,
                                                                                float).reshape(m)
        obj.condition_ = {"mach": float(mach), "alpha_deg": float(alpha_deg),
                          "meta": dict(aero.meta)}
        obj.n_modes_ = m
        obj.conditions_ = np.array([[float(mach), float(alpha_deg)]])
        obj.hull_ = ConditionHull(obj.conditions_)
        obj.eta_scale_ = np.ones(m)
        obj.eta_dot_scale_ = np.ones(m)
        obj.eta_max_ = np.full(m, np.inf)  # a linear model has no amplitude envelope of its own
        obj.coeff_scale_ = np.ones(m)
        obj.ds_train_ = float("nan")
        obj.n_train_runs_ = 0
        obj.train_run_ids_ = []
        obj.ref_length_ = float(length)
        obj.ref_area_ = float(area)
        return obj

    def _fit(self, seqs) -> None:
        raise ConfigError("LinearAeroGAF.fit needs the forced-motion run records themselves "
                          "(the identification reads the multisine design): pass records")

    def fit(self, X, y=None, *, kinds=None):
        """Identify from one periodic forced-motion run record (one condition).

        ``X``: a run record or a list holding exactly one forced-motion record
        of a ``"periodic_multisine"`` excitation. Runs
        :func:`fsi_core.analysis.frf.identify_gaf_from_record` and keeps the
        nominal fit and its replicates; the reference quantities come from
        the record's summary (``reference``, ``mode_scale``), so dimensional
        and non-dimensional free streams both work.
        """
        from fsi_core.analysis.frf import identify_gaf_from_record

        from .coupled import modal_model_from_record

        if y is not None:
            raise ConfigError("fit(X, y): y must be None")
        self._check_policy()
        recs = X if isinstance(X, (list, tuple)) else [X]
        forced = [r for r in recs if getattr(r, "kind", None) == "forced_motion"]
        if len(forced) != 1:
            raise ConfigError(f"LinearAeroGAF.fit: needs exactly one forced-motion run record "
                              f"(one condition), got {len(forced)}")
        rec = forced[0]
        ref = rec.summary.get("reference") or {}
        for k in ("q_dyn", "velocity", "length", "area"):
            if not ref.get(k):
                raise ConfigError(f"run {rec.run_id!r}: summary reference has no {k!r}")
        flight = rec.config.get("flight") or {}
        mach, alpha = float(flight.get("mach")), float(flight.get("alpha_deg") or 0.0)
        q_dyn, vel = float(ref["q_dyn"]), float(ref["velocity"])
        ident = identify_gaf_from_record(
            rec, q_dyn=q_dyn, uncertainty=self.uncertainty,
            n_replicates=int(self.n_replicates), max_poles=int(self.max_poles),
            coherence_min=float(self.coherence_min), seed=self.seed,
            condition={"mach": mach, "alpha_deg": alpha, "velocity": vel,
                       "run_id": rec.run_id})
        model = modal_model_from_record(rec)
        s = model_mode_scale(model)
        gaf = np.asarray(rec.histories["gaf"], dtype=float)
        static = gaf.mean(axis=0) / (q_dyn * float(ref["area"]) * s)
        base = LinearAeroGAF.from_statespace(
            ident.model, ident.replicates, model=model, mach=mach, alpha_deg=alpha,
            length=float(ref["length"]), area=float(ref["area"]), velocity=vel,
            static_coeff=static, **self.get_params())
        for k, v in vars(base).items():
            if k.endswith("_") and not k.startswith("__"):
                setattr(self, k, v)
        t = np.asarray(rec.histories["t"], dtype=float)
        self.ds_train_ = float(np.median(np.diff(t)) * vel / float(ref["length"]))
        self.n_train_runs_ = 1
        self.train_run_ids_ = [str(rec.run_id)]
        self.condition_["fit"] = ident.fit_report
        return self

    # -- members -----------------------------------------------------------------------------
    def _n_members(self) -> int:
        return len(self.members_)

    def statespace(self, member: int = 0, velocity=None) -> AeroStateSpace:
        """Member ``member`` as an AeroStateSpace (at ``velocity``, same Mach number)."""
        check_is_fitted(self)
        from fsi_core.analysis.flutter import aero_at_velocity

        mm = self.members_[member]
        meta = dict(self.condition_.get("meta", {}))
        meta["velocity"] = self.velocity_
        a = AeroStateSpace(meta=meta, allow_unstable=member > 0, **mm)
        return a if velocity is None else aero_at_velocity(a, velocity)

    def _nondimensional(self, mm):
        L, S, s = self.ref_length_, self.ref_area_, self.mode_scale_
        r = L / self.velocity_
        Sc = np.diag(1.0 / (S * s))
        Lq = np.diag(L / s)
        return {"A": r * mm["A"], "B": r * mm["B"] @ Lq, "C": Sc @ mm["C"],
                "D0": Sc @ mm["D0"] @ Lq, "D1": Sc @ mm["D1"] @ Lq / r,
                "D2": Sc @ mm["D2"] @ Lq / r**2}

    # -- prediction --------------------------------------------------------------------------
    def _predict(self, sq) -> np.ndarray:
        st = self._stepper(np.array([sq.mach]), np.array([sq.alpha_deg]), np.array([sq.ds]))
        K = st.n_members
        out = np.empty((K, sq.eta.shape[0], self.n_modes_))
        e, ed = sq.eta[None, None], sq.eta_dot[None, None]
        out[:, 0] = st.start(np.broadcast_to(e[:, :, 0], (K, 1, self.n_modes_)),
                             np.broadcast_to(ed[:, :, 0], (K, 1, self.n_modes_)))[:, 0]
        for n in range(1, sq.eta.shape[0]):
            out[:, n] = st.step(np.broadcast_to(e[:, :, n], (K, 1, self.n_modes_)),
                                np.broadcast_to(ed[:, :, n], (K, 1, self.n_modes_)))[:, 0]
        return out

    def _stepper(self, mach, alpha_deg, ds):
        return _LinearStepper(self, np.asarray(ds, dtype=float))

    # -- the eigen route -----------------------------------------------------------------------
    def _structure(self, model, tau, damping_ratios):
        from fsi_core.analysis.flutter import ModalStructure

        s = model_mode_scale(model)
        base = model if model.is_mass_normalised else model.mass_normalised()
        if not np.allclose(model_mode_scale(base), self.mode_scale_, rtol=1e-6):
            raise ConfigError(
                "model: its shape scales differ from those the aerodynamics was identified "
                f"with ({s.tolist()} vs {self.mode_scale_.tolist()}); give the structure at "
                "thickness factor 1 (tau is applied to its matrices)")
        st = ModalStructure.from_modal_model(base, damping_ratios=damping_ratios)
        return st if float(tau) == 1.0 else st.with_thickness(tau)

    def flutter(self, model, q_dyn, *, tau: float = 1.0, damping_ratios=None, velocity=None):
        """Eigenvalue sweep over ``q_dyn`` at this condition: :class:`FlutterSweep`.

        ``model``: the structure at ``tau = 1`` (the one identified with);
        ``tau``: thickness factor (paper's shortcut on ``M``, ``K`` in the
        same coordinates); ``damping_ratios``: structural damping (default:
        the model's); ``velocity``: another temperature at the same Mach
        number. ``sweep.flutter`` holds ``q_f`` with its interval over the
        bootstrap members, or "no flutter in range".
        """
        from fsi_core.analysis.flutter import eigen_sweep

        check_is_fitted(self)
        st = self._structure(model, tau, damping_ratios)
        reps = [self.statespace(k, velocity) for k in range(1, self._n_members())]
        return eigen_sweep(st, self.statespace(0, velocity), q_dyn, replicates=reps or None,
                           level=self.level)

    def damping_at(self, model, q_dyn: float, *, tau: float = 1.0, damping_ratios=None,
                   velocity=None) -> dict:
        """Per-mode roots, ``delta`` and (with members) its interval and verdicts at one ``q``."""
        q = float(q_dyn)
        sw = self.flutter(model, [q], tau=tau, damping_ratios=damping_ratios, velocity=velocity)
        return sw.damping_at(q)

    # -- files -----------------------------------------------------------------------------------
    @classmethod
    def load(cls, path) -> LinearAeroGAF:
        """Read a file written by :meth:`save` (refuses another family's file)."""
        from pathlib import Path

        path = Path(path)
        meta = rom_io.read_meta(path)
        if meta.get("family") != cls.name:
            raise ConfigError(f"ROM file {str(path)!r} holds family {meta.get('family')!r}, "
                              f"not {cls.name!r}")
        return cls._read(path)

    def _get_state(self):
        meta = {"velocity": self.velocity_, "condition": self.condition_,
                "n_states": int(self.members_[0]["A"].shape[0])}
        arrays = {"mode_scale": self.mode_scale_, "static_coeff": self.static_coeff_}
        for k in _KEYS:
            arrays[f"member_{k}"] = np.stack([mm[k] for mm in self.members_])
        return meta, arrays

    def _set_state(self, meta, arrays):
        self.velocity_ = float(meta["velocity"])
        self.condition_ = dict(meta["condition"])
        self.mode_scale_ = np.asarray(arrays["mode_scale"], float)
        self.static_coeff_ = np.asarray(arrays["static_coeff"], float)
        n = arrays["member_A"].shape[0]
        self.members_ = [{k: np.asarray(arrays[f"member_{k}"][i], float) for k in _KEYS}
                         for i in range(n)]


class _LinearStepper:
    """Batched stepping of every member (rows: members x conditions)."""

    def __init__(self, model: LinearAeroGAF, ds):
        self.n_members = model._n_members()
        nd = [model._nondimensional(mm) for mm in model.members_]
        self.nd = nd
        self.static = model.static_coeff_
        self.ds = np.broadcast_to(np.asarray(ds, float), np.shape(ds)).ravel()
        K, B = self.n_members, self.ds.size
        n = nd[0]["A"].shape[0]
        m = model.n_modes_
        self.phi = np.zeros((K, B, n, n))
        self.g0 = np.zeros((K, B, n, m))
        self.g1 = np.zeros((K, B, n, m))
        for k, d in enumerate(nd):
            uniq, inv = np.unique(self.ds, return_inverse=True)
            for u_i, h in enumerate(uniq):
                p, a, b = _foh(d["A"], d["B"], float(h))
                sel = inv == u_i
                self.phi[k, sel], self.g0[k, sel], self.g1[k, sel] = p, a, b
        self.D = {key: np.stack([d[key] for d in nd]) for key in ("C", "D0", "D1", "D2")}
        self.gain = np.stack([np.linalg.solve(-d["A"], d["B"]) if n else np.zeros((0, m))
                              for d in nd])
        self.x = None
        self.eta_prev = None
        self.etad_prev = None

    def _out(self, eta, etad, etadd):
        D = self.D
        c = (np.einsum("kij,kbj->kbi", D["D0"], eta) + np.einsum("kij,kbj->kbi", D["D1"], etad)
             + np.einsum("kij,kbj->kbi", D["D2"], etadd))
        if self.x.shape[-1]:
            c = c + np.einsum("kin,kbn->kbi", D["C"], self.x)
        return self.static + c

    def start(self, eta, etad):
        eta = np.asarray(eta, float)
        etad = np.asarray(etad, float)
        self.x = np.einsum("knm,kbm->kbn", self.gain, eta)  # at rest at eta0
        self.eta_prev, self.etad_prev = eta.copy(), etad.copy()
        return self._out(eta, etad, np.zeros_like(eta))

    def step(self, eta, etad):
        eta = np.asarray(eta, float)
        etad = np.asarray(etad, float)
        if self.x.shape[-1]:
            # x_n = Phi x_{n-1} + G0 eta_{n-1} + G1 eta_n (exact first-order hold)
            self.x = (np.einsum("kbij,kbj->kbi", self.phi, self.x)
                      + np.einsum("kbij,kbj->kbi", self.g0, self.eta_prev)
                      + np.einsum("kbij,kbj->kbi", self.g1, eta))
        etadd = (etad - self.etad_prev) / self.ds[None, :, None]
        self.eta_prev, self.etad_prev = eta.copy(), etad.copy()
        return self._out(eta, etad, etadd)
