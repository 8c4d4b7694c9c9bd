"""Thin-plate spline / RBF interpolation from structural nodes to aerodynamic points (Eq. 10-18).

Build once, apply many::

    from fsi_core.interpolation import make_operator
    op = make_operator(model.node_coords, face_centre, kernel="tps")
    phi_faces = op.apply_modes(model.mode_shapes)      # (m, n_faces, 3)
    nodal_forces = op.transfer_forces(face_forces)      # H^T, same virtual work
"""

from .operator import (
    InterpolationOperator,
    InterpolationSettings,
    RBFInterpolator,
    make_operator,
    mean_distance,
)
from .rbf import Polyharmonic, RBFKernel, ThinPlateSpline, WendlandC2, make_kernel, rbf_kernels

__all__ = [
    "InterpolationOperator",
    "InterpolationSettings",
    "RBFInterpolator",
    "make_operator",
    "mean_distance",
    "rbf_kernels",
    "RBFKernel",
    "ThinPlateSpline",
    "Polyharmonic",
    "WendlandC2",
    "make_kernel",
]
