"""Residual-assembly kernels (race-free two-pass scheme of the design notes).

Pass 1 writes one flux per face into ``flux[f]`` (parallel over faces, each
face owned by one iteration); pass 2 gathers, per cell, ``R_i = sum_k s_k
flux[f_k]`` over the cell->face CSR table with signs ``s_k = +1`` (left cell) or
``-1`` (right cell), parallel over cells. No thread ever writes another's data.

The semi-discrete system is ``d(V U)/dt + R(U) = 0`` with ``R_i`` the net ALE
flux out of cell ``i`` (Eq. 1-2 of the paper in finite-volume form).

Kernels use ``error_model="numpy"``: a division by zero gives inf/NaN (caught by the
solver's divergence check) instead of a Python exception, which removes a branch
from every division and makes the face loops about twice as fast.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .boundary.kernels import reconstruct_face
from .flux.kernels import riemann_flux

CONSTANT = 0
SUTHERLAND = 1


@njit(cache=True, error_model="numpy", parallel=True)
def cons_to_prim(u, gamma, w):
    """Conservative ``(rho, rho u, rho v, rho w, rho E)`` -> primitive ``(rho, u, v, w, p)``."""
    for i in prange(u.shape[0]):
        r = u[i, 0]
        inv = 1.0 / r
        a = u[i, 1] * inv
        b = u[i, 2] * inv
        c = u[i, 3] * inv
        w[i, 0] = r
        w[i, 1] = a
        w[i, 2] = b
        w[i, 3] = c
        w[i, 4] = (gamma - 1.0) * (u[i, 4] - 0.5 * r * (a * a + b * b + c * c))


@njit(cache=True, error_model="numpy")
def _interior_flux_range(
    lo, hi, riemann, face_left, face_right, face_normal, face_area, face_centre, cell_centroid,
    vgn, w, grad, phi, order, rp, flux,
):
    """Faces ``lo <= f < hi`` of :func:`interior_flux` (serial; one call per chunk).

    A function of its own so that the parallel loop holds a call, not the inlined
    Riemann solvers: numba's parallel passes on the inlined body took most of the
    cold-cache compile time of the solver.
    """
    wl = w[0].copy()  # per-chunk scratch: allocated once per chunk, not per face
    wr = w[0].copy()
    nn = face_normal[0].copy()
    out = w[0].copy()
    for f in range(lo, hi):
        reconstruct_face(face_left[f], f, order, w, grad, phi, face_centre, cell_centroid, wl)
        reconstruct_face(face_right[f], f, order, w, grad, phi, face_centre, cell_centroid, wr)
        nn[0] = face_normal[f, 0]
        nn[1] = face_normal[f, 1]
        nn[2] = face_normal[f, 2]
        riemann_flux(riemann, wl, wr, nn, vgn[f], rp, out)
        s = face_area[f]
        for v in range(5):
            flux[f, v] = out[v] * s


@njit(cache=True, error_model="numpy", parallel=True)
def interior_flux(
    riemann,
    n_interior,
    face_left,
    face_right,
    face_normal,
    face_area,
    face_centre,
    cell_centroid,
    vgn,
    w,
    grad,
    phi,
    order,
    rp,
    flux,
):
    """Pass 1, interior faces: ``flux[f] = F(W_L, W_R; n, vg) S`` with MUSCL states."""
    if n_interior == 0:
        return
    n_chunks = min(n_interior, 256)
    size = (n_interior + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        lo = c * size
        hi = min(n_interior, lo + size)
        _interior_flux_range(lo, hi, riemann, face_left, face_right, face_normal, face_area,
                             face_centre, cell_centroid, vgn, w, grad, phi, order, rp, flux)


@njit(cache=True, error_model="numpy", parallel=True)
def gather(cell_face_ptr, cell_face_idx, cell_face_sign, flux, res):
    """Pass 2: ``res[i] = sum_k sign_k flux[f_k]`` (net flux out of cell i)."""
    n_cells = cell_face_ptr.shape[0] - 1
    for i in prange(n_cells):
        r0 = 0.0
        r1 = 0.0
        r2 = 0.0
        r3 = 0.0
        r4 = 0.0
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            s = cell_face_sign[k]
            r0 += s * flux[f, 0]
            r1 += s * flux[f, 1]
            r2 += s * flux[f, 2]
            r3 += s * flux[f, 3]
            r4 += s * flux[f, 4]
        res[i, 0] = r0
        res[i, 1] = r1
        res[i, 2] = r2
        res[i, 3] = r3
        res[i, 4] = r4


@njit(cache=True, error_model="numpy", parallel=True)
def gather_abs(cell_face_ptr, cell_face_idx, flux, res):
    """``res[i] = sum_k |flux[f_k]|``: the size of the terms whose sum is ``R_i`` (the
    scale of its round-off)."""
    n_cells = cell_face_ptr.shape[0] - 1
    for i in prange(n_cells):
        for v in range(5):
            res[i, v] = 0.0
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            for v in range(5):
                res[i, v] += abs(flux[f, v])


# ---------------------------------------------------------------------------
# viscous (laminar Navier-Stokes) fluxes
# ---------------------------------------------------------------------------


@njit(cache=True, inline="always", error_model="numpy")
def viscosity(t, law, mu0, t_ref, s):
    """Dynamic viscosity: constant ``mu0`` or Sutherland ``mu0 (T/T_ref)^1.5 (T_ref+S)/(T+S)``."""
    if law == CONSTANT:
        return mu0
    return mu0 * (t / t_ref) ** 1.5 * (t_ref + s) / (t + s)


@njit(cache=True, inline="always", error_model="numpy")
def _temperature_gradient(i, w, grad, r_gas, k):
    """``grad T = (grad p - R T grad rho) / (rho R)`` from the primitive gradients."""
    rho = w[i, 0]
    t = w[i, 4] / (rho * r_gas)
    return (grad[i, 4, k] - r_gas * t * grad[i, 0, k]) / (rho * r_gas)


@njit(cache=True, error_model="numpy", parallel=True)
def viscous_interior(
    n_interior, face_left, face_right, face_normal, face_area, cell_centroid, w, grad, vp, flux
):
    """Subtract the viscous flux ``(0, tau.n, u.tau.n + k dT/dn) S`` on interior faces.

    Face gradients: average of the cell gradients corrected along the
    cell-centre line ``t = d/|d|`` (e.g. Blazek 2015 eq. 5.63; Weiss et al. 1999):
    ``grad phi_f = gbar + ((phi_R - phi_L)/|d| - gbar . t) t``.
    ``vp = (law, mu0, T_ref, S, R, cp/Pr)``.
    """
    law = int(vp[0])
    mu0, t_ref, s_su, r_gas, cp_pr = vp[1], vp[2], vp[3], vp[4], vp[5]
    for f in prange(n_interior):
        a = face_left[f]
        b = face_right[f]
        d0 = cell_centroid[b, 0] - cell_centroid[a, 0]
        d1 = cell_centroid[b, 1] - cell_centroid[a, 1]
        d2 = cell_centroid[b, 2] - cell_centroid[a, 2]
        dl = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        t0, t1, t2 = d0 / dl, d1 / dl, d2 / dl
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        # velocity-gradient tensor g[m][k] = d u_m / d x_k at the face
        g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
        uf0 = 0.5 * (w[a, 1] + w[b, 1])
        uf1 = 0.5 * (w[a, 2] + w[b, 2])
        uf2 = 0.5 * (w[a, 3] + w[b, 3])
        for m in range(3):
            ga0 = 0.5 * (grad[a, m + 1, 0] + grad[b, m + 1, 0])
            ga1 = 0.5 * (grad[a, m + 1, 1] + grad[b, m + 1, 1])
            ga2 = 0.5 * (grad[a, m + 1, 2] + grad[b, m + 1, 2])
            corr = (w[b, m + 1] - w[a, m + 1]) / dl - (ga0 * t0 + ga1 * t1 + ga2 * t2)
            ga0 += corr * t0
            ga1 += corr * t1
            ga2 += corr * t2
            if m == 0:
                g00, g01, g02 = ga0, ga1, ga2
            elif m == 1:
                g10, g11, g12 = ga0, ga1, ga2
            else:
                g20, g21, g22 = ga0, ga1, ga2
        ta = w[a, 4] / (w[a, 0] * r_gas)
        tb = w[b, 4] / (w[b, 0] * r_gas)
        gt0 = 0.5 * (
            _temperature_gradient(a, w, grad, r_gas, 0)
            + _temperature_gradient(b, w, grad, r_gas, 0)
        )
        gt1 = 0.5 * (
            _temperature_gradient(a, w, grad, r_gas, 1)
            + _temperature_gradient(b, w, grad, r_gas, 1)
        )
        gt2 = 0.5 * (
            _temperature_gradient(a, w, grad, r_gas, 2)
            + _temperature_gradient(b, w, grad, r_gas, 2)
        )
        corr = (tb - ta) / dl - (gt0 * t0 + gt1 * t1 + gt2 * t2)
        gt0 += corr * t0
        gt1 += corr * t1
        gt2 += corr * t2
        tf = 0.5 * (ta + tb)
        mu = viscosity(tf, law, mu0, t_ref, s_su)
        kc = mu * cp_pr
        div = g00 + g11 + g22
        # tau = mu (grad u + grad u^T) - 2/3 mu div(u) I  (Stokes hypothesis)
        tn0 = mu * ((g00 + g00 - 2.0 / 3.0 * div) * nx + (g01 + g10) * ny + (g02 + g20) * nz)
        tn1 = mu * ((g10 + g01) * nx + (g11 + g11 - 2.0 / 3.0 * div) * ny + (g12 + g21) * nz)
        tn2 = mu * ((g20 + g02) * nx + (g21 + g12) * ny + (g22 + g22 - 2.0 / 3.0 * div) * nz)
        s = face_area[f]
        flux[f, 1] -= tn0 * s
        flux[f, 2] -= tn1 * s
        flux[f, 3] -= tn2 * s
        flux[f, 4] -= (
            uf0 * tn0 + uf1 * tn1 + uf2 * tn2 + kc * (gt0 * nx + gt1 * ny + gt2 * nz)
        ) * s


@njit(cache=True, error_model="numpy", parallel=True)
def viscous_wall(
    start,
    stop,
    n_interior,
    face_left,
    face_normal,
    face_area,
    face_centre,
    cell_centroid,
    w,
    grad,
    vwall,
    vp,
    flux,
    shear,
):
    """No-slip adiabatic wall: subtract ``(0, tau.n, u_w.tau.n) S`` (no heat flux).

    The wall gradient uses the same correction along ``d = x_f - x_i`` with the
    wall velocity as the face value; ``shear[b] = tau.n`` is kept for loads.
    """
    law = int(vp[0])
    mu0, t_ref, s_su, r_gas = vp[1], vp[2], vp[3], vp[4]
    for f in prange(start, stop):
        a = face_left[f]
        b = f - n_interior
        d0 = face_centre[f, 0] - cell_centroid[a, 0]
        d1 = face_centre[f, 1] - cell_centroid[a, 1]
        d2 = face_centre[f, 2] - cell_centroid[a, 2]
        dl = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        t0, t1, t2 = d0 / dl, d1 / dl, d2 / dl
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
        for m in range(3):
            ga0 = grad[a, m + 1, 0]
            ga1 = grad[a, m + 1, 1]
            ga2 = grad[a, m + 1, 2]
            corr = (vwall[b, m] - w[a, m + 1]) / dl - (ga0 * t0 + ga1 * t1 + ga2 * t2)
            ga0 += corr * t0
            ga1 += corr * t1
            ga2 += corr * t2
            if m == 0:
                g00, g01, g02 = ga0, ga1, ga2
            elif m == 1:
                g10, g11, g12 = ga0, ga1, ga2
            else:
                g20, g21, g22 = ga0, ga1, ga2
        tw = w[a, 4] / (w[a, 0] * r_gas)
        mu = viscosity(tw, law, mu0, t_ref, s_su)
        div = g00 + g11 + g22
        tn0 = mu * ((g00 + g00 - 2.0 / 3.0 * div) * nx + (g01 + g10) * ny + (g02 + g20) * nz)
        tn1 = mu * ((g10 + g01) * nx + (g11 + g11 - 2.0 / 3.0 * div) * ny + (g12 + g21) * nz)
        tn2 = mu * ((g20 + g02) * nx + (g21 + g12) * ny + (g22 + g22 - 2.0 / 3.0 * div) * nz)
        shear[b, 0] = tn0
        shear[b, 1] = tn1
        shear[b, 2] = tn2
        s = face_area[f]
        flux[f, 1] -= tn0 * s
        flux[f, 2] -= tn1 * s
        flux[f, 3] -= tn2 * s
        flux[f, 4] -= (vwall[b, 0] * tn0 + vwall[b, 1] * tn1 + vwall[b, 2] * tn2) * s


# ---------------------------------------------------------------------------
# spectral radii, time steps, dual-time source
# ---------------------------------------------------------------------------


@njit(cache=True, inline="always", error_model="numpy")
def _precond_radius(q, c, ur):
    """Spectral radius of the Weiss-Smith preconditioned system,
    ``|q|(1-a) + sqrt(a^2 q^2 + Ur^2)``.

    ``a = (1 - Ur^2/c^2)/2`` (Weiss & Smith 1995, eq. 16 for an ideal gas); equals
    ``|q| + c`` for ``Ur = c``.
    """
    a = 0.5 * (1.0 - ur * ur / (c * c))
    aq = abs(q)
    return aq * (1.0 - a) + math.sqrt(a * a * aq * aq + ur * ur)


@njit(cache=True, error_model="numpy", parallel=True)
def face_spectral_radius(
    n_interior,
    face_left,
    face_right,
    face_normal,
    face_area,
    cell_centroid,
    face_centre,
    face_use,
    vgn,
    w,
    ur,
    gamma,
    nu_fac,
    vp,
    lam_split,
    lam_dt,
):
    """Per face: ``lam_split = (|q| + c + 2 nu*/|d.n|) S`` (LU-SGS splitting) and the
    pseudo-time radius ``lam_dt`` (preconditioned when ``ur`` < c).

    ``nu* = nu_fac mu / rho`` with ``nu_fac = max(4/3, gamma/Pr)`` (0 when inviscid).
    """
    nf = face_left.shape[0]
    law = int(vp[0])
    mu0, t_ref, s_su, r_gas = vp[1], vp[2], vp[3], vp[4]
    for f in prange(nf):
        if face_use[f] == 0:
            lam_split[f] = 0.0
            lam_dt[f] = 0.0
            continue
        a = face_left[f]
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        if f < n_interior:
            b = face_right[f]
            rho = 0.5 * (w[a, 0] + w[b, 0])
            un = 0.5 * (
                (w[a, 1] + w[b, 1]) * nx + (w[a, 2] + w[b, 2]) * ny + (w[a, 3] + w[b, 3]) * nz
            )
            p = 0.5 * (w[a, 4] + w[b, 4])
            u_r = 0.5 * (ur[a] + ur[b])
            dn = abs(
                (cell_centroid[b, 0] - cell_centroid[a, 0]) * nx
                + (cell_centroid[b, 1] - cell_centroid[a, 1]) * ny
                + (cell_centroid[b, 2] - cell_centroid[a, 2]) * nz
            )
        else:
            rho = w[a, 0]
            un = w[a, 1] * nx + w[a, 2] * ny + w[a, 3] * nz
            p = w[a, 4]
            u_r = ur[a]
            dn = 2.0 * abs(
                (face_centre[f, 0] - cell_centroid[a, 0]) * nx
                + (face_centre[f, 1] - cell_centroid[a, 1]) * ny
                + (face_centre[f, 2] - cell_centroid[a, 2]) * nz
            )
        c = math.sqrt(gamma * p / rho)
        q = un - vgn[f]
        lv = 0.0
        if nu_fac > 0.0:
            t = p / (rho * r_gas)
            lv = 2.0 * nu_fac * viscosity(t, law, mu0, t_ref, s_su) / (rho * dn)
        s = face_area[f]
        lam_split[f] = (abs(q) + c + lv) * s
        lam_dt[f] = (_precond_radius(q, c, min(u_r, c)) + lv) * s


@njit(cache=True, error_model="numpy", parallel=True)
def cell_sum(cell_face_ptr, cell_face_idx, face_value, out):
    """``out[i] = sum over the cell's faces of face_value[f]`` (no sign)."""
    n_cells = cell_face_ptr.shape[0] - 1
    for i in prange(n_cells):
        s = 0.0
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            s += face_value[cell_face_idx[k]]
        out[i] = s


@njit(cache=True, error_model="numpy", parallel=True)
def reference_velocity(w, h, gamma, vp, nu_fac, u_min, u_unsteady, ur):
    """Weiss-Smith reference velocity per cell (Weiss & Smith 1995; Venkateswaran & Merkle 1999):

    ``Ur = min(c, max(|u|, u_min, nu*/h, u_unsteady))``; pass ``u_min >= c`` to disable.
    """
    law = int(vp[0])
    mu0, t_ref, s_su, r_gas = vp[1], vp[2], vp[3], vp[4]
    for i in prange(w.shape[0]):
        rho = w[i, 0]
        c = math.sqrt(gamma * w[i, 4] / rho)
        v = math.sqrt(w[i, 1] * w[i, 1] + w[i, 2] * w[i, 2] + w[i, 3] * w[i, 3])
        u = max(v, u_min, u_unsteady)
        if nu_fac > 0.0:
            t = w[i, 4] / (rho * r_gas)
            u = max(u, nu_fac * viscosity(t, law, mu0, t_ref, s_su) / (rho * h[i]))
        ur[i] = min(u, c)


@njit(cache=True, error_model="numpy", parallel=True)
def dual_time_residual(res, u, un, unm1, vol, vol_n, vol_nm1, a0, a1, a2, dt, out):
    """BDF residual ``R* = R + (a0 V^{n+1} U + a1 V^n U^n + a2 V^{n-1} U^{n-1}) / dt``.

    BDF2 with constant step: ``a = (3/2, -2, 1/2)``; first step (BDF1): ``(1, -1, 0)``;
    variable step ratio ``w = dt_n/dt_{n-1}``: ``((1+2w)/(1+w), -(1+w), w^2/(1+w))``.
    """
    for i in prange(u.shape[0]):
        va = a0 * vol[i] / dt
        vb = a1 * vol_n[i] / dt
        vc = a2 * vol_nm1[i] / dt
        for v in range(5):
            out[i, v] = res[i, v] + va * u[i, v] + vb * un[i, v] + vc * unm1[i, v]


@njit(cache=True, error_model="numpy")
def scaled_rms(res, vol, scale):
    """``sqrt(mean_i sum_v (res_iv / (V_i scale_v))^2)``; serial, so the value (which
    steers the inner iterations) does not depend on the thread count."""
    acc = 0.0
    inv = 1.0 / scale
    for i in range(res.shape[0]):
        iv = 1.0 / vol[i]
        for v in range(5):
            z = res[i, v] * iv * inv[v]
            acc += z * z
    return math.sqrt(acc / res.shape[0])
