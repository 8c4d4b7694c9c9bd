"""Refusal of bad meshes with errors that name the offending cells/faces."""

import numpy as np
import pytest

from fsi_core.mesh import HEX, TET, Mesh, MeshError, box


def _unit_tets():
    """Two tets sharing face (1, 2, 3)."""
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1.0]])
    cells = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    return nodes, cells


def _faces_of_tets(cells):
    from fsi_core.mesh.topology import FACE_TEMPLATES
    f = cells[:, FACE_TEMPLATES[TET, :4, :3]].reshape(-1, 3)
    k = np.sort(f, axis=1)
    _, inv, cnt = np.unique(k, axis=0, return_inverse=True, return_counts=True)
    return f[cnt[inv.ravel()] == 1]


def _build(nodes, cells, boundary=None, **kw):
    nc = cells.shape[0]
    return Mesh.from_cells(nodes, np.full(nc, TET, np.int8), np.arange(nc + 1) * 4, cells.ravel(),
                           boundary if boundary is not None else {"wall": _faces_of_tets(cells)}, **kw)


def test_two_tets_build_and_orientation_normalised():
    nodes, cells = _unit_tets()
    cells[1] = cells[1][[0, 2, 1, 3]]  # negatively ordered: a node-order convention only
    m = _build(nodes, cells)
    assert m.n_interior == 1 and m.n_faces == 7
    np.testing.assert_allclose(m.cell_volume, [1 / 6, 1 / 3], rtol=1e-14)


def test_non_manifold_face_refused():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 1.0]])
    cells = np.array([[0, 1, 2, 3], [0, 2, 1, 4], [0, 1, 2, 5]])  # face (0,1,2) in 3 cells
    with pytest.raises(MeshError, match="non-manifold") as exc:
        _build(nodes, cells, {"wall": np.zeros((0, 3), int)})
    assert set(exc.value.cells) == {0, 1, 2}
    assert exc.value.face_nodes == [(0, 1, 2)] or sorted(exc.value.face_nodes[0]) == [0, 1, 2]


def test_unassigned_boundary_faces_refused():
    m = box(2, 2, 2)
    bf = m.boundary_faces()
    del bf["zmax"]
    with pytest.raises(MeshError, match=r"4 boundary face\(s\) are in no physical group") as exc:
        Mesh.from_cells(m.nodes, m.cell_type, m.cell_node_ptr, m.cell_node_idx, bf)
    top = np.flatnonzero(m.cell_centroid[:, 2] > 0.5)
    assert set(exc.value.cells) == set(top)


def test_group_face_that_is_no_cell_face_refused():
    nodes, cells = _unit_tets()
    bf = {"wall": _faces_of_tets(cells), "bogus": np.array([[0, 1, 4]])}
    with pytest.raises(MeshError, match="'bogus': 1 face") as exc:
        _build(nodes, cells, bf)
    assert exc.value.face_nodes == [(0, 1, 4)]


def test_face_in_two_groups_refused():
    nodes, cells = _unit_tets()
    f = _faces_of_tets(cells)
    with pytest.raises(MeshError, match="more than one boundary group"):
        _build(nodes, cells, {"a": f, "b": f[:1]})


def test_zero_volume_cell_refused():
    nodes, cells = _unit_tets()
    nodes[4] = (nodes[1] + nodes[2] + nodes[3]) / 3  # in the plane of face (1, 2, 3): flat tet
    with pytest.raises(MeshError, match=r"zero-volume cell\(s\) 1") as exc:
        _build(nodes, cells)
    assert list(exc.value.cells) == [1]


def test_tangled_hex_refused():
    """A hex whose top face is twisted by 180 deg keeps some positive volume
    but has inverted sub-tetrahedra: refused, and named."""
    m = box(3, 1, 1, cell="hex")
    x = m.nodes.copy()
    c = 1  # middle hex: push its two top-front nodes through the bottom
    top = m.cell_node_idx[m.cell_node_ptr[c] + 4: m.cell_node_ptr[c] + 8]
    x[top[:2], 2] = -0.8
    bf = m.boundary_faces()
    with pytest.raises(MeshError, match="inverted or tangled") as exc:
        Mesh.from_cells(x, m.cell_type, m.cell_node_ptr, m.cell_node_idx, bf)
    assert c in set(exc.value.cells)
    # the same test on a valid mesh through the public query
    assert m.invalid_cells().size == 0
    assert c in set(m.invalid_cells(x))


def test_bad_cell_arrays_refused():
    nodes, cells = _unit_tets()
    with pytest.raises(MeshError, match="node count"):
        Mesh.from_cells(nodes, np.array([HEX, TET], np.int8), np.array([0, 4, 8]), cells.ravel(),
                        {"wall": _faces_of_tets(cells)})
    with pytest.raises(MeshError, match="declared baffle/empty"):
        _build(nodes, cells, baffles=["nope"])
