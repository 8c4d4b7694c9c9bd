"""Validated solver settings (frozen :class:`fsi_core.config.Config` sections).

A complete case is one :class:`SolverSettings` (TOML table ``[cfd]``)::

    [cfd.gas]
    gamma = 1.4
    gas_constant = 287.058
    viscosity = "sutherland"          # "inviscid", "constant" or "sutherland"

    [cfd.freestream]
    mach = 0.5
    q_dyn = 700.0                     # Pa (dimensional mode)
    temperature = 218.6               # K
    alpha_deg = 20.0

    [cfd.numerics]
    riemann = "roe"
    limiter = "venkatakrishnan"

    [cfd.time]
    mode = "unsteady"
    dt = 0.005

    [cfd.boundaries]
    farfield = "farfield"
    fairing = "wall"
    # inflow/outflow kinds take a table (fsi_core.cfd.boundary.conditions), e.g.
    # inlet = { kind = "velocity_inlet", velocity = [10.0, 0.0, 0.0], temperature = 300.0 }

    settings = SolverSettings.from_toml("case.toml", section="cfd")

Every field is validated on construction; an error names the field and value.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from ..config import Config, ConfigError, in_range, nonnegative, one_of, positive, registered
from .boundary import boundary_kinds
from .flux import riemann_solvers
from .gas import GAMMA_AIR, R_AIR, SUTHERLAND_AIR, FlightCondition, GasModel
from .reconstruction import limiters

__all__ = [
    "GasSettings",
    "NewtonSettings",
    "FreeStreamSettings",
    "NumericsSettings",
    "TimeSettings",
    "ReferenceSettings",
    "OutputSettings",
    "SolverSettings",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GasSettings(Config):
    """Ideal gas and transport properties.

    ``viscosity``: ``"inviscid"`` (Euler), ``"constant"`` (``mu``) or
    ``"sutherland"``: ``mu = mu_ref (T/T_ref)^1.5 (T_ref + S)/(T + S)``.
    With ``reynolds`` set, the viscosity is scaled so that the free-stream
    Reynolds number ``rho V L_ref / mu(T_inf)`` equals it (L_ref from
    :class:`ReferenceSettings`), which is how non-dimensional cases are set up.
    """

    gamma: float = field(default=GAMMA_AIR, metadata={"check": in_range(1.0, 3.0, lo_open=True)})
    gas_constant: float = field(default=R_AIR, metadata={"check": positive})
    viscosity: str = field(
        default="inviscid", metadata={"check": one_of("inviscid", "constant", "sutherland")}
    )
    mu: float = field(default=SUTHERLAND_AIR[0], metadata={"check": positive})
    prandtl: float = field(default=0.72, metadata={"check": positive})
    sutherland_t_ref: float = field(default=SUTHERLAND_AIR[1], metadata={"check": positive})
    sutherland_s: float = field(default=SUTHERLAND_AIR[2], metadata={"check": positive})
    reynolds: float | None = field(default=None, metadata={"check": positive})

    def model(self) -> GasModel:
        return GasModel(self.gamma, self.gas_constant)


#: The ``[cfd.freestream]`` section: the project's one flight-condition type
#: (:class:`fsi_core.cfd.gas.FlightCondition`: a flight condition, Mach, q [Pa], T [K] and
#: angles, or a non-dimensional one of ``density`` and ``speed``); this name is kept for
#: existing users.
FreeStreamSettings = FlightCondition


@dataclass(frozen=True)
class NumericsSettings(Config):
    """Spatial discretisation.

    ``order`` 1 or 2 (MUSCL with weighted least-squares gradients);
    ``limiter`` from :data:`fsi_core.cfd.reconstruction.limiters`;
    ``venkat_k`` Venkatakrishnan's constant K (``eps^2 = (K h)^3`` in
    free-stream-normalised variables); ``freeze_limiter`` freezes the limiter
    after that many steady iterations (0: never) to let the residual converge;
    ``entropy_fix`` Harten's fraction for Roe; ``cutoff_mach`` AUSM+-up's
    reference Mach (None: the free-stream Mach number).
    """

    riemann: str = field(default="roe", metadata={"check": registered(riemann_solvers)})
    order: int = field(default=2, metadata={"check": one_of(1, 2)})
    limiter: str = field(default="venkatakrishnan", metadata={"check": registered(limiters)})
    venkat_k: float = field(default=5.0, metadata={"check": positive})
    freeze_limiter: int = field(default=0, metadata={"check": nonnegative})
    entropy_fix: float = field(default=0.1, metadata={"check": in_range(0.0, 0.5)})
    cutoff_mach: float | None = field(default=None, metadata={"check": positive})
    lsq_weight_power: float = field(default=2.0, metadata={"check": in_range(0.0, 4.0)})


@dataclass(frozen=True)
class NewtonSettings(Config):
    """Newton-Krylov inner solver (``TimeSettings.inner_solver = "newton_krylov"``).

    Each inner iteration is one Newton step on the dual-time residual
    ``R*(U) = 0`` (or on ``R(U) = 0`` in a steady solve) with a pseudo-time term,
    ``(V/dtau + a0 V/dt + dR/dU) dU = -R*(U)``, solved by restarted GMRES to the
    Eisenstat-Walker forcing tolerance (choice 2, ``eta_max``, ``ew_gamma``,
    ``ew_alpha``), right-preconditioned by the assembled first-order Jacobian
    (:mod:`fsi_core.cfd.implicit.jacobian`) factorised by ``preconditioner``
    (``"ilu0"`` block ILU(0), ``"sgs"`` block symmetric Gauss-Seidel, ``"jacobi"``
    block Jacobi) in ``preconditioner_parts`` contiguous row parts (block Jacobi
    between parts, one thread each: results depend on this number, not on the
    thread count).

    ``operator``: ``"matrix_free"`` -- the Jacobian-vector products of the full
    (second-order) residual by finite differences, Newton's method proper;
    ``"first_order"`` -- the assembled first-order Jacobian itself (defect
    correction: linear convergence at the rate of the first- vs second-order mismatch).

    Pseudo time: the local CFL follows switched evolution relaxation (SER,
    Mulder & van Leer 1985), ``CFL_k = CFL_0 (||R_0|| / ||R_k||)^ser_exponent``,
    bounded by ``[CFL_0, cfl_max]``; ``cfl_start``/``cfl_max`` in the inner
    iterations of a physical step, ``steady_cfl_start``/``steady_cfl_max`` in a
    steady solve.

    Reuse (``refresh``): the Jacobian and its factors are kept across Newton
    iterations and physical steps and rebuilt when (a) the time-step coefficient
    ``a0/dt`` changed, (b) the last linear solve needed more than
    ``refresh_gmres`` iterations or missed its tolerance, (c) a Newton iteration
    reduced the residual by less than the factor ``refresh_rate``, (d) the
    pseudo-time CFL changed by more than the factor ``refresh_cfl`` since it was
    built, or (e) it is ``max_age`` Newton iterations old.

    ``precision``: storage of the Jacobian blocks and factors (``"float32"`` halves
    the memory; all arithmetic is float64); ``krylov_precision`` that of the GMRES
    basis (``gmres_restart + 1`` vectors of the state's size; float32 measured on the
    coarse fairing: the same GMRES iterations, 420 of 3100 bytes per cell saved).
    ``min_iterations``: Newton iterations before the inner residual test may end a step.

    ``limiter_updates``: the slope limiter is evaluated in the residuals of the first
    ``limiter_updates`` inner iterations of a physical step and frozen for the rest
    of the step (1: the limiter of the state at the start of the step). A limiter
    is not differentiable where it limits; re-evaluated at every Newton iterate it
    makes the residual jump between iterates (measured on the fairing, whose
    limiter is active in most cells: the residual rose at every Newton step), so the
    step's equations are solved with the limiter lagged by those iterations.

    Globalisation of the inner iterations of a physical step (``globalization =
    "line_search"``; ``"none"``: every full update is taken, the CFL follows SER from
    ``cfl_start``). An update (after the per-cell positivity safeguard) is accepted if
    the residual norm decreases sufficiently, ``||R*(U + a dU)|| <= (1 - 1e-4 a (1 -
    eta)) ||R*(U)||`` with ``eta`` the linear residual GMRES reached (Eisenstat & Walker
    1994); else the step length ``a`` is halved, at most ``line_search_steps`` times.
    The CFL is the SER one times a factor that a shortened step multiplies by ``a`` and
    an update no step length accepts by ``cfl_cut`` (0.1, SU2's CFL-adaptation factor
    down); such an update is rejected (the state is kept, the iteration counts, its
    residual is the unchanged one) and the Jacobian/preconditioner rebuilt. The CFL
    stays within ``[cfl_min, cfl_max]``; each physical step starts again at
    ``cfl_start``. Measured on the coarse fairing (Ma 0.4 /
    45 deg, forced motion), where full updates blew a step up (residual 4.2 -> 0.45 ->
    2.5 -> ... -> 32): there the full update raised the residual in 1-4 cells next to the
    shell in the separated flow (90 % of the increase), velocity there changing by ~2x
    its magnitude while density and pressure changed < 16 % (the positivity safeguard
    never acted); a fresh preconditioner or a converged GMRES solve gave the same rise,
    a smaller pseudo-time step (CFL 100) did not. The residual is smooth along the
    update (the deviation from linear grows as ``a^2``) but strongly curved.
    """

    operator: str = field(
        default="matrix_free", metadata={"check": one_of("matrix_free", "first_order")}
    )
    preconditioner: str = field(
        default="ilu0", metadata={"check": one_of("ilu0", "sgs", "jacobi")}
    )
    preconditioner_parts: int = field(default=2, metadata={"check": positive})
    precision: str = field(default="float32", metadata={"check": one_of("float32", "float64")})
    krylov_precision: str = field(
        default="float32", metadata={"check": one_of("float32", "float64")}
    )
    gmres_restart: int = field(default=20, metadata={"check": positive})
    gmres_max_iterations: int = field(default=40, metadata={"check": positive})
    eta_max: float = field(
        default=0.1, metadata={"check": in_range(0.0, 1.0, lo_open=True, hi_open=True)}
    )
    ew_gamma: float = field(default=0.9, metadata={"check": in_range(0.0, 1.0, lo_open=True)})
    ew_alpha: float = field(default=2.0, metadata={"check": in_range(1.0, 2.0, lo_open=True)})
    cfl_start: float = field(default=1.0e3, metadata={"check": positive})
    cfl_max: float = field(default=1.0e6, metadata={"check": positive})
    steady_cfl_start: float = field(default=10.0, metadata={"check": positive})
    steady_cfl_max: float = field(default=1.0e5, metadata={"check": positive})
    ser_exponent: float = field(default=1.0, metadata={"check": in_range(0.0, 2.0)})
    refresh_gmres: int = field(default=25, metadata={"check": positive})
    refresh_rate: float = field(default=0.5, metadata={"check": in_range(0.0, 1.0, lo_open=True)})
    refresh_cfl: float = field(default=4.0, metadata={"check": in_range(1.0, 1e30, lo_open=True)})
    max_age: int = field(default=50, metadata={"check": positive})
    min_iterations: int = field(default=1, metadata={"check": positive})
    limiter_updates: int = field(default=1, metadata={"check": positive})
    globalization: str = field(
        default="line_search", metadata={"check": one_of("line_search", "none")}
    )
    line_search_steps: int = field(default=2, metadata={"check": nonnegative})
    cfl_cut: float = field(
        default=0.1, metadata={"check": in_range(0.0, 1.0, lo_open=True, hi_open=True)}
    )
    cfl_min: float = field(default=1.0, metadata={"check": positive})

    def check(self):
        if self.cfl_min > self.cfl_start:
            raise ConfigError(
                f"NewtonSettings.cfl_min = {self.cfl_min!r}: must be <= cfl_start = "
                f"{self.cfl_start!r}"
            )
        if self.cfl_max < self.cfl_start:
            raise ConfigError(
                f"NewtonSettings.cfl_max = {self.cfl_max!r}: must be >= cfl_start = "
                f"{self.cfl_start!r}"
            )
        if self.steady_cfl_max < self.steady_cfl_start:
            raise ConfigError(
                f"NewtonSettings.steady_cfl_max = {self.steady_cfl_max!r}: must be >= "
                f"steady_cfl_start = {self.steady_cfl_start!r}"
            )


#: largest stable CFL of the explicit SSP-RK3 scheme with this solver's time step
#: ``dt = CFL min_i V_i / sum_f lambda_f S_f`` (in 1-D that CFL is half the usual one,
#: and SSP-RK3 with MUSCL is stable to a usual CFL of about 1, Gottlieb & Shu 1998)
RK3_CFL_LIMIT = 2.0
#: default CFL of the explicit scheme (safety margin below RK3_CFL_LIMIT)
RK3_CFL_DEFAULT = 0.8


@dataclass(frozen=True)
class TimeSettings(Config):
    """Time integration.

    ``mode = "steady"``: local time stepping with the implicit inner solver,
    CFL ramped geometrically from ``cfl`` to ``cfl_max`` over
    ``cfl_ramp_iterations``; stops after ``max_iterations`` or when the
    density residual dropped by ``tolerance_orders``.

    ``mode = "unsteady"``: ``scheme = "dual_time"`` (BDF2 physical step ``dt``,
    first step BDF1, inner pseudo-time iterations with ``pseudo_cfl`` until the
    inner residual dropped ``inner_orders`` orders or ``inner_iterations``) or
    ``scheme = "rk3"`` (explicit SSP-RK3 at ``cfl``, static meshes only).

    ``cfl``: the start CFL of the steady LU-SGS solve and the CFL of
    ``scheme = "rk3"``; unset, it resolves to 5 (implicit) or
    ``RK3_CFL_DEFAULT = 0.8`` (rk3; above ``RK3_CFL_LIMIT`` a warning is logged).

    ``inner_solver``: ``"newton_krylov"`` (:class:`NewtonSettings`, the
    ``newton`` table) or ``"lusgs"`` (matrix-free LU-SGS pseudo-time iterations,
    ``pseudo_cfl*``, ``cfl*``, ``sgs_*``). The inner iterations of a step end when
    the residual dropped ``inner_orders`` orders (converged) or after
    ``inner_iterations`` (capped, counted in the run's convergence summary); a
    capped step that dropped less than ``stall_orders`` orders and less than a tenth of
    that over the second half of its iterations (no progress, not merely slow progress)
    raises :class:`fsi_core.cfd.errors.InnerSolveStalled`.

    ``sgs_limiter_updates``: in the LU-SGS inner iterations of a physical step the slope
    limiter is evaluated in the first ``sgs_limiter_updates`` residuals and frozen for the
    rest of the step (1: the limiter of the state at the start of the step; 0: re-evaluated
    at every inner iteration), as ``NewtonSettings.limiter_updates`` does for Newton-Krylov.
    The LU-SGS operator is that of the first-order flux, blind to the limiter's dependence
    on the state; measured on the coarse fairing (Venkatakrishnan limiter active in ~90 %
    of the cells), re-evaluating it at every inner iteration made the residual of a few
    cells next to the shell grow at every iteration (one cell's share of the squared
    residual norm from 4 % to 65 % in 10 iterations) and stalled the steps (Ma 0.4 / 45 deg:
    0.025 orders in 10 iterations; Ma 0.6 / 0 deg: the residual fell to 0.70 and rose back
    to 0.87); with the limiter frozen within the step the same steps dropped 0.24 and 0.40
    orders, monotonically, whatever the pseudo-time CFL (5 to 1e3). The price: a step
    solves its equations with the start's limiter. There, the end state's residual with its
    own limiter re-evaluated was 1.84 and 0.96 (start 1.20 and 0.87); no inner solver
    reached the unlagged equations (Newton-Krylov: 2 orders in 2 iterations on the lagged
    ones, ending at 2.8 and 1.5 on the re-evaluated ones).

    ``initial_guess``: the state the inner iterations of a physical step start from:
    ``"previous"`` (the state at ``t_n``) or ``"extrapolate"`` (linear extrapolation
    from ``t_{n-1}`` and ``t_n``, ``U_n + (dt / dt_prev) (U_n - U_{n-1})``, a first-order
    accurate predictor of ``U_{n+1}`` where the previous guess is zeroth order; cells
    where it would lower the density or the pressure below half their ``t_n`` values
    start from ``U_n``). The residual target ``inner_orders`` is relative to the first
    inner residual, so a closer guess ends a step closer to its solution for the same
    relative drop. The first step after a start (BDF1) starts from ``U_n``. Measured on
    the coarse fairing's identification run (Ma 0.6 / 90 deg, dt 0.005 s, first 40-60
    steps): with Newton-Krylov, whose steps converge, it cut the residual evaluations
    from 5034 to 3550 and the capped steps from 10 to 5 of 40; with LU-SGS capped at
    10 iterations (1.1 orders per step) it made the first inner residual 3.5x and the
    last 4x larger (the extrapolation amplifies the error the capped steps leave).

    ``steady_solver``: the solver of :meth:`FlowSolver.solve_steady` (same choices).
    Default ``"lusgs"``, measured: on the coarse fairing (separated flow, no steady
    state) Newton-Krylov pseudo-time stagnated at 1-2 orders at ~10x the cost of an
    LU-SGS iteration, which reaches 1.4 orders in 60 iterations; on a flow with a
    steady state (``tests/test_cfd_newton.py``, a bump) it converges 8 orders in a
    fraction of LU-SGS's iterations.

    ``preconditioning``: Weiss & Smith (1995) low-Mach preconditioning of the
    pseudo-time derivative, reference velocity
    ``Ur = min(c, max(|u|, precond_k V_inf, nu/h, L_ref/(pi dt)))``.
    ``sgs_blocks``: number of cell blocks of the multi-threaded LU-SGS (block
    Jacobi between blocks); results are bit-reproducible for a fixed value.
    """

    mode: str = field(default="steady", metadata={"check": one_of("steady", "unsteady")})
    scheme: str = field(default="dual_time", metadata={"check": one_of("dual_time", "rk3")})
    dt: float | None = field(default=None, metadata={"check": positive})
    cfl: float | None = field(default=None, metadata={"check": positive})
    cfl_max: float = field(default=200.0, metadata={"check": positive})
    cfl_ramp_iterations: int = field(default=50, metadata={"check": nonnegative})
    max_iterations: int = field(default=2000, metadata={"check": positive})
    tolerance_orders: float = field(default=6.0, metadata={"check": positive})
    pseudo_cfl: float = field(default=100.0, metadata={"check": positive})
    pseudo_cfl_start: float = field(default=10.0, metadata={"check": positive})
    inner_iterations: int = field(default=40, metadata={"check": positive})
    inner_orders: float = field(default=2.0, metadata={"check": positive})
    min_inner_iterations: int = field(default=2, metadata={"check": positive})
    preconditioning: bool = False
    precond_k: float = field(default=1.0, metadata={"check": positive})
    sgs_blocks: int = field(default=4, metadata={"check": positive})
    sgs_sweeps: int = field(default=2, metadata={"check": positive})
    sgs_limiter_updates: int = field(default=1, metadata={"check": nonnegative})
    inner_solver: str = field(
        default="newton_krylov", metadata={"check": one_of("newton_krylov", "lusgs")}
    )
    stall_orders: float = field(default=0.1, metadata={"check": nonnegative})
    initial_guess: str = field(
        default="previous", metadata={"check": one_of("previous", "extrapolate")}
    )
    steady_solver: str = field(
        default="lusgs", metadata={"check": one_of("newton_krylov", "lusgs")}
    )
    newton: NewtonSettings = field(default_factory=NewtonSettings)

    def check(self):
        explicit = self.mode == "unsteady" and self.scheme == "rk3"
        if self.cfl is None:
            object.__setattr__(self, "cfl", RK3_CFL_DEFAULT if explicit else 5.0)
        if explicit and self.cfl > RK3_CFL_LIMIT:
            log.warning(
                "TimeSettings.cfl = %r: scheme = 'rk3' is explicit and unstable above CFL %s "
                "(default %s)",
                self.cfl,
                RK3_CFL_LIMIT,
                RK3_CFL_DEFAULT,
            )
        if self.mode == "unsteady" and self.dt is None:
            raise ConfigError("TimeSettings.dt = None: an unsteady run needs a physical time step")
        if self.cfl_max < self.cfl:
            raise ConfigError(
                f"TimeSettings.cfl_max = {self.cfl_max!r}: must be >= cfl = {self.cfl!r}"
            )
        if self.pseudo_cfl < self.pseudo_cfl_start:
            raise ConfigError(
                f"TimeSettings.pseudo_cfl = {self.pseudo_cfl!r}: must be >= "
                f"pseudo_cfl_start = {self.pseudo_cfl_start!r}"
            )


@dataclass(frozen=True)
class ReferenceSettings(Config):
    """Reference area, length and moment point for force/moment coefficients."""

    area: float = field(default=1.0, metadata={"check": positive})
    length: float = field(default=1.0, metadata={"check": positive})
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class OutputSettings(Config):
    """Where and how often to write snapshots and checkpoints (0: never)."""

    directory: str | None = None
    vtk_every: int = field(default=0, metadata={"check": nonnegative})
    checkpoint_every: int = field(default=0, metadata={"check": nonnegative})
    save_on_divergence: bool = True


@dataclass(frozen=True)
class SolverSettings(Config):
    """All settings of one flow solve; ``boundaries`` maps patch name -> boundary kind.

    A kind is given by name, or for the inflow/outflow kinds as a table with a
    ``kind`` key and that kind's fields (or its settings object, e.g.
    :class:`~fsi_core.cfd.boundary.VelocityInlet`); a table is stored as that
    validated object. Patches of kind "empty" (2-D front/back) need not be listed. ``threads``:
    numba threads for this solver's kernels (0: automatic, i.e. one thread below
    ``AUTO_THREAD_CELLS`` cells, where the cost of waking threads exceeds the
    work, and all threads above).
    """

    gas: GasSettings = field(default_factory=GasSettings)
    freestream: FlightCondition = field(
        default_factory=lambda: FlightCondition(mach=0.5, nondimensional=True)
    )
    numerics: NumericsSettings = field(default_factory=NumericsSettings)
    time: TimeSettings = field(default_factory=TimeSettings)
    boundaries: dict = field(default_factory=dict)
    reference: ReferenceSettings = field(default_factory=ReferenceSettings)
    output: OutputSettings = field(default_factory=OutputSettings)
    threads: int = field(default=0, metadata={"check": nonnegative})

    def check(self):
        if not isinstance(self.boundaries, dict):
            raise ConfigError(
                f"SolverSettings.boundaries = {self.boundaries!r}: expected a table "
                "patch name -> boundary kind"
            )
        resolved = {}
        for name, kind in self.boundaries.items():
            resolved[name] = _boundary_entry(name, kind)
        # tables become their kind's validated settings object (strings stay strings)
        object.__setattr__(self, "boundaries", resolved)
        if self.time.mode == "unsteady" and self.time.scheme == "rk3" and self.time.preconditioning:
            raise ConfigError(
                "TimeSettings.preconditioning = True: only applies to the implicit "
                "(dual-time or steady) inner iterations, not to scheme = 'rk3'"
            )

    def to_dict(self) -> dict:
        out = super().to_dict()
        out["boundaries"] = {
            k: v.to_dict() if isinstance(v, Config) else v for k, v in self.boundaries.items()
        }
        return out


def _boundary_entry(name, value):
    """One ``boundaries`` entry: a kind name, or a table / settings object of a kind with data."""
    where = f"SolverSettings.boundaries.{name}"
    if not isinstance(name, str):
        raise ConfigError(f"{where} = {value!r}: expected a string patch name")
    if isinstance(value, Config):
        kinds = [k for k in boundary_kinds.names() if boundary_kinds.get(k).settings is type(value)]
        if not kinds:
            raise ConfigError(f"{where} = {value!r}: not the settings of a boundary kind")
        return value
    if isinstance(value, dict):
        data = dict(value)
        kind = data.pop("kind", None)
        if not isinstance(kind, str) or kind not in boundary_kinds:
            raise ConfigError(
                f"{where}.kind = {kind!r}: expected a boundary kind; available: "
                f"{boundary_kinds.names()}"
            )
        cls = boundary_kinds.get(kind).settings
        if cls is None:
            if data:
                raise ConfigError(
                    f"{where}: kind {kind!r} takes no parameters, got {sorted(data)}"
                )
            return kind
        return cls.from_dict(data, name=where)
    if not isinstance(value, str):
        raise ConfigError(f"{where} = {value!r}: expected a kind name or a table with 'kind'")
    if value not in boundary_kinds:
        raise ConfigError(
            f"{where} = {value!r}: unknown boundary kind; available: {boundary_kinds.names()}"
        )
    return value
