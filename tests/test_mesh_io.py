"""Reading (meshio, gmsh physical groups), writing (VTK) and the gmsh cases."""

import gmsh
import meshio
import numpy as np
import pytest

from fsi_core.mesh import MeshError, box, from_meshio, gmsh_cases, read, rectangle, to_meshio


def _closure(m):
    cells = np.repeat(np.arange(m.n_cells), np.diff(m.cell_face_ptr))
    res = np.zeros((m.n_cells, 3))
    np.add.at(res, cells, m.cell_face_sign[:, None] * m.face_area_vec[m.cell_face_idx])
    return np.abs(res).max()


def test_2d_meshio_triangles_become_one_layer_extrusion():
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float)
    tri = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    lines = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    m = meshio.Mesh(pts, [("triangle", tri), ("line", lines)],
                    cell_sets={"fluid": [np.arange(4), np.zeros(0, int)],
                               "wall": [np.zeros(0, int), np.array([0, 2])],
                               "open": [np.zeros(0, int), np.array([1, 3])]})
    mesh = from_meshio(m, dz=0.2)
    assert mesh.ndim == 2 and mesh.n_cells == 4
    assert sorted(mesh.patch_names) == ["back", "front", "open", "wall"]
    assert mesh.cell_volume.sum() == pytest.approx(0.2, rel=1e-14)
    assert mesh.patch("wall").size == 2 and mesh.face_area[mesh.patch("wall").faces].sum() == pytest.approx(0.4)
    assert _closure(mesh) < 1e-15


def test_missing_physical_groups_refused():
    m = meshio.Mesh(np.eye(4, 3), [("tetra", np.array([[0, 1, 2, 3]]))])
    with pytest.raises(MeshError, match="no physical groups"):
        from_meshio(m)


@pytest.mark.parametrize("version", [4.1, 2.2])
def test_gmsh_files_both_versions(tmp_path, version):
    path = tmp_path / f"sq{version}.msh"
    with gmsh_cases.gmsh_session() as g:
        geo = g.model.geo
        p = [geo.addPoint(x, y, 0, 0.4) for x, y in ((0, 0), (2, 0), (2, 1), (0, 1))]
        ln = [geo.addLine(p[i], p[(i + 1) % 4]) for i in range(4)]
        s = geo.addPlaneSurface([geo.addCurveLoop(ln)])
        ext = geo.extrude([(2, s)], 0, 0, 0.5, numElements=[1], recombine=False)
        geo.synchronize()
        g.model.addPhysicalGroup(3, [t for d, t in ext if d == 3], name="fluid")
        g.model.addPhysicalGroup(2, [s], name="bottom")
        g.model.addPhysicalGroup(2, [ext[0][1]], name="top")
        g.model.addPhysicalGroup(2, [t for d, t in ext[2:] if d == 2], name="sides")
        g.model.mesh.generate(3)
        mesh = gmsh_cases.mesh_from_gmsh_model(save=path, msh_version=version)
    assert not gmsh.isInitialized()
    assert path.exists()
    assert mesh.ndim == 3
    assert mesh.cell_volume.sum() == pytest.approx(1.0, rel=1e-12)
    assert sorted(mesh.patch_names) == ["bottom", "sides", "top"]
    assert mesh.face_area[mesh.patch("sides").faces].sum() == pytest.approx(3.0, rel=1e-12)
    # the same file as a 2-D mesh: one layer between two z planes
    m2 = read(path, empty=("bottom", "top"))
    assert m2.ndim == 2 and m2.extrude_pairs.shape == (m2.n_nodes // 2, 2)
    np.testing.assert_allclose(m2.nodes[m2.extrude_pairs[:, 1], 2] - m2.nodes[m2.extrude_pairs[:, 0], 2], 0.5)


def test_vtk_export_keeps_cell_order(tmp_path):
    m = box(2, 2, 1, cell="tet", perturb=0.1)
    data = np.arange(m.n_cells, dtype=float)
    mm = to_meshio(m, cell_data={"id": data, "volume": m.cell_volume})
    path = tmp_path / "m.vtu"
    mm.write(path)
    back = meshio.read(path)
    np.testing.assert_array_equal(back.cell_data["id"][0], data)
    np.testing.assert_allclose(back.points, m.nodes)
    assert back.cells[0].type == "tetra" and back.cells[0].data.shape == (m.n_cells, 4)
    with pytest.raises(MeshError, match="expected"):
        to_meshio(m, cell_data={"bad": data[:-1]})
    # wedges in VTK's (mirrored) orientation: base 0-1-2 turns away from the top
    w = to_meshio(rectangle(2, 2, cell="tri")).cells[0]
    assert w.type == "wedge"
    x = rectangle(2, 2, cell="tri").nodes[w.data]
    n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, x[:, 3:].mean(axis=1) - x[:, :3].mean(axis=1)) < 0)


def test_gmsh_channel_and_square():
    ch = gmsh_cases.channel(16, length=2.0)
    assert ch.ndim == 2 and ch.n_cells == 16
    assert ch.patch("left").size == 1 and ch.patch("wall").size == 32
    sq = gmsh_cases.square(2.0, length=10.0)
    sq2 = gmsh_cases.square(2.0, length=10.0)
    assert sq.hash() == sq2.hash()  # deterministic
    assert sq.cell_volume.sum() == pytest.approx(100 * 2.0, rel=1e-12)
    assert not gmsh.isInitialized()


def test_gmsh_plate_baffle():
    m = gmsh_cases.plate_in_box(size=0.3)
    p = m.patch("plate")
    assert p.is_baffle
    f = np.arange(p.start, p.stop)
    np.testing.assert_array_equal(m.baffle_twin[m.baffle_twin[f]], f)
    assert m.face_area[f].sum() == pytest.approx(2 * 1.0 * 0.5, rel=1e-12)
    np.testing.assert_allclose(np.abs(m.face_normal[f, 2]), 1.0, atol=1e-12)
    assert _closure(m) < 1e-13
    assert m.cell_volume.sum() == pytest.approx(2.0, rel=1e-12)
    # the plate's edge curve: its nodes are plate nodes, interior faces touch them
    edge = m.boundary_nodes("plate")
    touching = np.isin(m.face_node_idx[: m.face_node_ptr[m.n_interior]], edge).any()
    assert touching
    q = m.quality()
    assert q.min_volume > 0 and q.max_non_orthogonality_deg < 90


def test_rectangle_hash_changes_with_nodes():
    a = rectangle(3, 3)
    b = rectangle(3, 3, perturb=0.1)
    assert a.hash() != b.hash() and a.hash() == rectangle(3, 3).hash()


@pytest.mark.slow
def test_peer_cylinder_mesh_reproduced(tmp_path):
    m = gmsh_cases.cylinder_2d(save=tmp_path / "cyl.msh")
    assert m.n_cells == 36466 and m.ndim == 2
    assert {p.name: p.size for p in m.patches}["cylinder"] == 160
    assert m.face_area[m.patch("cylinder").faces].sum() == pytest.approx(np.pi * 1.0, rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("level", ["coarse", "medium", "fine"])
def test_naca_levels(level):
    m = gmsh_cases.naca0012(level)
    af = m.patch("airfoil")
    # perimeter of NACA 0012 ~ 2.0394 chords (x span 1 chord)
    assert m.face_area[af.faces].sum() == pytest.approx(2.0394, rel=2e-3)
    assert m.quality().min_volume > 0


@pytest.mark.slow
def test_peer_sphere_mesh_reproduced():
    m = gmsh_cases.sphere_3d(1.242)
    assert m.n_cells == 102666


def test_2d_embedded_curve_baffle():
    """A line embedded in a 2-D gmsh mesh becomes a baffle of the extruded mesh."""
    with gmsh_cases.gmsh_session() as g:
        geo = g.model.geo
        p = [geo.addPoint(x, y, 0, 0.2) for x, y in ((0, 0), (2, 0), (2, 1), (0, 1))]
        ln = [geo.addLine(p[i], p[(i + 1) % 4]) for i in range(4)]
        s = geo.addPlaneSurface([geo.addCurveLoop(ln)])
        a, b = geo.addPoint(0.5, 0.5, 0, 0.1), geo.addPoint(1.5, 0.5, 0, 0.1)
        plate = geo.addLine(a, b)
        geo.synchronize()
        g.model.mesh.embed(1, [plate], 2, s)
        g.model.addPhysicalGroup(2, [s], name="fluid")
        g.model.addPhysicalGroup(1, ln, name="farfield")
        g.model.addPhysicalGroup(1, [plate], name="plate")
        g.model.mesh.generate(2)
        m = gmsh_cases.mesh_from_gmsh_model(baffles=["plate"], dz=0.1)
    p = m.patch("plate")
    assert m.ndim == 2 and p.is_baffle
    f = np.arange(p.start, p.stop)
    assert m.face_area[f].sum() == pytest.approx(2 * 1.0 * 0.1, rel=1e-12)
    np.testing.assert_allclose(np.abs(m.face_normal[f, 1]), 1.0, atol=1e-12)
    np.testing.assert_array_equal(m.baffle_twin[m.baffle_twin[f]], f)
    assert _closure(m) < 1e-14
