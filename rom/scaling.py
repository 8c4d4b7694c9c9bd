r"""Non-dimensional formulation of the generalized aerodynamic forces (GAFs).

One ROM per flight condition (Mach, angle of attack), or one ROM parametric in
them, serves every dynamic pressure and every thickness factor. This module
states why, and converts run records to and from the non-dimensional variables
the ROM families work in.

Derivation
----------
The generalized aerodynamic force of mode ``i`` is (Eq. 9 of the paper, vector
shapes)

.. math:: F_i(t) = \sum_f \phi_i(x_f) \cdot t_f(t)\, S_f ,

with mass-normalised shapes :math:`\phi_i` [1/sqrt(kg)], wall traction
:math:`t_f` [Pa] and face areas :math:`S_f` [m^2]; :math:`q_i` [sqrt(kg) m] is the
generalized coordinate, so that the physical displacement is
:math:`z(x, t) = \sum_i \phi_i(x) q_i(t)` (Eq. 6).

*Shape scale.* Write each shape as its scale times a unit shape,
:math:`\phi_i = s_i \psi_i` with :math:`s_i = \max_x |\phi_i(x)|` (the run
record's ``mode_scale``) and :math:`\max_x |\psi_i| = 1`. Then

.. math:: \frac{z}{L} = \sum_i \psi_i\, \eta_i, \qquad
          \eta_i = \frac{s_i q_i}{L}

is the surface motion in units of the reference length :math:`L`: a
dimensionless modal displacement.

*Aerodynamic similarity.* For a body of fixed shape, the traction over the
free-stream dynamic pressure, :math:`c_f = t_f / q_\infty`, depends only on the
history of the non-dimensional surface motion :math:`z/L` against the reduced
time :math:`s = t V / L`, on the Mach number, the flow direction (angle of
attack, sideslip) and, for viscous flow, the Reynolds number
:math:`Re = \rho V L / \mu`. Substituting in Eq. 9,

.. math:: F_i = q_\infty S_\mathrm{ref}\, s_i\, C_i(s), \qquad
          C_i = \frac{1}{S_\mathrm{ref}} \sum_f \psi_i(x_f)\cdot c_f\, S_f ,

where the GAF coefficient :math:`C_i` is a causal functional of
:math:`\eta(s' \le s)` for given (Mach, alpha, Re) and unit shapes :math:`\psi`.
Equivalently, with :math:`\eta` as generalized coordinate the generalized force
is :math:`\tilde F_i = F_i\, \partial q_i / \partial \eta_i = F_i L / s_i` and
:math:`C_i = \tilde F_i / (q_\infty S_\mathrm{ref} L_\mathrm{ref})`, the form in
the design notes. Inputs of the ROM are :math:`\eta(s)` and its reduced-time
derivative :math:`\eta' = d\eta/ds = s_i \dot q_i / V`; its output is
:math:`C(s)`, static (mean) part included.

*Thickness factor.* ``scale_thickness(model, tau)`` multiplies mass by tau and
stiffness by tau^3, so mass-normalised shapes become :math:`\phi_i/\sqrt{\tau}`:
:math:`s_i \to s_i/\sqrt\tau` while :math:`\psi_i` is unchanged. With the
per-mode shape scale of the model actually used, :math:`\eta` and :math:`C`
are the same functions of the physical motion, so tau drops out of the
aerodynamics. (Had we used :math:`q_i` itself as input, a ROM trained at one
tau would be wrong at another by factors of :math:`\sqrt\tau`.) A shape change
(FE re-analysis of a thickened shell) changes :math:`\psi` and is *not* covered
by this scaling.

*Dynamic pressure.* At fixed Mach and temperature, :math:`q_\infty` changes only
the density; with :math:`V` fixed, reduced time and :math:`C` are unchanged
(inviscid flow, or Reynolds effects neglected). Dynamic pressure and thickness
therefore enter only through the structural equations (Eq. 8):

.. math:: \ddot q_i + 2\zeta_i\omega_i \dot q_i + \omega_i^2 q_i
          = q_\infty S_\mathrm{ref}\, s_i\, C_i[\eta],

i.e. through the reduced frequencies :math:`k_i = \omega_i L / V \propto \tau`
and the mass-ratio-like numbers :math:`\mu_i = q_\infty S_\mathrm{ref}
s_i^2 L / V^2 = \rho S_\mathrm{ref} L s_i^2 / 2 \propto \rho/\tau`.

*What breaks it.* Viscous runs at two dynamic pressures have different Reynolds
numbers; :func:`scaling_collapse` measures how far two runs with the same
:math:`\eta(s)` are from the same :math:`C(s)` (the lead runs it against the
full solver; here it is tested on a dimensional synthetic system).

Conventions
-----------
Reduced time starts at 0 at the first sample of a run. Sequences must be
uniformly sampled (the coupling loop records every physical step).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from fsi_core.cfd.gas import AIR, FlightCondition, GasModel
from fsi_core.config import ConfigError, check_array
from fsi_core.structure.modal import mode_scale  # the one definition (re-exported)

__all__ = [
    "AeroSequence",
    "GAMMA_AIR",
    "R_AIR",
    "flight_reference",
    "mode_scale",
    "nondimensionalise",
    "gaf_from_coefficients",
    "dimensional_statespace",
    "sequence_from_record",
    "sequences_from",
    "scaling_collapse",
    "group_by_condition",
]

log = logging.getLogger(__name__)

#: Air (re-exported): the CFD's gas, defined once in :mod:`fsi_core.cfd.gas`.
GAMMA_AIR, R_AIR = AIR.gamma, AIR.gas_constant

#: Relative tolerance on the uniformity of a record's time axis.
UNIFORM_DT_RTOL = 1e-6


def flight_reference(
    mach,
    q_dyn,
    temperature,
    *,
    length: float,
    area: float,
    gas: GasModel = AIR,
) -> dict:
    """Reference quantities of an ideal-gas free stream (inputs broadcast).

    The run record's ``reference`` dict (q_dyn, velocity, density, pressure,
    temperature, mach, length, area) of the flight condition
    :class:`fsi_core.cfd.gas.FlightCondition` ``(mach, q_dyn, temperature)`` in
    ``gas`` (default air, the CFD's): exactly what the full solver records
    (:meth:`fsi_core.cfd.gas.FreeStream.reference`), ``V = M sqrt(gamma R T)``,
    ``rho = 2 q / V^2``, ``p = rho R T``.
    """
    if not (length > 0 and area > 0):
        raise ConfigError(f"reference length = {length!r}, area = {area!r}: must be > 0")
    arrs = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (mach, q_dyn, temperature)))
    refs = []
    for m, q, t in zip(*(a.ravel() for a in arrs), strict=True):
        fc = FlightCondition(mach=float(m), q_dyn=float(q), temperature=float(t))
        refs.append(fc.freestream(gas).reference(length, area))
    shape = arrs[0].shape
    out = {}
    for k in ("q_dyn", "velocity", "density", "pressure", "temperature", "mach"):
        v = np.array([r[k] for r in refs], dtype=float).reshape(shape)
        out[k] = float(v) if v.ndim == 0 else v
    out["length"], out["area"] = float(length), float(area)
    return out


def nondimensionalise(q, qdot, gaf, *, mode_scale, q_dyn, velocity, length, area):
    """Dimensional modal histories -> (eta, eta', C).

    ``eta = s q / L``, ``eta' = d eta / ds = s qdot / V``,
    ``C = F / (q_dyn S s)``; ``gaf`` may be None.
    """
    s = np.asarray(mode_scale, dtype=float)
    eta = np.asarray(q, dtype=float) * s / length
    eta_dot = np.asarray(qdot, dtype=float) * s / velocity
    coeff = None if gaf is None else np.asarray(gaf, dtype=float) / (q_dyn * area * s)
    return eta, eta_dot, coeff


def gaf_from_coefficients(coeff, *, mode_scale, q_dyn, area):
    """Inverse of the output scaling: ``F = q_dyn S s C`` (broadcasts)."""
    return np.asarray(coeff) * (np.asarray(q_dyn)[..., None] * area * np.asarray(mode_scale))


def dimensional_statespace(nd: dict, *, velocity: float, length: float, area: float, mode_scale,
                           meta: dict | None = None):
    """A reduced-time, non-dimensional linear GAF model as a dimensional AeroStateSpace.

    ``nd`` holds ``A, B, C, D0, D1, D2`` of ``C(p) = D0 eta + D1 p eta + D2 p^2 eta
    + C (p I - A)^-1 B eta`` in the ROM's variables (``eta = s q / L``,
    ``C = F / (q_dyn S s)``, ``p = d / d(t V / L)``). With ``Sd = diag(S s_i)``,
    ``Lqi = diag(s_j / L)`` and ``r = V / L`` the GAF per unit q per unit modal
    coordinate in physical time at ``velocity`` is
    ``A r, B Lqi r, Sd C, Sd D0 Lqi, Sd D1 Lqi / r, Sd D2 Lqi / r^2``
    (the inverse of ``rom.linear_aero``'s non-dimensional form).
    """
    from fsi_core.analysis.statespace import AeroStateSpace

    s = np.asarray(mode_scale, dtype=float).ravel()
    for name, v in (("velocity", velocity), ("length", length), ("area", area)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ConfigError(f"{name} = {v!r}: must be > 0")
    Sd = np.diag(float(area) * s)
    Lqi = np.diag(s / float(length))
    r = float(velocity) / float(length)
    m = s.size
    A = np.asarray(nd.get("A", np.zeros((0, 0))), dtype=float)
    nx = A.shape[0] if A.size else 0
    B = np.asarray(nd.get("B", np.zeros((0, m))), dtype=float).reshape(nx, m)
    C = np.asarray(nd.get("C", np.zeros((m, 0))), dtype=float).reshape(m, nx)
    D = [np.asarray(nd.get(k, np.zeros((m, m))), dtype=float) for k in ("D0", "D1", "D2")]
    info = {"velocity": float(velocity)}
    info.update(meta or {})
    return AeroStateSpace(A=r * A if nx else np.zeros((0, 0)), B=r * B @ Lqi, C=Sd @ C,
                          D0=Sd @ D[0] @ Lqi, D1=Sd @ D[1] @ Lqi / r,
                          D2=Sd @ D[2] @ Lqi / r**2, meta=info)


@dataclass(frozen=True, eq=False)
class AeroSequence:
    """One run in the ROM's non-dimensional variables.

    Attributes
    ----------
    s : (nt,) ndarray
        Reduced time ``(t - t_0) V / L``, uniformly spaced.
    eta, eta_dot : (nt, m) ndarray
        Non-dimensional modal displacement ``s_i q_i / L`` and its reduced-time
        derivative ``s_i qdot_i / V``.
    coeff : (nt, m) ndarray or None
        GAF coefficient ``F_i / (q_dyn S_ref s_i)`` (None for a pure input).
    mach, alpha_deg, beta_deg : float
        Flight condition.
    q_dyn, velocity, length, area : float
        Reference quantities, to convert predictions back to GAFs.
    mode_scale : (m,) ndarray
        ``s_i`` of the model used in the run [1/sqrt(kg)].
    run_id, kind : str
        Provenance.
    """

    s: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray
    coeff: np.ndarray | None
    mach: float
    alpha_deg: float
    q_dyn: float
    velocity: float
    length: float
    area: float
    mode_scale: np.ndarray
    beta_deg: float = 0.0
    temperature: float = float("nan")
    run_id: str = ""
    kind: str = "other"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        s = check_array(f"run {self.run_id!r}: s", self.s, shape=(None,))
        nt = s.shape[0]
        if nt < 2:
            raise ConfigError(f"run {self.run_id!r}: needs at least 2 samples, got {nt}")
        eta = check_array(f"run {self.run_id!r}: eta", self.eta, shape=(nt, None))
        m = eta.shape[1]
        etad = check_array(f"run {self.run_id!r}: eta_dot", self.eta_dot, shape=(nt, m))
        coeff = (
            None
            if self.coeff is None
            else check_array(f"run {self.run_id!r}: coeff", self.coeff, shape=(nt, m))
        )
        ms = check_array(
            f"run {self.run_id!r}: mode_scale", np.atleast_1d(self.mode_scale), shape=(m,)
        )
        ds = np.diff(s)
        if not (ds[0] > 0 and np.allclose(ds, ds[0], rtol=UNIFORM_DT_RTOL, atol=0.0)):
            raise ConfigError(
                f"run {self.run_id!r}: time axis is not uniformly increasing "
                f"(reduced steps from {ds.min()!r} to {ds.max()!r})"
            )
        for name in ("mach", "alpha_deg", "q_dyn", "velocity", "length", "area"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or (name != "alpha_deg" and v <= 0):
                raise ConfigError(f"run {self.run_id!r}: {name} = {v!r} is invalid")
        set_ = object.__setattr__
        for k, v in (
            ("s", s),
            ("eta", eta),
            ("eta_dot", etad),
            ("coeff", coeff),
            ("mode_scale", ms),
        ):
            set_(self, k, v)

    @property
    def n_modes(self) -> int:
        return self.eta.shape[1]

    @property
    def n_samples(self) -> int:
        return self.s.shape[0]

    @property
    def ds(self) -> float:
        """Reduced time step."""
        return float((self.s[-1] - self.s[0]) / (self.s.shape[0] - 1))

    @property
    def condition(self) -> tuple[float, float]:
        return (float(self.mach), float(self.alpha_deg))

    def gaf(self, coeff=None) -> np.ndarray:
        """Dimensional GAF ``q_dyn S s C`` of ``coeff`` (default: this run's own)."""
        c = self.coeff if coeff is None else coeff
        return gaf_from_coefficients(
            c, mode_scale=self.mode_scale, q_dyn=self.q_dyn, area=self.area
        )


def _get(d: dict, key: str, where: str, run_id: str):
    if not isinstance(d, dict) or key not in d:
        raise ConfigError(
            f"run {run_id!r}: {where} has no {key!r} (needed by the ROM; see the Interfaces "
            "documentation)"
        )
    return d[key]


def sequence_from_record(rec, *, require_gaf: bool = True) -> AeroSequence:
    """Non-dimensional sequence of one :class:`fsi_core.coupling.record.RunRecord`.

    Uses histories ``t``, ``q``, ``qdot``, ``gaf``; config ``flight``
    (``mach``, ``alpha_deg``, ``beta_deg``, ``temperature``); summary
    ``reference`` (``q_dyn``, ``velocity``, ``length``, ``area``) and
    ``mode_scale``. Missing entries raise :class:`ConfigError` naming the run
    and the key.
    """
    rid = str(rec.run_id)
    h = rec.histories
    for k in ("t", "q", "qdot") + (("gaf",) if require_gaf else ()):
        if k not in h:
            raise ConfigError(f"run {rid!r}: history {k!r} is missing (have {sorted(h)})")
    flight = _get(rec.config, "flight", "config", rid)
    ref = _get(rec.summary, "reference", "summary", rid)
    ms = _get(rec.summary, "mode_scale", "summary", rid)
    t = check_array(f"run {rid!r}: t", h["t"], shape=(None,))
    q = check_array(f"run {rid!r}: q", h["q"], shape=(t.shape[0], None))
    qdot = check_array(f"run {rid!r}: qdot", h["qdot"], shape=q.shape)
    gaf = check_array(f"run {rid!r}: gaf", h["gaf"], shape=q.shape) if "gaf" in h else None
    ms = check_array(f"run {rid!r}: summary.mode_scale", np.atleast_1d(ms), shape=(q.shape[1],))
    if np.any(ms <= 0):
        raise ConfigError(f"run {rid!r}: summary.mode_scale = {ms.tolist()} must be > 0")
    q_dyn = float(_get(ref, "q_dyn", "summary.reference", rid))
    vel = float(_get(ref, "velocity", "summary.reference", rid))
    length = float(_get(ref, "length", "summary.reference", rid))
    area = float(_get(ref, "area", "summary.reference", rid))
    eta, etad, coeff = nondimensionalise(
        q, qdot, gaf, mode_scale=ms, q_dyn=q_dyn, velocity=vel, length=length, area=area
    )
    return AeroSequence(
        s=(t - t[0]) * vel / length,
        eta=eta,
        eta_dot=etad,
        coeff=coeff,
        mach=float(_get(flight, "mach", "config.flight", rid)),
        alpha_deg=float(_get(flight, "alpha_deg", "config.flight", rid)),
        beta_deg=float(flight.get("beta_deg", 0.0) or 0.0),
        temperature=float(flight.get("temperature", float("nan"))),
        q_dyn=q_dyn,
        velocity=vel,
        length=length,
        area=area,
        mode_scale=ms,
        run_id=rid,
        kind=str(rec.kind),
        meta={"tau": (rec.config.get("structure") or {}).get("tau")},
    )


def _is_dataset(obj) -> bool:
    return hasattr(obj, "runs") and hasattr(obj, "record") and not isinstance(obj, (list, tuple))


def sequences_from(
    source,
    *,
    kinds: Iterable[str] | None = None,
    statuses: Iterable[str] = ("completed",),
    require_gaf: bool = True,
    run_ids: Iterable[str] | None = None,
) -> list[AeroSequence]:
    """Collect :class:`AeroSequence` objects from any supported source.

    Parameters
    ----------
    source
        A :class:`RunRecord`, an :class:`AeroSequence`, a list of either, a
        ``data.Dataset`` (anything with ``runs`` (DataFrame) and
        ``record(run_id)``), or the path of a dataset folder.
    kinds : iterable of str, optional
        Keep only runs of these kinds (e.g. ``("forced_motion",)``); None keeps all.
    statuses : iterable of str
        Keep only runs with these statuses (a diverged run's GAFs past the
        blow-up are not aerodynamics).
    require_gaf : bool
        Refuse records without a ``gaf`` history.
    run_ids : iterable of str, optional
        Keep only these runs (dataset sources: read only these records).
    """
    kinds = None if kinds is None else set(kinds)
    statuses = set(statuses)
    ids = None if run_ids is None else set(map(str, run_ids))
    if isinstance(source, (str, Path)):
        from data import Dataset  # rom sits above data in the layering

        source = Dataset(source)
    if _is_dataset(source):
        table = source.runs
        rows = table
        if kinds is not None:
            rows = rows[rows["kind"].isin(sorted(kinds))]
        rows = rows[rows["status"].isin(sorted(statuses))]
        if ids is not None:
            rows = rows[rows["run_id"].astype(str).isin(sorted(ids))]
        recs = [source.record(rid) for rid in rows["run_id"]]
        return [sequence_from_record(r, require_gaf=require_gaf) for r in recs]
    items = source if isinstance(source, (list, tuple)) else [source]
    out = []
    for it in items:
        if isinstance(it, AeroSequence):
            if (kinds is None or it.kind in kinds) and (ids is None or it.run_id in ids):
                if require_gaf and it.coeff is None:
                    raise ConfigError(f"run {it.run_id!r}: sequence has no GAF coefficients")
                out.append(it)
            continue
        if not (hasattr(it, "histories") and hasattr(it, "config") and hasattr(it, "summary")):
            raise ConfigError(
                f"cannot read ROM training data from {type(it).__name__!r}: expected "
                "RunRecord, AeroSequence, data.Dataset or a dataset path"
            )
        if kinds is not None and it.kind not in kinds:
            continue
        if ids is not None and str(it.run_id) not in ids:
            continue
        if it.status not in statuses:
            log.info("skipping run %s with status %s", it.run_id, it.status)
            continue
        out.append(sequence_from_record(it, require_gaf=require_gaf))
    return out


#: Conditions closer than these (Mach, degrees) are the same condition.
CONDITION_TOL = (1e-6, 1e-4)


def group_by_condition(seqs: list[AeroSequence]) -> tuple[np.ndarray, list[list[int]]]:
    """Group sequences by (Mach, alpha). Returns conditions (n_cond, 2) and index lists."""
    conds: list[tuple[float, float]] = []
    groups: list[list[int]] = []
    for i, sq in enumerate(seqs):
        for j, (m, a) in enumerate(conds):
            if abs(sq.mach - m) <= CONDITION_TOL[0] and abs(sq.alpha_deg - a) <= CONDITION_TOL[1]:
                groups[j].append(i)
                break
        else:
            conds.append(sq.condition)
            groups.append([i])
    return np.array(conds, dtype=float).reshape(-1, 2), groups


def scaling_collapse(seq_a: AeroSequence, seq_b: AeroSequence) -> dict:
    """How well two runs at one (Mach, alpha) collapse onto one non-dimensional system.

    The runs must share the non-dimensional input (same ``eta(s)``, e.g. the
    same forced motion scaled to each run's shape scale and velocity); their
    coefficients are compared on ``a``'s reduced-time grid (``b`` linearly
    interpolated). Returns ``{"eta_mismatch", "coeff_nrmse", "mean_offset"}``:
    relative input mismatch, NRMSE of ``C_b`` against ``C_a`` (normalised by
    the standard deviation of ``C_a`` per mode, averaged over modes) and the
    relative difference of the mean (static) parts.
    """
    if seq_a.n_modes != seq_b.n_modes:
        raise ConfigError(f"runs {seq_a.run_id!r} and {seq_b.run_id!r} have different mode counts")
    s = seq_a.s[seq_a.s <= seq_b.s[-1]]
    n = s.shape[0]

    def on_a(x):
        return np.column_stack([np.interp(s, seq_b.s, x[:, j]) for j in range(x.shape[1])])

    eb, cb = on_a(seq_b.eta), on_a(seq_b.coeff)
    ea, ca = seq_a.eta[:n], seq_a.coeff[:n]
    eta_mis = float(np.linalg.norm(eb - ea) / max(np.linalg.norm(ea), 1e-300))
    sd = ca.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    nrmse = float(np.mean(np.sqrt(np.mean((cb - ca) ** 2, axis=0)) / sd))
    mean_a = ca.mean(axis=0)
    off = float(np.max(np.abs(cb.mean(axis=0) - mean_a) / np.maximum(np.abs(mean_a), sd)))
    return {"eta_mismatch": eta_mis, "coeff_nrmse": nrmse, "mean_offset": off}
