"""Validated configuration of a coupled run (one frozen :class:`Config` per section).

A case is one :class:`CaseConfig`, a TOML file or dict with the run-record
sections (Interfaces documentation, *Run config and run record*)::

    runner = "fsi_core.coupling:run_case"      # optional (the data layer's dispatch)

    [flight]            # fsi_core.cfd.gas.FlightCondition: Mach, q [Pa], T [K], angles
    mach = 0.5
    q_dyn = 700.0
    temperature = 218.6
    alpha_deg = 20.0

    [mesh]              # builder (registry name or "package.module:function") + options
    preset = "coarse"
    builder = "file"
    path = "fairing_coarse.msh"
    options = { baffles = ["fairing"] }

    [structure]         # modal model: builder + options, thickness factor, mode selection
    builder = "file"
    path = "fairing_modes.npz"
    tau = 1.0
    n_modes = 4

    [solver]            # fsi_core.cfd.SolverSettings without the free stream
    boundaries = { farfield = "farfield", fairing = "wall" }
    gas = { viscosity = "inviscid" }

    [interface]         # loaded/moving patches, TPS settings, spring deformation
    load_patches = ["fairing"]

    [coupling]          # weak/strong, predictor, integrator, relaxation
    scheme = "weak"
    integrator = "rk4"

    [run]               # kind, physical step, procedure, limits, checkpoints
    kind = "free_response"
    dt = 0.005
    n_steps = 1000
    steady_iterations = 500
    qdot0 = [0.01]

Every field is validated on construction and an error names the field and the
value; :meth:`CaseConfig.to_dict` is the fully resolved configuration that
the run record stores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..cfd.gas import FlightCondition
from ..config import Config, ConfigError, in_range, nonnegative, one_of, positive, registered
from ..deform import DEFAULT_METHOD, RBFConfig, SpringConfig, deformers
from ..interpolation import InterpolationSettings
from ..structure.integrators import integrators
from .schemes import accelerators, predictors
from .signals import excitations

__all__ = [
    "FlightSettings",
    "MeshSettings",
    "StructureSettings",
    "InterfaceSettings",
    "CouplingSettings",
    "ExcitationSettings",
    "RunSettings",
    "AnalysisSettings",
    "CaseConfig",
    "RUN_KINDS",
]

#: Run kinds the coupling loop performs (a subset of the record's KINDS).
RUN_KINDS = ("free_response", "forced_motion", "rigid", "steady")


def _is_table(v):
    return None if isinstance(v, dict) else "must be a table (dict)"


def _is_table_or_none(v):
    return None if v is None or isinstance(v, dict) else "must be a table (dict)"


#: The ``[flight]`` section: the project's one flight-condition type
#: (:class:`fsi_core.cfd.gas.FlightCondition`; this name is kept for existing users).
FlightSettings = FlightCondition


@dataclass(frozen=True)
class MeshSettings(Config):
    """Fluid mesh: a builder from :data:`fsi_core.coupling.cases.mesh_builders` or a dotted path.

    ``preset`` labels the mesh in datasets; ``builder`` defaults to the preset
    name when that is a registered builder. Builder ``"file"`` reads ``path``
    (meshio/gmsh), other builders are called as ``builder(**options)``.
    """

    preset: str = "custom"
    builder: str | None = None
    path: str | None = None
    options: dict = field(default_factory=dict, metadata={"check": _is_table})


@dataclass(frozen=True)
class StructureSettings(Config):
    """Modal model: builder (``"file"``: ModalModel npz at ``path``; ``"rigid_section"``;
    or a dotted path returning a ModalModel) with ``options``; thickness factor
    ``tau`` (fsi_core.structure.thickness.scale_thickness: frequencies x tau,
    shapes / sqrt(tau)); ``n_modes`` keeps the first modes, ``modes`` picks modes
    by index; ``damping_ratios`` overrides the modal damping (one value or one per
    kept mode)."""

    builder: str = "file"
    path: str | None = None
    options: dict = field(default_factory=dict, metadata={"check": _is_table})
    tau: float = field(default=1.0, metadata={"check": positive})
    n_modes: int | None = field(default=None, metadata={"check": positive})
    modes: tuple[int, ...] | None = None
    damping_ratios: tuple[float, ...] | None = field(
        default=None, metadata={"check": in_range(0.0, 1.0, hi_open=True)}
    )

    def check(self):
        if self.n_modes is not None and self.modes is not None:
            raise ConfigError(
                f"StructureSettings.modes = {list(self.modes)!r}: give n_modes or modes, not both"
            )


@dataclass(frozen=True)
class InterfaceSettings(Config):
    """The wetted interface.

    ``load_patches``: wall patches whose loads give the generalized forces
    (default: every wall patch; ``[]`` runs the structure in vacuo).
    ``moving_patches``: patches whose nodes follow the structure (default: the
    load patches). ``sliding_patches`` (planar, e.g. symmetry) and
    ``fixed_patches`` (default: all others) as in
    :class:`fsi_core.deform.MeshDeformer`. ``deformation``: the mesh
    deformation method (:data:`fsi_core.deform.deformers`: ``"rbf"``, RBF
    volume interpolation, settings ``rbf``; ``"spring"``, the paper's spring
    analogy, settings ``spring``). ``monitor_point``: point whose
    displacement is recorded (default: the structural node of largest summed
    mode amplitude). ``gauge_pressure``: loads with ``p - p_inf`` (exact for
    closed or doubly wetted surfaces, better round-off).
    """

    load_patches: tuple[str, ...] | None = None
    moving_patches: tuple[str, ...] | None = None
    sliding_patches: tuple[str, ...] = ()
    fixed_patches: tuple[str, ...] | None = None
    interpolation: InterpolationSettings = field(default_factory=InterpolationSettings)
    deformation: str = field(default=DEFAULT_METHOD, metadata={"check": registered(deformers)})
    spring: SpringConfig = field(default_factory=SpringConfig)
    rbf: RBFConfig = field(default_factory=RBFConfig)
    monitor_point: tuple[float, float, float] | None = None
    gauge_pressure: bool = True


@dataclass(frozen=True)
class CouplingSettings(Config):
    """CFD-CSD coupling scheme.

    ``scheme``: ``"weak"`` (staggered, one CFD solve per step, the paper's) or
    ``"strong"`` (sub-iterations re-doing the CFD step from its start state
    until the force at ``t_{n+1}`` is a fixed point to ``tolerance``,
    relative, accelerated by ``accelerator``). ``predictor``: see
    :mod:`fsi_core.coupling.schemes` (in the strong mode a force predictor
    gives the first iterate). ``integrator``: the Eq. 8 integrator
    (``fsi_core.structure.integrators``). ``omega``: (first) relaxation
    factor; ``omega_max``: Aitken bound; ``reuse``/``filter_tol``: IQN-ILS.
    ``on_nonconvergence``: ``"warn"`` accepts the last iterate of a step that
    did not converge in ``max_subiterations`` (counted in the summary),
    ``"fail"`` ends the run as failed.

    For free responses judged by their decay rate use ``predictor =
    "force_linear"``: the zero-order hold of the default (the paper's scheme)
    creates energy at the interface at first order in ``dt``, a numerical
    negative damping of the coupled modes (issue 11 measured +0.004 to
    +0.013 per cycle on the fairing's mode 1), which the linear force
    predictor reduces to second order (the energy log,
    :func:`fsi_core.coupling.driver.interface_energy`, shows it). The default
    stays ``"none"`` because it enters every resolved config and run id.
    """

    scheme: str = field(default="weak", metadata={"check": one_of("weak", "strong")})
    predictor: str = field(default="none", metadata={"check": registered(predictors)})
    integrator: str = field(default="rk4", metadata={"check": registered(integrators)})
    accelerator: str = field(default="aitken", metadata={"check": registered(accelerators)})
    max_subiterations: int = field(default=20, metadata={"check": positive})
    tolerance: float = field(default=1e-4, metadata={"check": in_range(0.0, 1.0, lo_open=True)})
    omega: float = field(default=0.5, metadata={"check": in_range(0.0, 2.0, lo_open=True)})
    omega_max: float = field(default=1.0, metadata={"check": in_range(0.0, 2.0, lo_open=True)})
    reuse: int = field(default=8, metadata={"check": nonnegative})
    filter_tol: float = field(default=1e-10, metadata={"check": in_range(0.0, 1.0, lo_open=True)})
    on_nonconvergence: str = field(default="warn", metadata={"check": one_of("warn", "fail")})

    def check(self):
        if self.scheme == "strong" and predictors.get(self.predictor).kind != "force":
            raise ConfigError(
                f"CouplingSettings.predictor = {self.predictor!r}: the strong scheme "
                "iterates on the force; use a force predictor ('none', "
                "'force_linear', 'force_quadratic') for its first iterate"
            )


@dataclass(frozen=True)
class ExcitationSettings(Config):
    """Prescribed motion of a forced-motion run (:mod:`fsi_core.coupling.signals`).

    The amplitude per mode is ``amplitude`` (generalized displacement, one value
    or one per mode) or ``displacement`` [m] (peak physical displacement: ``q_i
    = displacement / mode_scale_i``). ``modes``: indices of the driven modes
    (others stay at 0; default all). ``band_hz``: band of random/chirp/3211,
    ``frequency_hz``: harmonic.

    ``"periodic_multisine"`` (the identification input,
    :func:`fsi_core.coupling.signals.multisine_design`): ``period_s`` [s]
    (whole time steps), ``bands_hz`` (one ``[f_low, f_high]`` band of full
    power around each mode), ``band_hz`` (optional range of the floor lines
    at ``floor_level`` relative amplitude) and ``ramp_periods`` (raised-cosine
    start-up, discarded by the estimation).
    """

    signal: str = field(default="random", metadata={"check": registered(excitations)})
    amplitude: tuple[float, ...] | None = field(default=None, metadata={"check": nonnegative})
    displacement: float | None = field(default=None, metadata={"check": positive})
    band_hz: tuple[float, float] | None = field(default=None, metadata={"check": positive})
    frequency_hz: float | None = field(default=None, metadata={"check": positive})
    seed: int = 0
    ramp_fraction: float = field(default=0.1, metadata={"check": in_range(0.0, 1.0)})
    phases: tuple[float, ...] | None = None
    modes: tuple[int, ...] | None = None
    period_s: float | None = field(default=None, metadata={"check": positive})
    bands_hz: tuple[tuple[float, float], ...] | None = field(default=None, metadata={"check": positive})
    floor_level: float = field(default=0.2, metadata={"check": in_range(0.0, 1.0)})
    ramp_periods: float = field(default=1.0, metadata={"check": nonnegative})

    def check(self):
        if (self.amplitude is None) == (self.displacement is None):
            raise ConfigError(
                "ExcitationSettings: give exactly one of amplitude (generalized) "
                "and displacement [m]"
            )
        if self.band_hz is not None:
            if len(self.band_hz) != 2 or not self.band_hz[0] < self.band_hz[1]:
                raise ConfigError(
                    f"ExcitationSettings.band_hz = {list(self.band_hz)!r}: must be "
                    "[f_low, f_high] with 0 < f_low < f_high"
                )
        if self.signal == "periodic_multisine":
            if self.period_s is None:
                raise ConfigError(
                    "ExcitationSettings.period_s = None: the periodic multisine needs its period [s]"
                )
            if self.bands_hz is None and self.band_hz is None:
                raise ConfigError(
                    "ExcitationSettings.bands_hz = None: give the bands of full power (one "
                    "[f_low, f_high] around each mode), or band_hz"
                )
            for b in self.bands_hz or (self.band_hz,):
                lo, hi = b
                if not lo < hi:
                    raise ConfigError(
                        f"ExcitationSettings.bands_hz = {[list(x) for x in self.bands_hz or ()]!r}: "
                        f"band {list(b)!r} needs f_low < f_high"
                    )
                n_lines = math.floor(hi * self.period_s + 1e-9) - math.ceil(lo * self.period_s - 1e-9) + 1
                if n_lines < 2:
                    raise ConfigError(
                        f"ExcitationSettings.period_s = {self.period_s!r}: band {list(b)!r} Hz holds "
                        f"{max(n_lines, 0)} lines at the spacing 1/period_s = {1 / self.period_s:.4g} Hz; "
                        "need at least 2 per driven mode: lengthen the period or widen the band"
                    )
        else:
            for name in ("period_s", "bands_hz"):
                if getattr(self, name) is not None:
                    raise ConfigError(
                        f"ExcitationSettings.{name} = {getattr(self, name)!r}: only the "
                        f"'periodic_multisine' signal takes it (signal = {self.signal!r})"
                    )

    #: Fields that only the periodic multisine reads.
    _MULTISINE_FIELDS = ("period_s", "bands_hz", "floor_level", "ramp_periods")

    def to_dict(self) -> dict:
        """The resolved settings; the multisine-only fields appear only for that signal, so
        the resolved config (and the run id hashed from it) of every other signal is what it
        was before they existed."""
        d = super().to_dict()
        if self.signal != "periodic_multisine":
            for k in self._MULTISINE_FIELDS:
                d.pop(k, None)
        return d


@dataclass(frozen=True)
class RunSettings(Config):
    """Run kind and procedure (the design notes "Run procedure").

    1. ``steady_iterations`` (> 0) steady iterations with the structure frozen
       (stop at ``steady_orders`` orders of residual drop), or ``initial_state``:
       a flow checkpoint (``FlowSolver.save_checkpoint``) to start from;
    2. ``frozen_steps`` unsteady steps with the structure frozen;
    3. with a non-zero ``q0`` (or a forced motion not starting at 0) the mesh is
       moved there over ``ramp_steps`` steps (raised cosine, ends at rest);
    4. release with ``q0``/``qdot0`` (free response), or the prescribed motion
       (forced motion), or a frozen structure (rigid); ``n_steps`` steps of
       ``dt``, recorded every step from the release (t = 0).

    ``max_displacement`` [m]: the run stops early as a divergent result when
    the largest wall-node displacement exceeds it (before the mesh would
    invert; status "mesh_inverted", summary ``stop = "amplitude_limit"``), unless
    the release's own undamped envelope reaches it: then the release was too
    large for the limit and the run is "failed" (``stop = "release_reaches_limit"``),
    no stability verdict.
    ``checkpoint_every`` steps a coupled checkpoint is written to
    ``directory`` (also the state on divergence); with ``resume`` a run whose
    directory holds a checkpoint of the same case continues from it.

    ``dof0`` / ``dof_rate0``: the release in physical DOFs instead of modal
    ``q0`` / ``qdot0``, for rigid-section models (a typical section:
    ``{"alpha": 0.01}`` [rad], ``{"h": 0.002}`` [m, down], or their rates;
    a plain rigid model: its DOFs ``y``, ``rz`` ...), projected on the modes by
    :func:`fsi_core.structure.typical_section.physical_to_modal` when the run
    starts. Left out of the resolved config when not given.
    """

    kind: str = field(default="free_response", metadata={"check": one_of(*RUN_KINDS)})
    dt: float | None = field(default=None, metadata={"check": positive})
    n_steps: int = field(default=0, metadata={"check": nonnegative})
    steady_iterations: int = field(default=0, metadata={"check": nonnegative})
    steady_orders: float = field(default=4.0, metadata={"check": positive})
    initial_state: str | None = None
    frozen_steps: int = field(default=0, metadata={"check": nonnegative})
    q0: tuple[float, ...] = ()
    qdot0: tuple[float, ...] = ()
    ramp_steps: int = field(default=10, metadata={"check": positive})
    excitation: ExcitationSettings | None = None
    max_displacement: float | None = field(default=None, metadata={"check": positive})
    checkpoint_every: int = field(default=0, metadata={"check": nonnegative})
    directory: str | None = None
    resume: bool = True
    show_progress: bool | None = None
    dof0: dict | None = field(default=None, metadata={"check": _is_table_or_none})
    dof_rate0: dict | None = field(default=None, metadata={"check": _is_table_or_none})

    _PHYSICAL_FIELDS = ("dof0", "dof_rate0")

    def to_dict(self) -> dict:
        """The resolved settings; ``dof0``/``dof_rate0`` only when given (run ids of runs
        without them are what they were before the fields existed)."""
        d = super().to_dict()
        for k in self._PHYSICAL_FIELDS:
            if getattr(self, k) is None:
                d.pop(k, None)
        return d

    def check(self):
        for name, modal in (("dof0", "q0"), ("dof_rate0", "qdot0")):
            v = getattr(self, name)
            if v is None:
                continue
            if self.kind != "free_response":
                raise ConfigError(f"RunSettings.{name} = {v!r}: only a free-response run is "
                                  f"released with an initial state (kind = {self.kind!r})")
            if any(getattr(self, modal)):
                raise ConfigError(f"RunSettings.{name}: give the release in physical DOFs or "
                                  f"{modal} (modal), not both")
            for k, x in v.items():
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ConfigError(f"RunSettings.{name}[{k!r}] = {x!r}: must be a finite "
                                      "number")
        if self.kind != "steady":
            if self.dt is None:
                raise ConfigError(
                    f"RunSettings.dt = None: a {self.kind} run needs a physical time step"
                )
            if self.n_steps < 1:
                raise ConfigError(
                    f"RunSettings.n_steps = {self.n_steps!r}: a {self.kind} run needs >= 1 step"
                )
        elif self.steady_iterations < 1 and self.initial_state is None:
            raise ConfigError("RunSettings.steady_iterations = 0: a steady run needs iterations")
        if self.kind == "forced_motion" and self.excitation is None:
            raise ConfigError(
                "RunSettings.excitation = None: a forced-motion run needs [run.excitation]"
            )
        if self.kind != "forced_motion" and self.excitation is not None:
            raise ConfigError(
                f"RunSettings.excitation: only a forced-motion run takes one (kind = {self.kind!r})"
            )
        if self.steady_iterations > 0 and self.initial_state is not None:
            raise ConfigError(
                "RunSettings.initial_state: give a flow checkpoint or steady_iterations, not both"
            )
        if self.checkpoint_every and self.directory is None:
            raise ConfigError(
                f"RunSettings.checkpoint_every = {self.checkpoint_every}: needs a "
                "directory for the checkpoints"
            )
        for name in ("q0", "qdot0"):
            v = getattr(self, name)
            if any(not math.isfinite(x) for x in v):
                raise ConfigError(f"RunSettings.{name} = {list(v)!r}: must be finite")
        if self.kind != "free_response" and (any(self.q0) or any(self.qdot0)):
            raise ConfigError(
                f"RunSettings.q0/qdot0: only a free-response run is released with an "
                f"initial state (kind = {self.kind!r})"
            )


@dataclass(frozen=True)
class AnalysisSettings(Config):
    """Judging the response (fsi_core.analysis.decay_rate per mode).

    The window starts at ``t_start`` [s after release] or, by default, after
    ``transient_fraction`` of the record; ``min_cycles`` the fewest cycles a
    fit must span. Each mode's class is the verdict of ``delta ± 2 stderr``
    (:mod:`fsi_core.analysis.verdict`); ``tol`` [1/cycle] is the band of the
    "critical" description next to it (``DecayResult.critical``), not a class.
    """

    t_start: float | None = field(default=None, metadata={"check": nonnegative})
    transient_fraction: float = field(
        default=0.25, metadata={"check": in_range(0.0, 1.0, hi_open=True)}
    )
    tol: float = field(default=1e-3, metadata={"check": nonnegative})
    min_cycles: float = field(default=3.0, metadata={"check": positive})


@dataclass(frozen=True)
class CaseConfig(Config):
    """All sections of one coupled run (see the module docstring).

    ``solver`` is a table of :class:`fsi_core.cfd.SolverSettings` without
    ``freestream`` (that comes from ``flight``); its ``time`` section is set
    from ``run`` (unsteady dual time stepping with ``dt = run.dt``).
    ``runner`` (the data layer's dispatch entry) and ``meta`` (free-form
    user information) are carried along unchanged.
    """

    flight: FlightCondition | None = None
    mesh: MeshSettings = field(default_factory=MeshSettings)
    structure: StructureSettings = field(default_factory=StructureSettings)
    solver: dict = field(default_factory=dict, metadata={"check": _is_table})
    interface: InterfaceSettings = field(default_factory=InterfaceSettings)
    coupling: CouplingSettings = field(default_factory=CouplingSettings)
    run: RunSettings = field(default_factory=RunSettings)
    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    runner: str | None = None
    meta: dict = field(default_factory=dict, metadata={"check": _is_table})

    def check(self):
        if self.flight is None:
            raise ConfigError("CaseConfig.flight = None: the [flight] section is required")
        if "freestream" in self.solver:
            raise ConfigError("CaseConfig.solver.freestream: set the free stream in [flight]")
        self.solver_settings()  # validates the solver table now

    def solver_settings(self):
        """The validated :class:`fsi_core.cfd.SolverSettings` of this case."""
        from ..cfd import SolverSettings

        d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.solver.items()}
        d["freestream"] = self.flight.freestream_table()
        time = dict(d.get("time", {}))
        if self.run.kind == "steady":
            time.setdefault("mode", "steady")
        else:
            if time.get("mode", "unsteady") != "unsteady":
                raise ConfigError(
                    f"CaseConfig.solver.time.mode = {time['mode']!r}: a {self.run.kind} "
                    "run steps in time; use 'unsteady' (or leave it out)"
                )
            if time.get("dt") is not None and float(time["dt"]) != float(self.run.dt):
                raise ConfigError(
                    f"CaseConfig.solver.time.dt = {time['dt']!r}: differs from run.dt = "
                    f"{self.run.dt!r}; set the physical step in [run] only"
                )
            time["mode"] = "unsteady"
            time["dt"] = float(self.run.dt)
            if time.get("scheme", "dual_time") != "dual_time":
                raise ConfigError(
                    f"CaseConfig.solver.time.scheme = {time['scheme']!r}: moving meshes "
                    "need 'dual_time'"
                )
        d["time"] = time
        if self.run.directory is not None:
            out = dict(d.get("output", {}))
            out.setdefault("directory", str(self.run.directory))
            d["output"] = out
        try:
            return SolverSettings.from_dict(d, name="solver")
        except ConfigError as exc:
            raise ConfigError(f"CaseConfig.{exc}") from None

    def resolved(self) -> dict:
        """Fully resolved configuration (every default filled in, solver included)."""
        out = self.to_dict()
        solver = self.solver_settings().to_dict()
        solver.pop("freestream", None)
        out["solver"] = solver
        return out
