"""Kernels of the assembled first-order Jacobian (block CSR).

The operator is the Jacobian of the *first-order* residual ``R1(U)``: the
residual of :class:`fsi_core.cfd.residual.Discretization` with ``order = 1``
(cell states on both sides of every face) and, for the viscous terms, the
compact two-point face gradient (the cell gradients set to zero, so that
``grad phi_f = (phi_R - phi_L) / |d| t``, the thin-layer part of the face
gradient of ``K.viscous_interior``). Every interior face ``f`` with left cell
``L`` and right cell ``R`` then contributes, with ``F_f = F(U_L, U_R) S_f``::

    dR_L/dU_R =  dF_f/dU_R      (block at row L, column R)
    dR_R/dU_L = -dF_f/dU_L      (block at row R, column L)
    dR_L/dU_L += dF_f/dU_L,     dR_R/dU_R -= dF_f/dU_R

so the diagonal block of a cell is minus the sum of the off-diagonal blocks of
its *column* plus its boundary faces' ``dF_b/dU_i``: each off-diagonal block is
owned by one face (parallel over faces, no race) and each diagonal block is
gathered by its cell (parallel over cells), the two-pass scheme of the residual.

The face derivatives are one-sided finite differences of the registered
pointwise Riemann solver (the same ``riemann_flux`` dispatch as the residual):
``dF/dU_v ~ (F(U + h_v e_v) - F(U)) / h_v`` with ``h_v = FD_STEP * s_v`` and
``s_v`` the free-stream scale of conservative variable ``v`` -- so every
registered flux (Roe, HLLC, AUSM+-up, ...) has its exact first-order Jacobian
to ``O(h)`` (relative error ~1e-7 to 1e-8), with no hand-derived Jacobian to
keep in step with the flux. (Complex-step differentiation would be exact but
the kernels use ``abs``/``max``, which are not complex-analytic.)

Blocks are ``nb x nb`` with ``nb = 5`` in 3-D and ``nb = 4`` in 2-D, where the
z-momentum ``rho w`` (identically zero; its equation decouples) is left out:
``vmap`` lists the state variables of a block row/column.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..flux.kernels import riemann_flux
from ..kernels import viscosity

#: relative finite-difference step of the face Jacobians (times the variable scale):
#: ~sqrt(machine epsilon) balances truncation (O(h)) and round-off (O(eps/h)) errors
FD_STEP = 1e-7


@njit(cache=True, inline="always", error_model="numpy")
def _prim(u0, u1, u2, u3, u4, gamma, w):
    """Conservative -> primitive ``(rho, u, v, w, p)`` of one state."""
    inv = 1.0 / u0
    a = u1 * inv
    b = u2 * inv
    c = u3 * inv
    w[0] = u0
    w[1] = a
    w[2] = b
    w[3] = c
    w[4] = (gamma - 1.0) * (u4 - 0.5 * u0 * (a * a + b * b + c * c))


@njit(cache=True, inline="always", error_model="numpy")
def compact_viscous_flux(wl, wr, n, d, vp, out):
    """Viscous face flux with the two-point face gradient only (subtracted by the caller).

    ``grad phi_f = (phi_R - phi_L)/|d| t`` (``t = d/|d|``), i.e. ``K.viscous_interior``
    with zero cell gradients. ``out = (0, tau.n, u_f.tau.n + k dT/dn)`` per unit area,
    with ``tau = mu (g + g^T) - 2/3 mu div(u) I``, ``g = du t^T / |d|``.
    """
    law = int(vp[0])
    mu0, t_ref, s_su, r_gas, cp_pr = vp[1], vp[2], vp[3], vp[4], vp[5]
    dl = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    t0, t1, t2 = d[0] / dl, d[1] / dl, d[2] / dl
    nx, ny, nz = n[0], n[1], n[2]
    du0 = (wr[1] - wl[1]) / dl
    du1 = (wr[2] - wl[2]) / dl
    du2 = (wr[3] - wl[3]) / dl
    ta = wl[4] / (wl[0] * r_gas)
    tb = wr[4] / (wr[0] * r_gas)
    dt_ = (tb - ta) / dl
    tf = 0.5 * (ta + tb)
    mu = viscosity(tf, law, mu0, t_ref, s_su)
    kc = mu * cp_pr
    tn_ = t0 * nx + t1 * ny + t2 * nz
    dun = du0 * nx + du1 * ny + du2 * nz
    div = du0 * t0 + du1 * t1 + du2 * t2
    # tau.n = mu (du (t.n) + t (du.n) - 2/3 (du.t) n)
    tn0 = mu * (du0 * tn_ + t0 * dun - 2.0 / 3.0 * div * nx)
    tn1 = mu * (du1 * tn_ + t1 * dun - 2.0 / 3.0 * div * ny)
    tn2 = mu * (du2 * tn_ + t2 * dun - 2.0 / 3.0 * div * nz)
    uf0 = 0.5 * (wl[1] + wr[1])
    uf1 = 0.5 * (wl[2] + wr[2])
    uf2 = 0.5 * (wl[3] + wr[3])
    out[0] = 0.0
    out[1] = tn0
    out[2] = tn1
    out[3] = tn2
    out[4] = uf0 * tn0 + uf1 * tn1 + uf2 * tn2 + kc * dt_ * tn_


# Not inlined at the numba IR level (LLVM still may): inlined, the three calls per face put
# three copies of every Riemann solver into the parallel loop below, whose compilation
# then took ~10 minutes per signature (measured: 668 s for two signatures, cold cache).
@njit(cache=True, error_model="numpy")
def _face_flux(riemann, ul, ur, nn, vg, rp, viscous, dd, vp, wl, wr, fv, out):
    """First-order face flux per unit area (convective minus compact viscous)."""
    g = rp[0]
    _prim(ul[0], ul[1], ul[2], ul[3], ul[4], g, wl)
    _prim(ur[0], ur[1], ur[2], ur[3], ur[4], g, wr)
    riemann_flux(riemann, wl, wr, nn, vg, rp, out)
    if viscous:
        compact_viscous_flux(wl, wr, nn, dd, vp, fv)
        for v in range(5):
            out[v] -= fv[v]


@njit(cache=True, error_model="numpy", parallel=True)
def interior_face_blocks(
    riemann,
    n_interior,
    face_left,
    face_right,
    face_normal,
    face_area,
    cell_centroid,
    vgn,
    u,
    rp,
    viscous,
    vp,
    vmap,
    uscale,
    pos_lr,
    pos_rl,
    blocks,
):
    """Pass 1: the two off-diagonal blocks of every interior face (module docstring).

    ``blocks[pos_lr[f]] = dF_f/dU_R``, ``blocks[pos_rl[f]] = -dF_f/dU_L`` (times area).
    """
    nb = vmap.shape[0]
    n_chunks = min(n_interior, 256)
    if n_chunks == 0:
        return
    size = (n_interior + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        ul = np.empty(5)
        ur = np.empty(5)
        wl = np.empty(5)
        wr = np.empty(5)
        nn = np.empty(3)
        dd = np.empty(3)
        fv = np.empty(5)
        f0 = np.empty(5)
        f1 = np.empty(5)
        lo = c * size
        hi = min(n_interior, lo + size)
        for f in range(lo, hi):
            a = face_left[f]
            b = face_right[f]
            for v in range(5):
                ul[v] = u[a, v]
                ur[v] = u[b, v]
            for k in range(3):
                nn[k] = face_normal[f, k]
                dd[k] = cell_centroid[b, k] - cell_centroid[a, k]
            vg = vgn[f]
            s = face_area[f]
            _face_flux(riemann, ul, ur, nn, vg, rp, viscous, dd, vp, wl, wr, fv, f0)
            plr = pos_lr[f]
            prl = pos_rl[f]
            for jc in range(nb):
                v = vmap[jc]
                h = FD_STEP * uscale[v]
                # derivative with respect to U_R[v]: column jc of block (L, R)
                ur[v] += h
                _face_flux(riemann, ul, ur, nn, vg, rp, viscous, dd, vp, wl, wr, fv, f1)
                ur[v] = u[b, v]
                for ir in range(nb):
                    blocks[plr, ir, jc] = (f1[vmap[ir]] - f0[vmap[ir]]) * (s / h)
                # derivative with respect to U_L[v]: column jc of block (R, L), negated
                ul[v] += h
                _face_flux(riemann, ul, ur, nn, vg, rp, viscous, dd, vp, wl, wr, fv, f1)
                ul[v] = u[a, v]
                for ir in range(nb):
                    blocks[prl, ir, jc] = -(f1[vmap[ir]] - f0[vmap[ir]]) * (s / h)


@njit(cache=True, error_model="numpy", parallel=True)
def gather_diagonal(
    cell_face_ptr,
    cell_face_idx,
    cell_face_sign,
    n_interior,
    pos_lr,
    pos_rl,
    diag_pos,
    bnd_blocks,
    blocks,
):
    """Pass 2: ``D_i = -sum_j J_ji + sum_b dF_b/dU_i`` (module docstring), per cell.

    ``bnd_blocks[f - n_interior]`` holds ``dF_b/dU_i`` of boundary face ``f`` (zero on
    faces without flux); the cell->face table lists the faces that carry flux.
    """
    nb = blocks.shape[1]
    n_cells = cell_face_ptr.shape[0] - 1
    for i in prange(n_cells):
        acc = np.zeros((nb, nb))
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            if f >= n_interior:
                b = f - n_interior
                for r in range(nb):
                    for c in range(nb):
                        acc[r, c] += bnd_blocks[b, r, c]
                continue
            # i is left: the face's block in column i is (R, L) at pos_rl; else (L, R)
            p = pos_rl[f] if cell_face_sign[k] > 0.0 else pos_lr[f]
            for r in range(nb):
                for c in range(nb):
                    acc[r, c] -= blocks[p, r, c]
        d = diag_pos[i]
        for r in range(nb):
            for c in range(nb):
                blocks[d, r, c] = acc[r, c]


@njit(cache=True, error_model="numpy", parallel=True)
def add_time_terms(vol, a0_over_dt, dtau, u, ur, gamma, r_gas, precond, vmap, diag_pos, blocks):
    """Diagonal time terms: ``D_i += a0 V_i/dt I + (V_i/dtau_i) Gamma_i P_i^-1``.

    ``Gamma P^-1 = I + (theta - rho_p)(gamma - 1) h g^T`` in conservative variables
    (Weiss & Smith 1995; see :mod:`fsi_core.cfd.implicit.kernels`), ``I`` without
    low-Mach preconditioning; ``dtau_i = inf`` drops the pseudo-time term.
    """
    nb = vmap.shape[0]
    cp = gamma * r_gas / (gamma - 1.0)
    for i in prange(vol.shape[0]):
        d = diag_pos[i]
        vt = vol[i] / dtau[i]
        diag = a0_over_dt * vol[i] + vt
        for r in range(nb):
            blocks[d, r, r] += diag
        if precond and vt > 0.0:
            rho = u[i, 0]
            ux = u[i, 1] / rho
            uy = u[i, 2] / rho
            uz = u[i, 3] / rho
            k = 0.5 * (ux * ux + uy * uy + uz * uz)
            p = (gamma - 1.0) * (u[i, 4] - rho * k)
            t = p / (rho * r_gas)
            urr = ur[i]
            theta = 1.0 / (urr * urr) + 1.0 / (cp * t)
            rho_p = 1.0 / (r_gas * t)
            beta = vt * max(theta - rho_p, 0.0) * (gamma - 1.0)
            hh = (u[i, 4] + p) / rho
            hv = (1.0, ux, uy, uz, hh)
            gv = (k, -ux, -uy, -uz, 1.0)
            for r in range(nb):
                for c in range(nb):
                    blocks[d, r, c] += beta * hv[vmap[r]] * gv[vmap[c]]


@njit(cache=True, error_model="numpy", parallel=True)
def apply_time_terms(vol, a0_over_dt, dtau, u, ur, gamma, r_gas, precond, vmap, x, y):
    """``y_i += (a0 V_i/dt I + (V_i/dtau_i) Gamma_i P_i^-1) x_i`` (as :func:`add_time_terms`)."""
    nb = vmap.shape[0]
    cp = gamma * r_gas / (gamma - 1.0)
    for i in prange(vol.shape[0]):
        vt = vol[i] / dtau[i]
        diag = a0_over_dt * vol[i] + vt
        for r in range(nb):
            y[i, r] += diag * x[i, r]
        if precond and vt > 0.0:
            rho = u[i, 0]
            ux = u[i, 1] / rho
            uy = u[i, 2] / rho
            uz = u[i, 3] / rho
            k = 0.5 * (ux * ux + uy * uy + uz * uz)
            p = (gamma - 1.0) * (u[i, 4] - rho * k)
            t = p / (rho * r_gas)
            urr = ur[i]
            theta = 1.0 / (urr * urr) + 1.0 / (cp * t)
            rho_p = 1.0 / (r_gas * t)
            beta = vt * max(theta - rho_p, 0.0) * (gamma - 1.0)
            hh = (u[i, 4] + p) / rho
            hv = (1.0, ux, uy, uz, hh)
            gv = (k, -ux, -uy, -uz, 1.0)
            gx = 0.0
            for c in range(nb):
                gx += gv[vmap[c]] * x[i, c]
            for r in range(nb):
                y[i, r] += beta * hv[vmap[r]] * gx


@njit(cache=True, error_model="numpy", parallel=True)
def block_matvec(row_ptr, col, blocks, x, y):
    """``y = A x`` for block CSR ``A`` (rows parallel; float32 or float64 blocks)."""
    nb = blocks.shape[1]
    n = row_ptr.shape[0] - 1
    for i in prange(n):
        acc = np.zeros(nb)
        for k in range(row_ptr[i], row_ptr[i + 1]):
            j = col[k]
            for r in range(nb):
                s = 0.0
                for c in range(nb):
                    s += blocks[k, r, c] * x[j, c]
                acc[r] += s
        for r in range(nb):
            y[i, r] = acc[r]


@njit(cache=True, error_model="numpy", parallel=True)
def pseudo_time_step(vol, cfl, lam_cell, dtau):
    """Local pseudo time step ``dtau_i = CFL V_i / sum_f lambda_f S_f`` (inf for CFL = inf)."""
    for i in prange(vol.shape[0]):
        dtau[i] = cfl * vol[i] / lam_cell[i]


@njit(cache=True, error_model="numpy", parallel=True)
def gather_state(u, vmap, out):
    """``out[i, a] = u[i, vmap[a]]`` (the block variables of a state-shaped array)."""
    nb = vmap.shape[0]
    for i in prange(u.shape[0]):
        for a in range(nb):
            out[i, a] = u[i, vmap[a]]


@njit(cache=True, error_model="numpy", parallel=True)
def perturbed_state(u, vmap, eps, x, out):
    """``out = u + eps x`` with ``x`` in block variables (the others copied)."""
    nb = vmap.shape[0]
    for i in prange(u.shape[0]):
        for v in range(5):
            out[i, v] = u[i, v]
        for a in range(nb):
            out[i, vmap[a]] += eps * x[i, a]


@njit(cache=True, error_model="numpy", parallel=True)
def fd_jvp(r_pert, r_base, vmap, inv_eps, y):
    """``y[i, a] = (r_pert - r_base)[i, vmap[a]] / eps`` (finite-difference J v)."""
    nb = vmap.shape[0]
    for i in prange(y.shape[0]):
        for a in range(nb):
            v = vmap[a]
            y[i, a] = (r_pert[i, v] - r_base[i, v]) * inv_eps


@njit(cache=True, error_model="numpy", parallel=True)
def scatter_update(x, vmap, du):
    """``du[i, vmap[a]] = x[i, a]``, the other variables zero."""
    nb = vmap.shape[0]
    for i in prange(x.shape[0]):
        for v in range(5):
            du[i, v] = 0.0
        for a in range(nb):
            du[i, vmap[a]] = x[i, a]


#: partial sums of the reductions below (fixed, so the sums do not depend on the threads)
N_CHUNKS = 64


@njit(cache=True, error_model="numpy", parallel=True)
def scaled_square_sum(x, colscale):
    """``sum_ia (x_ia colscale_a)^2`` over fixed chunks (thread-count independent)."""
    n = x.shape[0]
    nb = x.shape[1]
    size = (n + N_CHUNKS - 1) // N_CHUNKS
    part = np.zeros(N_CHUNKS)
    for c in prange(N_CHUNKS):
        s = 0.0
        for i in range(c * size, min(n, (c + 1) * size)):
            for a in range(nb):
                z = x[i, a] * colscale[a]
                s += z * z
        part[c] = s
    s = 0.0
    for c in range(N_CHUNKS):
        s += part[c]
    return s


@njit(cache=True, error_model="numpy", parallel=True)
def scaled_state_square_sum(u, vmap, colscale):
    """``sum_ia (u_{i, vmap[a]} colscale_a)^2`` over fixed chunks."""
    n = u.shape[0]
    nb = vmap.shape[0]
    size = (n + N_CHUNKS - 1) // N_CHUNKS
    part = np.zeros(N_CHUNKS)
    for c in prange(N_CHUNKS):
        s = 0.0
        for i in range(c * size, min(n, (c + 1) * size)):
            for a in range(nb):
                z = u[i, vmap[a]] * colscale[a]
                s += z * z
        part[c] = s
    s = 0.0
    for c in range(N_CHUNKS):
        s += part[c]
    return s
