"""Config-driven coupled runs: ``run_case(config) -> RunRecord``.

:func:`run_case` is generic over cases: a case supplies a mesh, a modal model
and a flight condition (the sections of :class:`~fsi_core.coupling.settings.CaseConfig`),
and the same procedure runs (the design notes "Run procedure"):

1. build the mesh (:data:`mesh_builders` or a dotted path), the modal model
   (:data:`model_builders` or a dotted path, thickness factor ``tau``, mode
   selection), the flow solver, the TPS interface and the spring deformation
   with one precomputed volume field per mode;
2. converge the flow with the structure frozen (steady iterations, or a flow
   checkpoint ``run.initial_state``), then ``run.frozen_steps`` unsteady steps;
3. move the mesh to ``q0`` if needed (raised-cosine ramp, ends at rest);
4. release and march ``run.n_steps`` steps: free response (Eq. 8 solved,
   weak or strong coupling), forced motion (prescribed ``q(t)``), rigid
   (structure frozen) or steady (stop after 2);
5. judge the response (decay rate per mode after the transient, amplitude,
   frequency, mean coefficients), account the cost per step, and return one
   :class:`~fsi_core.coupling.record.RunRecord` (config, mesh hash, code
   version, histories, summary).

A run that diverges is a result, not a crash: an inverted cell gives status
``"mesh_inverted"`` (the amplitude limit ``run.max_displacement`` too, with
``summary["stop"] = "amplitude_limit"``, when the response grew past what its
release alone reaches; a limit the release's own undamped envelope reaches is
``"failed"`` with ``stop = "release_reaches_limit"``: no verdict), a failure of the numerics
(:class:`~fsi_core.cfd.errors.NumericalFailure`: flow blow-up, stalled inner
solve) ``"numerical_failure"`` - no stability verdict -, any other error
during the march ``"failed"`` - each with the reason, the histories up to the
last good step and (with ``run.directory``) the saved state. Invalid
configuration raises :class:`~fsi_core.config.ConfigError` before anything
runs, a time step that breaks a limit of the structure or the flow included
(:func:`fsi_core.coupling.timestep.check_time_step`).

The data layer calls ``run_case`` by its dotted path
``"fsi_core.coupling.run:run_case"`` and ``run_case.resolve_config`` fills every
default before the run id is hashed. A case with its own mesh/model code (the
fairing) registers builders (``mesh_builders.add("fairing", "pkg.mod:func")``)
or calls :func:`run_coupled` with objects it built.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import json
import logging
import math
import time
import traceback
from pathlib import Path

import numpy as np

from .. import code_version
from ..config import ConfigError, content_identity
from ..deform import MeshInvertedError, make_deformer
from ..progress import progress
from ..registry import Registry
from ..structure.modal import ModalModel
from .driver import (
    COST_KEYS,
    AmplitudeLimitReached,
    CouplingDriver,
    SubiterationError,
    interface_energy,
)
from .interface import FluidStructureInterface, mode_scale
from .partial import PartialRecord, partial_path
from .partners import CFDPartner
from .record import RunRecord, physics_config
from .settings import CaseConfig
from .signals import excitation, raised_cosine_ramp

__all__ = [
    "run_case",
    "run_coupled",
    "resolve_config",
    "CoupledSimulation",
    "mesh_builders",
    "model_builders",
    "build_mesh",
    "build_model",
    "load_case",
    "CHECKPOINT_NAME",
]

log = logging.getLogger(__name__)

#: File name of the coupled checkpoint in ``run.directory``.
CHECKPOINT_NAME = "coupled_checkpoint.npz"
CHECKPOINT_FORMAT = "fairing-fsi-coupled-checkpoint"

#: Mesh builders: name -> callable or "package.module:function" (called with ``**options``).
mesh_builders = Registry("mesh builder")
#: Modal-model builders: name -> callable or dotted path (called with ``**options``).
model_builders = Registry("modal-model builder")


def _import_dotted(ref: str):
    mod, _, attr = ref.partition(":")
    if not mod or not attr:
        raise ConfigError(
            f"builder = {ref!r}: not registered and not a dotted path 'package.module:function'"
        )
    try:
        obj = importlib.import_module(mod)
    except ImportError as exc:
        raise ConfigError(f"builder = {ref!r}: cannot import {mod!r} ({exc})") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"builder = {ref!r}: {mod!r} has no attribute {attr!r}") from None
    return obj


def _resolve_builder(registry: Registry, name: str):
    if name in registry:
        obj = registry.get(name)
        return _import_dotted(obj) if isinstance(obj, str) else obj
    return _import_dotted(name)


def _read_mesh(path=None, **options):
    from ..mesh import read

    if path is None:
        raise ConfigError("mesh.path = None: builder 'file' needs the mesh file")
    return read(path, **options)


mesh_builders.add("file", _read_mesh)
for _name in ("cylinder_2d", "naca0012", "sphere_3d", "plate_in_box", "square", "channel"):
    mesh_builders.add(_name, f"fsi_core.mesh.gmsh_cases:{_name}")
mesh_builders.add("box", "fsi_core.mesh.generate:box")
mesh_builders.add("rectangle", "fsi_core.mesh.generate:rectangle")


def _load_model(path=None):
    if path is None:
        raise ConfigError("structure.path = None: builder 'file' needs a ModalModel .npz")
    return ModalModel.load(path)


model_builders.add("file", _load_model)
model_builders.add("rigid_section", "fsi_core.coupling.rigid:rigid_section_model")
#: a Nastran normal-modes solution: options = fsi_core.structure.nastran.NastranSource (bdf,
#: results, modes, units ...); its resolve_options hook fills in the files' content hashes
model_builders.add("nastran", "fsi_core.structure.nastran:nastran_model")


def build_mesh(cfg: CaseConfig):
    """The fluid mesh of a case (``mesh.builder`` or, by default, ``mesh.preset``)."""
    ms = cfg.mesh
    name = ms.builder or ms.preset
    fn = _resolve_builder(mesh_builders, name)
    opts = dict(ms.options)
    if name == "file" or ms.path is not None:
        opts["path"] = ms.path
    mesh = fn(**opts)
    if not hasattr(mesh, "face_centre") or not hasattr(mesh, "patches"):
        raise ConfigError(f"mesh.builder = {name!r}: returned {type(mesh).__name__}, not a Mesh")
    return mesh


def build_model(cfg: CaseConfig) -> ModalModel:
    """The modal model of a case: builder, thickness factor, mode selection, damping override."""
    from ..structure.thickness import scale_thickness

    st = cfg.structure
    fn = _resolve_builder(model_builders, st.builder)
    opts = dict(st.options)
    if st.builder == "file" or st.path is not None:
        opts["path"] = st.path
    model = fn(**opts)
    if not isinstance(model, ModalModel):
        raise ConfigError(
            f"structure.builder = {st.builder!r}: returned {type(model).__name__}, not a ModalModel"
        )
    if st.modes is not None:
        model = model.select(list(st.modes))
    elif st.n_modes is not None:
        if st.n_modes > model.n_modes:
            raise ConfigError(
                f"structure.n_modes = {st.n_modes}: the model has only {model.n_modes} modes"
            )
        model = model.select(range(st.n_modes))
    if st.tau != 1.0:
        model = scale_thickness(model, st.tau)
    if st.damping_ratios is not None:
        z = np.asarray(st.damping_ratios, dtype=float)
        if z.size not in (1, model.n_modes):
            raise ConfigError(
                f"structure.damping_ratios = {list(st.damping_ratios)!r}: give one "
                f"value or {model.n_modes}"
            )
        model = model.with_damping(np.broadcast_to(z, (model.n_modes,)).copy())
    return model


def load_case(config) -> CaseConfig:
    """Validate a case: a dict, a :class:`CaseConfig` or the path of a TOML file."""
    if isinstance(config, CaseConfig):
        return config
    if isinstance(config, (str, Path)):
        return CaseConfig.from_toml(config)
    if not isinstance(config, dict):
        raise ConfigError(
            f"config: expected a dict, a CaseConfig or a TOML path, got {type(config).__name__}"
        )
    return CaseConfig.from_dict(copy.deepcopy(config), name="config")


def _options_hook(cfg: CaseConfig):
    """The model builder's ``resolve_options(options, name=...) -> options`` hook, or None."""
    builder = _resolve_builder(model_builders, cfg.structure.builder)
    return getattr(builder, "resolve_options", None)


def resolve_config(config) -> dict:
    """The fully resolved config (every default filled in, the model builder's options
    resolved by its ``resolve_options`` hook when it has one - e.g. the Nastran files'
    content hashes); idempotent."""
    cfg = load_case(config)
    out = cfg.resolved()
    hook = _options_hook(cfg)
    if hook is not None:
        out["structure"]["options"] = hook(dict(cfg.structure.options), name="structure.options")
    return out


def _config_hash(resolved: dict) -> str:
    """Hash of the parts of a resolved config that determine the result (for resumption)."""
    d = copy.deepcopy(resolved)
    run = d.get("run", {})
    for k in ("n_steps", "checkpoint_every", "resume", "show_progress"):
        run.pop(k, None)
    d.pop("meta", None)
    d.pop("runner", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()


def _partial_key(resolved: dict, mesh_hash: str, model) -> str:
    """Key of a run's partial record in the cache: its config, its mesh and its modal model.

    The case config alone does not name the run: two runs that differ only in the mesh
    (a grid study) or in the modal model share it, and would write one file.
    """
    h = hashlib.sha256()
    h.update(_config_hash(resolved).encode())
    h.update(str(mesh_hash).encode())
    for name in ("node_coords", "frequencies_hz", "damping_ratios", "mode_shapes"):
        a = np.ascontiguousarray(np.asarray(getattr(model, name), dtype=float))
        h.update(name.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


class CoupledSimulation:
    """A coupled run assembled from a mesh, a modal model and a validated case.

    Attributes
    ----------
    solver : FlowSolver
    interface : FluidStructureInterface
    deformer : MeshDeformer or None (method ``interface.deformation``)
    fluid : CFDPartner
    driver : CouplingDriver
    setup_s : float
    """

    def __init__(self, mesh, model: ModalModel, cfg: CaseConfig):
        from ..cfd import FlowSolver

        t0 = time.perf_counter()
        self.cfg = cfg
        self.mesh = mesh
        self.model = model
        self.mesh_hash = mesh.hash()
        rs = cfg.run
        itf = cfg.interface
        self.solver = FlowSolver(mesh, cfg.solver_settings())
        self.time_step = _check_time_step(cfg, mesh, model, self.solver)
        walls = self.solver.wall_patches()
        load = list(walls) if itf.load_patches is None else list(itf.load_patches)
        for nm in load:
            if nm not in walls:
                raise ConfigError(
                    f"interface.load_patches: {nm!r} is not a wall patch of the solver "
                    f"(wall patches: {walls})"
                )
        moving = load if itf.moving_patches is None else list(itf.moving_patches)
        moves = rs.kind in ("free_response", "forced_motion")
        self.deformer = None
        surface = np.zeros(0, np.int64)
        if moves:
            if not moving:
                raise ConfigError(
                    "interface.moving_patches: a moving structure needs at least one "
                    "moving patch (no wall patch to default to)"
                )
            self.deformer = make_deformer(
                itf.deformation,
                mesh,
                moving,
                sliding=itf.sliding_patches,
                fixed=itf.fixed_patches,
                config={"rbf": itf.rbf, "spring": itf.spring}[itf.deformation],
            )
            surface = self.deformer.surface_nodes
        self.interface = FluidStructureInterface(
            mesh, model, load, surface, settings=itf.interpolation, monitor_point=itf.monitor_point
        )
        t_modes = time.perf_counter()
        if self.deformer is not None:
            self.deformer.set_modes(self.interface.phi_nodes)
        self.deform_setup_s = time.perf_counter() - t_modes
        self.fluid = CFDPartner(
            self.solver, self.interface, self.deformer, gauge=itf.gauge_pressure
        )
        dt = rs.dt if rs.dt is not None else 1.0
        self.driver = CouplingDriver(
            self.fluid, model, cfg.coupling, dt=dt, max_displacement=rs.max_displacement
        )
        self.prescribed = None
        if rs.kind == "forced_motion":
            self.prescribed = self._prescribed_motion()
        self.t_release = None
        self.steady = None
        self.stop = None
        self.setup_s = time.perf_counter() - t0
        self._geometry_cost = None

    # ------------------------------------------------------------------ prescribed motion
    def _prescribed_motion(self):
        ex = self.cfg.run.excitation
        m = self.model.n_modes
        rs = self.cfg.run
        t = np.arange(rs.n_steps + 1) * rs.dt
        modes = list(range(m)) if ex.modes is None else list(ex.modes)
        if any(i < 0 or i >= m for i in modes) or len(set(modes)) != len(modes):
            raise ConfigError(
                f"run.excitation.modes = {ex.modes!r}: indices must be distinct and in [0, {m})"
            )
        x, xd = excitation(
            ex.signal,
            t,
            len(modes),
            band_hz=ex.band_hz,
            frequency_hz=ex.frequency_hz,
            seed=ex.seed,
            ramp_fraction=ex.ramp_fraction,
            phases=ex.phases,
            period_s=ex.period_s,
            bands_hz=ex.bands_hz,
            floor_level=ex.floor_level,
            ramp_periods=ex.ramp_periods,
        )
        if ex.displacement is not None:
            amp = ex.displacement / mode_scale(self.model)[modes]
        else:
            a = np.asarray(ex.amplitude, dtype=float)
            if a.size not in (1, len(modes)):
                raise ConfigError(
                    f"run.excitation.amplitude = {list(ex.amplitude)!r}: give one value "
                    f"or one per driven mode ({len(modes)})"
                )
            amp = np.broadcast_to(a, (len(modes),))
        q = np.zeros((t.size, m))
        qd = np.zeros((t.size, m))
        q[:, modes] = x * amp
        qd[:, modes] = xd * amp
        return t, q, qd

    # ------------------------------------------------------------------ procedure
    def geometry_update_cost(self) -> float:
        """Time [s] of one ALE geometry update (swept volumes, geometry, solver geometry), once."""
        if self._geometry_cost is None:
            m = self.mesh
            x = m.nodes.copy()
            buf = np.empty(m.n_faces)
            with self.fluid._threads():
                m.face_swept_volume(x, x, buf)  # warm-up (compiled already in a run)
                t0 = time.perf_counter()
                m.face_swept_volume(x, x, buf)
                m.update_geometry(x)
                self.solver.disc.update_geometry()
                self._geometry_cost = time.perf_counter() - t0
        return self._geometry_cost

    def _move_to(self, q_target, n_steps: int, show=None) -> None:
        """Prescribed raised-cosine motion of the frozen structure from q = 0 to ``q_target``."""
        dt = self.cfg.run.dt
        s = np.arange(1, n_steps + 1) / n_steps
        e, _ = raised_cosine_ramp(s, 1.0)
        for k in progress(range(n_steps), desc="ramp to q0", disable=_disable(show)):
            self.fluid.advance(dt, e[k] * q_target)

    def prepare(self, show: bool | None = None) -> None:
        """Steps 2-3 of the procedure: frozen flow, frozen unsteady steps, ramp to the start."""
        rs = self.cfg.run
        if rs.initial_state is not None:
            self.solver.load_checkpoint(rs.initial_state)
        if rs.steady_iterations > 0:
            self.steady = self.solver.solve_steady(
                rs.steady_iterations, rs.steady_orders, show_progress=show
            )
        if rs.kind == "steady":
            return
        for _ in progress(range(rs.frozen_steps), desc="frozen", disable=_disable(show)):
            self.solver.step(rs.dt)
        q0 = self.start_position()
        if np.any(q0 != 0.0):
            self._check_start(q0)
            self._move_to(q0, rs.ramp_steps, show)

    def start_position(self) -> np.ndarray:
        m = self.model.n_modes
        rs = self.cfg.run
        if self.prescribed is not None:
            return self.prescribed[1][0].copy()
        if rs.dof0 is not None:
            from ..structure.typical_section import physical_to_modal

            return physical_to_modal(self.model, rs.dof0)[0]
        return _per_mode("run.q0", rs.q0, m)

    def _check_start(self, q0) -> None:
        self.fluid.check_mesh(self.fluid.nodes_for(q0), q0)

    def release(self) -> None:
        """Step 4's start: the coupled clock starts (t = 0) with the loads of the current state."""
        rs = self.cfg.run
        m = self.model.n_modes
        q0 = self.start_position()
        if self.prescribed is not None:
            v0 = self.prescribed[2][0].copy()
        elif rs.dof_rate0 is not None:
            from ..structure.typical_section import physical_to_modal

            v0 = physical_to_modal(self.model, velocity=rs.dof_rate0)[1]
        else:
            v0 = _per_mode("run.qdot0", rs.qdot0, m)
        self.t_release = float(self.solver.time)
        self.driver.release(q0, v0, t0=0.0)

    def march(
        self, n_steps: int | None = None, *, show: bool | None = None, checkpoint=None
    ) -> None:
        """Advance to ``n_steps`` steps after the release (checkpoints: ``checkpoint_every``)."""
        rs = self.cfg.run
        total = rs.n_steps if n_steps is None else int(n_steps)
        d = self.driver
        every = rs.checkpoint_every
        bar = progress(total=total, initial=d.n, desc=rs.kind, disable=_disable(show))
        # histories so far, readable while the run goes on (fsi_core.coupling.partial)
        partial = PartialRecord(
            partial_path(rs.directory, _partial_key(self.cfg.resolved(), self.mesh_hash, self.model)),
            total, rs.kind,
            print_progress=bool(bar.disable) and show is None,
        )
        status = "failed"
        try:
            while d.n < total:
                if rs.kind == "free_response":
                    d.step()
                elif rs.kind == "forced_motion":
                    k = d.n + 1
                    d.step_prescribed(self.prescribed[1][k], self.prescribed[2][k])
                else:
                    d.step_frozen()
                bar.update(1)
                partial.update(d)
                if every and d.n % every == 0 and d.n < total:
                    self.save_checkpoint(checkpoint)
            status = "completed"
        finally:
            bar.close()
            partial.close(d, status)

    # ------------------------------------------------------------------ checkpoints
    def checkpoint_path(self, path=None) -> Path:
        if path is not None:
            return Path(path)
        if self.cfg.run.directory is None:
            raise ConfigError("run.directory = None: no place for the coupled checkpoint")
        return Path(self.cfg.run.directory) / CHECKPOINT_NAME

    def save_checkpoint(self, path=None) -> Path:
        """Flow checkpoint + loop state, (the flow file first, then the index)."""
        path = self.checkpoint_path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        n = self.driver.n
        flow = path.with_name(f"{path.stem}.flow{n:07d}.npz")
        self.fluid.save(flow)
        resolved = self.cfg.resolved()
        state = self.driver.state_dict()
        meta = {
            "steady": self._steady_summary(),
            "format": CHECKPOINT_FORMAT,
            "config_hash": _config_hash(resolved),
            "mesh_hash": self.mesh_hash,
            "flow": flow.name,
            "t_release": self.t_release,
            "code_version": code_version(),
        }
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, meta=np.array(json.dumps(meta)), **state)
        old = None
        if path.exists():
            try:
                with np.load(path) as z:
                    old = json.loads(str(z["meta"])).get("flow")
            except (OSError, ValueError, KeyError):
                old = None
        tmp.replace(path)
        if old and old != flow.name:
            for f in path.parent.glob(Path(old).stem + "*"):
                f.unlink(missing_ok=True)
        return path

    def load_checkpoint(self, path=None) -> None:
        """Continue from a coupled checkpoint of the same case (config and mesh checked)."""
        path = self.checkpoint_path(path)
        try:
            z = np.load(path)
        except FileNotFoundError:
            raise ConfigError(f"coupled checkpoint {str(path)!r} does not exist") from None
        with z:
            meta = json.loads(str(z["meta"]))
            state = {k: z[k] for k in z.files if k != "meta"}
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise ConfigError(f"{str(path)!r} is not a coupled checkpoint")
        if meta["mesh_hash"] != self.mesh_hash:
            raise ConfigError(f"coupled checkpoint {str(path)!r}: written for another mesh")
        if meta["config_hash"] != _config_hash(self.cfg.resolved()):
            raise ConfigError(
                f"coupled checkpoint {str(path)!r}: written for a different case "
                "(only run.n_steps, checkpoint_every, resume may differ)"
            )
        self.fluid.load(path.with_name(meta["flow"]))
        self.driver.load_state(state)
        self.t_release = meta["t_release"]
        self._resumed_steady = meta.get("steady")

    def _steady_summary(self):
        """The steady start's figures (kept in checkpoints, so a resumed record has them)."""
        if self.steady is None:
            return getattr(self, "_resumed_steady", None)
        return {
            "converged": bool(self.steady.converged),
            "iterations": int(self.steady.iterations),
            "residual_drop_orders": float(self.steady.residual_drop_orders),
        }

    # ------------------------------------------------------------------ results
    def summary(self) -> dict:
        """Judging (delta per mode after the transient), coefficients, cost, energy, reference."""
        from ..analysis import dominant_frequency, modal_decay_rates
        from ..cfd.gas import flow_direction, lift_direction

        cfg = self.cfg
        fs = self.solver.freestream
        ref = self.solver.settings.reference
        h = self.driver.histories()
        out: dict = {
            "reference": fs.reference(length=ref.length, area=ref.area),
            "mode_frequencies_hz": self.model.frequencies_hz.tolist(),
            "mode_damping_ratios": self.model.damping_ratios.tolist(),
            "mode_scale": mode_scale(self.model).tolist(),
            "mode_names": list(self.model.mode_names)
            or [f"mode{i + 1}" for i in range(self.model.n_modes)],
            "n_cells": int(self.mesh.n_cells),
            "t_release": self.t_release,
            "setup_s": self.setup_s,
        }
        out["time_step"] = self.time_step
        if self.steady is None and getattr(self, "_resumed_steady", None):
            out["steady"] = dict(self._resumed_steady)  # from the checkpoint of a resumed run
        if self.steady is not None:
            out["steady"] = {
                "converged": bool(self.steady.converged),
                "iterations": int(self.steady.iterations),
                "residual_drop_orders": float(self.steady.residual_drop_orders),
            }
        if "t" not in h or h["t"].size == 0:
            return out
        t = h["t"]
        nt = t.size
        an = cfg.analysis
        t0 = an.t_start if an.t_start is not None else an.transient_fraction * float(t[-1])
        win = t >= t0
        out["window"] = [float(t0), float(t[-1])]
        # mean coefficients over the window, wind axes: drag along d, lift along (-sin a, cos a, 0)
        qs = fs.q_dyn * ref.area
        F = h["force"][win].mean(axis=0) if win.any() else h["force"][-1]
        M = h["moment"][win].mean(axis=0) if win.any() else h["moment"][-1]
        a, b = fs.alpha_deg, fs.beta_deg
        out["cd"] = float(F @ flow_direction(a, b)) / qs
        out["cl"] = float(F @ lift_direction(a, b)) / qs
        out["cm"] = float(M[2]) / (qs * ref.length)
        q = h["q"]
        if cfg.run.kind == "free_response" and nt > 8:
            res = modal_decay_rates(
                t, q, t_start=t0, on_error="record", tol=an.tol, min_cycles=an.min_cycles
            )
            out["delta"] = [r.delta for r in res]
            out["delta_stderr"] = [r.stderr for r in res]
            out["class"] = [r.cls for r in res]
            out["delta_window"] = [list(r.window) for r in res]
            out["delta_error"] = [r.error for r in res]
        # amplitude (half peak-to-peak) and dominant frequency per mode over the window
        if win.sum() > 8:
            qw = q[win]
            out["amplitude"] = (0.5 * np.ptp(qw, axis=0)).tolist()
            md = h["monitor_displacement"][win]
            out["monitor_amplitude"] = (0.5 * np.ptp(md, axis=0)).tolist()
            freqs = []
            for i in range(q.shape[1]):
                try:
                    freqs.append(dominant_frequency(t[win], qw[:, i]))
                except ConfigError:
                    freqs.append(float("nan"))
            out["frequency_hz"] = freqs
        # energy balance of the coupling scheme (normalised by the gross interface work,
        # which does not vanish at neutral stability: fsi_core.coupling.driver.interface_energy)
        out["energy"] = interface_energy(h)
        out["cost"] = self.cost_summary(h)
        out["coupling"] = {
            "scheme": cfg.coupling.scheme,
            "predictor": cfg.coupling.predictor,
            "integrator": cfg.coupling.integrator,
            "mean_subiterations": float(h["subiterations"][1:].mean()) if nt > 1 else 0.0,
            "unconverged_steps": int(self.driver.n_unconverged),
        }
        out["inner_iterations_mean"] = float(h["inner_iterations"][1:].mean()) if nt > 1 else 0.0
        # every unsteady flow step of the run (frozen phase included): capped steps counted
        conv = self.solver.convergence_summary()
        out["inner_convergence"] = conv
        if conv["most_capped"]:
            log.warning(
                "%.0f %% of the flow steps hit the inner-iteration cap (median residual drop "
                "%.2f orders of the %.1f asked): the time steps are not converged",
                100.0 * conv["capped_fraction"],
                conv["median_residual_drop"],
                self.solver.settings.time.inner_orders,
            )
        return out

    def cost_summary(self, h=None) -> dict:
        """Median cost per step of each component and the coupling share of the CFD step."""
        h = self.driver.histories() if h is None else h
        if "t" not in h or h["t"].size < 2:
            return {}
        per = {k: float(np.median(h[f"cost_{k}"][1:])) for k in COST_KEYS}
        cfd = per["cfd"]
        coupling = sum(v for k, v in per.items() if k != "cfd")
        return {
            "median_s_per_step": per,
            "coupling_s_per_step": coupling,
            "coupling_fraction_of_cfd": coupling / cfd if cfd > 0 else float("nan"),
            "geometry_update_s": self.geometry_update_cost(),
            "note": "cfd includes the ALE geometry update inside FlowSolver.step "
            "(geometry_update_s, measured once); coupling = interpolation (wall loads "
            "+ Eq. 9) + structure + mesh update + mesh check + sub-iteration state copies",
        }


def _disable(show):
    """tqdm ``disable`` from a show flag (None: automatic, see fsi_core.progress)."""
    return None if show is None else not show


def _per_mode(name, values, m) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return np.zeros(m)
    if v.size == 1:
        return np.full(m, float(v[0]))
    if v.size != m:
        raise ConfigError(f"{name} = {list(values)!r}: give one value or one per mode ({m})")
    return v.copy()


def run_coupled(mesh, model: ModalModel, config, *, restart=None) -> RunRecord:
    """Run a case on a mesh and a modal model built by the caller; returns the record.

    Parameters
    ----------
    mesh : fsi_core.mesh.Mesh
    model : ModalModel
    config : dict, CaseConfig or TOML path
        The case (the ``mesh``/``structure`` sections are stored but not used
        to build anything here).
    restart : path, optional
        A coupled checkpoint of the same case to continue from (default: with
        ``run.resume`` and a checkpoint in ``run.directory``, that one).
    """
    cfg = load_case(config)
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    resolved = cfg.resolved()
    sim = CoupledSimulation(mesh, model, cfg)
    rs = cfg.run
    show = rs.show_progress  # None: progress bars when stderr is a terminal (fsi_core.progress)
    status, reason, extra = "completed", "", {}
    if restart is None and rs.resume and rs.directory is not None:
        cand = Path(rs.directory) / CHECKPOINT_NAME
        if cand.exists():
            restart = cand
    try:
        if restart is not None:
            sim.load_checkpoint(restart)
            extra["resumed_from_step"] = sim.driver.n
        else:
            sim.prepare(show)
            if rs.kind != "steady":
                sim.release()
        if rs.kind == "steady":
            sim.release()
        else:
            sim.march(show=show)
    except MeshInvertedError as exc:
        exc.step = sim.driver.n + 1
        status, reason = "mesh_inverted", str(exc)
        extra["stop"] = "mesh_inverted"
        extra["inverted_cells"] = exc.cells[:50].tolist()
        extra["inverted_amplitude"] = exc.amplitude
    except AmplitudeLimitReached as exc:
        extra["inverted_amplitude"] = exc.amplitude
        extra["release_envelope"] = exc.release_envelope
        if exc.within_release_envelope:
            # the release alone reaches the limit: a set-up error, no stability verdict
            status, reason = "failed", str(exc)
            extra["stop"] = "release_reaches_limit"
        else:
            status, reason = "mesh_inverted", str(exc)
            extra["stop"] = "amplitude_limit"
    except Exception as exc:  # noqa: BLE001 - classified below; a run never crashes its caller
        from ..cfd.errors import DivergenceError, NumericalFailure

        if isinstance(exc, DivergenceError) and exc.reason == "inverted_cells":
            # the moved mesh arrived inverted at the flow solver: the structure's deformation
            status, extra["stop"] = "mesh_inverted", "mesh_inverted"
            reason = str(exc)
        elif isinstance(exc, NumericalFailure):
            # the numerics failed (NaN, negative density/pressure, a stalled inner solve):
            # its own status, never a divergent (or any) stability verdict
            status = "numerical_failure"
            extra["stop"] = (
                "flow_diverged" if isinstance(exc, DivergenceError) else "inner_solve_stalled"
            )
            reason = f"{type(exc).__name__}: {exc}"
            extra["numerical_failure"] = {
                "error": type(exc).__name__,
                "step": getattr(exc, "step", None),
                "time": getattr(exc, "time", None),
                "cause": getattr(exc, "reason", None),
            }
            if getattr(exc, "checkpoint", None):
                extra["flow_state"] = exc.checkpoint
        elif isinstance(exc, ConfigError) and not sim.driver.released:
            raise
        else:
            status = "failed"
            reason = f"{type(exc).__name__}: {exc}"
            extra["traceback"] = "".join(traceback.format_exception(exc))
            if isinstance(exc, SubiterationError):
                extra["stop"] = "subiterations"
    if status == "numerical_failure" and extra.get("flow_state"):
        try:  # the flow solver saved its last good (start-of-step) state: go back to it
            sim.solver.load_checkpoint(extra["flow_state"])
        except Exception as exc:  # noqa: BLE001 - keep the classification, report the problem
            extra["saved_state_error"] = f"{type(exc).__name__}: {exc}"
    if (
        status != "completed"
        and rs.directory is not None
        and sim.driver.released
        and "saved_state_error" not in extra
    ):
        try:  # the last accepted state, for inspection or a restart with other settings
            extra["saved_state"] = str(
                sim.save_checkpoint(Path(rs.directory) / "diverged_state.npz")
            )
        except Exception as exc:  # noqa: BLE001 - a failed save must not hide the result
            extra["saved_state_error"] = f"{type(exc).__name__}: {exc}"
    if status != "completed":
        log.warning("run ended with status %s: %s", status, reason)
    hist = sim.driver.histories() if sim.driver.released else {}
    summary = sim.summary() if sim.driver.released else {}
    summary.update(extra)
    summary["wall_s"] = time.perf_counter() - t_start
    # CPU seconds of this process (all threads): comparable across a shared, loaded machine
    summary["cpu_s"] = time.process_time() - cpu_start
    summary["n_steps_done"] = int(sim.driver.n)
    if "interface_check" not in summary:
        summary["interface_check"] = _interface_check(sim)
    kind = rs.kind
    return RunRecord(
        run_id=_run_id(resolved),
        kind=kind,
        config=resolved,
        mesh_hash=sim.mesh_hash,
        code_version=code_version(),
        status=status,
        reason=reason[:2000],
        histories=hist,
        summary=_json_safe(summary),
    )


def _interface_check(sim: CoupledSimulation) -> dict:
    """SU2-style virtual-work check of the transfer pair on the current loads, set-up figures."""
    itf = sim.interface
    out = {
        "n_load_faces": int(itf.faces.size),
        "n_surface_nodes": int(itf.surface_nodes.size),
        "build_s": itf.build_time_s,
        "deform_modes_s": sim.deform_setup_s,
    }
    if itf.faces.size:
        wl = sim.solver.wall_loads(list(itf.load_patches))
        f = wl.traction * wl.area[:, None]
        q = np.ones(itf.n_modes)
        vw = itf.virtual_work_check(f, q)
        out["virtual_work"] = vw
        log.info(
            "virtual work: fluid %.10e, structure %.10e (relative difference %.2e)",
            vw["fluid"],
            vw["structure"],
            vw["relative_difference"],
        )
    return out


def _json_safe(o):
    if isinstance(o, dict):
        return {str(k): _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return _json_safe(o.tolist())
    if isinstance(o, (np.floating, float)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def _run_id(resolved: dict) -> str:
    """Id of a run from its physics alone: execution options (where checkpoints and output go,
    how often, resumption, progress bars) do not change what the run computes."""
    d = content_identity(physics_config(resolved))  # a file by its content, not its path
    return "run-" + hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _check_time_step(cfg: CaseConfig, mesh, model: ModalModel, solver) -> dict:
    """:func:`~fsi_core.coupling.timestep.check_time_step` for a case (raises on a bad run.dt)."""
    from ..structure.integrators import make_integrator
    from .timestep import check_time_step

    rs = cfg.run
    if rs.kind == "steady" or rs.dt is None:
        return {}
    fs = solver.freestream
    return check_time_step(
        rs.dt,
        kind=rs.kind,
        frequencies_hz=model.frequencies_hz,
        integrator=make_integrator(cfg.coupling.integrator, model),
        integrator_name=cfg.coupling.integrator,
        mesh=mesh,
        speed=fs.speed,
        sound_speed=fs.sound_speed,
        critical_band=cfg.analysis.tol,
    )


def run_case(config) -> RunRecord:
    """Run one case from its config (dict, TOML path or CaseConfig) and return its RunRecord.

    Builds the mesh (``[mesh]``) and the modal model (``[structure]``) and calls
    :func:`run_coupled`. Invalid input raises ConfigError; a run that diverges
    or fails while marching returns a record with that status.
    """
    cfg = load_case(config)
    if _options_hook(cfg) is not None:  # the record's config holds the resolved options
        cfg = load_case(resolve_config(cfg))
    mesh = build_mesh(cfg)
    model = build_model(cfg)
    rec = run_coupled(mesh, model, cfg)
    # the structure as run: what its builder recorded, and the modes kept
    rec.summary["structure"] = _json_safe(
        {
            "builder": cfg.structure.builder,
            "model_metadata": dict(model.metadata),
            "mode_names": list(model.mode_names),
            "frequencies_hz": model.frequencies_hz.tolist(),
            "n_structural_nodes": int(model.n_nodes),
        }
    )
    return rec


run_case.resolve_config = resolve_config
