"""Rigid-body modes of a spring-mounted section as a :class:`ModalModel`.

A rigid body on springs (plunge, pitch, in-line ... of a section, an elastically
mounted cylinder) is just a modal model whose mode shapes are rigid-body
fields, so it runs through exactly the same coupling code path as an elastic
shell: TPS interpolation (an affine field is reproduced exactly by the TPS
affine part), Eq. 9 generalized forces, Eq. 8 integration, modal mesh
deformation.

Small rigid motion about a reference point ``p`` with translation ``t`` and
rotation ``theta``: ``u(x) = t + theta x (x - p)``. With generalized
coordinates ``r = (t, theta)`` restricted to the chosen DOFs, the kinetic
energy ``1/2 r' M r'`` of a body of mass ``m``, centre of mass ``c`` (offset
``s = c - p``) and inertia tensor ``J_c`` about its centre of mass is given
by the rigid-body mass matrix (e.g. Shabana, *Dynamics of Multibody Systems*,
Eq. 3.120)::

    M = [[ m I,      -m [s]x ],
         [ m [s]x,    J_p    ]],   J_p = J_c + m (|s|^2 I - s s^T)

(``[s]x`` the cross-product matrix; the off-diagonal blocks are the static
unbalance, ``S_alpha = m x_alpha`` of the typical aerofoil section). The
springs are diagonal in the DOFs (``K = diag(k_j)``, ``k_j`` given or from
uncoupled frequencies ``k_j = (2 pi f_j)^2 M_jj``), likewise viscous dampers
``c_j = 2 zeta_j sqrt(k_j M_jj)``. The modes solve ``K phi = omega^2 M phi``,
mass-normalised (``phi^T M phi = I``); uncoupled DOFs (diagonal ``M``) are
their own modes, in the order given.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from scipy.linalg import eigh

from ..config import ConfigError, check_array
from ..structure.modal import ModalModel

__all__ = ["rigid_section_model", "rigid_mode_field", "mass_from_mass_ratio", "DOF_ALIASES", "DOFS"]

log = logging.getLogger(__name__)

#: Rigid-body DOFs: translations along x, y, z and rotations about axes through p.
DOFS = ("x", "y", "z", "rx", "ry", "rz")
#: Common names of section DOFs (2-D sections live in the x-y plane, flow along +x).
DOF_ALIASES = {
    "inline": "x",
    "surge": "x",
    "drag": "x",
    "transverse": "y",
    "crossflow": "y",
    "plunge": "y",
    "heave": "y",
    "pitch": "rz",
}


def _cross_matrix(s) -> np.ndarray:
    s = np.asarray(s, dtype=float)
    return np.array([[0.0, -s[2], s[1]], [s[2], 0.0, -s[0]], [-s[1], s[0], 0.0]])


def mass_from_mass_ratio(mass_ratio: float, density: float, diameter: float, span: float) -> float:
    """Mass of a circular cylinder from the mass ratio (Eq. 22): ``m = m* rho pi D^2 L / 4``."""
    for name, v in (
        ("mass_ratio", mass_ratio),
        ("density", density),
        ("diameter", diameter),
        ("span", span),
    ):
        if not (
            isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) and v > 0
        ):
            raise ConfigError(f"{name} = {v!r}: must be a finite number > 0")
    return float(mass_ratio) * float(density) * math.pi * float(diameter) ** 2 * float(span) / 4.0


def _resolve_dofs(dofs) -> list[str]:
    if isinstance(dofs, str):
        dofs = [dofs]
    out = []
    for d in dofs:
        name = DOF_ALIASES.get(str(d).lower(), str(d).lower())
        if name not in DOFS:
            raise ConfigError(f"dofs: unknown DOF {d!r}; use {list(DOFS)} or {sorted(DOF_ALIASES)}")
        if name in out:
            raise ConfigError(f"dofs: DOF {d!r} ({name}) given twice")
        out.append(name)
    if not out:
        raise ConfigError("dofs: at least one DOF is needed")
    return out


def rigid_mode_field(points, dofs, reference_point=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Unit rigid-body fields at ``points``: (n_dofs, n, 3), ``u = t + theta x (x - p)``."""
    x = check_array("points", points, shape=(None, 3))
    p = check_array("reference_point", reference_point, shape=(3,))
    names = _resolve_dofs(dofs)
    r = x - p
    out = np.zeros((len(names), x.shape[0], 3))
    for k, d in enumerate(names):
        j = DOFS.index(d)
        if j < 3:
            out[k, :, j] = 1.0
        else:
            axis = np.zeros(3)
            axis[j - 3] = 1.0
            out[k] = np.cross(axis, r)
    return out


def _default_nodes(p, radius):
    """Octahedron vertices + a ring of 8 in the x-y plane: a non-planar, non-degenerate cloud."""
    ang = np.arange(8) * np.pi / 4.0
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(8)], axis=1)
    octa = np.array([[0, 0, 1.0], [0, 0, -1.0]])
    return p + radius * np.concatenate([ring, octa], axis=0)


def rigid_section_model(
    *,
    mass: float,
    dofs=("y",),
    frequencies_hz=None,
    stiffness=None,
    damping_ratios=0.0,
    inertia=None,
    reference_point=(0.0, 0.0, 0.0),
    centre_of_mass=None,
    nodes=None,
    node_radius: float = 1.0,
    mode_names=None,
    metadata=None,
) -> ModalModel:
    """A :class:`ModalModel` of a rigid body on springs (plunge, pitch, in-line ...).

    Parameters
    ----------
    mass : float
        Mass of the body [kg] (for a 2-D section: of the span the mesh
        represents; see :func:`mass_from_mass_ratio`).
    dofs : sequence of str
        Free DOFs, from :data:`DOFS` (``"x", "y", "z", "rx", "ry", "rz"``) or
        the aliases in :data:`DOF_ALIASES` (``"transverse"``/``"plunge"`` = y,
        ``"inline"`` = x, ``"pitch"`` = rz).
    frequencies_hz, stiffness : sequence, one value per DOF (one value broadcasts)
        Give exactly one: uncoupled natural frequencies ``f_j`` [Hz]
        (``k_j = (2 pi f_j)^2 M_jj``) or spring stiffnesses ``k_j`` [N/m or
        N m/rad].
    damping_ratios : float or sequence
        Viscous damping ratio of each DOF's damper, ``c_j = 2 zeta_j sqrt(k_j M_jj)``.
    inertia : float or (3, 3) array_like, optional
        Inertia about the centre of mass [kg m^2]: a (3, 3) tensor, or a scalar
        used for every rotational DOF (``J_c = inertia * I``). Required when a
        rotational DOF is free.
    reference_point : (3,) array_like
        Point ``p`` about which rotations are measured (elastic axis).
    centre_of_mass : (3,) array_like, optional
        Default ``reference_point`` (no static unbalance).
    nodes : (n, 3) array_like, optional
        Structural nodes at which the shapes are stored (the TPS control
        points). Default: the six vertices of an octahedron plus a ring of 8
        in the x-y plane, radius ``node_radius`` about ``p`` (non-planar, so
        every rigid field is reproduced exactly everywhere by the TPS affine
        part). ``mode_scale`` (max nodal ``|phi|``) of a rotational mode
        depends on the node radius: use the body's size.
    mode_names : sequence of str, optional
        Default: the DOF names for uncoupled DOFs, ``"mode1" ...`` otherwise.

    Returns
    -------
    ModalModel
        Mass-normalised shapes, frequencies in increasing order for coupled
        DOFs (DOF order for uncoupled ones); ``metadata`` records the mass,
        stiffness and damping matrices and the modal matrix ``Phi`` (DOF
        amplitudes of each mode).
    """
    names = _resolve_dofs(dofs)
    n = len(names)
    if not (
        isinstance(mass, (int, float, np.floating, np.integer)) and math.isfinite(mass) and mass > 0
    ):
        raise ConfigError(f"mass = {mass!r}: must be a finite number > 0")
    p = check_array("reference_point", reference_point, shape=(3,))
    c = p if centre_of_mass is None else check_array("centre_of_mass", centre_of_mass, shape=(3,))
    s = c - p
    rot = [d for d in names if d.startswith("r")]
    if inertia is None:
        if rot:
            raise ConfigError(
                f"inertia = None: rotational DOFs {rot} need the inertia about the "
                "centre of mass [kg m^2]"
            )
        jc = np.zeros((3, 3))
    else:
        ji = np.asarray(inertia, dtype=float)
        jc = ji * np.eye(3) if ji.ndim == 0 else check_array("inertia", ji, shape=(3, 3))
        if not np.all(np.isfinite(jc)) or not np.allclose(jc, jc.T, rtol=1e-12, atol=0.0):
            raise ConfigError(f"inertia = {ji.tolist()!r}: must be finite and symmetric")
        if np.min(np.linalg.eigvalsh(jc)) < 0:
            raise ConfigError(f"inertia = {ji.tolist()!r}: must be positive semi-definite")
    # full 6x6 rigid-body mass matrix about p (module docstring)
    sx = _cross_matrix(s)
    jp = jc + mass * (float(s @ s) * np.eye(3) - np.outer(s, s))
    m6 = np.block([[mass * np.eye(3), -mass * sx], [mass * sx, jp]])
    idx = [DOFS.index(d) for d in names]
    M = m6[np.ix_(idx, idx)]
    diag = np.diag(M).copy()
    bad = np.flatnonzero(~(diag > 0))
    if bad.size:
        raise ConfigError(
            f"inertia: DOF {names[bad[0]]!r} has zero inertia about the reference point"
        )
    if (frequencies_hz is None) == (stiffness is None):
        raise ConfigError("rigid_section_model: give exactly one of frequencies_hz and stiffness")
    if stiffness is None:
        f = check_array(
            "frequencies_hz",
            np.broadcast_to(np.asarray(frequencies_hz, dtype=float), (n,)).copy(),
            shape=(n,),
        )
        if np.any(~(f > 0)):
            raise ConfigError(f"frequencies_hz = {f.tolist()!r}: must be > 0")
        k = (2.0 * np.pi * f) ** 2 * diag
    else:
        k = check_array(
            "stiffness",
            np.broadcast_to(np.asarray(stiffness, dtype=float), (n,)).copy(),
            shape=(n,),
        )
        if np.any(~(k > 0)):
            raise ConfigError(
                f"stiffness = {k.tolist()!r}: springs must be > 0 (a free rigid-body "
                "mode has no natural frequency)"
            )
    z = check_array(
        "damping_ratios",
        np.broadcast_to(np.asarray(damping_ratios, dtype=float), (n,)).copy(),
        shape=(n,),
    )
    if np.any((z < 0) | (z >= 1)):
        raise ConfigError(f"damping_ratios = {z.tolist()!r}: must lie in [0, 1)")
    K = np.diag(k)
    C = np.diag(2.0 * z * np.sqrt(k * diag))
    coupled = bool(np.any(np.abs(M - np.diag(diag)) > 1e-14 * diag.max()))
    if coupled:
        w2, phi = eigh(K, M)  # K phi = w^2 M phi, phi^T M phi = I
        labels = [f"mode{i + 1}" for i in range(n)]
    else:
        w2 = k / diag
        phi = np.diag(1.0 / np.sqrt(diag))
        labels = list(names)
    if np.any(~(w2 > 0)):
        raise ConfigError(
            f"rigid_section_model: non-positive eigenvalue {w2.min():.3e} (check the springs)"
        )
    cm = phi.T @ C @ phi
    off = np.abs(cm - np.diag(np.diag(cm))).max() if n > 1 else 0.0
    if off > 1e-8 * max(np.abs(np.diag(cm)).max(), 1e-300):
        log.warning(
            "rigid_section_model: the dampers are not proportional; the modal damping "
            "matrix has off-diagonal terms up to %.3g (diagonal kept, as Eq. 8 assumes)",
            off,
        )
    omega = np.sqrt(w2)
    zeta = np.diag(cm) / (2.0 * omega)
    if np.any(zeta >= 1):
        raise ConfigError(
            f"damping_ratios: modal damping ratio {zeta.max():.3g} >= 1 (over-damped)"
        )
    x = (
        _default_nodes(p, float(node_radius))
        if nodes is None
        else check_array("nodes", nodes, shape=(None, 3))
    )
    unit = rigid_mode_field(x, names, p)  # (n_dofs, n_nodes, 3)
    shapes = np.tensordot(phi.T, unit, axes=(1, 0))  # mode i = sum_j phi_ji u_j
    meta = {
        "source": "fsi_core.coupling.rigid.rigid_section_model",
        "dofs": names,
        "mass": float(mass),
        "mass_matrix": M.tolist(),
        "stiffness_matrix": K.tolist(),
        "damping_matrix": C.tolist(),
        "modal_matrix": phi.tolist(),
        "reference_point": p.tolist(),
        "centre_of_mass": c.tolist(),
    }
    meta.update(metadata or {})
    return ModalModel(
        node_coords=x,
        frequencies_hz=omega / (2.0 * np.pi),
        damping_ratios=zeta,
        mode_shapes=shapes,
        mode_names=tuple(mode_names or labels),
        metadata=meta,
    )
