"""Thin-plate spline / RBF interpolation of 3-D (vector) fields, Eq. 10-18.

The paper interpolates a scalar ``z(x, y)`` from control points ``c_i`` by

    z(x) = a_1 + a_2 x + a_3 y + sum_i w_i U(|c_i - x|)                 (Eq. 18)

with the weights from the saddle-point system (Eq. 11-17)

    [ W   P ] [w]   [v]      W_ij = U(|c_i - c_j|) + delta_ij alpha^2 lambda   (Eq. 12)
    [ P^T 0 ] [a] = [0],     P = [1, c_i]                                        (Eq. 15)

and ``alpha`` the mean distance between control points (Eq. 14). Here this is
generalised to 3-D point sets and to any number of fields at once (each
component of each vector mode shape is one right-hand side), with the kernel
from the :data:`~fsi_core.interpolation.rbf.rbf_kernels` registry:

* the affine part is ``a0 + a . y`` in the point set's own principal axes
  ``y`` (3 coordinates for a 3-D cloud, 2 for a planar one such as a flat
  plate, for which the 3-D affine block would be singular); collinear sets are
  refused (a 3-D field is undetermined about the line);
* global kernels (TPS, polyharmonic) project the system onto the null space
  of ``P^T`` (Householder QR of P) and Cholesky-factorise the projected,
  positive definite kernel matrix (LU of the full system as a fallback); the compactly supported Wendland kernel uses a sparse
  KD-tree assembly of ``W`` (SPD), a sparse LU of it and the small Schur
  complement of the affine block;
* ``lambda > 0`` smooths (regularised TPS); affine fields are still reproduced
  exactly, because the polynomial part is not penalised.

Build once, apply many (the design notes): :class:`InterpolationOperator` holds the
factorisation and the target-side evaluation matrix, so that a field at the
targets is ``H @ field`` with

    H = [B_U  P_t] L^{-1} [I_p; 0]        (n_targets x n_sources),

applied without forming ``H`` (``H`` is dense even for a compact kernel);
:meth:`InterpolationOperator.matrix` forms it explicitly when wanted, and
:meth:`InterpolationOperator.transpose_apply` applies ``H^T`` (force transfer
with the same virtual work as the displacement transfer).
"""

from __future__ import annotations

import logging
import time
from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy import linalg
from scipy.linalg import lapack, lu_factor, lu_solve
from scipy.sparse.linalg import LinearOperator, splu
from scipy.spatial import cKDTree

from ..config import Config, ConfigError, check_array, in_range, nonnegative, positive
from . import kernels as _k
from .rbf import RBFKernel, make_kernel, rbf_kernels

__all__ = [
    "InterpolationSettings",
    "RBFInterpolator",
    "InterpolationOperator",
    "make_operator",
    "mean_distance",
]

log = logging.getLogger(__name__)

try:  # shipped with scikit-learn (a project dependency)
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover
    threadpool_limits = None

#: Dense systems below this size are factorised and solved with one BLAS
#: thread: for them the thread start-up costs more than the arithmetic (by
#: 10-20x on an oversubscribed machine).
SMALL_DENSE = 1500


def _blas_limit(n: int):
    if threadpool_limits is not None and n < SMALL_DENSE:
        return threadpool_limits(limits=1, user_api="blas")
    return nullcontext()


@dataclass(frozen=True)
class InterpolationSettings(Config):
    """Settings of the TPS/RBF interpolation (TOML section e.g. ``[interpolation]``).

    Attributes
    ----------
    kernel : str
        Name in :data:`~fsi_core.interpolation.rbf.rbf_kernels`.
    regularization : float
        lambda of Eq. 12 (>= 0; 0 interpolates the control points exactly).
    support_radius : float or None
        Support radius R [m] of compact kernels (required for them). A
        rule of thumb is 4-8 times the structural node spacing.
    planar_tol : float
        A principal extent of the control points below ``planar_tol`` times
        the largest is treated as zero (planar set: the affine part uses the
        plane's own two coordinates).
    duplicate_tol : float
        Control points closer than ``duplicate_tol`` times the bounding-box
        diagonal are duplicates (refused).
    alpha_exact_max : int
        Up to this many points alpha (Eq. 14) is the exact mean over all
        pairs (O(p^2) time, O(p) memory); above, an unbiased Monte-Carlo
        estimate over ``alpha_samples`` random pairs (relative standard
        error ~ 0.5 / sqrt(alpha_samples), 4e-4 by default).
    dense_limit : int
        Largest number of entries of the dense target evaluation matrix
        ``B_U`` that is stored (global kernels); above, ``B_U`` is applied on
        the fly by a fused kernel (no n_t x p temporary).
    """

    kernel: str = "tps"
    regularization: float = field(default=0.0, metadata={"check": nonnegative})
    support_radius: float | None = field(default=None, metadata={"check": positive})
    planar_tol: float = field(default=1e-8, metadata={"check": in_range(0, 1, lo_open=True, hi_open=True)})
    duplicate_tol: float = field(default=1e-10, metadata={"check": in_range(0, 1, hi_open=True)})
    alpha_exact_max: int = field(default=20000, metadata={"check": positive})
    alpha_samples: int = field(default=2_000_000, metadata={"check": positive})
    dense_limit: int = field(default=25_000_000, metadata={"check": positive})

    def check(self) -> None:
        if self.kernel not in rbf_kernels:
            raise ConfigError(f"InterpolationSettings.kernel = {self.kernel!r}: unknown; "
                              f"available: {rbf_kernels.names()}")
        if rbf_kernels.get(self.kernel).needs_support and self.support_radius is None:
            raise ConfigError(f"InterpolationSettings.support_radius = None: kernel {self.kernel!r} "
                              "needs a support radius [m]")


def _as_points(name: str, x) -> np.ndarray:
    """(n, 3) float array; (n, 2) input is taken as the plane z = 0."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 2 and a.shape[1] == 2:
        a = np.concatenate([a, np.zeros((a.shape[0], 1))], axis=1)
    return check_array(name, a, shape=(None, 3))


def mean_distance(x, *, exact_max: int = 20000, n_samples: int = 2_000_000, seed: int = 0) -> tuple[float, str]:
    """alpha of Eq. 14: ``(1/p^2) sum_i sum_j |c_i - c_j|``.

    Exact (numba, O(p^2) time, O(p) memory) up to ``exact_max`` points, else
    the mean over ``n_samples`` index pairs drawn uniformly from the p^2
    ordered pairs (an unbiased estimate of the same quantity, reproducible via
    ``seed``). Returns ``(alpha, "exact" | "sampled")``.
    """
    x = _as_points("points", x)
    p = x.shape[0]
    if p <= exact_max:
        return float(_k.pair_distance_sum(x)) / p**2, "exact"
    rng = np.random.default_rng(seed)
    i = rng.integers(0, p, n_samples)
    j = rng.integers(0, p, n_samples)
    return float(np.mean(np.linalg.norm(x[i] - x[j], axis=1))), "sampled"


def _check_duplicates(x: np.ndarray, rel_tol: float) -> None:
    diag = float(np.linalg.norm(np.ptp(x, axis=0)))
    tol = rel_tol * diag
    pairs = cKDTree(x).query_pairs(r=tol, output_type="ndarray")
    if pairs.size:
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
        shown = ", ".join(f"({int(a)}, {int(b)})" for a, b in pairs[:8])
        more = f" and {len(pairs) - 8} more" if len(pairs) > 8 else ""
        raise ConfigError(
            f"centres: {len(pairs)} pair(s) of duplicate control points (closer than {tol:.3g} m): "
            f"indices {shown}{more}; remove the duplicates (e.g. merge coincident FE nodes)"
        )


def _affine_frame(x: np.ndarray, planar_tol: float):
    """Origin, principal axes (3, r) and scale of the point set; refuses collinear sets."""
    origin = x.mean(axis=0)
    _, s, vt = np.linalg.svd(x - origin, full_matrices=False)
    rank = int(np.sum(s > planar_tol * s[0])) if s[0] > 0 else 0
    if rank < 2:
        raise ConfigError(
            f"centres: the {x.shape[0]} control points are collinear (principal extents "
            f"{np.array2string(s, precision=3)}); a 3-D field is undetermined about their line - "
            "use at least 3 non-collinear points"
        )
    scale = float(s[0] / np.sqrt(x.shape[0]))  # RMS extent along the main axis
    return origin, vt[:rank].T.copy(), scale, rank


class RBFInterpolator:
    """TPS/RBF interpolant on a fixed set of control points (factorised once).

    Parameters
    ----------
    centres : (p, 3) array_like
        Control points (structural node coordinates) [m]; (p, 2) means z = 0.
    kernel, regularization, support_radius :
        See :class:`InterpolationSettings`; ignored when ``settings`` is given.
    settings : InterpolationSettings, optional
    **options
        Further :class:`InterpolationSettings` fields.

    Attributes
    ----------
    rank : int
        Dimension of the affine part (3 for a 3-D cloud, 2 for a planar set).
    alpha : float or None
        Mean distance of Eq. 14 (computed only when ``regularization > 0``).
    """

    def __init__(self, centres, kernel: str = "tps", regularization: float = 0.0,
                 support_radius: float | None = None, *, settings: InterpolationSettings | None = None,
                 **options):
        if settings is None:
            settings = InterpolationSettings(kernel=kernel, regularization=regularization,
                                             support_radius=support_radius, **options)
        self.settings = settings
        x = _as_points("centres", centres)
        p = x.shape[0]
        if p < 3:
            raise ConfigError(f"centres: need at least 3 non-collinear control points, got {p}")
        self.centres = x
        self.kernel: RBFKernel = make_kernel(settings.kernel, settings.support_radius)
        t0 = time.perf_counter()
        _check_duplicates(x, settings.duplicate_tol)
        self._origin, self._axes, self._scale, self.rank = _affine_frame(x, settings.planar_tol)
        self._P = self.poly_basis(x)
        lam = settings.regularization
        self.alpha = None
        self.alpha_method = None
        if lam > 0:
            self.alpha, self.alpha_method = mean_distance(
                x, exact_max=settings.alpha_exact_max, n_samples=settings.alpha_samples)
        self._diag_shift = 0.0 if lam == 0 else self.alpha**2 * lam  # Eq. 12
        if self.kernel.compact:
            self._factorise_sparse()
        else:
            with _blas_limit(p):
                self._factorise_dense()
        self.build_time_s = time.perf_counter() - t0
        log.info("RBF %s on %d points (affine rank %d) factorised in %.3g s",
                 self.kernel.name, p, self.rank, self.build_time_s)

    # -- set-up ------------------------------------------------------------
    @property
    def n_centres(self) -> int:
        return self.centres.shape[0]

    @property
    def n_poly(self) -> int:
        return self.rank + 1

    def poly_basis(self, x) -> np.ndarray:
        """Affine basis ``[1, y]`` at points x, y = scaled principal-axis coordinates."""
        y = (np.asarray(x, dtype=float) - self._origin) @ self._axes / self._scale
        return np.concatenate([np.ones((y.shape[0], 1)), y], axis=1)

    def _kernel_matrix(self, targets, centres) -> np.ndarray:
        out = np.empty((targets.shape[0], centres.shape[0]))
        if self.kernel.kind is not None:
            _k.rbf_matrix(self.kernel.kind, self.kernel.inv_radius, targets, centres, out)
        else:  # numpy fallback for kernels without a numba implementation
            for s in range(0, targets.shape[0], 2048):
                d = np.linalg.norm(targets[s:s + 2048, None, :] - centres[None], axis=2)
                out[s:s + 2048] = self.kernel(d)
        return out

    # -- dense path: null-space projection + Cholesky --------------------------
    def _q_apply(self, c, side: str, trans: str) -> np.ndarray:
        """Q^T c, Q c (side "L") or c Q (side "R") with Q of P = Q R, via LAPACK dormqr."""
        qr, tau = self._qr
        c = np.asfortranarray(c)
        lwork = 64 * (c.shape[1] if side == "L" else c.shape[0]) + 64
        cq, _, info = lapack.dormqr(side.encode(), trans.encode(), qr, tau, c, lwork, overwrite_c=1)
        if info != 0:  # pragma: no cover - LAPACK argument error
            raise RuntimeError(f"dormqr failed (info = {info})")
        return cq

    def _factorise_dense(self):
        """Factorise the saddle system by projecting onto the null space of P^T.

        With ``P = Q [R1; 0]`` (Householder QR) and ``w = Q2 z`` (so ``P^T w = 0``),
        Eq. 11 becomes ``(Q2^T W Q2) z = Q2^T v``; for a kernel that is
        conditionally positive definite of order <= 2 (TPS, -r, Wendland) and a
        unisolvent point set, ``Q2^T W Q2`` is symmetric positive definite
        (Wendland 2005, Sec. 8.5), so a Cholesky factorisation does (half the
        flops of an LU of the full system). Should it fail (near-duplicate
        points, a kernel that is not CPD), the full system is LU-factorised.
        """
        p, k = self.n_centres, self.n_poly
        (qr, tau), r = linalg.qr(self._P, mode="raw")
        self._qr = (qr, tau)
        self._r1 = np.triu(r[:k, :k])
        # W is symmetric: its transpose is the same matrix in Fortran order, which
        # LAPACK updates in place (no p x p copy)
        w = self._kernel_matrix(self.centres, self.centres).T
        w[np.arange(p), np.arange(p)] += self._diag_shift
        w = self._q_apply(w, "L", "T")  # Q^T W
        w = self._q_apply(w, "R", "N")  # Q^T W Q
        self._w11 = np.ascontiguousarray(w[:k, :k])
        self._w21 = np.ascontiguousarray(w[k:, :k])
        w22 = np.array(w[k:, k:], order="F")
        del w
        try:
            self._chol = linalg.cho_factor(w22, lower=True, overwrite_a=True, check_finite=False)
            diag = np.abs(np.diag(self._chol[0]))
            if not np.all(np.isfinite(diag)) or diag.min() <= 1e-8 * diag.max():
                raise linalg.LinAlgError("ill-conditioned projected kernel matrix")
            self._dense_mode = "cholesky"
        except linalg.LinAlgError as exc:
            log.warning("RBF %s: projected Cholesky failed (%s); using LU of the full system",
                        self.kernel.name, exc)
            self._factorise_dense_lu()
            return
        self._sparse = False

    def _solve_dense_projected(self, r1, r2):
        # x1 = Q [y1; z] with y1 = R1^{-T} r2 (so P^T x1 = r2), then
        # Q^T (W x1 + P x2) = Q^T r1 gives z (rows k:) and x2 (rows :k)
        k = self.n_poly
        y1 = linalg.solve_triangular(self._r1, r2, trans="T", lower=False)
        qtr = self._q_apply(np.array(r1, dtype=float), "L", "T")
        z = linalg.cho_solve(self._chol, qtr[k:] - self._w21 @ y1, check_finite=False)
        x2 = linalg.solve_triangular(self._r1, qtr[:k] - self._w11 @ y1 - self._w21.T @ z, lower=False)
        x1 = self._q_apply(np.concatenate([y1, z], axis=0), "L", "N")
        return np.ascontiguousarray(x1), x2

    def _factorise_dense_lu(self):
        p, k = self.n_centres, self.n_poly
        lmat = np.zeros((p + k, p + k))
        lmat[:p, :p] = self._kernel_matrix(self.centres, self.centres)
        lmat[np.arange(p), np.arange(p)] += self._diag_shift
        lmat[:p, p:] = self._P
        lmat[p:, :p] = self._P.T
        self._lu = lu_factor(lmat, overwrite_a=True, check_finite=False)
        piv = np.abs(np.diag(self._lu[0]))
        if not np.all(np.isfinite(piv)) or piv.min() <= 1e-14 * piv.max():
            raise ConfigError(
                f"the {self.kernel.name} interpolation system on {p} points is singular "
                f"(pivot ratio {piv.min() / piv.max():.2e}); check for near-duplicate points"
            )
        self._dense_mode = "lu"
        self._sparse = False

    def _sparse_kernel(self, tree_t, tree_c, nt, p) -> sp.csr_matrix:
        pairs = tree_t.sparse_distance_matrix(tree_c, self.kernel.support_radius, output_type="ndarray")
        vals = self.kernel(pairs["v"])
        keep = vals != 0.0
        return sp.csr_matrix((vals[keep], (pairs["i"][keep], pairs["j"][keep])), shape=(nt, p))

    def _factorise_sparse(self):
        p = self.n_centres
        self._tree = cKDTree(self.centres)
        w = self._sparse_kernel(self._tree, self._tree, p, p)
        nnz_row = w.nnz / p
        if nnz_row < 4:
            log.warning("wendland support radius %.3g m covers only %.1f points on average; "
                        "the interpolant will be spiky (use 4-8 node spacings)",
                        self.kernel.support_radius, nnz_row)
        w = (w + sp.identity(p, format="csr") * self._diag_shift).tocsc()
        # W is symmetric positive definite (Wendland C2 in R^3): no pivoting needed
        self._w_lu = splu(w, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                          options={"SymmetricMode": True})
        self._Z = self._w_lu.solve(np.asfortranarray(self._P))  # W^{-1} P
        schur = self._P.T @ self._Z  # P^T W^{-1} P, (r+1) x (r+1), SPD
        self._schur = lu_factor(schur)
        self._sparse = True
        self.nnz_per_row = nnz_row

    # -- solves ------------------------------------------------------------
    def solve_saddle(self, r1, r2):
        """Solve ``[[W, P], [P^T, 0]] [x1; x2] = [r1; r2]`` for (p, k), (r+1, k) blocks."""
        if self._sparse:
            y = self._w_lu.solve(np.asfortranarray(r1))
            x2 = lu_solve(self._schur, self._P.T @ y - r2)
            return y - self._Z @ x2, x2
        with _blas_limit(self.n_centres):
            if self._dense_mode == "cholesky":
                return self._solve_dense_projected(r1, r2)
            x = lu_solve(self._lu, np.concatenate([r1, r2], axis=0), check_finite=False)
        p = self.n_centres
        return x[:p], x[p:]

    def fit(self, values) -> tuple[np.ndarray, np.ndarray]:
        """Weights ``w`` (p, k) and affine coefficients ``a`` (r+1, k) for values (p,) or (p, k)."""
        v = np.asarray(values, dtype=float)
        squeeze = v.ndim == 1
        v = v.reshape(self.n_centres, -1) if not squeeze else v[:, None]
        if v.shape[0] != self.n_centres:
            raise ConfigError(f"values: expected {self.n_centres} rows (one per control point), got {v.shape[0]}")
        w, a = self.solve_saddle(v, np.zeros((self.n_poly, v.shape[1])))
        return w, a

    def __call__(self, points, values) -> np.ndarray:
        """Interpolate ``values`` (p,) or (p, k) at ``points`` (one-off use)."""
        return InterpolationOperator(self, points).apply(values)

    def operator(self, targets) -> "InterpolationOperator":
        """The interpolation operator from these control points to ``targets``."""
        return InterpolationOperator(self, targets)

    def __repr__(self) -> str:
        return (f"RBFInterpolator(kernel={self.kernel!r}, n_centres={self.n_centres}, rank={self.rank}, "
                f"regularization={self.settings.regularization:g})")


class InterpolationOperator:
    """``H`` (n_targets x n_sources): field at targets = ``H @ field at sources``.

    Parameters
    ----------
    interpolator : RBFInterpolator
        Factorised interpolant on the source (structural) points.
    targets : (n_t, 3) array_like
        Target points (aerodynamic face centres, surface nodes) [m].

    Notes
    -----
    Applying ``H`` costs one back-substitution with the stored factorisation
    plus one product with the target evaluation matrix ``[B_U, P_t]``
    (stored dense, stored sparse for compact kernels, or evaluated on the fly
    above ``InterpolationSettings.dense_limit`` entries). All fields are done
    together, so applying the operator to all components of all mode shapes
    costs about as much as to one.
    """

    def __init__(self, interpolator: RBFInterpolator, targets):
        t0 = time.perf_counter()
        self.interp = interpolator
        self.targets = _as_points("targets", targets)
        nt, p = self.targets.shape[0], interpolator.n_centres
        self._Pt = interpolator.poly_basis(self.targets)
        kern = interpolator.kernel
        if kern.compact:
            tree_t = cKDTree(self.targets)
            self._B = interpolator._sparse_kernel(tree_t, interpolator._tree, nt, p)
            self.storage = "sparse"
        elif nt * p <= interpolator.settings.dense_limit or kern.kind is None:
            self._B = interpolator._kernel_matrix(self.targets, interpolator.centres)
            self.storage = "dense"
        else:
            self._B = None
            self.storage = "on-the-fly"
        self.build_time_s = time.perf_counter() - t0

    @property
    def shape(self) -> tuple[int, int]:
        return (self.targets.shape[0], self.interp.n_centres)

    def _eval(self, w, a) -> np.ndarray:
        out = self._Pt @ a
        if self._B is None:
            k = self.interp.kernel
            _k.rbf_apply(k.kind, k.inv_radius, self.targets, self.interp.centres,
                         np.ascontiguousarray(w), out)
        else:
            out += self._B @ w
        return out

    def _eval_transpose(self, g) -> tuple[np.ndarray, np.ndarray]:
        r2 = self._Pt.T @ g
        if self._B is None:
            k = self.interp.kernel
            r1 = np.zeros((self.interp.n_centres, g.shape[1]))
            _k.rbf_apply_transpose(k.kind, k.inv_radius, self.targets, self.interp.centres,
                                   np.ascontiguousarray(g), r1)
        else:
            r1 = np.asarray(self._B.T @ g)
        return r1, r2

    def apply(self, values) -> np.ndarray:
        """``H @ values`` for values of shape (p,) or (p, k) -> (n_t,) or (n_t, k)."""
        v = np.asarray(values, dtype=float)
        if v.ndim not in (1, 2) or v.shape[0] != self.shape[1]:
            raise ConfigError(f"values: expected shape ({self.shape[1]},) or ({self.shape[1]}, k), got {v.shape}")
        w, a = self.interp.fit(v)
        out = self._eval(w, a)
        return out[:, 0] if v.ndim == 1 else out

    __matmul__ = apply

    def apply_modes(self, mode_shapes) -> np.ndarray:
        """Vector mode shapes (m, p, 3) at the targets -> (m, n_t, 3), all in one solve."""
        phi = np.asarray(mode_shapes, dtype=float)
        if phi.ndim != 3 or phi.shape[1] != self.shape[1] or phi.shape[2] != 3:
            raise ConfigError(f"mode_shapes: expected shape (m, {self.shape[1]}, 3), got {phi.shape}")
        m = phi.shape[0]
        v = np.moveaxis(phi, 1, 0).reshape(self.shape[1], 3 * m)  # component-wise RHS
        out = self.apply(v).reshape(self.shape[0], m, 3)
        return np.ascontiguousarray(np.moveaxis(out, 1, 0))

    def transpose_apply(self, g) -> np.ndarray:
        """``H^T @ g`` for g of shape (n_t,) or (n_t, k) -> (p,) or (p, k).

        With ``H = [B_U P_t] L^{-1} [I; 0]`` and L symmetric,
        ``H^T g = [I 0] L^{-1} [B_U^T g; P_t^T g]``.
        """
        gg = np.asarray(g, dtype=float)
        if gg.ndim not in (1, 2) or gg.shape[0] != self.shape[0]:
            raise ConfigError(f"g: expected shape ({self.shape[0]},) or ({self.shape[0]}, k), got {gg.shape}")
        g2 = gg[:, None] if gg.ndim == 1 else gg
        r1, r2 = self._eval_transpose(g2)
        x1, _ = self.interp.solve_saddle(r1, r2)
        return x1[:, 0] if gg.ndim == 1 else x1

    def transfer_forces(self, face_forces) -> np.ndarray:
        """Conservative force transfer: target forces (n_t, 3) -> source forces (p, 3) = ``H^T f``.

        The virtual work is the same on both sides: for any source
        displacement u, ``sum_targets (H u) . f = sum_sources u . (H^T f)``.
        """
        f = check_array("face_forces", face_forces, shape=(self.shape[0], 3))
        return self.transpose_apply(f)

    def matrix(self, max_entries: int = 50_000_000) -> np.ndarray:
        """The explicit dense ``H`` (n_t, p); refused above ``max_entries`` entries."""
        nt, p = self.shape
        if nt * p > max_entries:
            raise ConfigError(f"matrix: H has {nt} x {p} = {nt * p:.3g} entries > max_entries = {max_entries:.3g}; "
                              "use apply() / transpose_apply() instead")
        if self._B is None:
            bu = self.interp._kernel_matrix(self.targets, self.interp.centres)
        elif sp.issparse(self._B):
            bu = self._B.toarray()
        else:
            bu = self._B
        # H^T = [I 0] L^{-1} [B_U^T; P_t^T]
        ht, _ = self.interp.solve_saddle(np.ascontiguousarray(bu.T), np.ascontiguousarray(self._Pt.T))
        return np.ascontiguousarray(ht.T)

    def as_linear_operator(self) -> LinearOperator:
        """scipy ``LinearOperator`` view (matvec = H, rmatvec = H^T)."""
        return LinearOperator(self.shape, matvec=self.apply, rmatvec=self.transpose_apply,
                              matmat=self.apply, rmatmat=self.transpose_apply, dtype=float)

    def __repr__(self) -> str:
        return f"InterpolationOperator(shape={self.shape}, kernel={self.interp.kernel.name!r}, storage={self.storage!r})"


def make_operator(sources, targets, kernel: str = "tps", regularization: float = 0.0,
                  support_radius: float | None = None, *, settings: InterpolationSettings | None = None,
                  **options) -> InterpolationOperator:
    """Build the interpolation operator from ``sources`` (p, 3) to ``targets`` (n_t, 3).

    Example: mode shapes at the aerodynamic face centres,
    ``make_operator(model.node_coords, face_centre).apply_modes(model.mode_shapes)``.
    """
    interp = RBFInterpolator(sources, kernel, regularization, support_radius, settings=settings, **options)
    return InterpolationOperator(interp, targets)
