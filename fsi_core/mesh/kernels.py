"""Numba kernels of the mesh: geometry, swept volumes, cell checks, quality metrics.

Geometry definitions (shared by every kernel here, so that they are mutually
consistent and the discrete geometric conservation law holds exactly):

* A triangular face is the flat triangle of its three nodes.
* A face with ``n > 3`` nodes (quadrilateral, possibly non-planar) is the fan of
  ``n`` triangles ``(a, x_k, x_{k+1})`` about its *vertex mean* ``a`` (a linear
  function of the node coordinates, so it moves linearly when the nodes do).
* Face area vector ``S_f = sum_t 0.5 (x_k - a) x (x_{k+1} - a)``; it equals
  ``0.5 sum_k x_k x x_{k+1}`` and only depends on the boundary loop.
* The closed surface of a cell is the union of its (triangulated) faces; the
  cell volume is the volume enclosed by that triangulated surface, computed as
  a sum of signed tetrahedra ``(p, t_0, t_1, t_2)`` with apex ``p`` the cell
  vertex mean (divergence theorem, ``V = 1/3 oint x . n dS``).
* The volume swept by a moving triangle whose vertices move linearly in time is
  ``dbar . int_0^1 S(t) dt`` with ``dbar`` the mean vertex displacement and
  ``S(t)`` quadratic in t, so Simpson's rule is exact:
  ``(S(0) + 4 S(1/2) + S(1)) / 6``.  Summed over a cell's surface this is
  exactly ``V_new - V_old`` (Reynolds transport theorem on a piecewise-linear
  surface), i.e. the discrete GCL holds to round-off.

All kernels are pure ``@njit(cache=True)`` functions that write into
preallocated output arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# ---------------------------------------------------------------------------
# small vector helpers (inlined by numba)
# ---------------------------------------------------------------------------


@njit(cache=True)
def _tri_area_vec(ax, ay, az, bx, by, bz, cx, cy, cz):
    """0.5 (b - a) x (c - a)."""
    ux = bx - ax
    uy = by - ay
    uz = bz - az
    vx = cx - ax
    vy = cy - ay
    vz = cz - az
    return (0.5 * (uy * vz - uz * vy), 0.5 * (uz * vx - ux * vz), 0.5 * (ux * vy - uy * vx))


@njit(cache=True)
def _tet_vol(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Signed volume (a - p) . ((b - p) x (c - p)) / 6 (positive when the
    triangle (a, b, c) faces away from p by the right-hand rule)."""
    ax -= px
    ay -= py
    az -= pz
    bx -= px
    by -= py
    bz -= pz
    cx -= px
    cy -= py
    cz -= pz
    return (ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)) / 6.0


# ---------------------------------------------------------------------------
# face geometry
# ---------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def face_geometry(face_node_ptr, face_node_idx, x, area_vec, area, normal, centre):
    """Area vector, area, unit normal and centre of every face.

    Triangles: flat triangle. Polygons: fan about the vertex mean; the centre
    is the area-weighted mean of the fan-triangle centroids (vertex mean for a
    degenerate face). Parallel over faces, race-free.
    """
    nf = face_node_ptr.shape[0] - 1
    for f in prange(nf):
        s = face_node_ptr[f]
        n = face_node_ptr[f + 1] - s
        if n == 3:
            i0 = face_node_idx[s]
            i1 = face_node_idx[s + 1]
            i2 = face_node_idx[s + 2]
            sx, sy, sz = _tri_area_vec(x[i0, 0], x[i0, 1], x[i0, 2], x[i1, 0], x[i1, 1], x[i1, 2],
                                       x[i2, 0], x[i2, 1], x[i2, 2])
            cx = (x[i0, 0] + x[i1, 0] + x[i2, 0]) / 3.0
            cy = (x[i0, 1] + x[i1, 1] + x[i2, 1]) / 3.0
            cz = (x[i0, 2] + x[i1, 2] + x[i2, 2]) / 3.0
        else:
            ax = 0.0
            ay = 0.0
            az = 0.0
            for k in range(n):
                i = face_node_idx[s + k]
                ax += x[i, 0]
                ay += x[i, 1]
                az += x[i, 2]
            ax /= n
            ay /= n
            az /= n
            sx = 0.0
            sy = 0.0
            sz = 0.0
            wsum = 0.0
            cx = 0.0
            cy = 0.0
            cz = 0.0
            for k in range(n):
                i = face_node_idx[s + k]
                j = face_node_idx[s + (k + 1) % n]
                tx, ty, tz = _tri_area_vec(ax, ay, az, x[i, 0], x[i, 1], x[i, 2],
                                           x[j, 0], x[j, 1], x[j, 2])
                sx += tx
                sy += ty
                sz += tz
                w = np.sqrt(tx * tx + ty * ty + tz * tz)
                wsum += w
                cx += w * (ax + x[i, 0] + x[j, 0]) / 3.0
                cy += w * (ay + x[i, 1] + x[j, 1]) / 3.0
                cz += w * (az + x[i, 2] + x[j, 2]) / 3.0
            if wsum > 0.0:
                cx /= wsum
                cy /= wsum
                cz /= wsum
            else:
                cx = ax
                cy = ay
                cz = az
        area_vec[f, 0] = sx
        area_vec[f, 1] = sy
        area_vec[f, 2] = sz
        a = np.sqrt(sx * sx + sy * sy + sz * sz)
        area[f] = a
        if a > 0.0:
            normal[f, 0] = sx / a
            normal[f, 1] = sy / a
            normal[f, 2] = sz / a
        else:
            normal[f, 0] = 0.0
            normal[f, 1] = 0.0
            normal[f, 2] = 0.0
        centre[f, 0] = cx
        centre[f, 1] = cy
        centre[f, 2] = cz


# ---------------------------------------------------------------------------
# cell geometry through the cell -> face table
# ---------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def cell_geometry(cell_node_ptr, cell_node_idx, cell_face_ptr, cell_face_idx, cell_face_sign,
                  face_node_ptr, face_node_idx, x, volume, centroid):
    """Volume and centroid of every cell from its faces (divergence theorem).

    The cell is cut into signed tetrahedra (p, triangle) with p the cell vertex
    mean and the triangles those of the face definitions above, oriented out of
    the cell (``cell_face_sign`` = -1 reverses a face seen from its right
    cell). Centroid = volume-weighted mean of the tetrahedron centroids.
    Parallel over cells, race-free.
    """
    nc = cell_node_ptr.shape[0] - 1
    for c in prange(nc):
        s0 = cell_node_ptr[c]
        nn = cell_node_ptr[c + 1] - s0
        px = 0.0
        py = 0.0
        pz = 0.0
        for k in range(nn):
            i = cell_node_idx[s0 + k]
            px += x[i, 0]
            py += x[i, 1]
            pz += x[i, 2]
        px /= nn
        py /= nn
        pz /= nn
        vol = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        for q in range(cell_face_ptr[c], cell_face_ptr[c + 1]):
            f = cell_face_idx[q]
            sg = cell_face_sign[q]
            s = face_node_ptr[f]
            n = face_node_ptr[f + 1] - s
            if n == 3:
                i0 = face_node_idx[s]
                i1 = face_node_idx[s + 1]
                i2 = face_node_idx[s + 2]
                v = sg * _tet_vol(px, py, pz, x[i0, 0], x[i0, 1], x[i0, 2], x[i1, 0], x[i1, 1],
                                  x[i1, 2], x[i2, 0], x[i2, 1], x[i2, 2])
                vol += v
                mx += v * (px + x[i0, 0] + x[i1, 0] + x[i2, 0])
                my += v * (py + x[i0, 1] + x[i1, 1] + x[i2, 1])
                mz += v * (pz + x[i0, 2] + x[i1, 2] + x[i2, 2])
            else:
                ax = 0.0
                ay = 0.0
                az = 0.0
                for k in range(n):
                    i = face_node_idx[s + k]
                    ax += x[i, 0]
                    ay += x[i, 1]
                    az += x[i, 2]
                ax /= n
                ay /= n
                az /= n
                for k in range(n):
                    i = face_node_idx[s + k]
                    j = face_node_idx[s + (k + 1) % n]
                    v = sg * _tet_vol(px, py, pz, ax, ay, az, x[i, 0], x[i, 1], x[i, 2],
                                      x[j, 0], x[j, 1], x[j, 2])
                    vol += v
                    mx += v * (px + ax + x[i, 0] + x[j, 0])
                    my += v * (py + ay + x[i, 1] + x[j, 1])
                    mz += v * (pz + az + x[i, 2] + x[j, 2])
        volume[c] = vol
        if vol != 0.0:
            centroid[c, 0] = 0.25 * mx / vol
            centroid[c, 1] = 0.25 * my / vol
            centroid[c, 2] = 0.25 * mz / vol
        else:
            centroid[c, 0] = px
            centroid[c, 1] = py
            centroid[c, 2] = pz


# ---------------------------------------------------------------------------
# cell volumes straight from connectivity (local face templates)
# ---------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def cell_volume_check(cell_type, cell_node_ptr, cell_node_idx, templates, n_template_faces, x,
                      volume, min_subvolume):
    """Signed volume and smallest signed sub-tetrahedron of every cell.

    Uses the local face templates (``templates[type, face, 0:4]``, -1 padded,
    outward for a positively oriented cell) instead of the global face table,
    with exactly the same triangulation as :func:`cell_geometry`. A valid cell
    has ``min_subvolume > 0``; an inverted or tangled cell has a non-positive
    one even when its total volume is still positive. Parallel over cells.
    """
    nc = cell_type.shape[0]
    for c in prange(nc):
        t = cell_type[c]
        s0 = cell_node_ptr[c]
        nn = cell_node_ptr[c + 1] - s0
        px = 0.0
        py = 0.0
        pz = 0.0
        for k in range(nn):
            i = cell_node_idx[s0 + k]
            px += x[i, 0]
            py += x[i, 1]
            pz += x[i, 2]
        px /= nn
        py /= nn
        pz /= nn
        vol = 0.0
        vmin = np.inf
        for lf in range(n_template_faces[t]):
            n = 3 if templates[t, lf, 3] < 0 else 4
            if n == 3:
                i0 = cell_node_idx[s0 + templates[t, lf, 0]]
                i1 = cell_node_idx[s0 + templates[t, lf, 1]]
                i2 = cell_node_idx[s0 + templates[t, lf, 2]]
                v = _tet_vol(px, py, pz, x[i0, 0], x[i0, 1], x[i0, 2], x[i1, 0], x[i1, 1],
                             x[i1, 2], x[i2, 0], x[i2, 1], x[i2, 2])
                vol += v
                if v < vmin:
                    vmin = v
            else:
                ax = 0.0
                ay = 0.0
                az = 0.0
                for k in range(4):
                    i = cell_node_idx[s0 + templates[t, lf, k]]
                    ax += x[i, 0]
                    ay += x[i, 1]
                    az += x[i, 2]
                ax *= 0.25
                ay *= 0.25
                az *= 0.25
                for k in range(4):
                    i = cell_node_idx[s0 + templates[t, lf, k]]
                    j = cell_node_idx[s0 + templates[t, lf, (k + 1) % 4]]
                    v = _tet_vol(px, py, pz, ax, ay, az, x[i, 0], x[i, 1], x[i, 2],
                                 x[j, 0], x[j, 1], x[j, 2])
                    vol += v
                    if v < vmin:
                        vmin = v
        volume[c] = vol
        min_subvolume[c] = vmin


# ---------------------------------------------------------------------------
# ALE: volume swept by each face (GCL)
# ---------------------------------------------------------------------------


@njit(cache=True)
def _tri_swept(a0x, a0y, a0z, b0x, b0y, b0z, c0x, c0y, c0z,
               a1x, a1y, a1z, b1x, b1y, b1z, c1x, c1y, c1z):
    """Volume swept by triangle (a, b, c) moving linearly from state 0 to 1.

    dV = dbar . (S(0) + 4 S(1/2) + S(1)) / 6, exact since S(t) is quadratic.
    """
    s0x, s0y, s0z = _tri_area_vec(a0x, a0y, a0z, b0x, b0y, b0z, c0x, c0y, c0z)
    s1x, s1y, s1z = _tri_area_vec(a1x, a1y, a1z, b1x, b1y, b1z, c1x, c1y, c1z)
    shx, shy, shz = _tri_area_vec(0.5 * (a0x + a1x), 0.5 * (a0y + a1y), 0.5 * (a0z + a1z),
                                  0.5 * (b0x + b1x), 0.5 * (b0y + b1y), 0.5 * (b0z + b1z),
                                  0.5 * (c0x + c1x), 0.5 * (c0y + c1y), 0.5 * (c0z + c1z))
    dx = ((a1x - a0x) + (b1x - b0x) + (c1x - c0x)) / 3.0
    dy = ((a1y - a0y) + (b1y - b0y) + (c1y - c0y)) / 3.0
    dz = ((a1z - a0z) + (b1z - b0z) + (c1z - c0z)) / 3.0
    return (dx * (s0x + 4.0 * shx + s1x) + dy * (s0y + 4.0 * shy + s1y)
            + dz * (s0z + 4.0 * shz + s1z)) / 6.0


@njit(cache=True, parallel=True)
def face_swept_volume(face_node_ptr, face_node_idx, x_old, x_new, out):
    """Volume swept by every face as its nodes move linearly from x_old to x_new.

    Positive when the face moves along its area vector (the left cell grows).
    Consistent with :func:`cell_geometry`: for every cell,
    ``sum_f sign_f * out[f] == V(x_new) - V(x_old)`` to round-off (discrete
    GCL). Parallel over faces, race-free.
    """
    nf = face_node_ptr.shape[0] - 1
    for f in prange(nf):
        s = face_node_ptr[f]
        n = face_node_ptr[f + 1] - s
        if n == 3:
            i = face_node_idx[s]
            j = face_node_idx[s + 1]
            k = face_node_idx[s + 2]
            out[f] = _tri_swept(x_old[i, 0], x_old[i, 1], x_old[i, 2],
                                x_old[j, 0], x_old[j, 1], x_old[j, 2],
                                x_old[k, 0], x_old[k, 1], x_old[k, 2],
                                x_new[i, 0], x_new[i, 1], x_new[i, 2],
                                x_new[j, 0], x_new[j, 1], x_new[j, 2],
                                x_new[k, 0], x_new[k, 1], x_new[k, 2])
        else:
            a0x = 0.0
            a0y = 0.0
            a0z = 0.0
            a1x = 0.0
            a1y = 0.0
            a1z = 0.0
            for q in range(n):
                i = face_node_idx[s + q]
                a0x += x_old[i, 0]
                a0y += x_old[i, 1]
                a0z += x_old[i, 2]
                a1x += x_new[i, 0]
                a1y += x_new[i, 1]
                a1z += x_new[i, 2]
            a0x /= n
            a0y /= n
            a0z /= n
            a1x /= n
            a1y /= n
            a1z /= n
            acc = 0.0
            for q in range(n):
                i = face_node_idx[s + q]
                j = face_node_idx[s + (q + 1) % n]
                acc += _tri_swept(a0x, a0y, a0z,
                                  x_old[i, 0], x_old[i, 1], x_old[i, 2],
                                  x_old[j, 0], x_old[j, 1], x_old[j, 2],
                                  a1x, a1y, a1z,
                                  x_new[i, 0], x_new[i, 1], x_new[i, 2],
                                  x_new[j, 0], x_new[j, 1], x_new[j, 2])
            out[f] = acc


# ---------------------------------------------------------------------------
# quality metrics
# ---------------------------------------------------------------------------


@njit(cache=True)  # diagnostics, not a hot path: serial keeps compile time low
def face_quality(face_left, face_right, face_normal, face_centre, cell_centroid,
                 non_orthogonality, skewness):
    """Non-orthogonality angle (degrees) and skewness of every face.

    Non-orthogonality: angle between the face normal and d = C_R - C_L
    (boundary faces: d = x_f - C_L). Skewness (OpenFOAM definition): distance
    from the face centre to the point where the line C_L-C_R pierces the face
    plane, divided by |d| (0 on boundary faces).
    """
    nf = face_left.shape[0]
    for f in range(nf):
        L = face_left[f]
        R = face_right[f]
        if R >= 0:
            dx = cell_centroid[R, 0] - cell_centroid[L, 0]
            dy = cell_centroid[R, 1] - cell_centroid[L, 1]
            dz = cell_centroid[R, 2] - cell_centroid[L, 2]
        else:
            dx = face_centre[f, 0] - cell_centroid[L, 0]
            dy = face_centre[f, 1] - cell_centroid[L, 1]
            dz = face_centre[f, 2] - cell_centroid[L, 2]
        nx = face_normal[f, 0]
        ny = face_normal[f, 1]
        nz = face_normal[f, 2]
        dn = dx * nx + dy * ny + dz * nz
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        if d > 0.0:
            cosang = min(1.0, max(-1.0, dn / d))
            non_orthogonality[f] = np.degrees(np.arccos(cosang))
        else:
            non_orthogonality[f] = 90.0
        if R >= 0 and d > 0.0:
            if dn != 0.0:
                w = ((face_centre[f, 0] - cell_centroid[L, 0]) * nx
                     + (face_centre[f, 1] - cell_centroid[L, 1]) * ny
                     + (face_centre[f, 2] - cell_centroid[L, 2]) * nz) / dn
            else:
                w = 0.5
            ex = cell_centroid[L, 0] + w * dx - face_centre[f, 0]
            ey = cell_centroid[L, 1] + w * dy - face_centre[f, 1]
            ez = cell_centroid[L, 2] + w * dz - face_centre[f, 2]
            skewness[f] = np.sqrt(ex * ex + ey * ey + ez * ez) / d
        else:
            skewness[f] = 0.0


@njit(cache=True)  # diagnostics, not a hot path: serial keeps compile time low
def cell_edge_aspect(cell_type, cell_node_ptr, cell_node_idx, edge_templates, n_edges, x,
                     skip_dir, out):
    """Aspect ratio of every cell: longest / shortest edge.

    ``skip_dir`` >= 0 ignores edges parallel to that axis (the extrusion
    direction of a 2-D mesh, whose one-cell thickness is not a quality issue).
    """
    nc = cell_type.shape[0]
    for c in range(nc):
        t = cell_type[c]
        s0 = cell_node_ptr[c]
        lmin = np.inf
        lmax = 0.0
        for e in range(n_edges[t]):
            i = cell_node_idx[s0 + edge_templates[t, e, 0]]
            j = cell_node_idx[s0 + edge_templates[t, e, 1]]
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            l2 = dx * dx + dy * dy + dz * dz
            if skip_dir >= 0:
                dd = (dx, dy, dz)[skip_dir]
                if dd * dd > 0.999999 * l2:
                    continue
            if l2 < lmin:
                lmin = l2
            if l2 > lmax:
                lmax = l2
        if lmin > 0.0 and lmin < np.inf:
            out[c] = np.sqrt(lmax / lmin)
        else:
            out[c] = np.inf


# ---------------------------------------------------------------------------
# CSR gather (used to measure the effect of renumbering)
# ---------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def face_difference_flux(face_left, face_right, u, out):
    """Pass 1 of the two-pass residual: out[f] = u[R] - u[L] (0 on boundaries)."""
    nf = face_left.shape[0]
    nv = u.shape[1]
    for f in prange(nf):
        L = face_left[f]
        R = face_right[f]
        for k in range(nv):
            out[f, k] = (u[R, k] - u[L, k]) if R >= 0 else 0.0


@njit(cache=True, parallel=True)
def cell_gather(cell_face_ptr, cell_face_idx, cell_face_sign, face_value, out):
    """Pass 2 of the two-pass residual: out[c] = sum_f sign_cf * face_value[f]."""
    nc = cell_face_ptr.shape[0] - 1
    nv = face_value.shape[1]
    for c in prange(nc):
        for k in range(nv):
            out[c, k] = 0.0
        for q in range(cell_face_ptr[c], cell_face_ptr[c + 1]):
            f = cell_face_idx[q]
            sg = cell_face_sign[q]
            for k in range(nv):
                out[c, k] += sg * face_value[f, k]
