"""Closed-form and tabulated natural frequencies used to verify the shell model.

* Simply supported rectangular plate (Navier, exact for Kirchhoff plates):
  ``omega_mn = pi^2 (m^2/a^2 + n^2/b^2) sqrt(D / (rho t))``, D = E t^3 / (12 (1 - nu^2)).
* Cantilever (CFFF) square plate, nu = 0.3: frequency parameters
  ``lambda = omega a^2 sqrt(rho t / D)`` of Leissa, J. Sound Vib. 31 (1973)
  257-293, Table (C-F-F-F, a/b = 1): 3.4711, 8.5077, 21.285, 27.199, 30.955.
  (Leissa's 1969 monograph, NASA SP-160, lists the older Ritz upper bounds
  3.4917, 8.5246, 21.429, 27.331, 31.111.)
* Simply supported (shear-diaphragm) circular cylinder: the modes
  ``u = A cos(lam x) cos(n th)``, ``v = B sin(lam x) sin(n th)``,
  ``w = C sin(lam x) cos(n th)``, lam = m pi / L, solve the shell equations
  exactly, so the frequencies are the eigenvalues of the 3 x 3 stiffness of
  the strain energy evaluated on them (Soedel, *Vibrations of Shells and
  Plates*, 3rd ed., 2004, Sec. 5.x; Leissa, *Vibration of Shells*, NASA
  SP-288, 1973, Ch. 2). Strain-displacement relations (w outward, R radius):
  ``eps_x = u_x``, ``eps_th = (v_th + w)/R``, ``gam = v_x + u_th/R``,
  ``kap_x = -w_xx``, ``kap_th = (v_th - w_thth)/R^2`` and the twist
  ``kap_xth = -w_xth/R + 3 v_x/(4R) - u_th/(4R^2)`` (Sanders-Koiter) or
  ``-w_xth/R`` with ``kap_th = -w_thth/R^2`` (Donnell-Mushtari), energy
  density ``K (eps_x^2 + eps_th^2 + 2 nu eps_x eps_th + (1-nu)/2 gam^2) +
  D (kap_x^2 + kap_th^2 + 2 nu kap_x kap_th + 2 (1-nu) kap_xth^2)``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ss_plate_frequencies", "cantilever_square_plate_frequencies", "LEISSA_CFFF_SQUARE",
           "cylinder_ss_frequencies"]

#: Leissa (1973) frequency parameters omega a^2 sqrt(rho t / D) of the square CFFF plate, nu = 0.3.
LEISSA_CFFF_SQUARE = (3.4711, 8.5077, 21.285, 27.199, 30.955)


def _rigidity(E, nu, t):
    return E * t**3 / (12.0 * (1.0 - nu**2))


def ss_plate_frequencies(a, b, t, E, nu, rho, n_modes=6, max_index=12) -> np.ndarray:
    """Lowest ``n_modes`` natural frequencies [Hz] of the simply supported a x b plate (Navier)."""
    m, n = np.meshgrid(np.arange(1, max_index + 1), np.arange(1, max_index + 1))
    om = np.pi**2 * (m**2 / a**2 + n**2 / b**2) * np.sqrt(_rigidity(E, nu, t) / (rho * t))
    return np.sort(om.ravel())[:n_modes] / (2 * np.pi)


def cantilever_square_plate_frequencies(a, t, E, rho, nu=0.3) -> np.ndarray:
    """First five frequencies [Hz] of the square plate clamped on one edge (Leissa 1973, nu = 0.3 only)."""
    if abs(nu - 0.3) > 1e-12:
        raise ValueError(f"nu = {nu!r}: Leissa's tabulated CFFF values are for nu = 0.3")
    return np.asarray(LEISSA_CFFF_SQUARE) / a**2 * np.sqrt(_rigidity(E, nu, t) / (rho * t)) / (2 * np.pi)


def _cylinder_matrix(R, L, t, E, nu, m, n, theory):
    lam = m * np.pi / L
    K = E * t / (1 - nu**2)
    D = _rigidity(E, nu, t)
    # Strain amplitudes as linear forms in (A, B, C); each group shares one trig product.
    ex = np.array([-lam, 0.0, 0.0])
    eth = np.array([0.0, n / R, 1.0 / R])
    gam = np.array([-n / R, lam, 0.0])
    kx = np.array([0.0, 0.0, lam**2])
    if theory == "sanders":
        kth = np.array([0.0, n / R**2, n**2 / R**2])
        kxt = np.array([n / (4 * R**2), 3 * lam / (4 * R), n * lam / R])
    elif theory == "donnell":
        kth = np.array([0.0, 0.0, n**2 / R**2])
        kxt = np.array([0.0, 0.0, n * lam / R])
    else:
        raise ValueError(f"theory = {theory!r}: must be 'sanders' or 'donnell'")
    o = np.outer
    S = K * (o(ex, ex) + o(eth, eth) + nu * (o(ex, eth) + o(eth, ex)) + 0.5 * (1 - nu) * o(gam, gam)) \
        + D * (o(kx, kx) + o(kth, kth) + nu * (o(kx, kth) + o(kth, kx)) + 2 * (1 - nu) * o(kxt, kxt))
    return S


def cylinder_ss_frequencies(R, L, t, E, nu, rho, m, n, theory="sanders") -> np.ndarray:
    """The three natural frequencies [Hz] (ascending: flexural first) of mode (m, n) of the SS cylinder."""
    S = _cylinder_matrix(R, L, t, E, nu, m, n, theory)
    om2 = np.linalg.eigvalsh(S / (rho * t))
    return np.sqrt(np.maximum(om2, 0.0)) / (2 * np.pi)
