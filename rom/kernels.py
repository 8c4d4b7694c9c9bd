"""Numba kernels of the ROM package (small, pure, array in / array out)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["filter_sequence", "march_volterra", "march_neural"]


@njit(cache=True)
def filter_sequence(phi, g0, g1, u, x0, out):
    """Run a discretised linear filter bank over a sequence, one bank per input channel.

    ``x_n = Phi x_{n-1} + g0 u_{n-1} + g1 u_n`` (exact first-order-hold
    discretisation of ``x' = A x + B u``, see :func:`rom.basis.discretize_foh`).

    Parameters
    ----------
    phi : (nb, nb) float64
    g0, g1 : (nb,) float64
    u : (nt, m) float64
        Input sequence, one column per channel.
    x0 : (m, nb) float64
        State at sample 0.
    out : (nt, m, nb) float64
        Filter states, written.
    """
    nt, m = u.shape
    nb = phi.shape[0]
    for j in range(m):
        for i in range(nb):
            out[0, j, i] = x0[j, i]
    for n in range(1, nt):
        for j in range(m):
            for i in range(nb):
                acc = g0[i] * u[n - 1, j] + g1[i] * u[n, j]
                for k in range(nb):
                    acc += phi[i, k] * out[n - 1, j, k]
                out[n, j, i] = acc


# ---------------------------------------------------------------------------
# Fused ROM-coupled march (rom.coupled.simulate_coupled's fast path)
# ---------------------------------------------------------------------------
#
# Every kernel below marches rows r = k * B + b (ensemble member k, condition b)
# independently through the weak coupling loop of the Interfaces documentation:
#
#   F_n = q_dyn S s C[eta_n, eta'_n]          (ROM in place of CFD; eta = s q / L, eta' = s qdot / V)
#   guard: stop the row if F_n or q_n is not finite or |q_n| > q_limit
#   y_{n+1} = Phi y_n + G0 F_n + G1 F_n^(1)   (the integrator's one-step map, y = (q, qdot);
#                                              F^(1) = F_n, or 2 F_n - F_{n-1} with hold="linear")
#
# Row status: 0 completed, 1 amplitude limit, 2 non-finite.

#: Floating-point flags of the march kernels: reassociation (vectorised dot
#: products) and fused multiply-add only; no finite-math assumption, so the
#: guards' isfinite tests keep their meaning. Results change at round-off.
_FASTMATH = {"reassoc", "contract"}


STATUS_COMPLETED = 0
STATUS_AMPLITUDE = 1
STATUS_NON_FINITE = 2


@njit(cache=True)
def _guard(q, f, lim, has_lim, trip):
    """Status of a row after a force evaluation (0: go on); sets ``trip`` per mode."""
    m = q.shape[0]
    stop = False
    finite = True
    for i in range(m):
        fin_q = math.isfinite(q[i])
        fin_f = math.isfinite(f[i])
        bad = (not fin_q) or (not fin_f) or (has_lim and abs(q[i]) > lim[i])
        trip[i] = bad
        if bad:
            stop = True
        if not (fin_q and fin_f):
            finite = False
    if not stop:
        return STATUS_COMPLETED
    return STATUS_AMPLITUDE if finite else STATUS_NON_FINITE


@njit(cache=True)
def _structure_step(phi, g0, g1, q, v, f0, f1):
    """``y <- Phi y + G0 f0 + G1 f1`` per mode, in place (the integrator's coefficients)."""
    for i in range(q.shape[0]):
        qi = q[i]
        vi = v[i]
        q[i] = phi[i, 0, 0] * qi + phi[i, 0, 1] * vi + g0[i, 0] * f0[i] + g1[i, 0] * f1[i]
        v[i] = phi[i, 1, 0] * qi + phi[i, 1, 1] * vi + g0[i, 1] * f0[i] + g1[i, 1] * f1[i]


@njit(cache=True)
def _record(n, r, q, v, f, rec_q, rec_v, rec_f, out_q, out_v, out_f):
    for i in range(q.shape[0]):
        if rec_q:
            out_q[n, r, i] = q[i]
        if rec_v:
            out_v[n, r, i] = v[i]
        if rec_f:
            out_f[n, r, i] = f[i]


@njit(cache=True)
def _advance(n, r, phi, g0, g1, q, v, f, f1, fprev, hold_linear):
    """Force over the step (zero-order hold or linear predictor), then the structure step."""
    m = q.shape[0]
    for i in range(m):
        f1[i] = 2.0 * f[i] - fprev[i] if (hold_linear and n > 0) else f[i]
    for i in range(m):
        fprev[i] = f[i]
    _structure_step(phi, g0, g1, q, v, f, f1)


@njit(cache=True, fastmath=_FASTMATH)
def march_volterra(
    phi_s, g0_s, g1_s, q0, v0, lim, has_lim, s, length, inv_v, scale_f,
    coef, icpt, phi_x, g0_x, g1_x, gain, velocity, acceleration, inv_ds2, quadratic, n2,
    hold_linear, nt,
    rec_q, rec_v, rec_f, out_q, out_v, out_f, n_valid, status, tripped,
):
    """Fused coupled march with the Volterra GAF model (:class:`rom.volterra.VolterraGAF`).

    ``C_i = C0_i + sum_j [D_ij eta_j + E_ij eta'_j + M_ij eta''_j + sum_k c_ijk x_jk]
    + sum_{a<=b} N_iab z_a z_b``, ``eta''_n = (eta_n - 2 eta_{n-1} + eta_{n-2}) / ds^2``,
    Laguerre states ``x_j = Phi_x x_j + g0 eta_j,{n-1} + g1 eta_j,n`` (exact first-order hold),
    at rest at ``eta_0`` at the start (``x_j = gain eta_j,0``); ``z = [eta, x_{:, :n2}]``.

    Parameters
    ----------
    phi_s, g0_s, g1_s : (B, m, 2, 2), (B, m, 2), (B, m, 2)
        The structural integrator's one-step map per condition and mode.
    q0, v0 : (R, m)
        Initial state per row (R = K B).
    lim : (R, m); has_lim : bool
        Amplitude guard ``|q| > lim``.
    s, inv_v, scale_f : (B, m), (B,), (B, m)
        Shape scales, 1 / velocity and ``q_dyn S s`` per condition; ``length`` L.
    coef, icpt : (K, B, m, P), (K, B, m)
        Model coefficients at the conditions.
    phi_x, g0_x, g1_x : (B, n, n), (B, n), (B, n); gain : (n,)
        Laguerre filter bank discretised at each condition's reduced step, and its DC gain.
    velocity, acceleration, quadratic : bool; n2 : int
        Feature layout (see :meth:`rom.volterra.VolterraGAF._features`).
    inv_ds2 : (B,)
        ``1 / ds^2`` per condition (reduced time step).
    hold_linear : bool; nt : int
        Linear force predictor; number of time samples.
    out_q, out_v, out_f : (nt, R, m)
        Histories (rows written while the row is active; pre-filled with NaN by the caller),
        written where ``rec_q`` / ``rec_v`` / ``rec_f``.
    n_valid, status : (R,) int; tripped : (R, m) bool
        Outputs.
    """
    R, m = q0.shape
    B = s.shape[0]
    nb = gain.shape[0]
    P = coef.shape[3]
    p2 = m * (1 + n2)
    for r in range(R):
        k = r // B
        b = r % B
        q = q0[r].copy()
        v = v0[r].copy()
        x = np.empty((m, nb))
        xn = np.empty((m, nb))
        eta = np.empty(m)
        etad = np.empty(m)
        eta_prev = np.empty(m)
        eta_prev2 = np.empty(m)
        feat = np.empty(P)
        z = np.empty(p2)
        f = np.empty(m)
        f1 = np.empty(m)
        fprev = np.zeros(m)
        trip = np.zeros(m, dtype=np.bool_)
        n_valid[r] = nt
        status[r] = STATUS_COMPLETED
        for n in range(nt):
            for i in range(m):
                eta[i] = q[i] * s[b, i] / length
                etad[i] = v[i] * s[b, i] * inv_v[b]
            if n == 0:  # the flow at rest at eta_0
                for i in range(m):
                    eta_prev[i] = eta[i]
                    eta_prev2[i] = eta[i]
                    for a in range(nb):
                        x[i, a] = eta[i] * gain[a]
            else:  # x_n = Phi x_{n-1} + g0 eta_{n-1} + g1 eta_n
                for i in range(m):
                    for a in range(nb):
                        acc = 0.0
                        for c in range(nb):
                            acc += phi_x[b, a, c] * x[i, c]
                        xn[i, a] = acc + g0_x[b, a] * eta_prev[i] + g1_x[b, a] * eta[i]
                for i in range(m):
                    for a in range(nb):
                        x[i, a] = xn[i, a]
            # features [eta, eta', eta'', x, z_a z_b]
            p = 0
            for i in range(m):
                feat[p] = eta[i]
                p += 1
            if velocity:
                for i in range(m):
                    feat[p] = etad[i]
                    p += 1
            if acceleration:
                for i in range(m):
                    feat[p] = (eta[i] - 2.0 * eta_prev[i] + eta_prev2[i]) * inv_ds2[b]
                    p += 1
            for i in range(m):
                eta_prev2[i] = eta_prev[i]
                eta_prev[i] = eta[i]
            for i in range(m):
                for a in range(nb):
                    feat[p] = x[i, a]
                    p += 1
            if quadratic:
                for i in range(m):
                    z[i] = eta[i]
                for i in range(m):
                    for a in range(n2):
                        z[m + i * n2 + a] = x[i, a]
                for a in range(p2):
                    for c in range(a, p2):
                        feat[p] = z[a] * z[c]
                        p += 1
            for i in range(m):
                acc = 0.0
                for j in range(P):
                    acc += coef[k, b, i, j] * feat[j]
                f[i] = scale_f[b, i] * (icpt[k, b, i] + acc)
            st = _guard(q, f, lim[r], has_lim, trip)
            if st != STATUS_COMPLETED:
                status[r] = st
                n_valid[r] = n
                for i in range(m):
                    tripped[r, i] = trip[i]
                break
            _record(n, r, q, v, f, rec_q, rec_v, rec_f, out_q, out_v, out_f)
            if n == nt - 1:
                break
            _advance(n, r, phi_s[b], g0_s[b], g1_s[b], q, v, f, f1, fprev, hold_linear)


@njit(cache=True)
def _gelu(x):
    """Exact GELU ``x Phi(x) = x (1 + erf(x / sqrt 2)) / 2`` (torch's default)."""
    return 0.5 * x * (1.0 + math.erf(x * 0.7071067811865476))


@njit(cache=True, fastmath=_FASTMATH)
def march_neural(
    phi_s, g0_s, g1_s, q0, v0, lim, has_lim, s, length, inv_v, scale_f,
    in_scale, lag_i, lag_f, nbuf,
    conv_w, conv_b, fc1_w, fc1_b, fc2_w, fc2_b, head_w, head_b,
    film, skip, has_skip, lag_basis, static, coeff_mean, static_scale, coeff_scale,
    hold_linear, nt, rec_q, rec_v, rec_f, out_q, out_v, out_f, n_valid, status, tripped,
):
    """Fused coupled march with the neural GAF model (:class:`rom.neural.NeuralGAF`), float64.

    Per row and step: the scaled input ``u = [eta / eta_scale, eta' / eta_dot_scale]``
    enters a ring buffer (at rest, ``[eta_0, 0]``, before the start); the lag window
    ``w_{c,j} = (1 - f_j) u_{n - i_j, c} + f_j u_{n - i_j - 1, c}`` feeds the network
    of member k: strided convolution + GELU, two FiLM-modulated GELU layers
    ``h = gelu((W h + b) (1 + gamma) + beta)``, linear head, plus the hypernetwork
    skip ``W(h_c) (w Phi_lag)`` (folded per row into one weight on the window);
    ``C = mu + sigma_st b(c) + sigma_dyn dyn``. The condition-dependent parts
    (FiLM ``film`` (K, B, 4H) = (gamma_1, beta_1, gamma_2, beta_2), skip weights
    ``skip`` (K, B, m, 2m nb), static head ``static`` (K, B, m)) are computed once
    per condition by the caller.

    The window is kept as convolution patches ``win[p, c, kk] = w_{c, p ks + kk}``
    so that every layer is a set of contiguous dot products: ``conv_w`` (K, C,
    2m ks) (torch's (C, 2m, ks) flattened), ``fc1_w`` (K, H, C Lo) (input
    ``c Lo + p``, torch's flatten), ``fc2_w`` (K, H, H), ``head_w`` (K, m, H);
    ``lag_i``, ``lag_f`` (B, W); ``lag_basis`` (W, nb). The other arguments are
    those of :func:`march_volterra`.
    """
    R, m = q0.shape
    B = s.shape[0]
    n_in = 2 * m
    W = lag_i.shape[1]
    Cc = conv_w.shape[1]
    ks = conv_w.shape[2] // n_in
    Lo = W // ks
    P = n_in * ks  # patch length
    H = fc1_w.shape[1]
    nb = lag_basis.shape[1]
    for r in range(R):
        k = r // B
        b = r % B
        q = q0[r].copy()
        v = v0[r].copy()
        # per-row work arrays (allocated once per row, reused every step)
        buf = np.empty((nbuf, n_in))
        win = np.empty(Lo * P)  # patches: (p, c, kk) -> p P + c ks + kk
        zc = np.empty(Cc * Lo)
        h1 = np.empty(H)
        h2 = np.empty(H)
        f = np.empty(m)
        f1 = np.empty(m)
        fprev = np.zeros(m)
        trip = np.zeros(m, dtype=np.bool_)
        # skip weight on the window patches: wsk[i, (p, c, kk)] = sum_a skip[i, c nb + a] Phi_lag[p ks + kk, a]
        wsk = np.zeros((m, Lo * P))
        if has_skip:
            for i in range(m):
                for p in range(Lo):
                    for c in range(n_in):
                        for kk in range(ks):
                            acc = 0.0
                            for a in range(nb):
                                acc += skip[k, b, i, c * nb + a] * lag_basis[p * ks + kk, a]
                            wsk[i, p * P + c * ks + kk] = acc
        n_valid[r] = nt
        status[r] = STATUS_COMPLETED
        for n in range(nt):
            j = n % nbuf
            for i in range(m):
                eta = q[i] * s[b, i] / length
                etad = v[i] * s[b, i] * inv_v[b]
                if n == 0:  # at rest at eta_0 before the start
                    rest = eta / in_scale[i]
                    for jj in range(nbuf):
                        buf[jj, i] = rest
                        buf[jj, m + i] = 0.0
                buf[j, i] = eta / in_scale[i]
                buf[j, m + i] = etad / in_scale[m + i]
            for l in range(W):
                j0 = (n - lag_i[b, l]) % nbuf
                j1 = (n - lag_i[b, l] - 1) % nbuf
                fl = lag_f[b, l]
                base = (l // ks) * P + l % ks
                for c in range(n_in):
                    win[base + c * ks] = buf[j0, c] * (1.0 - fl) + buf[j1, c] * fl
            # strided convolution + GELU, flattened channel-major (index c Lo + p)
            for c in range(Cc):
                for p in range(Lo):
                    acc = 0.0
                    for e in range(P):
                        acc += conv_w[k, c, e] * win[p * P + e]
                    zc[c * Lo + p] = _gelu(acc + conv_b[k, c])
            # FiLM-modulated MLP
            for a in range(H):
                acc = 0.0
                for e in range(Cc * Lo):
                    acc += fc1_w[k, a, e] * zc[e]
                h1[a] = _gelu((acc + fc1_b[k, a]) * (1.0 + film[k, b, a]) + film[k, b, H + a])
            for a in range(H):
                acc = 0.0
                for e in range(H):
                    acc += fc2_w[k, a, e] * h1[e]
                h2[a] = _gelu((acc + fc2_b[k, a]) * (1.0 + film[k, b, 2 * H + a])
                              + film[k, b, 3 * H + a])
            # head + hypernetwork skip
            for i in range(m):
                dyn = 0.0
                for a in range(H):
                    dyn += head_w[k, i, a] * h2[a]
                dyn += head_b[k, i]
                if has_skip:
                    acc = 0.0
                    for e in range(Lo * P):
                        acc += wsk[i, e] * win[e]
                    dyn += acc
                f[i] = scale_f[b, i] * (coeff_mean[i] + static_scale[i] * static[k, b, i]
                                        + coeff_scale[i] * dyn)
            st = _guard(q, f, lim[r], has_lim, trip)
            if st != STATUS_COMPLETED:
                status[r] = st
                n_valid[r] = n
                for i in range(m):
                    tripped[r, i] = trip[i]
                break
            _record(n, r, q, v, f, rec_q, rec_v, rec_f, out_q, out_v, out_f)
            if n == nt - 1:
                break
            _advance(n, r, phi_s[b], g0_s[b], g1_s[b], q, v, f, f1, fprev, hold_linear)
