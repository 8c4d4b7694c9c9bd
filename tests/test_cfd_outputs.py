"""Snapshots (VTU + PVD, XDMF), surface output, force coefficients and wall loads."""

import math

import meshio
import numpy as np
import pytest

from fsi_core.cfd import (
    FlowSolver,
    FreeStreamSettings,
    OutputSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.cfd.outputs import SnapshotWriter, write_surface
from fsi_core.config import ConfigError
from fsi_core.mesh import box, rectangle


def _solver(tmp_path, **out):
    mesh = rectangle(
        6, 4, cell="tri", names={"xmin": "far", "xmax": "far", "ymax": "far", "ymin": "plate"}
    )
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, alpha_deg=10.0, nondimensional=True),
        time=TimeSettings(mode="unsteady", dt=0.1, inner_iterations=3),
        boundaries={"far": "farfield", "plate": "slip_wall"},
        output=OutputSettings(directory=str(tmp_path), **out),
    )
    return FlowSolver(mesh, s)


def test_vtu_series_and_pvd(tmp_path):
    sol = _solver(tmp_path, vtk_every=2, checkpoint_every=3)
    for _ in range(4):
        sol.step()
    pvd = (tmp_path / "flow.pvd").read_text()
    assert pvd.count("<DataSet") == 2
    files = sorted(tmp_path.glob("flow_*.vtu"))
    assert len(files) == 2
    m = meshio.read(files[-1])
    rho = np.concatenate(m.cell_data["density"])
    assert rho.size == sol.mesh.n_cells
    assert np.allclose(np.sort(rho), np.sort(sol.primitive()[:, 0]))
    assert (tmp_path / "checkpoint_000003.npz").exists()


def test_xdmf_series_static_mesh_only(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # meshio resolves the HDF5 file relative to the working directory
    sol = _solver(tmp_path)
    with SnapshotWriter(tmp_path, name="series", format="xdmf") as w:
        w.write(sol)
        sol.step()
        w.write(sol)
        x = sol.mesh.nodes.copy()
        x[:, 0] *= 1.01
        sol.step(nodes_next=x)
        with pytest.raises(ConfigError, match="moved"):
            w.write(sol)
    with meshio.xdmf.TimeSeriesReader(str(tmp_path / "series.xdmf")) as r:
        r.read_points_cells()
        assert r.num_steps == 2


def test_surface_output_and_loads(tmp_path):
    sol = _solver(tmp_path)
    sol.step()
    p = write_surface(sol, tmp_path / "plate.vtu", ["plate"])
    m = meshio.read(p)
    cp = np.concatenate(m.cell_data["cp"])
    loads = sol.wall_loads(["plate"])
    assert cp.size == loads.faces.size
    fs = sol.freestream
    assert np.allclose(np.sort(cp), np.sort((loads.pressure - fs.pressure) / fs.q_dyn))
    # slip wall: traction is purely normal, (p - p_inf) n
    n = loads.area_vec / loads.area[:, None]
    assert np.allclose(loads.traction, (loads.pressure - fs.pressure)[:, None] * n, atol=1e-12)


def test_uniform_pressure_gives_zero_force_on_closed_body():
    """A closed body in uniform pressure feels no net force (sum of S n = 0), and the
    coefficients use the wind axes: a pure +y force at alpha = 90 deg is drag."""
    mesh = box(
        3,
        3,
        3,
        cell="tet",
        names={
            "xmin": "body",
            "xmax": "body",
            "ymin": "body",
            "ymax": "body",
            "zmin": "body",
            "zmax": "body",
        },
    )
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, alpha_deg=90.0, nondimensional=True),
        boundaries={"body": "slip_wall"},
    )
    sol = FlowSolver(mesh, s)
    sol.set_primitive([1.0, 0.0, 0.0, 0.0, 2.0])
    sol.disc.residual(sol.u)
    f, m = sol.forces()
    assert np.abs(f).max() < 1e-13 and np.abs(m).max() < 1e-13
    # one side only: force = (p - p_inf) * area along -x ... (outward normal of fluid = -x at xmin)
    loads = sol.wall_loads()
    sel = loads.centre[:, 1] < 1e-12  # the ymin side, fluid-outward normal -y
    fy = np.sum(loads.traction[sel, 1] * loads.area[sel])
    assert fy == pytest.approx(-(2.0 - sol.freestream.pressure) * 1.0, rel=1e-12)
    c = sol.coefficients()
    assert math.isclose(c["cd"], c["cfy"], abs_tol=1e-15)
