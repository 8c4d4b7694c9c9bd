"""Numba kernels of the ROM package (small, pure, array in / array out)."""

from __future__ import annotations

from numba import njit

__all__ = ["filter_sequence"]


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
