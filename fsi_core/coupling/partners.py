"""The fluid side of the coupling loop, behind one small protocol.

:class:`FluidPartner` is what :class:`~fsi_core.coupling.driver.CouplingDriver`
needs from a fluid: the generalized aerodynamic force (Eq. 9) and integrated
loads of the current state, one physical step with the interface moving to a
given modal position, a snapshot/restore of the start-of-step state (for the
strongly coupled sub-iterations) and checkpoints. :class:`CFDPartner` is the
full solver: :class:`fsi_core.cfd.FlowSolver` + the TPS interface + the
spring-analogy deformation with one precomputed volume field per mode.

Per step the CFD partner does (paper Sec. 2.4-2.5, the design notes):

1. mesh update ``x_{n+1} = x0 + sum_i q_i D_i`` (modal) or the incremental
   spring solve;
2. mesh check: every sub-tetrahedron of every cell keeps a positive volume
   (above ``spring.degenerate_ratio`` of its reference value), otherwise
   :class:`~fsi_core.deform.MeshInvertedError` (cells, amplitude, q) *before*
   the flow is touched, so the flow state stays the last accepted one;
3. the CFD step ``FlowSolver.step(dt, nodes_next=x_{n+1})`` (ALE, GCL-exact
   grid fluxes from the swept volumes);
4. on demand the loads: ``FlowSolver.wall_loads`` on the load patches ->
   Eq. 9 with the precomputed mode shapes at the face centres.
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from ..config import ConfigError
from ..deform import MeshInvertedError

__all__ = ["FluidPartner", "Loads", "CFDPartner"]

log = logging.getLogger(__name__)


@dataclass
class Loads:
    """Loads of the current fluid state.

    ``gaf`` (m,) generalized aerodynamic force (Eq. 9); ``force``, ``moment``
    (3,) integrated over the load patches (moment about the solver's reference
    point); ``wall_s`` time spent computing them.
    """

    gaf: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    wall_s: float = 0.0


class FluidPartner(Protocol):
    """What the coupling driver needs from a fluid (duck-typed)."""

    n_modes: int

    def loads(self) -> Loads: ...

    def advance(self, dt: float, q_next) -> dict: ...

    def snapshot(self): ...

    def restore(self, snap) -> None: ...

    def max_displacement(self, q) -> float: ...

    def monitor(self, q) -> np.ndarray: ...


class CFDPartner:
    """The finite-volume solver as the fluid partner of the coupling loop.

    Parameters
    ----------
    solver : fsi_core.cfd.FlowSolver
    interface : FluidStructureInterface
        Mode shapes at the load faces and at ``deformer.surface_nodes``.
    deformer : fsi_core.deform.SpringDeformer or None
        With its modes set (``deformer.set_modes(interface.phi_nodes)``); None
        for a frozen mesh (rigid runs).
    gauge : bool
        Loads with ``p - p_inf``.
    """

    def __init__(self, solver, interface, deformer=None, *, gauge: bool = True):
        self.solver = solver
        self.interface = interface
        self.deformer = deformer
        self.gauge = bool(gauge)
        self.n_modes = interface.n_modes
        self.mesh = solver.mesh
        if deformer is not None and deformer.modes_ is None:
            raise ConfigError("CFDPartner: the deformer has no mode fields (call set_modes first)")
        self._x_next = np.empty_like(self.mesh.nodes)
        # reference sub-tetrahedron volumes for the mesh check (same rule as the deformer)
        _, self._ref_subvol = self.mesh.cell_volume_check(self.mesh.nodes_ref)
        self._ratio = deformer.config.degenerate_ratio if deformer is not None else 1e-6
        self._ref_point = np.asarray(solver.settings.reference.point, dtype=float)
        self.step_index = 0
        self.last_step = None
        self.threads = int(getattr(solver, "threads", 0)) or None

    @contextlib.contextmanager
    def _threads(self):
        """Run the mesh kernels with the solver's numba thread count (one thread on small
        meshes, where waking threads costs more than the work)."""
        if self.threads is None:
            yield
            return
        import numba

        old = numba.get_num_threads()
        numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
        try:
            yield
        finally:
            numba.set_num_threads(old)

    # -- loads ---------------------------------------------------------------
    def loads(self) -> Loads:
        """Eq. 9 generalized forces and integrated force/moment of the current state."""
        t0 = time.perf_counter()
        itf = self.interface
        if itf.faces.size == 0:
            z = np.zeros(3)
            return Loads(np.zeros(self.n_modes), z, z.copy(), time.perf_counter() - t0)
        wl = self.solver.wall_loads(list(itf.load_patches), gauge=self.gauge)
        gaf = itf.generalized_force(wl.traction, wl.area)
        f = wl.traction * wl.area[:, None]
        force = f.sum(axis=0)
        moment = np.cross(wl.centre - self._ref_point, f).sum(axis=0)
        return Loads(gaf, force, moment, time.perf_counter() - t0)

    # -- motion --------------------------------------------------------------
    def nodes_for(self, q) -> np.ndarray:
        """Deformed node positions for ``q`` (no check), in a reused buffer."""
        if self.deformer is None:
            raise ConfigError("CFDPartner: no deformer (frozen mesh) - the structure cannot move")
        return self.deformer.deform(np.asarray(q, dtype=float), out=self._x_next, check=False)

    def check_mesh(self, x, q) -> None:
        """Raise MeshInvertedError if a cell of the mesh at ``x`` is inverted/degenerate."""
        with self._threads():
            _, vmin = self.mesh.cell_volume_check(x)
        bad = np.flatnonzero(~(vmin > self._ratio * self._ref_subvol))
        if bad.size:
            raise MeshInvertedError(
                bad, float(vmin[bad].min()), self.max_displacement(q), q=q, step=self.step_index + 1
            )

    def advance(self, dt: float, q_next) -> dict:
        """One CFD step to ``t + dt`` with the interface moving linearly to ``q_next``.

        ``q_next = None`` keeps the mesh where it is. Returns the timings
        (``mesh``, ``check``, ``cfd`` [s]) and the CFD step's inner-iteration data.
        """
        with self._threads():
            return self._advance(dt, q_next)

    def _advance(self, dt, q_next) -> dict:
        t_mesh = t_check = 0.0
        x = None
        if q_next is not None:
            before = self._deformer_state()
            t0 = time.perf_counter()
            x = self.nodes_for(q_next)
            t1 = time.perf_counter()
            try:
                self.check_mesh(x, q_next)
            except MeshInvertedError:
                self._set_deformer_state(before)  # the accepted state stays the last good one
                raise
            t2 = time.perf_counter()
            t_mesh, t_check = t1 - t0, t2 - t1
        t0 = time.perf_counter()
        res = self.solver.step(dt, nodes_next=x)
        t_cfd = time.perf_counter() - t0
        self.step_index += 1
        self.last_step = res
        return {
            "mesh": t_mesh,
            "check": t_check,
            "cfd": t_cfd,
            "inner_iterations": int(res.inner_iterations),
            "inner_drop": float(res.residual_drop_orders),
            "inner_converged": bool(res.converged),
        }

    # -- state ---------------------------------------------------------------
    def _deformer_state(self):
        d = self.deformer
        if d is None or d.config.mode == "modal":
            return None
        return d.state()

    def _set_deformer_state(self, st) -> None:
        if st is not None:
            self.deformer.set_state(st)

    def snapshot(self):
        """In-memory start-of-step state (flow, mesh, deformer)."""
        return (self.solver.snapshot(), self._deformer_state(), self.step_index)

    def restore(self, snap) -> None:
        s, d, k = snap
        self.solver.restore(s)
        self._set_deformer_state(d)
        self.step_index = k

    def save(self, path) -> Path:
        """Flow checkpoint (``FlowSolver.save_checkpoint``) plus the deformer state."""
        path = Path(path)
        self.solver.save_checkpoint(path)
        st = self._deformer_state()
        if st is not None:
            tmp = path.with_name(path.name + ".deform.tmp.npz")
            np.savez(tmp, x=st[0], surface=st[1])
            tmp.replace(path.with_name(path.name + ".deform.npz"))
        return path

    def load(self, path) -> None:
        path = Path(path)
        self.solver.load_checkpoint(path)
        dpath = path.with_name(path.name + ".deform.npz")
        if self.deformer is not None and self.deformer.config.mode != "modal":
            if not dpath.exists():
                raise ConfigError(
                    f"checkpoint {str(path)!r}: the incremental deformer state "
                    f"{str(dpath)!r} is missing"
                )
            with np.load(dpath) as z:
                self._set_deformer_state((z["x"], z["surface"]))

    # -- diagnostics ---------------------------------------------------------
    def max_displacement(self, q) -> float:
        return self.interface.max_displacement(q)

    def monitor(self, q) -> np.ndarray:
        return self.interface.monitor_displacement(q)

    @property
    def time(self) -> float:
        return float(self.solver.time)
