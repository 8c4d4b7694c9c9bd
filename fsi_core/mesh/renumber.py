"""Renumbering for locality: reverse Cuthill-McKee on the cell graph.

Cells are reordered by RCM on the graph of interior faces (scipy.sparse.csgraph),
nodes by first appearance in the reordered cells, and the faces are then rebuilt
and sorted as the contract asks (interior by left cell, boundary by patch).
Neighbouring cells get close indices, so the CSR gathers of the residual touch
nearby memory; :func:`gather_timing` measures the effect.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import reverse_cuthill_mckee

from . import kernels

__all__ = ["rcm_cell_order", "renumber", "shuffle", "bandwidth", "gather_timing"]


def rcm_cell_order(mesh) -> np.ndarray:
    """RCM order of the cells (new -> old) from the interior-face cell graph."""
    ni = mesh.n_interior
    L = mesh.face_left[:ni]
    R = mesh.face_right[:ni]
    a = coo_matrix((np.ones(2 * ni, dtype=np.int8), (np.concatenate([L, R]), np.concatenate([R, L]))),
                   shape=(mesh.n_cells, mesh.n_cells)).tocsr()
    return np.asarray(reverse_cuthill_mckee(a, symmetric_mode=True), dtype=np.int64)


def _rebuild(mesh, cell_perm: np.ndarray, node_perm: np.ndarray | None):
    from .mesh import Mesh

    nv = np.diff(mesh.cell_node_ptr)[cell_perm]
    ptr = np.zeros(mesh.n_cells + 1, np.int64)
    np.cumsum(nv, out=ptr[1:])
    src = np.repeat(mesh.cell_node_ptr[cell_perm], nv) + (np.arange(ptr[-1]) - np.repeat(ptr[:-1], nv))
    idx = mesh.cell_node_idx[src]
    if node_perm is None:
        _, first = np.unique(idx, return_index=True)
        node_perm = np.unique(idx)[np.argsort(first, kind="stable")]
    new_of_old = np.full(mesh.n_nodes, -1, np.int64)
    new_of_old[node_perm] = np.arange(node_perm.size)
    bf = {}
    for name, f in mesh.boundary_faces().items():
        g = f.copy()
        g[f >= 0] = new_of_old[f[f >= 0]]
        bf[name] = g
    pairs = None if mesh.extrude_pairs is None else new_of_old[mesh.extrude_pairs]
    new = Mesh.from_cells(mesh.nodes_ref[node_perm], mesh.cell_type[cell_perm], ptr,
                          new_of_old[idx], bf,
                          baffles=[p.name for p in mesh.patches if p.is_baffle],
                          empty=[p.name for p in mesh.patches if p.is_empty], ndim=mesh.ndim,
                          extrude_pairs=pairs, check=False)
    if not np.array_equal(mesh.nodes, mesh.nodes_ref):
        new.update_geometry(mesh.nodes[node_perm])
    new.cell_permutation = cell_perm
    new.node_permutation = node_perm
    return new


def renumber(mesh, *, nodes: bool = True):
    """A renumbered copy of ``mesh`` (RCM cells; nodes by first appearance).

    The copy carries ``cell_permutation`` and ``node_permutation`` (new -> old
    index) so that fields can be carried over: ``u_new = u_old[perm]``.
    """
    perm = rcm_cell_order(mesh)
    node_perm = None if nodes else np.arange(mesh.n_nodes)
    return _rebuild(mesh, perm, node_perm)


def shuffle(mesh, seed: int = 0):
    """A copy with cells and nodes in random order (the worst case for locality)."""
    rng = np.random.default_rng(seed)
    return _rebuild(mesh, rng.permutation(mesh.n_cells), rng.permutation(mesh.n_nodes))


def bandwidth(mesh) -> int:
    """Largest |left - right| over interior faces (the cell-graph bandwidth)."""
    ni = mesh.n_interior
    return int(np.abs(mesh.face_right[:ni] - mesh.face_left[:ni]).max()) if ni else 0


def gather_timing(mesh, n_vars: int = 5, repeats: int = 20) -> float:
    """Median seconds of one two-pass face-difference + CSR gather sweep.

    Pass 1 (parallel over faces) reads the left/right cell states, pass 2
    (parallel over cells) gathers the face values with signs: the memory
    pattern of the residual evaluation, without its arithmetic.
    """
    u = np.random.default_rng(0).standard_normal((mesh.n_cells, n_vars))
    fv = np.empty((mesh.n_faces, n_vars))
    out = np.empty((mesh.n_cells, n_vars))
    kernels.face_difference_flux(mesh.face_left, mesh.face_right, u, fv)  # compile / warm up
    kernels.cell_gather(mesh.cell_face_ptr, mesh.cell_face_idx, mesh.cell_face_sign, fv, out)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        kernels.face_difference_flux(mesh.face_left, mesh.face_right, u, fv)
        kernels.cell_gather(mesh.cell_face_ptr, mesh.cell_face_idx, mesh.cell_face_sign, fv, out)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))
