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

Inflow/outflow kinds (velocity inlet, total-pressure inlet, pressure outlet; see
the section below): a characteristic boundary state built from the interior
state and the per-face data, then the far-field flux kernel (the Riemann flux
between the reconstructed interior state and that state).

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
VELOCITY_INLET = 5
TOTAL_INLET = 6
PRESSURE_OUTLET = 7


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


@njit(cache=True, error_model="numpy")
def _farfield_range(lo, hi, n_interior, face_left, face_normal, face_area, face_centre,
                    cell_centroid, vgn, w, grad, phi, order, wb, riemann, rp, flux):
    """Faces ``lo <= f < hi`` of :func:`flux_farfield` (serial; one call per chunk, so the
    parallel loop holds a call rather than the inlined Riemann solvers: compile time)."""
    wl = w[0].copy()  # per-chunk scratch (allocation outside the face loop)
    wr = w[0].copy()
    nn = face_normal[0].copy()
    out = w[0].copy()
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
        lo = start + c * size
        hi = min(stop, lo + size)
        _farfield_range(lo, hi, n_interior, face_left, face_normal, face_area, face_centre,
                        cell_centroid, vgn, w, grad, phi, order, wb, riemann, rp, flux)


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


# ---------------------------------------------------------------------------
# inflow / outflow (characteristic) boundary states
# ---------------------------------------------------------------------------
#
# These kinds read per-face data from ``data[b, :]`` (``b = f - n_interior``; the
# (n_boundary, NBC) array built at set-up by fsi_core.cfd.boundary.conditions);
# their flux is ``flux_farfield``: the Riemann flux between the reconstructed
# interior state and this boundary state. The boundary state differs from the
# interior one only in the waves that enter the domain, so the upwind flux takes
# those from the boundary data and the outgoing ones from the interior.
#
# Notation: n the outward unit normal, q = u.n - vg the normal velocity relative to
# the (moving) face, c the sound speed; subscript i the interior cell.

NBC = 6  # columns of the per-face boundary data

# velocity inlet data: (u, v, w, R T_b or -1, rho_b or -1, unused)
# total inlet data:    (d_x, d_y, d_z, p0, c0^2 = gamma R T0, unused); d = 0: along -n
# pressure outlet:     (p_target, r, unused...); r = sigma h_f / (2 L), r < 0: fixed pressure


@njit(cache=True, error_model="numpy", parallel=True)
def state_velocity_inlet(
    start, stop, n_interior, face_left, face_normal, vgn, vwall, w, data, gamma, wb
):
    """Subsonic velocity inlet: velocity and temperature (or density) imposed.

    One characteristic leaves the domain through a subsonic inflow face, the
    acoustic wave of speed ``q + c > 0`` carrying ``p + rho c q`` (linearised
    about the interior state, Blazek 2015, Sec. 8.4, subsonic inflow)::

        p_b = p_i + rho_i c_i (q_i - q_b),    q_b = u_b . n - vg,

    ``rho_b = p_b / (R T_b)`` (temperature given) or the given density. A uniform
    interior state equal to the data gives ``wb = w_i`` (free-stream preservation).
    """
    for f in prange(start, stop):
        i = face_left[f]
        b = f - n_interior
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        vg = vgn[f]
        ri, pi = w[i, 0], w[i, 4]
        ci = math.sqrt(gamma * pi / ri)
        qi = w[i, 1] * nx + w[i, 2] * ny + w[i, 3] * nz - vg
        ub, vb, wwb = data[b, 0], data[b, 1], data[b, 2]
        qb = ub * nx + vb * ny + wwb * nz - vg
        pb = pi + ri * ci * (qi - qb)
        if data[b, 3] > 0.0:
            rb = pb / data[b, 3]
        else:
            rb = data[b, 4]
        wb[b, 0] = rb
        wb[b, 1] = ub
        wb[b, 2] = vb
        wb[b, 3] = wwb
        wb[b, 4] = pb


@njit(cache=True, inline="always", error_model="numpy")
def total_inlet_speed(rp_, a, c0sq, gamma):
    """Inflow speed ``V`` of a total-pressure inlet from the outgoing Riemann invariant.

    With the flow direction ``d`` (``a = d . n < 0``), ``u_b = V d``, the outgoing
    invariant ``R+ = q + 2 c/(g-1)`` (``rp_ = R+ + vg``) and the total enthalpy
    ``c_b^2 + (g-1) V^2 / 2 = c0^2``, eliminating ``c_b = (g-1)(rp_ - V a)/2`` gives
    (Blazek 2015, Sec. 8.4, eqs. for the subsonic inlet with total conditions)::

        A V^2 + B V + C = 0,   A = (g-1) a^2 + 2,   B = -2 (g-1) a rp_,
                               C = (g-1) rp_^2 - 4 c0^2/(g-1),

    the larger root; 0 when the interior does not drive an inflow (no real or no
    positive root).
    """
    gm1 = gamma - 1.0
    aa = gm1 * a * a + 2.0
    bb = -2.0 * gm1 * a * rp_
    cc = gm1 * rp_ * rp_ - 4.0 * c0sq / gm1
    disc = bb * bb - 4.0 * aa * cc
    if disc < 0.0:
        return 0.0
    v = (-bb + math.sqrt(disc)) / (2.0 * aa)
    if v < 0.0:
        return 0.0
    vmax = math.sqrt(2.0 * c0sq / gm1)  # the whole enthalpy as kinetic energy
    return min(v, vmax)


@njit(cache=True, error_model="numpy", parallel=True)
def state_total_inlet(
    start, stop, n_interior, face_left, face_normal, vgn, vwall, w, data, gamma, wb
):
    """Subsonic total-pressure / total-temperature inlet with a flow direction.

    ``V`` from :func:`total_inlet_speed` (the interior's outgoing Riemann invariant
    and the total enthalpy), then the isentropic relations from the reservoir
    ``(p0, T0)``: ``c_b^2 = c0^2 - (g-1) V^2/2``,
    ``p_b = p0 (c_b^2/c0^2)^(g/(g-1))``, ``rho_b = g p_b / c_b^2``,
    ``u_b = V d``. A uniform interior state at those total conditions and
    direction gives ``wb = w_i``.
    """
    gm1 = gamma - 1.0
    for f in prange(start, stop):
        i = face_left[f]
        b = f - n_interior
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        vg = vgn[f]
        ri, pi = w[i, 0], w[i, 4]
        ci = math.sqrt(gamma * pi / ri)
        qi = w[i, 1] * nx + w[i, 2] * ny + w[i, 3] * nz - vg
        dx, dy, dz = data[b, 0], data[b, 1], data[b, 2]
        if dx * dx + dy * dy + dz * dz == 0.0:  # normal inflow
            dx, dy, dz = -nx, -ny, -nz
        a = dx * nx + dy * ny + dz * nz
        p0, c0sq = data[b, 3], data[b, 4]
        v = total_inlet_speed(qi + 2.0 * ci / gm1 + vg, a, c0sq, gamma)
        cbsq = c0sq - 0.5 * gm1 * v * v
        pb = p0 * (cbsq / c0sq) ** (gamma / gm1)
        wb[b, 0] = gamma * pb / cbsq
        wb[b, 1] = v * dx
        wb[b, 2] = v * dy
        wb[b, 3] = v * dz
        wb[b, 4] = pb


@njit(cache=True, error_model="numpy", parallel=True)
def state_pressure_outlet(
    start, stop, n_interior, face_left, face_normal, vgn, vwall, w, data, gamma, wb
):
    """Static-pressure outlet, non-reflecting by relaxation (or fixed pressure).

    Subsonic outflow: entropy, tangential velocity and the outgoing acoustic
    invariant ``p + rho c q`` from the interior, the boundary pressure
    ``p_b = p_i - s (p_i - p_t)`` (Blazek 2015, Sec. 8.4, subsonic outflow, with
    ``s = 1``)::

        rho_b = rho_i + (p_b - p_i)/c_i^2,   u_b = u_i + n (p_i - p_b)/(rho_i c_i).

    ``s = 1`` imposes ``p_t`` (fully reflecting: an outgoing pressure wave comes back
    inverted). The non-reflecting form relaxes the incoming wave toward the target
    as Rudy & Strikwerda (1980) and Poinsot & Lele (1992, eq. 40):
    ``d(p - rho c q)/dt = -K (p - p_t)`` with ``K = sigma c (1 - M^2) / L``. The
    incoming invariant of the boundary cell is upwinded from the face at speed
    ``c - q`` over the cell depth ``h = V_i / S_f``, so its rate is
    ``(c - q)/h (w-_b - w-_i) = -2 s (c - q)/h (p_i - p_t)``, which equals the
    relaxation for ``s = K h / (2 (c - q)) = sigma (c + q) h / (2 L c)``
    (``data[b, 1] = sigma h / (2 L)``, ``s`` capped at 1). Supersonic outflow
    (``q >= c``) takes the interior state; backflow (``q < 0``) keeps the
    interior entropy and tangential velocity (there is no backflow data).
    """
    for f in prange(start, stop):
        i = face_left[f]
        b = f - n_interior
        nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        ri, pi = w[i, 0], w[i, 4]
        ci = math.sqrt(gamma * pi / ri)
        qi = w[i, 1] * nx + w[i, 2] * ny + w[i, 3] * nz - vgn[f]
        if qi >= ci:  # supersonic outflow: everything from the interior
            for v in range(5):
                wb[b, v] = w[i, v]
            continue
        r = data[b, 1]
        s = 1.0
        if r >= 0.0:
            s = min(1.0, r * (ci + qi) / ci)
        dp = s * (pi - data[b, 0])  # p_i - p_b
        du = dp / (ri * ci)
        wb[b, 0] = ri - dp / (ci * ci)
        wb[b, 1] = w[i, 1] + du * nx
        wb[b, 2] = w[i, 2] + du * ny
        wb[b, 3] = w[i, 3] + du * nz
        wb[b, 4] = pi - dp
