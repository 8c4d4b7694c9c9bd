"""Matrix-free implicit inner solver: (block-)LU-SGS / symmetric Gauss-Seidel sweeps.

The pseudo-time step of ``Gamma V dQ/dtau + R*(U) = 0`` linearised with the
Jameson-Yoon / Luo-Baum-Loehner matrix-free splitting (Yoon & Jameson 1988;
Luo, Baum & Loehner 1998) of the face flux Jacobians::

    dR_i/dU_j dU_j  ~  0.5 (S dF_j . n_ij - lambda_ij dU_j)      (j != i)
    D_i = (V_i / dtau_i) Gamma P^-1 + a0 V_i / dt + 0.5 sum_f lambda_f

with ``dF_j = F(U_j + dU_j) - F(U_j)`` (exact flux difference, ALE form) and
``lambda = (|q| + c + 2 nu*/|d.n|) S`` >= the spectral radius of the
convective plus viscous Jacobian (so the split is diagonally dominant).

Low-Mach preconditioning (Weiss & Smith 1995): ``Gamma P^-1 = I + (theta -
rho_p)(gamma - 1) h g^T`` with ``P = dU/dQ``, ``Q = (p, u, v, w, T)``,
``h = (1, u, v, w, H)``, ``g = (|u|^2/2, -u, -v, -w, 1)``,
``theta = 1/Ur^2 + 1/(c_p T)`` and ``rho_p = 1/(R T)``; so ``D_i = alpha I +
beta h g^T`` is inverted in closed form by Sherman-Morrison with
``g . h = c^2 / (gamma - 1)``::

    D^-1 r = (r - beta h (g . r) / (alpha + beta c^2/(gamma-1))) / alpha

Threads: the cells are split into contiguous blocks, each swept by one thread
(Gauss-Seidel inside a block, Jacobi with the previous sweep's values between
blocks), so the result is deterministic for a fixed number of blocks.

Kernels use ``error_model="numpy"``: a division by zero gives inf/NaN (caught by the
solver's divergence check) instead of a Python exception, which removes a branch
from every division and makes the face loops about twice as fast.
"""

from __future__ import annotations

from numba import njit, prange


@njit(cache=True, inline="always", error_model="numpy")
def _ale_flux_cons(u0, u1, u2, u3, u4, nx, ny, nz, vg, gamma, out):
    """ALE flux ``F(U).n - vg U`` of a conservative state."""
    inv = 1.0 / u0
    a = u1 * inv
    b = u2 * inv
    c = u3 * inv
    p = (gamma - 1.0) * (u4 - 0.5 * u0 * (a * a + b * b + c * c))
    un = a * nx + b * ny + c * nz
    q = un - vg
    out[0] = u0 * q
    out[1] = u1 * q + p * nx
    out[2] = u2 * q + p * ny
    out[3] = u3 * q + p * nz
    out[4] = u4 * q + p * un


@njit(cache=True, inline="always", error_model="numpy")
def _apply_dinv(u, i, alpha, beta, gamma, r):
    """In place ``r <- D_i^-1 r`` (Sherman-Morrison, module docstring)."""
    a = alpha[i]
    b = beta[i]
    if b == 0.0:
        inv = 1.0 / a
        for v in range(5):
            r[v] *= inv
        return
    rho = u[i, 0]
    ux = u[i, 1] / rho
    uy = u[i, 2] / rho
    uz = u[i, 3] / rho
    k = 0.5 * (ux * ux + uy * uy + uz * uz)
    p = (gamma - 1.0) * (u[i, 4] - rho * k)
    c2 = gamma * p / rho
    hh = (u[i, 4] + p) / rho
    gr = k * r[0] - ux * r[1] - uy * r[2] - uz * r[3] + r[4]
    fac = b * gr / (a + b * c2 / (gamma - 1.0))
    inv = 1.0 / a
    r[0] = (r[0] - fac) * inv
    r[1] = (r[1] - fac * ux) * inv
    r[2] = (r[2] - fac * uy) * inv
    r[3] = (r[3] - fac * uz) * inv
    r[4] = (r[4] - fac * hh) * inv


@njit(cache=True, inline="always", error_model="numpy")
def _offdiag(j, f, sgn, u, du, fc, face_normal, face_area, vgn, lam, gamma, fa, r):
    """``r -= 0.5 (S dF_j . n_ij - lambda dU_j)`` for neighbour ``j`` across face ``f``.

    ``F(U_j) . n`` comes from the precomputed cell flux tensor ``fc`` (one flux
    evaluation per cell instead of one per visit of a face).
    """
    nx = sgn * face_normal[f, 0]
    ny = sgn * face_normal[f, 1]
    nz = sgn * face_normal[f, 2]
    vg = sgn * vgn[f]
    _ale_flux_cons(
        u[j, 0] + du[j, 0],
        u[j, 1] + du[j, 1],
        u[j, 2] + du[j, 2],
        u[j, 3] + du[j, 3],
        u[j, 4] + du[j, 4],
        nx,
        ny,
        nz,
        vg,
        gamma,
        fa,
    )
    s = face_area[f]
    lf = lam[f]
    for v in range(5):
        fb = fc[j, 0, v] * nx + fc[j, 1, v] * ny + fc[j, 2, v] * nz - vg * u[j, v]
        r[v] -= 0.5 * (s * (fa[v] - fb) - lf * du[j, v])


@njit(cache=True, error_model="numpy", parallel=True)
def cell_flux_tensor(u, gamma, fc):
    """Physical (static-grid) Euler flux tensor per cell: ``fc[i, k, :] = F_k(U_i)``."""
    for i in prange(u.shape[0]):
        rho = u[i, 0]
        a = u[i, 1] / rho
        b = u[i, 2] / rho
        c = u[i, 3] / rho
        p = (gamma - 1.0) * (u[i, 4] - 0.5 * rho * (a * a + b * b + c * c))
        vel = (a, b, c)
        for k in range(3):
            q = vel[k]
            fc[i, k, 0] = u[i, 0] * q
            fc[i, k, 1] = u[i, 1] * q
            fc[i, k, 2] = u[i, 2] * q
            fc[i, k, 3] = u[i, 3] * q
            fc[i, k, 4] = (u[i, 4] + p) * q
            fc[i, k, 1 + k] += p


@njit(cache=True, error_model="numpy")
def _sgs_block(lo, hi, sweep, cell_face_ptr, cell_face_idx, cell_face_sign, face_left, face_right,
               n_interior, face_normal, face_area, vgn, lam, u, fc, rstar, alpha, beta, gamma, du,
               du_prev):
    """One sweep over the cells ``lo <= i < hi`` of one block of :func:`sgs_sweeps` (serial).

    A function of its own so that the parallel loop over blocks holds a call, not five
    inlined copies of the off-diagonal product: numba's parallel passes on the inlined
    body made this one of the slowest kernels to compile on a cold cache.
    """
    r = u[0].copy()  # per-block scratch
    fa = u[0].copy()
    # forward sweep
    for i in range(lo, hi):
        for v in range(5):
            r[v] = -rstar[i, v]
        for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
            f = cell_face_idx[k]
            if f >= n_interior:
                continue
            sgn = cell_face_sign[k]
            j = face_right[f] if sgn > 0.0 else face_left[f]
            if lo <= j < hi:
                if sweep == 0 and j > i:
                    continue  # still zero in the first sweep
                _offdiag(
                    j, f, sgn, u, du, fc, face_normal, face_area, vgn, lam, gamma, fa, r
                )
            elif sweep > 0:
                _offdiag(
                    j,
                    f,
                    sgn,
                    u,
                    du_prev,
                    fc,
                    face_normal,
                    face_area,
                    vgn,
                    lam,
                    gamma,
                    fa,
                    r,
                )
        _apply_dinv(u, i, alpha, beta, gamma, r)
        for v in range(5):
            du[i, v] = r[v]
    # backward sweep
    for i in range(hi - 1, lo - 1, -1):
        if sweep == 0:
            # LU-SGS: dU_i = dU*_i - D^-1 sum_{j > i} 0.5 (S dF_j - lambda dU_j)
            for v in range(5):
                r[v] = 0.0
            for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
                f = cell_face_idx[k]
                if f >= n_interior:
                    continue
                sgn = cell_face_sign[k]
                j = face_right[f] if sgn > 0.0 else face_left[f]
                if i < j < hi:
                    _offdiag(
                        j, f, sgn, u, du, fc, face_normal, face_area, vgn, lam, gamma, fa, r
                    )
            _apply_dinv(u, i, alpha, beta, gamma, r)
            for v in range(5):
                du[i, v] += r[v]
        else:
            # symmetric Gauss-Seidel: all neighbours at their newest values
            for v in range(5):
                r[v] = -rstar[i, v]
            for k in range(cell_face_ptr[i], cell_face_ptr[i + 1]):
                f = cell_face_idx[k]
                if f >= n_interior:
                    continue
                sgn = cell_face_sign[k]
                j = face_right[f] if sgn > 0.0 else face_left[f]
                if lo <= j < hi:
                    _offdiag(
                        j, f, sgn, u, du, fc, face_normal, face_area, vgn, lam, gamma, fa, r
                    )
                else:
                    _offdiag(
                        j,
                        f,
                        sgn,
                        u,
                        du_prev,
                        fc,
                        face_normal,
                        face_area,
                        vgn,
                        lam,
                        gamma,
                        fa,
                        r,
                    )
            _apply_dinv(u, i, alpha, beta, gamma, r)
            for v in range(5):
                du[i, v] = r[v]


@njit(cache=True, error_model="numpy", parallel=True)
def sgs_sweeps(
    n_sweeps,
    block_ptr,
    cell_face_ptr,
    cell_face_idx,
    cell_face_sign,
    face_left,
    face_right,
    n_interior,
    face_normal,
    face_area,
    vgn,
    lam,
    u,
    fc,
    rstar,
    alpha,
    beta,
    gamma,
    du,
    du_prev,
):
    """Solve ``(D + L + U) dU = -R*`` approximately; sweep 1 is exactly LU-SGS.

    ``du`` is overwritten with the update; ``du_prev`` is workspace (n_cells, 5).
    """
    n_blocks = block_ptr.shape[0] - 1
    n_cells = u.shape[0]
    for i in prange(n_cells):
        for v in range(5):
            du[i, v] = 0.0
            du_prev[i, v] = 0.0
    for sweep in range(n_sweeps):
        if sweep > 0:
            for i in prange(n_cells):
                for v in range(5):
                    du_prev[i, v] = du[i, v]
        for bk in prange(n_blocks):
            _sgs_block(block_ptr[bk], block_ptr[bk + 1], sweep, cell_face_ptr, cell_face_idx,
                       cell_face_sign, face_left, face_right, n_interior, face_normal, face_area,
                       vgn, lam, u, fc, rstar, alpha, beta, gamma, du, du_prev)


@njit(cache=True, error_model="numpy", parallel=True)
def diagonal(vol, dtau, lam_sum, a0_over_dt, u, ur, gamma, r_gas, precond, alpha, beta):
    """``alpha = V/dtau + a0 V/dt + 0.5 sum lambda`` and the rank-one preconditioner weight
    ``beta = (V/dtau)(theta - rho_p)(gamma - 1)`` (0 without preconditioning)."""
    cp = gamma * r_gas / (gamma - 1.0)
    for i in prange(vol.shape[0]):
        vt = vol[i] / dtau[i]
        alpha[i] = vt + a0_over_dt * vol[i] + 0.5 * lam_sum[i]
        if precond:
            rho = u[i, 0]
            k = 0.5 * (u[i, 1] ** 2 + u[i, 2] ** 2 + u[i, 3] ** 2) / (rho * rho)
            p = (gamma - 1.0) * (u[i, 4] - rho * k)
            t = p / (rho * r_gas)
            urr = ur[i]
            theta = 1.0 / (urr * urr) + 1.0 / (cp * t)
            rho_p = 1.0 / (r_gas * t)
            beta[i] = vt * max(theta - rho_p, 0.0) * (gamma - 1.0)
        else:
            beta[i] = 0.0


@njit(cache=True, error_model="numpy", parallel=True)
def apply_update(u, du, gamma, min_fraction, relax):
    """``U += omega_i dU_i`` with ``omega_i = relax * 2^-k`` halved until density and pressure
    stay above ``min_fraction`` of their old values (positivity safeguard)."""
    n_limited = 0
    for i in prange(u.shape[0]):
        rho = u[i, 0]
        p = (gamma - 1.0) * (u[i, 4] - 0.5 * (u[i, 1] ** 2 + u[i, 2] ** 2 + u[i, 3] ** 2) / rho)
        om = relax
        limited = 0
        for _ in range(12):
            r1 = rho + om * du[i, 0]
            m1 = u[i, 1] + om * du[i, 1]
            m2 = u[i, 2] + om * du[i, 2]
            m3 = u[i, 3] + om * du[i, 3]
            e1 = u[i, 4] + om * du[i, 4]
            if r1 > min_fraction * rho:
                p1 = (gamma - 1.0) * (e1 - 0.5 * (m1 * m1 + m2 * m2 + m3 * m3) / r1)
                if p1 > min_fraction * p:
                    break
            om *= 0.5
            limited = 1
        n_limited += limited
        for v in range(5):
            u[i, v] += om * du[i, v]
    return n_limited
