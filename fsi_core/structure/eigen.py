"""Generalised symmetric eigenproblem K phi = omega^2 M phi for free or constrained structures.

Shift-invert Lanczos (ARPACK via :func:`scipy.sparse.linalg.eigsh`) about a
negative shift sigma: ``(K - sigma M)`` is positive definite even when K is
singular (a free-free structure), its sparse LU factor (SuperLU in symmetric mode,
MMD ordering on A^T + A, no pivoting) is computed once, and because every eigenvalue is
>= 0 > sigma, the modes nearest sigma are exactly the lowest ones, in order.

Rigid-body (near-zero) modes are identified as those with
``f < rigid_rtol * f_max`` where ``f_max`` is the highest frequency computed;
the count must equal ``n_rigid`` (6 for a free-free body) or the solve is
refused with :class:`ModalError`, since a different count means a mechanism
(missing stiffness) or an unintended constraint. The remaining (elastic)
modes are mass-normalised, ``phi_i^T M phi_j = delta_ij``.

Sign convention: an eigenvector's sign is arbitrary, but generalized forces and
coordinates recorded in datasets depend on it, so every mode is signed such
that ``phi^T g > 0`` for the fixed vector ``g_k = 1 + cos(0.7071 k)`` over the
(free) DOF index k; the same mesh then gives the same signs on every machine.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["ModalError", "ModalSolution", "solve_modes"]

log = logging.getLogger(__name__)


class ModalError(RuntimeError):
    """The eigenproblem is not what was expected (wrong number of rigid-body modes, no convergence)."""


@dataclass(frozen=True)
class ModalSolution:
    """Result of :func:`solve_modes`.

    Attributes
    ----------
    frequencies_hz : (m,) elastic natural frequencies, ascending
    shapes : (ndof, m) mass-normalised elastic mode shapes (full DOF vectors)
    rigid_frequencies_hz : (n_rigid,) the near-zero frequencies that were dropped
    rigid_shapes : (ndof, n_rigid) their shapes (mass-normalised)
    eigenvalues : (k,) all computed omega^2, ascending
    """

    frequencies_hz: np.ndarray
    shapes: np.ndarray
    rigid_frequencies_hz: np.ndarray
    rigid_shapes: np.ndarray
    eigenvalues: np.ndarray


def _expand(vecs, free, ndof):
    if free is None:
        return vecs
    out = np.zeros((ndof, vecs.shape[1]))
    out[free] = vecs
    return out


def solve_modes(K: sp.spmatrix, M: sp.spmatrix, n_modes: int, *, n_rigid: int = 6, free=None,
                shift_hz: float = 1.0, rigid_rtol: float = 1e-4, tol: float = 0.0) -> ModalSolution:
    """Lowest ``n_modes`` elastic modes, dropping exactly ``n_rigid`` near-zero modes.

    Parameters
    ----------
    K, M : sparse (ndof, ndof)
        Symmetric stiffness (positive semi-definite) and mass (positive definite).
    n_modes : int
        Number of elastic modes wanted.
    n_rigid : int
        Number of rigid-body modes the structure must have (6 free-free, 0 when
        constrained).
    free : array of bool or int, optional
        DOFs kept (the others are fixed to zero); default all.
    shift_hz : float
        The shift is ``sigma = -(2 pi shift_hz)^2``; any negative value gives the
        lowest modes, a value near the wanted band speeds convergence.
    rigid_rtol : float
        Near-zero threshold relative to the highest computed frequency.
    tol : float
        ARPACK relative accuracy (0 = machine precision).
    """
    if n_modes < 1:
        raise ValueError(f"n_modes = {n_modes!r}: must be >= 1")
    if not shift_hz > 0:
        raise ValueError(f"shift_hz = {shift_hz!r}: must be > 0")
    ndof = K.shape[0]
    if free is not None:
        free = np.asarray(free)
        if free.dtype == bool:
            free = np.flatnonzero(free)
        K = K[free][:, free]
        M = M[free][:, free]
    n = K.shape[0]
    k = n_rigid + n_modes + 1  # one guard mode beyond the wanted ones: the rigid count is then meaningful
    if k >= n - 1:
        raise ModalError(f"model has {n} free DOFs; too few for {n_rigid} rigid + {n_modes} elastic modes")
    sigma = -(2.0 * np.pi * shift_hz) ** 2
    A = (K - sigma * M).tocsc()
    # K - sigma M is symmetric positive definite: no pivoting, symmetric ordering.
    lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    opinv = spla.LinearOperator(A.shape, matvec=lu.solve, dtype=float)
    # Deterministic start vector (ARPACK's default is random).
    v0 = np.cos(np.arange(n) * 0.7071) + 1.0
    try:
        lam, vec = spla.eigsh(K, k=k, M=M, sigma=sigma, which="LM", OPinv=opinv, v0=v0, tol=tol)
    except spla.ArpackNoConvergence as exc:
        raise ModalError(f"eigensolver did not converge ({exc})") from None
    order = np.argsort(lam)
    lam, vec = lam[order], vec[:, order]
    freq = np.sqrt(np.abs(lam)) / (2.0 * np.pi)
    near_zero = freq < rigid_rtol * freq.max()
    n_zero = int(near_zero.sum())
    if n_zero != n_rigid:
        raise ModalError(
            f"found {n_zero} near-zero modes (f < {rigid_rtol:g} * {freq.max():.4g} Hz), expected {n_rigid}; "
            f"lowest frequencies {np.array2string(freq[:n_rigid + 3], precision=4)} Hz"
            + (" (a mechanism: missing stiffness or connectivity)" if n_zero > n_rigid else
               " (the structure is constrained)" if n_rigid else ""))
    if np.any(lam[~near_zero] < 0):
        raise ModalError(f"negative eigenvalue {lam[~near_zero].min():.4g}: K is not positive semi-definite")
    # Mass-normalise (ARPACK already returns M-orthonormal vectors; make it exact) and fix the sign.
    gm = np.einsum("ij,ij->j", vec, M @ vec)
    vec = vec / np.sqrt(gm)
    vec = vec * np.where(v0 @ vec < 0, -1.0, 1.0)
    el = np.flatnonzero(~near_zero)[:n_modes]
    rg = np.flatnonzero(near_zero)
    log.debug("modes: rigid %s Hz, elastic %s Hz", freq[rg], freq[el])
    return ModalSolution(frequencies_hz=freq[el], shapes=_expand(vec[:, el], free, ndof),
                         rigid_frequencies_hz=freq[rg], rigid_shapes=_expand(vec[:, rg], free, ndof),
                         eigenvalues=lam)
