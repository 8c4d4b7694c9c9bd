"""Numba kernels of the decay-rate analysis (small, pure, arrays in / out).

Each kernel is the compiled form of one step of :func:`fsi_core.analysis.decay_rate`
(see that module's docstring for the method). They replace generic SciPy calls
whose set-up cost dominated the analysis of a short record (``find_peaks``,
``savgol_filter``, ``periodogram``, ``minimize_scalar``, per-cycle ``lstsq``);
the arithmetic is the same up to round-off, and every kernel loops over one
signal in a fixed order, so a signal gives bit-identical results whether it is
analysed alone or in a batch.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "linear_detrend",
    "quadratic_detrend",
    "dft_power",
    "refine_peak",
    "band_fractions",
    "savgol_interp",
    "local_maxima",
    "select_by_distance",
    "alternating_extrema",
    "sample_extrema",
    "cycle_amplitudes",
    "running_mean",
    "median_abs_deviation",
    "longest_run",
    "half_cycle_steps",
    "ols_hac",
    "lsq_slope",
    "max_abs_and_ptp",
    "is_uniform",
    "convolve_valid",
    "analyse_cycles",
]


@njit(cache=True)
def linear_detrend(x, out):
    """``out = x - (a + b i)``, the least-squares line over the sample index ``i``.

    Centred normal equations: ``b = sum (i - ibar)(x - xbar) / sum (i - ibar)^2``
    (as ``scipy.signal.detrend(type="linear")``, up to round-off).
    """
    n = x.shape[0]
    ibar = 0.5 * (n - 1)
    xbar = 0.0
    for i in range(n):
        xbar += x[i]
    xbar /= n
    sxy = 0.0
    sxx = 0.0
    for i in range(n):
        d = i - ibar
        sxy += d * (x[i] - xbar)
        sxx += d * d
    b = sxy / sxx if sxx > 0.0 else 0.0
    for i in range(n):
        out[i] = x[i] - (xbar + b * (i - ibar))


@njit(cache=True)
def quadratic_detrend(sc, x, out):
    """``out = x - p(sc)``, ``p`` the least-squares parabola in the abscissa ``sc``.

    Solves the 3x3 normal equations of the basis ``(1, u, u^2 - <u^2>)``,
    ``u = sc - <sc>`` (nearly orthogonal for a uniform ``sc``, so well
    conditioned), by Gaussian elimination with partial pivoting: the same fit
    as ``np.polyfit(sc, x, 2)``, up to round-off.
    """
    n = x.shape[0]
    sbar = 0.0
    for i in range(n):
        sbar += sc[i]
    sbar /= n
    u2bar = 0.0
    for i in range(n):
        u = sc[i] - sbar
        u2bar += u * u
    u2bar /= n
    G = np.zeros((3, 3))
    r = np.zeros(3)
    for i in range(n):
        u = sc[i] - sbar
        b0 = 1.0
        b1 = u
        b2 = u * u - u2bar
        G[0, 0] += b0 * b0
        G[0, 1] += b0 * b1
        G[0, 2] += b0 * b2
        G[1, 1] += b1 * b1
        G[1, 2] += b1 * b2
        G[2, 2] += b2 * b2
        r[0] += b0 * x[i]
        r[1] += b1 * x[i]
        r[2] += b2 * x[i]
    G[1, 0] = G[0, 1]
    G[2, 0] = G[0, 2]
    G[2, 1] = G[1, 2]
    c = _solve_small(G, r)
    for i in range(n):
        u = sc[i] - sbar
        out[i] = x[i] - (c[0] + c[1] * u + c[2] * (u * u - u2bar))


@njit(cache=True)
def _solve_small(A, b):
    """Solve a small dense system by Gaussian elimination with partial pivoting (copies)."""
    n = b.shape[0]
    M = A.copy()
    y = b.copy()
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(M[i, k]) > abs(M[p, k]):
                p = i
        if p != k:
            for j in range(n):
                tmp = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = tmp
            tmp = y[k]
            y[k] = y[p]
            y[p] = tmp
        piv = M[k, k]
        if piv == 0.0:
            continue
        for i in range(k + 1, n):
            f = M[i, k] / piv
            for j in range(k, n):
                M[i, j] -= f * M[k, j]
            y[i] -= f * y[k]
    out = np.zeros(n)
    for k in range(n - 1, -1, -1):
        acc = y[k]
        for j in range(k + 1, n):
            acc -= M[k, j] * out[j]
        out[k] = acc / M[k, k] if M[k, k] != 0.0 else 0.0
    return out


#: Samples between exact evaluations of the phase in :func:`dft_power`.
PHASE_ANCHOR = 32


@njit(cache=True)
def dft_power(tt, wx, freq, uniform):
    """``|sum_n wx_n exp(-2 pi i freq tt_n)|^2``: the windowed DTFT power at one frequency.

    On a uniform grid (``uniform``) the phasor is advanced by one complex
    multiplication per sample, ``e^{-i w t_{n+1}} = e^{-i w t_n} e^{-i w h}``,
    and recomputed exactly every :data:`PHASE_ANCHOR` samples, so its phase
    error stays at round-off (~1e-13 rad) at 1/16 of the trigonometric cost;
    otherwise every phase is evaluated exactly.
    """
    n = tt.shape[0]
    w = -2.0 * math.pi * freq
    zr = 0.0
    zi = 0.0
    if not uniform or n < 2:
        for i in range(n):
            th = w * tt[i]
            zr += math.cos(th) * wx[i]
            zi += math.sin(th) * wx[i]
        return zr * zr + zi * zi
    h = (tt[n - 1] - tt[0]) / (n - 1)
    cs = math.cos(w * h)
    sn = math.sin(w * h)
    for a in range(0, n, PHASE_ANCHOR):
        th = w * tt[a]
        cr = math.cos(th)
        ci = math.sin(th)
        for i in range(a, min(a + PHASE_ANCHOR, n)):
            zr += cr * wx[i]
            zi += ci * wx[i]
            cr, ci = cr * cs - ci * sn, cr * sn + ci * cs
    return zr * zr + zi * zi


@njit(cache=True)
def refine_peak(tt, wx, a, b, xatol, maxiter, uniform):
    """Frequency in [a, b] maximising :func:`dft_power`: bounded Brent search.

    A line-by-line port of SciPy's ``minimize_scalar(method="bounded")``
    (Brent 1973, ch. 5: golden section with parabolic interpolation), so the
    iterates are SciPy's up to the round-off of the power evaluation
    (``uniform``: see :func:`dft_power`).
    """
    sqrt_eps = math.sqrt(2.2e-16)
    golden_mean = 0.5 * (3.0 - math.sqrt(5.0))
    fulc = a + golden_mean * (b - a)
    nfc = fulc
    xf = fulc
    rat = 0.0
    e = 0.0
    x = xf
    fx = -dft_power(tt, wx, x, uniform)
    num = 1
    ffulc = fx
    fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = sqrt_eps * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # parabolic fit through the three best points
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if (abs(p) < abs(0.5 * q * r)) and (p > q * (a - xf)) and (p < q * (b - xf)):
                rat = (p + 0.0) / q
                x = xf + rat
                if ((x - a) < tol2) or ((b - x) < tol2):
                    si = np.sign(xm - xf) + (1.0 if (xm - xf) == 0 else 0.0)
                    rat = tol1 * si
            else:
                golden = True
        if golden:  # golden-section step
            if xf >= xm:
                e = a - xf
            else:
                e = b - xf
            rat = golden_mean * e
        si = np.sign(rat) + (1.0 if rat == 0 else 0.0)
        x = xf + si * max(abs(rat), tol1)
        fu = -dft_power(tt, wx, x, uniform)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if (fu <= fnfc) or (nfc == xf):
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif (fu <= ffulc) or (fulc == xf) or (fulc == nfc):
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = sqrt_eps * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxiter:
            break
    return xf


@njit(cache=True)
def band_fractions(power, f, n_samples, f0, ratio, lo, hi):
    """Fractions of a one-sided periodogram's power within [f0 / ratio, f0 ratio].

    ``power`` is ``|rfft(w x)|^2`` of ``n_samples`` samples at the frequencies
    ``f`` (the density scaling of ``scipy.signal.periodogram`` cancels in the
    ratios; its one-sided doubling of every bin but DC and, for an even
    length, Nyquist is applied here). Returns the fraction relative to all the
    power above 0 Hz and relative to the power above 0 Hz in [lo, hi] (NaN
    bounds: unbounded); 0 where the reference power is 0.
    """
    nb = power.shape[0]
    last_single = n_samples % 2 == 0  # the Nyquist bin is not doubled
    tot_all = 0.0
    tot_band = 0.0
    near = 0.0
    flo = f0 / ratio
    fhi = f0 * ratio
    for k in range(nb):
        p = power[k]
        if k > 0 and not (k == nb - 1 and last_single):
            p *= 2.0
        if f[k] > 0.0:
            tot_all += p
            if (math.isnan(lo) or f[k] >= lo) and (math.isnan(hi) or f[k] <= hi):
                tot_band += p
        if f[k] >= flo and f[k] <= fhi:
            near += p
    a = near / tot_all if tot_all != 0.0 else 0.0
    b = near / tot_band if tot_band != 0.0 else 0.0
    return a, b


@njit(cache=True)
def savgol_interp(x, coeffs, left, right, out):
    """Savitzky-Golay smoothing, ``mode="interp"`` (as ``scipy.signal.savgol_filter``).

    Interior: ``out_i = sum_j c_j x_{i + j - h}`` (symmetric smoothing
    weights, ``h = len(c) // 2``); the first and last ``h`` samples are the
    values of the polynomial fitted to the first / last window, applied as
    the precomputed projections ``left``, ``right`` (h, window).
    """
    n = x.shape[0]
    w = coeffs.shape[0]
    h = w // 2
    for i in range(h, n - h):
        acc = 0.0
        for j in range(w):
            acc += coeffs[j] * x[i + j - h]
        out[i] = acc
    for i in range(h):
        acc = 0.0
        acc2 = 0.0
        for j in range(w):
            acc += left[i, j] * x[j]
            acc2 += right[i, j] * x[n - w + j]
        out[i] = acc
        out[n - h + i] = acc2


@njit(cache=True)
def local_maxima(x):
    """Indices of the local maxima of ``x`` (plateaus: their midpoint), as SciPy's
    ``_local_maxima_1d`` (the first stage of ``find_peaks``)."""
    n = x.shape[0]
    mid = np.empty(max(n // 2, 1), dtype=np.int64)
    m = 0
    i = 1
    i_max = n - 1
    while i < i_max:
        if x[i - 1] < x[i]:
            i_ahead = i + 1
            while i_ahead < i_max and x[i_ahead] == x[i]:
                i_ahead += 1
            if x[i_ahead] < x[i]:
                mid[m] = (i + i_ahead - 1) // 2
                m += 1
                i = i_ahead
        i += 1
    return mid[:m]


@njit(cache=True)
def select_by_distance(peaks, order, distance):
    """Keep-mask of ``find_peaks(distance=...)``: the highest peaks first, each
    removing its neighbours closer than ``distance`` samples (SciPy's
    ``_select_by_peak_distance``; ``order`` is ``argsort`` of the peak heights)."""
    n = peaks.shape[0]
    d = int(math.ceil(distance))
    keep = np.ones(n, dtype=np.bool_)
    for i in range(n - 1, -1, -1):
        j = order[i]
        if not keep[j]:
            continue
        k = j - 1
        while 0 <= k and peaks[j] - peaks[k] < d:
            keep[k] = False
            k -= 1
        k = j + 1
        while k < n and peaks[k] - peaks[j] < d:
            keep[k] = False
            k += 1
    return keep


@njit(cache=True)
def alternating_extrema(xs, idx, sgn, dt):
    """Sub-sample extrema (time, value) from sorted sample extrema, made alternating.

    Parabola through three samples: vertex offset ``o = (y_- - y_+) / (2 (y_- - 2 y_0 + y_+))``
    (clipped to half a sample), value ``y_0 - (y_- - y_+) o / 4``. Of two
    same-sign neighbours the larger excursion is kept. Returns
    ``(times, values, signs)`` of the kept extrema.
    """
    n = idx.shape[0]
    tpk = np.empty(n)
    val = np.empty(n)
    for j in range(n):
        i = idx[j]
        ym = xs[i - 1]
        y0 = xs[i]
        yp = xs[i + 1]
        den = ym - 2.0 * y0 + yp
        off = 0.5 * (ym - yp) / den if den != 0.0 else 0.0
        if off < -0.5:
            off = -0.5
        elif off > 0.5:
            off = 0.5
        val[j] = y0 - 0.25 * (ym - yp) * off
        tpk[j] = (i + off) * dt
    keep = np.empty(n, dtype=np.int64)
    nk = 0
    for j in range(n):
        if nk > 0 and sgn[keep[nk - 1]] == sgn[j]:
            if sgn[j] * val[j] > sgn[keep[nk - 1]] * val[keep[nk - 1]]:
                keep[nk - 1] = j
        else:
            keep[nk] = j
            nk += 1
    to = np.empty(nk)
    vo = np.empty(nk)
    so = np.empty(nk)
    for j in range(nk):
        to[j] = tpk[keep[j]]
        vo[j] = val[keep[j]]
        so[j] = sgn[keep[j]]
    return to, vo, so


@njit(cache=True)
def cycle_amplitudes(t, x, centres, omega, period, uniform, amp, se):
    """Amplitude and its standard error per one-period window centred at ``centres``.

    In each window, least squares of ``x ~ c0 + c1 s + a cos(omega s) + b sin(omega s)``,
    ``s = t - t_j``, by Householder QR (``B = Q R``): ``(a, b)`` from
    ``R c = Q^T x``, the residual variance ``s2 = |x - B c|^2 / (n - 4)`` and
    ``cov(a, b) = s2 (R^T R)^{-1}``; amplitude ``sqrt(a^2 + b^2 - var a - var b)``
    (first-order Rician bias removed; 0 if negative), standard error
    ``sqrt((var a + var b) / 2)``. Same estimator as ``np.linalg.lstsq`` per
    window (up to round-off). On a ``uniform`` grid the cosine and sine
    columns are generated by rotation (see :func:`dft_power`).
    """
    nc = centres.shape[0]
    nt = t.shape[0]
    h = (t[nt - 1] - t[0]) / (nt - 1) if nt > 1 else 0.0
    cs = math.cos(omega * h)
    sn = math.sin(omega * h)
    cap = 8
    B = np.empty((cap, 4))
    orig = np.empty((cap, 4))
    y = np.empty(cap)
    yo = np.empty(cap)
    coef = np.zeros(4)
    Rinv = np.zeros((4, 4))
    for j in range(nc):
        tj = centres[j]
        i0 = np.searchsorted(t, tj - 0.5 * period)
        i1 = np.searchsorted(t, tj + 0.5 * period)
        m = i1 - i0
        if m > cap:  # grow the work arrays (rarely: the windows have one length)
            cap = m
            B = np.empty((cap, 4))
            orig = np.empty((cap, 4))
            y = np.empty(cap)
            yo = np.empty(cap)
        cr = 0.0
        ci = 0.0
        for i in range(m):
            s = t[i0 + i] - tj
            if not uniform or i % PHASE_ANCHOR == 0:
                cr = math.cos(omega * s)
                ci = math.sin(omega * s)
            B[i, 0] = 1.0
            B[i, 1] = s
            B[i, 2] = cr
            B[i, 3] = ci
            cr, ci = cr * cs - ci * sn, ci * cs + cr * sn
            y[i] = x[i0 + i]
            for c in range(4):
                orig[i, c] = B[i, c]
            yo[i] = y[i]
        # Householder QR of B, applied to y
        for k in range(4):
            nrm = 0.0
            for i in range(k, m):
                nrm += B[i, k] * B[i, k]
            nrm = math.sqrt(nrm)
            if nrm == 0.0:
                continue
            alpha = -nrm if B[k, k] >= 0.0 else nrm
            v0 = B[k, k] - alpha
            vnorm2 = v0 * v0
            for i in range(k + 1, m):
                vnorm2 += B[i, k] * B[i, k]
            if vnorm2 == 0.0:
                continue
            # apply H = I - 2 v v^T / |v|^2 to the remaining columns and y
            for c in range(k + 1, 4):
                dot = v0 * B[k, c]
                for i in range(k + 1, m):
                    dot += B[i, k] * B[i, c]
                g = 2.0 * dot / vnorm2
                B[k, c] -= g * v0
                for i in range(k + 1, m):
                    B[i, c] -= g * B[i, k]
            dot = v0 * y[k]
            for i in range(k + 1, m):
                dot += B[i, k] * y[i]
            g = 2.0 * dot / vnorm2
            y[k] -= g * v0
            for i in range(k + 1, m):
                y[i] -= g * B[i, k]
            B[k, k] = alpha
        # back substitution R c = (Q^T y)[:4]
        for k in range(3, -1, -1):
            acc = y[k]
            for c in range(k + 1, 4):
                acc -= B[k, c] * coef[c]
            coef[k] = acc / B[k, k]
        # residual |y - B c|^2 on the original system
        res = 0.0
        for i in range(m):
            r = yo[i] - (orig[i, 0] * coef[0] + orig[i, 1] * coef[1]
                         + orig[i, 2] * coef[2] + orig[i, 3] * coef[3])
            res += r * r
        s2 = res / (m - 4) if m > 4 else 0.0
        # (R^T R)^{-1} = R^{-1} R^{-T}: its diagonal entries 2, 3 are row norms of R^{-1}
        for k in range(4):
            for c in range(4):
                Rinv[k, c] = 0.0
            Rinv[k, k] = 1.0 / B[k, k]
        for k in range(3, -1, -1):
            for c in range(k + 1, 4):
                acc = 0.0
                for l in range(k + 1, c + 1):
                    acc += B[k, l] * Rinv[l, c]
                Rinv[k, c] = -acc / B[k, k]
        var = 0.0
        for r_ in range(2, 4):
            for c in range(r_, 4):
                var += Rinv[r_, c] * Rinv[r_, c]
        var *= s2
        rho2 = coef[2] * coef[2] + coef[3] * coef[3] - var
        amp[j] = math.sqrt(rho2) if rho2 > 0.0 else 0.0
        se[j] = math.sqrt(0.5 * var)


@njit(cache=True)
def _interp_from(x, xp, fp, j):
    """``np.interp(x, xp, fp)`` for ``x`` in [xp[0], xp[-1]], searching upwards from index ``j``
    (increasing queries). Same bracket and formula as NumPy. Returns (value, bracket)."""
    n = xp.shape[0]
    while j < n - 1 and xp[j + 1] <= x:
        j += 1
    if j >= n - 1:
        return fp[n - 1], j
    if xp[j] == x:
        return fp[j], j
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j], j


@njit(cache=True)
def running_mean(t, x, period):
    """Centred one-period running mean where the window fits.

    ``m(t_c) = (I(t_c + T/2) - I(t_c - T/2)) / T`` with ``I`` the cumulative
    trapezoidal integral of ``x`` (``scipy.integrate.cumulative_trapezoid``)
    interpolated linearly between samples (``np.interp``), for
    ``t_0 + T/2 <= t_c <= t_end - T/2``. Returns ``(i0, i1, mean)``: the
    centres are ``t[i0:i1]``.
    """
    n = t.shape[0]
    integral = np.empty(n)
    integral[0] = 0.0
    acc = 0.0
    for i in range(n - 1):
        acc += (t[i + 1] - t[i]) * (x[i + 1] + x[i]) / 2.0
        integral[i + 1] = acc
    lo = t[0] + 0.5 * period
    hi = t[n - 1] - 0.5 * period
    i0 = 0
    while i0 < n and t[i0] < lo:
        i0 += 1
    i1 = i0
    while i1 < n and t[i1] <= hi:
        i1 += 1
    mean = np.empty(i1 - i0)
    ja = 0
    jb = 0
    for i in range(i0, i1):
        tc = t[i]
        va, ja = _interp_from(tc + 0.5 * period, t, integral, ja)
        vb, jb = _interp_from(tc - 0.5 * period, t, integral, jb)
        mean[i - i0] = (va - vb) / period
    return i0, i1, mean


@njit(cache=True)
def median_abs_deviation(r):
    """``median(|r - median(r)|)`` (unscaled)."""
    med = np.median(r)
    return np.median(np.abs(r - med))


@njit(cache=True)
def longest_run(mask):
    """``(start, stop)`` of the longest run of True (the first of equal runs); (0, 0) if none."""
    best_a = 0
    best_b = 0
    a = -1
    n = mask.shape[0]
    for i in range(n + 1):
        on = i < n and mask[i]
        if on and a < 0:
            a = i
        elif not on and a >= 0:
            if i - a > best_b - best_a:
                best_a = a
                best_b = i
            a = -1
    return best_a, best_b


@njit(cache=True)
def half_cycle_steps(tpk, half_period):
    """Half cycles between consecutive extrema and how many spacings are irregular.

    ``g_j = (t_{j+1} - t_j) / (T/2)``, ``n_j = max(1, rint(g_j))``; a spacing
    is irregular when ``|g_j - n_j| > 0.35`` or ``n_j`` is even (alternating
    extrema are an odd number of half cycles apart). Returns the cumulative
    half-cycle index ``k`` (len(tpk),) and the irregular count.
    """
    n = tpk.shape[0]
    k = np.zeros(n, dtype=np.int64)
    bad = 0
    for j in range(n - 1):
        g = (tpk[j + 1] - tpk[j]) / half_period
        s = max(1.0, np.rint(g))
        if abs(g - s) > 0.35 or int(s) % 2 == 0:
            bad += 1
        k[j + 1] = k[j] + int(s)
    return k, bad


@njit(cache=True)
def line_fit(x, y):
    """Least-squares line ``y = c + b x`` by centred sums; returns ``(b, c, xbar, sxx)``."""
    n = x.shape[0]
    xbar = 0.0
    ybar = 0.0
    for i in range(n):
        xbar += x[i]
        ybar += y[i]
    xbar /= n
    ybar /= n
    sxx = 0.0
    sxy = 0.0
    for i in range(n):
        sxx += (x[i] - xbar) * (x[i] - xbar)
        sxy += (x[i] - xbar) * (y[i] - ybar)
    b = sxy / sxx
    return b, ybar - b * xbar, xbar, sxx


@njit(cache=True)
def ols_hac(x, y, lags):
    """Least-squares line ``y = c + b x`` with a Newey-West (1987) standard error of ``b``.

    Bartlett weights ``1 - l / (lags + 1)``, small-sample factor ``n / (n - 2)``;
    the long-run variance is not allowed below the White (lag-0) one.
    Returns ``(b, c, se_b, rms residual)``.
    """
    n = x.shape[0]
    b, c, xbar, sxx = line_fit(x, y)
    u = np.empty(n)
    ss = 0.0
    for i in range(n):
        e = y[i] - (c + b * x[i])
        ss += e * e
        u[i] = (x[i] - xbar) * e  # score of the slope
    s0 = 0.0
    for i in range(n):
        s0 += u[i] * u[i]
    s = s0
    for lag in range(1, min(lags, n - 1) + 1):
        acc = 0.0
        for i in range(lag, n):
            acc += u[i] * u[i - lag]
        s += 2.0 * (1.0 - lag / (lags + 1.0)) * acc
    var = max(s, s0) / sxx**2 * n / max(n - 2, 1)
    return b, c, math.sqrt(var), math.sqrt(ss / n)


@njit(cache=True)
def lsq_slope(x, y):
    """Least-squares slope of ``y`` over ``x`` (centred sums)."""
    return line_fit(x, y)[0]


@njit(cache=True)
def max_abs_and_ptp(x):
    """``(max |x|, max x - min x)``."""
    mx = -np.inf
    mn = np.inf
    ma = 0.0
    for v in x:
        if v > mx:
            mx = v
        if v < mn:
            mn = v
        if abs(v) > ma:
            ma = abs(v)
    return ma, mx - mn


@njit(cache=True)
def is_uniform(tt):
    """True when ``tt_n = tt_0 + n h`` to round-off: ``|tt_n - tt_0 - n h| <= 8 eps (|tt_0| + |tt_end|)``,
    ``h = (tt_end - tt_0) / (n - 1)`` (a grid built as ``t0 + arange(n) * h``)."""
    n = tt.shape[0]
    if n < 2:
        return True
    h = (tt[n - 1] - tt[0]) / (n - 1)
    tol = 8.0 * 2.220446049250313e-16 * (abs(tt[0]) + abs(tt[n - 1]))
    for i in range(n):
        if abs(tt[i] - tt[0] - i * h) > tol:
            return False
    return True


@njit(cache=True)
def convolve_valid(x, taps):
    """``np.convolve(x, taps, mode="valid")``: ``y_i = sum_j taps_j x_{i + L - 1 - j}``."""
    n = x.shape[0]
    L = taps.shape[0]
    out = np.empty(n - L + 1)
    for i in range(n - L + 1):
        acc = 0.0
        for j in range(L):
            acc += taps[j] * x[i + L - 1 - j]
        out[i] = acc
    return out


@njit(cache=True)
def sample_extrema(xs, distance, dt):
    """Extrema of ``xs`` as ``scipy.signal.find_peaks(+-xs, distance=...)``, then
    :func:`alternating_extrema`: ``(times, values, signs)``.

    Peak priorities are ordered by a stable sort (SciPy uses NumPy's default
    sort; the two differ only for exactly equal heights closer than
    ``distance``).
    """
    imax = local_maxima(xs)
    imax = imax[select_by_distance(imax, np.argsort(xs[imax], kind="mergesort"), distance)]
    neg = -xs
    imin = local_maxima(neg)
    imin = imin[select_by_distance(imin, np.argsort(neg[imin], kind="mergesort"), distance)]
    n = imax.shape[0] + imin.shape[0]
    idx = np.empty(n, dtype=np.int64)
    sgn = np.empty(n)
    a = 0
    b = 0
    for j in range(n):  # merge the two sorted index lists
        if b >= imin.shape[0] or (a < imax.shape[0] and imax[a] < imin[b]):
            idx[j] = imax[a]
            sgn[j] = 1.0
            a += 1
        else:
            idx[j] = imin[b]
            sgn[j] = -1.0
            b += 1
    return alternating_extrema(xs, idx, sgn, dt)


#: Return codes of :func:`analyse_cycles` (0: success).
CYCLES_OK = 0
CYCLES_SMOOTHING_WINDOW = 1
CYCLES_FILTER_EDGES = 2
CYCLES_FEW_EXTREMA = 3
CYCLES_NOISE_EXTREMA = 4
CYCLES_IRREGULAR = 5
CYCLES_NOISE_AMPLITUDES = 6
CYCLES_TOO_FEW_CYCLES = 7
CYCLES_NOT_EXPONENTIAL = 8


@njit(cache=True)
def analyse_cycles(tw, xw, f0, dt, taps, win, sg_coeffs, sg_left, sg_right, h0, distance,
                   snr_min, min_cycles, detect_snr, max_scatter):
    """Steps 1-5 of :func:`fsi_core.analysis.decay_rate` once ``f0`` is known.

    Running mean over one period (offset), the optional band-pass ``taps``
    ('valid' part), Savitzky-Golay smoothing (window ``win``, weights and edge
    projections given), noise level from the median absolute deviation of
    the residual, alternating extrema (``distance`` samples apart) above
    ``detect_snr`` noise levels, odd half-cycle spacings, per-cycle
    least-squares amplitudes above ``snr_min`` standard errors, and the HAC
    fit of ln A over the cycle index.

    Returns ``(code, diag, res, offset, peaks)``: ``code`` one of the
    ``CYCLES_*`` constants (the failed check; ``diag`` holds the numbers its
    message quotes), ``res = (delta, stderr, n_cycles, window start, window
    end, frequency)`` and ``peaks`` (n, 2) ``(time, amplitude)`` on success.
    """
    diag = np.zeros(2)
    res = np.full(6, np.nan)
    empty = np.zeros((0, 2))
    period = 1.0 / f0
    # 1. offset and drift: one-period running mean (LTI: keeps the e^{st} shape)
    i0, i1, mean = running_mean(tw, xw, period)
    offset = np.mean(mean)
    # 1b. band-pass isolation of the dominant mode ('valid' part: exactly LTI)
    if taps.shape[0] > 0:
        xw = convolve_valid(xw, taps)
        half = taps.shape[0] // 2
        tw = tw[half:half + xw.shape[0]]
        i0, i1, mean = running_mean(tw, xw, period)
    nx = i1 - i0
    xo = np.empty(nx)
    for i in range(nx):
        xo[i] = xw[i0 + i] - mean[i]
    # 2. Savitzky-Golay smoothing over about a quarter period
    if win >= nx:
        return CYCLES_SMOOTHING_WINDOW, diag, res, offset, empty
    xs = np.empty(nx)
    savgol_interp(xo, sg_coeffs, sg_left, sg_right, xs)
    resid = xo - xs
    sigma = 1.4826 * median_abs_deviation(resid) / math.sqrt(max(1.0 - h0, 1e-12))
    sigma_smooth = sigma * math.sqrt(h0)
    edge = win // 2 + 1
    if nx > 2 * edge + 3:
        core = xs[edge:nx - edge]
        t_core0 = tw[i0 + edge]
    else:
        core = xs[:0]
        t_core0 = tw[i0]
    if core.shape[0] < 3:
        return CYCLES_FILTER_EDGES, diag, res, offset, empty
    # 3. extrema: alternating, 0.6 T apart, above the noise
    tpk, val, sgn = sample_extrema(core, distance, dt)
    for j in range(tpk.shape[0]):
        tpk[j] += t_core0
    if tpk.shape[0] < 5:
        diag[0] = tpk.shape[0]
        return CYCLES_FEW_EXTREMA, diag, res, offset, empty
    a, b = longest_run(sgn * val > detect_snr * sigma_smooth)
    if b - a < 5:
        diag[0] = b - a
        diag[1] = sigma_smooth
        return CYCLES_NOISE_EXTREMA, diag, res, offset, empty
    tpk = tpk[a:b]
    sgn = sgn[a:b]
    k, n_irr = half_cycle_steps(tpk, 0.5 * period)
    if n_irr / (tpk.shape[0] - 1) > 0.2:
        diag[0] = n_irr
        diag[1] = tpk.shape[0] - 1
        return CYCLES_IRREGULAR, diag, res, offset, empty
    # 4. amplitude per cycle: one-period least squares centred at each maximum
    nmax = 0
    for j in range(tpk.shape[0]):
        if sgn[j] > 0 and tpk[j] - 0.5 * period >= tw[0] and tpk[j] + 0.5 * period <= tw[-1]:
            nmax += 1
    tmax = np.empty(nmax)
    kmax = np.empty(nmax, dtype=np.int64)
    c = 0
    for j in range(tpk.shape[0]):
        if sgn[j] > 0 and tpk[j] - 0.5 * period >= tw[0] and tpk[j] + 0.5 * period <= tw[-1]:
            tmax[c] = tpk[j]
            kmax[c] = k[j]
            c += 1
    amp = np.empty(nmax)
    amp_se = np.empty(nmax)
    cycle_amplitudes(tw, xw, tmax, 2.0 * np.pi * f0, period, is_uniform(tw), amp, amp_se)
    a, b = longest_run(amp > snr_min * amp_se)
    if b - a < 4:
        diag[0] = b - a
        return CYCLES_NOISE_AMPLITUDES, diag, res, offset, empty
    cycles = kmax[a:b] / 2.0  # k counts half cycles
    n_cycles = cycles[-1] - cycles[0]
    if n_cycles < min_cycles:
        diag[0] = n_cycles
        return CYCLES_TOO_FEW_CYCLES, diag, res, offset, empty
    # 5. ln A_n = c + delta n (Eq. 23 fitted over all spikes), HAC standard error
    delta, _, se, scatter = ols_hac(cycles, np.log(amp[a:b]), 3)
    if scatter > max_scatter:
        diag[0] = scatter
        return CYCLES_NOT_EXPONENTIAL, diag, res, offset, empty
    peaks = np.empty((b - a, 2))
    for j in range(b - a):
        peaks[j, 0] = tmax[a + j]
        peaks[j, 1] = amp[a + j]
    # frequency: half period from the least-squares slope of the extremum times over k
    slope_t = lsq_slope(k.astype(np.float64), tpk)
    res[0] = delta
    res[1] = se
    res[2] = n_cycles
    res[3] = tmax[a] - 0.5 * period
    res[4] = tmax[b - 1] + 0.5 * period
    res[5] = 0.5 / slope_t
    return CYCLES_OK, diag, res, offset, peaks
