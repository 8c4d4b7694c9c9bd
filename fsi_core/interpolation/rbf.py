"""Radial basis functions for the TPS/RBF interpolation (Registry ``rbf_kernels``).

=================  ==========================================  ==================
name               U(r)                                        character
=================  ==========================================  ==================
``"tps"``          ``r^2 log r`` (paper Eq. 13), ``U(0) = 0``  global, CPD order 2
``"polyharmonic"`` ``-r`` (3-D biharmonic spline, Duchon 1977)  global, CPD order 1
``"wendland_c2"``  ``(1 - r/R)_+^4 (4 r/R + 1)`` (Wendland      compact support R,
                   1995), needs ``support_radius`` R            positive definite
=================  ==========================================  ==================

The polyharmonic ``r`` is used with the sign that makes it conditionally
positive definite, ``U(r) = -r`` (Wendland 2005, Cor. 8.18): with lambda = 0
the interpolant is the same as with ``+r``, but only with ``-r`` does the
``alpha^2 lambda`` diagonal of Eq. 12 smooth (with ``+r`` it can make the
system singular).

Each kernel is augmented by an affine polynomial ``a0 + a . x`` (Eq. 15-18), so
the conditionally positive definite (CPD) kernels of order <= 2 give a uniquely
solvable system on any unisolvent (non-collinear) point set (Wendland,
*Scattered Data Approximation*, 2005, Thm. 8.21). Compactly supported kernels
give a sparse system (assembled with a KD-tree) for large point sets.

A kernel is a class with ``name``, ``compact`` (bool), ``needs_support``
(bool), ``kind`` (the id of its numba implementation in
:mod:`fsi_core.interpolation.kernels`, or ``None`` to use the numpy fallback)
and ``__call__(r)`` evaluating U on an array of distances.
"""

from __future__ import annotations

import numpy as np
from scipy.special import xlogy

from ..config import ConfigError
from ..registry import Registry
from . import kernels as _k

__all__ = ["rbf_kernels", "RBFKernel", "ThinPlateSpline", "Polyharmonic", "WendlandC2", "make_kernel"]

#: Registry of radial basis functions.
rbf_kernels = Registry("RBF kernel")


class RBFKernel:
    """Base class of a radial basis function ``U(r)``."""

    name = ""
    compact = False
    needs_support = False
    kind: int | None = None

    def __init__(self, support_radius: float | None = None):
        if self.needs_support:
            if support_radius is None:
                raise ConfigError(f"support_radius: kernel {self.name!r} needs a support radius [m]")
            r = float(support_radius)
            if not (np.isfinite(r) and r > 0):
                raise ConfigError(f"support_radius = {support_radius!r}: must be finite and > 0")
            self.support_radius = r
        else:
            self.support_radius = None

    @property
    def inv_radius(self) -> float:
        return 0.0 if self.support_radius is None else 1.0 / self.support_radius

    def __call__(self, r) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        extra = "" if self.support_radius is None else f", support_radius={self.support_radius:g}"
        return f"{type(self).__name__}({self.name!r}{extra})"


@rbf_kernels.register("tps")
class ThinPlateSpline(RBFKernel):
    """Thin-plate spline ``U(r) = r^2 log r``, ``U(0) = 0`` (Eq. 13)."""

    name = "tps"
    kind = _k.KIND_TPS

    def __call__(self, r):
        r = np.asarray(r, dtype=float)
        return xlogy(r * r, r)  # r^2 log r with the limit 0 at r = 0


@rbf_kernels.register("polyharmonic")
class Polyharmonic(RBFKernel):
    """3-D polyharmonic (biharmonic) spline, ``U(r) = -r`` (CPD of order 1 with this sign)."""

    name = "polyharmonic"
    kind = _k.KIND_POLYHARMONIC

    def __call__(self, r):
        return -np.asarray(r, dtype=float)


@rbf_kernels.register("wendland_c2")
class WendlandC2(RBFKernel):
    """Wendland's C2 function ``(1 - r/R)_+^4 (4 r/R + 1)``, positive definite in R^3."""

    name = "wendland_c2"
    compact = True
    needs_support = True
    kind = _k.KIND_WENDLAND_C2

    def __call__(self, r):
        s = np.asarray(r, dtype=float) / self.support_radius
        t = np.clip(1.0 - s, 0.0, None)
        return t**4 * (4.0 * s + 1.0)


def make_kernel(name: str, support_radius: float | None = None) -> RBFKernel:
    """Instantiate a registered kernel; the support radius is passed to compact ones."""
    cls = rbf_kernels.get(name)
    if not cls.needs_support:
        return cls()
    return cls(support_radius)
