"""Numba kernels of the RBF/TPS interpolation (small, pure, race-free).

Kernel kinds (``kind`` argument), matching :mod:`fsi_core.interpolation.rbf`:

* ``0``: thin-plate spline ``U(r) = r^2 log r`` (Eq. 13), ``U(0) = 0``
* ``1``: 3-D polyharmonic ``U(r) = -r`` (sign: conditionally positive definite)
* ``2``: Wendland C2 ``U(r) = (1 - r/R)_+^4 (4 r/R + 1)``

Every kernel exists twice, compiled with ``parallel=True`` (prange over the
independent output rows) and serially; the public wrappers pick the serial one
for small work (< ``PARALLEL_MIN_WORK`` pair evaluations), where starting the
thread pool costs more than it saves (much more on an oversubscribed machine).
"""

from __future__ import annotations

import math
import types

import numpy as np
from numba import njit, prange

KIND_TPS = 0
KIND_POLYHARMONIC = 1
KIND_WENDLAND_C2 = 2


@njit(cache=True, inline="always")
def _u_from_sq(kind, r2, inv_radius):
    # U as a function of the squared distance, to skip a sqrt for the TPS
    if kind == 0:
        if r2 <= 0.0:
            return 0.0
        return 0.5 * r2 * math.log(r2)  # r^2 log r = 1/2 r^2 log r^2
    r = math.sqrt(r2)
    if kind == 1:
        return -r
    s = r * inv_radius
    if s >= 1.0:
        return 0.0
    t = 1.0 - s
    return t * t * t * t * (4.0 * s + 1.0)


def _pair_distance_sum(x):
    """sum_i sum_j |x_i - x_j| over all ordered pairs (Eq. 14 numerator).

    O(p^2) time, O(p) memory: each i sums its own row (parallel over i,
    race-free), then the row sums are added.
    """
    p = x.shape[0]
    rows = np.zeros(p)
    for i in prange(p):
        s = 0.0
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        for j in range(i + 1, p):
            d0 = x[j, 0] - xi0
            d1 = x[j, 1] - xi1
            d2 = x[j, 2] - xi2
            s += math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        rows[i] = s
    return 2.0 * rows.sum()


def _rbf_apply(kind, inv_radius, targets, centres, weights, out):
    """out[t, k] += sum_i U(|x_t - c_i|) w[i, k]  (the RBF part of Eq. 18).

    Parallel over targets (each target owns its output row: race-free);
    no temporary of size n_targets x n_centres.
    """
    nt = targets.shape[0]
    p = centres.shape[0]
    nk = weights.shape[1]
    for t in prange(nt):
        x0, x1, x2 = targets[t, 0], targets[t, 1], targets[t, 2]
        acc = np.zeros(nk)  # per-target accumulator (small, nk = number of fields)
        for i in range(p):
            d0 = x0 - centres[i, 0]
            d1 = x1 - centres[i, 1]
            d2 = x2 - centres[i, 2]
            u = _u_from_sq(kind, d0 * d0 + d1 * d1 + d2 * d2, inv_radius)
            if u != 0.0:
                for k in range(nk):
                    acc[k] += u * weights[i, k]
        for k in range(nk):
            out[t, k] += acc[k]


def _rbf_apply_transpose(kind, inv_radius, targets, centres, g, out):
    """out[i, k] += sum_t U(|x_t - c_i|) g[t, k]  (B^T g, for force transfer).

    Parallel over centres (each centre owns its output row: race-free).
    """
    nt = targets.shape[0]
    p = centres.shape[0]
    nk = g.shape[1]
    for i in prange(p):
        c0, c1, c2 = centres[i, 0], centres[i, 1], centres[i, 2]
        acc = np.zeros(nk)
        for t in range(nt):
            d0 = targets[t, 0] - c0
            d1 = targets[t, 1] - c1
            d2 = targets[t, 2] - c2
            u = _u_from_sq(kind, d0 * d0 + d1 * d1 + d2 * d2, inv_radius)
            if u != 0.0:
                for k in range(nk):
                    acc[k] += u * g[t, k]
        for k in range(nk):
            out[i, k] += acc[k]


def _rbf_matrix(kind, inv_radius, targets, centres, out):
    """Dense out[t, i] = U(|x_t - c_i|) (parallel over rows)."""
    nt = targets.shape[0]
    p = centres.shape[0]
    for t in prange(nt):
        x0, x1, x2 = targets[t, 0], targets[t, 1], targets[t, 2]
        for i in range(p):
            d0 = x0 - centres[i, 0]
            d1 = x1 - centres[i, 1]
            d2 = x2 - centres[i, 2]
            out[t, i] = _u_from_sq(kind, d0 * d0 + d1 * d1 + d2 * d2, inv_radius)


#: Pair evaluations below which the serial variant of a kernel is used.
PARALLEL_MIN_WORK = 1_000_000



def _variant(f, suffix):
    """A copy of ``f`` with its own qualified name, so that numba's on-disk cache
    (indexed by qualified name and line) keeps the two variants apart."""
    g = types.FunctionType(f.__code__, f.__globals__, f.__name__ + suffix, f.__defaults__, f.__closure__)
    g.__qualname__ = f.__qualname__ + suffix
    g.__doc__ = f.__doc__
    return g


_KERNELS = (_pair_distance_sum, _rbf_apply, _rbf_apply_transpose, _rbf_matrix)
_par = {f.__name__: njit(cache=True, parallel=True)(_variant(f, "_parallel")) for f in _KERNELS}
_ser = {f.__name__: njit(cache=True)(_variant(f, "_serial")) for f in _KERNELS}


def _pick(name, work):
    return (_par if work >= PARALLEL_MIN_WORK else _ser)[name]


def pair_distance_sum(x):
    """sum_i sum_j |x_i - x_j| over all ordered pairs (Eq. 14 numerator), O(p) memory."""
    return _pick("_pair_distance_sum", x.shape[0] ** 2 // 2)(x)


def rbf_apply(kind, inv_radius, targets, centres, weights, out):
    """out[t, k] += sum_i U(|x_t - c_i|) w[i, k] (fused, no n_t x p temporary)."""
    _pick("_rbf_apply", targets.shape[0] * centres.shape[0])(kind, inv_radius, targets, centres, weights, out)


def rbf_apply_transpose(kind, inv_radius, targets, centres, g, out):
    """out[i, k] += sum_t U(|x_t - c_i|) g[t, k] (B^T g)."""
    _pick("_rbf_apply_transpose", targets.shape[0] * centres.shape[0])(kind, inv_radius, targets, centres, g, out)


def rbf_matrix(kind, inv_radius, targets, centres, out):
    """Dense out[t, i] = U(|x_t - c_i|)."""
    _pick("_rbf_matrix", targets.shape[0] * centres.shape[0])(kind, inv_radius, targets, centres, out)
