"""Cell types, local face/edge templates and face extraction from cell connectivity.

Node orders are meshio's (= VTK's for tet/pyramid/hex; gmsh's for the prism,
whose bottom triangle 0-1-2 turns counter-clockwise seen from the top 3-4-5).
A cell is *positively oriented* when its local faces below point out of it; the
builder flips negatively oriented cells (a pure node-order convention, e.g. a
VTK-ordered wedge) so that every stored cell is positive.

Face matching is vectorised: every cell emits its local faces, each face gets a
canonical key (node cycle rotated to start at its smallest node, direction
chosen so the second entry is the smaller neighbour, -1 padding for
triangles) plus a flag saying whether it was reversed; equal keys are the same
face, and the two copies of an interior face must carry opposite flags.
"""

from __future__ import annotations

import numpy as np

TET, PYRAMID, PRISM, HEX = 0, 1, 2, 3
CELL_TYPE_NAMES = {TET: "tetra", PYRAMID: "pyramid", PRISM: "wedge", HEX: "hexahedron"}
MESHIO_TO_TYPE = {v: k for k, v in CELL_TYPE_NAMES.items()}
NODES_PER_CELL = np.array([4, 5, 6, 8], dtype=np.int64)

# Outward local faces of a positively oriented cell.
_FACES = {
    TET: [(0, 2, 1), (0, 1, 3), (1, 2, 3), (2, 0, 3)],
    PYRAMID: [(0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)],
    PRISM: [(0, 2, 1), (3, 4, 5), (0, 1, 4, 3), (1, 2, 5, 4), (2, 0, 3, 5)],
    HEX: [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)],
}
_EDGES = {
    TET: [(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)],
    PYRAMID: [(0, 1), (1, 2), (2, 3), (3, 0), (0, 4), (1, 4), (2, 4), (3, 4)],
    PRISM: [(0, 1), (1, 2), (2, 0), (3, 4), (4, 5), (5, 3), (0, 3), (1, 4), (2, 5)],
    HEX: [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
          (0, 4), (1, 5), (2, 6), (3, 7)],
}
# Node permutation that reverses the orientation of a cell.
FLIP = {
    TET: np.array([0, 2, 1, 3]),
    PYRAMID: np.array([0, 3, 2, 1, 4]),
    PRISM: np.array([0, 2, 1, 3, 5, 4]),
    HEX: np.array([0, 3, 2, 1, 4, 7, 6, 5]),
}

#: ``FACE_TEMPLATES[type, face, 0:4]`` (-1 padded) and ``N_TEMPLATE_FACES[type]``
FACE_TEMPLATES = np.full((4, 6, 4), -1, dtype=np.int64)
N_TEMPLATE_FACES = np.zeros(4, dtype=np.int64)
for _t, _fl in _FACES.items():
    N_TEMPLATE_FACES[_t] = len(_fl)
    for _i, _f in enumerate(_fl):
        FACE_TEMPLATES[_t, _i, : len(_f)] = _f
#: ``EDGE_TEMPLATES[type, edge, 0:2]`` and ``N_TEMPLATE_EDGES[type]``
EDGE_TEMPLATES = np.zeros((4, 12, 2), dtype=np.int64)
N_TEMPLATE_EDGES = np.zeros(4, dtype=np.int64)
for _t, _el in _EDGES.items():
    N_TEMPLATE_EDGES[_t] = len(_el)
    EDGE_TEMPLATES[_t, : len(_el)] = _el


def cells_of_type(cell_type, cell_node_ptr, cell_node_idx, t):
    """Indices of the cells of type ``t`` and their nodes as an (m, nv) array."""
    ids = np.flatnonzero(cell_type == t)
    nv = int(NODES_PER_CELL[t])
    nodes = cell_node_idx[cell_node_ptr[ids][:, None] + np.arange(nv)]
    return ids, nodes


def canonical_face_keys(fnodes: np.ndarray):
    """Canonical keys of faces given as (m, 4) node arrays (-1 in column 3 for triangles).

    Returns ``(key, reversed)``: ``key`` (m, 4) int64 is the node cycle rotated
    to start at its smallest node, with the direction chosen so that the second
    entry is the smaller of the two neighbours (triangles: sorted, -1 last);
    ``reversed`` is True when the direction had to be flipped. Two faces are
    the same face iff their keys are equal; they have opposite orientation iff
    their flags differ.
    """
    fnodes = np.asarray(fnodes, dtype=np.int64)
    m = fnodes.shape[0]
    key = np.full((m, 4), -1, dtype=np.int64)
    rev = np.zeros(m, dtype=bool)
    tri = fnodes[:, 3] < 0
    if np.any(tri):
        t = fnodes[tri, :3]
        r = np.argmin(t, axis=1)
        roll = t[np.arange(t.shape[0])[:, None], (r[:, None] + np.arange(3)) % 3]
        flip = roll[:, 1] > roll[:, 2]
        k = roll.copy()
        k[flip, 1], k[flip, 2] = roll[flip, 2], roll[flip, 1]
        key[tri, :3] = k
        rev[tri] = flip
    quad = ~tri
    if np.any(quad):
        q = fnodes[quad]
        r = np.argmin(q, axis=1)
        roll = q[np.arange(q.shape[0])[:, None], (r[:, None] + np.arange(4)) % 4]
        flip = roll[:, 1] > roll[:, 3]
        k = roll.copy()
        k[flip, 1], k[flip, 3] = roll[flip, 3], roll[flip, 1]
        key[quad] = k
        rev[quad] = flip
    return key, rev


def local_faces(cell_type, cell_node_ptr, cell_node_idx):
    """All local faces of all cells.

    Returns ``(fnodes (m, 4) -1 padded, fcell (m,))`` in outward orientation
    for positively oriented cells.
    """
    blocks_nodes = []
    blocks_cell = []
    for t in (TET, PYRAMID, PRISM, HEX):
        ids, cn = cells_of_type(cell_type, cell_node_ptr, cell_node_idx, t)
        if ids.size == 0:
            continue
        for tmpl in _FACES[t]:
            f = np.full((ids.size, 4), -1, dtype=np.int64)
            f[:, : len(tmpl)] = cn[:, list(tmpl)]
            blocks_nodes.append(f)
            blocks_cell.append(ids)
    if not blocks_nodes:
        return np.zeros((0, 4), np.int64), np.zeros(0, np.int64)
    return np.concatenate(blocks_nodes), np.concatenate(blocks_cell)


def pack_rows(key: np.ndarray) -> np.ndarray:
    """Pack rows of small non-negative-or--1 integers into fewer int64 columns.

    Lexicographic order and equality of the packed rows are those of the
    original rows (values are shifted by +1 so that the -1 padding packs too).
    """
    key = np.asarray(key, dtype=np.int64)
    if key.ndim != 2 or key.shape[0] == 0:
        return key.reshape(key.shape[0], -1)
    k = key + 1
    bits = max(1, int(k.max()).bit_length())
    per = max(1, 63 // bits)
    cols = []
    for c0 in range(0, k.shape[1], per):
        acc = np.zeros(k.shape[0], dtype=np.int64)
        for c in range(c0, min(c0 + per, k.shape[1])):
            acc = (acc << bits) | k[:, c]
        cols.append(acc)
    return np.stack(cols, axis=1)


def group_rows(key: np.ndarray):
    """Sort rows of an integer (m, k) array and group equal rows.

    Returns ``(order, group_start, group_count)``: ``key[order]`` is sorted,
    group g occupies ``order[group_start[g] : group_start[g] + group_count[g]]``.
    """
    m = key.shape[0]
    if m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    pk = pack_rows(key)
    order = np.lexsort(pk.T[::-1]) if pk.shape[1] > 1 else np.argsort(pk[:, 0], kind="stable")
    ks = pk[order]
    new = np.ones(m, dtype=bool)
    new[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    start = np.flatnonzero(new)
    count = np.diff(np.append(start, m))
    return order, start, count


def match_rows(table: np.ndarray, query: np.ndarray) -> np.ndarray:
    """For each row of ``query`` the index of the equal row of ``table`` (-1 if none).

    ``table`` rows must be unique.
    """
    nq = query.shape[0]
    if nq == 0:
        return np.zeros(0, np.int64)
    nt = table.shape[0]
    order, start, count = group_rows(np.concatenate([table, query]))
    gid = np.empty(nt + nq, dtype=np.int64)
    gid[order] = np.repeat(np.arange(start.size), count)
    lookup = np.full(start.size, -1, dtype=np.int64)
    lookup[gid[:nt]] = np.arange(nt)
    return lookup[gid[nt:]]


def unique_edges(cell_type, cell_node_ptr, cell_node_idx) -> np.ndarray:
    """Unique node pairs (i < j) joined by a cell edge, sorted, as (n_edges, 2)."""
    pairs = []
    for t in (TET, PYRAMID, PRISM, HEX):
        ids, cn = cells_of_type(cell_type, cell_node_ptr, cell_node_idx, t)
        if ids.size == 0:
            continue
        e = np.asarray(_EDGES[t])
        pairs.append(np.stack([cn[:, e[:, 0]], cn[:, e[:, 1]]], axis=-1).reshape(-1, 2))
    if not pairs:
        return np.zeros((0, 2), np.int64)
    p = np.concatenate(pairs)
    p.sort(axis=1)
    n = int(cell_node_idx.max()) + 1
    code = np.unique(p[:, 0] * n + p[:, 1])  # i * n + j < 2**63 for n < 3e9
    return np.ascontiguousarray(np.stack([code // n, code % n], axis=1), dtype=np.int64)
