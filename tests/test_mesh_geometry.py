"""Geometry of the face-based mesh: volumes, closure, orientation, centroids,
face ordering (the mesh contract) and the discrete GCL of the swept volumes."""

import numpy as np
import pytest

from fsi_core.mesh import HEX, PRISM, PYRAMID, TET, box, rectangle

# Round-off of a sum of O(10) products of O(1) coordinates: ~1e-15 relative;
# 1e-12 leaves room for the number of terms while still catching any
# inconsistency of the face/volume definitions (those show up at O(h^3)).
ROUND_OFF = 1e-12

CELLS = ["hex", "tet", "prism", "pyramid"]
TYPE_OF = {"hex": HEX, "tet": TET, "prism": PRISM, "pyramid": PYRAMID}


def cell_sum(mesh, face_values):
    """sum_f sign_cf * v_f per cell through the cell -> face CSR."""
    out = np.zeros((mesh.n_cells,) + face_values.shape[1:])
    cells = np.repeat(np.arange(mesh.n_cells), np.diff(mesh.cell_face_ptr))
    sign = mesh.cell_face_sign.reshape((-1,) + (1,) * (face_values.ndim - 1))
    np.add.at(out, cells, sign * face_values[mesh.cell_face_idx])
    return out


@pytest.mark.parametrize("cell", CELLS)
def test_volumes_closure_and_centroids(cell):
    L = np.array([1.0, 2.0, 1.5])
    o = np.array([-0.5, 0.25, 3.0])
    m = box(3, 4, 2, lengths=L, origin=o, cell=cell, perturb=0.25, seed=3)
    assert np.all(m.cell_type == TYPE_OF[cell])
    # the cells tile the box exactly (boundary nodes stay on the flat sides)
    assert m.cell_volume.sum() == pytest.approx(np.prod(L), rel=ROUND_OFF)
    assert np.all(m.cell_volume > 0)
    # first moments add up: the volume-weighted centroid is the box centre
    c = (m.cell_volume[:, None] * m.cell_centroid).sum(axis=0) / m.cell_volume.sum()
    np.testing.assert_allclose(c, o + L / 2, rtol=0, atol=ROUND_OFF * 10)
    # each cell's surface is closed
    h = np.prod(L / [3, 4, 2]) ** (1 / 3)
    assert np.abs(cell_sum(m, m.face_area_vec)).max() < ROUND_OFF * h**2
    # interior area vectors point from left to right
    d = m.cell_centroid[m.face_right[: m.n_interior]] - m.cell_centroid[m.face_left[: m.n_interior]]
    assert np.all(np.einsum("ij,ij->i", d, m.face_area_vec[: m.n_interior]) > 0)
    # boundary normals are the outward axis of their side
    for p in m.patches:
        ax = "xyz".index(p.name[0])
        want = np.zeros(3)
        want[ax] = -1.0 if p.name.endswith("min") else 1.0
        np.testing.assert_allclose(m.face_normal[p.faces], np.tile(want, (p.size, 1)), atol=1e-14)
    assert np.allclose(np.linalg.norm(m.face_normal, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(m.face_area_vec, axis=1), m.face_area, rtol=1e-15)


def test_exact_single_cell_values():
    m = box(1, 1, 1, lengths=(2.0, 3.0, 4.0), cell="hex")
    assert m.cell_volume[0] == pytest.approx(24.0, rel=1e-15)
    np.testing.assert_allclose(m.cell_centroid[0], [1.0, 1.5, 2.0], rtol=1e-15)
    np.testing.assert_allclose(m.face_area[m.patch("xmin").faces], [12.0], rtol=1e-15)
    np.testing.assert_allclose(m.face_centre[m.patch("zmax").faces], [[1.0, 1.5, 4.0]], rtol=1e-15)
    t = box(1, 1, 1, cell="tet")
    np.testing.assert_allclose(t.cell_volume, np.full(6, 1 / 6), rtol=1e-14)
    # tetrahedron centroid = vertex mean; triangle face centre = vertex mean
    cn = t.nodes[t.cell_node_idx.reshape(-1, 4)].mean(axis=1)
    np.testing.assert_allclose(t.cell_centroid, cn, atol=1e-15)
    fn = t.nodes[t.face_node_idx.reshape(-1, 3)].mean(axis=1)
    np.testing.assert_allclose(t.face_centre, fn, atol=1e-15)


@pytest.mark.parametrize("cell", CELLS)
def test_contract_ordering(cell):
    m = box(3, 2, 2, cell=cell, perturb=0.1)
    ni = m.n_interior
    assert np.all(m.face_right[:ni] >= 0) and np.all(m.face_right[ni:] == -1)
    assert np.all(np.diff(m.face_left[:ni]) >= 0)  # interior sorted by left cell
    assert np.all(m.face_left[:ni] < m.face_right[:ni])
    # patches tile [n_interior, n_faces) in order
    assert m.patches[0].start == ni and m.patches[-1].stop == m.n_faces
    for a, b in zip(m.patches[:-1], m.patches[1:]):
        assert a.stop == b.start
    for arr in (m.nodes, m.face_area_vec, m.cell_centroid, m.face_node_idx, m.cell_face_idx):
        assert arr.flags.c_contiguous
    assert m.face_left.dtype == np.int64 and m.cell_type.dtype == np.int8
    # cell -> face CSR is the transpose of face -> cell
    cells = np.repeat(np.arange(m.n_cells), np.diff(m.cell_face_ptr))
    f = m.cell_face_idx
    owner = np.where(m.cell_face_sign > 0, m.face_left[f], m.face_right[f])
    assert np.array_equal(owner, cells)
    assert m.cell_face_ptr[-1] == m.n_faces + ni


@pytest.mark.parametrize("cell", CELLS)
def test_gcl_swept_volumes(cell):
    """sum_f sign * swept_f == V_new - V_old for arbitrary node motion."""
    m = box(3, 3, 2, cell=cell, perturb=0.2, seed=1)
    x0 = m.nodes.copy()
    rng = np.random.default_rng(7)
    # moves every node, boundary included, by up to 0.15 h: faces become non-planar
    x1 = x0 + rng.uniform(-0.05, 0.05, size=x0.shape)
    sw = m.face_swept_volume(x0, x1)
    m.update_geometry(x0)
    v0 = m.cell_volume.copy()
    m.update_geometry(x1)
    v1 = m.cell_volume.copy()
    assert np.abs(v1 - v0).max() > 1e-3 * v0.mean()  # the motion really changes volumes
    err = cell_sum(m, sw) - (v1 - v0)
    assert np.abs(err).max() < ROUND_OFF * v0.mean()
    # and the moved geometry is still closed and tiles the moved domain consistently
    assert np.abs(cell_sum(m, m.face_area_vec)).max() < ROUND_OFF


def test_swept_volume_of_translated_face():
    """A face translated by d sweeps S . d (exact, any shape)."""
    m = box(2, 2, 2, cell="hex", perturb=0.2)
    d = np.array([0.01, -0.02, 0.03])
    sw = m.face_swept_volume(m.nodes, m.nodes + d)
    np.testing.assert_allclose(sw, m.face_area_vec @ d, rtol=1e-12, atol=1e-17)


@pytest.mark.parametrize("cell", ["quad", "tri"])
def test_rectangle_2d(cell):
    m = rectangle(4, 3, lengths=(2.0, 1.0), cell=cell, dz=0.1, perturb=0.2)
    assert m.ndim == 2
    assert sorted(m.empty_patches) == ["back", "front"]
    assert m.cell_volume.sum() == pytest.approx(2.0 * 0.1, rel=ROUND_OFF)
    nz = {"back": -1.0, "front": 1.0}
    for name, s in nz.items():
        p = m.patch(name)
        assert p.is_empty and p.size == m.n_cells
        np.testing.assert_allclose(m.face_normal[p.faces, 2], s, atol=1e-15)
    # side faces are vertical; every 2-D node has its twin one layer up
    side = m.faces_of(["xmin", "xmax", "ymin", "ymax"])
    np.testing.assert_allclose(m.face_normal[side, 2], 0.0, atol=1e-15)
    a, b = m.extrude_pairs.T
    np.testing.assert_allclose(m.nodes[b] - m.nodes[a], np.tile([0, 0, 0.1], (a.size, 1)), atol=1e-15)
    np.testing.assert_allclose(m.cell_centroid[:, 2], 0.05, atol=1e-15)
