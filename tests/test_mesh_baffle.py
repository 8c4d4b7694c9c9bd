"""Baffles: an embedded zero-thickness plate becomes two wall faces per face."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fsi_core.mesh import Mesh, MeshError, box


def _with_plate(cell, half_width=0.25, n=4):
    """Box [0,1]^3 with a plate baffle at z = 0.5, |x - .5|, |y - .5| <= half_width."""
    m = box(n, n, n, cell=cell)
    fc = m.face_centre[: m.n_interior]
    on = ((np.abs(fc[:, 2] - 0.5) < 1e-12) & (np.abs(fc[:, 0] - 0.5) < half_width)
          & (np.abs(fc[:, 1] - 0.5) < half_width))
    bf = m.boundary_faces()
    ptr = m.face_node_ptr
    f = np.flatnonzero(on)
    nv = int(ptr[f[0] + 1] - ptr[f[0]])
    bf["plate"] = m.face_node_idx[ptr[f][:, None] + np.arange(nv)]
    mb = Mesh.from_cells(m.nodes, m.cell_type, m.cell_node_ptr, m.cell_node_idx, bf, baffles=["plate"])
    return m, mb, f.size


def _n_components(m):
    a = coo_matrix((np.ones(m.n_interior), (m.face_left[: m.n_interior], m.face_right[: m.n_interior])),
                   shape=(m.n_cells, m.n_cells))
    return connected_components(a, directed=False)[0]


@pytest.mark.parametrize("cell", ["hex", "tet"])
def test_plate_baffle(cell):
    m0, m, nplate = _with_plate(cell)
    p = m.patch("plate")
    assert p.is_baffle and p.size == 2 * nplate
    assert m.n_interior == m0.n_interior - nplate
    f = np.arange(p.start, p.stop)
    tw = m.baffle_twin[f]
    assert np.all((tw >= p.start) & (tw < p.stop)) and np.array_equal(m.baffle_twin[tw], f)
    assert np.all(m.baffle_twin[: p.start] == -1) and np.all(m.baffle_twin[p.stop:] == -1)
    # twins: same nodes, opposite area vectors, the two neighbouring cells
    for a, b in zip(f, tw):
        na = set(m.face_node_idx[m.face_node_ptr[a]: m.face_node_ptr[a + 1]])
        nb = set(m.face_node_idx[m.face_node_ptr[b]: m.face_node_ptr[b + 1]])
        assert na == nb
    np.testing.assert_allclose(m.face_area_vec[f], -m.face_area_vec[tw], atol=1e-15)
    assert np.all(m.face_left[f] != m.face_left[tw])
    # each side points out of its own cell, into the shell
    out = np.einsum("ij,ij->i", m.face_centre[f] - m.cell_centroid[m.face_left[f]], m.face_area_vec[f])
    assert np.all(out > 0)
    # area of the plate, counted once per side
    assert m.face_area[f].sum() == pytest.approx(2 * 0.5 * 0.5, rel=1e-14)
    # every cell is still closed and the geometry unchanged
    cells = np.repeat(np.arange(m.n_cells), np.diff(m.cell_face_ptr))
    res = np.zeros((m.n_cells, 3))
    np.add.at(res, cells, m.cell_face_sign[:, None] * m.face_area_vec[m.cell_face_idx])
    assert np.abs(res).max() < 1e-14
    np.testing.assert_allclose(m.cell_volume, m0.cell_volume, rtol=1e-14)
    # the baffle's edge: faces touching the plate boundary curve stay interior, so
    # the flow connects the two sides around the edge (one component) ...
    assert _n_components(m) == 1
    edge = set(m.boundary_nodes("plate"))
    assert len(edge) == 9  # 3 x 3 plate nodes (edge curve included), shared by both sides
    touch = [g for g in range(m.n_interior)
             if set(m.face_node_idx[m.face_node_ptr[g]: m.face_node_ptr[g + 1]]) & edge]
    assert len(touch) > 0
    # ... and nodes of the baffle are shared (no duplicated nodes)
    assert m.n_nodes == m0.n_nodes


def test_full_span_baffle_separates_the_domain():
    _, m, _ = _with_plate("hex", half_width=0.6)
    assert _n_components(m) == 2


def test_baffle_on_domain_boundary_refused():
    m = box(2, 2, 2)
    bf = m.boundary_faces()
    bf["plate"] = bf.pop("zmax")
    with pytest.raises(MeshError, match="baffle 'plate': 4 face"):
        Mesh.from_cells(m.nodes, m.cell_type, m.cell_node_ptr, m.cell_node_idx, bf, baffles=["plate"])
