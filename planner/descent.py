"""Point-mass descent of a fairing half-shell after separation.

Equations of motion
-------------------
A point mass over a spherical, non-rotating Earth, flying in a vertical plane
under gravity and aerodynamic drag only (no lift: the planner prescribes the
attitude, and the half-shell's lift is left out of this model), with state
``(h, V, gamma, x)`` = altitude, airspeed, flight-path angle (positive up) and
downrange ground distance (Vinh, Busemann & Culp, *Hypersonic and Planetary
Entry Flight Mechanics*, 1980, eqs. 2.12 with zero lift, thrust and rotation)::

    dh/dt     = V sin(gamma)
    dV/dt     = -D/m - g(h) sin(gamma)
    dgamma/dt = -(g(h)/V - V/(R + h)) cos(gamma)
    dx/dt     = V cos(gamma) R / (R + h)

with drag ``D = q_dyn Cd(alpha, Mach) S_ref``, ``q_dyn = rho V^2 / 2``, Mach
``V / a(h)``, and gravity ``g(h) = g0 (R/(R+h))^2`` (USSA76 eq. 17) or constant.
Atmosphere: the U.S. Standard Atmosphere 1976 (:mod:`planner.atmosphere`).

The attitude follows the plan's Mach band (edges ``e_0 > e_1 > ... > e_S``, the
paper's 0.85 -> 0.2), cut into segments with one angle each; outside the band
the body flies its natural attitude. The schedule is *sequential*, as a
controller would fly it: segment s starts when the Mach number first falls
below ``e_s`` and lasts until it falls below ``e_(s+1)``, even if the Mach
number rises in between (a lower-drag angle can make the body speed up); this
hysteresis avoids chattering at an edge. The sequence restarts only if the
body climbs back above the band (Mach > ``e_0 (1 + band_reset_hysteresis)``).
The integration is split into phases at every such switch (terminal
``solve_ivp`` events), so the piecewise-constant drag never sits inside one
adaptive step; each edge passage is located exactly and recorded. Other
events: ground, chute opening (when the sequence passes the chute's edge, or a
Mach reached while slowing down), a stopping Mach, the top of the atmosphere
model.

Defaults of :class:`Vehicle` (where they come from)
----------------------------------------------------
The vehicle is the half-shell the rest of the tool analyses: the FE fairing
of :mod:`fsi_core.cases.fairing.structure` at its defaults (paper Sect. 3.1
geometry: shell radius 1.5 m, length 9 m with a 5 m cylindrical shell; skins
and stiffeners of :class:`~fsi_core.cases.fairing.structure.FairingStructure`).
Its mass from the exact geometry
(:func:`fsi_core.cases.fairing.structure.analytic_mass`) is ``mass_kg = 2057.6 kg``
(FE model: 2057.2 kg, ``benchmarks/results/fairing_modes.json``), of which
the skins (conical head 610.7 kg + cylindrical shell 1313.6 kg,
``shell_mass_kg = 1924.3 kg``) scale with the thickness factor ``tau``; the
ring frames and edge longerons (133 kg) do not. Thickening the shell by
``tau`` adds ``shell_mass_kg * (tau^p - 1)`` with ``p =
mass_thickness_exponent = 1`` (mass proportional to skin thickness): 961.9 kg
at ``tau = 1.5``, against 961.5 kg from the FE re-analysis of the thickened
skin (``thickness_reanalysis``; the stiffeners' centroid offsets move with
the skin). The paper's text says "quadratic", i.e. p = 2, if you want that.
(``fsi_core.structure.thickness.scale_thickness``, the dynamic shortcut the
full solver uses by default, scales the *whole* modal mass by tau, i.e.
implies 1028.6 kg at 1.5: a statement about the modal model, not about the
hardware added.) For another structure use :meth:`Vehicle.from_structure`
(or :meth:`Vehicle.from_record` for the structure of a run record), which
recomputes both numbers; :data:`FAIRING_MASS_KG` and
:data:`FAIRING_SKIN_MASS_KG` are checked against it by the tests.

The reference area default is the base circle ``pi * 1.5^2 = 7.07 m^2``, the
usual launch-vehicle convention; it must be the area with which ``Cd`` was
made non-dimensional, so a drag model that knows its reference area
(:meth:`DragModel.from_dataset` reads it from the run records) takes
precedence.

The default separation state (110 km, 2000 m/s, +20 deg) is a typical fairing
jettison point of a small/medium launcher, above the sensible atmosphere.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from fsi_core.config import Config, ConfigError, check_array, in_range, nonnegative, positive

from .atmosphere import G0, R0, StandardAtmosphere1976

__all__ = [
    "Vehicle",
    "InitialState",
    "DescentConfig",
    "DragModel",
    "AttitudeSchedule",
    "Crossing",
    "Trajectory",
    "SegmentConditions",
    "fly",
    "DEFAULT_REFERENCE_AREA",
    "FAIRING_MASS_KG",
    "FAIRING_SKIN_MASS_KG",
    "mach_region",
]

log = logging.getLogger(__name__)

DEFAULT_REFERENCE_AREA = math.pi * 1.5**2  # m^2, base circle of the 3 m fairing (Sect. 3.1)
#: Mass of the default FE fairing half-shell (analytic_mass of FairingStructure()), kg.
FAIRING_MASS_KG = 2057.6
#: Its skin mass (conical head + cylindrical shell), the part that scales with tau, kg.
FAIRING_SKIN_MASS_KG = 1924.3


def _positive_or_none(v):
    return None if v is None else positive(v)


@dataclass(frozen=True)
class Vehicle(Config):
    """The falling half-shell: mass, thickness-dependent added mass, reference area, attitude.

    Parameters
    ----------
    mass_kg : float
        Mass of the half-shell at nominal thickness (tau = 1), kg (default: the
        FE fairing, :data:`FAIRING_MASS_KG`; module docstring).
    shell_mass_kg : float
        Part of ``mass_kg`` that scales with shell thickness, kg (default: the
        FE fairing's skins, :data:`FAIRING_SKIN_MASS_KG`).
    mass_thickness_exponent : float
        Added mass = ``shell_mass_kg * (tau**p - 1)``.
    reference_area_m2 : float or None
        Area that non-dimensionalises Cd; None = the drag model's own reference
        area, else :data:`DEFAULT_REFERENCE_AREA`.
    natural_alpha_deg : float
        Attitude the half-shell flies without control (outside the plan's band
        and whenever the plan keeps it), deg. 90 deg = broadside, convex side
        into the wind (the flow direction d = (cos a, sin a, 0) meets the convex side), the
        high-drag trim of a bluff
        half-shell; an assumption - set it from your own data.
    """

    mass_kg: float = field(default=FAIRING_MASS_KG, metadata={"check": positive})
    shell_mass_kg: float = field(default=FAIRING_SKIN_MASS_KG, metadata={"check": nonnegative})
    mass_thickness_exponent: float = field(default=1.0, metadata={"check": positive})
    reference_area_m2: float | None = field(default=None, metadata={"check": _positive_or_none})
    natural_alpha_deg: float = field(default=90.0, metadata={"check": in_range(-180.0, 180.0)})

    def check(self):
        if self.shell_mass_kg > self.mass_kg:
            raise ConfigError(
                f"Vehicle.shell_mass_kg = {self.shell_mass_kg!r}: exceeds mass_kg = "
                f"{self.mass_kg!r}"
            )

    def added_mass(self, tau):
        """Added shell mass (kg) for thickness factor(s) ``tau``."""
        tau = np.asarray(tau, dtype=float)
        if np.any(~np.isfinite(tau)) or np.any(tau <= 0):
            raise ConfigError(f"tau = {tau!r}: must be finite and > 0")
        return self.shell_mass_kg * (tau**self.mass_thickness_exponent - 1.0)

    def mass(self, tau=1.0) -> float:
        """Total mass (kg) at thickness factor ``tau``."""
        return float(self.mass_kg + self.added_mass(tau))

    @classmethod
    def from_structure(cls, structure=None, **overrides) -> "Vehicle":
        """The vehicle of a fairing structure: its mass and the skin mass that scales with tau.

        Parameters
        ----------
        structure : fsi_core.cases.fairing.structure.FairingStructure or dict, optional
            The structure (its ``tau`` is ignored: the masses are those at
            tau = 1); a dict is read as the ``structure.model`` section of a
            fairing run config. Default: ``FairingStructure()``.
        **overrides
            Other :class:`Vehicle` fields (``natural_alpha_deg``,
            ``reference_area_m2``, ...).

        ``mass_kg`` is the total of
        :func:`fsi_core.cases.fairing.structure.analytic_mass` (skins from the exact
        surface areas, stiffeners from their centroid curves) and
        ``shell_mass_kg`` its skin part (the regions of
        ``fsi_core.cases.fairing.geometry.REGIONS``), with ``p = 1``.
        """
        from fsi_core.cases.fairing.structure import FairingStructure, analytic_mass
        from fsi_core.cases.fairing.geometry import REGIONS

        if structure is None:
            structure = FairingStructure()
        elif isinstance(structure, dict):
            model = {k: v for k, v in structure.items() if k not in ("tau", "n_modes")}
            structure = FairingStructure.from_dict({**model, "tau": 1.0}, name="structure.model")
        elif not isinstance(structure, FairingStructure):
            raise ConfigError(
                f"Vehicle.from_structure: structure must be a FairingStructure or a dict, "
                f"got {type(structure).__name__}"
            )
        m = analytic_mass(structure.replace(tau=1.0))
        fields = {
            "mass_kg": float(m["total"]),
            "shell_mass_kg": float(sum(m[r] for r in REGIONS)),
            "mass_thickness_exponent": 1.0,
        }
        fields.update(overrides)
        return cls(**fields)

    @classmethod
    def from_record(cls, record, **overrides) -> "Vehicle":
        """:meth:`from_structure` of a fairing run record's ``structure.model`` config section."""
        st = (getattr(record, "config", None) or {}).get("structure") or {}
        if "model" not in st:
            raise ConfigError(
                f"Vehicle.from_record: run {getattr(record, 'run_id', '?')!r} has no "
                "structure.model section (not a fairing run?)"
            )
        return cls.from_structure(dict(st["model"]), **overrides)


@dataclass(frozen=True)
class InitialState(Config):
    """State at separation.

    Parameters
    ----------
    altitude_m : float
        Geometric altitude, m.
    speed_m_s : float
        Airspeed, m/s (> 0).
    flight_path_angle_deg : float
        Angle of the velocity above the local horizontal, deg (positive = climbing).
    """

    altitude_m: float = field(default=110000.0, metadata={"check": in_range(-5000.0, 1.0e6)})
    speed_m_s: float = field(default=2000.0, metadata={"check": positive})
    flight_path_angle_deg: float = field(default=20.0, metadata={"check": in_range(-90.0, 90.0)})


@dataclass(frozen=True)
class DescentConfig(Config):
    """Everything the descent integration needs besides drag and attitude.

    Parameters
    ----------
    vehicle, initial : Vehicle, InitialState
    gravity : {"inverse_square", "constant"}
        ``g0 (R/(R+h))^2`` (USSA76 eq. 17) or ``g0``.
    curvature : bool
        Keep the ``V/(R+h)`` term of the flight-path-angle equation (round Earth).
    earth_radius_m : float
        R in the equations (USSA76's r0 by default, for one consistent gravity field).
    ground_altitude_m : float
        The ground event fires here.
    t_max_s : float
        Integration stops (end reason ``"t_max"``) at this time.
    rtol, atol_scale : float
        ``solve_ivp`` tolerances; absolute tolerances are ``atol_scale`` times
        (1 m, 1 m/s, 1 rad, 1 m).
    max_phases : int
        Bound on the number of schedule phases.
    band_reset_hysteresis : float
        The schedule restarts when Mach exceeds ``e_0 (1 + band_reset_hysteresis)``.
    """

    vehicle: Vehicle = field(default_factory=Vehicle)
    initial: InitialState = field(default_factory=InitialState)
    gravity: str = field(default="inverse_square")
    curvature: bool = True
    earth_radius_m: float = field(default=R0, metadata={"check": positive})
    ground_altitude_m: float = field(default=0.0, metadata={"check": in_range(-5000.0, 1.0e5)})
    t_max_s: float = field(default=7200.0, metadata={"check": positive})
    rtol: float = field(default=1e-8, metadata={"check": in_range(1e-13, 1e-2)})
    atol_scale: float = field(default=1e-6, metadata={"check": positive})
    max_phases: int = field(default=1000, metadata={"check": positive})
    band_reset_hysteresis: float = field(default=0.02, metadata={"check": in_range(0.0, 1.0)})

    def check(self):
        if self.gravity not in ("inverse_square", "constant"):
            raise ConfigError(
                f"DescentConfig.gravity = {self.gravity!r}: must be one of ['inverse_square', "
                "'constant']"
            )
        if self.initial.altitude_m <= self.ground_altitude_m:
            raise ConfigError(
                f"DescentConfig.initial.altitude_m = {self.initial.altitude_m!r}: "
                f"must be above ground_altitude_m = {self.ground_altitude_m!r}"
            )


# ---------------------------------------------------------------------------
# Drag model
# ---------------------------------------------------------------------------


class DragModel:
    """Drag coefficient against angle of attack (and Mach), interpolated linearly.

    The data are "Mach levels": at each Mach a set of (alpha, Cd) points. At a
    query ``(alpha, M)`` each level is interpolated linearly in alpha, then the
    levels linearly in Mach; on a complete grid this is bilinear interpolation.
    Levels with different alpha sets (an incomplete sweep) still work: only the
    levels whose alpha range covers the query angle take part in the Mach
    interpolation (a level measured at 0 deg alone says nothing about 90 deg),
    unless none does, when all levels are used with their edge values. Outside
    the data the value is held at the nearest edge (no extrapolation) and
    :meth:`extrapolated` says so.

    Parameters
    ----------
    alpha_deg : array_like, (n_alpha,)
        Angles of attack, deg.
    cd : array_like, (n_alpha,) or (n_mach, n_alpha)
        Drag coefficients (``cd`` of the runs table, referenced to ``reference_area``).
    mach : array_like, (n_mach,), optional
        Mach levels of the rows of ``cd``; without it Cd depends on alpha only.
    reference_area : float, optional
        Area (m^2) that non-dimensionalised ``cd``.
    source : str
        Where the data came from (reported).
    """

    def __init__(
        self,
        alpha_deg,
        cd,
        mach=None,
        *,
        reference_area: float | None = None,
        source: str = "arrays",
    ):
        alpha = check_array("DragModel.alpha_deg", alpha_deg, shape=(None,))
        if mach is None:
            cd_arr = check_array("DragModel.cd", cd, shape=(alpha.size,))[None, :]
            mach_arr = np.array([np.nan])
        else:
            mach_arr = check_array("DragModel.mach", mach, shape=(None,))
            cd_arr = check_array("DragModel.cd", cd, shape=(mach_arr.size, alpha.size))
        levels = [(m, alpha, row) for m, row in zip(mach_arr, cd_arr, strict=True)]
        self._init_levels(
            levels, mach_dependent=mach is not None, reference_area=reference_area, source=source
        )

    def _init_levels(self, levels, *, mach_dependent, reference_area, source):
        if reference_area is not None and not (
            math.isfinite(reference_area) and reference_area > 0
        ):
            raise ConfigError(f"DragModel.reference_area = {reference_area!r}: must be > 0")
        clean = []
        for m, a, c in levels:
            a = np.asarray(a, dtype=float)
            c = np.asarray(c, dtype=float)
            if a.size == 0:
                continue
            if np.any(c <= 0):
                raise ConfigError(
                    f"DragModel.cd: non-positive drag coefficient {c[c <= 0][0]!r}"
                    + ("" if not mach_dependent else f" at Mach {m!r}")
                )
            order = np.argsort(a)
            a, c = a[order], c[order]
            if np.any(np.diff(a) <= 0):
                raise ConfigError(
                    f"DragModel.alpha_deg: repeated angle {a[np.argmax(np.diff(a) <= 0)]!r}"
                    + ("" if not mach_dependent else f" at Mach {m!r}")
                )
            clean.append((float(m), a, c))
        if not clean:
            raise ConfigError("DragModel: no drag data")
        if mach_dependent:
            clean.sort(key=lambda r: r[0])
            ms = np.array([r[0] for r in clean])
            if np.any(np.diff(ms) <= 0):
                raise ConfigError(
                    f"DragModel.mach: repeated Mach level {ms[np.argmax(np.diff(ms) <= 0)]!r}"
                )
        self._levels = clean
        self.mach_dependent = bool(mach_dependent) and len(clean) > 1
        self.mach_levels = np.array([r[0] for r in clean]) if mach_dependent else np.array([])
        all_alpha = np.concatenate([r[1] for r in clean])
        self.alpha_range = (float(all_alpha.min()), float(all_alpha.max()))
        self.mach_range = (
            (float(self.mach_levels.min()), float(self.mach_levels.max()))
            if mach_dependent
            else (None, None)
        )
        self.reference_area = None if reference_area is None else float(reference_area)
        self.source = source

    # -- constructors ------------------------------------------------------
    @classmethod
    def from_points(
        cls,
        alpha_deg,
        cd,
        mach=None,
        *,
        reference_area=None,
        source="points",
        mach_decimals: int = 6,
    ):
        """From scattered points (one per run); repeats at one (Mach, alpha) are averaged.

        Parameters
        ----------
        alpha_deg, cd : array_like, (n,)
        mach : array_like, (n,), optional
            Without it, points at one alpha are averaged over all Mach numbers.
        mach_decimals : int
            Mach values equal after rounding to this many decimals form one level.
        """
        alpha = check_array("DragModel.alpha_deg", alpha_deg, shape=(None,))
        cdv = check_array("DragModel.cd", cd, shape=(alpha.size,))
        if mach is None:
            m = np.zeros_like(alpha)
        else:
            m = np.round(check_array("DragModel.mach", mach, shape=(alpha.size,)), mach_decimals)
        levels = []
        for mv in np.unique(m):
            sel = m == mv
            a_u, inv = np.unique(np.round(alpha[sel], 9), return_inverse=True)
            c_u = np.bincount(inv, weights=cdv[sel]) / np.bincount(inv)
            levels.append((mv, a_u, c_u))
        obj = cls.__new__(cls)
        obj._init_levels(
            levels, mach_dependent=mach is not None, reference_area=reference_area, source=source
        )
        return obj

    @classmethod
    def from_dataset(
        cls,
        ds,
        *,
        mach_dependent: bool = True,
        statuses=("completed",),
        reference_area: float | None = None,
        **filters,
    ):
        """From a :class:`data.Dataset`'s runs table (column ``cd`` against ``alpha_deg``,
        ``mach``).

        Parameters
        ----------
        ds : data.Dataset
            Anything with ``runs`` (a DataFrame with columns ``mach``,
            ``alpha_deg``, ``cd`` and optionally ``status``, ``run_id``) and,
            optionally, ``select(**filters)`` and ``record(run_id)``.
        mach_dependent : bool
            Interpolate in Mach too (False: average each alpha over Mach).
        statuses : tuple of str or None
            Keep runs with these statuses (None: all); runs without a finite
            ``cd`` are always dropped.
        reference_area : float, optional
            Override; by default read from the run records' ``summary["reference"]["area"]``.
        **filters
            Passed to ``ds.select`` (e.g. ``beta_deg=0``, ``mesh_preset="coarse"``).
        """
        runs = ds.select(**filters) if filters else ds.runs
        for col in ("alpha_deg", "cd") + (("mach",) if mach_dependent else ()):
            if col not in runs.columns:
                raise ConfigError(f"DragModel.from_dataset: runs table has no column {col!r}")
        if statuses is not None and "status" in runs.columns:
            runs = runs[runs["status"].isin(list(statuses))]
        runs = runs[np.isfinite(runs["cd"].to_numpy(dtype=float))]
        if len(runs) == 0:
            raise ConfigError(
                f"DragModel.from_dataset: no run with a finite cd (statuses={statuses!r}, "
                f"filters={filters!r})"
            )
        if reference_area is None:
            reference_area = _reference_area_from_records(ds, runs)
        mach = runs["mach"].to_numpy(dtype=float) if mach_dependent else None
        return cls.from_points(
            runs["alpha_deg"].to_numpy(dtype=float),
            runs["cd"].to_numpy(dtype=float),
            mach,
            reference_area=reference_area,
            source=f"dataset {getattr(ds, 'path', '?')} ({len(runs)} runs)",
        )

    # -- evaluation --------------------------------------------------------
    def _level_values(self, alpha: float) -> np.ndarray:
        return np.array([np.interp(alpha, a, c) for _, a, c in self._levels])

    def cd(self, alpha_deg, mach=None):
        """Drag coefficient at ``alpha_deg`` (and ``mach``), broadcasting; edge-held outside the
        data.
        """
        alpha = np.asarray(alpha_deg, dtype=float)
        if not self.mach_dependent:
            _, a, c = self._levels[0]
            out = np.interp(alpha, a, c)
            return (
                out
                if mach is None
                else np.broadcast_to(out, np.broadcast(alpha, np.asarray(mach)).shape).copy()
            )
        if mach is None:
            raise ConfigError("DragModel.cd: this model depends on Mach; pass mach")
        alpha_b, mach_b = np.broadcast_arrays(alpha, np.asarray(mach, dtype=float))
        out = np.empty(alpha_b.shape)
        a_u, inv = np.unique(alpha_b, return_inverse=True)
        inv = inv.reshape(alpha_b.shape)
        for k, av in enumerate(a_u):  # one Mach profile per distinct angle (few in practice)
            ml, vals = self._mach_profile(float(av))
            sel = inv == k
            out[sel] = np.interp(mach_b[sel], ml, vals)  # linear in Mach, held outside
        return out

    def _mach_profile(self, alpha: float):
        """(Mach levels, Cd at ``alpha``) of the levels whose alpha range covers ``alpha``
        (all levels if none does)."""
        cover = [
            (m, np.interp(alpha, a, c))
            for m, a, c in self._levels
            if a[0] - 1e-9 <= alpha <= a[-1] + 1e-9
        ]
        if not cover:
            cover = [(m, np.interp(alpha, a, c)) for m, a, c in self._levels]
        return np.array([m for m, _ in cover]), np.array([v for _, v in cover])

    def at_alpha(self, alpha_deg: float):
        """Fast scalar ``cd(mach)`` at a fixed angle (exact restriction of :meth:`cd`)."""
        vals = self._level_values(float(alpha_deg))
        if not self.mach_dependent:
            c0 = float(vals[0])
            return lambda mach: c0
        ml, vals = self._mach_profile(float(alpha_deg))
        return lambda mach: float(np.interp(mach, ml, vals))

    def extrapolated(self, alpha_deg, mach=None):
        """True where a query lies outside the data (the value there is edge-held)."""
        alpha = np.asarray(alpha_deg, dtype=float)
        out = (alpha < self.alpha_range[0] - 1e-9) | (alpha > self.alpha_range[1] + 1e-9)
        if self.mach_dependent and mach is not None:
            m = np.asarray(mach, dtype=float)
            out = out | (m < self.mach_range[0] - 1e-9) | (m > self.mach_range[1] + 1e-9)
        return out

    def __repr__(self):
        mr = (
            ""
            if not self.mach_dependent
            else f", Mach {self.mach_range[0]:g}..{self.mach_range[1]:g}"
        )
        return (
            f"DragModel(alpha {self.alpha_range[0]:g}..{self.alpha_range[1]:g} deg{mr}, "
            f"S_ref={self.reference_area}, source={self.source!r})"
        )


def _reference_area_from_records(ds, runs, max_records: int = 5):
    """Reference area from up to ``max_records`` run records; None when unavailable."""
    if not hasattr(ds, "record") or "run_id" not in runs.columns:
        return None
    areas = []
    for rid in list(runs["run_id"])[:max_records]:
        try:
            try:
                rec = ds.record(rid, histories=False)
            except TypeError:
                rec = ds.record(rid)
        except Exception as exc:  # a record that cannot be read just gives no area
            log.debug("run record %s unreadable for the reference area: %s", rid, exc)
            continue
        ref = (getattr(rec, "summary", {}) or {}).get("reference") or {}
        if ref.get("area") is not None:
            areas.append(float(ref["area"]))
    if not areas:
        return None
    if max(areas) - min(areas) > 1e-9 * max(abs(a) for a in areas):
        raise ConfigError(
            "DragModel.from_dataset: run records disagree on the reference area "
            f"({sorted(set(areas))} m^2)"
        )
    return areas[0]


# ---------------------------------------------------------------------------
# Attitude schedule over Mach regions
# ---------------------------------------------------------------------------


def mach_region(mach: float, edges) -> int:
    """Mach region index: 0 above ``edges[0]``, s+1 inside segment s, S+1 below ``edges[-1]``.

    Segment s spans ``edges[s+1] < M <= edges[s]``.
    """
    r = 0
    for e in edges:
        if mach <= e:
            r += 1
        else:
            break
    return r


def _check_edges(edges) -> np.ndarray:
    e = check_array("mach_edges", edges, shape=(None,))
    if e.size < 2:
        raise ConfigError(f"mach_edges = {tuple(e)!r}: need at least 2 edges (one segment)")
    if np.any(np.diff(e) >= 0):
        raise ConfigError(
            f"mach_edges = {tuple(e)!r}: must be strictly decreasing (the band is flown from high "
            "to low Mach)"
        )
    if np.any(e <= 0):
        raise ConfigError(f"mach_edges = {tuple(e)!r}: must be > 0")
    return e


@dataclass(frozen=True)
class AttitudeSchedule:
    """Angle of attack per Mach segment of the band; the natural attitude outside it.

    Parameters
    ----------
    mach_edges : sequence of float
        Strictly decreasing band edges ``e_0 > ... > e_S`` (S segments).
    angles_deg : sequence of float, length S
        Angle flown in each segment.
    natural_deg : float
        Angle above and below the band.
    """

    mach_edges: tuple
    angles_deg: tuple
    natural_deg: float

    def __post_init__(self):
        e = _check_edges(self.mach_edges)
        a = check_array("AttitudeSchedule.angles_deg", self.angles_deg, shape=(e.size - 1,))
        object.__setattr__(self, "mach_edges", tuple(float(x) for x in e))
        object.__setattr__(self, "angles_deg", tuple(float(x) for x in a))

    @classmethod
    def constant(cls, mach_edges, alpha_deg: float):
        n = len(mach_edges) - 1
        return cls(tuple(mach_edges), (float(alpha_deg),) * n, float(alpha_deg))

    def alpha_in_region(self, region: int) -> float:
        if 1 <= region <= len(self.angles_deg):
            return self.angles_deg[region - 1]
        return self.natural_deg


# ---------------------------------------------------------------------------
# Trajectory
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Crossing:
    """A schedule switch at time ``t``: ``direction`` -1 = slowing down through edge ``edge_index``
    (the sequence enters the next segment); +1 = climbing back above the band (``mach`` is the
    reset Mach ``e_0 (1 + hysteresis)``; the sequence restarts)."""

    edge_index: int
    mach: float
    t: float
    altitude: float
    velocity: float
    q_dyn: float
    temperature: float
    direction: int


@dataclass
class _Phase:
    region: int
    alpha_deg: float
    t0: float
    t1: float
    sol: object  # OdeSolution (dense output) of this phase
    steps: np.ndarray  # the solver's own step times (dense where the dynamics are fast)


@dataclass
class SegmentConditions:
    """Flight conditions of each band segment sampled from a trajectory.

    Attributes
    ----------
    mach_edges : ndarray (S+1,)
    mach, q_dyn, temperature, altitude, time : ndarray (S, J)
        Samples per segment (entry, evenly spaced interior points, exit, and the
        maximum-q point), padded; ``valid`` (S, J) marks real samples.
    duration : ndarray (S,)
        Time spent in each segment, s (0 where not reached).
    reached : ndarray (S,) of bool
    edge_q, edge_altitude, edge_time : ndarray (S+1,)
        State at the first slowing-down crossing of each edge (NaN if never).
    edge_reached : ndarray (S+1,) of bool
    """

    mach_edges: np.ndarray
    mach: np.ndarray
    q_dyn: np.ndarray
    temperature: np.ndarray
    altitude: np.ndarray
    time: np.ndarray
    valid: np.ndarray
    duration: np.ndarray
    reached: np.ndarray
    edge_q: np.ndarray
    edge_altitude: np.ndarray
    edge_time: np.ndarray
    edge_reached: np.ndarray

    @property
    def n_segments(self) -> int:
        return self.mach.shape[0]


@dataclass
class Trajectory:
    """A flown descent: sampled path, Mach-edge crossings and end reason.

    Attributes
    ----------
    t, altitude, velocity, flight_path_angle_deg, downrange : ndarray (n,)
    mach, q_dyn, temperature, density, alpha_deg, cd : ndarray (n,)
    region : ndarray (n,) of int
        Schedule region of each sample: 0 before the band, s+1 in segment s, S+1 after it
        (equal to :func:`mach_region` of the sample's Mach when the Mach number falls
        monotonically).
    crossings : list of Crossing
    end_reason : str
        ``"ground"``, ``"chute"``, ``"stop_mach"``, ``"t_max"``, ``"model_top"``
        or ``"phase_limit"``.
    mass_kg, tau, reference_area : float
    mach_edges : tuple
    drag_extrapolated : bool
        Some of the path used edge-held drag data (outside the data's Mach/alpha range).
    """

    t: np.ndarray
    altitude: np.ndarray
    velocity: np.ndarray
    flight_path_angle_deg: np.ndarray
    downrange: np.ndarray
    mach: np.ndarray
    q_dyn: np.ndarray
    temperature: np.ndarray
    density: np.ndarray
    alpha_deg: np.ndarray
    cd: np.ndarray
    region: np.ndarray
    crossings: list
    end_reason: str
    mass_kg: float
    tau: float
    reference_area: float
    mach_edges: tuple
    drag_extrapolated: bool
    phases: list = field(default_factory=list, repr=False)
    _state_fn: object = field(default=None, repr=False)

    def state_at(self, t: np.ndarray) -> dict:
        """Path quantities at times ``t`` from the dense output (inside the flown span)."""
        return self._state_fn(np.atleast_1d(np.asarray(t, dtype=float)))

    def first_crossing(self, edge_index: int, direction: int = -1):
        for c in self.crossings:
            if c.edge_index == edge_index and c.direction == direction:
                return c
        return None

    def segment_conditions(self, n_points: int = 4) -> SegmentConditions:
        """Sample each band segment at ``n_points`` evenly spaced times (ends included) per pass,
        plus max q.
        """
        if n_points < 2:
            raise ConfigError(f"n_points = {n_points!r}: must be >= 2 (entry and exit)")
        edges = np.asarray(self.mach_edges)
        n_seg = edges.size - 1
        per_seg = []
        duration = np.zeros(n_seg)
        for s in range(n_seg):
            ts = []
            for ph in self.phases:
                if ph.region != s + 1 or ph.t1 <= ph.t0:
                    continue
                duration[s] += ph.t1 - ph.t0
                ts.append(np.linspace(ph.t0, ph.t1, n_points))
                fine = np.linspace(ph.t0, ph.t1, 33)
                q = self._state_fn(fine)["q_dyn"]
                ts.append(fine[[int(np.argmax(q))]])
            per_seg.append(np.unique(np.concatenate(ts)) if ts else np.zeros(0))
        width = max(1, max(len(t) for t in per_seg))
        shape = (n_seg, width)
        out = {
            k: np.full(shape, np.nan) for k in ("mach", "q_dyn", "temperature", "altitude", "time")
        }
        valid = np.zeros(shape, dtype=bool)
        for s, ts in enumerate(per_seg):
            if ts.size == 0:
                continue
            st = self._state_fn(ts)
            for k in ("mach", "q_dyn", "temperature", "altitude"):
                out[k][s, : ts.size] = st[k]
            out["time"][s, : ts.size] = ts
            valid[s, : ts.size] = True
        e_q = np.full(edges.size, np.nan)
        e_h = np.full(edges.size, np.nan)
        e_t = np.full(edges.size, np.nan)
        for i in range(edges.size):
            c = self.first_crossing(i, -1)
            if c is not None:
                e_q[i], e_h[i], e_t[i] = c.q_dyn, c.altitude, c.t
        # A path that starts inside the band has "passed" the edges above its start at t = 0? No:
        # an edge never crossed is not reachable as a chute-opening point.
        return SegmentConditions(
            mach_edges=edges,
            valid=valid,
            duration=duration,
            reached=valid.any(axis=1),
            edge_q=e_q,
            edge_altitude=e_h,
            edge_time=e_t,
            edge_reached=np.isfinite(e_q),
            **out,
        )


def fly(
    config: DescentConfig,
    drag: DragModel,
    *,
    attitude: AttitudeSchedule | float | None = None,
    tau: float = 1.0,
    mach_edges=None,
    chute_mach: float | None = None,
    stop_mach: float | None = None,
    atmosphere=None,
) -> Trajectory:
    """Integrate the descent from separation until ground, chute, a stopping Mach or ``t_max``.

    Parameters
    ----------
    config : DescentConfig
    drag : DragModel
    attitude : AttitudeSchedule or float, optional
        Per-segment angles; a float flies one angle throughout; default the
        vehicle's natural attitude.
    tau : float
        Shell thickness factor (adds mass, see :class:`Vehicle`).
    mach_edges : sequence, optional
        Edges whose crossings are recorded (default: the schedule's edges).
    chute_mach : float, optional
        The chute opens (end reason ``"chute"``) when the sequence passes this edge, or,
        for a Mach that is not an edge, when slowing down through it.
    stop_mach : float, optional
        Same, end reason ``"stop_mach"``.
    atmosphere : object, optional
        With ``scalar(h) -> (rho, a, T)`` and ``z_min``/``z_max``; default USSA76.

    Returns
    -------
    Trajectory
    """
    veh = config.vehicle
    atm = atmosphere if atmosphere is not None else _default_atmosphere()
    if isinstance(attitude, AttitudeSchedule):
        sched = attitude
        if mach_edges is not None and tuple(float(x) for x in mach_edges) != sched.mach_edges:
            raise ConfigError(
                f"fly: mach_edges {tuple(mach_edges)!r} differ from the schedule's "
                f"{sched.mach_edges!r}"
            )
    else:
        edges = tuple(mach_edges) if mach_edges is not None else (0.85, 0.2)
        sched = AttitudeSchedule.constant(
            edges, veh.natural_alpha_deg if attitude is None else float(attitude)
        )
    edges = np.asarray(sched.mach_edges)
    for nm, v in (("chute_mach", chute_mach), ("stop_mach", stop_mach)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ConfigError(f"fly: {nm} = {v!r}: must be > 0")
    mass = veh.mass(tau)
    s_ref = _resolve_reference_area(veh, drag)
    r_e = config.earth_radius_m
    inv_sq = config.gravity == "inverse_square"
    curv = config.curvature
    z_top = getattr(atm, "z_max", math.inf)
    h_ground = config.ground_altitude_m

    def grav(h):
        return G0 * (r_e / (r_e + h)) ** 2 if inv_sq else G0

    def mach_of(y):
        return y[1] / atm.scalar(y[0])[1]

    ic = config.initial
    y = np.array([ic.altitude_m, ic.speed_m_s, math.radians(ic.flight_path_angle_deg), 0.0])
    t = 0.0
    region = mach_region(mach_of(y), edges)
    atol = config.atol_scale * np.array([1.0, 1.0, 1.0, 1.0])
    phases, crossings = [], []
    end_reason = "t_max"
    extrapolated = False
    # a chute/stop Mach that is a band edge acts when the sequence passes that edge
    edge_stop = {}
    for name, m_stop in (("chute", chute_mach), ("stop_mach", stop_mach)):
        if m_stop is not None:
            hit = np.flatnonzero(np.isclose(edges, m_stop, rtol=0, atol=1e-12))
            if hit.size:
                edge_stop.setdefault(int(hit[0]), name)
    m_reset = edges[0] * (1.0 + config.band_reset_hysteresis)

    for _ in range(config.max_phases):
        alpha = sched.alpha_in_region(region)
        cd_fn = drag.at_alpha(alpha)

        def rhs(_t, yy, cd_fn=cd_fn):
            h, v, gam = yy[0], yy[1], yy[2]
            rho, a, _temp = atm.scalar(min(max(h, -5000.0), z_top))
            drag_acc = 0.5 * rho * v * v * cd_fn(v / a) * s_ref / mass
            g = grav(h)
            cg, sg = math.cos(gam), math.sin(gam)
            v_safe = max(v, 1e-9)
            dgam = -(g / v_safe - (v / (r_e + h) if curv else 0.0)) * cg
            return [v * sg, -drag_acc - g * sg, dgam, v * cg * r_e / (r_e + h)]

        events, kinds = [], []

        def add(fn, direction, kind, info=None, events=events, kinds=kinds):
            fn.terminal, fn.direction = True, direction
            events.append(fn)
            kinds.append((kind, info))

        add(lambda _t, yy: yy[0] - h_ground, -1, "ground")
        if math.isfinite(z_top):
            add(lambda _t, yy: z_top - yy[0], -1, "model_top")
        if region <= edges.size - 1:
            # slowing down through this region's lower edge e_region advances the sequence
            add(lambda _t, yy, e=edges[region]: mach_of(yy) - e, -1, "edge", region)
        if region >= 1:
            # climbing back above the band (with hysteresis) restarts the sequence
            add(lambda _t, yy: mach_of(yy) - m_reset, 1, "reset")
        for name, m_stop in (("chute", chute_mach), ("stop_mach", stop_mach)):
            if m_stop is not None and name not in edge_stop.values():
                add(lambda _t, yy, e=m_stop: mach_of(yy) - e, -1, name)

        sol = solve_ivp(
            rhs,
            (t, config.t_max_s),
            y,
            method="DOP853",
            rtol=config.rtol,
            atol=atol,
            events=events,
            dense_output=True,
        )
        if sol.status == -1:
            raise RuntimeError(
                f"descent integration failed at t = {sol.t[-1]:.3f} s: {sol.message}"
            )
        t_end = float(sol.t[-1])
        y_end = sol.y[:, -1].copy()
        phases.append(
            _Phase(
                region=region, alpha_deg=alpha, t0=t, t1=t_end, sol=sol.sol, steps=np.asarray(sol.t)
            )
        )
        if drag.extrapolated(alpha, np.array([mach_of(sol.y[:, k]) for k in (0, -1)])).any():
            extrapolated = True
        t, y = t_end, y_end
        if sol.status == 0:
            end_reason = "t_max"
            break
        # the terminal event that fired (the earliest; an edge and a stop at one instant: both
        # count)
        fired = sorted((float(te[0]), i) for i, te in enumerate(sol.t_events) if len(te))
        t_ev = fired[0][0]
        now = [i for tt, i in fired if abs(tt - t_ev) <= 1e-9 * max(1.0, abs(t_ev))]
        stop = None
        new_region = region
        for i in now:
            kind, info = kinds[i]
            if kind == "edge":
                crossings.append(_crossing(info, edges[info], t_ev, sol.y_events[i][0], atm, -1))
                new_region = info + 1
                if info in edge_stop and stop is None:
                    stop = edge_stop[info]
            elif kind == "reset":
                crossings.append(_crossing(0, m_reset, t_ev, sol.y_events[i][0], atm, 1))
                new_region = 0
            elif stop is None:
                stop = kind
        if stop is not None:
            end_reason = stop
            break
        region = new_region
        if t >= config.t_max_s:
            break
    else:
        end_reason = "phase_limit"
        log.warning("descent stopped after %d Mach-region phases (max_phases)", config.max_phases)

    if extrapolated:
        log.info("descent used drag data held at the edge of its range (%r)", drag)

    def state_fn(tq):
        tq = np.asarray(tq, dtype=float)
        res = {
            k: np.full(tq.shape, np.nan)
            for k in (
                "altitude",
                "velocity",
                "flight_path_angle_deg",
                "downrange",
                "mach",
                "q_dyn",
                "temperature",
                "density",
                "alpha_deg",
                "cd",
                "region",
            )
        }
        for ph in phases:
            m = (tq >= ph.t0) & (tq <= ph.t1) & np.isnan(res["altitude"])
            if not np.any(m):
                continue
            yy = (
                ph.sol(tq[m])
                if ph.t1 > ph.t0
                else np.repeat(ph.sol(ph.t0)[:, None], m.sum(), axis=1)
            )
            props = np.array(
                [atm.scalar(float(min(max(h, -5000.0), z_top))) for h in yy[0]]
            ).reshape(-1, 3)
            rho, a, temp = props[:, 0], props[:, 1], props[:, 2]
            mach = yy[1] / a
            res["altitude"][m] = yy[0]
            res["velocity"][m] = yy[1]
            res["flight_path_angle_deg"][m] = np.degrees(yy[2])
            res["downrange"][m] = yy[3]
            res["mach"][m] = mach
            res["q_dyn"][m] = 0.5 * rho * yy[1] ** 2
            res["temperature"][m] = temp
            res["density"][m] = rho
            res["alpha_deg"][m] = ph.alpha_deg
            res["cd"][m] = (
                drag.cd(ph.alpha_deg, mach)
                if drag.mach_dependent
                else drag.cd(np.full(mach.shape, ph.alpha_deg))
            )
            res["region"][m] = ph.region
        return res

    # samples: each phase's own solver steps (dense where the dynamics are fast) plus a uniform grid
    t_samples = [np.concatenate([ph.steps, np.linspace(ph.t0, ph.t1, 100)]) for ph in phases]
    t_all = np.unique(np.concatenate(t_samples))
    st = state_fn(t_all)
    return Trajectory(
        t=t_all,
        altitude=st["altitude"],
        velocity=st["velocity"],
        flight_path_angle_deg=st["flight_path_angle_deg"],
        downrange=st["downrange"],
        mach=st["mach"],
        q_dyn=st["q_dyn"],
        temperature=st["temperature"],
        density=st["density"],
        alpha_deg=st["alpha_deg"],
        cd=st["cd"],
        region=st["region"].astype(int),
        crossings=crossings,
        end_reason=end_reason,
        mass_kg=mass,
        tau=float(tau),
        reference_area=s_ref,
        mach_edges=sched.mach_edges,
        drag_extrapolated=extrapolated,
        phases=phases,
        _state_fn=state_fn,
    )


def _crossing(e_idx, mach, t, y, atm, direction) -> Crossing:
    rho, _a, temp = atm.scalar(float(y[0]))
    return Crossing(
        edge_index=int(e_idx),
        mach=float(mach),
        t=float(t),
        altitude=float(y[0]),
        velocity=float(y[1]),
        q_dyn=0.5 * rho * float(y[1]) ** 2,
        temperature=float(temp),
        direction=int(direction),
    )


def _resolve_reference_area(veh: Vehicle, drag: DragModel) -> float:
    """The area that goes with the drag model's Cd (see :class:`Vehicle`)."""
    if drag.reference_area is not None:
        if (
            veh.reference_area_m2 is not None
            and abs(veh.reference_area_m2 - drag.reference_area) > 1e-9 * drag.reference_area
        ):
            raise ConfigError(
                f"Vehicle.reference_area_m2 = {veh.reference_area_m2!r}: differs from the drag "
                f"model's reference area {drag.reference_area!r} m^2 (Cd would be misused)"
            )
        return drag.reference_area
    return veh.reference_area_m2 if veh.reference_area_m2 is not None else DEFAULT_REFERENCE_AREA


_ATM = None


def _default_atmosphere():
    global _ATM
    if _ATM is None:
        _ATM = StandardAtmosphere1976()
    return _ATM
