"""Sparse finite-element assembly for 6-DOF-per-node shell/frame models.

Global DOF numbering: node ``a`` owns DOFs ``6a .. 6a+5`` =
``[u_x, u_y, u_z, theta_x, theta_y, theta_z]`` (global axes, right-hand
rotations). Element matrices arrive as dense stacks (ne, k, k) with their
global DOF indices (ne, k); :func:`assemble` scatters them through a
COO -> CSR conversion (duplicates summed), with no Python loop over elements.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["DOFS_PER_NODE", "element_dofs", "assemble", "AssemblyPattern", "rigid_body_modes", "FEModel"]

DOFS_PER_NODE = 6


def element_dofs(conn: np.ndarray, dofs_per_node: int = DOFS_PER_NODE) -> np.ndarray:
    """Global DOF indices (ne, nn * dofs_per_node) of elements with connectivity (ne, nn)."""
    conn = np.asarray(conn, dtype=np.int64)
    return (conn[:, :, None] * dofs_per_node + np.arange(dofs_per_node)).reshape(conn.shape[0], -1)


def assemble(mats: np.ndarray, dofs: np.ndarray, ndof: int) -> sp.csr_matrix:
    """Sum element matrices (ne, k, k) into a symmetric CSR matrix of size ndof."""
    ne, k, _ = mats.shape
    rows = np.broadcast_to(dofs[:, :, None], (ne, k, k)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (ne, k, k)).ravel()
    A = sp.coo_matrix((mats.ravel(), (rows, cols)), shape=(ndof, ndof)).tocsr()
    A.sum_duplicates()
    A = 0.5 * (A + A.T)  # remove round-off asymmetry of T^T K T products
    A.eliminate_zeros()
    return A.tocsr()


class AssemblyPattern:
    """CSR sparsity pattern of a set of elements, reused to assemble many matrices on it.

    The COO -> CSR reduction (a sort of all element entries) is done once; each
    :meth:`assemble` is then a single ``np.bincount`` into the CSR data array.
    Every matrix assembled on one pattern has the same structure, so linear
    combinations (``t K_m + t^3 K_b`` ...) are sums of data arrays.

    Parameters
    ----------
    dofs : (ne, k) int
        Global DOF indices of the elements.
    ndof : int
    """

    def __init__(self, dofs: np.ndarray, ndof: int):
        dofs = np.asarray(dofs, dtype=np.int64)
        ne, k = dofs.shape
        self.ndof = int(ndof)
        self.n_elements = ne
        self.k = k
        lin = (dofs[:, :, None] * self.ndof + dofs[:, None, :]).ravel()
        uniq, self._slot = np.unique(lin, return_inverse=True)
        rows = uniq // self.ndof
        self.indices = (uniq % self.ndof).astype(np.int32 if self.ndof < 2**31 else np.int64)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=self.ndof))])
        self.nnz = uniq.size

    def data(self, mats: np.ndarray, elements: np.ndarray | None = None) -> np.ndarray:
        """CSR data of the sum of ``mats`` (ne_sel, k, k); ``elements`` selects which elements they are."""
        mats = np.asarray(mats, dtype=float)
        mats = 0.5 * (mats + np.swapaxes(mats, 1, 2))  # exact symmetry
        slot = self._slot.reshape(self.n_elements, self.k * self.k)
        if elements is not None:
            slot = slot[elements]
        return np.bincount(slot.ravel(), weights=mats.reshape(-1), minlength=self.nnz)

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.ndof, self.ndof))

    def assemble(self, mats: np.ndarray, elements: np.ndarray | None = None) -> sp.csr_matrix:
        return self.matrix(self.data(mats, elements))


def rigid_body_modes(nodes: np.ndarray, origin=None) -> np.ndarray:
    """The six rigid-body displacement fields (6 n, 6): translations x, y, z, rotations about x, y, z.

    Rotation about axis k through ``origin``: u = e_k x (x - origin), theta = e_k.
    """
    nodes = np.asarray(nodes, dtype=float)
    n = nodes.shape[0]
    r = nodes - (nodes.mean(axis=0) if origin is None else np.asarray(origin, dtype=float))
    Phi = np.zeros((n, 6, 6))
    for k in range(3):
        Phi[:, k, k] = 1.0
        ek = np.zeros(3)
        ek[k] = 1.0
        Phi[:, :3, 3 + k] = np.cross(ek, r)
        Phi[:, 3 + k, 3 + k] = 1.0
    return Phi.reshape(6 * n, 6)


@dataclass
class FEModel:
    """Assembled structural model.

    Attributes
    ----------
    nodes : (n, 3) float
    K, M : scipy.sparse.csr_matrix (6 n x 6 n)
        Stiffness and consistent mass.
    info : dict
        Free-form description (mesh, element counts, masses per part ...).
    """

    nodes: np.ndarray
    K: sp.csr_matrix
    M: sp.csr_matrix
    info: dict = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def ndof(self) -> int:
        return DOFS_PER_NODE * self.n_nodes

    def total_mass(self) -> float:
        """Mass seen by a unit rigid translation: t^T M t (t = unit x translation)."""
        t = np.zeros(self.ndof)
        t[0::DOFS_PER_NODE] = 1.0
        return float(t @ (self.M @ t))

    def translations(self, vectors: np.ndarray) -> np.ndarray:
        """Nodal translations (m, n, 3) of DOF vectors (ndof,) or (ndof, m)."""
        v = np.asarray(vectors)
        if v.ndim == 1:
            v = v[:, None]
        return np.ascontiguousarray(v.T.reshape(v.shape[1], self.n_nodes, DOFS_PER_NODE)[:, :, :3])

    def nodal_mass(self) -> np.ndarray:
        """Lumped translational mass per node (row sums of the x-translation block of M)."""
        t = np.zeros(self.ndof)
        t[0::DOFS_PER_NODE] = 1.0
        return np.asarray(self.M @ t)[0::DOFS_PER_NODE]
