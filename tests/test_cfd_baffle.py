"""Baffles (zero-thickness walls wetted on both sides): free stream along the plate is
preserved, and the load is the pressure difference across it."""

import numpy as np
import pytest

from fsi_core.cfd import FlowSolver, FreeStreamSettings, SolverSettings
from fsi_core.mesh.gmsh_cases import plate_in_box

MACHINE_ZERO = 1e-12  # see test_cfd_freestream


@pytest.fixture(scope="module")
def mesh():
    return plate_in_box(size=0.2)


def _solver(mesh, beta):
    bcs = {p.name: "farfield" for p in mesh.patches}
    bcs["plate"] = "slip_wall"
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, beta_deg=beta, nondimensional=True), boundaries=bcs
    )
    return FlowSolver(mesh, s)


def test_flow_along_the_plate_is_preserved(mesh):
    sol = _solver(mesh, 0.0)  # flow along +x, the plate lies in z = 0.5
    res = sol.disc.residual(sol.u)
    assert np.abs(res).max() < MACHINE_ZERO * np.abs(sol.disc.flux).max()
    loads = sol.wall_loads(["plate"])
    assert np.abs(loads.traction).max() < 1e-12


def test_load_is_the_pressure_difference_across_the_plate(mesh):
    sol = _solver(mesh, 10.0)  # flow with +z component hits the lower side
    sol.disc.residual(sol.u)
    loads = sol.wall_loads(["plate"])
    p = mesh.patch("plate")
    assert loads.faces.size == p.size
    twins = mesh.baffle_twin[loads.faces]
    assert np.all(twins >= 0) and set(twins) == set(loads.faces)  # both sides are present
    n = loads.area_vec / loads.area[:, None]
    lower = n[:, 2] > 0  # fluid-outward normal +z: the face seen from below
    assert lower.sum() == (~lower).sum()
    assert np.all(loads.pressure[lower] > sol.freestream.pressure)  # compression below
    assert np.all(loads.pressure[~lower] < sol.freestream.pressure)  # expansion above
    f, _ = sol.forces(["plate"])
    # net force = sum over both sides of (p - p_inf) n S = integral of the pressure jump, along +z
    dp = np.sum(loads.pressure[lower] * loads.area[lower]) - np.sum(
        loads.pressure[~lower] * loads.area[~lower]
    )
    assert f[2] == pytest.approx(dp, rel=1e-12)
    assert f[2] > 0 and abs(f[0]) < 1e-12 * abs(f[2]) and abs(f[1]) < 1e-12 * abs(f[2])
