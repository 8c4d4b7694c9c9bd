r"""Slow drift of the full-solver GAFs that the structure's motion does not explain.

A coarse full-solver run starts from a flow that is converged only partly
(the steady iterations of the separated flow stop at about 1.6-1.9 of the 3
orders asked for, ``summary["steady"]``) and then from a short frozen phase,
so its GAFs carry a slow start-up transient and wake wander on top of the
response to the motion. That part is not a function of :math:`\eta(s)`; a
model that tries to explain it from the motion fits spurious kernels (the
same multisine drives every forced run, so the spurious part even looks
consistent across conditions).

It is modelled as a nuisance term per run: a polynomial of low order ``p`` in
the run's normalised time, :math:`d_r(s) = \sum_{k=1}^{p} a_{rk} P_k(\tau)`,
:math:`\tau \in [-1, 1]`, whose columns are orthonormal and orthogonal to the
constant (discrete orthogonal polynomials, from a QR factorisation of the
Vandermonde matrix). It is identified jointly with the kernels and never
evaluated in a prediction (it does not extrapolate to another run). By the
Frisch-Waugh-Lovell theorem (e.g. Davidson & MacKinnon 2004, sec. 2.4),
joint least squares with unpenalised nuisance columns equals least squares
of the features and targets with the nuisance space projected out of both,
run by run: :func:`remove_drift`. Because the columns are orthogonal to the
constant, every run's mean is left as it is, so the static part stays the
run's settled mean level (corrected for the mean response to the motion).

The order is a hyper-parameter chosen by leave-one-condition-out
cross-validation (:class:`rom.volterra.VolterraGAF`); the cross-validation
score is evaluated on signals with the drift space of the largest candidate
order projected out (:func:`remove_drift` on prediction and truth alike), so
that every candidate is scored on the same part of the signal: the part the
ROM claims to reproduce.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from fsi_core.config import ConfigError

__all__ = ["drift_basis", "remove_drift", "DEFAULT_DRIFT_ORDERS"]

#: Candidate drift orders of ``drift_order="auto"``: none, a slow bend, a slow
#: wave (order 4 spans about two periods over a record: 0.4 Hz on a 5 s run,
#: below the first structural mode of every fairing of the studies).
DEFAULT_DRIFT_ORDERS = (0, 2, 4)


@lru_cache(maxsize=64)
def _basis(n: int, order: int) -> np.ndarray:
    tau = np.linspace(-1.0, 1.0, n)
    V = np.vander(tau, order + 1, increasing=True)  # 1, tau, tau^2, ...
    Q, _ = np.linalg.qr(V)
    Q = Q[:, 1:]  # drop the constant's column: the rest is orthogonal to it
    Q.setflags(write=False)
    return Q


def drift_basis(n: int, order: int) -> np.ndarray:
    """Orthonormal drift columns (n, order) of a run of ``n`` samples, orthogonal to the constant."""
    if not (isinstance(order, (int, np.integer)) and order >= 0):
        raise ConfigError(f"drift order = {order!r}: must be an integer >= 0")
    if order >= n:
        raise ConfigError(f"drift order = {order} needs more than {n} samples")
    if order == 0:
        return np.zeros((n, 0))
    return _basis(int(n), int(order))


def remove_drift(a, order: int) -> np.ndarray:
    """``a`` (n, ...) with its projection on :func:`drift_basis` (n, order) removed (axis 0)."""
    a = np.asarray(a, dtype=float)
    if order == 0:
        return a
    Q = drift_basis(a.shape[0], order)
    flat = a.reshape(a.shape[0], -1)
    return (flat - Q @ (Q.T @ flat)).reshape(a.shape)
