"""Boundary-condition kernels, one per kind, each over a contiguous patch range.

Two kernels per kind, both ``(start, stop)`` over a patch's face range:

* ``state_*`` -- the boundary-face state ``wb[f - n_interior]`` (primitive),
  used as the neighbour value of the least-squares gradient, the limiter, and
  the viscous face gradient;
* ``flux_*`` -- the boundary-face flux ``flux[f] = F . S`` (5 values, times area).

The interior state at a boundary face is the MUSCL-reconstructed value
``W_i + phi_i grad W_i . (x_f - x_i)`` (first order if that is not positive).

Wall flux (slip, no-slip and symmetry alike): ``F S = (0, p_w n, p_w vg) S``,
no mass through the (moving) wall, with ``p_w`` the exact solution of the
symmetric ("mirror state") Riemann problem against the wall (Toro 2009, Sec.
4.3 and 6.3): two-shock for a compressive normal velocity ``q = u.n - vg > 0``,
``p_w = p + x``, ``A x^2 - q^2 x - q^2 (p + B) = 0`` with ``A = 2/((g+1) rho)``,
``B = (g-1)/(g+1) p``; two-rarefaction for ``q < 0``,
``p_w = p (1 + (g-1) q / (2 c))^(2 g/(g-1))``.

Far field: characteristic (Riemann-invariant) state normal to the face
(Blazek 2015, Sec. 8.4; Whitfield & Janus 1984), relative to the moving grid::

    R+ = q_i + 2 c_i/(g-1),  R- = q_inf - 2 c_inf/(g-1)
    q_b = (R+ + R-)/2,       c_b = (g-1)(R+ - R-)/4

entropy and tangential velocity from the free stream on inflow and from the
interior on outflow, inflow meaning ``q_inf < 0`` (the free-stream normal
velocity, fixed during the iterations of a step, so a boundary tangent to the
flow cannot switch branch between iterations); supersonic in/outflow (by the
interior normal Mach number) take the full free stream / interior state. The
flux is then the Riemann flux between the reconstructed interior state and this
boundary state.

Kernels use ``error_model="numpy"``: a division by zero gives inf/NaN (caught by the
solver's divergence check) instead of a Python exception, which removes a branch
from every division and makes the face loops about twice as fast.
"""

from __future__ import annotations

import math

from numba import njit, prange

from ..flux.kernels import riemann_flux

# boundary kind codes
FARFIELD = 0
SLIP_WALL = 1
NOSLIP_WALL = 2
SYMMETRY = 3
EMPTY = 4


@njit(cache=True, inline="always", error_model="numpy")
def reconstruct_face(i, f, order, w, grad, phi, face_centre, cell_centroid, out):
    """MUSCL state of cell ``i`` at face ``f``; falls back to first order if not positive."""
    dx = face_centre[f, 0] - cell_centroid[i, 0]
    dy = face_centre[f, 1] - cell_centroid[i, 1]
    dz = face_centre[f, 2] - cell_centroid[i, 2]
    if order == 1:
        for v in range(5):
            out[v] = w[i, v]
        return
    for v in range(5):
        out[v] = w[i, v] + phi[i, v] * (
            grad[i, v, 0] * dx + grad[i, v, 1] * dy + grad[i, v, 2] * dz
        )
    if out[0] <= 0.0 or out[4] <= 0.0:
        for v in range(5):
            out[v] = w[i, v]


@njit(cache=True, inline="always", error_model="numpy")
def wall_pressure(rho, p, q, gamma):
    """Wall pressure of the mirror-state Riemann problem (module docstring)."""
    if q >= 0.0:
        a = 2.0 / ((gamma + 1.0) * rho)
        b = (gamma - 1.0) / (gamma + 1.0) * p
        q2 = q * q
        x = (q2 + math.sqrt(q2 * q2 + 4.0 * a * q2 * (b + p))) / (2.0 * a)
        return p + x
    c = math.sqrt(gamma * p / rho)
    base = 1.0 + 0.5 * (gamma - 1.0) * q / c
    if base <= 1e-6:
        base = 1e-6
    return p * base ** (2.0 * gamma / (gamma - 1.0))


# ---------------------------------------------------------------------------
# boundary states
# ---------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", parallel=True)
def state_farfield(start, stop, n_interior, face_left, face_normal, vgn, vwall, w, winf, gamma, wb):
    """Characteristic far-field state (module docstring)."""
    gm1 = gamma - 1.0
    for f in prange(start, stop):
        i = face_left[f]
        b = f - n_interior
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        vg = vgn[f]
        ri, ui, vi, wi, pi = w[i, 0], w[i, 1], w[i, 2], w[i, 3], w[i, 4]
        ci = math.sqrt(gamma * pi / ri)
        qi = ui * nx + vi * ny + wi * nz - vg
        ro, uo, vo, wo, po = winf[0], winf[1], winf[2], winf[3], winf[4]
        co = math.sqrt(gamma * po / ro)
        qo = uo * nx + vo * ny + wo * nz - vg
        if qi <= -ci:  # supersonic inflow
            wb[b, 0], wb[b, 1], wb[b, 2], wb[b, 3], wb[b, 4] = ro, uo, vo, wo, po
            continue
        if qi >= ci:  # supersonic outflow
            wb[b, 0], wb[b, 1], wb[b, 2], wb[b, 3], wb[b, 4] = ri, ui, vi, wi, pi
            continue
        rp_ = qi + 2.0 * ci / gm1
        rm_ = qo - 2.0 * co / gm1
        qb = 0.5 * (rp_ + rm_)
        cb = 0.25 * gm1 * (rp_ - rm_)
        # inflow/outflow by the free-stream normal velocity: it does not change during the
        # iterations, so a boundary tangent to the flow (q ~ 0) cannot flip between the two
        # branches from one iteration to the next (a limit cycle that stalls convergence)
        if qo < 0.0:  # inflow: entropy and tangential velocity from the free stream
            s = po / ro**gamma
            unr = uo * nx + vo * ny + wo * nz
            ut0, ut1, ut2 = uo - unr * nx, vo - unr * ny, wo - unr * nz
        else:
            s = pi / ri**gamma
            unr = ui * nx + vi * ny + wi * nz
            ut0, ut1, ut2 = ui - unr * nx, vi - unr * ny, wi - unr * nz
        rb = (cb * cb / (gamma * s)) ** (1.0 / gm1)
        unb = qb + vg
        wb[b, 0] = rb
        wb[b, 1] = ut0 + unb * nx
        wb[b, 2] = ut1 + unb * ny
        wb[b, 3] = ut2 + unb * nz
        wb[b, 4] = rb * cb * cb / gamma


@njit(cache=True, error_model="numpy", parallel=True)
def state_slip(start, stop, n_interior, face_left, face_normal, vgn, vwall, w, winf, gamma, wb):
    """Slip wall / symmetry: interior state with the relative normal velocity removed."""
    for f in prange(start, stop):
        i = face_left[f]
        b = f - n_interior
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        q = w[i, 1] * nx + w[i, 2] * ny + w[i, 3] * nz - vgn[f]
        wb[b, 0] = w[i, 0]
        wb[b, 1] = w[i, 1] - q * nx
        wb[b, 2] = w[i, 2] - q * ny
        wb[b, 3] = w[i, 3] - q * nz
        wb[b, 4] = w[i, 4]


@njit(cache=True, error_model="numpy", parallel=True)
def state_noslip(start, stop, n_interior, face_left, face_normal, vgn, vwall, w, winf, gamma, wb):
    """No-slip adiabatic wall: wall velocity, interior density and pressure (so T_w = T_i)."""
    for f in prange(start, stop):
        i = face_left[f]
        b = f - n_interior
        wb[b, 0] = w[i, 0]
        wb[b, 1] = vwall[b, 0]
        wb[b, 2] = vwall[b, 1]
        wb[b, 3] = vwall[b, 2]
        wb[b, 4] = w[i, 4]


@njit(cache=True, error_model="numpy", parallel=True)
def state_copy(start, stop, n_interior, face_left, face_normal, vgn, vwall, w, winf, gamma, wb):
    """Empty (2-D front/back) faces: copy of the cell state (never used by a flux)."""
    for f in prange(start, stop):
        i = face_left[f]
        b = f - n_interior
        for v in range(5):
            wb[b, v] = w[i, v]


# ---------------------------------------------------------------------------
# boundary fluxes
# ---------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", parallel=True)
def flux_farfield(
    start,
    stop,
    n_interior,
    face_left,
    face_normal,
    face_area,
    face_centre,
    cell_centroid,
    vgn,
    w,
    grad,
    phi,
    order,
    wb,
    riemann,
    rp,
    flux,
):
    """Riemann flux between the reconstructed interior state and the far-field state."""
    n_chunks = min(stop - start, 64)
    if n_chunks <= 0:
        return
    size = (stop - start + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        wl = w[0].copy()  # per-chunk scratch (allocation outside the face loop)
        wr = w[0].copy()
        nn = face_normal[0].copy()
        out = w[0].copy()
        lo = start + c * size
        hi = min(stop, lo + size)
        for f in range(lo, hi):
            i = face_left[f]
            reconstruct_face(i, f, order, w, grad, phi, face_centre, cell_centroid, wl)
            b = f - n_interior
            for v in range(5):
                wr[v] = wb[b, v]
            nn[0] = face_normal[f, 0]
            nn[1] = face_normal[f, 1]
            nn[2] = face_normal[f, 2]
            riemann_flux(riemann, wl, wr, nn, vgn[f], rp, out)
            s = face_area[f]
            for v in range(5):
                flux[f, v] = out[v] * s


@njit(cache=True, error_model="numpy", parallel=True)
def flux_wall(
    start,
    stop,
    n_interior,
    face_left,
    face_normal,
    face_area,
    face_centre,
    cell_centroid,
    vgn,
    w,
    grad,
    phi,
    order,
    wb,
    riemann,
    rp,
    flux,
):
    """Wall flux ``(0, p_w n, p_w vg) S`` with the mirror-state wall pressure."""
    gamma = rp[0]
    n_chunks = min(stop - start, 64)
    if n_chunks <= 0:
        return
    size = (stop - start + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        wl = w[0].copy()
        lo = start + c * size
        hi = min(stop, lo + size)
        for f in range(lo, hi):
            i = face_left[f]
            reconstruct_face(i, f, order, w, grad, phi, face_centre, cell_centroid, wl)
            nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
            q = wl[1] * nx + wl[2] * ny + wl[3] * nz - vgn[f]
            pw = wall_pressure(wl[0], wl[4], q, gamma)
            s = face_area[f]
            flux[f, 0] = 0.0
            flux[f, 1] = pw * nx * s
            flux[f, 2] = pw * ny * s
            flux[f, 3] = pw * nz * s
            flux[f, 4] = pw * vgn[f] * s


@njit(cache=True, error_model="numpy", parallel=True)
def flux_zero(
    start,
    stop,
    n_interior,
    face_left,
    face_normal,
    face_area,
    face_centre,
    cell_centroid,
    vgn,
    w,
    grad,
    phi,
    order,
    wb,
    riemann,
    rp,
    flux,
):
    """Empty faces carry no flux."""
    for f in prange(start, stop):
        for v in range(5):
            flux[f, v] = 0.0
