"""Structured mesh generators (no gmsh needed) and the 2-D -> one-layer extrusion.

* :func:`box` -- a box of hexahedra, tetrahedra (6 per hex, Kuhn split),
  prisms (2 per hex) or pyramids (6 per hex about its centre), with patches
  ``xmin, xmax, ymin, ymax, zmin, zmax`` (renamable, mergeable).
* :func:`rectangle` -- a 2-D rectangle of quadrilaterals or triangles extruded
  one layer in z (``ndim == 2``), patches ``xmin, xmax, ymin, ymax`` plus the
  "empty" ``front`` (z = dz) and ``back`` (z = 0).
* :func:`extrude_2d` -- the extrusion used by the readers for 2-D meshes.

Optional random perturbation of the interior nodes (``perturb``, a fraction of
the local spacing, deterministic through ``seed``) gives irregular meshes for
free-stream-preservation and GCL tests.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from fsi_core.config import ConfigError

from .mesh import Mesh
from .topology import HEX, PRISM, PYRAMID, TET, canonical_face_keys, group_rows, local_faces

__all__ = ["box", "rectangle", "extrude_2d", "channel"]

_BOX_CELLS = ("hex", "tet", "prism", "pyramid")


def _rename(faces_by_side: Mapping[str, list], names: Mapping[str, str] | None) -> dict:
    """Rename/merge the default side names; order of first appearance kept."""
    names = dict(names or {})
    unknown = set(names) - set(faces_by_side)
    if unknown:
        raise ConfigError(f"names: unknown side(s) {sorted(unknown)}; sides are {list(faces_by_side)}")
    out: dict[str, list] = {}
    for side, faces in faces_by_side.items():
        out.setdefault(names.get(side, side), []).extend(faces)
    return out


def _check_counts(**counts):
    for k, v in counts.items():
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise ConfigError(f"{k} = {v!r}: must be an integer >= 1")


def _check_lengths(**lengths):
    for k, v in lengths.items():
        if not np.isfinite(v) or v <= 0:
            raise ConfigError(f"{k} = {v!r}: must be > 0")


def _boundary_by_plane(nodes, cell_type, ptr, idx, lo, hi):
    """Boundary faces of a box-shaped cell set, sorted to the six planes."""
    fnodes, _ = local_faces(cell_type, ptr, idx)
    key, _ = canonical_face_keys(fnodes)
    order, start, count = group_rows(key)
    bf = fnodes[order[start[count == 1]]]
    nv = np.where(bf[:, 3] < 0, 3, 4)
    c = np.where(bf[..., None] >= 0, nodes[np.maximum(bf, 0)], 0.0).sum(axis=1) / nv[:, None]
    tol = 1e-9 * float(np.max(hi - lo))
    sides = {}
    for d, ax in enumerate("xyz"):
        sides[ax + "min"] = bf[np.abs(c[:, d] - lo[d]) < tol]
        sides[ax + "max"] = bf[np.abs(c[:, d] - hi[d]) < tol]
    return sides


def _perturb(points, interior, spacing, perturb, seed):
    if perturb == 0.0:
        return points
    if not 0.0 <= perturb < 0.5:
        raise ConfigError(f"perturb = {perturb!r}: must lie in [0, 0.5) (fraction of the spacing)")
    rng = np.random.default_rng(seed)
    d = rng.uniform(-perturb, perturb, size=(int(interior.sum()), points.shape[1]))
    points = points.copy()
    points[interior] += d * np.asarray(spacing)[None, :]
    return points


def box(nx: int, ny: int, nz: int, *, lengths=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0),
        cell: str = "hex", perturb: float = 0.0, seed: int = 0,
        names: Mapping[str, str] | None = None, baffles=(), check: bool = True) -> Mesh:
    """A box ``origin + [0, Lx] x [0, Ly] x [0, Lz]`` of ``nx * ny * nz`` blocks.

    Parameters
    ----------
    nx, ny, nz : int
        Blocks per direction; each block is one hex, 6 tets, 2 prisms or 6
        pyramids (``cell``).
    lengths, origin : 3-sequences
    cell : {"hex", "tet", "prism", "pyramid"}
    perturb : float
        Random displacement of interior nodes, as a fraction (< 0.5) of the
        spacing in each direction.
    seed : int
    names : mapping
        Renames the sides (``{"ymin": "wall", "ymax": "wall"}`` merges two).
    baffles : names of patches that are baffles (for custom boundaries).
    """
    _check_counts(nx=nx, ny=ny, nz=nz)
    if cell not in _BOX_CELLS:
        raise ConfigError(f"cell = {cell!r}: must be one of {list(_BOX_CELLS)}")
    L = np.asarray(lengths, dtype=float)
    o = np.asarray(origin, dtype=float)
    _check_lengths(Lx=L[0], Ly=L[1], Lz=L[2])
    h = L / np.array([nx, ny, nz])
    gx, gy, gz = (np.linspace(0, L[d], n + 1) + o[d] for d, n in enumerate((nx, ny, nz)))
    X, Y, Z = np.meshgrid(gx, gy, gz, indexing="ij")
    nodes = np.stack([X.ravel(order="F"), Y.ravel(order="F"), Z.ravel(order="F")], axis=1)

    def nid(i, j, k):
        return i + (nx + 1) * (j + (ny + 1) * k)

    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    i, j, k = i.ravel(order="F"), j.ravel(order="F"), k.ravel(order="F")
    hexes = np.stack([nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k), nid(i, j + 1, k),
                      nid(i, j, k + 1), nid(i + 1, j, k + 1), nid(i + 1, j + 1, k + 1),
                      nid(i, j + 1, k + 1)], axis=1)
    interior = np.ones(nodes.shape[0], dtype=bool)
    for d in range(3):
        interior &= (np.abs(nodes[:, d] - o[d]) > 1e-12 * L[d]) & (np.abs(nodes[:, d] - o[d] - L[d]) > 1e-12 * L[d])
    nodes = _perturb(nodes, interior, h, perturb, seed)
    if cell == "hex":
        conn, ctype, nv = hexes, HEX, 8
    elif cell == "tet":
        # Kuhn (Freudenthal) split about the diagonal 0-6: conforming for translated blocks
        t = np.array([(0, 1, 2, 6), (0, 2, 3, 6), (0, 3, 7, 6), (0, 7, 4, 6), (0, 4, 5, 6), (0, 5, 1, 6)])
        conn, ctype, nv = hexes[:, t].reshape(-1, 4), TET, 4
    elif cell == "prism":
        t = np.array([(0, 1, 2, 4, 5, 6), (0, 2, 3, 4, 6, 7)])
        conn, ctype, nv = hexes[:, t].reshape(-1, 6), PRISM, 6
    else:  # pyramid: apex at the block centre (a new interior node)
        centre = nodes[hexes].mean(axis=1)
        cid = nodes.shape[0] + np.arange(hexes.shape[0])
        nodes = np.vstack([nodes, centre])
        quads = np.array([(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)])
        base = hexes[:, quads]  # (m, 6, 4) outward quads; pyramid base must face away from apex
        base = base[:, :, ::-1]
        conn = np.concatenate([base, np.repeat(cid[:, None, None], 6, axis=1)], axis=2).reshape(-1, 5)
        ctype, nv = PYRAMID, 5
    nc = conn.shape[0]
    cell_type = np.full(nc, ctype, dtype=np.int8)
    ptr = np.arange(nc + 1, dtype=np.int64) * nv
    idx = np.ascontiguousarray(conn.ravel(), dtype=np.int64)
    sides = _boundary_by_plane(nodes, cell_type, ptr, idx, o, o + L)
    boundary = _rename({s: [f] for s, f in sides.items()}, names)
    return Mesh.from_cells(nodes, cell_type, ptr, idx, boundary, baffles=baffles, check=check)


def extrude_2d(points, triangles=None, quads=None, boundary_lines: Mapping[str, np.ndarray] | None = None,
               *, dz: float = 1.0, z0: float = 0.0, front: str = "front", back: str = "back",
               baffles=(), check: bool = True) -> Mesh:
    """Extrude a planar (x-y) triangle/quad mesh one layer in z (``ndim == 2``).

    Triangles become prisms, quadrilaterals hexahedra, boundary lines (named,
    (m, 2) node pairs) quadrilateral side faces; the z = z0 and z = z0 + dz
    copies of the 2-D cells form the "empty" patches ``back`` and ``front``.
    Node ``i`` of the 2-D mesh becomes nodes ``i`` (z0) and ``i + n`` (z0 + dz),
    recorded in ``mesh.extrude_pairs``. ``baffles`` names boundary-line groups
    that are curves embedded in the 2-D mesh (zero-thickness walls).
    """
    _check_lengths(dz=dz)
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ConfigError(f"points: expected shape (n, 2) or (n, 3), got {p.shape}")
    n = p.shape[0]
    tri = np.zeros((0, 3), np.int64) if triangles is None else np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    qua = np.zeros((0, 4), np.int64) if quads is None else np.asarray(quads, dtype=np.int64).reshape(-1, 4)
    if tri.shape[0] + qua.shape[0] == 0:
        raise ConfigError("extrude_2d: no triangles or quadrilaterals given")
    nodes = np.zeros((2 * n, 3))
    nodes[:n, :2] = p[:, :2]
    nodes[n:, :2] = p[:, :2]
    nodes[:n, 2] = z0
    nodes[n:, 2] = z0 + dz
    wedges = np.concatenate([tri, tri + n], axis=1)
    hexes = np.concatenate([qua, qua + n], axis=1)
    cell_type = np.concatenate([np.full(tri.shape[0], PRISM, np.int8), np.full(qua.shape[0], HEX, np.int8)])
    nv = np.where(cell_type == PRISM, 6, 8)
    ptr = np.zeros(cell_type.size + 1, dtype=np.int64)
    np.cumsum(nv, out=ptr[1:])
    idx = np.concatenate([wedges.ravel(), hexes.ravel()]).astype(np.int64)
    boundary = {}
    for name, lines in (boundary_lines or {}).items():
        ln = np.asarray(lines, dtype=np.int64).reshape(-1, 2)
        boundary[name] = [np.stack([ln[:, 0], ln[:, 1], ln[:, 1] + n, ln[:, 0] + n], axis=1)]
    for name in (front, back):
        if name in boundary:
            raise ConfigError(f"boundary name {name!r} is reserved for the empty front/back patch")
    boundary[back] = [tri, qua]
    boundary[front] = [tri + n, qua + n]
    pairs = np.stack([np.arange(n), np.arange(n) + n], axis=1)
    return Mesh.from_cells(nodes, cell_type, ptr, idx, boundary, baffles=baffles,
                           empty=(front, back), ndim=2, extrude_pairs=pairs, check=check)


def rectangle(nx: int, ny: int, *, lengths=(1.0, 1.0), origin=(0.0, 0.0), cell: str = "quad",
              dz: float = 1.0, perturb: float = 0.0, seed: int = 0,
              names: Mapping[str, str] | None = None, check: bool = True) -> Mesh:
    """A 2-D rectangle of ``nx * ny`` quads (or 2 triangles per quad), extruded one layer.

    ``cell="tri"`` splits every quad along alternating diagonals (a "union jack"
    free pattern that is not aligned with one direction). Sides ``xmin, xmax,
    ymin, ymax`` (renamable/mergeable via ``names``), empty ``front``/``back``.
    """
    _check_counts(nx=nx, ny=ny)
    if cell not in ("quad", "tri"):
        raise ConfigError(f"cell = {cell!r}: must be 'quad' or 'tri'")
    L = np.asarray(lengths, dtype=float)
    o = np.asarray(origin, dtype=float)
    _check_lengths(Lx=L[0], Ly=L[1])
    gx = o[0] + np.linspace(0, L[0], nx + 1)
    gy = o[1] + np.linspace(0, L[1], ny + 1)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    pts = np.stack([X.ravel(order="F"), Y.ravel(order="F")], axis=1)

    def nid(i, j):
        return i + (nx + 1) * j

    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(order="F"), j.ravel(order="F")
    q = np.stack([nid(i, j), nid(i + 1, j), nid(i + 1, j + 1), nid(i, j + 1)], axis=1)
    ii, jj = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="ij")
    ii, jj = ii.ravel(order="F"), jj.ravel(order="F")
    interior = (ii > 0) & (ii < nx) & (jj > 0) & (jj < ny)
    pts = _perturb(pts, interior, L / np.array([nx, ny]), perturb, seed)
    tris = quads = None
    if cell == "quad":
        quads = q
    else:
        alt = ((i + j) % 2 == 0)[:, None]
        t1 = np.where(alt, q[:, [0, 1, 2]], q[:, [0, 1, 3]])
        t2 = np.where(alt, q[:, [0, 2, 3]], q[:, [1, 2, 3]])
        tris = np.concatenate([t1, t2])
    a = np.arange(nx)
    b = np.arange(ny)
    lines = {
        "xmin": np.stack([nid(0, b), nid(0, b + 1)], axis=1),
        "xmax": np.stack([nid(nx, b), nid(nx, b + 1)], axis=1),
        "ymin": np.stack([nid(a, 0), nid(a + 1, 0)], axis=1),
        "ymax": np.stack([nid(a, ny), nid(a + 1, ny)], axis=1),
    }
    lines = {k: np.concatenate(v) for k, v in _rename({s: [f] for s, f in lines.items()}, names).items()}
    return extrude_2d(pts, tris, quads, lines, dz=dz, check=check)


def channel(n_cells: int, *, length: float = 1.0, height: float | None = None,
            x0: float = 0.0) -> Mesh:
    """Quasi-1-D channel (e.g. the Sod shock tube): ``n_cells`` x 1 quads, extruded.

    Patches ``left`` (x = x0), ``right`` (x = x0 + length), ``wall`` (top and
    bottom, slip walls) and the empty ``front``/``back``. The height and the
    extrusion thickness default to one cell length (square cells).
    """
    _check_counts(n_cells=n_cells)
    _check_lengths(length=length)
    h = length / n_cells if height is None else height
    _check_lengths(height=h)
    return rectangle(n_cells, 1, lengths=(length, h), origin=(x0, 0.0), dz=h,
                     names={"xmin": "left", "xmax": "right", "ymin": "wall", "ymax": "wall"})
