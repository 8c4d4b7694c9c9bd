"""Recovery planning: the plan -> trajectory -> plan iteration, the paper's methods, Table 4.

A :class:`RecoveryPlanner` holds a stability predictor (duck-typed, see
Interfaces documentation: ``n_modes``, ``predict_delta(mach, alpha_deg, q_dyn, tau) ->
(delta, sigma)``, ``trusted(mach, alpha_deg)``), a :class:`~planner.descent.DragModel`,
the descent set-up and a :class:`PlannerConfig`. :meth:`RecoveryPlanner.plan`
finds the least-cost plan for one *method*:

``"none"``      natural attitude, nominal thickness, nominal chute (the baseline);
``"thicken"``   Sect. 6.1 alone: only the thickness factor tau is free;
``"attitude"``  Sect. 6.2 alone: only the angle per Mach segment is free;
``"chute"``     Sect. 6.3 alone: only the chute-opening Mach is free;
``"combined"``  Sect. 6.4: all three levers together.

Plan -> trajectory -> plan
--------------------------
Drag depends on the angle flown and the mass on tau, so the dynamic pressure
in each Mach segment depends on the plan. Starting from the baseline plan, the
planner flies the descent, samples every segment's conditions, evaluates the
predictor on the candidate grid, solves the MILP (:mod:`planner.milp`), flies
the new plan, and repeats until the plan reproduces itself (a fixed point:
the plan is stable on its own trajectory and optimal for it). A plan seen
before signals a cycle; from then on a candidate is unsafe if it was unsafe on
*any* trajectory seen so far (constraints only accumulate, so the iteration
terminates), and the result says so (``cycle_detected``): such a plan is
stable on every visited trajectory, including its own, and is conservative.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from fsi_core.config import Config, ConfigError, in_range, nonnegative

from .descent import (
    FAIRING_MASS_KG,
    AttitudeSchedule,
    DescentConfig,
    DragModel,
    SegmentConditions,
    Trajectory,
    fly,
)
from .milp import Diagnosis, MILPData, PlanMILP, diagnose_infeasible

__all__ = [
    "CostWeights",
    "PER_TONNE",
    "PlannerConfig",
    "Plan",
    "PlanResult",
    "RecoveryPlanner",
    "CachedPredictor",
    "METHODS",
    "comparison_table",
    "comparison_markdown",
    "predict_on_samples",
]

log = logging.getLogger(__name__)

METHODS = ("none", "thicken", "attitude", "chute", "combined")
_METHOD_TITLES = {
    "none": "No measure (natural attitude, tau 1, nominal chute)",
    "thicken": "Increasing structural rigidity (thicker shell) only",
    "attitude": "Attitude control only",
    "chute": "Opening the parachute at high altitude only",
    "combined": "Combination of the three methods",
}


#: Default weights of the mass-proportional objective terms, per tonne of vehicle mass.
PER_TONNE = {
    "attitude_change_per_deg": 0.4,
    "attitude_hold_per_deg_s": 0.01,
    "chute_load_per_pa": 0.1,
}


def _tuple_of_floats(n_min=1):
    def check(v):
        if len(v) < n_min:
            return f"needs at least {n_min} value(s)"
        return None

    return check


@dataclass(frozen=True)
class CostWeights(Config):
    """Weights of the plan objective, in cost units per physical unit ("kg-equivalent" by default).

    Parameters
    ----------
    added_mass_per_kg : float
        Cost of one kg of added shell mass (thickening).
    attitude_change_per_deg : float
        Cost of one degree of angle change between consecutive segments (and
        from the natural attitude into the band): rotation effort of the
        attitude-control system.
    attitude_hold_per_deg_s : float
        Cost of holding the attitude one degree off natural for one second
        (control torque against the aerodynamic trim, integrated over time).
    chute_load_per_pa : float
        Cost per Pa of dynamic pressure at chute opening (the opening load,
        hence the parachute's structural mass, scales with it).
    chute_mach_per_unit : float
        Cost per unit of opening Mach above the nominal opening Mach (high-Mach
        deployment hardware); 0 by default.

    The defaults are illustrative kg-equivalents for the default vehicle (the FE
    fairing half-shell, :data:`planner.descent.FAIRING_MASS_KG` = 2057.6 kg):
    1 per kg of added shell; and, per tonne of vehicle mass (:data:`PER_TONNE`),
    0.4 per deg of rotation, 0.01 per deg s held and 0.1 per Pa at chute
    opening - i.e. for 2.06 t a 90 deg rotation ~ 74 kg, 45 deg held for 100 s
    ~ 93 kg, a chute opened at 1000 Pa ~ 206 kg. The attitude and chute terms
    scale with the vehicle mass (rotation effort with the moment of inertia;
    the canopy area, hence the chute's mass at a given opening q, with the mass
    it must slow down), so :meth:`for_mass` rescales them for another vehicle,
    which leaves the plan's trade-offs unchanged when the shell and the vehicle
    scale together. Set them from your own trade study.
    """

    added_mass_per_kg: float = field(default=1.0, metadata={"check": nonnegative})
    attitude_change_per_deg: float = field(
        default=0.4 * FAIRING_MASS_KG / 1000.0, metadata={"check": nonnegative}
    )
    attitude_hold_per_deg_s: float = field(
        default=0.01 * FAIRING_MASS_KG / 1000.0, metadata={"check": nonnegative}
    )
    chute_load_per_pa: float = field(
        default=0.1 * FAIRING_MASS_KG / 1000.0, metadata={"check": nonnegative}
    )
    chute_mach_per_unit: float = field(default=0.0, metadata={"check": nonnegative})

    @classmethod
    def for_mass(cls, mass_kg: float, **overrides) -> "CostWeights":
        """Default weights for a vehicle of ``mass_kg`` (:data:`PER_TONNE` x mass); ``overrides``
        replace fields.
        """
        if not (isinstance(mass_kg, (int, float)) and math.isfinite(mass_kg) and mass_kg > 0):
            raise ConfigError(f"CostWeights.for_mass: mass_kg = {mass_kg!r}: must be > 0")
        fields = {k: v * float(mass_kg) / 1000.0 for k, v in PER_TONNE.items()}
        fields.update(overrides)
        return cls(**fields)


@dataclass(frozen=True)
class PlannerConfig(Config):
    """Candidate sets, stability margin, limits and weights of the plan search.

    Parameters
    ----------
    mach_edges : tuple of float
        Strictly decreasing Mach edges of the band's segments (the paper's band
        0.85 -> 0.2 by default, in 7 segments).
    angles_deg : tuple of float
        Candidate angles of attack (the paper's 0/20/45/70/90 deg by default).
        The vehicle's natural attitude must be one of them.
    taus : tuple of float
        Candidate thickness factors (the paper's 1.0/1.2/1.5/1.8); must contain 1.0
        and be >= 1 (the planner thickens the shell; a factor below 1 would earn
        a negative added mass for thinning it).
    angle_range_deg : (float, float)
        Physical range of the angle of attack the vehicle can be held at: the
        candidates must lie in it (default 0..90 deg, nose-first to broadside,
        the half-shell's range).
    max_angle_change_deg : float
        Largest angle change between consecutive segments.
    max_entry_change_deg : float
        Largest change from the natural attitude into the first segment.
    margin : float
        Required stability margin: ``delta + k_sigma * sigma <= -margin`` (log
        decay rate per cycle, Eq. 23) in every flown segment, for every mode in
        ``modes``.
    k_sigma : float
        Multiple of the predictor's 1-sigma uncertainty added to its delta.
    modes : tuple of int
        Mode indices judged (empty: all the predictor's modes).
    untrusted : {"forbid", "allow"}
        Whether a candidate outside the predictor's trusted hull is unsafe.
    samples_per_segment : int
        Conditions sampled per pass through a segment (ends included), plus the
        maximum-q point; the stability constraint holds at these samples.
    max_iterations : int
        Bound on plan -> trajectory -> plan iterations.
    chute_max_q_pa : float or None
        Largest dynamic pressure at which the chute may open.
    chute_machs : tuple of float
        Edges where the chute may open (empty: every edge).
    nominal_chute_mach : float or None
        Opening Mach when the chute is not a lever (default: the band's lowest edge).
    critical_band : float
        Band of the danger map's "critical" description: the governing mode's interval
        ``delta ± k_sigma sigma`` within ``± critical_band`` (not a class: the classes are
        the verdicts of :mod:`fsi_core.analysis.verdict`, :func:`planner.report.danger_map`).
    weights : CostWeights
    """

    mach_edges: tuple[float, ...] = (0.85, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2)
    angles_deg: tuple[float, ...] = (0.0, 20.0, 45.0, 70.0, 90.0)
    taus: tuple[float, ...] = (1.0, 1.2, 1.5, 1.8)
    angle_range_deg: tuple[float, float] = (0.0, 90.0)
    max_angle_change_deg: float = field(default=50.0, metadata={"check": nonnegative})
    max_entry_change_deg: float = field(default=180.0, metadata={"check": nonnegative})
    margin: float = field(default=0.01, metadata={"check": nonnegative})
    k_sigma: float = field(default=2.0, metadata={"check": nonnegative})
    modes: tuple[int, ...] = ()
    untrusted: str = "forbid"
    samples_per_segment: int = field(default=4, metadata={"check": in_range(2, 1000)})
    max_iterations: int = field(default=12, metadata={"check": in_range(1, 10000)})
    chute_max_q_pa: float | None = None
    chute_machs: tuple[float, ...] = ()
    nominal_chute_mach: float | None = None
    critical_band: float = field(default=0.01, metadata={"check": nonnegative})
    weights: CostWeights = field(default_factory=CostWeights)

    def check(self):
        e = np.asarray(self.mach_edges)
        if e.size < 2 or np.any(np.diff(e) >= 0) or np.any(e <= 0):
            raise ConfigError(
                f"PlannerConfig.mach_edges = {self.mach_edges!r}: need >= 2 strictly decreasing "
                "positive Mach numbers"
            )
        a = np.asarray(self.angles_deg)
        if a.size < 1 or np.unique(a).size != a.size or not np.all(np.isfinite(a)):
            raise ConfigError(
                f"PlannerConfig.angles_deg = {self.angles_deg!r}: need distinct finite angles"
            )
        r = np.asarray(self.angle_range_deg, dtype=float)
        if r.shape != (2,) or not np.all(np.isfinite(r)) or not r[0] < r[1]:
            raise ConfigError(
                f"PlannerConfig.angle_range_deg = {self.angle_range_deg!r}: need [low, high] "
                "with low < high (deg)"
            )
        out = a[(a < r[0]) | (a > r[1])]
        if out.size:
            raise ConfigError(
                f"PlannerConfig.angles_deg = {self.angles_deg!r}: angle {float(out[0])!r} deg lies "
                f"outside the physical range angle_range_deg = [{r[0]:g}, {r[1]:g}] deg"
            )
        t = np.asarray(self.taus)
        if (
            t.size < 1
            or np.unique(t).size != t.size
            or np.any(t <= 0)
            or not np.all(np.isfinite(t))
        ):
            raise ConfigError(f"PlannerConfig.taus = {self.taus!r}: need distinct positive factors")
        if np.any(t < 1.0):
            raise ConfigError(
                f"PlannerConfig.taus = {self.taus!r}: tau = {float(t[t < 1.0][0])!r} < 1 would "
                "thin the shell; the thickness factors must be >= 1 (1 = the nominal shell)"
            )
        if not np.any(np.isclose(t, 1.0)):
            raise ConfigError(
                f"PlannerConfig.taus = {self.taus!r}: must contain 1.0 (the nominal shell)"
            )
        if self.untrusted not in ("forbid", "allow"):
            raise ConfigError(
                f"PlannerConfig.untrusted = {self.untrusted!r}: must be one of ['forbid', 'allow']"
            )
        if any(m < 0 for m in self.modes):
            raise ConfigError(f"PlannerConfig.modes = {self.modes!r}: mode indices must be >= 0")
        for m in self.chute_machs:
            if not np.any(np.isclose(e, m)):
                raise ConfigError(
                    f"PlannerConfig.chute_machs: {m!r} is not one of mach_edges {self.mach_edges!r}"
                )
        if self.nominal_chute_mach is not None and not np.any(
            np.isclose(e, self.nominal_chute_mach)
        ):
            raise ConfigError(
                f"PlannerConfig.nominal_chute_mach = {self.nominal_chute_mach!r}: not one of "
                f"mach_edges {self.mach_edges!r}"
            )
        if self.chute_max_q_pa is not None and not self.chute_max_q_pa > 0:
            raise ConfigError(
                f"PlannerConfig.chute_max_q_pa = {self.chute_max_q_pa!r}: must be > 0"
            )

    @property
    def nominal_chute_index(self) -> int:
        if self.nominal_chute_mach is None:
            return len(self.mach_edges) - 1
        return int(np.argmin(np.abs(np.asarray(self.mach_edges) - self.nominal_chute_mach)))


@dataclass(frozen=True)
class Plan:
    """A recovery plan: one angle per segment, a thickness factor, a chute-opening edge."""

    angle_index: tuple
    tau_index: int
    chute_index: int
    angles_deg: tuple
    tau: float
    chute_mach: float

    @property
    def key(self):
        return (self.angle_index, self.tau_index, self.chute_index)

    def flown(self, s: int) -> bool:
        """Segment ``s`` is flown before the chute opens."""
        return s < self.chute_index

    def to_dict(self, mach_edges) -> dict:
        e = list(mach_edges)
        return {
            "angles_deg": [
                float(a) if self.flown(s) else None for s, a in enumerate(self.angles_deg)
            ],
            "segments": [[float(e[s]), float(e[s + 1])] for s in range(len(self.angles_deg))],
            "tau": float(self.tau),
            "chute_mach": float(self.chute_mach),
        }


@dataclass
class PlanResult:
    """Outcome of :meth:`RecoveryPlanner.plan` for one method.

    Attributes
    ----------
    method : str
    status : str
        ``"optimal"`` (converged fixed point), ``"infeasible"``, or
        ``"not_converged"`` (iteration bound reached; ``feasible`` then says
        whether the last plan is stable on its own trajectory), or ``"evaluated"``
        (a given plan, :meth:`RecoveryPlanner.evaluate_plan`).
    feasible : bool
    plan : Plan or None
    objective : float or None
    costs : dict
        ``added_mass_kg``, ``tau``, ``chute_mach``, ``chute_q_pa``,
        ``attitude_change_deg``, ``attitude_hold_deg_s``, ``max_deviation_deg``
        and the objective's four terms ``cost_tau``, ``cost_chute``,
        ``cost_change``, ``cost_hold``.
    iterations : int
        MILP solves in the plan -> trajectory -> plan loop.
    converged, cycle_detected : bool
    history : list
        Plan keys in the order visited.
    trajectory : Trajectory
        The path flown with the (last) plan through the band (no chute).
    conditions : SegmentConditions
    segments : list of dict
        Per segment: index, Mach range, reached, flown, alpha, samples, ROM
        delta/sigma at the plan's angle/tau, worst sample and margin check.
    diagnosis : Diagnosis or None
        Binding segments and conditions when infeasible.
    message : str
    seconds : float
    """

    method: str
    status: str
    feasible: bool
    plan: Plan | None
    objective: float | None
    costs: dict
    iterations: int
    converged: bool
    cycle_detected: bool
    history: list
    trajectory: Trajectory
    conditions: SegmentConditions
    segments: list
    diagnosis: Diagnosis | None
    message: str
    seconds: float
    mach_edges: tuple = ()


def predict_on_samples(predictor, cond: SegmentConditions, angles, taus, *, modes=(), k_sigma=0.0):
    """Evaluate the predictor at every valid segment sample for every candidate angle and tau.

    Returns
    -------
    dict with ``delta``, ``sigma`` (S, J, A, T, m') for the judged modes,
    ``score`` = max over modes of ``delta + k_sigma * sigma`` (S, J, A, T),
    ``trusted`` (S, J, A), ``valid`` (S, J) and ``modes`` (the judged mode
    indices). Entries of invalid (padding) samples are NaN (trusted True).
    """
    angles = np.asarray(angles, dtype=float)
    taus = np.asarray(taus, dtype=float)
    n_modes = int(predictor.n_modes)
    mode_idx = list(modes) if len(modes) else list(range(n_modes))
    if any(m >= n_modes for m in mode_idx):
        raise ConfigError(
            f"PlannerConfig.modes = {tuple(modes)!r}: the predictor has {n_modes} modes"
        )
    S, J = cond.mach.shape
    A, T, M = angles.size, taus.size, len(mode_idx)
    delta = np.full((S, J, A, T, M), np.nan)
    sigma = np.full((S, J, A, T, M), np.nan)
    trusted = np.ones((S, J, A), dtype=bool)
    v = cond.valid
    if v.any():
        mach = cond.mach[v][:, None, None]
        q = cond.q_dyn[v][:, None, None]
        shape = (mach.shape[0], A, T)
        args = np.broadcast_arrays(mach, angles[None, :, None], q, taus[None, None, :])
        d, s = predictor.predict_delta(*[np.ascontiguousarray(x) for x in args])
        d = np.asarray(d, dtype=float)
        s = np.asarray(s, dtype=float)
        if d.shape != shape + (n_modes,) or s.shape != d.shape:
            raise ConfigError(
                f"predictor.predict_delta returned shapes {d.shape}, {s.shape}; expected "
                f"{shape + (n_modes,)} (inputs broadcast to {shape}, plus n_modes)"
            )
        delta[v] = d[..., mode_idx]
        sigma[v] = s[..., mode_idx]
        tr = np.asarray(
            predictor.trusted(*np.broadcast_arrays(cond.mach[v][:, None], angles[None, :])),
            dtype=bool,
        )
        if tr.shape != (mach.shape[0], A):
            raise ConfigError(
                f"predictor.trusted returned shape {tr.shape}; expected {(mach.shape[0], A)}"
            )
        trusted[v] = tr
    score = np.max(delta + k_sigma * np.where(np.isfinite(sigma), sigma, np.nan), axis=-1)
    # no delta (NaN: the predictor could not judge a mode there): the candidate is unsafe
    # (RecoveryPlanner._unsafe) and the result names where (RecoveryPlanner._nan_note)
    no_delta = (np.isnan(delta) | np.isnan(sigma)).any(axis=-1) & cond.valid[:, :, None, None]
    return {
        "no_delta": no_delta,
        "delta": delta,
        "sigma": sigma,
        "score": score,
        "trusted": trusted,
        "modes": mode_idx,
        "valid": cond.valid.copy(),
    }


class CachedPredictor:
    """Memoises ``predict_delta`` per condition (Mach, alpha, q, tau), so that the plan ->
    trajectory
    -> plan iteration does not re-run the predictor where the path did not change (e.g. the
    segments before the first changed angle). ``trusted`` and ``n_modes`` pass through.

    Parameters
    ----------
    predictor : object
        Stability predictor (Interfaces documentation).
    decimals : int
        Conditions equal after rounding to this many decimals share an entry.
    """

    def __init__(self, predictor, decimals: int = 9):
        self.predictor = predictor
        self.decimals = int(decimals)
        self._store: dict = {}
        self.n_evaluated = 0
        self.n_hits = 0

    @property
    def n_modes(self) -> int:
        return int(self.predictor.n_modes)

    def trusted(self, mach, alpha_deg):
        return self.predictor.trusted(mach, alpha_deg)

    def predict_delta(self, mach, alpha_deg, q_dyn, tau):
        args = np.broadcast_arrays(
            *[np.asarray(x, dtype=float) for x in (mach, alpha_deg, q_dyn, tau)]
        )
        shape = args[0].shape
        flat = np.stack([np.round(a.ravel(), self.decimals) for a in args], axis=1)
        keys = [tuple(r) for r in flat.tolist()]
        missing = list(dict.fromkeys(k for k in keys if k not in self._store))
        if missing:
            arr = np.array(missing)
            d, sg = self.predictor.predict_delta(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])
            d, sg = np.asarray(d, dtype=float), np.asarray(sg, dtype=float)
            for k, dk, sk in zip(missing, d, sg, strict=True):
                self._store[k] = (dk, sk)
            self.n_evaluated += len(missing)
        self.n_hits += len(keys) - len(missing)
        m = self.n_modes
        delta = np.array([self._store[k][0] for k in keys]).reshape(shape + (m,))
        sigma = np.array([self._store[k][1] for k in keys]).reshape(shape + (m,))
        return delta, sigma


class RecoveryPlanner:
    """Least-cost stable recovery plans (paper Sect. 6) over a descent trajectory.

    Parameters
    ----------
    predictor : object
        Stability predictor (Interfaces documentation).
    drag : DragModel
    descent : DescentConfig
    config : PlannerConfig
    atmosphere : object, optional
        Passed to :func:`planner.descent.fly` (default USSA76).
    """

    def __init__(
        self,
        predictor,
        drag: DragModel,
        descent: DescentConfig | None = None,
        config: PlannerConfig | None = None,
        *,
        atmosphere=None,
    ):
        self.descent = descent if descent is not None else DescentConfig()
        self.config = config if config is not None else PlannerConfig()
        self.drag = drag
        self.atmosphere = atmosphere
        cfg = self.config
        self.edges = np.asarray(cfg.mach_edges, dtype=float)
        self.angles = np.asarray(cfg.angles_deg, dtype=float)
        self.taus = np.asarray(cfg.taus, dtype=float)
        nat = self.descent.vehicle.natural_alpha_deg
        hits = np.flatnonzero(np.isclose(self.angles, nat))
        if hits.size == 0:
            raise ConfigError(
                f"Vehicle.natural_alpha_deg = {nat!r}: must be one of PlannerConfig.angles_deg "
                f"{cfg.angles_deg!r} (the single methods fly it)"
            )
        self.i_nat = int(hits[0])
        self.i_tau1 = int(np.flatnonzero(np.isclose(self.taus, 1.0))[0])
        self.i_chute_nom = cfg.nominal_chute_index
        self.S = self.edges.size - 1
        self.milp = PlanMILP(self.angles, self.S, self.taus.size)
        self.set_predictor(predictor)

    # ------------------------------------------------------------------
    def set_predictor(self, predictor) -> None:
        """Replace the stability predictor (e.g. after a ROM refit)."""
        from .protocols import check_predictor

        check_predictor(predictor)
        self.predictor = predictor
        self._cached = CachedPredictor(predictor)

    def make_plan(self, angle_index, tau_index: int, chute_index: int) -> Plan:
        ai = tuple(int(i) for i in angle_index)
        return Plan(
            angle_index=ai,
            tau_index=int(tau_index),
            chute_index=int(chute_index),
            angles_deg=tuple(float(self.angles[i]) for i in ai),
            tau=float(self.taus[tau_index]),
            chute_mach=float(self.edges[chute_index]),
        )

    def baseline_plan(self) -> Plan:
        return self.make_plan([self.i_nat] * self.S, self.i_tau1, self.i_chute_nom)

    def schedule(self, plan: Plan) -> AttitudeSchedule:
        return AttitudeSchedule(
            tuple(self.edges), plan.angles_deg, self.descent.vehicle.natural_alpha_deg
        )

    def fly_plan(self, plan: Plan, *, chute: bool = False) -> Trajectory:
        """Fly ``plan``: through the band (``chute=False``, stops at its lowest edge) or until the
        chute opens.
        """
        kw = {"chute_mach": plan.chute_mach} if chute else {"stop_mach": float(self.edges[-1])}
        return fly(
            self.descent,
            self.drag,
            attitude=self.schedule(plan),
            tau=plan.tau,
            atmosphere=self.atmosphere,
            **kw,
        )

    # ------------------------------------------------------------------
    def _masks(self, method: str, cond: SegmentConditions):
        S, A, T = self.S, self.angles.size, self.taus.size
        allow_a = np.ones((S, A), dtype=bool)
        allow_t = np.ones(T, dtype=bool)
        allow_c = cond.edge_reached.copy()
        cfg = self.config
        if cfg.chute_machs:
            allowed = np.zeros(S + 1, dtype=bool)
            for m in cfg.chute_machs:
                allowed[int(np.argmin(np.abs(self.edges - m)))] = True
            allow_c &= allowed
        if cfg.chute_max_q_pa is not None:
            allow_c &= np.nan_to_num(cond.edge_q, nan=np.inf) <= cfg.chute_max_q_pa
        if method in ("none", "thicken", "chute"):
            allow_a[:] = False
            allow_a[:, self.i_nat] = True
        if method in ("none", "attitude", "chute"):
            allow_t[:] = False
            allow_t[self.i_tau1] = True
        if method in ("none", "thicken", "attitude"):
            nom = np.zeros(S + 1, dtype=bool)
            nom[self.i_chute_nom] = True
            allow_c &= nom
        return allow_a, allow_t, allow_c

    def _unsafe(self, pred):
        """Unsafe (segment, angle, tau) candidates: some valid sample fails the margin (or is
        untrusted).
        """
        cfg = self.config
        unsafe_sample = ~(pred["score"] <= -cfg.margin)  # NaN (no prediction) -> unsafe
        if cfg.untrusted == "forbid":
            unsafe_sample |= ~pred["trusted"][..., None]
        unsafe_sample &= pred["valid"][:, :, None, None]  # padding never makes a candidate unsafe
        return unsafe_sample.any(axis=1)  # (S, A, T)

    def _data(self, method, cond, unsafe):
        w = self.config.weights
        allow_a, allow_t, allow_c = self._masks(method, cond)
        added = self.descent.vehicle.added_mass(self.taus)
        e_nom = self.edges[self.i_chute_nom]
        q_edge = np.nan_to_num(cond.edge_q, nan=0.0)
        return MILPData(
            unsafe=unsafe,
            allow_angle=allow_a,
            allow_tau=allow_t,
            allow_chute=allow_c,
            cost_tau=w.added_mass_per_kg * added,
            cost_chute=w.chute_load_per_pa * q_edge
            + w.chute_mach_per_unit * np.maximum(self.edges - e_nom, 0.0),
            cost_hold=w.attitude_hold_per_deg_s * cond.duration,
            w_change=w.attitude_change_per_deg,
            alpha_natural=float(self.angles[self.i_nat]),
            max_change=self.config.max_angle_change_deg,
            max_entry_change=self.config.max_entry_change_deg,
        )

    def _evaluate(self, plan: Plan):
        traj = self.fly_plan(plan)
        cond = traj.segment_conditions(self.config.samples_per_segment)
        pred = predict_on_samples(
            self._cached,
            cond,
            self.angles,
            self.taus,
            modes=self.config.modes,
            k_sigma=self.config.k_sigma,
        )
        return traj, cond, pred

    # ------------------------------------------------------------------
    def plan(self, method: str = "combined") -> PlanResult:
        """Least-cost plan for ``method`` (one of :data:`METHODS`); iterates plan and path."""
        if method not in METHODS:
            raise ConfigError(f"method = {method!r}: must be one of {list(METHODS)}")
        t_start = time.perf_counter()
        cfg = self.config
        plan = self.baseline_plan()
        traj, cond, pred = self._evaluate(plan)
        seen = [plan.key]
        unsafe_history = []
        accumulate = cycle = converged = False
        sol = None
        iterations = 0
        for iterations in range(1, cfg.max_iterations + 1):
            unsafe_own = self._unsafe(pred)
            unsafe_history.append(unsafe_own)
            unsafe = np.logical_or.reduce(unsafe_history) if accumulate else unsafe_own
            data = self._data(method, cond, unsafe)
            sol = self.milp.solve(data)
            if not sol.feasible:
                diag = self._diagnose(data, cond, pred, unsafe, traj)
                msg = (
                    f"{method}: no stable plan within the bounds ({diag.reason}): {diag.message}"
                    + (
                        f" [on the trajectory flown with the plan of iteration {iterations - 1}]"
                        if iterations > 1
                        else ""
                    )
                )
                log.info(msg)
                return self._result(
                    method,
                    "infeasible",
                    False,
                    None,
                    None,
                    iterations,
                    False,
                    cycle,
                    seen,
                    traj,
                    cond,
                    pred,
                    diag,
                    msg,
                    t_start,
                )
            new = self.make_plan(sol.angle_index, sol.tau_index, sol.chute_index)
            if new.key == plan.key:
                converged = True
                break
            if new.key in seen and not accumulate:
                accumulate = cycle = True
                log.info(
                    "%s: plan iteration revisits a plan (cycle); accumulating constraints of all "
                    "visited trajectories from now on",
                    method,
                )
            seen.append(new.key)
            plan = new
            traj, cond, pred = self._evaluate(plan)
        if converged:
            status, feasible = "optimal", True
            msg = f"{method}: converged after {iterations} MILP solve(s)" + (
                " (cycle detected; constraints accumulated over the visited trajectories)"
                if cycle
                else ""
            )
            objective = sol.objective
        else:
            # iteration bound: judge the last plan on its own trajectory
            own = self._unsafe(pred)
            feasible = bool(self._plan_is_stable(plan, own))
            status = "not_converged"
            objective = None
            msg = (
                f"{method}: no fixed point after {cfg.max_iterations} iterations; the last plan is "
                + ("stable" if feasible else "NOT stable")
                + " on its own trajectory"
            )
            log.warning(msg)
        return self._result(
            method,
            status,
            feasible,
            plan,
            objective,
            iterations,
            converged,
            cycle,
            seen,
            traj,
            cond,
            pred,
            None,
            msg,
            t_start,
        )

    def evaluate_plan(self, plan: Plan, method: str = "given") -> PlanResult:
        """A given plan on its own trajectory, as a :class:`PlanResult` (no optimisation).

        ``status`` is ``"evaluated"``; ``feasible`` says whether the plan is stable with the
        margin at every sample of its flown segments (the predictor's verdict). Its segments
        carry the worst-case conditions, so :func:`planner.verify.verify_plan` can check it with
        the full solver - e.g. the no-measure :meth:`baseline_plan`, to see whether the danger
        the predictor sees there is real.
        """
        t0 = time.perf_counter()
        traj, cond, pred = self._evaluate(plan)
        stable = bool(self._plan_is_stable(plan, self._unsafe(pred)))
        msg = (
            f"{method}: the plan is {'stable' if stable else 'NOT stable'} with the margin on "
            "its own trajectory (predictor)"
        )
        return self._result(
            method,
            "evaluated",
            stable,
            plan,
            None,
            0,
            False,
            False,
            [plan.key],
            traj,
            cond,
            pred,
            None,
            msg,
            t0,
        )

    def _plan_is_stable(self, plan: Plan, unsafe) -> bool:
        return not any(
            unsafe[s, plan.angle_index[s], plan.tau_index] for s in range(self.S) if plan.flown(s)
        )

    def _diagnose(self, data, cond, pred, unsafe, traj=None) -> Diagnosis:
        if not np.any(cond.reached):
            return self._band_not_reached(traj)
        score = pred["score"].copy()
        if self.config.untrusted == "forbid":
            score = np.where(pred["trusted"][..., None], score, np.nan)
        score = np.where(pred["valid"][:, :, None, None], score, -np.inf)
        seg_score = np.max(score, axis=1)  # NaN propagates: untrusted/unknown
        seg_score[~cond.reached] = np.nan
        with np.errstate(invalid="ignore"):
            seg_q = (
                np.stack(
                    [
                        np.nanmin(np.where(cond.valid, cond.q_dyn, np.nan), axis=1),
                        np.nanmax(np.where(cond.valid, cond.q_dyn, np.nan), axis=1),
                    ],
                    axis=1,
                )
                if cond.valid.any()
                else None
            )
        return diagnose_infeasible(
            data,
            angles_deg=self.angles,
            taus=self.taus,
            mach_edges=self.edges,
            score=seg_score,
            margin=self.config.margin,
            seg_q=seg_q,
        )

    def _nan_note(self, cond, pred) -> str:
        """Where the predictor gave no delta (NaN), in words; "" where it gave one everywhere."""
        bad = pred.get("no_delta")
        if bad is None or not bad.any():
            return ""
        segs = sorted({int(x) for x in np.argwhere(bad.any(axis=(1, 2, 3))).ravel()})
        s, j, a, t = np.argwhere(bad)[0]
        note = (
            f"the predictor gave no delta (NaN) at {int(bad.sum())} of "
            f"{int(cond.valid.sum()) * bad.shape[2] * bad.shape[3]} evaluations, in segment(s) "
            f"{segs} (first: segment {s}, Mach {cond.mach[s, j]:.4g}, q {cond.q_dyn[s, j]:.1f} Pa, "
            f"alpha {float(self.angles[a]):g} deg, tau {float(self.taus[t]):g}); those candidates "
            "were refused as unsafe"
        )
        log.warning(note)
        return note

    def _band_not_reached(self, traj) -> Diagnosis:
        """The descent never enters the planned Mach band: nothing to plan, say why."""
        hi, lo = float(self.edges[0]), float(self.edges[-1])
        mach = None if traj is None else np.asarray(getattr(traj, "mach", []), dtype=float)
        if mach is not None and mach.size:
            start, m_min, m_max = float(mach[0]), float(np.nanmin(mach)), float(np.nanmax(mach))
            if m_max < lo:
                why = (f"the descent starts at Mach {start:.3g}, below the band's lowest edge "
                       f"{lo:g}, and never climbs into it")
            elif m_min > hi:
                why = (f"the descent stays above the band (Mach {m_min:.3g} at its lowest, band "
                       f"top {hi:g}): it ends ({getattr(traj, 'end_reason', '?')}) before reaching it")
            else:
                why = (f"the descent (Mach {m_min:.3g}-{m_max:.3g}) never flies a segment of the "
                       f"band Mach {hi:g} -> {lo:g}")
        else:
            why = f"the descent never flies a segment of the band Mach {hi:g} -> {lo:g}"
        return Diagnosis(
            "band_not_reached",
            [],
            why + "; no segment is flown and no chute-opening edge is crossed: check the "
            "initial state or the band (mach_edges)",
        )

    def _result(
        self,
        method,
        status,
        feasible,
        plan,
        objective,
        iterations,
        converged,
        cycle,
        seen,
        traj,
        cond,
        pred,
        diag,
        msg,
        t_start,
    ) -> PlanResult:
        costs = {}
        segments = []
        if plan is not None:
            costs = self.plan_costs(plan, cond)
            segments = self.segment_report(plan, cond, pred)
        else:
            segments = self.segment_report(None, cond, pred)
        note = self._nan_note(cond, pred)
        if note:
            msg = f"{msg}; {note}"
        return PlanResult(
            method=method,
            status=status,
            feasible=feasible,
            plan=plan,
            objective=objective,
            costs=costs,
            iterations=iterations,
            converged=converged,
            cycle_detected=cycle,
            history=list(seen),
            trajectory=traj,
            conditions=cond,
            segments=segments,
            diagnosis=diag,
            message=msg,
            seconds=time.perf_counter() - t_start,
            mach_edges=tuple(float(e) for e in self.edges),
        )

    def plan_costs(self, plan: Plan, cond: SegmentConditions) -> dict:
        """Physical quantities and objective terms of ``plan`` on trajectory conditions ``cond``."""
        w = self.config.weights
        nat = float(self.angles[self.i_nat])
        flown = [s for s in range(self.S) if plan.flown(s)]
        ang = [nat] + [plan.angles_deg[s] for s in flown]
        change = float(np.sum(np.abs(np.diff(ang))))
        dev = [abs(plan.angles_deg[s] - nat) for s in flown]
        hold = float(sum(d * cond.duration[s] for d, s in zip(dev, flown, strict=True)))
        added = float(self.descent.vehicle.added_mass(plan.tau))
        q_open = float(cond.edge_q[plan.chute_index])
        e_nom = self.edges[self.i_chute_nom]
        c = {
            "added_mass_kg": added,
            "tau": plan.tau,
            "chute_mach": plan.chute_mach,
            "chute_q_pa": q_open,
            "chute_altitude_m": float(cond.edge_altitude[plan.chute_index]),
            "attitude_change_deg": change,
            "attitude_hold_deg_s": hold,
            "max_deviation_deg": float(max(dev) if dev else 0.0),
            "cost_tau": w.added_mass_per_kg * added,
            "cost_change": w.attitude_change_per_deg * change,
            "cost_hold": w.attitude_hold_per_deg_s * hold,
            "cost_chute": w.chute_load_per_pa * q_open
            + w.chute_mach_per_unit * max(plan.chute_mach - e_nom, 0.0),
        }
        c["cost_total"] = c["cost_tau"] + c["cost_change"] + c["cost_hold"] + c["cost_chute"]
        return c

    def segment_report(self, plan: Plan | None, cond: SegmentConditions, pred) -> list:
        """Per-segment samples and predictions at the plan's angle and tau (all candidates if no
        plan).
        """
        out = []
        cfg = self.config
        for s in range(self.S):
            v = cond.valid[s]
            rec = {
                "segment": s,
                "mach_range": [float(self.edges[s]), float(self.edges[s + 1])],
                "reached": bool(cond.reached[s]),
                "duration_s": float(cond.duration[s]),
                "samples": {
                    k: getattr(cond, k)[s, v].tolist()
                    for k in ("mach", "q_dyn", "temperature", "altitude", "time")
                },
            }
            if plan is not None:
                a, t = plan.angle_index[s], plan.tau_index
                rec.update(flown=plan.flown(s), alpha_deg=plan.angles_deg[s], tau=plan.tau)
                if v.any():
                    d = pred["delta"][s, v, a, t]  # (J, m)
                    sg = pred["sigma"][s, v, a, t]
                    sc = pred["score"][s, v, a, t]
                    tr = pred["trusted"][s, v, a]
                    j = int(np.nanargmax(sc)) if np.any(np.isfinite(sc)) else 0
                    rec.update(
                        rom_delta=d.tolist(),
                        rom_sigma=sg.tolist(),
                        score=sc.tolist(),
                        trusted=tr.tolist(),
                        worst_sample=j,
                        worst={
                            k: float(getattr(cond, k)[s, v][j])
                            for k in ("mach", "q_dyn", "temperature", "altitude", "time")
                        },
                        rom_delta_worst=d[j].tolist(),
                        rom_sigma_worst=sg[j].tolist(),
                        stable_with_margin=bool(
                            np.all(sc <= -cfg.margin) and (cfg.untrusted == "allow" or np.all(tr))
                        ),
                    )
            out.append(rec)
        return out

    # ------------------------------------------------------------------
    def compare(self, methods=METHODS) -> list:
        """Plan with each method; returns the :class:`PlanResult` list (see
        :func:`comparison_table`).
        """
        return [self.plan(m) for m in methods]


def comparison_table(results) -> list:
    """Rows like the paper's Table 4, with measured costs: one dict per method."""
    rows = []
    for r in results:
        row = {
            "method": r.method,
            "title": _METHOD_TITLES.get(r.method, r.method),
            "status": r.status,
            "feasible": bool(r.feasible),
            "iterations": r.iterations,
        }
        if r.plan is not None:
            c = r.costs
            row.update(
                cost=c["cost_total"],
                added_mass_kg=c["added_mass_kg"],
                tau=c["tau"],
                chute_mach=c["chute_mach"],
                chute_q_pa=c["chute_q_pa"],
                attitude_change_deg=c["attitude_change_deg"],
                max_deviation_deg=c["max_deviation_deg"],
                angles_deg=[
                    a if r.plan.flown(s) else None for s, a in enumerate(r.plan.angles_deg)
                ],
            )
        else:
            row.update(
                cost=None,
                binding_segments=r.diagnosis.binding_segments if r.diagnosis else [],
                reason=r.diagnosis.reason if r.diagnosis else r.status,
                explanation=r.diagnosis.message if r.diagnosis else r.message,
            )
        rows.append(row)
    return rows


def comparison_markdown(rows) -> str:
    """Markdown table of :func:`comparison_table` rows."""
    head = (
        "| Method | Feasible | Cost | Added mass (kg) | tau | Chute Mach | q at opening (Pa) | "
        "Attitude change (deg) | Angles per segment (deg) | Note "
        "|\n|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]

    def f(v, fmt):
        return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)

    for r in rows:
        if r.get("cost") is not None:
            angles = " / ".join("-" if a is None else f"{a:g}" for a in r["angles_deg"])
            note = r["status"] if r["status"] != "optimal" else ""
            lines.append(
                f"| {r['title']} | {'yes' if r['feasible'] else 'no'} | {f(r['cost'], '.1f')} | "
                f"{f(r['added_mass_kg'], '.1f')} | {f(r['tau'], 'g')} | {f(r['chute_mach'], 'g')} "
                "| "
                f"{f(r['chute_q_pa'], '.0f')} | {f(r['attitude_change_deg'], '.0f')} | {angles} | "
                f"{note} |"
            )
        else:
            note = f"{r.get('reason', '')}: binding segments {r.get('binding_segments', [])}"
            lines.append(f"| {r['title']} | no | - | - | - | - | - | - | - | {note} |")
    return "\n".join(lines)
