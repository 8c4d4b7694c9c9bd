"""Quality report values against analytic cases; RCM renumbering; edges; boundary nodes."""

import numpy as np
import pytest

from fsi_core.mesh import Mesh, box, rectangle
from fsi_core.mesh.renumber import bandwidth, renumber, shuffle


def test_quality_of_orthogonal_and_sheared_boxes():
    m = box(4, 2, 2, lengths=(2.0, 0.5, 1.0))  # cells 0.5 x 0.25 x 0.5
    q = m.quality()
    assert q.max_non_orthogonality_deg == pytest.approx(0.0, abs=1e-6)
    assert q.max_skewness == pytest.approx(0.0, abs=1e-12)
    assert q.max_aspect_ratio == pytest.approx(2.0, rel=1e-12)
    assert q.min_volume == pytest.approx(0.0625, rel=1e-12)
    assert q.total_volume == pytest.approx(1.0, rel=1e-12)
    # shear x += s y: every face is tilted by atan(s) against its centroid line
    s = 0.3
    x = m.nodes.copy()
    x[:, 0] += s * x[:, 1]
    m.update_geometry(x)
    q = m.quality()
    assert q.max_non_orthogonality_deg == pytest.approx(np.degrees(np.arctan(s)), rel=1e-9)
    assert q.total_volume == pytest.approx(1.0, rel=1e-12)  # shear keeps volume


def test_aspect_ratio_2d_ignores_extrusion():
    m = rectangle(4, 4, lengths=(1.0, 4.0), dz=100.0)  # 0.25 x 1 cells, 100 thick
    assert m.quality().max_aspect_ratio == pytest.approx(4.0, rel=1e-12)


def test_rcm_renumbering_restores_locality():
    m = box(6, 5, 4, cell="tet", perturb=0.2)
    s = shuffle(m, seed=1)
    r = renumber(s)
    assert bandwidth(r) < bandwidth(s) / 4
    # same mesh in another order: geometry carried by the permutations
    np.testing.assert_allclose(r.cell_volume, s.cell_volume[r.cell_permutation], rtol=1e-13)
    np.testing.assert_allclose(r.nodes, s.nodes[r.node_permutation])
    assert r.n_interior == s.n_interior and [p.size for p in r.patches] == [p.size for p in s.patches]
    assert np.all(np.diff(r.face_left[: r.n_interior]) >= 0)
    assert r.hash() != s.hash()


def test_renumber_keeps_2d_pairs_and_baffles():
    m = rectangle(5, 3, cell="tri", dz=0.3, perturb=0.1)
    r = shuffle(m).renumber()
    a, b = r.extrude_pairs.T
    np.testing.assert_allclose(r.nodes[b] - r.nodes[a], np.tile([0, 0, 0.3], (a.size, 1)), atol=1e-15)
    assert r.ndim == 2 and sorted(r.empty_patches) == ["back", "front"]
    # baffle survives renumbering
    base = box(4, 4, 4)
    fc = base.face_centre[: base.n_interior]
    on = (np.abs(fc[:, 2] - 0.5) < 1e-12) & (np.abs(fc[:, 0] - 0.5) < 0.25) & (np.abs(fc[:, 1] - 0.5) < 0.25)
    bf = base.boundary_faces()
    f = np.flatnonzero(on)
    bf["plate"] = base.face_node_idx[base.face_node_ptr[f][:, None] + np.arange(4)]
    mb = Mesh.from_cells(base.nodes, base.cell_type, base.cell_node_ptr, base.cell_node_idx, bf,
                         baffles=["plate"])
    rb = shuffle(mb, seed=3).renumber()
    p = rb.patch("plate")
    assert p.is_baffle and p.size == 8
    g = np.arange(p.start, p.stop)
    np.testing.assert_array_equal(rb.baffle_twin[rb.baffle_twin[g]], g)


def test_edges_and_boundary_nodes():
    m = box(2, 1, 1)  # two hexes: 12 nodes, 20 edges
    assert m.edges.shape == (20, 2)
    assert np.all(m.edges[:, 0] < m.edges[:, 1])
    lengths = np.linalg.norm(m.nodes[m.edges[:, 1]] - m.nodes[m.edges[:, 0]], axis=1)
    np.testing.assert_allclose(lengths[lengths < 0.75], 0.5)
    np.testing.assert_allclose(lengths[lengths >= 0.75], 1.0)
    t = box(1, 1, 1, cell="tet")  # Kuhn split: 12 cube edges + 6 face diagonals + 1 body diagonal
    assert t.edges.shape == (19, 2)
    xmin = m.boundary_nodes("xmin")
    np.testing.assert_allclose(m.nodes[xmin, 0], 0.0)
    assert xmin.size == 4
    assert m.boundary_nodes().size == 12
