"""The face-based unstructured mesh shared by the CFD solver and the mesh deformation.

The mesh contract (the project's Mesh contract documentation), in short: flat
C-contiguous float64/int64 arrays; a 2-D mesh is a one-cell-thick extrusion in z
whose front/back faces are in patches of kind "empty" (``mesh.ndim == 2``); interior faces come first,
sorted by left cell, then the boundary faces grouped by patch; baffles (embedded
zero-thickness surfaces) become two boundary faces per face, twins of each
other, in the baffle's patch.

Build a mesh from cells and named boundary faces with :meth:`Mesh.from_cells`,
from a file with :func:`fsi_core.mesh.read`, or with the generators in
:mod:`fsi_core.mesh.generate` and :mod:`fsi_core.mesh.gmsh_cases`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import logging
from typing import Iterable, Mapping, Sequence

import numpy as np

from fsi_core.config import check_array

from . import kernels
from .topology import (
    FACE_TEMPLATES,
    FLIP,
    HEX,
    N_TEMPLATE_FACES,
    NODES_PER_CELL,
    PRISM,
    PYRAMID,
    TET,
    canonical_face_keys,
    group_rows,
    local_faces,
    match_rows,
    unique_edges,
)

__all__ = ["Mesh", "Patch", "MeshError", "TET", "PYRAMID", "PRISM", "HEX"]

log = logging.getLogger(__name__)

_MAX_LISTED = 10  # how many offending cells/faces an error message lists


class MeshError(ValueError):
    """A mesh that cannot be used; ``cells`` / ``faces`` hold the offending ids.

    For errors found while building, ``faces`` are given as node tuples (the
    face does not have an index yet) in ``face_nodes``.
    """

    def __init__(self, message: str, *, cells=(), faces=(), face_nodes=()):
        super().__init__(message)
        self.cells = np.asarray(cells, dtype=np.int64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.face_nodes = [tuple(int(i) for i in f if i >= 0) for f in face_nodes]


@dataclasses.dataclass(frozen=True)
class Patch:
    """A contiguous range ``[start, stop)`` of boundary faces with one name.

    ``is_baffle``: faces of an embedded zero-thickness surface (both sides, see
    ``Mesh.baffle_twin``). ``is_empty``: the front/back patches of a 2-D
    (extruded) mesh, of boundary-condition kind "empty".
    """

    name: str
    start: int
    stop: int
    is_baffle: bool = False
    is_empty: bool = False

    @property
    def size(self) -> int:
        return self.stop - self.start

    @property
    def faces(self) -> slice:
        return slice(self.start, self.stop)


def _fmt_ids(ids) -> str:
    ids = [int(i) for i in ids]
    s = ", ".join(str(i) for i in ids[:_MAX_LISTED])
    return s + (f", ... ({len(ids)} in all)" if len(ids) > _MAX_LISTED else "")


def _pad_faces(name: str, faces) -> np.ndarray:
    """Boundary element node lists -> (m, 4) int64, -1 in column 3 for triangles."""
    if isinstance(faces, np.ndarray):
        faces = [faces]
    elif isinstance(faces, Sequence) and faces and np.ndim(faces[0]) == 1:
        faces = [np.asarray(faces)]  # one list of node tuples
    out = []
    for arr in faces:
        a = np.asarray(arr, dtype=np.int64)
        if a.size == 0:
            continue
        if a.ndim != 2 or a.shape[1] not in (3, 4):
            raise MeshError(f"boundary {name!r}: faces must be (m, 3) triangles or (m, 4) "
                            f"quadrilaterals, got shape {a.shape}")
        p = np.full((a.shape[0], 4), -1, dtype=np.int64)
        p[:, : a.shape[1]] = a
        out.append(p)
    return np.concatenate(out) if out else np.zeros((0, 4), np.int64)


def _csr_from_padded(fnodes: np.ndarray):
    nv = np.where(fnodes[:, 3] < 0, 3, 4).astype(np.int64)
    ptr = np.zeros(fnodes.shape[0] + 1, dtype=np.int64)
    np.cumsum(nv, out=ptr[1:])
    idx = np.ascontiguousarray(fnodes[fnodes >= 0], dtype=np.int64)
    return ptr, idx


class Mesh:
    """Face-based unstructured mesh (the mesh contract).

    Attributes
    ----------
    nodes : (n_nodes, 3) float64
        Current node coordinates; every geometric array is a function of them
        (:meth:`update_geometry`). ``nodes_ref`` keeps the reference positions.
    cell_type : (n_cells,) int8
        TET=0, PYRAMID=1, PRISM=2 (meshio "wedge"), HEX=3.
    cell_node_ptr, cell_node_idx : int64
        CSR cell -> nodes, meshio node order, every cell positively oriented.
    face_node_ptr, face_node_idx : int64
        CSR face -> nodes, ordered so the area vector points from left to right.
    face_left, face_right : (n_faces,) int64
        Owner and neighbour cell (-1 on boundary faces).
    n_interior : int
        Faces ``[0, n_interior)`` are interior, sorted by left cell.
    patches : tuple of Patch
        Boundary faces grouped by name, each a contiguous range.
    baffle_twin : (n_faces,) int64
        The face on the other side of a baffle (-1 elsewhere).
    cell_face_ptr, cell_face_idx, cell_face_sign
        CSR cell -> faces with sign +1 (cell is left) / -1 (cell is right).
    face_area_vec, face_area, face_normal, face_centre, cell_volume, cell_centroid
        Geometry, see :mod:`fsi_core.mesh.kernels` for the exact definitions.
    ndim : int
        3, or 2 for a one-layer extrusion in z (front/back patches "empty").
    extrude_pairs : (n_nodes // 2, 2) int64 or None
        For ``ndim == 2``: node ids (z = z0, z = z0 + dz) of each 2-D node.
    """

    def __init__(self, *, nodes, cell_type, cell_node_ptr, cell_node_idx, face_node_ptr,
                 face_node_idx, face_left, face_right, patches, baffle_twin=None, ndim=3,
                 extrude_pairs=None, check=True):
        self.nodes = check_array("nodes", nodes, shape=(None, 3)).copy()
        self.nodes_ref = self.nodes.copy()
        self.cell_type = np.ascontiguousarray(cell_type, dtype=np.int8)
        self.cell_node_ptr = np.ascontiguousarray(cell_node_ptr, dtype=np.int64)
        self.cell_node_idx = np.ascontiguousarray(cell_node_idx, dtype=np.int64)
        self.face_node_ptr = np.ascontiguousarray(face_node_ptr, dtype=np.int64)
        self.face_node_idx = np.ascontiguousarray(face_node_idx, dtype=np.int64)
        self.face_left = np.ascontiguousarray(face_left, dtype=np.int64)
        self.face_right = np.ascontiguousarray(face_right, dtype=np.int64)
        self.patches = tuple(patches)
        nf = self.face_left.shape[0]
        self.baffle_twin = (np.full(nf, -1, np.int64) if baffle_twin is None
                            else np.ascontiguousarray(baffle_twin, dtype=np.int64))
        if ndim not in (2, 3):
            raise MeshError(f"ndim = {ndim!r}: must be 2 or 3")
        self.ndim = int(ndim)
        self.extrude_pairs = (None if extrude_pairs is None
                              else np.ascontiguousarray(extrude_pairs, dtype=np.int64))
        self.n_nodes = self.nodes.shape[0]
        self.n_cells = self.cell_type.shape[0]
        self.n_faces = nf
        self.n_interior = int(np.count_nonzero(self.face_right >= 0))
        if np.any(self.face_right[: self.n_interior] < 0) or np.any(self.face_right[self.n_interior:] >= 0):
            raise MeshError("interior faces must come first (face_right >= 0 on [0, n_interior))")
        self._build_cell_faces()
        n = self.n_faces
        self.face_area_vec = np.zeros((n, 3))
        self.face_area = np.zeros(n)
        self.face_normal = np.zeros((n, 3))
        self.face_centre = np.zeros((n, 3))
        self.cell_volume = np.zeros(self.n_cells)
        self.cell_centroid = np.zeros((self.n_cells, 3))
        self.update_geometry()
        if check:
            self.check()

    # ------------------------------------------------------------------ build
    @classmethod
    def from_cells(cls, nodes, cell_type, cell_node_ptr, cell_node_idx,
                   boundary: Mapping[str, object], *, baffles: Iterable[str] = (),
                   empty: Iterable[str] = (), ndim: int = 3, extrude_pairs=None,
                   internal: str = "warn", check: bool = True) -> "Mesh":
        """Build the face structure from cells and named boundary faces.

        Parameters
        ----------
        nodes : (n_nodes, 3) array
        cell_type, cell_node_ptr, cell_node_idx : arrays
            Cells in CSR form, meshio node order; negatively oriented cells are
            re-ordered (orientation is a node-order convention).
        boundary : mapping name -> faces
            Faces of each physical group as (m, 3) and/or (m, 4) node arrays
            (or a list of them). Patch order follows the mapping order.
        baffles : names in ``boundary`` that are embedded zero-thickness
            surfaces: their faces must be interior faces of the volume mesh and
            each becomes two wall faces, one per side.
        empty : names of the 2-D front/back patches (kind "empty").
        internal : "warn" or "error": what to do with a non-baffle group whose
            faces lie inside the volume (they are left as interior faces).
        check : refuse inverted/zero-volume cells (see :meth:`check`).

        Raises
        ------
        MeshError
            Non-manifold faces (shared by > 2 cells), inconsistent cells,
            boundary faces in no group, group faces that are not cell faces,
            faces in two groups, invalid cells; the message names them.
        """
        nodes = check_array("nodes", nodes, shape=(None, 3))
        cell_type = np.ascontiguousarray(cell_type, dtype=np.int8)
        cell_node_ptr = np.ascontiguousarray(cell_node_ptr, dtype=np.int64)
        cell_node_idx = np.array(cell_node_idx, dtype=np.int64)  # copy: may be re-ordered
        nc = cell_type.shape[0]
        if cell_node_ptr.shape != (nc + 1,):
            raise MeshError(f"cell_node_ptr: expected shape ({nc + 1},), got {cell_node_ptr.shape}")
        if nc == 0:
            raise MeshError("mesh has no cells")
        bad = np.flatnonzero((cell_type < 0) | (cell_type > 3))
        if bad.size:
            raise MeshError(f"unknown cell type {int(cell_type[bad[0]])} in cells {_fmt_ids(bad)}",
                            cells=bad)
        nv = np.diff(cell_node_ptr)
        bad = np.flatnonzero(nv != NODES_PER_CELL[cell_type])
        if bad.size:
            raise MeshError(f"cells {_fmt_ids(bad)} have a node count that does not match their type",
                            cells=bad)
        if cell_node_idx.size and (cell_node_idx.min() < 0 or cell_node_idx.max() >= nodes.shape[0]):
            raise MeshError("cell_node_idx refers to nodes outside [0, n_nodes)")
        baffles = tuple(baffles)
        empty = tuple(empty)
        for nm in baffles + empty:
            if nm not in boundary:
                raise MeshError(f"patch {nm!r} is declared baffle/empty but is not in the boundary "
                                f"groups {list(boundary)}")

        # -- orientation: flip cells whose local faces point inwards
        vol = np.empty(nc)
        vmin = np.empty(nc)
        kernels.cell_volume_check(cell_type, cell_node_ptr, cell_node_idx, FACE_TEMPLATES,
                                  N_TEMPLATE_FACES, nodes, vol, vmin)
        # (near-)zero volumes are left alone: refused later by name, not "fixed"
        neg = vol < -1e-12 * float(np.mean(np.abs(vol)))
        for t in (TET, PYRAMID, PRISM, HEX):
            ids = np.flatnonzero(neg & (cell_type == t))
            if ids.size:
                pos = cell_node_ptr[ids][:, None] + np.arange(NODES_PER_CELL[t])
                cell_node_idx[pos] = cell_node_idx[pos[:, FLIP[t]]]

        # -- local faces and matching
        fnodes, fcell = local_faces(cell_type, cell_node_ptr, cell_node_idx)
        key, rev = canonical_face_keys(fnodes)
        order, gstart, gcount = group_rows(key)
        bad = np.flatnonzero(gcount > 2)
        if bad.size:
            msg = []
            for g in bad[:_MAX_LISTED]:
                members = order[gstart[g]: gstart[g] + gcount[g]]
                msg.append(f"nodes {tuple(int(i) for i in fnodes[members[0]] if i >= 0)} "
                           f"shared by cells {sorted(int(c) for c in fcell[members])}")
            cells = np.unique(np.concatenate([fcell[order[gstart[g]: gstart[g] + gcount[g]]]
                                              for g in bad]))
            raise MeshError(f"{bad.size} non-manifold face(s) (shared by more than 2 cells): "
                            + "; ".join(msg), cells=cells,
                            face_nodes=[fnodes[order[gstart[g]]] for g in bad])
        first = order[gstart]
        second = np.where(gcount == 2, order[np.minimum(gstart + 1, order.size - 1)], -1)
        two = gcount == 2
        bad = np.flatnonzero(two & ((rev[first] == rev[np.maximum(second, 0)])
                                    | (fcell[first] == fcell[np.maximum(second, 0)])))
        if bad.size:
            cells = np.unique(np.concatenate([fcell[first[bad]], fcell[second[bad]]]))
            raise MeshError(f"{bad.size} face(s) seen with the same orientation by both cells "
                            f"(overlapping or folded cells {_fmt_ids(cells)})", cells=cells,
                            face_nodes=fnodes[first[bad]])
        gkey = key[first]
        ng = gkey.shape[0]

        # -- assign physical groups to grouped faces
        gpatch = np.full(ng, -1, dtype=np.int64)
        names = list(boundary)
        for p, nm in enumerate(names):
            ef = _pad_faces(nm, boundary[nm])
            if ef.size and (np.any(ef[:, :3] < 0) or ef.max() >= nodes.shape[0]):
                raise MeshError(f"boundary {nm!r}: node ids outside [0, n_nodes)")
            ek, _ = canonical_face_keys(ef)
            g = match_rows(gkey, ek)
            miss = np.flatnonzero(g < 0)
            if miss.size:
                raise MeshError(f"boundary {nm!r}: {miss.size} face(s) are not faces of any cell, "
                                f"e.g. nodes {tuple(int(i) for i in ef[miss[0]] if i >= 0)}",
                                face_nodes=ef[miss])
            gu, cnt = np.unique(g, return_counts=True)
            dup = gu[(cnt > 1) | (gpatch[gu] >= 0)]
            if dup.size:
                others = sorted({names[i] for i in gpatch[dup] if i >= 0} | {nm})
                raise MeshError(f"{dup.size} face(s) belong to more than one boundary group "
                                f"({others}), e.g. nodes "
                                f"{tuple(int(i) for i in fnodes[first[dup[0]]] if i >= 0)}",
                                face_nodes=fnodes[first[dup]])
            inner = gu[gcount[gu] == 2]
            if nm in baffles:
                outer = gu[gcount[gu] == 1]
                if outer.size:
                    raise MeshError(f"baffle {nm!r}: {outer.size} face(s) lie on the domain boundary "
                                    "(a baffle must be embedded in the volume), e.g. nodes "
                                    f"{tuple(int(i) for i in fnodes[first[outer[0]]] if i >= 0)}",
                                    face_nodes=fnodes[first[outer]])
                gpatch[gu] = p
            else:
                if inner.size:
                    msg = (f"boundary group {nm!r}: {inner.size} of its {gu.size} faces are interior "
                           "faces (declare it as a baffle to split it)")
                    if internal == "error":
                        raise MeshError(msg, face_nodes=fnodes[first[inner]])
                    log.warning("%s; they stay interior faces", msg)
                gpatch[gu[gcount[gu] == 1]] = p
        lost = np.flatnonzero((gcount == 1) & (gpatch < 0))
        if lost.size:
            xs = [nodes[fnodes[first[g]][fnodes[first[g]] >= 0]].mean(axis=0) for g in lost[:3]]
            raise MeshError(f"{lost.size} boundary face(s) are in no physical group, e.g. nodes "
                            f"{tuple(int(i) for i in fnodes[first[lost[0]]] if i >= 0)} (cell "
                            f"{int(fcell[first[lost[0]]])}) at "
                            + ", ".join(np.array2string(x, precision=4) for x in xs),
                            cells=fcell[first[lost]], face_nodes=fnodes[first[lost]])

        # -- interior faces (not baffles): left = lower cell index, sorted by (left, right)
        is_baffle_patch = np.array([nm in baffles for nm in names] + [False])
        inner = np.flatnonzero(two & ~is_baffle_patch[gpatch])
        c1 = fcell[first[inner]]
        c2 = fcell[second[inner]]
        left = np.minimum(c1, c2)
        right = np.maximum(c1, c2)
        src = np.where(c1 <= c2, first[inner], second[inner])
        o = np.lexsort((right, left))
        f_nodes = [fnodes[src[o]]]
        f_left = [left[o]]
        f_right = [right[o]]
        f_twin = [np.full(inner.size, -1, np.int64)]
        patches = []
        pos = inner.size
        empty_set = set(empty)
        for p, nm in enumerate(names):
            gs = np.flatnonzero(gpatch == p)
            if nm in baffles:
                a = first[gs]
                b = second[gs]
                srcs = np.concatenate([a, b])
                cells = fcell[srcs]
                partner = np.concatenate([np.arange(gs.size) + gs.size, np.arange(gs.size)])
                o = np.lexsort((np.arange(srcs.size), cells))
                inv = np.empty_like(o)
                inv[o] = np.arange(o.size)
                twin = pos + inv[partner[o]]
                f_nodes.append(fnodes[srcs[o]])
                f_left.append(cells[o])
                f_right.append(np.full(srcs.size, -1, np.int64))
                f_twin.append(twin)
                n_here = srcs.size
            else:
                srcs = first[gs]
                cells = fcell[srcs]
                o = np.argsort(cells, kind="stable")
                f_nodes.append(fnodes[srcs[o]])
                f_left.append(cells[o])
                f_right.append(np.full(srcs.size, -1, np.int64))
                f_twin.append(np.full(srcs.size, -1, np.int64))
                n_here = srcs.size
            if n_here == 0:
                log.warning("boundary group %r has no faces", nm)
            patches.append(Patch(nm, pos, pos + n_here, is_baffle=nm in baffles,
                                 is_empty=nm in empty_set))
            pos += n_here
        allnodes = np.concatenate(f_nodes)
        fptr, fidx = _csr_from_padded(allnodes)
        return cls(nodes=nodes, cell_type=cell_type, cell_node_ptr=cell_node_ptr,
                   cell_node_idx=cell_node_idx, face_node_ptr=fptr, face_node_idx=fidx,
                   face_left=np.concatenate(f_left), face_right=np.concatenate(f_right),
                   patches=patches, baffle_twin=np.concatenate(f_twin), ndim=ndim,
                   extrude_pairs=extrude_pairs, check=check)

    def _build_cell_faces(self):
        nf = self.n_faces
        ni = self.n_interior
        cells = np.concatenate([self.face_left, self.face_right[:ni]])
        faces = np.concatenate([np.arange(nf), np.arange(ni)])
        sign = np.concatenate([np.ones(nf), -np.ones(ni)])
        o = np.lexsort((faces, cells))
        self.cell_face_ptr = np.zeros(self.n_cells + 1, dtype=np.int64)
        np.cumsum(np.bincount(cells, minlength=self.n_cells), out=self.cell_face_ptr[1:])
        self.cell_face_idx = np.ascontiguousarray(faces[o], dtype=np.int64)
        self.cell_face_sign = np.ascontiguousarray(sign[o])

    # --------------------------------------------------------------- geometry
    def update_geometry(self, nodes=None) -> None:
        """Recompute every geometric array from the node coordinates, in place.

        Parameters
        ----------
        nodes : (n_nodes, 3) array, optional
            New coordinates, copied into ``self.nodes`` (array identity kept).
        """
        if nodes is not None:
            nodes = np.asarray(nodes, dtype=np.float64)
            if nodes.shape != self.nodes.shape:
                raise MeshError(f"nodes: expected shape {self.nodes.shape}, got {nodes.shape}")
            np.copyto(self.nodes, nodes)
        kernels.face_geometry(self.face_node_ptr, self.face_node_idx, self.nodes,
                              self.face_area_vec, self.face_area, self.face_normal, self.face_centre)
        kernels.cell_geometry(self.cell_node_ptr, self.cell_node_idx, self.cell_face_ptr,
                              self.cell_face_idx, self.cell_face_sign, self.face_node_ptr,
                              self.face_node_idx, self.nodes, self.cell_volume, self.cell_centroid)

    def cell_volume_check(self, nodes=None):
        """Signed volume and smallest signed sub-tetrahedron of every cell.

        Returns ``(volume, min_subvolume)`` for ``nodes`` (default: current).
        """
        x = self.nodes if nodes is None else np.ascontiguousarray(nodes, dtype=np.float64)
        vol = np.empty(self.n_cells)
        vmin = np.empty(self.n_cells)
        kernels.cell_volume_check(self.cell_type, self.cell_node_ptr, self.cell_node_idx,
                                  FACE_TEMPLATES, N_TEMPLATE_FACES, x, vol, vmin)
        return vol, vmin

    def invalid_cells(self, nodes=None, rel_tol: float = 1e-12) -> np.ndarray:
        """Ids of inverted, tangled or (near-)zero-volume cells.

        A cell is invalid when any of its sub-tetrahedra (see kernels) has a
        signed volume <= ``rel_tol`` times the mean reference cell volume
        (``rel_tol`` ~ 1e-12: far below any real cell, above round-off of a
        degenerate one).
        """
        _, vmin = self.cell_volume_check(nodes)
        return np.flatnonzero(~(vmin > rel_tol * self._ref_volume_scale))

    @functools.cached_property
    def _ref_volume_scale(self) -> float:
        """Mean |cell volume| of the reference mesh."""
        vol, _ = self.cell_volume_check(self.nodes_ref)
        return float(np.mean(np.abs(vol)))

    def face_swept_volume(self, x_old, x_new, out=None) -> np.ndarray:
        """Volume swept by every face from ``x_old`` to ``x_new`` (see kernels)."""
        if out is None:
            out = np.empty(self.n_faces)
        kernels.face_swept_volume(self.face_node_ptr, self.face_node_idx,
                                  np.ascontiguousarray(x_old, dtype=np.float64),
                                  np.ascontiguousarray(x_new, dtype=np.float64), out)
        return out

    def check(self) -> None:
        """Refuse inverted, tangled and zero-volume cells (MeshError naming them)."""
        vol, vmin = self.cell_volume_check()
        scale = float(np.mean(np.abs(vol)))
        bad = np.flatnonzero(~(vmin > 1e-12 * scale))
        if bad.size:
            zero = bad[np.abs(vol[bad]) <= 1e-12 * scale]
            inv = np.setdiff1d(bad, zero)
            parts = []
            if zero.size:
                parts.append(f"{zero.size} zero-volume cell(s) {_fmt_ids(zero)}")
            if inv.size:
                parts.append(f"{inv.size} inverted or tangled cell(s) {_fmt_ids(inv)} "
                             f"(min sub-tetrahedron volume {vmin[inv].min():.3e})")
            raise MeshError("invalid cells: " + "; ".join(parts), cells=bad)

    # ---------------------------------------------------------------- queries
    def patch(self, name: str) -> Patch:
        """The patch called ``name``."""
        for p in self.patches:
            if p.name == name:
                return p
        raise KeyError(f"no patch {name!r}; patches are {[p.name for p in self.patches]}")

    @property
    def patch_names(self) -> list[str]:
        return [p.name for p in self.patches]

    @property
    def empty_patches(self) -> list[str]:
        """Names of the front/back patches of a 2-D mesh (kind "empty")."""
        return [p.name for p in self.patches if p.is_empty]

    def faces_of(self, names) -> np.ndarray:
        """Face ids of the patches ``names`` (a name or a list of names)."""
        if isinstance(names, str):
            names = [names]
        ps = [self.patch(n) for n in names]
        if not ps:
            return np.zeros(0, np.int64)
        return np.concatenate([np.arange(p.start, p.stop) for p in ps])

    def boundary_nodes(self, patch_names=None, *, include_empty: bool = False) -> np.ndarray:
        """Sorted unique node ids on the given patches.

        ``patch_names``: a name, a list of names, or None for every boundary
        patch (the empty front/back patches only with ``include_empty``).
        """
        if patch_names is None:
            patch_names = [p.name for p in self.patches if include_empty or not p.is_empty]
        faces = self.faces_of(patch_names)
        if faces.size == 0:
            return np.zeros(0, np.int64)
        ptr = self.face_node_ptr
        lens = ptr[faces + 1] - ptr[faces]
        pos = np.repeat(ptr[faces], lens) + (np.arange(lens.sum()) - np.repeat(np.cumsum(lens) - lens, lens))
        return np.unique(self.face_node_idx[pos])

    @functools.cached_property
    def edges(self) -> np.ndarray:
        """Unique node pairs (i < j) joined by a cell edge, (n_edges, 2) int64."""
        return unique_edges(self.cell_type, self.cell_node_ptr, self.cell_node_idx)

    def hash(self) -> str:
        """SHA-256 of the connectivity, the patches and the reference node coordinates."""
        h = hashlib.sha256()
        for a in (self.cell_type, self.cell_node_ptr, self.cell_node_idx, self.face_node_ptr,
                  self.face_node_idx, self.face_left, self.face_right, self.baffle_twin,
                  self.nodes_ref):
            h.update(str(a.dtype).encode())
            h.update(str(a.shape).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr([(p.name, p.start, p.stop, p.is_baffle, p.is_empty)
                       for p in self.patches]).encode())
        h.update(str(self.ndim).encode())
        return h.hexdigest()

    def quality(self):
        """Quality report; see :func:`fsi_core.mesh.quality.mesh_quality`."""
        from .quality import mesh_quality
        return mesh_quality(self)

    def renumber(self, *, nodes: bool = True) -> "Mesh":
        """Reverse Cuthill-McKee renumbering; see :func:`fsi_core.mesh.renumber.renumber`."""
        from .renumber import renumber
        return renumber(self, nodes=nodes)

    def to_meshio(self, cell_data=None, point_data=None):
        """A ``meshio.Mesh`` of the cells (see :func:`fsi_core.mesh.io.to_meshio`)."""
        from .io import to_meshio
        return to_meshio(self, cell_data=cell_data, point_data=point_data)

    def boundary_faces(self, patch_names=None) -> dict:
        """``{name: (m, 4) node array, -1 padded}`` of each patch (one side per baffle face)."""
        out = {}
        ptr = self.face_node_ptr
        for p in self.patches:
            if patch_names is not None and p.name not in patch_names:
                continue
            f = np.arange(p.start, p.stop)
            if p.is_baffle:
                f = f[self.baffle_twin[f] > f]
            arr = np.full((f.size, 4), -1, dtype=np.int64)
            lens = ptr[f + 1] - ptr[f]
            for k in range(4):
                ok = lens > k
                arr[ok, k] = self.face_node_idx[ptr[f[ok]] + k]
            out[p.name] = arr
        return out

    def __repr__(self) -> str:
        kinds = np.bincount(self.cell_type, minlength=4)
        names = ["tet", "pyramid", "prism", "hex"]
        cells = ", ".join(f"{k} {n}" for k, n in zip(kinds, names) if k)
        return (f"Mesh(ndim={self.ndim}, {self.n_nodes} nodes, {self.n_cells} cells [{cells}], "
                f"{self.n_faces} faces ({self.n_interior} interior), patches "
                f"{[p.name for p in self.patches]})")
