"""Pointwise convective-flux kernels (approximate Riemann solvers) with grid velocity.

Every solver has the form ``solver(wl, wr, n, vg, rp, out)``:

* ``wl``, ``wr`` -- primitive states ``(rho, u, v, w, p)`` left/right of the face;
* ``n`` -- unit face normal (3,), pointing from left to right;
* ``vg`` -- normal grid speed of the face (ALE), ``v_grid . n``;
* ``rp`` -- parameter vector: ``rp[0] = gamma``, ``rp[1] =`` Harten entropy-fix
  fraction (Roe), ``rp[2] =`` cut-off Mach number (AUSM+-up), ``rp[3] =`` lower
  bound of the preconditioning reference velocity (e.g. ``K V_inf``), ``rp[4] =``
  its unsteady bound ``L / (pi dt)`` (preconditioned Roe);
* ``out`` -- (5,) flux per unit area, written.

The ALE flux of a state through a face moving with normal speed ``vg`` is
(e.g. Donea et al. 2004; Farhat et al. 2001)::

    F = ( rho q,  rho u q + p n,  rho E q + p u_n ),   q = u_n - vg,

so every solver here is consistent, ``solver(w, w, n, vg) == F(w)``, for any
``vg`` (the base of the free-stream/GCL preservation test).

Kernels use ``error_model="numpy"``: a division by zero gives inf/NaN (caught by the
solver's divergence check) instead of a Python exception, which removes a branch
from every division and makes the face loops about twice as fast.
"""

from __future__ import annotations

import math

from numba import njit

# Integer codes used by the dispatcher below (keep in sync with flux/__init__.py).
ROE = 0
HLLC = 1
AUSM_UP = 2
RUSANOV = 3
ROE_LM = 4
ROE_PRECOND = 5


@njit(cache=True, inline="always", error_model="numpy")
def ale_flux(w, n, vg, gamma, out):
    """Physical ALE flux of primitive state ``w`` through a face (see module docstring)."""
    rho, u, v, ww, p = w[0], w[1], w[2], w[3], w[4]
    un = u * n[0] + v * n[1] + ww * n[2]
    q = un - vg
    rhoE = p / (gamma - 1.0) + 0.5 * rho * (u * u + v * v + ww * ww)
    m = rho * q
    out[0] = m
    out[1] = m * u + p * n[0]
    out[2] = m * v + p * n[1]
    out[3] = m * ww + p * n[2]
    out[4] = rhoE * q + p * un


@njit(cache=True, inline="always", error_model="numpy")
def roe(wl, wr, n, vg, rp, out):
    """Roe (1981) flux-difference splitting with Harten's entropy fix.

    ``F = (F_L + F_R)/2 - sum_k |lambda_k| alpha_k r_k / 2`` with Roe-averaged
    eigen-decomposition (Toro 2009, Sec. 11.3; Blazek 2015 eq. 4.89-4.91).
    Harten's fix replaces ``|lambda|`` of the acoustic waves by
    ``(lambda^2 + delta^2) / (2 delta)`` when ``|lambda| < delta``,
    ``delta = rp[1] (|q~| + c~)`` (the contact/shear waves are left unfixed so
    that shear layers at low Mach number are not smeared).
    """
    _roe(wl, wr, n, vg, rp, out, False)


@njit(cache=True, inline="always", error_model="numpy")
def roe_lm(wl, wr, n, vg, rp, out):
    """Low-Mach Roe flux of Rieper (2011, J. Comput. Phys. 230:5263-5287, eq. 19-20).

    As :func:`roe`, but the normal-velocity jump in the acoustic wave strengths is
    scaled by ``z = min(1, max(|u_L - vg n|/c_L, |u_R - vg n|/c_R))``, so the
    pressure dissipation is O(M) instead of O(1/M) and the pressure field keeps
    its correct O(M^2) fluctuations at low Mach number; ``z = 1`` (plain Roe) for
    ``M >= 1``.
    """
    _roe(wl, wr, n, vg, rp, out, True)


@njit(cache=True, inline="always", error_model="numpy")
def _roe(wl, wr, n, vg, rp, out, lowmach):
    g = rp[0]
    nx, ny, nz = n[0], n[1], n[2]
    rl, ul, vl, wl_, pl = wl[0], wl[1], wl[2], wl[3], wl[4]
    rr, ur, vr, wr_, pr = wr[0], wr[1], wr[2], wr[3], wr[4]
    unl = ul * nx + vl * ny + wl_ * nz
    unr = ur * nx + vr * ny + wr_ * nz
    hl = g / (g - 1.0) * pl / rl + 0.5 * (ul * ul + vl * vl + wl_ * wl_)
    hr = g / (g - 1.0) * pr / rr + 0.5 * (ur * ur + vr * vr + wr_ * wr_)
    # Roe averages (Toro 2009 eq. 11.60)
    sl = math.sqrt(rl)
    sr = math.sqrt(rr)
    inv = 1.0 / (sl + sr)
    rho = sl * sr
    u = (sl * ul + sr * ur) * inv
    v = (sl * vl + sr * vr) * inv
    w = (sl * wl_ + sr * wr_) * inv
    h = (sl * hl + sr * hr) * inv
    k = 0.5 * (u * u + v * v + w * w)
    c2 = (g - 1.0) * (h - k)
    if c2 < 1e-14 * h:
        c2 = 1e-14 * h
    c = math.sqrt(c2)
    un = u * nx + v * ny + w * nz
    q = un - vg
    # wave strengths
    dp = pr - pl
    dr = rr - rl
    dun = unr - unl
    du = ur - ul
    dv = vr - vl
    dw = wr_ - wl_
    if lowmach:
        # local Mach number relative to the moving face (velocity magnitude)
        ml = math.sqrt(
            (ul - vg * nx) ** 2 + (vl - vg * ny) ** 2 + (wl_ - vg * nz) ** 2
        ) / math.sqrt(g * pl / rl)
        mr = math.sqrt(
            (ur - vg * nx) ** 2 + (vr - vg * ny) ** 2 + (wr_ - vg * nz) ** 2
        ) / math.sqrt(g * pr / rr)
        z = min(1.0, max(ml, mr))
        dun_a = z * dun
    else:
        dun_a = dun
    a1 = (dp - rho * c * dun_a) / (2.0 * c2)
    a5 = (dp + rho * c * dun_a) / (2.0 * c2)
    a2 = dr - dp / c2
    # eigenvalues relative to the moving face, with Harten's entropy fix
    l1 = abs(q - c)
    l2 = abs(q)
    l5 = abs(q + c)
    delta = rp[1] * (abs(q) + c)
    if delta > 0.0:
        if l1 < delta:
            l1 = 0.5 * (l1 * l1 + delta * delta) / delta
        if l5 < delta:
            l5 = 0.5 * (l5 * l5 + delta * delta) / delta
    # shear-wave velocity jump (tangential part of du)
    dut = du - dun * nx
    dvt = dv - dun * ny
    dwt = dw - dun * nz
    # |A| dU = sum |lambda_k| alpha_k r_k
    d0 = l1 * a1 + l2 * a2 + l5 * a5
    d1 = l1 * a1 * (u - c * nx) + l2 * (a2 * u + rho * dut) + l5 * a5 * (u + c * nx)
    d2 = l1 * a1 * (v - c * ny) + l2 * (a2 * v + rho * dvt) + l5 * a5 * (v + c * ny)
    d3 = l1 * a1 * (w - c * nz) + l2 * (a2 * w + rho * dwt) + l5 * a5 * (w + c * nz)
    d4 = (
        l1 * a1 * (h - c * un)
        + l2 * (a2 * k + rho * (u * dut + v * dvt + w * dwt))
        + l5 * a5 * (h + c * un)
    )
    # central part
    ql = unl - vg
    qr = unr - vg
    el = pl / (g - 1.0) + 0.5 * rl * (ul * ul + vl * vl + wl_ * wl_)
    er = pr / (g - 1.0) + 0.5 * rr * (ur * ur + vr * vr + wr_ * wr_)
    ml = rl * ql
    mr = rr * qr
    out[0] = 0.5 * (ml + mr - d0)
    out[1] = 0.5 * (ml * ul + pl * nx + mr * ur + pr * nx - d1)
    out[2] = 0.5 * (ml * vl + pl * ny + mr * vr + pr * ny - d2)
    out[3] = 0.5 * (ml * wl_ + pl * nz + mr * wr_ + pr * nz - d3)
    out[4] = 0.5 * (el * ql + pl * unl + er * qr + pr * unr - d4)


@njit(cache=True, inline="always", error_model="numpy")
def roe_precond(wl, wr, n, vg, rp, out):
    """Roe flux with low-Mach preconditioned dissipation (Turkel 1987; Weiss & Smith 1995).

    ``F = (F_L + F_R)/2 - Gamma |Gamma^-1 A| dU / 2``. The preconditioner scales the
    pressure time derivative by ``1/beta^2``, ``beta = Ur/c``, with the reference
    velocity ``Ur = min(c, max(|u~ - vg n|, rp[3], rp[4]))`` (local speed, a global
    lower bound and the unsteady bound ``L/(pi dt)``); for an ideal gas this is
    the Weiss-Smith preconditioner. Entropy and shear waves keep their Roe
    dissipation ``|q| dU``; in the acoustic subsystem ``(p, u_n)`` the matrix
    ``M = Gamma^-1 A = [[beta^2 q, beta^2 rho c^2], [1/rho, q]]`` has eigenvalues
    ``l+- = ((1 + beta^2) q +- sqrt((1 - beta^2)^2 q^2 + 4 beta^2 c^2)) / 2`` and
    ``|M| = a I + b M`` with ``b = (|l+| - |l-|)/(l+ - l-)``,
    ``a = (l+ |l-| - l- |l+|)/(l+ - l-)``, so the acoustic dissipation is
    ``D_p = a dp/beta^2 + b (q dp + rho c^2 du_n)``,
    ``D_u = a du_n + b (dp/rho + q du_n)``, and in conservative variables::

        Gamma|Gamma^-1 A| dU = |q| dU + (D_p - |q| dp)/c^2 h + rho (D_u - |q| du_n) N

    with ``h = (1, u, H)``, ``N = (0, n, u_n)``. For ``beta = 1`` this is exactly
    :func:`roe` (without entropy fix); at low Mach number the pressure and
    velocity dissipation scale as ``dp/|u|`` and ``|u| du`` (correct pressure
    scaling, no O(1/M) smearing), and the consistent implicit split uses the
    preconditioned radius ``max |l+-|``.
    """
    g = rp[0]
    nx, ny, nz = n[0], n[1], n[2]
    rl, ul, vl, wl_, pl = wl[0], wl[1], wl[2], wl[3], wl[4]
    rr, ur, vr, wr_, pr = wr[0], wr[1], wr[2], wr[3], wr[4]
    unl = ul * nx + vl * ny + wl_ * nz
    unr = ur * nx + vr * ny + wr_ * nz
    hl = g / (g - 1.0) * pl / rl + 0.5 * (ul * ul + vl * vl + wl_ * wl_)
    hr = g / (g - 1.0) * pr / rr + 0.5 * (ur * ur + vr * vr + wr_ * wr_)
    sl = math.sqrt(rl)
    sr = math.sqrt(rr)
    inv = 1.0 / (sl + sr)
    rho = sl * sr
    u = (sl * ul + sr * ur) * inv
    v = (sl * vl + sr * vr) * inv
    w = (sl * wl_ + sr * wr_) * inv
    h = (sl * hl + sr * hr) * inv
    k = 0.5 * (u * u + v * v + w * w)
    c2 = (g - 1.0) * (h - k)
    if c2 < 1e-14 * h:
        c2 = 1e-14 * h
    c = math.sqrt(c2)
    un = u * nx + v * ny + w * nz
    q = un - vg
    # reference velocity relative to the moving face
    vrel = math.sqrt((u - vg * nx) ** 2 + (v - vg * ny) ** 2 + (w - vg * nz) ** 2)
    # (a floor of 1e-5 c keeps beta > 0 if no bound is given; the solver gives K V_inf)
    ur_ = min(c, max(vrel, rp[3], rp[4], 1e-5 * c))
    b2 = ur_ * ur_ / c2
    dp = pr - pl
    dun = unr - unl
    # |q| dU part (entropy + shear waves, and the base of the acoustic ones)
    aq = abs(q)
    d0 = aq * (rr - rl)
    d1 = aq * (rr * ur - rl * ul)
    d2 = aq * (rr * vr - rl * vl)
    d3 = aq * (rr * wr_ - rl * wl_)
    el = pl / (g - 1.0) + 0.5 * rl * (ul * ul + vl * vl + wl_ * wl_)
    er = pr / (g - 1.0) + 0.5 * rr * (ur * ur + vr * vr + wr_ * wr_)
    d4 = aq * (er - el)
    # preconditioned acoustic subsystem
    root = math.sqrt((1.0 - b2) ** 2 * q * q + 4.0 * b2 * c2)
    lp = 0.5 * ((1.0 + b2) * q + root)
    lm = 0.5 * ((1.0 + b2) * q - root)
    alp = abs(lp)
    alm = abs(lm)
    bb = (alp - alm) / root
    aa = (lp * alm - lm * alp) / root
    dpd = aa * dp / b2 + bb * (q * dp + rho * c2 * dun)
    dud = aa * dun + bb * (dp / rho + q * dun)
    fh = (dpd - aq * dp) / c2
    fn = rho * (dud - aq * dun)
    d0 += fh
    d1 += fh * u + fn * nx
    d2 += fh * v + fn * ny
    d3 += fh * w + fn * nz
    d4 += fh * h + fn * un
    ql = unl - vg
    qr = unr - vg
    ml = rl * ql
    mr = rr * qr
    out[0] = 0.5 * (ml + mr - d0)
    out[1] = 0.5 * (ml * ul + pl * nx + mr * ur + pr * nx - d1)
    out[2] = 0.5 * (ml * vl + pl * ny + mr * vr + pr * ny - d2)
    out[3] = 0.5 * (ml * wl_ + pl * nz + mr * wr_ + pr * nz - d3)
    out[4] = 0.5 * (el * ql + pl * unl + er * qr + pr * unr - d4)


@njit(cache=True, inline="always", error_model="numpy")
def hllc(wl, wr, n, vg, rp, out):
    """HLLC flux (Toro, Spruce & Speares 1994; Toro 2009 Sec. 10.4) on a moving face.

    Wave-speed estimates of Einfeldt/Davis type from the Roe average (Toro 2009
    eq. 10.52), all relative to the face. The star-state energy carries the
    ALE pressure-work term: ``E* = E + (S* - q)(S* + vg + p / (rho (S - q)))``
    (Rankine-Hugoniot across the outer wave with the flux of the module docstring).
    """
    g = rp[0]
    nx, ny, nz = n[0], n[1], n[2]
    rl, ul, vl, wl_, pl = wl[0], wl[1], wl[2], wl[3], wl[4]
    rr, ur, vr, wr_, pr = wr[0], wr[1], wr[2], wr[3], wr[4]
    unl = ul * nx + vl * ny + wl_ * nz
    unr = ur * nx + vr * ny + wr_ * nz
    ql = unl - vg
    qr = unr - vg
    cl = math.sqrt(g * pl / rl)
    cr = math.sqrt(g * pr / rr)
    el = pl / (g - 1.0) / rl + 0.5 * (ul * ul + vl * vl + wl_ * wl_)
    er = pr / (g - 1.0) / rr + 0.5 * (ur * ur + vr * vr + wr_ * wr_)
    hl = el + pl / rl
    hr = er + pr / rr
    sl_ = math.sqrt(rl)
    sr_ = math.sqrt(rr)
    inv = 1.0 / (sl_ + sr_)
    ut = (sl_ * ul + sr_ * ur) * inv
    vt = (sl_ * vl + sr_ * vr) * inv
    wt = (sl_ * wl_ + sr_ * wr_) * inv
    ht = (sl_ * hl + sr_ * hr) * inv
    c2t = (g - 1.0) * (ht - 0.5 * (ut * ut + vt * vt + wt * wt))
    ct = math.sqrt(max(c2t, 1e-14 * ht))
    qt = ut * nx + vt * ny + wt * nz - vg
    s_l = min(ql - cl, qt - ct)
    s_r = max(qr + cr, qt + ct)
    if s_l >= 0.0:
        ale_flux(wl, n, vg, g, out)
        return
    if s_r <= 0.0:
        ale_flux(wr, n, vg, g, out)
        return
    # contact speed (Toro 2009 eq. 10.37), relative to the face
    s_m = (pr - pl + rl * ql * (s_l - ql) - rr * qr * (s_r - qr)) / (
        rl * (s_l - ql) - rr * (s_r - qr)
    )
    if s_m >= 0.0:
        rk, uk, vk, wk, pk, qk, ek, sk = rl, ul, vl, wl_, pl, ql, el, s_l
        ale_flux(wl, n, vg, g, out)
    else:
        rk, uk, vk, wk, pk, qk, ek, sk = rr, ur, vr, wr_, pr, qr, er, s_r
        ale_flux(wr, n, vg, g, out)
    fac = rk * (sk - qk) / (sk - s_m)
    dq = s_m - qk
    # F*_K = F_K + S_K (U*_K - U_K)  (Toro 2009 eq. 10.38-10.39)
    out[0] += sk * (fac - rk)
    out[1] += sk * (fac * (uk + dq * nx) - rk * uk)
    out[2] += sk * (fac * (vk + dq * ny) - rk * vk)
    out[3] += sk * (fac * (wk + dq * nz) - rk * wk)
    estar = ek + dq * (s_m + vg + pk / (rk * (sk - qk)))
    out[4] += sk * (fac * estar - rk * ek)


@njit(cache=True, inline="always", error_model="numpy")
def _m2(m, s):
    return s * 0.25 * (m + s) * (m + s)


@njit(cache=True, inline="always", error_model="numpy")
def ausm_up(wl, wr, n, vg, rp, out):
    """AUSM+-up for all speeds (Liou 2006, J. Comput. Phys. 214:137-170, eq. 19-27, 73).

    Constants ``K_p = 0.25``, ``K_u = 0.75``, ``sigma = 1``, ``beta = 1/8``; the
    reference (cut-off) Mach number ``rp[2]`` sets the low-Mach scaling
    ``f_a = M_o (2 - M_o)``, ``M_o^2 = min(1, max(Mbar^2, M_co^2))``.
    On a moving face the energy flux is ``mdot H + p_1/2 vg``.
    """
    g = rp[0]
    mco = rp[2]
    kp = 0.25
    ku = 0.75
    sigma = 1.0
    beta = 0.125
    nx, ny, nz = n[0], n[1], n[2]
    rl, ul, vl, wl_, pl = wl[0], wl[1], wl[2], wl[3], wl[4]
    rr, ur, vr, wr_, pr = wr[0], wr[1], wr[2], wr[3], wr[4]
    ql = ul * nx + vl * ny + wl_ * nz - vg
    qr = ur * nx + vr * ny + wr_ * nz - vg
    hl = g / (g - 1.0) * pl / rl + 0.5 * (ul * ul + vl * vl + wl_ * wl_)
    hr = g / (g - 1.0) * pr / rr + 0.5 * (ur * ur + vr * vr + wr_ * wr_)
    # interface speed of sound (Liou 2006 eq. 28-30)
    csl = math.sqrt(2.0 * (g - 1.0) / (g + 1.0) * hl)
    csr = math.sqrt(2.0 * (g - 1.0) / (g + 1.0) * hr)
    chl = csl * csl / max(csl, ql)
    chr_ = csr * csr / max(csr, -qr)
    c12 = min(chl, chr_)
    ml = ql / c12
    mr = qr / c12
    mbar2 = 0.5 * (ql * ql + qr * qr) / (c12 * c12)
    mo2 = min(1.0, max(mbar2, mco * mco))
    mo = math.sqrt(mo2)
    fa = mo * (2.0 - mo)
    alpha = 0.1875 * (-4.0 + 5.0 * fa * fa)
    rho12 = 0.5 * (rl + rr)
    # split Mach polynomials M_(4) and pressure polynomials P_(5)
    if abs(ml) >= 1.0:
        m4p = 0.5 * (ml + abs(ml))
        p5p = m4p / ml
    else:
        m2p = _m2(ml, 1.0)
        m2m = _m2(ml, -1.0)
        m4p = m2p * (1.0 - 16.0 * beta * m2m)
        p5p = m2p * ((2.0 - ml) - 16.0 * alpha * ml * m2m)
    if abs(mr) >= 1.0:
        m4m = 0.5 * (mr - abs(mr))
        p5m = m4m / mr
    else:
        m2p = _m2(mr, 1.0)
        m2m = _m2(mr, -1.0)
        m4m = m2m * (1.0 + 16.0 * beta * m2p)
        p5m = m2m * ((-2.0 - mr) + 16.0 * alpha * mr * m2p)
    mp = -kp / fa * max(1.0 - sigma * mbar2, 0.0) * (pr - pl) / (rho12 * c12 * c12)
    m12 = m4p + m4m + mp
    pu = -ku * p5p * p5m * (rl + rr) * (fa * c12) * (qr - ql)
    p12 = p5p * pl + p5m * pr + pu
    if m12 > 0.0:
        mdot = c12 * m12 * rl
        out[0] = mdot
        out[1] = mdot * ul + p12 * nx
        out[2] = mdot * vl + p12 * ny
        out[3] = mdot * wl_ + p12 * nz
        out[4] = mdot * hl + p12 * vg
    else:
        mdot = c12 * m12 * rr
        out[0] = mdot
        out[1] = mdot * ur + p12 * nx
        out[2] = mdot * vr + p12 * ny
        out[3] = mdot * wr_ + p12 * nz
        out[4] = mdot * hr + p12 * vg


@njit(cache=True, inline="always", error_model="numpy")
def rusanov(wl, wr, n, vg, rp, out):
    """Rusanov (local Lax-Friedrichs): ``(F_L + F_R)/2 - lambda_max (U_R - U_L)/2``."""
    g = rp[0]
    rl, ul, vl, wl_, pl = wl[0], wl[1], wl[2], wl[3], wl[4]
    rr, ur, vr, wr_, pr = wr[0], wr[1], wr[2], wr[3], wr[4]
    ql = ul * n[0] + vl * n[1] + wl_ * n[2] - vg
    qr = ur * n[0] + vr * n[1] + wr_ * n[2] - vg
    lam = max(abs(ql) + math.sqrt(g * pl / rl), abs(qr) + math.sqrt(g * pr / rr))
    el = pl / (g - 1.0) + 0.5 * rl * (ul * ul + vl * vl + wl_ * wl_)
    er = pr / (g - 1.0) + 0.5 * rr * (ur * ur + vr * vr + wr_ * wr_)
    ale_flux(wl, n, vg, g, out)
    f0, f1, f2, f3, f4 = out[0], out[1], out[2], out[3], out[4]
    ale_flux(wr, n, vg, g, out)
    out[0] = 0.5 * (f0 + out[0] - lam * (rr - rl))
    out[1] = 0.5 * (f1 + out[1] - lam * (rr * ur - rl * ul))
    out[2] = 0.5 * (f2 + out[2] - lam * (rr * vr - rl * vl))
    out[3] = 0.5 * (f3 + out[3] - lam * (rr * wr_ - rl * wl_))
    out[4] = 0.5 * (f4 + out[4] - lam * (er - el))


@njit(cache=True, inline="always", error_model="numpy")
def riemann_flux(kind, wl, wr, n, vg, rp, out):
    """Dispatch on the integer code of a registered Riemann solver.

    One compiled face kernel serves every solver (numba caches it once); the
    branch is uniform over a run, so it costs nothing measurable.
    """
    if kind == ROE:
        roe(wl, wr, n, vg, rp, out)
    elif kind == HLLC:
        hllc(wl, wr, n, vg, rp, out)
    elif kind == AUSM_UP:
        ausm_up(wl, wr, n, vg, rp, out)
    elif kind == ROE_LM:
        roe_lm(wl, wr, n, vg, rp, out)
    elif kind == ROE_PRECOND:
        roe_precond(wl, wr, n, vg, rp, out)
    else:
        rusanov(wl, wr, n, vg, rp, out)
