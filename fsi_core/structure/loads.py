"""Generalized aerodynamic forces (Eq. 9 of the paper) with vector mode shapes.

The paper's Eq. 9, ``F = sum phi_i p_i S_i``, written for vector mode shapes
and a full traction vector::

    F_i = sum_f phi_i(x_f) . t_f S_f                                    (Eq. 9)

where ``phi_i(x_f)`` is mode ``i`` interpolated to the centre of aerodynamic
wall face ``f`` (TPS, Eq. 10-18), ``S_f`` the face area and ``t_f`` the force
per unit area that the fluid exerts on the structure,

    t_f = (p_f - p_ref) n_f + tau_f

with ``n_f`` the unit normal pointing **into the structure** (out of the fluid
domain: the area vector of a wall face of the finite-volume mesh, which points
from its fluid cell outwards) and ``tau_f`` the viscous wall traction when given.
``p_ref`` is a gauge pressure (the result does not depend on it for a closed or
doubly wetted surface, and it improves round-off on open ones).

``F . qdot`` is the power of the face loads on the modal velocity field
``u_f = sum_i phi_i(x_f) qdot_i``; this virtual-work identity is what makes the
coupled energy balance right, and it is tested.

For a run on a fixed set of faces the mode shapes never change, so
:class:`GeneralizedForceOperator` precomputes ``G = [phi_i(x_f) S_f]`` once;
each step is then one small dense matrix-vector product (``the design notes``:
"Linear pieces are precomputed once").
"""

from __future__ import annotations

import numpy as np

from ..config import ConfigError, check_array

__all__ = [
    "generalized_force",
    "face_traction",
    "face_velocity",
    "load_power",
    "GeneralizedForceOperator",
]


def _check_shapes(phi_faces, traction=None, area=None):
    phi = check_array("phi_faces", phi_faces, shape=(None, None, 3))
    nf = phi.shape[1]
    out = [phi]
    if traction is not None:
        out.append(check_array("traction", traction, shape=(nf, 3)))
    if area is not None:
        a = check_array("area", np.atleast_1d(area), shape=(nf,))
        if np.any(a < 0):
            bad = int(np.flatnonzero(a < 0)[0])
            raise ConfigError(f"area[{bad}] = {float(a[bad])!r}: face areas must be >= 0")
        out.append(a)
    return out


def generalized_force(phi_faces, traction, area) -> np.ndarray:
    """Eq. 9: ``F_i = sum_f phi_i(x_f) . t_f S_f``.

    Parameters
    ----------
    phi_faces : (m, nf, 3) array_like
        Mode shapes at the face centres [1/sqrt(kg) for mass-normalised shapes].
    traction : (nf, 3) array_like
        Force per unit area on the structure [Pa] (see :func:`face_traction`).
    area : (nf,) array_like
        Face areas [m^2].

    Returns
    -------
    (m,) ndarray
        Generalized forces [N m / (m sqrt(kg))] = the virtual work per unit q.
    """
    phi, t, a = _check_shapes(phi_faces, traction, area)
    m, nf, _ = phi.shape
    # F = Phi_f^T (t S): one (m, 3 nf) x (3 nf,) product, no loop over faces
    return phi.reshape(m, 3 * nf) @ (t * a[:, None]).reshape(3 * nf)


def face_traction(pressure, normal, viscous_traction=None, *, p_ref: float = 0.0) -> np.ndarray:
    """Traction on the structure, ``t_f = (p_f - p_ref) n_f + tau_f``.

    Parameters
    ----------
    pressure : (nf,) array_like
        Static pressure at the wall faces [Pa].
    normal : (nf, 3) array_like
        Unit normals pointing into the structure (out of the fluid domain).
    viscous_traction : (nf, 3) array_like, optional
        Viscous force per unit area exerted by the fluid on the wall [Pa].
    p_ref : float
        Gauge pressure subtracted from ``pressure`` [Pa].
    """
    p = check_array("pressure", np.atleast_1d(pressure), shape=(None,))
    n = check_array("normal", normal, shape=(p.shape[0], 3))
    t = (p - float(p_ref))[:, None] * n
    if viscous_traction is not None:
        t = t + check_array("viscous_traction", viscous_traction, shape=(p.shape[0], 3))
    return t


def face_velocity(phi_faces, qdot) -> np.ndarray:
    """Modal velocity field at the faces, ``u_f = sum_i phi_i(x_f) qdot_i`` (Eq. 6)."""
    phi = check_array("phi_faces", phi_faces, shape=(None, None, 3))
    qd = check_array("qdot", np.atleast_1d(qdot), shape=(phi.shape[0],))
    return np.tensordot(qd, phi, axes=(0, 0))


def load_power(traction, area, velocity) -> float:
    """Power of the face loads on a velocity field, ``sum_f t_f . u_f S_f`` [W]."""
    t = check_array("traction", traction, shape=(None, 3))
    a = check_array("area", np.atleast_1d(area), shape=(t.shape[0],))
    u = check_array("velocity", velocity, shape=(t.shape[0], 3))
    return float(np.einsum("fk,fk,f->", t, u, a))


class GeneralizedForceOperator:
    """Eq. 9 as a precomputed linear operator on a fixed set of faces.

    Parameters
    ----------
    phi_faces : (m, nf, 3) array_like
        Mode shapes at the face centres.
    area : (nf,) array_like
        Face areas [m^2].
    normal : (nf, 3) array_like, optional
        Unit normals into the structure; needed for :meth:`from_pressure`.

    Attributes
    ----------
    traction_matrix : (m, 3 nf) ndarray
        ``G[i, 3 f + k] = phi_i(x_f)_k S_f``, so ``F = G @ t.ravel()``.
    pressure_matrix : (m, nf) ndarray or None
        ``G_p[i, f] = phi_i(x_f) . n_f S_f``, so ``F = G_p @ (p - p_ref)``.

    Notes
    -----
    The matrices are built from the reference face geometry; under large
    deformation with re-linearisation build a new operator (or call
    :func:`generalized_force` with the current areas and tractions).
    """

    def __init__(self, phi_faces, area, normal=None):
        phi, a = _check_shapes(phi_faces, None, area)
        m, nf, _ = phi.shape
        self.n_modes, self.n_faces = m, nf
        self.traction_matrix = np.ascontiguousarray((phi * a[None, :, None]).reshape(m, 3 * nf))
        self.pressure_matrix = None
        if normal is not None:
            n = check_array("normal", normal, shape=(nf, 3))
            self.pressure_matrix = np.ascontiguousarray(np.einsum("mfk,fk,f->mf", phi, n, a))

    def from_traction(self, traction) -> np.ndarray:
        """Generalized force for a traction field (nf, 3)."""
        t = check_array("traction", traction, shape=(self.n_faces, 3))
        return self.traction_matrix @ t.reshape(-1)

    def from_pressure(self, pressure, viscous_traction=None, *, p_ref: float = 0.0) -> np.ndarray:
        """Generalized force for a wall pressure (nf,) plus optional viscous traction."""
        if self.pressure_matrix is None:
            raise ConfigError("GeneralizedForceOperator: built without normals; pass normal= to use pressures")
        p = check_array("pressure", np.atleast_1d(pressure), shape=(self.n_faces,))
        f = self.pressure_matrix @ (p - float(p_ref))
        if viscous_traction is not None:
            f = f + self.from_traction(viscous_traction)
        return f

    def __call__(self, pressure, viscous_traction=None, *, p_ref: float = 0.0) -> np.ndarray:
        return self.from_pressure(pressure, viscous_traction, p_ref=p_ref)

    def __repr__(self) -> str:
        return f"GeneralizedForceOperator(n_modes={self.n_modes}, n_faces={self.n_faces})"
