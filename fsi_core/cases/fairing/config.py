"""The fairing case's typed config (:class:`FairingConfig`) and its defaults policy.

A fairing run is configured by one table with the sections of the run record
(Interfaces documentation, *Run config and run record*), each a frozen, validated :class:`fsi_core.config.Config`
(the generic section types wherever one exists):

=============  ======================================================================
``flight``     :class:`fsi_core.cfd.gas.FlightCondition` (dimensional), within :data:`RANGES`
``structure``  :class:`FairingStructureSettings`: ``tau``, ``n_modes``, ``thickness`` and the
               modal model - our FE model (``model``: every field of
               :class:`~fsi_core.cases.fairing.structure.FairingStructure`) or a Nastran
               solution (``source = "nastran"``, ``nastran``:
               :class:`fsi_core.structure.nastran.NastranSource`, ``geometry``: the
               :class:`~fsi_core.cases.fairing.geometry.FairingGeometry` the model's shell
               lies on)
``mesh``       :class:`~fsi_core.cases.fairing.mesh.FairingMeshSettings` (the geometry is
               the structure's)
``solver``     :class:`fsi_core.cfd.SolverSettings` without the free stream (from
               ``flight``), the time mode and step (from ``run``) and the VTK output (from
               ``output``)
``interface``  :class:`fsi_core.coupling.settings.InterfaceSettings`
``coupling``   :class:`fsi_core.coupling.settings.CouplingSettings`
``analysis``   :class:`fsi_core.coupling.settings.AnalysisSettings`
``run``        :class:`FairingRunSettings`: :class:`fsi_core.coupling.settings.RunSettings` without
               its execution options, plus ``release_eta``
``output``     :class:`FairingOutputSettings`: VTK snapshots, kept histories
=============  ======================================================================

plus ``runner`` (the data layer's dispatch entry, kept as given) and ``meta``
(free-form). :func:`resolve` - the case's ``resolve_config`` - is
``FairingConfig.from_dict(config).to_dict()``: unknown sections and keys are
refused, every error names the field and the value, and every default is
filled in, so a run id covers them.

Defaults policy (:func:`case_defaults`: the one place)
------------------------------------------------------
The generic section types default to what a generic case needs; the fairing
differs where its physics or its mesh says so. Each default and why:

**Solver: the Euler equations, slip walls.** The paper used Fluent RANS
k-omega SST on 1.88 M cells. The flight Reynolds number is ``rho V L / mu ~
5e6 - 2e7`` (:meth:`fsi_core.cfd.gas.FlightCondition.reynolds`): a boundary
layer of a few centimetres that no mesh affordable here resolves (first cells
0.1-0.4 m). A laminar Navier-Stokes solve on such a mesh is neither laminar
physics at this Reynolds number nor resolved, so the default is the Euler
equations (``gas.viscosity = "inviscid"``) with slip walls on both sides of the
baffle: the flow separates at the shell's sharp free edges (zero thickness),
which is the Reynolds-insensitive mechanism of this bluff body, and the
inviscid model keeps the ROM's dimensional analysis exact (one non-dimensional
aerodynamic system per Mach and angle). A user with a RANS-capable setup
changes the ``solver`` section; the case does not depend on it.

**Roe, second order, Venkatakrishnan with K = 0.05.** Roe's flux with Harten's
entropy fix (0.1), least-squares gradients and MUSCL, with the Venkatakrishnan
limiter (smooth, so the inner iterations converge; bounded near the shocks that
appear at Mach 0.8+). The solver's threshold is ``eps^2 = (K h)^3`` with the
cell size ``h`` in metres, so K = 0.05 is SU2's default ``VENKAT_LIMITER_COEFF``
for a mesh in metres; the solver's own default K = 5 (meant for unit-length
non-dimensional cases) switches the limiting off on a 9 m body, and the
unsteady runs then blew up within a few steps on the tiny and coarse meshes.

**Dual time stepping, 10 inner LU-SGS iterations.** BDF2 with ``dt = 0.005`` s
as the paper, inner LU-SGS iterations (``inner_solver = "lusgs"``, stated here so
that the case does not follow a change of the solver's generic default: the
Newton-Krylov inner solver with these 10 iterations stalled within the first 5
steps of each of three tiny-mesh fairing runs tried, and every run id would
change; with its line search and CFL cuts (``NewtonSettings.globalization``) it no
longer stalls on the coarse forced runs but still misses 2 orders on 5-20 % of the
steps at 2-15x LU-SGS's cost per step) to a residual drop of 2 orders or at most ``inner_iterations = 10``:
measured on the tiny mesh (Ma 0.6, 90 deg, one step
from a developed flow), the integrated force's change over a step is reached to
24 % after 5 inner iterations, 14 % after 8, 8 % after 12 and 5 % after 20
(against 80); 10 is the compromise between that lag error and the cost (one
coarse run is ~1100 steps). The pseudo-time CFL ramps from 5 to 20 (the
convergence rate did not improve beyond); the steady start's CFL from 5 to 20
over 50 iterations. None of these is tuned to any reference result; the grid
study (``fsi_core.cases.fairing.studies``, ``grid``) measures what the coarse
mesh does to delta. The limiter is frozen within each step at that of the step's
start (``sgs_limiter_updates = 1``, stated here as ``inner_solver``): re-evaluated at
every inner iteration it made the residual of a few cells next to the shell grow
at every iteration and stalled two coarse forced runs (Ma 0.4 / 45 deg at step 29,
Ma 0.6 / 0 deg at step 139: ``InnerSolveStalled``); frozen, the same runs passed
300 steps with every step dropping 0.31-0.94 orders in its 10 iterations.

**Reference quantities** (coefficients ``cd``, ``cl``, ``cm``): area
``S = pi R^2`` (the base circle of the full fairing, the usual launch-vehicle
convention; 7.07 m^2), length ``L`` = fairing length (9 m), moment point
``(L/2, 0, 0)`` (mid-length on the axis).

**Interface.** Loads and motion on the ``fairing`` patch (the baffle), the far
field fixed; the monitor point is the end of the fairing, ``(L, 0, R)``
(:func:`monitor_point`, Fig. 4 / Fig. 14 of the paper).

**Mesh.** The wake refinement follows the flight direction (``wake_alpha_deg =
[alpha]``, ``wake_beta_deg = beta``), so each condition's separated wake is
resolved.

**Run procedure** (the design notes). (1) Converge the flow with the structure
frozen: ``steady_iterations = 150`` implicit local-time-stepping iterations
(stop at ``steady_orders = 3``; the separated flow of this bluff body does not
converge to a steady state, it reaches ~2 orders), then ``frozen_steps = 60``
unsteady steps (0.3 s, 5-6 body lengths of flow travel at Mach 0.6) so that the
separated wake is developed before the release. (2) Free response: release with
a small generalized velocity, the same non-dimensional size for every mode and
thickness, ``qdot0_i = eta0 omega_i L / s_i`` (``eta0 = release_eta = 1e-3``,
i.e. a free amplitude of about ``1e-3 L = 9 mm``; ``s_i`` the mode scale), the
formula of :func:`rom.coupled.default_qdot0`, so the ROM releases its surrogate
the same way (a run that gives ``qdot0`` gets no ``release_eta``). Forced
motion: all modes driven at once by uncorrelated band-limited random
multisines (``band_hz = [0.2, 20]`` Hz, covering the first four modes at every
tau of the studies), peak physical displacement ``0.02 m`` per mode, seed 0.
(3) ``n_steps = 1000`` steps of 0.005 s (5 s), recorded every step. (4) delta
per mode (Eq. 23) after the first quarter of the record
(``analysis.transient_fraction = 0.25``); a run whose wall displacement exceeds
``max_displacement = 0.05 L`` (0.45 m, several coarse cells) or whose mesh
inverts ends as a divergent result (status ``mesh_inverted``).

**Structure.** ``tau = 1``, ``n_modes = 4`` (the paper's first four elastic
modes), ``thickness = "shortcut"``: the paper's Section 6.1 scaling, mass x tau
and stiffness x tau^3 with the shapes kept
(:func:`fsi_core.structure.thickness.scale_thickness`), because the ROM's
dimensional analysis and the planner treat tau the same way, so a plan verified
by the full solver is judged on the same structure the ROM assumed;
``"reanalysis"`` re-analyses our FE model with the skin thickened (stiffeners
unchanged) and so needs our FE model: a Nastran source takes the shortcut only.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

from ...cfd import SolverSettings
from ...cfd.gas import GAMMA_AIR, R_AIR, FlightCondition
from ...config import Config, ConfigError, nonnegative, one_of, positive
from ...coupling.settings import AnalysisSettings, CouplingSettings, InterfaceSettings, RunSettings
from ...structure.nastran import NastranSource
from .geometry import FairingGeometry
from .mesh import FairingMeshSettings
from .structure import FairingStructure

__all__ = [
    "RANGES",
    "FLIGHT_DEFAULTS",
    "SECTIONS",
    "ESSENTIAL_HISTORIES",
    "RUN_EXEC_KEYS",
    "fairing_flight",
    "monitor_point",
    "case_defaults",
    "apply_defaults",
    "FairingStructureSettings",
    "FairingRunSettings",
    "FairingOutputSettings",
    "FairingConfig",
    "resolve",
]

#: Validated ranges of the flight condition (closed intervals unless noted):
#: Mach [0.05, 3]: below, a density-based compressible solver is the wrong tool
#: (use an incompressible one); above 3 the calorically perfect gas with these
#: defaults is questionable. Dynamic pressure (0, 2e5] Pa: 2e5 Pa is far above
#: any max-q of a launcher (~3-5e4 Pa). Temperature [150, 400] K: the
#: atmosphere below 100 km spans 180-290 K.
RANGES = {
    "mach": (0.05, 3.0),
    "q_dyn": (0.0, 2.0e5),
    "temperature": (150.0, 400.0),
    "alpha_deg": (-180.0, 180.0),
    "beta_deg": (-90.0, 90.0),
}

#: The fairing's flight-condition defaults (Table 2's working condition 1 at alpha = 0): the
#: keys a ``flight`` table leaves out.
FLIGHT_DEFAULTS = {"mach": 0.5, "q_dyn": 700.0, "temperature": 218.6}

#: Top-level config sections of a fairing run (plus "runner" and "meta").
SECTIONS = (
    "flight",
    "structure",
    "mesh",
    "solver",
    "interface",
    "coupling",
    "run",
    "analysis",
    "output",
)

#: Histories a fairing record keeps with ``output.histories = "essential"`` (the default):
#: what the ROM, the studies and Figs. 10-14 use, plus the inner-iteration record of the CFD.
#: The coupling loop's per-step diagnostics (energy, cost) are summarised in the summary.
ESSENTIAL_HISTORIES = (
    "t",
    "q",
    "qdot",
    "gaf",
    "monitor_displacement",
    "force",
    "moment",
    "inner_iterations",
    "inner_drop",
)

#: Execution options of the coupled run settings: not part of a run's identity, so not part of
#: a fairing config (``FairingCase.run()`` takes them).
RUN_EXEC_KEYS = ("checkpoint_every", "directory", "resume", "show_progress", "initial_state")


def fairing_flight(table: dict, *, name: str = "flight") -> FlightCondition:
    """The fairing case's flight condition from a ``flight`` table.

    The project's one flight-condition type (:class:`fsi_core.cfd.gas.FlightCondition`),
    dimensional, with the keys left out taken from :data:`FLIGHT_DEFAULTS`, and every
    value within the case's :data:`RANGES` (errors name the field and value).
    """
    if isinstance(table, FlightCondition):
        table = table.record_dict()
    if not isinstance(table, dict):
        raise ConfigError(f"config.{name} = {table!r}: expected a table")
    for k in ("nondimensional", "density", "speed"):
        if k in table:
            raise ConfigError(
                f"{name}.{k} = {table[k]!r}: the fairing case takes a dimensional flight "
                "condition (mach, q_dyn [Pa], temperature [K], alpha_deg, beta_deg)"
            )
    fc = FlightCondition.from_dict({**FLIGHT_DEFAULTS, **table}, name=name)
    for k, (lo, hi) in RANGES.items():
        v = getattr(fc, k)
        if k == "q_dyn":
            if not lo < v <= hi:
                raise ConfigError(f"{name}.q_dyn = {v!r}: must lie in ({lo:g}, {hi:g}] Pa")
        elif not lo <= v <= hi:
            raise ConfigError(
                f"{name}.{k} = {v!r}: must lie in [{lo:g}, {hi:g}] (the fairing case)"
            )
    return fc


def monitor_point(geometry) -> list[float]:
    """The displacement-monitoring point of Fig. 4: the end of the fairing.

    The base end (x = L) of the separation edge at phi = 0, ``(L, 0, R)``: the
    corner of the open section, where the torsional (first) mode warps the
    shell along x most (Fig. 14 of the paper monitors the X displacement there).
    """
    return [float(geometry.total_length), 0.0, float(geometry.shell_radius)]


# ---------------------------------------------------------------------------
# The defaults policy (module docstring, "Defaults policy")
# ---------------------------------------------------------------------------

#: The release of a free response, ``eta0`` of ``qdot0_i = eta0 omega_i L / s_i``.
RELEASE_ETA = 1.0e-3
#: The forced motion's excitation (an excitation table's missing keys).
EXCITATION_DEFAULTS = {"signal": "random", "displacement": 0.02, "band_hz": [0.2, 20.0], "seed": 0}


def case_defaults(flight: FlightCondition, geometry: FairingGeometry) -> dict:
    """The fairing's defaults of the ``mesh``, ``solver``, ``interface`` and ``run`` sections.

    The one place they are stated (reasons: module docstring). Those that depend on the
    case follow from the flight condition (the wake's direction) and the geometry (reference
    area, length and moment point, monitor point, displacement limit). The forced-motion
    excitation (:data:`EXCITATION_DEFAULTS`) and the free release (:data:`RELEASE_ETA`) are
    applied by :func:`apply_defaults`, as they depend on the run's kind.
    """
    L, R = float(geometry.total_length), float(geometry.shell_radius)
    return {
        "mesh": {"wake_alpha_deg": [flight.alpha_deg], "wake_beta_deg": flight.beta_deg},
        "solver": {
            "gas": {"gamma": GAMMA_AIR, "gas_constant": R_AIR, "viscosity": "inviscid"},
            "numerics": {
                "riemann": "roe",
                "order": 2,
                "limiter": "venkatakrishnan",
                "venkat_k": 0.05,
                "entropy_fix": 0.1,
            },
            "time": {
                "scheme": "dual_time",
                "inner_solver": "lusgs",
                "cfl": 5.0,
                "cfl_max": 20.0,
                "cfl_ramp_iterations": 50,
                "pseudo_cfl": 20.0,
                "pseudo_cfl_start": 5.0,
                "inner_iterations": 10,
                "inner_orders": 2.0,
                "min_inner_iterations": 2,
                "sgs_limiter_updates": 1,
            },
            "boundaries": {"farfield": "farfield", "fairing": "slip_wall"},
            "reference": {"area": math.pi * R * R, "length": L, "point": [0.5 * L, 0.0, 0.0]},
        },
        "interface": {
            "load_patches": ["fairing"],
            "moving_patches": ["fairing"],
            "fixed_patches": ["farfield"],
            "monitor_point": monitor_point(geometry),
        },
        "run": {
            "kind": "free_response",
            "dt": 0.005,
            "n_steps": 1000,
            "steady_iterations": 150,
            "steady_orders": 3.0,
            "frozen_steps": 60,
            "max_displacement": 0.05 * L,
        },
    }


def _merge(base: dict, over: dict) -> dict:
    """``over`` on ``base``, tables merged key by key (lists and values replaced)."""
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def apply_defaults(sections: dict, flight: FlightCondition, geometry: FairingGeometry) -> dict:
    """The user's ``mesh``/``solver``/``interface``/``run`` tables over :func:`case_defaults`.

    ``solver`` and ``interface`` are merged table by table; ``mesh`` and ``run`` key by
    key. A forced-motion run's excitation gets :data:`EXCITATION_DEFAULTS` for its missing
    keys (not the default ``displacement`` when it gives an ``amplitude``); a free response
    that gives neither ``release_eta`` nor ``qdot0`` is released with :data:`RELEASE_ETA`.
    """
    d = case_defaults(flight, geometry)
    out = {
        "mesh": {**d["mesh"], **sections["mesh"]},
        "solver": _merge(d["solver"], sections["solver"]),
        "interface": _merge(d["interface"], sections["interface"]),
    }
    user_run = sections["run"]
    run = {**d["run"], **user_run}
    if run["kind"] == "forced_motion":
        user_exc = run.get("excitation") or {}
        if not isinstance(user_exc, dict):
            raise ConfigError(f"run.excitation = {user_exc!r}: expected a table")
        exc = {**EXCITATION_DEFAULTS, **user_exc}
        if "amplitude" in user_exc and "displacement" not in user_exc:
            exc.pop("displacement")
        run["excitation"] = exc
    if run["kind"] == "free_response" and run.get("release_eta") is None and not run.get("qdot0"):
        run["release_eta"] = RELEASE_ETA
    out["run"] = run
    return out


# ---------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------


def _tau_range(v):
    if not (math.isfinite(v) and 0.2 <= v <= 5.0):
        return "thickness factor must lie in [0.2, 5]"
    return None


def _n_modes_range(v):
    if not 1 <= v <= 20:
        return "must be an integer in [1, 20]"
    return None


def _release_eta_check(v):
    if not (math.isfinite(v) and v > 0):
        return "must be a number > 0 (released amplitude in units of the fairing length)"
    return None


def _thickness_check(v):
    if v not in ("shortcut", "reanalysis"):
        return "must be 'shortcut' (paper Sec. 6.1 scaling) or 'reanalysis' (FE re-analysis)"
    return None


def _histories_check(v):
    if v not in ("essential", "all"):
        return f"must be 'essential' ({list(ESSENTIAL_HISTORIES)}) or 'all'"
    return None


@dataclass(frozen=True)
class FairingStructureSettings(Config):
    """The ``structure`` section: thickness factor, modes and the modal model's source.

    Parameters
    ----------
    tau : float
        Shell thickness factor in [0.2, 5].
    n_modes : int
        Elastic modes kept (the first ones of the model; with ``nastran.modes``, as many as
        it lists).
    thickness : {"shortcut", "reanalysis"}
        How tau is applied (module docstring); a Nastran source takes the shortcut only.
    source : {"fe", "nastran"}
        ``"fe"``: our FE model of the half-shell (``model``); ``"nastran"``: the user's
        Nastran normal-modes solution (``nastran``), on the shell of ``geometry``.
    model : FairingStructure
        Every field of :class:`~fsi_core.cases.fairing.structure.FairingStructure` but
        ``tau`` and ``n_modes`` (set here); its ``geometry`` is the CFD wall's.
    nastran : NastranSource
        The Nastran files, mode selection and units (``source = "nastran"``).
    geometry : FairingGeometry
        The half-shell the Nastran model's shell lies on: the CFD wall, the reference
        quantities and the monitor point (``source = "nastran"``; with ``"fe"`` it is
        ``model.geometry``).

    The resolved table of an ``"fe"`` source has no ``source`` key (its run ids are those
    of the configs written before Nastran sources existed).
    """

    tau: float = field(default=1.0, metadata={"check": _tau_range})
    n_modes: int = field(default=4, metadata={"check": _n_modes_range})
    thickness: str = field(default="shortcut", metadata={"check": _thickness_check})
    source: str = field(default="fe", metadata={"check": one_of("fe", "nastran")})
    model: FairingStructure | None = None
    nastran: NastranSource | None = None
    geometry: FairingGeometry | None = None

    @classmethod
    def _from_dict(cls, data: dict, path: str):
        data = dict(data)
        model = data.get("model")
        if isinstance(model, dict):
            for k in ("tau", "n_modes"):
                if k in model:
                    raise ConfigError(
                        f"{path}.model.{k}: set it as {path}.{k} (the case applies it)"
                    )
            data["model"] = {**model, "tau": 1.0}
        nastran = data.get("nastran")
        if isinstance(nastran, dict) and nastran.get("modes") is not None and "n_modes" not in data:
            try:
                data["n_modes"] = len(nastran["modes"])
            except TypeError:
                pass  # NastranSource names the bad value
        return super()._from_dict(data, path)

    def check(self) -> None:
        name = type(self).__name__
        if self.source == "fe":
            for k in ("nastran", "geometry"):
                if getattr(self, k) is not None:
                    where = "structure.model.geometry" if k == "geometry" else "source = 'nastran'"
                    raise ConfigError(
                        f"{name}.{k}: only a Nastran source takes it (source = 'fe'; set {where})"
                    )
            if self.model is None:
                object.__setattr__(self, "model", FairingStructure())
            if self.model.tau != 1.0:
                raise ConfigError(
                    f"{name}.model.tau = {self.model.tau!r}: set it as structure.tau "
                    "(the case applies it)"
                )
            return
        if self.model is not None:
            raise ConfigError(
                f"{name}.model: the FE model's fields do not apply to source = 'nastran' "
                "(the Nastran files are the model; structure.geometry is its shell)"
            )
        if self.nastran is None:
            raise ConfigError(
                f"{name}.nastran = None: source = 'nastran' needs the [structure.nastran] "
                "table (bdf, results, modes, units)"
            )
        if self.thickness != "shortcut":
            raise ConfigError(
                f"{name}.thickness = {self.thickness!r}: the FE re-analysis needs our FE "
                "model; a Nastran source takes tau by the paper's shortcut only (thickness = "
                "'shortcut': mass x tau, stiffness x tau^3) - or re-run Nastran with the "
                "thickened skin and give those files"
            )
        if self.nastran.modes is not None and len(self.nastran.modes) != self.n_modes:
            raise ConfigError(
                f"{name}.n_modes = {self.n_modes!r}: structure.nastran.modes lists "
                f"{len(self.nastran.modes)} modes ({list(self.nastran.modes)})"
            )
        if self.geometry is None:
            object.__setattr__(self, "geometry", FairingGeometry())
        # read now (cached per process by content), so that a sweep stops before it starts
        try:
            n_file = self.nastran.model().n_modes
        except ConfigError as exc:
            raise ConfigError(f"{name}.nastran: {exc}") from None
        if self.n_modes > n_file:
            raise ConfigError(
                f"{name}.n_modes = {self.n_modes}: the Nastran model has only {n_file} elastic "
                f"modes at or above rigid_tol_hz = {self.nastran.rigid_tol_hz!r} Hz"
            )

    @property
    def fairing_geometry(self) -> FairingGeometry:
        """The half-shell of the CFD wall (the FE model's geometry, or ``geometry``)."""
        return self.model.geometry if self.source == "fe" else self.geometry

    def to_dict(self) -> dict:
        d = {"tau": self.tau, "n_modes": self.n_modes, "thickness": self.thickness}
        if self.source == "fe":
            d["model"] = {
                k: v for k, v in self.model.to_dict().items() if k not in ("tau", "n_modes")
            }
        else:
            d.update(
                source="nastran", nastran=self.nastran.to_dict(), geometry=self.geometry.to_dict()
            )
        return d


@dataclass(frozen=True)
class FairingRunSettings(RunSettings):
    """The ``run`` section: :class:`fsi_core.coupling.settings.RunSettings` without its
    execution options (:data:`RUN_EXEC_KEYS`), plus the free release ``release_eta``
    (``qdot0_i = release_eta omega_i L / s_i``; a free response gives it or ``qdot0``)."""

    release_eta: float | None = field(default=None, metadata={"check": _release_eta_check})

    def check(self) -> None:
        super().check()
        name = type(self).__name__
        if self.release_eta is not None:
            if self.kind != "free_response":
                raise ConfigError(
                    f"{name}.release_eta = {self.release_eta!r}: only a free response is "
                    f"released (kind = {self.kind!r})"
                )
            if self.qdot0:
                raise ConfigError(
                    f"{name}.release_eta and run.qdot0: give one of them (qdot0 sets the "
                    "generalized release velocity explicitly)"
                )
        for k in RUN_EXEC_KEYS:
            f = type(self).__dataclass_fields__[k]
            if getattr(self, k) != f.default:
                raise ConfigError(
                    f"{name}.{k}: an execution option, not part of a run's identity; pass "
                    "it to FairingCase.run() (or output.directory for snapshots)"
                )

    def to_dict(self) -> dict:
        d = super().to_dict()
        for k in RUN_EXEC_KEYS:
            d.pop(k, None)
        return d


@dataclass(frozen=True)
class FairingOutputSettings(Config):
    """The ``output`` section: VTK snapshots on request and the kept histories.

    ``structure_snapshots`` frames of the deformed structure over the last cycle of mode
    ``snapshot_mode`` (Fig. 15; displacement scaled by ``snapshot_scale``, default 5 % of
    the length at the largest), ``flow_every`` (flow fields every that many steps), both
    into ``directory``; ``histories``: ``"essential"`` (:data:`ESSENTIAL_HISTORIES`) or
    ``"all"`` (also the coupling loop's per-step energy and cost records).
    """

    structure_snapshots: int = field(default=0, metadata={"check": nonnegative})
    snapshot_mode: int = field(default=1, metadata={"check": positive})
    snapshot_scale: float | None = field(default=None, metadata={"check": positive})
    flow_every: int = field(default=0, metadata={"check": nonnegative})
    directory: str | None = None
    histories: str = field(default="essential", metadata={"check": _histories_check})

    def check(self) -> None:
        if (self.structure_snapshots or self.flow_every) and not self.directory:
            raise ConfigError(
                f"{type(self).__name__}.directory = {self.directory!r}: VTK snapshots need a "
                "directory"
            )


# ---------------------------------------------------------------------------
# The config
# ---------------------------------------------------------------------------


def _section(cls, data, name: str):
    """``cls.from_dict(data)`` with errors rooted at ``name`` (also those of a base class)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"config.{name} = {data!r}: expected a table")
    try:
        return cls.from_dict(data, name=name)
    except ConfigError as exc:
        msg = str(exc)
        for base in cls.__mro__:
            prefix = base.__name__ + "."
            if msg.startswith(prefix):
                raise ConfigError(name + "." + msg[len(prefix) :]) from None
        raise


def _solver_time(kind: str, dt) -> dict:
    return {"mode": "steady" if kind == "steady" else "unsteady", "dt": dt}


@dataclass(frozen=True)
class FairingConfig(Config):
    """One fairing run's config: every section typed and validated (module docstring).

    Build it with :meth:`from_dict` (the case's defaults filled in, :func:`apply_defaults`);
    :meth:`to_dict` is the resolved config that the run record stores and the run id hashes.
    The ``solver`` holds the full :class:`~fsi_core.cfd.SolverSettings` (free stream from
    ``flight``, time mode and step from ``run``); its table leaves those out.
    """

    flight: FlightCondition
    structure: FairingStructureSettings
    mesh: FairingMeshSettings
    solver: SolverSettings
    interface: InterfaceSettings
    coupling: CouplingSettings
    run: FairingRunSettings
    analysis: AnalysisSettings
    output: FairingOutputSettings
    runner: object | None = None
    meta: dict | None = None

    @classmethod
    def _from_dict(cls, data: dict, path: str):
        unknown = sorted(set(data) - set(SECTIONS) - {"runner", "meta"})
        if unknown:
            raise ConfigError(
                f"config: unknown section {unknown[0]!r}; sections are {list(SECTIONS)} "
                "(plus 'runner' and 'meta')"
            )
        if "flight" not in data:
            raise ConfigError(
                "config.flight: missing (mach, q_dyn [Pa], temperature [K], alpha_deg, beta_deg)"
            )
        raw = {}
        for k in SECTIONS:
            v = data.get(k)
            if v is not None and not isinstance(v, dict):
                raise ConfigError(f"config.{k} = {v!r}: expected a table")
            raw[k] = dict(v or {})
        flight = fairing_flight(raw["flight"])
        structure = _section(FairingStructureSettings, raw["structure"], "structure")
        geometry = structure.fairing_geometry
        if "geometry" in raw["mesh"]:
            where = "structure.model.geometry" if structure.source == "fe" else "structure.geometry"
            raise ConfigError(
                f"mesh.geometry: the CFD mesh uses the structure's geometry; set {where}"
            )
        for k in RUN_EXEC_KEYS:
            if k in raw["run"]:
                raise ConfigError(
                    f"run.{k}: an execution option, not part of a run's identity; pass it to "
                    "FairingCase.run() (or output.directory for snapshots)"
                )
        sv = raw["solver"]
        if "freestream" in sv:
            raise ConfigError("solver.freestream: the free stream comes from [flight]")
        if "output" in sv:
            raise ConfigError(
                "solver.output: the flow's VTK output is set in [output] (flow_every, directory)"
            )
        tm = sv.get("time") or {}
        for k in ("mode", "dt"):
            if isinstance(tm, dict) and k in tm:
                raise ConfigError(f"solver.time.{k}: set by the run (run.kind, run.dt)")
        d = apply_defaults(raw, flight, geometry)
        if not isinstance(d["solver"].get("time", {}), dict):
            raise ConfigError(f"solver.time = {d['solver']['time']!r}: expected a table")
        mesh = _section(FairingMeshSettings, {**d["mesh"], "geometry": geometry}, "mesh")
        run = _section(FairingRunSettings, d["run"], "run")
        probe = {
            **d["solver"],
            "freestream": flight.freestream_table(),
            "time": {**d["solver"].get("time", {}), **_solver_time(run.kind, run.dt)},
        }
        solver = _section(SolverSettings, probe, "solver")
        return cls(
            flight=flight,
            structure=structure,
            mesh=mesh,
            solver=solver,
            interface=_section(InterfaceSettings, d["interface"], "interface"),
            coupling=_section(CouplingSettings, raw["coupling"], "coupling"),
            run=run,
            analysis=_section(AnalysisSettings, raw["analysis"], "analysis"),
            output=_section(FairingOutputSettings, raw["output"], "output"),
            runner=data.get("runner"),
            meta=copy.deepcopy(data["meta"]) if "meta" in data else None,
        )

    def check(self) -> None:
        st, out = self.structure, self.output
        if not 1 <= out.snapshot_mode <= st.n_modes:
            raise ConfigError(
                f"output.snapshot_mode = {out.snapshot_mode!r}: must be a mode number in "
                f"[1, {st.n_modes}] (snapshots span one cycle of that mode)"
            )
        if out.structure_snapshots and st.source != "fe":
            raise ConfigError(
                f"output.structure_snapshots = {out.structure_snapshots!r}: the structure "
                "snapshots draw our FE model's shell elements; a Nastran source brings grid "
                "points only (use flow_every for the flow fields)"
            )
        # the sections built apart must describe one case
        if self.mesh.geometry != st.fairing_geometry:
            raise ConfigError("mesh.geometry: differs from the structure's geometry")
        if self.solver.freestream != self.flight:
            raise ConfigError("solver.freestream: differs from [flight]")
        if self.run.kind != "steady" and self.solver.time.dt != self.run.dt:
            raise ConfigError(
                f"solver.time.dt = {self.solver.time.dt!r}: differs from run.dt = {self.run.dt!r}"
            )

    def solver_table(self) -> dict:
        """The ``solver`` table: the settings without the free stream, the time mode and step,
        and the output (set by ``flight``, ``run`` and ``output``)."""
        d = self.solver.to_dict()
        d.pop("freestream")
        d.pop("output")
        d["time"].pop("mode")
        d["time"].pop("dt")
        return d

    def to_dict(self) -> dict:
        """The resolved config: every default filled in (the run record's ``config``)."""
        out: dict = {}
        if self.runner is not None:
            out["runner"] = self.runner
        mesh = self.mesh.to_dict()
        mesh.pop("geometry")
        out.update(
            flight=self.flight.record_dict(),
            structure=self.structure.to_dict(),
            mesh=mesh,
            solver=self.solver_table(),
            interface=self.interface.to_dict(),
            coupling=self.coupling.to_dict(),
            analysis=self.analysis.to_dict(),
            run=self.run.to_dict(),
            output=self.output.to_dict(),
        )
        if self.meta is not None:
            out["meta"] = copy.deepcopy(self.meta)
        return out


def resolve(config: dict) -> dict:
    """``FairingConfig.from_dict(config).to_dict()``: every default of a fairing run filled in
    (idempotent); invalid input raises :class:`~fsi_core.config.ConfigError` naming the field
    and the value."""
    if not isinstance(config, dict):
        raise ConfigError(f"config: expected a table (dict), got {type(config).__name__}")
    return FairingConfig.from_dict(config, name="config").to_dict()
