"""Gradient and limiter kernels for the MUSCL reconstruction.

Weighted least squares (e.g. Blazek 2015, Sec. 5.3.3; Mavriplis 2003): for cell
``i`` with neighbours ``j`` (face neighbours, plus boundary-face centres)::

    d_ij = x_j - x_i,   w_ij = |d_ij|^-p,   M_i = sum_j w_ij d_ij d_ij^T
    grad W_i = sum_j c_ij (W_j - W_i),      c_ij = M_i^-1 w_ij d_ij

The coefficients ``c_ij`` depend on geometry only and are stored per entry of
the cell->face CSR table (recomputed when the mesh moves). For ``ndim == 2``
the system is 2x2 in (x, y) and faces of "empty" patches are excluded.

Limiters (per cell and variable, ``0 <= phi <= 1``, min over the cell's faces)
with ``D- = grad W_i . (x_f - x_i)`` and ``D+ = W_max - W_i`` (``D- > 0``) or
``W_min - W_i`` (``D- < 0``):

* Barth & Jespersen (1989): ``phi_f = min(1, D+ / D-)``;
* Venkatakrishnan (1995): ``phi_f = (D+^2 + eps^2 + 2 D- D+) / (D+^2 + 2 D-^2 + D- D+ + eps^2)``.

Kernels use ``error_model="numpy"``: a division by zero gives inf/NaN (caught by the
solver's divergence check) instead of a Python exception, which removes a branch
from every division and makes the face loops about twice as fast.
"""

from __future__ import annotations

import math

from numba import njit, prange

NONE = 0
BARTH_JESPERSEN = 1
VENKATAKRISHNAN = 2


@njit(cache=True, error_model="numpy", parallel=True)
def lsq_coefficients(
    cell_face_ptr,
    cell_face_idx,
    face_left,
    face_right,
    n_interior,
    face_use,
    face_centre,
    cell_centroid,
    ndim,
    weight_power,
    coef,
):
    """Least-squares gradient coefficients ``coef[k] = M_i^-1 w d`` per cell->face entry ``k``.

    ``face_use[f] == 0`` excludes a face (e.g. empty faces); its coefficient is 0.
    """
    n_cells = cell_face_ptr.shape[0] - 1
    for i in prange(n_cells):
        xi0 = cell_centroid[i, 0]
        xi1 = cell_centroid[i, 1]
        xi2 = cell_centroid[i, 2]
        m00 = 0.0
        m01 = 0.0
        m02 = 0.0
        m11 = 0.0
        m12 = 0.0
        m22 = 0.0
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            if face_use[f] == 0:
                continue
            if f < n_interior:
                j = face_right[f] if face_left[f] == i else face_left[f]
                d0 = cell_centroid[j, 0] - xi0
                d1 = cell_centroid[j, 1] - xi1
                d2 = cell_centroid[j, 2] - xi2
            else:
                d0 = face_centre[f, 0] - xi0
                d1 = face_centre[f, 1] - xi1
                d2 = face_centre[f, 2] - xi2
            if ndim == 2:
                d2 = 0.0
            w = (d0 * d0 + d1 * d1 + d2 * d2) ** (-0.5 * weight_power)
            m00 += w * d0 * d0
            m01 += w * d0 * d1
            m02 += w * d0 * d2
            m11 += w * d1 * d1
            m12 += w * d1 * d2
            m22 += w * d2 * d2
        if ndim == 2:
            det = m00 * m11 - m01 * m01
            if det != 0.0:
                inv = 1.0 / det
            else:
                inv = 0.0
            a00 = m11 * inv
            a01 = -m01 * inv
            a11 = m00 * inv
            a02 = 0.0
            a12 = 0.0
            a22 = 0.0
        else:
            c00 = m11 * m22 - m12 * m12
            c01 = m02 * m12 - m01 * m22
            c02 = m01 * m12 - m02 * m11
            det = m00 * c00 + m01 * c01 + m02 * c02
            if det != 0.0:
                inv = 1.0 / det
            else:
                inv = 0.0
            a00 = c00 * inv
            a01 = c01 * inv
            a02 = c02 * inv
            a11 = (m00 * m22 - m02 * m02) * inv
            a12 = (m01 * m02 - m00 * m12) * inv
            a22 = (m00 * m11 - m01 * m01) * inv
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            if face_use[f] == 0:
                coef[k, 0] = 0.0
                coef[k, 1] = 0.0
                coef[k, 2] = 0.0
                continue
            if f < n_interior:
                j = face_right[f] if face_left[f] == i else face_left[f]
                d0 = cell_centroid[j, 0] - xi0
                d1 = cell_centroid[j, 1] - xi1
                d2 = cell_centroid[j, 2] - xi2
            else:
                d0 = face_centre[f, 0] - xi0
                d1 = face_centre[f, 1] - xi1
                d2 = face_centre[f, 2] - xi2
            if ndim == 2:
                d2 = 0.0
            w = (d0 * d0 + d1 * d1 + d2 * d2) ** (-0.5 * weight_power)
            coef[k, 0] = w * (a00 * d0 + a01 * d1 + a02 * d2)
            coef[k, 1] = w * (a01 * d0 + a11 * d1 + a12 * d2)
            coef[k, 2] = w * (a02 * d0 + a12 * d1 + a22 * d2)


@njit(cache=True, error_model="numpy", parallel=True)
def lsq_gradient(
    cell_face_ptr, cell_face_idx, face_left, face_right, n_interior, coef, w, wb, grad
):
    """``grad[i, v, :] = sum_k coef[k] (W_nb[v] - W_i[v])``; boundary neighbours from ``wb``.

    ``wb`` holds the boundary-face states, row ``f - n_interior``.
    """
    n_cells = cell_face_ptr.shape[0] - 1
    nv = w.shape[1]
    for i in prange(n_cells):
        for v in range(nv):
            grad[i, v, 0] = 0.0
            grad[i, v, 1] = 0.0
            grad[i, v, 2] = 0.0
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            c0 = coef[k, 0]
            c1 = coef[k, 1]
            c2 = coef[k, 2]
            if f < n_interior:
                j = face_right[f] if face_left[f] == i else face_left[f]
                for v in range(nv):
                    dv = w[j, v] - w[i, v]
                    grad[i, v, 0] += c0 * dv
                    grad[i, v, 1] += c1 * dv
                    grad[i, v, 2] += c2 * dv
            else:
                b = f - n_interior
                for v in range(nv):
                    dv = wb[b, v] - w[i, v]
                    grad[i, v, 0] += c0 * dv
                    grad[i, v, 1] += c1 * dv
                    grad[i, v, 2] += c2 * dv


@njit(cache=True, inline="always", error_model="numpy")
def _limit_face(kind, dm, dp, eps2):
    """Limiter value of one face for one variable (module docstring)."""
    if kind == BARTH_JESPERSEN:
        return min(1.0, dp / dm)
    num = dp * dp + eps2 + 2.0 * dm * dp
    den = dp * dp + 2.0 * dm * dm + dm * dp + eps2
    return num / den if den > 0.0 else 1.0


@njit(cache=True, error_model="numpy", parallel=True)
def limiter(
    kind,
    cell_face_ptr,
    cell_face_idx,
    face_left,
    face_right,
    n_interior,
    face_use,
    face_centre,
    cell_centroid,
    w,
    wb,
    grad,
    eps2_cell,
    eps2_var,
    phi,
):
    """Slope limiter ``phi[i, v]`` (see module docstring); ``kind`` is a limiter code.

    ``eps2 = eps2_cell[i] * eps2_var[v]`` is Venkatakrishnan's smoothness
    threshold, ``(K h_i / L)^3`` times the squared free-stream scale of variable v.
    """
    n_cells = cell_face_ptr.shape[0] - 1
    if kind == NONE:
        for i in prange(n_cells):
            for v in range(5):
                phi[i, v] = 1.0
        return
    n_chunks = min(n_cells, 256)
    size = (n_cells + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        wmax = w[0].copy()  # per-chunk scratch
        wmin = w[0].copy()
        p = w[0].copy()
        for i in range(c * size, min(n_cells, (c + 1) * size)):
            # pass 1: neighbour extrema of all variables
            for v in range(5):
                wmax[v] = w[i, v]
                wmin[v] = w[i, v]
                p[v] = 1.0
            for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
                f = cell_face_idx[k]
                if face_use[f] == 0:
                    continue
                if f < n_interior:
                    j = face_right[f] if face_left[f] == i else face_left[f]
                    for v in range(5):
                        wj = w[j, v]
                        wmax[v] = max(wmax[v], wj)
                        wmin[v] = min(wmin[v], wj)
                else:
                    b = f - n_interior
                    for v in range(5):
                        wj = wb[b, v]
                        wmax[v] = max(wmax[v], wj)
                        wmin[v] = min(wmin[v], wj)
            e2 = eps2_cell[i]
            # pass 2: the reconstruction at every face centre
            for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
                f = cell_face_idx[k]
                if face_use[f] == 0:
                    continue
                dx = face_centre[f, 0] - cell_centroid[i, 0]
                dy = face_centre[f, 1] - cell_centroid[i, 1]
                dz = face_centre[f, 2] - cell_centroid[i, 2]
                for v in range(5):
                    dm = grad[i, v, 0] * dx + grad[i, v, 1] * dy + grad[i, v, 2] * dz
                    dp = (wmax[v] if dm > 0.0 else wmin[v]) - w[i, v]
                    if dm != 0.0:
                        p[v] = min(p[v], _limit_face(kind, dm, dp, e2 * eps2_var[v]))
            for v in range(5):
                phi[i, v] = max(p[v], 0.0)


@njit(cache=True, error_model="numpy", parallel=True)
def cell_length_scale(cell_face_ptr, cell_face_idx, face_use, face_area, cell_volume, ndim, h):
    """Characteristic cell size ``h = 2 ndim V / sum |S_f|`` (the edge of a cube/square)."""
    n_cells = cell_face_ptr.shape[0] - 1
    for i in prange(n_cells):
        s = 0.0
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            if face_use[f] != 0:
                s += face_area[f]
        h[i] = 2.0 * ndim * cell_volume[i] / s if s > 0.0 else math.pow(cell_volume[i], 1.0 / 3.0)


@njit(cache=True, inline="always", error_model="numpy")
def _phi_var(kind, i, v, grad, dx, dy, dz, wmax, wmin, wi, eps2, p):
    """min(p, limiter value of variable v at a face displaced (dx, dy, dz) from the centroid)."""
    dm = grad[i, v, 0] * dx + grad[i, v, 1] * dy + grad[i, v, 2] * dz
    dp = (wmax if dm > 0.0 else wmin) - wi
    if dm == 0.0:
        return p
    return min(p, _limit_face(kind, dm, dp, eps2))


@njit(cache=True, error_model="numpy", parallel=True)
def gradient_and_limiter(
    kind,
    cell_face_ptr,
    cell_face_idx,
    face_left,
    face_right,
    n_interior,
    face_use,
    face_centre,
    cell_centroid,
    coef,
    w,
    wb,
    grad,
    eps2_cell,
    eps2_var,
    phi,
):
    """Fused :func:`lsq_gradient` + :func:`limiter`: one gather of the neighbour states
    serves both the gradient and the neighbour extrema (same results, less memory traffic).
    The five variables are unrolled into scalars so that the per-face limiter values of
    different variables are independent (no aliasing through scratch arrays)."""
    n_cells = cell_face_ptr.shape[0] - 1
    n_chunks = min(n_cells, 256)
    size = (n_cells + n_chunks - 1) // n_chunks
    e0, e1, e2_, e3, e4 = eps2_var[0], eps2_var[1], eps2_var[2], eps2_var[3], eps2_var[4]
    for c in prange(n_chunks):
        wmax = w[0].copy()  # per-chunk scratch
        wmin = w[0].copy()
        for i in range(c * size, min(n_cells, (c + 1) * size)):
            for v in range(5):
                grad[i, v, 0] = 0.0
                grad[i, v, 1] = 0.0
                grad[i, v, 2] = 0.0
                wmax[v] = w[i, v]
                wmin[v] = w[i, v]
            for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
                f = cell_face_idx[k]
                if face_use[f] == 0:
                    continue
                c0 = coef[k, 0]
                c1 = coef[k, 1]
                c2 = coef[k, 2]
                if f < n_interior:
                    j = face_right[f] if face_left[f] == i else face_left[f]
                    for v in range(5):
                        wj = w[j, v]
                        dv = wj - w[i, v]
                        grad[i, v, 0] += c0 * dv
                        grad[i, v, 1] += c1 * dv
                        grad[i, v, 2] += c2 * dv
                        wmax[v] = max(wmax[v], wj)
                        wmin[v] = min(wmin[v], wj)
                else:
                    b = f - n_interior
                    for v in range(5):
                        wj = wb[b, v]
                        dv = wj - w[i, v]
                        grad[i, v, 0] += c0 * dv
                        grad[i, v, 1] += c1 * dv
                        grad[i, v, 2] += c2 * dv
                        wmax[v] = max(wmax[v], wj)
                        wmin[v] = min(wmin[v], wj)
            if kind == NONE:
                for v in range(5):
                    phi[i, v] = 1.0
                continue
            ec = eps2_cell[i]
            x0 = cell_centroid[i, 0]
            x1 = cell_centroid[i, 1]
            x2 = cell_centroid[i, 2]
            a0, a1, a2, a3, a4 = wmax[0], wmax[1], wmax[2], wmax[3], wmax[4]
            b0, b1, b2, b3, b4 = wmin[0], wmin[1], wmin[2], wmin[3], wmin[4]
            w0, w1, w2, w3, w4 = w[i, 0], w[i, 1], w[i, 2], w[i, 3], w[i, 4]
            p0 = p1 = p2 = p3 = p4 = 1.0
            for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
                f = cell_face_idx[k]
                if face_use[f] == 0:
                    continue
                dx = face_centre[f, 0] - x0
                dy = face_centre[f, 1] - x1
                dz = face_centre[f, 2] - x2
                p0 = _phi_var(kind, i, 0, grad, dx, dy, dz, a0, b0, w0, ec * e0, p0)
                p1 = _phi_var(kind, i, 1, grad, dx, dy, dz, a1, b1, w1, ec * e1, p1)
                p2 = _phi_var(kind, i, 2, grad, dx, dy, dz, a2, b2, w2, ec * e2_, p2)
                p3 = _phi_var(kind, i, 3, grad, dx, dy, dz, a3, b3, w3, ec * e3, p3)
                p4 = _phi_var(kind, i, 4, grad, dx, dy, dz, a4, b4, w4, ec * e4, p4)
            phi[i, 0] = max(p0, 0.0)
            phi[i, 1] = max(p1, 0.0)
            phi[i, 2] = max(p2, 0.0)
            phi[i, 3] = max(p3, 0.0)
            phi[i, 4] = max(p4, 0.0)
