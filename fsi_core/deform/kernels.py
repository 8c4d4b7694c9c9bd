"""Numba kernels of the mesh deformation."""

from __future__ import annotations

from numba import njit, prange


@njit(cache=True, parallel=True)
def modal_superpose(x0, modes, q, out):
    """out = x0 + sum_i q_i D_i  (x0, out: flat (3 n_nodes,); modes: (n_modes, 3 n_nodes)).

    One multiply-add per mode and coordinate, parallel over coordinates.
    """
    n = x0.shape[0]
    m = q.shape[0]
    for k in prange(n):
        acc = x0[k]
        for i in range(m):
            acc += q[i] * modes[i, k]
        out[k] = acc


@njit(cache=True, parallel=True)
def spring_stiffness(edges, x, k_fac, out):
    """Eq. 20 of the paper: k_ij = k_fac / sqrt(|x_i - x_j|) for every edge."""
    ne = edges.shape[0]
    for e in prange(ne):
        i = edges[e, 0]
        j = edges[e, 1]
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        dz = x[i, 2] - x[j, 2]
        out[e] = k_fac / (dx * dx + dy * dy + dz * dz) ** 0.25
