"""Numba kernels of the modal time integration (small, pure)."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def march_linear(phi, g0, g1, force, q0, v0, q, v):
    """March y_{n+1} = Phi y_n + G0 f_n + G1 f_{n+1} for independent 2x2 modes.

    Parameters (flattened over modes, n = number of modes incl. batch axes)
    ----------
    phi : (n, 2, 2)   transition matrix of one step
    g0, g1 : (n, 2)   force gains at the start and end of the step
    force : (nt, n)   generalized force at every time
    q0, v0 : (n,)     initial state
    q, v : (nt, n)    output; rows after a non-finite state are left untouched

    Returns the number of rows written (nt unless the state became non-finite).
    """
    nt, n = force.shape
    for j in range(n):
        q[0, j] = q0[j]
        v[0, j] = v0[j]
    for i in range(nt - 1):
        finite = True
        for j in range(n):
            qi = q[i, j]
            vi = v[i, j]
            fa = force[i, j]
            fb = force[i + 1, j]
            qn = phi[j, 0, 0] * qi + phi[j, 0, 1] * vi + g0[j, 0] * fa + g1[j, 0] * fb
            vn = phi[j, 1, 0] * qi + phi[j, 1, 1] * vi + g0[j, 1] * fa + g1[j, 1] * fb
            q[i + 1, j] = qn
            v[i + 1, j] = vn
            if not (math.isfinite(qn) and math.isfinite(vn)):
                finite = False
        if not finite:
            return i + 1
    return nt
