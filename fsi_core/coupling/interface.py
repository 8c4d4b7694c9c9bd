"""The fluid-structure interface: mode shapes on the wetted surface, built once.

Paper Sec. 2.2-2.3 and the design notes "Linear pieces are precomputed once": the
TPS/RBF operator ``H`` from the structural nodes to the aerodynamic targets is
factorised once, and every mode shape is interpolated once to

* the centres of the loaded wall faces, ``phi_i(x_f) = (H_f phi_i)(x_f)``: the
  generalized force of Eq. 9 is then one small dense product per step,
  ``F = Phi_f^T (t S)``, with the current face areas;
* the nodes of the moving patches, ``phi_i(x_n) = (H_n phi_i)(x_n)``: the
  surface displacement that the spring analogy spreads into the volume (one
  volume field per mode, precomputed by the deformer);
* an optional monitor point.

Transfer pairs (the design notes): the force transfer is the transpose of the
displacement transfer. Nodal structural forces ``f_s = H_f^T f_f`` do on any
structural displacement ``u_s`` the work the face forces ``f_f`` do on the
interpolated displacement ``H_f u_s``; and ``F_i = phi_i . f_s`` (structure
side) equals Eq. 9 on the fluid side. :meth:`FluidStructureInterface.virtual_work_check`
evaluates both sides, as SU2 prints it.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..config import ConfigError, check_array
from ..interpolation import InterpolationSettings, RBFInterpolator
from ..structure.modal import ModalModel, mode_scale  # noqa: F401  (re-exported)

__all__ = ["FluidStructureInterface", "mode_scale"]

log = logging.getLogger(__name__)


class FluidStructureInterface:
    """Mode shapes at wall-face centres, moving-surface nodes and a monitor point.

    Parameters
    ----------
    mesh : fsi_core.mesh.Mesh
        The fluid mesh at its reference position.
    model : ModalModel
        Structural modes (node coordinates and vector shapes).
    load_patches : sequence of str
        Wall patches whose loads enter Eq. 9 (may be empty: structure in vacuo).
    surface_nodes : (ns,) int array
        Fluid-mesh nodes that follow the structure (the deformer's
        ``surface_nodes``; may be empty for a frozen mesh).
    settings : InterpolationSettings, optional
        TPS by default.
    monitor_point : (3,) array_like, optional
        Point whose displacement is recorded; default the structural node of
        largest summed ``|phi|`` over the modes.

    Attributes
    ----------
    faces : (nf,) int64
        Loaded wall faces, in ``FlowSolver.wall_loads(load_patches)`` order.
    phi_faces : (m, nf, 3)
    phi_nodes : (m, ns, 3)
    phi_monitor : (m, 3)
    build_time_s : float
    """

    def __init__(
        self,
        mesh,
        model: ModalModel,
        load_patches,
        surface_nodes,
        *,
        settings: InterpolationSettings | None = None,
        monitor_point=None,
    ):
        t0 = time.perf_counter()
        if not isinstance(model, ModalModel):
            raise ConfigError(f"model: expected a ModalModel, got {type(model).__name__}")
        self.model = model
        self.settings = settings or InterpolationSettings()
        self.load_patches = tuple(load_patches)
        names = [p.name for p in mesh.patches]
        for nm in self.load_patches:
            if nm not in names:
                raise ConfigError(
                    f"interface.load_patches: {nm!r} is not a patch of the mesh ({names})"
                )
        self.n_modes = model.n_modes
        m = self.n_modes
        self.faces = (
            mesh.faces_of(list(self.load_patches)) if self.load_patches else np.zeros(0, np.int64)
        )
        self.surface_nodes = np.asarray(surface_nodes, dtype=np.int64)
        self.planar = mesh.ndim == 2
        centres, shapes = self._control_points(model)
        self.control_points, self.control_shapes = centres, shapes
        self.interpolator = RBFInterpolator(centres, settings=self.settings)
        x_faces = mesh.face_centre[self.faces] if self.faces.size else np.zeros((0, 3))
        x_nodes = mesh.nodes[self.surface_nodes] if self.surface_nodes.size else np.zeros((0, 3))
        if self.planar:  # 2-D: interpolate in the x-y plane, both node layers alike
            x_faces = x_faces * [1.0, 1.0, 0.0]
            x_nodes = x_nodes * [1.0, 1.0, 0.0]
        self.face_operator = self.interpolator.operator(x_faces) if self.faces.size else None
        self.phi_faces = (
            self.face_operator.apply_modes(shapes) if self.faces.size else np.zeros((m, 0, 3))
        )
        self.phi_nodes = self._apply(x_nodes, shapes)
        if monitor_point is None:
            k = int(np.argmax(np.linalg.norm(shapes, axis=2).sum(axis=0)))
            monitor_point = model.node_coords[k]
        self.monitor_point = check_array("monitor_point", monitor_point, shape=(3,))
        mp = self.monitor_point * [1.0, 1.0, 0.0] if self.planar else self.monitor_point
        self.phi_monitor = self._apply(mp[None, :], shapes)[:, 0, :]
        if mesh.ndim == 2 and self.phi_nodes.size:
            # a 2-D mesh moves in its plane: every mode must (to round-off) have no z part
            zmax = float(np.abs(self.phi_nodes[..., 2]).max())
            scale = float(np.abs(self.phi_nodes).max())
            if zmax > 1e-9 * scale:
                i = int(np.argmax(np.abs(self.phi_nodes[..., 2]).max(axis=1)))
                raise ConfigError(
                    f"mode {i} moves the 2-D mesh out of its plane (|phi_z| up to "
                    f"{zmax:.3e} of {scale:.3e}); a 2-D case needs in-plane modes"
                )
            self.phi_nodes[..., 2] = 0.0
        # Eq. 9 operator on the flattened traction: F = Phi_f (m, 3 nf) @ (t S).ravel()
        self._phi_flat = np.ascontiguousarray(self.phi_faces.reshape(m, -1))
        self.build_time_s = time.perf_counter() - t0
        log.info(
            "interface: %d modes on %d load faces and %d surface nodes (%s), built in %.3g s",
            m,
            self.faces.size,
            self.surface_nodes.size,
            self.settings.kernel,
            self.build_time_s,
        )

    def _control_points(self, model):
        """Structural nodes and shapes; for a 2-D mesh projected onto the x-y plane.

        A 2-D (one-layer extruded) mesh moves in its plane with both node layers
        alike, so the interpolation is done in (x, y): structural nodes that
        coincide in (x, y) (e.g. a model with nodes on both layers) are merged,
        and must carry the same shape there.
        """
        x, phi = model.node_coords, model.mode_shapes
        if not self.planar:
            return x, phi
        xy = x[:, :2]
        tol = 1e-9 * max(float(np.linalg.norm(np.ptp(xy, axis=0))), 1e-300)
        key = np.round(xy / tol).astype(np.int64)
        _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(first)  # keep the structural node order (first occurrences)
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        first, inv = first[order], rank[inv.ravel()]
        merged = phi[:, first, :]
        dev = np.abs(phi - merged[:, inv, :]).max() if phi.size else 0.0
        if dev > 1e-9 * max(float(np.abs(phi).max()), 1e-300):
            raise ConfigError(
                f"the modal model has nodes that coincide in (x, y) with different mode "
                f"shapes (up to {dev:.3e}); a 2-D case needs z-independent modes"
            )
        pts = np.zeros((first.size, 3))
        pts[:, :2] = xy[first]
        return pts, merged

    def _apply(self, targets, shapes):
        if targets.shape[0] == 0:
            return np.zeros((shapes.shape[0], 0, 3))
        return self.interpolator.operator(targets).apply_modes(shapes)

    # ------------------------------------------------------------------ Eq. 9
    def generalized_force(self, traction, area) -> np.ndarray:
        """Eq. 9, ``F_i = sum_f phi_i(x_f) . t_f S_f``, for the loaded faces.

        Parameters
        ----------
        traction : (nf, 3) ndarray
            Force per unit area of the fluid on the wall (``WallLoads.traction``).
        area : (nf,) ndarray
            Current face areas.
        """
        if self.faces.size == 0:
            return np.zeros(self.n_modes)
        # allocation: one (nf, 3) temporary per step
        return self._phi_flat @ (traction * area[:, None]).reshape(-1)

    def surface_displacement(self, q) -> np.ndarray:
        """Displacement of the moving surface nodes, ``sum_i q_i phi_i(x_n)`` (Eq. 6)."""
        return np.tensordot(np.asarray(q, dtype=float), self.phi_nodes, axes=(0, 0))

    def monitor_displacement(self, q) -> np.ndarray:
        """Displacement (3,) of the monitor point for generalized displacements ``q``."""
        return np.asarray(q, dtype=float) @ self.phi_monitor

    def max_displacement(self, q) -> float:
        """Largest displacement magnitude over the moving surface nodes [m]."""
        if self.phi_nodes.shape[1] == 0:
            return 0.0
        return float(np.linalg.norm(self.surface_displacement(q), axis=1).max())

    # ------------------------------------------------------------------ transfer pairs
    def nodal_forces(self, face_forces) -> np.ndarray:
        """Conservative transfer of face forces (nf, 3) to structural nodal forces ``H_f^T f``.

        The forces are at :attr:`control_points` (the structural nodes; for a 2-D
        mesh their distinct (x, y) positions).
        """
        f = check_array("face_forces", face_forces, shape=(self.faces.size, 3))
        if self.faces.size == 0:
            return np.zeros((self.control_points.shape[0], 3))
        return self.face_operator.transfer_forces(f)

    def virtual_work_check(self, face_forces, q) -> dict:
        """Work of the face forces on the modal displacement, fluid side vs structure side.

        Fluid side: ``W_f = sum_f f_f . (sum_i q_i phi_i(x_f))`` on the wall
        faces. Structure side: ``W_s = sum_s (H_f^T f)_s . (sum_i q_i phi_i(x_s))``
        with the transferred nodal forces, and ``W_q = q . F`` with Eq. 9.
        All three agree to round-off when the transfer is consistent.
        """
        f = check_array("face_forces", face_forces, shape=(self.faces.size, 3))
        q = check_array("q", np.atleast_1d(q), shape=(self.n_modes,))
        u_f = np.tensordot(q, self.phi_faces, axes=(0, 0))
        w_f = float(np.sum(u_f * f))
        u_s = np.tensordot(q, self.control_shapes, axes=(0, 0))
        w_s = float(np.sum(u_s * self.nodal_forces(f)))
        w_q = float(q @ (self._phi_flat @ f.reshape(-1)))
        scale = max(abs(w_f), abs(w_s), 1e-300)
        return {
            "fluid": w_f,
            "structure": w_s,
            "generalized": w_q,
            "relative_difference": max(abs(w_f - w_s), abs(w_f - w_q)) / scale,
        }

    def __repr__(self) -> str:
        return (
            f"FluidStructureInterface(n_modes={self.n_modes}, n_faces={self.faces.size}, "
            f"n_surface_nodes={self.surface_nodes.size}, kernel={self.settings.kernel!r})"
        )
