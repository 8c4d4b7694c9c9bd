"""Spring-analogy mesh deformation (paper Section 2.4, Eq. 19-21) as a sparse SPD solve.

Every mesh edge (i, j) is a spring of stiffness (Eq. 20)

    k_ij = k_fac / sqrt(|x_i - x_j|).

Boundary displacements are imposed and each free node is in equilibrium,
``sum_j k_ij (dx_i - dx_j) = 0``, which is exactly the fixed point of the
paper's Jacobi iteration (Eq. 19),

    dx_i^{m+1} = sum_j k_ij dx_j^m / sum_j k_ij ,

and the node update is Eq. 21, ``x^{n+1} = x^n + dx^converged``. Instead of
sweeping Eq. 19 we solve the equilibrium as one symmetric positive definite
system ``A u = b`` (the weighted graph Laplacian restricted to the free degrees
of freedom) with preconditioned conjugate gradients (algebraic multigrid by
default, :data:`preconditioners`). :func:`jacobi_sweeps` keeps Eq. 19 itself
as the reference the tests compare against.

Boundary roles per patch: *moving* (displacement imposed: walls, baffles),
*fixed* (zero: far field; the default for every other patch) and *sliding*
(planar patches such as symmetry planes: the normal component is zero, the
in-plane components are free). The empty front/back patches of a 2-D mesh are
sliding with normal z, and the two node layers are tied together, so a 2-D
mesh deforms in plane with both layers moving as one.

Modal precomputation: with the springs frozen on the reference mesh the map
surface displacement -> volume displacement is linear, so for mode shapes
``Phi_i`` on the moving surface one solve per mode gives ``D_i`` and every
step is ``x = x0 + sum_i q_i D_i`` (:meth:`SpringDeformer.deform`, one small
product). The incremental mode re-linearises the springs on the current mesh
every step, for large deformation.

After every deformation the cells are checked (signed volumes of all
sub-tetrahedra, so a tangled hex is caught even when its total volume is
positive); an inverted or degenerate cell raises :class:`MeshInvertedError`.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import field
from typing import Iterable

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, cg

from fsi_core.config import Config, ConfigError, check_array, in_range, one_of, positive
from fsi_core.registry import Registry

from . import kernels

__all__ = ["SpringConfig", "SpringDeformer", "MeshInvertedError", "DeformError",
           "preconditioners", "jacobi_sweeps", "spring_laplacian"]

log = logging.getLogger(__name__)

#: Preconditioners for the spring system: ``make(A, B) -> LinearOperator | None``
#: (``B`` holds near-null-space vectors, rigid translations, for AMG).
preconditioners = Registry("spring-system preconditioner")


@preconditioners.register("amg")
def _amg(A, B):
    """Smoothed-aggregation AMG V-cycle (pyamg), rigid translations as near null space."""
    try:
        import pyamg
    except ImportError:  # pragma: no cover - pyamg is a dependency
        raise ConfigError("preconditioner = 'amg' needs the pyamg package "
                          "(pip install pyamg), or choose 'jacobi'") from None
    ml = pyamg.smoothed_aggregation_solver(A, B=B, symmetry="hermitian", max_coarse=1000,
                                           coarse_solver="splu")
    return ml.aspreconditioner(cycle="V")


@preconditioners.register("jacobi")
def _jacobi(A, B):
    """Diagonal (point Jacobi) scaling."""
    inv = 1.0 / A.diagonal()
    return LinearOperator(A.shape, matvec=lambda v: inv * v, dtype=np.float64)


@preconditioners.register("none")
def _none(A, B):
    """Plain conjugate gradients."""
    return None


class MeshInvertedError(RuntimeError):
    """A deformation inverted or degenerated cells.

    Attributes
    ----------
    cells : int64 array, ids of the bad cells
    min_volume : float, smallest signed sub-tetrahedron volume among them
    amplitude : float, max |surface displacement| of the offending deformation
    q : generalized displacements that caused it (None if not modal)
    step : time step (set by the caller, e.g. the coupling loop), or None
    """

    def __init__(self, cells, min_volume: float, amplitude: float, q=None, step=None):
        self.cells = np.asarray(cells, dtype=np.int64)
        self.min_volume = float(min_volume)
        self.amplitude = float(amplitude)
        self.q = None if q is None else np.asarray(q, dtype=float).copy()
        self.step = step
        super().__init__(self._message())

    def _message(self) -> str:
        ids = ", ".join(str(int(c)) for c in self.cells[:10])
        more = f", ... ({self.cells.size} in all)" if self.cells.size > 10 else ""
        at = "" if self.step is None else f" at step {self.step}"
        q = "" if self.q is None else f", q = {np.array2string(self.q, precision=4)}"
        return (f"mesh deformation{at} inverted/degenerated {self.cells.size} cell(s) [{ids}{more}] "
                f"(min sub-tetrahedron volume {self.min_volume:.3e}) at surface displacement "
                f"amplitude {self.amplitude:.4g}{q}")

    def __str__(self) -> str:
        return self._message()


class DeformError(RuntimeError):
    """The spring system could not be solved (e.g. CG did not converge)."""


@dataclasses.dataclass(frozen=True)
class SpringConfig(Config):
    """Settings of the spring-analogy deformation.

    k_fac : spring constant factor of Eq. 20 (the solution does not depend on
        it; kept for fidelity to the paper and for scaling of residuals).
    rtol : relative residual of the conjugate-gradient solve.
    maxiter : CG iteration limit (DeformError beyond).
    preconditioner : name in :data:`preconditioners`.
    mode : "modal" (springs frozen on the reference mesh, x = x0 + sum q_i D_i)
        or "incremental" (springs re-linearised on the current mesh each step).
    degenerate_ratio : a cell is refused when a sub-tetrahedron's signed volume
        falls to or below this fraction of its reference value.
    """

    k_fac: float = field(default=1.0, metadata={"check": positive})
    rtol: float = field(default=1e-10, metadata={"check": in_range(0.0, 1e-2, lo_open=True)})
    maxiter: int = field(default=5000, metadata={"check": positive})
    preconditioner: str = field(default="amg", metadata={"check": one_of(*preconditioners.names())})
    mode: str = field(default="modal", metadata={"check": one_of("modal", "incremental")})
    degenerate_ratio: float = field(default=1e-6, metadata={"check": in_range(0.0, 1.0, hi_open=True)})


def spring_laplacian(edges: np.ndarray, x: np.ndarray, n_nodes: int, k_fac: float = 1.0) -> sp.csr_matrix:
    """Weighted graph Laplacian ``L = D - W`` of the springs (Eq. 20 weights).

    ``(L u)_i = sum_j k_ij (u_i - u_j)``: zero rows of ``L`` at free nodes are
    the equilibrium of Eq. 19.
    """
    k = np.empty(edges.shape[0])
    kernels.spring_stiffness(edges, np.ascontiguousarray(x, dtype=np.float64), float(k_fac), k)
    i, j = edges[:, 0], edges[:, 1]
    W = sp.coo_matrix((np.concatenate([k, k]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                      shape=(n_nodes, n_nodes)).tocsr()
    return (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()


def jacobi_sweeps(edges, x, n_nodes, prescribed_nodes, prescribed_disp, *, k_fac=1.0,
                  tol=1e-13, maxiter=200000):
    """The paper's Eq. 19 iterated to convergence (reference implementation).

    ``dx_i^{m+1} = sum_j k_ij dx_j^m / sum_j k_ij`` at every node not in
    ``prescribed_nodes``; prescribed nodes keep ``prescribed_disp``. Stops when
    the largest change is below ``tol`` times the largest prescribed
    displacement. Returns ``(dx (n_nodes, 3), sweeps)``. Slow by design.
    """
    L = spring_laplacian(edges, x, n_nodes, k_fac)
    diag = L.diagonal()
    W = (sp.diags(diag) - L).tocsr()
    free = np.ones(n_nodes, dtype=bool)
    free[prescribed_nodes] = False
    dx = np.zeros((n_nodes, 3))
    dx[prescribed_nodes] = prescribed_disp
    scale = max(float(np.abs(prescribed_disp).max()), 1e-300)
    Wf = W[free]
    df = diag[free][:, None]
    if np.any(df == 0):
        raise DeformError("jacobi_sweeps: a free node has no springs")
    for m in range(1, maxiter + 1):
        new = (Wf @ dx) / df  # Eq. 19
        change = np.abs(new - dx[free]).max() if new.size else 0.0
        dx[free] = new
        if change < tol * scale:
            return dx, m
    raise DeformError(f"Jacobi sweeps did not converge in {maxiter} sweeps")


def _null_basis(normals: np.ndarray) -> np.ndarray:
    """Orthonormal basis (3, k) of the directions orthogonal to all ``normals``."""
    if normals.shape[0] == 0:
        return np.eye(3)
    _, s, vt = np.linalg.svd(normals)
    rank = int(np.sum(s > 1e-8 * s[0]))
    return vt[rank:].T.copy()


class SpringDeformer:
    """Spring-analogy deformation of a :class:`~fsi_core.mesh.Mesh`.

    Parameters
    ----------
    mesh : Mesh
        Its current nodes are the reference positions ``x0``.
    moving : patch names whose nodes get imposed displacements (walls,
        baffles). Their nodes, in ``mesh.boundary_nodes(moving)`` order, are
        ``surface_nodes``.
    sliding : planar patch names whose nodes slide in their plane (symmetry
        planes). 2-D empty patches are always sliding.
    fixed : patch names held fixed; default every other non-empty patch.
    config : SpringConfig

    Notes
    -----
    Nodes on several patches take the strongest role: moving > fixed > sliding
    (a node on two sliding planes moves along their intersection line).
    """

    def __init__(self, mesh, moving: Iterable[str], *, sliding: Iterable[str] = (),
                 fixed: Iterable[str] | None = None, config: SpringConfig | None = None):
        self.mesh = mesh
        self.config = config or SpringConfig()
        names = [p.name for p in mesh.patches]
        self.moving = tuple(moving)
        self.sliding = tuple(sliding)
        empty = [p.name for p in mesh.patches if p.is_empty]
        for role, lst in (("moving", self.moving), ("sliding", self.sliding)):
            for nm in lst:
                if nm not in names:
                    raise ConfigError(f"{role} patch {nm!r} is not a patch of the mesh ({names})")
        if not self.moving:
            raise ConfigError("moving: at least one moving patch is needed")
        if fixed is None:
            fixed = [n for n in names if n not in self.moving + self.sliding and n not in empty]
        self.fixed = tuple(fixed)
        for nm in self.fixed:
            if nm not in names:
                raise ConfigError(f"fixed patch {nm!r} is not a patch of the mesh ({names})")
        roles = self.moving + self.sliding + self.fixed
        dup = sorted({n for n in roles if roles.count(n) > 1})
        if dup:
            raise ConfigError(f"patches {dup} have more than one role (moving/sliding/fixed)")
        unassigned = [n for n in names if n not in roles and n not in empty]
        if unassigned:
            raise ConfigError(f"patches {unassigned} have no role (moving/sliding/fixed)")
        n = mesh.n_nodes
        self.n_nodes = n
        self.x0 = mesh.nodes.copy()
        self.surface_nodes = mesh.boundary_nodes(self.moving)
        edges = mesh.edges
        if mesh.ndim == 2 and mesh.extrude_pairs is not None:
            rep = np.arange(n)
            rep[mesh.extrude_pairs[:, 1]] = mesh.extrude_pairs[:, 0]
            edges = edges[rep[edges[:, 0]] != rep[edges[:, 1]]]  # drop the springs across the layer
        else:
            rep = np.arange(n)
        self.edges = np.ascontiguousarray(edges)
        self._rep = rep
        self._build_constraints(empty)
        self._K3 = None
        self._assemble(self.x0)
        self._precond = preconditioners.get(self.config.preconditioner)(self._A, self._B)
        self.modes_ = None
        self.mode_shapes_ = None
        self._x = self.x0.copy()
        self._surface_disp = np.zeros((self.surface_nodes.size, 3))
        _, self._ref_subvol = mesh.cell_volume_check(self.x0)
        self.last_iterations = 0

    # ------------------------------------------------------------- set-up
    def _patch_normal(self, name: str) -> np.ndarray:
        m = self.mesh
        f = m.faces_of(name)
        s = m.face_area_vec[f].sum(axis=0)
        nrm = np.linalg.norm(s)
        if nrm == 0:
            raise ConfigError(f"sliding patch {name!r} has no net normal (closed or empty surface)")
        nv = s / nrm
        dev = float(np.max(np.abs(np.cross(m.face_normal[f], nv)))) if f.size else 0.0
        if dev > 1e-6:
            raise ConfigError(f"sliding patch {name!r} is not planar (face normals deviate by up to "
                              f"{np.degrees(np.arcsin(min(dev, 1.0))):.3g} deg); only planar sliding "
                              "patches are supported")
        return nv

    def _build_constraints(self, empty):
        """T (3n x n_dof) maps the free degrees of freedom to nodal displacements."""
        m = self.mesh
        n = self.n_nodes
        prescribed = np.zeros(n, dtype=bool)
        prescribed[self.surface_nodes] = True
        if self.fixed:
            prescribed[m.boundary_nodes(self.fixed)] = True
        deg = np.bincount(self.edges.ravel(), minlength=n)
        isolated = (deg == 0) & (self._rep == np.arange(n))
        if self.mesh.ndim == 2 and self.mesh.extrude_pairs is not None:
            pr = self.mesh.extrude_pairs
            both = prescribed[pr[:, 0]] | prescribed[pr[:, 1]]
            prescribed[pr[:, 0]] = both
            prescribed[pr[:, 1]] = both
        prescribed |= isolated
        sliding = list(self.sliding) + list(empty)
        normals = [self._patch_normal(s) for s in sliding]
        if len(sliding) > 62:
            raise ConfigError("more than 62 sliding patches")
        mask = np.zeros(n, dtype=np.int64)
        for b, s in enumerate(sliding):
            mask[m.boundary_nodes([s], include_empty=True)] |= np.int64(1) << b
        reps = np.flatnonzero((self._rep == np.arange(n)) & ~prescribed)
        # a 2-D pair carries the union of both nodes' constraints
        mrep = mask.copy()
        if self.mesh.ndim == 2 and self.mesh.extrude_pairs is not None:
            pr = self.mesh.extrude_pairs
            mrep[pr[:, 0]] = mask[pr[:, 0]] | mask[pr[:, 1]]
        combos, inv = np.unique(mrep[reps], return_inverse=True)
        bases = []
        for c in combos:
            nrm = np.array([normals[b] for b in range(len(sliding)) if (int(c) >> b) & 1]).reshape(-1, 3)
            bases.append(_null_basis(nrm))
        kdof = np.array([b.shape[1] for b in bases], dtype=np.int64)[inv]
        col0 = np.zeros(reps.size, dtype=np.int64)
        if reps.size:
            np.cumsum(kdof[:-1], out=col0[1:])
        n_dof = int(kdof.sum())
        col_of_rep = np.full(n, -1, dtype=np.int64)
        col_of_rep[reps] = col0
        combo_of_rep = np.full(n, -1, dtype=np.int64)
        combo_of_rep[reps] = inv
        rows, cols, vals = [], [], []
        nodes = np.arange(n)
        rp = self._rep[nodes]
        ok = col_of_rep[rp] >= 0
        nodes, rp = nodes[ok], rp[ok]
        cmb = combo_of_rep[rp]
        for ci, basis in enumerate(bases):
            sel = cmb == ci
            nd = nodes[sel]
            c0 = col_of_rep[rp[sel]]
            for a in range(3):
                for b in range(basis.shape[1]):
                    if basis[a, b] != 0.0:
                        rows.append(3 * nd + a)
                        cols.append(c0 + b)
                        vals.append(np.full(nd.size, basis[a, b]))
        if rows:
            T = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(3 * n, n_dof)).tocsr()
        else:
            T = sp.csr_matrix((3 * n, 0))
        self._T = T
        self._prescribed = prescribed
        self.n_dof = n_dof
        E = np.zeros((3 * n, 3))
        for a in range(3):
            E[a::3, a] = 1.0
        B = np.asarray(T.T @ E)
        keep = np.linalg.norm(B, axis=0) > 0
        self._B = np.ascontiguousarray(B[:, keep]) if keep.any() else np.ones((n_dof, 1))

    def _assemble(self, x):
        L = spring_laplacian(self.edges, x, self.n_nodes, self.config.k_fac)
        self._K3 = sp.kron(L, sp.identity(3, format="csr"), format="csr")
        self._A = (self._T.T @ self._K3 @ self._T).tocsr()

    # ------------------------------------------------------------ solving
    def _prescribed_field(self, surface_displacement) -> np.ndarray:
        ns = self.surface_nodes.size
        d = np.asarray(surface_displacement, dtype=np.float64)
        if d.shape != (ns, 3):
            raise ConfigError(f"surface_displacement: expected shape ({ns}, 3) on the moving "
                              f"surface nodes, got {d.shape}")
        if not np.all(np.isfinite(d)):
            raise ConfigError("surface_displacement: non-finite values")
        dp = np.zeros((self.n_nodes, 3))
        dp[self.surface_nodes] = d
        if self.mesh.ndim == 2 and self.mesh.extrude_pairs is not None:
            scale = max(float(np.abs(d).max()), 1e-300)
            if np.abs(d[:, 2]).max() > 1e-12 * scale:
                raise ConfigError("surface_displacement: a 2-D mesh moves in plane; the z "
                                  f"component is up to {np.abs(d[:, 2]).max():.3e}")
            dp[:, 2] = 0.0
            pr = self.mesh.extrude_pairs
            on_a = np.zeros(self.n_nodes, bool)
            on_a[self.surface_nodes] = True
            a, b = pr[:, 0], pr[:, 1]
            both = on_a[a] & on_a[b]
            mean = 0.5 * (dp[a] + dp[b])
            gap = np.abs(dp[a][both] - dp[b][both]).max() if both.any() else 0.0
            if gap > 1e-9 * scale:
                log.warning("2-D surface displacement differs between the two node layers by up to "
                            "%.3e; using the mean", gap)
            dp[a[both]] = mean[both]
            dp[b[both]] = mean[both]
            only_a = on_a[a] & ~on_a[b]
            dp[b[only_a]] = dp[a[only_a]]
            only_b = on_a[b] & ~on_a[a]
            dp[a[only_b]] = dp[b[only_b]]
        return dp

    def _solve_field(self, dp: np.ndarray, A, K3) -> np.ndarray:
        """Volume displacement for the prescribed field ``dp`` (n, 3)."""
        if self.n_dof == 0:
            return dp.copy()
        rhs = -(self._T.T @ (K3 @ dp.ravel()))
        bnorm = np.linalg.norm(rhs)
        if bnorm == 0.0:
            return dp.copy()
        it = [0]

        def count(_):
            it[0] += 1

        u, info = cg(A, rhs, rtol=self.config.rtol, atol=0.0, maxiter=self.config.maxiter,
                     M=self._precond, callback=count)
        self.last_iterations = it[0]
        if info != 0:
            res = np.linalg.norm(A @ u - rhs) / bnorm
            raise DeformError(f"spring system: CG did not converge in {self.config.maxiter} "
                              f"iterations (relative residual {res:.3e}, preconditioner "
                              f"{self.config.preconditioner!r})")
        return (dp.ravel() + self._T @ u).reshape(-1, 3)

    def solve(self, surface_displacement) -> np.ndarray:
        """Volume displacement (n_nodes, 3) for a surface displacement on the reference springs.

        ``surface_displacement`` is (n_surface_nodes, 3) on ``surface_nodes``.
        """
        return self._solve_field(self._prescribed_field(surface_displacement), self._A, self._K3)

    # ---------------------------------------------------------- modal use
    def set_modes(self, mode_shapes) -> "SpringDeformer":
        """Precompute one volume field per mode (one spring solve per mode).

        ``mode_shapes`` : (n_modes, n_surface_nodes, 3) surface displacement of
        each mode on ``surface_nodes``. Afterwards ``modes_`` holds the volume
        fields as (n_modes, 3 n_nodes).
        """
        phi = np.asarray(mode_shapes, dtype=np.float64)
        ns = self.surface_nodes.size
        if phi.ndim != 3 or phi.shape[1:] != (ns, 3):
            raise ConfigError(f"mode_shapes: expected shape (n_modes, {ns}, 3), got {phi.shape}")
        D = np.empty((phi.shape[0], 3 * self.n_nodes))
        for i in range(phi.shape[0]):
            D[i] = self.solve(phi[i]).ravel()
        self.modes_ = np.ascontiguousarray(D)
        self.mode_shapes_ = phi.copy()
        return self

    def modal_displacement(self, q) -> np.ndarray:
        """sum_i q_i D_i as (n_nodes, 3)."""
        q = self._check_q(q)
        out = np.empty(3 * self.n_nodes)
        kernels.modal_superpose(np.zeros(3 * self.n_nodes), self.modes_, q, out)
        return out.reshape(-1, 3)

    def _check_q(self, q):
        if self.modes_ is None:
            raise ConfigError("no mode shapes: call set_modes() first")
        q = np.ascontiguousarray(q, dtype=np.float64).ravel()
        if q.size != self.modes_.shape[0]:
            raise ConfigError(f"q: expected {self.modes_.shape[0]} generalized displacements, got {q.size}")
        if not np.all(np.isfinite(q)):
            raise ConfigError(f"q: non-finite values {q}")
        return q

    # --------------------------------------------------------- deformation
    @property
    def nodes(self) -> np.ndarray:
        """Node positions after the last accepted deformation."""
        return self._x

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copy of the deformer's mutable state: current nodes and imposed surface displacement.

        Only the incremental mode carries state between calls (the modal mode is a
        pure function of q); :meth:`set_state` puts a copy back, e.g. when a strongly
        coupled step is re-done from its start.
        """
        return self._x.copy(), self._surface_disp.copy()

    def set_state(self, state) -> None:
        """Restore a :meth:`state` copy."""
        x, disp = state
        x = check_array("state nodes", x, shape=self._x.shape)
        disp = check_array("state surface displacement", disp, shape=self._surface_disp.shape)
        self._x = x.copy()
        self._surface_disp = disp.copy()

    def reset(self) -> None:
        """Back to the reference positions."""
        self._x = self.x0.copy()
        self._surface_disp[:] = 0.0

    def deform(self, q=None, *, surface_displacement=None, out=None, check: bool = True) -> np.ndarray:
        """New node positions for generalized displacements ``q`` (or a surface displacement).

        mode "modal": ``x = x0 + sum_i q_i D_i`` (needs :meth:`set_modes`;
        ``surface_displacement`` is solved directly on the reference springs).
        mode "incremental": the target surface displacement (``Phi q`` or
        ``surface_displacement``, measured from the reference) minus the current
        one is imposed on springs rebuilt from the current positions (Eq. 20
        with current lengths), and the solution is added (Eq. 21).

        The mesh itself is not changed: pass the result to
        ``mesh.update_geometry`` (after using old and new nodes for the swept
        volumes). ``out``: optional (n_nodes, 3) buffer for the result (no
        allocation in the modal step).

        Raises
        ------
        MeshInvertedError
            A cell is inverted or degenerate (the state stays at the last
            accepted deformation).
        """
        if (q is None) == (surface_displacement is None):
            raise ConfigError("deform: give exactly one of q and surface_displacement")
        if q is not None:
            q = self._check_q(q)
        if out is None:
            out = np.empty((self.n_nodes, 3))
        if self.config.mode == "modal":
            if q is not None:
                kernels.modal_superpose(self.x0.ravel(), self.modes_, q, out.reshape(-1))
            else:
                np.add(self.x0, self.solve(surface_displacement), out=out)
            target = None
        else:
            target = (np.tensordot(q, self.mode_shapes_, axes=1) if q is not None
                      else np.asarray(surface_displacement, dtype=np.float64))
            dp = self._prescribed_field(target - self._surface_disp)
            L = spring_laplacian(self.edges, self._x, self.n_nodes, self.config.k_fac)
            K3 = sp.kron(L, sp.identity(3, format="csr"), format="csr")
            A = (self._T.T @ K3 @ self._T).tocsr()
            np.add(self._x, self._solve_field(dp, A, K3), out=out)
        if check:
            self._check(out, q, surface_displacement if q is None else None)
        self._x = out.copy() if self.config.mode == "incremental" else out
        if target is not None:
            self._surface_disp = np.array(target, dtype=np.float64)
        return out

    def _check(self, x, q, surface_displacement):
        _, vmin = self.mesh.cell_volume_check(x)
        bad = np.flatnonzero(~(vmin > self.config.degenerate_ratio * self._ref_subvol))
        if bad.size:
            if q is not None and self.mode_shapes_ is not None:
                amp = float(np.linalg.norm(np.tensordot(q, self.mode_shapes_, axes=1), axis=1).max())
            elif surface_displacement is not None:
                amp = float(np.linalg.norm(np.asarray(surface_displacement), axis=1).max())
            else:
                amp = float("nan")
            raise MeshInvertedError(bad, float(vmin[bad].min()), amp, q=q)
