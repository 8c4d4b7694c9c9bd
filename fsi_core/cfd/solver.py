"""The flow solver: steady (local time stepping) and unsteady (dual time stepping, ALE).

Typical use::

    solver = FlowSolver(mesh, settings)          # state = free stream
    solver.solve_steady()                        # converge the frozen flow
    for n in range(n_steps):                     # coupling loop (issue 5)
        loads = solver.wall_loads(["fairing"])   # -> generalized forces
        ...                                      # structure t_n -> t_n+1
        solver.step(dt, nodes_next=x_next)       # mesh moves to x_next at t_n+1

Dual time stepping (Jameson 1991): each physical step solves
``R*(U) = (a0 V^{n+1} U + a1 V^n U^n + a2 V^{n-1} U^{n-1}) / dt + R(U) = 0``
(BDF2, BDF1 on the first step, variable-step coefficients when ``dt``
changes) by pseudo-time iterations with the implicit LU-SGS inner solver.

ALE and the discrete GCL: the volume swept by face ``f`` moving from
``x^n`` to ``x^{n+1}`` is ``dV_f^{n+1}`` (:meth:`Mesh.face_swept_volume`), and the
face's grid volume flux is ``q_f = (a0 dV_f^{n+1} - a2 dV_f^n) / dt``; then
``sum_f s_f q_f = (a0 V^{n+1} + a1 V^n + a2 V^{n-1}) / dt`` exactly (since
``a0 + a1 + a2 = 0``), so a uniform flow stays uniform on any moving mesh.
The normal grid speed entering the fluxes is ``vg_f = q_f / S_f^{n+1}``.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import math
import os
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from .. import code_version
from ..config import ConfigError
from ..progress import progress
from . import kernels as K
from .errors import DivergenceError, InnerSolveStalled
from .gas import flow_direction, lift_direction, side_direction
from .implicit import kernels as IK
from .implicit.gmres import ew_forcing
from .implicit.newton import NewtonKrylov
from .residual import Discretization
from .settings import SolverSettings

__all__ = [
    "FlowSolver",
    "SteadyResult",
    "StepResult",
    "WallLoads",
    "CHECKPOINT_FORMAT",
    "convergence_summary",
]

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "fairing-fsi-cfd-checkpoint"
#: an inner residual below this fraction of the size of its terms (the sum of the absolute
#: face fluxes of each cell, normed alike) is at round-off: the step is converged even if
#: it could not drop ``inner_orders`` (a sum of ~10 terms carries ~1e-15 of their size;
#: 1e-12 leaves three orders of margin)
ROUNDOFF_LEVEL = 1e-12
AUTO_THREAD_CELLS = 20000  # below this many cells one thread is faster (measured, 2 cores)
CHECKPOINT_VERSION = 1


@dataclass
class SteadyResult:
    """Outcome of :meth:`FlowSolver.solve_steady`: ``residual_drop_orders`` below the first
    residual, ``residual`` the final (normalised) level, ``linear_iterations`` (Newton-Krylov)."""

    converged: bool
    iterations: int
    residual_drop_orders: float
    wall_s: float
    residuals: list = field(default_factory=list)
    residual: float = float("nan")
    linear_iterations: int = 0


@dataclass
class StepResult:
    """Outcome of one physical step.

    ``inner_iterations``: inner iterations (LU-SGS sweeps or Newton steps);
    ``residual_drop_orders``: ``log10(||R*_0|| / ||R*_end||)``; ``converged``: the
    drop reached ``time.inner_orders`` (else the step hit the cap ``time.inner_iterations``:
    ``capped``); ``linear_iterations``: GMRES iterations of the step (Newton-Krylov);
    ``residual_evaluations``: residual evaluations of the step (including the matrix-free
    Jacobian-vector products), the step's cost in residuals; ``residuals``: the inner
    residual history (normalised).
    """

    step: int
    time: float
    inner_iterations: int
    residual_drop_orders: float
    converged: bool
    wall_s: float
    linear_iterations: int = 0
    residual_evaluations: int = 0
    residuals: list = field(default_factory=list)

    @property
    def capped(self) -> bool:
        """The step ended at the inner-iteration cap without reaching its target."""
        return not self.converged


@dataclass
class WallLoads:
    """Per-face loads on wall patches (arrays over the selected faces).

    ``traction`` is the force per unit area the fluid exerts on the wall,
    ``(p - p_ref) n - tau . n`` with ``n`` the unit normal out of the fluid
    (into the body) and ``p_ref`` the free-stream pressure if ``gauge`` else 0;
    the face force is ``traction * area``. ``pressure`` is the absolute wall
    pressure, ``shear`` the viscous part ``tau . n`` (0 on slip walls).
    """

    faces: np.ndarray  # (nf,) face ids
    pressure: np.ndarray  # (nf,)
    traction: np.ndarray  # (nf, 3)
    shear: np.ndarray  # (nf, 3)
    area_vec: np.ndarray  # (nf, 3)
    area: np.ndarray  # (nf,)
    centre: np.ndarray  # (nf, 3)
    p_ref: float


#: a run whose fraction of capped steps exceeds this is warned about (most steps missed)
CAPPED_WARN_FRACTION = 0.5


def convergence_summary(inner_iterations, inner_drop, inner_converged, *, skip: int = 0) -> dict:
    """Inner-solve convergence of a run from its per-step histories.

    Returns ``steps``, ``capped_fraction`` (steps that hit the inner-iteration cap
    without reaching their residual target), ``median_residual_drop`` (orders),
    ``inner_iterations_mean`` and ``most_capped`` (``capped_fraction >
    CAPPED_WARN_FRACTION``); ``skip`` leading steps are left out.
    """
    it = np.asarray(inner_iterations, dtype=float)[skip:]
    drop = np.asarray(inner_drop, dtype=float)[skip:]
    conv = np.asarray(inner_converged, dtype=bool)[skip:]
    n = int(conv.size)
    if n == 0:
        return {
            "steps": 0,
            "capped_fraction": 0.0,
            "median_residual_drop": float("nan"),
            "inner_iterations_mean": float("nan"),
            "most_capped": False,
        }
    frac = float(np.count_nonzero(~conv)) / n
    return {
        "steps": n,
        "capped_fraction": frac,
        "median_residual_drop": float(np.median(drop)),
        "inner_iterations_mean": float(it.mean()),
        "most_capped": frac > CAPPED_WARN_FRACTION,
    }


def _stalled(residuals, drop: float, stall_orders: float) -> bool:
    """A capped inner solve made no progress: it dropped less than ``stall_orders`` orders
    *and* its residual fell by less than a tenth of that over the second half of its
    iterations (rose, stagnated or crept).

    A solve that converges slowly but steadily (LU-SGS on the fairing's separated flow
    drops 0.05-0.3 orders in 10 iterations, 0.04 orders over the last five when it
    drops 0.08) is counted as capped in the run's convergence summary, not as a failure.
    """
    if drop >= stall_orders:
        return False
    r = [float(v) for v in residuals]
    if len(r) < 2 or not (r[-1] > 0 and r[len(r) // 2] > 0):
        return True
    return math.log10(r[len(r) // 2] / r[-1]) < 0.1 * stall_orders


def _with_threads(method):
    """Decorator: run a solver method under the solver's numba thread count."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._threads():
            return method(self, *args, **kwargs)

    return wrapper


class FlowSolver:
    """Compressible finite-volume flow solver on a :class:`fsi_core.mesh.Mesh`.

    Parameters
    ----------
    mesh : fsi_core.mesh.Mesh
        The mesh; the solver moves it (``mesh.update_geometry``) under ALE.
    settings : SolverSettings or dict
        Validated settings (a dict is validated through ``SolverSettings.from_dict``).
    """

    #: Per-cell state arrays a restart needs (checkpoint files and in-memory snapshots).
    _STATE_ARRAYS = ("u", "u_n", "u_nm1", "vol_n", "vol_nm1", "swept_n", "xc_n", "xc_nm1")

    def __init__(self, mesh, settings: SolverSettings | dict):
        if isinstance(settings, dict):
            settings = SolverSettings.from_dict(settings)
        if not isinstance(settings, SolverSettings):
            raise ConfigError(
                f"settings: expected SolverSettings or dict, got {type(settings).__name__}"
            )
        self.mesh = mesh
        self.settings = settings
        self.gas = settings.gas.model()
        self.freestream = settings.freestream.freestream(self.gas)
        self.disc = Discretization(mesh, settings, self.freestream)
        nc, nf = mesh.n_cells, mesh.n_faces
        self.u = np.tile(self.freestream.conservative(), (nc, 1))
        # time levels (BDF2) and ALE history
        self.u_n = self.u.copy()
        self.u_nm1 = self.u.copy()
        self.vol_n = mesh.cell_volume.copy()
        self.vol_nm1 = mesh.cell_volume.copy()
        self.swept_n = np.zeros(nf)
        self.swept_np1 = np.zeros(nf)
        self.xc_n = mesh.face_centre[mesh.n_interior :].copy()
        self.xc_nm1 = self.xc_n.copy()
        self.time = 0.0
        self.step_count = 0
        self.dt_prev: float | None = None
        self.iteration = 0  # steady iterations done
        self.history: dict[str, list] = {
            "iteration": [],
            "residual": [],
            "cfl": [],
            "step": [],
            "time": [],
            "inner_iterations": [],
            "inner_drop": [],
            "inner_converged": [],
            "linear_iterations": [],
        }
        self._cfl_scale = 1.0
        self.last_good: dict | None = None
        # implicit work arrays
        self.rstar = np.zeros((nc, 5))
        self.du = np.zeros((nc, 5))
        self.du_prev = None  # LU-SGS work arrays, allocated on first use (_lusgs_arrays)
        self.fc = None  # cell flux tensor for the SGS sweeps
        self.lam_split = np.zeros(nf)
        self.lam_dt = np.zeros(nf)
        self.lam_sum = np.zeros(nc)
        self.dt_sum = np.zeros(nc)
        self.dtau = np.zeros(nc)
        self.alpha = None
        self.beta = None
        self.ur = np.zeros(nc)
        nb_ = max(1, min(settings.time.sgs_blocks, nc))
        self.block_ptr = np.linspace(0, nc, nb_ + 1).astype(np.int64)
        fs = self.freestream
        h_inf = (
            fs.pressure * self.gas.gamma / ((self.gas.gamma - 1.0) * fs.density) + 0.5 * fs.speed**2
        )
        v_ref = max(fs.speed, fs.sound_speed)
        self._res_scale = np.array(
            [
                fs.density,
                fs.density * v_ref,
                fs.density * v_ref,
                fs.density * v_ref,
                fs.density * v_ref * h_inf,
            ]
        )
        # scale of the conservative variables (rho, rho v, rho H): the residual scale / v_ref
        self._u_scale = self._res_scale * np.array([1.0, 1.0, 1.0, 1.0, 1.0 / v_ref])
        self._nk: NewtonKrylov | None = None  # allocated on first use (_newton)
        self._u_trial = np.zeros((nc, 5))  # the Newton iterate before its update
        #: counters of the Newton-Krylov inner solve's globalisation (NewtonSettings)
        self.newton_stats = {"iterations": 0, "backtracked": 0, "rejected": 0}
        self._moving = False
        self._u_good = self.u.copy()
        self._nodes_at_n = None
        self._flux_valid = False  # disc.flux belongs to the current state
        # disc.phi is the (lagged) limiter the current state was solved with (Newton-Krylov
        # steps freeze it within a step): the loads are then recomputed with it
        self._phi_lagged = False
        self.threads = self._thread_count()
        self._set_precond_bounds(None)

    def _thread_count(self) -> int:
        """Numba threads for this solver (``settings.threads``, or automatic).

        Automatic: one thread below ``AUTO_THREAD_CELLS`` cells or when the machine
        is oversubscribed (1-minute load average above 1.5 x the cores; waking
        threads that then wait for a core costs more than they gain), all threads
        otherwise. The results do not depend on the thread count (fixed SGS blocks,
        serial reductions), so the choice only changes the speed.
        """
        n_max = numba.config.NUMBA_NUM_THREADS
        cap = os.environ.get("FSI_NUM_THREADS", "")
        if cap.isdigit() and int(cap) > 0:  # a sweep worker's share of the cores
            n_max = min(n_max, int(cap))
        if self.settings.threads > 0:
            return min(self.settings.threads, n_max)
        if self.mesh.n_cells < AUTO_THREAD_CELLS:
            return 1
        try:
            busy = os.getloadavg()[0] > 1.5 * (os.cpu_count() or 1)
        except OSError:
            busy = False
        return 1 if busy else n_max

    @contextlib.contextmanager
    def _threads(self):
        """Run numba kernels with this solver's thread count, restoring the caller's."""
        old = numba.get_num_threads()
        self.threads = self._thread_count()
        numba.set_num_threads(self.threads)
        try:
            yield
        finally:
            numba.set_num_threads(old)

    # ------------------------------------------------------------------ state
    def set_primitive(self, w: np.ndarray) -> None:
        """Set the state from primitive values ``(rho, u, v, w, p)`` per cell (or one row)."""
        w = np.broadcast_to(np.asarray(w, dtype=float), (self.mesh.n_cells, 5))
        from .gas import prim_to_cons

        self.u[:] = prim_to_cons(np.ascontiguousarray(w), self.gas.gamma)
        self.u_n[:] = self.u
        self.u_nm1[:] = self.u
        self._u_good[:] = self.u
        self._flux_valid = False
        self._phi_lagged = False

    def primitive(self) -> np.ndarray:
        """Current primitive state ``(rho, u, v, w, p)``, (n_cells, 5)."""
        return self.disc.primitives(self.u, np.empty_like(self.u))

    def set_freestream(self, state) -> None:
        """Replace the far-field state (a time-dependent free stream; the mesh stays put).

        ``state`` is a :class:`~fsi_core.cfd.gas.FreeStream` of this solver's gas (e.g.
        ``FreeStream.from_flight(solver.gas, mach, q_dyn, T, alpha_deg)``). The far-field
        boundary kernels read the new primitive state from the next residual on; the wall
        loads' gauge pressure, the force coefficients' reference and the preconditioning
        bounds follow it, and the AUSM cut-off Mach follows it when
        ``numerics.cutoff_mach`` is not set. The cell state is not touched (the flow
        adjusts through the boundary), nor the residual-norm scale (fixed at the start so
        that residual histories stay comparable). The far-field state is not part of a
        checkpoint: a restart of a time-dependent run sets it again.
        """
        from .flux import riemann_params
        from .gas import FreeStream

        if not isinstance(state, FreeStream):
            raise ConfigError(
                f"set_freestream: expected a FreeStream, got {type(state).__name__}"
            )
        if state.gas.gamma != self.gas.gamma or state.gas.gas_constant != self.gas.gas_constant:
            raise ConfigError(
                "set_freestream: the state's gas (gamma, R) differs from the solver's "
                f"({state.gas.gamma}, {state.gas.gas_constant}) vs "
                f"({self.gas.gamma}, {self.gas.gas_constant})"
            )
        self.freestream = state
        d = self.disc
        d.freestream = state
        d.winf[:] = state.primitive()  # in place: the boundary groups hold this array
        num = self.settings.numerics
        if num.cutoff_mach is None:
            rp = riemann_params(self.gas.gamma, num.entropy_fix, min(state.mach, 1.0))
            d.rp[:3] = rp[:3]  # rp[3:5] are the preconditioning bounds, reset below
        self._set_precond_bounds(self.dt_prev)
        self._flux_valid = False

    # ------------------------------------------------------------------ norms/checks
    def _norm(self, r: np.ndarray) -> float:
        """Scaled RMS residual ``sqrt(sum_v mean_i (r_iv / (V_i s_v))^2)``."""
        return float(K.scaled_rms(r, self.mesh.cell_volume, self._res_scale))

    def _divergence(self, reason, cell, iteration, payload):
        path = None
        self.last_good = payload
        out = self.settings.output
        if out.save_on_divergence and out.directory is not None:
            d = Path(out.directory)
            d.mkdir(parents=True, exist_ok=True)
            path = str(d / f"diverged_step{self.step_count:06d}.npz")
            _write_checkpoint(path, payload)
        where = (
            f"step {self.step_count} (t = {self.time:.6g}), inner iteration {iteration}"
            if self.settings.time.mode == "unsteady"
            else f"steady iteration {self.iteration}"
        )
        x = self.mesh.cell_centroid[cell]
        raise DivergenceError(
            f"flow solution diverged ({reason}) in cell {cell} at x = ({x[0]:.4g}, {x[1]:.4g}, "
            f"{x[2]:.4g}), {where}; last good state "
            + (f"saved to {path}" if path else "kept in solver.last_good"),
            step=self.step_count if self.settings.time.mode == "unsteady" else self.iteration,
            iteration=iteration,
            cell=int(cell),
            reason=reason,
            time=self.time,
            checkpoint=path,
        )

    def _check(self, r: np.ndarray, norm: float, iteration: int, payload_fn) -> None:
        w = self.disc.w
        if math.isfinite(norm) and w[:, 0].min() > 0.0 and w[:, 4].min() > 0.0:
            return
        bad_nan = np.flatnonzero(~np.isfinite(r).all(axis=1) | ~np.isfinite(w).all(axis=1))
        if bad_nan.size:
            reason, cell = "nan", bad_nan[0]
        elif w[:, 0].min() <= 0.0:
            reason, cell = "negative_density", int(np.argmin(w[:, 0]))
        else:
            reason, cell = "negative_pressure", int(np.argmin(w[:, 4]))
        self._divergence(reason, int(cell), iteration, payload_fn())

    # ------------------------------------------------------------------ implicit iteration
    def _set_precond_bounds(self, dt) -> None:
        """Reference-velocity bounds of the preconditioned flux (``roe_precond``): ``K V_inf``
        and, for dual time stepping, the unsteady bound ``L_ref / (pi dt)``
        (Venkateswaran & Merkle 1999)."""
        rp = self.disc.rp
        rp[3] = self.settings.time.precond_k * self.freestream.speed
        rp[4] = 0.0 if dt is None else self.settings.reference.length / (math.pi * dt)

    def _inner_residual(self, bdf) -> float:
        """Residual (steady) or dual-time residual R* at the current state; returns the norm."""
        self._set_precond_bounds(None if bdf is None else bdf[3])
        r = self.disc.residual(self.u)
        self._flux_valid = True
        if bdf is not None:
            a0, a1, a2, dt = bdf
            K.dual_time_residual(
                r,
                self.u,
                self.u_n,
                self.u_nm1,
                self.mesh.cell_volume,
                self.vol_n,
                self.vol_nm1,
                a0,
                a1,
                a2,
                dt,
                self.rstar,
            )
            return self._norm(self.rstar)
        np.copyto(self.rstar, r)
        return self._norm(r)

    def _roundoff_floor(self) -> float:
        """``ROUNDOFF_LEVEL`` times the norm of the cells' summed absolute fluxes of the last
        residual evaluation (``disc.flux``)."""
        d = self.disc
        a = np.empty_like(self.du)  # allocation once per step
        K.gather_abs(d.cf_ptr, d.cf_idx, d.flux, a)
        return ROUNDOFF_LEVEL * self._norm(a)

    def _lusgs_arrays(self) -> None:
        if self.fc is None:
            nc = self.mesh.n_cells
            self.du_prev = np.zeros((nc, 5))
            self.fc = np.zeros((nc, 3, 5))
            self.alpha = np.zeros(nc)
            self.beta = np.zeros(nc)

    def _inner_update(self, cfl: float, bdf) -> int:
        """One LU-SGS pseudo-time update of ``self.u`` from ``self.rstar``."""
        self._lusgs_arrays()
        ts = self.settings.time
        d = self.disc
        m = self.mesh
        w = d.w
        if ts.preconditioning:
            u_unst = 0.0
            if bdf is not None:
                u_unst = self.settings.reference.length / (math.pi * bdf[3])
            K.reference_velocity(
                w,
                d.h,
                d.gamma,
                d.vp,
                d.nu_fac,
                ts.precond_k * self.freestream.speed,
                u_unst,
                self.ur,
            )
        else:
            self.ur[:] = np.inf
        d.spectral_radii(w, self.ur, self.lam_split, self.lam_dt)
        K.cell_sum(d.cf_ptr, d.cf_idx, self.lam_split, self.lam_sum)
        K.cell_sum(d.cf_ptr, d.cf_idx, self.lam_dt, self.dt_sum)
        np.divide(cfl * m.cell_volume, self.dt_sum, out=self.dtau)
        a0_dt = 0.0 if bdf is None else bdf[0] / bdf[3]
        IK.diagonal(
            m.cell_volume,
            self.dtau,
            self.lam_sum,
            a0_dt,
            self.u,
            self.ur,
            d.gamma,
            d.r_gas,
            bool(ts.preconditioning),
            self.alpha,
            self.beta,
        )
        IK.cell_flux_tensor(self.u, d.gamma, self.fc)
        IK.sgs_sweeps(
            ts.sgs_sweeps,
            self.block_ptr,
            d.cf_ptr,
            d.cf_idx,
            d.cf_sign,
            m.face_left,
            m.face_right,
            m.n_interior,
            m.face_normal,
            m.face_area,
            d.vgn,
            self.lam_split,
            self.u,
            self.fc,
            self.rstar,
            self.alpha,
            self.beta,
            d.gamma,
            self.du,
            self.du_prev,
        )
        self._flux_valid = False
        return IK.apply_update(self.u, self.du, d.gamma, 0.2, 1.0)

    # ------------------------------------------------------------------ Newton-Krylov
    def _newton(self) -> NewtonKrylov:
        """The Newton-Krylov machinery (Jacobian, factors, Krylov basis), built on first use."""
        if self._nk is None:
            self._nk = NewtonKrylov(
                self.disc, self.settings.time.newton, self._u_scale, self._res_scale
            )
        return self._nk

    def _pseudo_time_step(self, cfl: float, bdf) -> None:
        """Local pseudo time step ``dtau = CFL V / sum_f lambda_f S_f`` into ``self.dtau``
        (preconditioned radii and reference velocity ``self.ur`` with low-Mach
        preconditioning, else ``ur = inf``); needs ``disc.w`` of the current state."""
        ts = self.settings.time
        d = self.disc
        if ts.preconditioning:
            u_unst = 0.0 if bdf is None else self.settings.reference.length / (math.pi * bdf[3])
            K.reference_velocity(
                d.w, d.h, d.gamma, d.vp, d.nu_fac, ts.precond_k * self.freestream.speed,
                u_unst, self.ur,
            )
        else:
            self.ur[:] = np.inf
        d.spectral_radii(d.w, self.ur, self.lam_split, self.lam_dt)
        K.cell_sum(d.cf_ptr, d.cf_idx, self.lam_dt, self.dt_sum)
        np.divide(cfl * self.mesh.cell_volume, self.dt_sum, out=self.dtau)

    def _newton_update(self, norm, norm_prev, eta_prev, cfl, bdf, target, steady):
        """One Newton-Krylov inner iteration from ``self.rstar`` (module ``implicit.newton``),
        the full update applied (with the positivity safeguard); returns ``(eta, GmresResult)``."""
        eta, res = self._newton_direction(norm, norm_prev, eta_prev, cfl, bdf, target, steady)
        IK.apply_update(self.u, self.du, self.disc.gamma, 0.2, 1.0)
        self._flux_valid = False
        return eta, res

    def _newton_direction(self, norm, norm_prev, eta_prev, cfl, bdf, target, steady):
        """The Newton-Krylov update ``self.du`` from ``self.rstar`` (the state is not
        changed); returns ``(eta, GmresResult)``."""
        ns = self.settings.time.newton
        nk = self._newton()
        self._pseudo_time_step(cfl, bdf)
        a0_dt = 0.0 if bdf is None else bdf[0] / bdf[3]
        if nk.valid and steady is False:
            key_cfl = nk.built_key[1]  # unsteady: the pseudo-time term does not force a rebuild
        else:
            key_cfl = cfl
        nk.prepare(
            self.u,
            a0_over_dt=a0_dt,
            cfl=key_cfl,
            dtau=self.dtau,
            ur=self.ur,
            precond=bool(self.settings.time.preconditioning),
            rstar_base=self.rstar,
            r_base=self.disc.res,
        )
        eta = ew_forcing(
            norm,
            norm_prev,
            eta_prev,
            eta_max=ns.eta_max,
            gamma=ns.ew_gamma,
            alpha=ns.ew_alpha,
            target=target,
        )
        res = nk.solve(self.rstar, eta, self.du)
        return eta, res

    def _ser_cfl(self, start: float, cap: float, n0: float, norm: float) -> float:
        """Switched evolution relaxation: ``CFL = start (||R_0||/||R_k||)^p`` in ``[start, cap]``
        (Mulder & van Leer 1985), times the back-off factor ``_cfl_scale``."""
        p = self.settings.time.newton.ser_exponent
        ratio = n0 / norm if norm > 0 else 1.0
        return min(cap, start * max(ratio, 1.0) ** p) * self._cfl_scale

    def _inner_newton(self, bdf):
        """Newton-Krylov inner iterations of one physical step; returns
        ``(k, drop, converged, residuals, linear_iterations, residual_evaluations)``.

        Globalisation (``NewtonSettings.globalization = "line_search"``): an update is
        accepted only if it decreases the residual norm sufficiently (backtracking over at
        most ``line_search_steps`` halvings; a shortened step scales the CFL by its
        length); an update no step length accepts is rejected, the state kept, the CFL
        cut by ``cfl_cut`` and the preconditioner rebuilt. A rejected iteration counts
        as an inner iteration (its residual is the unchanged one)."""
        ts = self.settings.time
        ns = ts.newton
        nk = self._newton()
        glob = ns.globalization == "line_search"
        evals0 = nk.jvp_evaluations
        extra = 0  # residual evaluations besides one per iterate (backtracking, rejections)
        n0 = None
        drop = 0.0
        converged = False
        residuals = []
        lin = 0
        norm_prev = None
        eta = None
        k = 0
        scale = 1.0  # CFL factor of the globalisation (backtracking, rejections)
        stats = self.newton_stats
        norm = None
        u_k = self._u_trial
        frozen = self.disc.limiter_frozen
        try:
            for k in range(ts.inner_iterations + 1):
                if norm is None:
                    if k >= ns.limiter_updates:
                        self.disc.limiter_frozen = True  # lagged limiter (NewtonSettings)
                    norm = self._inner_residual(bdf)
                    if k > 0:
                        extra += 1  # re-evaluated after a rejected update
                self._check(self.rstar, norm, k, self._payload_start_of_step)
                residuals.append(norm)
                if n0 is None:
                    n0 = norm if norm > 0 else 1.0
                    floor = self._roundoff_floor()
                drop = math.log10(n0 / norm) if norm > 0 else 16.0
                if (k >= ns.min_iterations and drop >= ts.inner_orders) or norm <= floor:
                    converged = True
                    break
                if k == ts.inner_iterations:
                    break
                cfl = self._ser_cfl(ns.cfl_start, ns.cfl_max, n0, norm)
                if glob:
                    cfl = max(ns.cfl_min, cfl * scale)
                target = n0 * 10.0 ** (-ts.inner_orders)
                eta, res = self._newton_direction(norm, norm_prev, eta, cfl, bdf, target, False)
                lin += res.iterations
                np.copyto(u_k, self.u)
                IK.apply_update(self.u, self.du, self.disc.gamma, 0.2, 1.0)
                self._flux_valid = False
                if k + 1 >= ns.limiter_updates:
                    self.disc.limiter_frozen = True  # the next iterate's residual: lagged limiter
                n_new = self._inner_residual(bdf)
                if not glob:
                    nk.note_rate(n_new / norm)
                    norm_prev, norm = norm, n_new
                    continue
                # sufficient decrease of an inexact Newton step (Eisenstat & Walker 1994):
                # ||R(u + a du)|| <= (1 - t a (1 - eta_a)) ||R(u)||, t = 1e-4
                lin_rel = min(1.0, res.relative_residual)
                alpha = 1.0
                ok = math.isfinite(n_new) and n_new <= (1.0 - 1e-4 * (1.0 - lin_rel)) * norm
                j = 0
                while not ok and j < ns.line_search_steps:
                    j += 1
                    alpha *= 0.5
                    # u_k + alpha (u_trial - u_k): density and pressure stay positive (the
                    # pressure is concave in the conservative variables)
                    self.u *= 0.5
                    self.u += 0.5 * u_k
                    self._flux_valid = False
                    n_new = self._inner_residual(bdf)
                    extra += 1
                    ok = math.isfinite(n_new) and n_new <= (
                        1.0 - 1e-4 * alpha * (1.0 - lin_rel)
                    ) * norm
                if ok:
                    if alpha < 1.0:
                        scale *= alpha
                        stats["backtracked"] += 1
                    nk.note_rate(n_new / norm)
                    norm_prev, norm = norm, n_new
                else:
                    # rejected: back to u_k, a smaller pseudo-time step, a fresh preconditioner
                    np.copyto(self.u, u_k)
                    self._flux_valid = False
                    scale *= ns.cfl_cut
                    nk.invalidate()
                    stats["rejected"] += 1
                    norm = None
        finally:
            self.disc.limiter_frozen = frozen
        stats["iterations"] += k
        self._phi_lagged = k >= ns.limiter_updates
        evals = (k + 1) + extra + (nk.jvp_evaluations - evals0)
        return k, drop, converged, residuals, lin, evals

    def _solve_steady_newton(self, max_iterations, tol, callback, disable):
        """Steady solve by pseudo-transient Newton-Krylov with the SER CFL ramp."""
        ts = self.settings.time
        ns = ts.newton
        r0 = None
        rmin = math.inf
        converged = False
        drop = 0.0
        norm = math.nan
        res_list = []
        lin = 0
        norm_prev = None
        eta = None
        freeze = self.settings.numerics.freeze_limiter
        for _ in progress(range(max_iterations), desc="steady", disable=disable):
            if freeze and self.iteration >= freeze:
                self.disc.limiter_frozen = True
            norm = self._inner_residual(None)
            self._check(self.rstar, norm, -1, self._payload_current)
            if r0 is None:
                r0 = norm if norm > 0 else 1.0
            drop = math.log10(r0 / norm) if norm > 0 else 16.0
            cfl = self._ser_cfl(ns.steady_cfl_start, ns.steady_cfl_max, r0, norm)
            res_list.append(norm)
            self.history["iteration"].append(self.iteration)
            self.history["residual"].append(norm)
            self.history["cfl"].append(cfl)
            if callback is not None:
                callback(self, self.iteration, norm)
            if drop >= tol:
                converged = True
                break
            if norm > 10.0 * rmin:
                self._cfl_scale = max(self._cfl_scale * 0.5, 1e-3)
                self._newton().invalidate()
            else:
                self._cfl_scale = min(1.0, self._cfl_scale * 1.05)
            rmin = min(rmin, norm)
            # (no Newton-rate refresh: pseudo-transient iterations contract slowly by design)
            np.copyto(self._u_good, self.u)
            eta, res = self._newton_update(
                norm, norm_prev, eta, cfl, None, r0 * 10.0 ** (-tol), True
            )
            lin += res.iterations
            norm_prev = norm
            self.iteration += 1
        return converged, drop, norm, res_list, lin

    # ------------------------------------------------------------------ steady
    @_with_threads
    def solve_steady(
        self,
        max_iterations: int | None = None,
        tolerance_orders: float | None = None,
        *,
        callback=None,
        show_progress: bool | None = None,
    ) -> SteadyResult:
        """Converge a steady flow with local time stepping and LU-SGS.

        The CFL number ramps geometrically from ``time.cfl`` to ``time.cfl_max``
        over ``time.cfl_ramp_iterations`` and is halved (then slowly restored)
        when the residual jumps by more than a factor 10 over its running minimum.
        Stops at ``max_iterations`` or when the residual dropped
        ``tolerance_orders`` orders below its first value. Afterwards the time
        levels are reset to the steady state, so that :meth:`step` continues from
        it (first step BDF1), as in the frozen-structure start of a coupled run.
        """
        ts = self.settings.time
        max_iterations = ts.max_iterations if max_iterations is None else int(max_iterations)
        tol = ts.tolerance_orders if tolerance_orders is None else float(tolerance_orders)
        t0 = _time.perf_counter()
        self._phi_lagged = False
        r0 = None
        rmin = math.inf
        converged = False
        drop = 0.0
        res_list = []
        freeze = self.settings.numerics.freeze_limiter
        disable = None if show_progress is None else not show_progress
        lin = 0
        norm = math.nan
        if ts.steady_solver == "newton_krylov":
            converged, drop, norm, res_list, lin = self._solve_steady_newton(
                max_iterations, tol, callback, disable
            )
            max_iterations = 0  # the LU-SGS loop below is skipped
        for _ in progress(range(max_iterations), desc="steady", disable=disable):
            if freeze and self.iteration >= freeze:
                self.disc.limiter_frozen = True
            ramp = min(1.0, self.iteration / max(ts.cfl_ramp_iterations, 1))
            cfl = ts.cfl * (ts.cfl_max / ts.cfl) ** ramp * self._cfl_scale
            norm = self._inner_residual(None)
            self._check(self.rstar, norm, -1, self._payload_current)
            if r0 is None:
                r0 = norm if norm > 0 else 1.0
            drop = math.log10(r0 / norm) if norm > 0 else 16.0
            res_list.append(norm)
            self.history["iteration"].append(self.iteration)
            self.history["residual"].append(norm)
            self.history["cfl"].append(cfl)
            if callback is not None:
                callback(self, self.iteration, norm)
            if drop >= tol:
                converged = True
                break
            if norm > 10.0 * rmin:
                self._cfl_scale = max(self._cfl_scale * 0.5, 1e-3)
            else:
                self._cfl_scale = min(1.0, self._cfl_scale * 1.05)
            rmin = min(rmin, norm)
            np.copyto(self._u_good, self.u)
            self._inner_update(cfl, None)
            self.iteration += 1
        if not converged:
            norm = self._inner_residual(None)  # loads consistent with the final state
            self._check(self.rstar, norm, -1, self._payload_current)
            if r0 is None and res_list:
                r0 = res_list[0]
            if r0:
                drop = math.log10(r0 / norm) if norm > 0 else 16.0
        # the converged flow is the initial condition of any following unsteady run
        np.copyto(self.u_n, self.u)
        np.copyto(self.u_nm1, self.u)
        self.dt_prev = None
        self._outputs_due(final=True)
        wall = _time.perf_counter() - t0
        log.info(
            "steady: %d iterations, residual drop %.2f orders (level %.3g), %.1f s",
            self.iteration,
            drop,
            norm,
            wall,
        )
        return SteadyResult(converged, self.iteration, drop, wall, res_list, norm, lin)

    # ------------------------------------------------------------------ unsteady
    def _bdf_coefficients(self, dt: float):
        if self.dt_prev is None:
            return 1.0, -1.0, 0.0  # BDF1 start
        w = dt / self.dt_prev
        return (1.0 + 2.0 * w) / (1.0 + w), -(1.0 + w), w * w / (1.0 + w)

    def _move_mesh(self, nodes_next, a0, a1, a2, dt) -> None:
        m = self.mesh
        d = self.disc
        if nodes_next is not None:
            nodes_next = np.ascontiguousarray(nodes_next, dtype=np.float64)
            if nodes_next.shape != m.nodes.shape:
                raise ConfigError(
                    f"nodes_next: expected shape {m.nodes.shape}, got {nodes_next.shape}"
                )
            if m.ndim == 2 and m.extrude_pairs is not None:
                a, b = m.extrude_pairs[:, 0], m.extrude_pairs[:, 1]
                moved_z = np.abs(nodes_next[:, 2] - m.nodes[:, 2]).max()
                skew = np.abs(nodes_next[a, :2] - nodes_next[b, :2]).max()
                if moved_z > 0.0 or skew > 0.0:
                    raise ConfigError(
                        f"nodes_next: a 2-D mesh must move in the x-y plane with front and back "
                        f"nodes together (max z motion {moved_z:.3g}, max front/back offset "
                        f"{skew:.3g})"
                    )
            bad = m.invalid_cells(nodes_next)
            if bad.size:
                self._divergence("inverted_cells", int(bad[0]), -1, self._payload_start_of_step())
            m.face_swept_volume(m.nodes, nodes_next, self.swept_np1)
            m.update_geometry(nodes_next)
            d.update_geometry()
            self._moving = True
        else:
            self.swept_np1[:] = 0.0
        if self._moving:
            # face grid volume flux (BDF-consistent GCL), normal grid speed
            np.multiply(a0 / dt, self.swept_np1, out=d.vgn)
            d.vgn -= (a2 / dt) * self.swept_n
            d.vgn /= m.face_area
            # wall velocity: BDF derivative of the face centre, normal part from the GCL
            ni = m.n_interior
            xc = m.face_centre[ni:]
            v = (a0 * xc + a1 * self.xc_n + a2 * self.xc_nm1) / dt
            nrm = m.face_normal[ni:]
            v += (d.vgn[ni:] - np.sum(v * nrm, axis=1))[:, None] * nrm
            d.vwall[:] = v
        else:
            d.vgn[:] = 0.0
            d.vwall[:] = 0.0

    @_with_threads
    def step(self, dt: float | None = None, nodes_next=None) -> StepResult:
        """Advance one physical step ``t -> t + dt``; the mesh moves to ``nodes_next``
        (node coordinates at ``t + dt``) if given.

        Dual time stepping: inner LU-SGS iterations until the dual-time residual
        dropped ``time.inner_orders`` orders (at least ``min_inner_iterations``,
        at most ``inner_iterations``). The loads (:meth:`wall_loads`) afterwards
        belong to the new state.
        """
        ts = self.settings.time
        dt = ts.dt if dt is None else float(dt)
        if dt is None or not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt = {dt!r}: a physical time step must be a finite number > 0")
        if ts.scheme == "rk3" and ts.mode == "unsteady":
            if nodes_next is not None:
                raise ConfigError(
                    "TimeSettings.scheme = 'rk3': moving meshes need scheme = 'dual_time'"
                )
            return self._step_rk3(dt)
        t0 = _time.perf_counter()
        a0, a1, a2 = self._bdf_coefficients(dt)
        self._nodes_at_n = None if nodes_next is None else self.mesh.nodes.copy()
        self._move_mesh(nodes_next, a0, a1, a2, dt)
        bdf = (a0, a1, a2, dt)
        if self._nk is not None and nodes_next is not None:
            self._nk.set_geometry()
        if ts.initial_guess == "extrapolate" and self.dt_prev is not None:
            self._extrapolate_guess(dt)
        if ts.inner_solver == "newton_krylov":
            k, drop, converged, residuals, lin, evals = self._inner_newton(bdf)
        else:
            k, drop, converged, residuals = self._inner_lusgs(bdf)
            lin, evals = 0, k + 1
        if not converged and _stalled(residuals, drop, ts.stall_orders):
            # no progress: a numerical failure of this step, never a physical result
            raise InnerSolveStalled(
                f"inner solve of step {self.step_count} (t = {self.time + dt:.6g}) stalled: "
                f"residual dropped {drop:.3g} orders in {k} {ts.inner_solver} iterations "
                f"(target {ts.inner_orders}, stall threshold {ts.stall_orders}); residuals "
                + ", ".join(f"{r:.3e}" for r in residuals),
                step=self.step_count,
                time=self.time + dt,
                residuals=residuals,
            )
        self._shift_levels(dt)
        wall = _time.perf_counter() - t0
        h = self.history
        h["step"].append(self.step_count)
        h["time"].append(self.time)
        h["inner_iterations"].append(k)
        h["inner_drop"].append(drop)
        h["inner_converged"].append(bool(converged))
        h["linear_iterations"].append(lin)
        self._outputs_due()
        if not converged:
            log.debug(
                "step %d: inner residual dropped %.2f orders in %d iterations (target %.1f)",
                self.step_count,
                drop,
                k,
                ts.inner_orders,
            )
        n = len(h["inner_converged"])
        if n >= 16 and n & (n - 1) == 0:  # at 16, 32, 64, ... steps
            self._warn_if_most_capped()
        return StepResult(
            self.step_count, self.time, k, drop, converged, wall, lin, evals, residuals
        )

    def _extrapolate_guess(self, dt: float) -> None:
        """Start the inner iterations from ``U_n + w (U_n - U_{n-1})``, ``w = dt / dt_prev``
        (TimeSettings.initial_guess); cells where that lowers the density or the pressure
        below half their ``t_n`` values keep ``U_n``."""
        w = dt / self.dt_prev
        un, g = self.u_n, self.u
        np.subtract(un, self.u_nm1, out=g)
        g *= w
        g += un
        gm1 = self.disc.gamma - 1.0

        def pressure(v):
            return gm1 * (v[:, 4] - 0.5 * np.einsum("ij,ij->i", v[:, 1:4], v[:, 1:4]) / v[:, 0])

        with np.errstate(divide="ignore", invalid="ignore"):
            bad = ~((g[:, 0] > 0.5 * un[:, 0]) & (pressure(g) > 0.5 * pressure(un)))
        if bad.any():
            g[bad] = un[bad]
        self._flux_valid = False

    def _inner_lusgs(self, bdf):
        """LU-SGS inner iterations of one physical step; returns ``(k, drop, converged,
        residuals)``. The limiter is lagged: frozen after ``time.sgs_limiter_updates``
        residual evaluations of the step (TimeSettings)."""
        ts = self.settings.time
        n0 = None
        drop = 0.0
        converged = False
        residuals = []
        k = 0
        kmax = ts.inner_iterations
        updates = ts.sgs_limiter_updates
        frozen = self.disc.limiter_frozen
        try:
            for k in range(kmax + 1):
                if updates and k >= updates:
                    self.disc.limiter_frozen = True  # lagged limiter (TimeSettings)
                norm = self._inner_residual(bdf)
                self._check(self.rstar, norm, k, self._payload_start_of_step)
                residuals.append(norm)
                if n0 is None:
                    n0 = norm if norm > 0 else 1.0
                    floor = self._roundoff_floor()
                drop = math.log10(n0 / norm) if norm > 0 else 16.0
                if (k >= ts.min_inner_iterations and drop >= ts.inner_orders) or norm <= floor:
                    converged = True
                    break
                if k == kmax:
                    break
                cfl = min(ts.pseudo_cfl, ts.pseudo_cfl_start * 2.0**k)
                self._inner_update(cfl, bdf)
        finally:
            self.disc.limiter_frozen = frozen
        # the loads (wall_loads) are then recomputed with the limiter the state was solved with
        self._phi_lagged = bool(updates) and k >= updates
        return k, drop, converged, residuals

    def convergence_summary(self, skip: int = 0) -> dict:
        """Inner-solve convergence of the unsteady steps so far (:func:`convergence_summary`):
        fraction of capped steps, median residual drop, mean inner iterations; plus
        ``linear_iterations_mean`` (Newton-Krylov)."""
        h = self.history
        out = convergence_summary(
            h["inner_iterations"], h["inner_drop"], h["inner_converged"], skip=skip
        )
        lin = np.asarray(h["linear_iterations"], dtype=float)[skip:]
        out["linear_iterations_mean"] = float(lin.mean()) if lin.size else float("nan")
        out["inner_solver"] = self.settings.time.inner_solver
        return out

    def _warn_if_most_capped(self) -> None:
        c = self.convergence_summary()
        if c["most_capped"]:
            log.warning(
                "%d of %d steps hit the inner-iteration cap (%d) without dropping the residual "
                "%.1f orders (median drop %.2f): the time steps are not converged; raise "
                "time.inner_iterations or use a better inner solver",
                round(c["capped_fraction"] * c["steps"]),
                c["steps"],
                self.settings.time.inner_iterations,
                self.settings.time.inner_orders,
                c["median_residual_drop"],
            )

    def _shift_levels(self, dt: float) -> None:
        m = self.mesh
        self.u_nm1, self.u_n = self.u_n, self.u_nm1
        np.copyto(self.u_n, self.u)
        self.vol_nm1, self.vol_n = self.vol_n, self.vol_nm1
        np.copyto(self.vol_n, m.cell_volume)
        self.swept_n, self.swept_np1 = self.swept_np1, self.swept_n
        self.xc_nm1, self.xc_n = self.xc_n, self.xc_nm1
        np.copyto(self.xc_n, m.face_centre[m.n_interior :])
        self.dt_prev = dt
        self.time += dt
        self.step_count += 1
        self._nodes_at_n = None

    @_with_threads
    def stable_time_step(self) -> float:
        """Largest explicit time step at CFL 1: ``min_i V_i / sum_f (|q| + c + ...) S``."""
        d = self.disc
        d.primitives(self.u)
        self.ur[:] = np.inf
        d.spectral_radii(d.w, self.ur, self.lam_split, self.lam_dt)
        K.cell_sum(d.cf_ptr, d.cf_idx, self.lam_dt, self.dt_sum)
        return float(np.min(self.mesh.cell_volume / self.dt_sum))

    def _step_rk3(self, dt_max: float) -> StepResult:
        """Explicit SSP-RK3 (Shu & Osher 1988) step of size ``min(dt_max, cfl * dt_stable)``."""
        t0 = _time.perf_counter()
        dt = min(dt_max, self.settings.time.cfl * self.stable_time_step())
        vol = self.mesh.cell_volume[:, None]
        u0 = self.u.copy()  # allocation per step (3 stages), not per cell
        payload = self._payload_start_of_step

        self._set_precond_bounds(None)

        def rhs(u):
            r = self.disc.residual(u)
            self._check(r, self._norm(r), 0, payload)
            return r / vol

        u1 = u0 - dt * rhs(u0)
        u2 = 0.75 * u0 + 0.25 * (u1 - dt * rhs(u1))
        self.u[:] = u0 / 3.0 + 2.0 / 3.0 * (u2 - dt * rhs(u2))
        self._flux_valid = False
        self._shift_levels(dt)
        wall = _time.perf_counter() - t0
        self.history["step"].append(self.step_count)
        self.history["time"].append(self.time)
        self.history["inner_iterations"].append(3)
        self.history["inner_drop"].append(0.0)
        self.history["inner_converged"].append(True)
        self.history["linear_iterations"].append(0)
        self._outputs_due()
        return StepResult(self.step_count, self.time, 3, 0.0, True, wall)

    def advance_to(self, t_end: float, *, show_progress: bool | None = None) -> list[StepResult]:
        """Step until ``t_end`` (the last step is shortened to land on it exactly)."""
        out = []
        ts = self.settings.time
        bar = progress(
            total=None,
            desc="unsteady",
            disable=None if show_progress is None else not show_progress,
        )
        while self.time < t_end * (1.0 - 1e-14):
            dt = min(ts.dt, t_end - self.time)
            out.append(self.step(dt))
            bar.update(1)
        bar.close()
        self._warn_if_most_capped()
        return out

    # ------------------------------------------------------------------ loads & coefficients
    def wall_patches(self) -> list[str]:
        """Names of the patches with a wall boundary condition."""
        return [g.name for g in self.disc.groups if g.kind.is_wall]

    def wall_loads(self, patch_names=None, *, gauge: bool = True) -> WallLoads:
        """Pressure and traction (incl. viscous part) per face of wall patches.

        From the last residual evaluation (after :meth:`step` or :meth:`solve_steady`
        that is the current state). ``patch_names`` default: every wall patch.
        """
        m = self.mesh
        d = self.disc
        if not self._flux_valid:
            frozen = d.limiter_frozen
            d.limiter_frozen = frozen or self._phi_lagged
            try:
                with self._threads():
                    d.residual(self.u)
            finally:
                d.limiter_frozen = frozen
            self._flux_valid = True
        names = self.wall_patches() if patch_names is None else list(patch_names)
        groups = {g.name: g for g in d.groups}
        ids = []
        for nm in names:
            if nm not in groups:
                raise ConfigError(f"wall_loads: unknown patch {nm!r}; patches are {list(groups)}")
            g = groups[nm]
            if not g.kind.is_wall:
                raise ConfigError(f"wall_loads: patch {nm!r} has kind {g.kind.name!r}, not a wall")
            ids.append(np.arange(g.start, g.stop))
        faces = np.concatenate(ids) if ids else np.zeros(0, np.int64)
        b = faces - m.n_interior
        area = m.face_area[faces]
        nrm = m.face_normal[faces]
        force = d.flux[faces, 1:4] / area[:, None]  # p_w n - tau.n
        shear = d.shear[b].copy()
        pressure = np.sum((force + shear) * nrm, axis=1)
        p_ref = self.freestream.pressure if gauge else 0.0
        traction = force - p_ref * nrm
        return WallLoads(
            faces,
            pressure,
            traction,
            shear,
            m.face_area_vec[faces].copy(),
            area.copy(),
            m.face_centre[faces].copy(),
            p_ref,
        )

    def forces(self, patch_names=None) -> tuple[np.ndarray, np.ndarray]:
        """Integrated force and moment (about ``reference.point``) on wall patches."""
        wl = self.wall_loads(patch_names, gauge=True)
        f = wl.traction * wl.area[:, None]
        r = wl.centre - np.asarray(self.settings.reference.point)[None, :]
        return f.sum(axis=0), np.cross(r, f).sum(axis=0)

    def coefficients(self, patch_names=None) -> dict:
        """Force/moment coefficients in wind axes: ``cd`` along the flow direction
        ``d = (cos a cos b, sin a cos b, sin b)``, ``cl`` along ``l = (-sin a, cos a, 0)``, ``cs``
        along ``d x l`` (each ``F / (q S)``); ``cfx, cfy, cfz`` and ``cmx, cmy, cmz``
        (``M / (q S L)`` about the reference point), ``cm`` = ``cmz`` (Interfaces documentation,
        *Wind axes*)."""
        ref = self.settings.reference
        fs = self.freestream
        force, moment = self.forces(patch_names)
        qs = fs.q_dyn * ref.area
        cf = force / qs
        cm = moment / (qs * ref.length)
        a, b = fs.alpha_deg, fs.beta_deg
        return {
            "cd": float(cf @ flow_direction(a, b)),
            "cl": float(cf @ lift_direction(a, b)),
            "cs": float(cf @ side_direction(a, b)),
            "cfx": float(cf[0]),
            "cfy": float(cf[1]),
            "cfz": float(cf[2]),
            "cmx": float(cm[0]),
            "cmy": float(cm[1]),
            "cmz": float(cm[2]),
            "cm": float(cm[2]),
        }

    def reference(self) -> dict:
        """Reference quantities in the run record's layout (Interfaces documentation, *Run config
        and run record*): ``q_dyn``,
        ``velocity``, ``density``, ``pressure``, ``temperature``, ``mach``, ``length``, ``area``."""
        ref = self.settings.reference
        return self.freestream.reference(ref.length, ref.area)

    def surface_cp(self, patch_names=None) -> tuple[np.ndarray, np.ndarray]:
        """Face centres and pressure coefficient ``(p - p_inf) / q_inf`` on wall patches."""
        wl = self.wall_loads(patch_names)
        return wl.centre, (wl.pressure - self.freestream.pressure) / self.freestream.q_dyn

    # ------------------------------------------------------------------ output
    def fields(self) -> dict:
        """Cell fields for output: density, velocity, pressure, temperature, Mach, entropy."""
        w = self.primitive()
        g = self.gas.gamma
        t = w[:, 4] / (w[:, 0] * self.gas.gas_constant)
        c = np.sqrt(g * w[:, 4] / w[:, 0])
        fs = self.freestream
        s = (w[:, 4] / fs.pressure) / (w[:, 0] / fs.density) ** g - 1.0
        return {
            "density": w[:, 0].copy(),
            "velocity": w[:, 1:4].copy(),
            "pressure": w[:, 4].copy(),
            "temperature": t,
            "mach": np.linalg.norm(w[:, 1:4], axis=1) / c,
            "entropy": s,
        }

    def to_meshio(self):
        """The mesh with the current fields as a ``meshio.Mesh``."""
        return self.mesh.to_meshio(cell_data=self.fields())

    def write_vtk(self, path) -> Path:
        """Write the current fields as a VTK unstructured grid (``.vtu``) via meshio."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.to_meshio().write(path)
        return path

    def snapshot_writer(self):
        """The :class:`~fsi_core.cfd.outputs.SnapshotWriter` of ``output.directory`` (lazy)."""
        if getattr(self, "_snapshots", None) is None:
            from .outputs import SnapshotWriter

            if self.settings.output.directory is None:
                raise ConfigError("OutputSettings.directory = None: set it to write snapshots")
            self._snapshots = SnapshotWriter(self.settings.output.directory)
        return self._snapshots

    def _outputs_due(self, final: bool = False) -> None:
        """Snapshots / checkpoints every ``vtk_every`` / ``checkpoint_every`` steps (0: never)."""
        out = self.settings.output
        if out.directory is None:
            return
        n = self.iteration if final else self.step_count
        if out.vtk_every and (final or n % out.vtk_every == 0):
            self.snapshot_writer().write(self)
        if out.checkpoint_every and (final or n % out.checkpoint_every == 0):
            self.save_checkpoint(Path(out.directory) / f"checkpoint_{self.step_count:06d}.npz")

    def memory_bytes(self) -> dict:
        """Bytes held by the solver, its discretisation and the mesh arrays."""
        own = sum(v.nbytes for v in vars(self).values() if isinstance(v, np.ndarray))
        mesh = sum(v.nbytes for v in vars(self.mesh).values() if isinstance(v, np.ndarray))
        disc = self.disc.memory_bytes()
        implicit = 0 if self._nk is None else self._nk.memory_bytes()
        total = own + disc + mesh + implicit
        return {
            "solver": own,
            "implicit": implicit,
            "discretization": disc,
            "mesh": mesh,
            "total": total,
            "per_cell": total / self.mesh.n_cells,
        }

    # ------------------------------------------------------------------ checkpoints
    def _payload(self, u, nodes) -> dict:
        return {
            "u": u.copy(),
            "u_n": self.u_n.copy(),
            "u_nm1": self.u_nm1.copy(),
            "vol_n": self.vol_n.copy(),
            "vol_nm1": self.vol_nm1.copy(),
            "swept_n": self.swept_n.copy(),
            "xc_n": self.xc_n.copy(),
            "xc_nm1": self.xc_nm1.copy(),
            "nodes": np.array(nodes, copy=True),
            "phi": self.disc.phi.copy(),
            "vgn": self.disc.vgn.copy(),
            "vwall": self.disc.vwall.copy(),
            "scalars": {
                "time": self.time,
                "step_count": self.step_count,
                "dt_prev": self.dt_prev,
                "iteration": self.iteration,
                "cfl_scale": self._cfl_scale,
                "moving": self._moving,
                "limiter_frozen": self.disc.limiter_frozen,
                "phi_lagged": self._phi_lagged,
            },
            "history": {k: list(v) for k, v in self.history.items()},
            "settings": self.settings.to_dict(),
            "mesh_hash": self.mesh.hash(),
            "code_version": code_version(),
        }

    def _payload_current(self) -> dict:
        return self._payload(self._u_good, self.mesh.nodes)

    def _payload_start_of_step(self) -> dict:
        # the state and nodes at t^n (levels are shifted only after a successful step)
        nodes = self._nodes_at_n if self._nodes_at_n is not None else self.mesh.nodes
        return self._payload(self.u_n, nodes)

    def save_checkpoint(self, path) -> Path:
        """Write everything needed to continue the run bit-identically (``.npz``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = self._payload(self.u, self.mesh.nodes)
        payload["scalars"]["newton_stats"] = dict(self.newton_stats)
        if self._nk is not None:
            # the Newton-Krylov preconditioner and its refresh bookkeeping go along: writing
            # a checkpoint must not change the run, and the restarted run must reuse the
            # same factors as the uninterrupted one (they were built at an earlier iterate,
            # geometry and pseudo time step, which the checkpoint does not hold)
            st = self._nk.state()
            payload["newton"] = {
                "valid": bool(st["valid"]),
                "built_key": None if st["built_key"] is None else list(st["built_key"]),
                "age": int(st["age"]),
                "force_refresh": bool(st["force_refresh"]),
            }
            if st["valid"]:
                payload["newton_factors"] = st["factors"]
                if "blocks" in st:
                    payload["newton_blocks"] = st["blocks"]
        _write_checkpoint(path, payload)
        return path

    @_with_threads
    def load_checkpoint(self, path, *, strict: bool = True) -> None:
        """Restore a checkpoint written by :meth:`save_checkpoint` (same mesh required).

        ``strict``: refuse a checkpoint made with different solver settings.
        """
        data = _read_checkpoint(path)
        if data["mesh_hash"] != self.mesh.hash():
            raise ConfigError(
                f"checkpoint {str(path)!r}: mesh hash {data['mesh_hash']} does not match "
                f"this mesh ({self.mesh.hash()})"
            )
        if strict and data["settings"] != self.settings.to_dict():
            mine = self.settings.to_dict()
            diff = sorted(
                k
                for k in set(mine) | set(data["settings"])
                if mine.get(k) != data["settings"].get(k)
            )
            raise ConfigError(
                f"checkpoint {str(path)!r}: written with different settings "
                f"(sections {diff}); pass strict=False to load anyway"
            )
        m = self.mesh
        m.update_geometry(data["nodes"])
        self.disc.update_geometry()
        for k in self._STATE_ARRAYS:
            np.copyto(getattr(self, k), data[k])
        np.copyto(self.disc.phi, data["phi"])
        sc = data["scalars"]
        self.time = sc["time"]
        self.step_count = sc["step_count"]
        self.dt_prev = sc["dt_prev"]
        self.iteration = sc["iteration"]
        self._cfl_scale = sc["cfl_scale"]
        self._moving = sc["moving"]
        self.disc.limiter_frozen = sc["limiter_frozen"]
        self._phi_lagged = bool(sc.get("phi_lagged", False))
        self.history = {k: list(v) for k, v in data["history"].items()}
        # grid speeds of the last step: the loads at the restart time are then identical
        np.copyto(self.disc.vgn, data["vgn"])
        np.copyto(self.disc.vwall, data["vwall"])
        self.newton_stats = dict(
            sc.get("newton_stats", {"iterations": 0, "backtracked": 0, "rejected": 0})
        )
        self._flux_valid = False
        st = self._checkpoint_newton_state(data)
        if st is not None or self._nk is not None:
            nk = self._newton()
            nk.set_geometry()
            nk.set_state(st)

    def _checkpoint_newton_state(self, data) -> dict | None:
        """The Newton-Krylov state of a checkpoint as :meth:`NewtonKrylov.state` gives it,
        or None (none saved, or saved with other Newton settings or another layout: the
        preconditioner is then rebuilt at its next use)."""
        meta = data.get("newton")
        if meta is None or not meta["valid"] or "newton_factors" not in data:
            return None
        if self.settings.time.inner_solver != "newton_krylov" and (
            self.settings.time.steady_solver != "newton_krylov"
        ):
            return None
        mine = self.settings.to_dict()["time"]["newton"]
        if data["settings"].get("time", {}).get("newton") != mine:
            return None
        nk = self._newton()
        fac = data["newton_factors"]
        if fac.shape != nk.factors.shape or fac.dtype != nk.factors.dtype:
            return None
        st = {
            "valid": True,
            "built_key": tuple(meta["built_key"]),
            "age": int(meta["age"]),
            "force_refresh": bool(meta["force_refresh"]),
            "factors": fac,
        }
        if nk.factors is not nk.jac.blocks:
            blocks = data.get("newton_blocks")
            if blocks is None or blocks.shape != nk.jac.blocks.shape:
                return None
            st["blocks"] = blocks
        return st

    # ------------------------------------------------------------------ in-memory state
    _SNAPSHOT_SCALARS = (
        "time",
        "step_count",
        "dt_prev",
        "iteration",
        "_cfl_scale",
        "_moving",
        "_phi_lagged",
    )

    def snapshot(self) -> dict:
        """Copy, in memory, of everything the next physical step depends on.

        For strongly coupled sub-iterations and predictor restarts: take it at
        the start of a step, :meth:`restore` it to redo the step with another
        structural motion. Cheaper than :meth:`save_checkpoint` (no file, no
        settings or history copy: the history is truncated back on restore).
        """
        snap = {k: getattr(self, k).copy() for k in self._STATE_ARRAYS}
        snap["nodes"] = self.mesh.nodes.copy()
        snap["phi"] = self.disc.phi.copy()
        snap["scalars"] = {k: getattr(self, k) for k in self._SNAPSHOT_SCALARS}
        snap["limiter_frozen"] = self.disc.limiter_frozen
        snap["history_len"] = {k: len(v) for k, v in self.history.items()}
        snap["newton"] = None if self._nk is None else self._nk.state()
        return snap

    @_with_threads
    def restore(self, snap: dict) -> None:
        """Put a :meth:`snapshot` of this solver back (the mesh returns to its nodes).

        The grid speeds are zeroed: the step that follows sets them from its
        own mesh motion.
        """
        for k, mine in (("u", self.u), ("nodes", self.mesh.nodes)):
            theirs = np.shape(snap.get(k))
            if theirs != mine.shape:
                raise ConfigError(
                    f"restore: snapshot {k!r} has shape {theirs}, this solver's is {mine.shape} "
                    "(a snapshot of another mesh)"
                )
        self.mesh.update_geometry(snap["nodes"])
        self.disc.update_geometry()
        for k in self._STATE_ARRAYS:
            np.copyto(getattr(self, k), snap[k])
        np.copyto(self.disc.phi, snap["phi"])
        for k, v in snap["scalars"].items():
            setattr(self, k, v)
        self.disc.limiter_frozen = snap["limiter_frozen"]
        for k, n in snap["history_len"].items():
            del self.history[k][n:]
        self.disc.vgn[:] = 0.0
        self.disc.vwall[:] = 0.0
        np.copyto(self._u_good, self.u)
        self._nodes_at_n = None
        self._flux_valid = False
        if self._nk is not None:
            self._nk.set_geometry()
            self._nk.set_state(snap.get("newton"))


def _write_checkpoint(path, payload: dict) -> None:
    path = Path(path)
    meta = {k: payload[k] for k in ("scalars", "history", "settings", "mesh_hash", "code_version")}
    if payload.get("newton") is not None:
        meta["newton"] = payload["newton"]  # Newton-Krylov bookkeeping (FlowSolver.save_checkpoint)
    arrays = {k: v for k, v in payload.items() if isinstance(v, np.ndarray)}
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(
        tmp,
        format=np.array(CHECKPOINT_FORMAT),
        version=np.array(CHECKPOINT_VERSION),
        meta=np.array(json.dumps(meta)),
        **arrays,
    )
    tmp.replace(path)


def _read_checkpoint(path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != CHECKPOINT_FORMAT:
                raise ConfigError(f"checkpoint {str(path)!r}: not a {CHECKPOINT_FORMAT} file")
            if int(z["version"]) != CHECKPOINT_VERSION:
                raise ConfigError(
                    f"checkpoint {str(path)!r}: unsupported version {int(z['version'])}"
                )
            data = {k: z[k] for k in z.files if k not in ("format", "version", "meta")}
            data.update(json.loads(str(z["meta"])))
    except FileNotFoundError:
        raise ConfigError(f"checkpoint {str(path)!r} does not exist") from None
    return data
