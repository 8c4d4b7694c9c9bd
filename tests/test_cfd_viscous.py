"""Laminar viscous fluxes: exact for linear fields on irregular meshes.

Least-squares gradients are exact for linear fields and the face-gradient
correction along the cell-centre line vanishes for them, so the discrete
viscous flux of every face whose cells see only the linear field must equal
the exact ``(tau . n) S`` and ``k dT/dn S`` to round-off -- on interior faces and
on no-slip walls. A wrong sign, a missing transpose or a wrong 2/3 fails this.
"""

import numpy as np
import pytest

from fsi_core.cfd import FlowSolver, FreeStreamSettings, GasSettings, SolverSettings
from fsi_core.mesh import box

MU = 0.03
PR = 0.7
# round-off on O(1) velocity gradients and O(0.1) areas: 1e-12 relative margin
TOL = 1e-11

GRAD = np.array([[0.3, -0.7, 0.2], [0.5, 0.1, -0.4], [-0.2, 0.6, 0.25]])  # d u_m / d x_k


@pytest.fixture(scope="module")
def mesh():
    return box(
        6,
        6,
        6,
        cell="tet",
        perturb=0.2,
        seed=11,
        names={
            "ymin": "wall",
            "xmin": "far",
            "xmax": "far",
            "ymax": "far",
            "zmin": "far",
            "zmax": "far",
        },
    )


def _solver(mesh, viscosity):
    s = SolverSettings(
        gas=GasSettings(viscosity=viscosity, mu=MU, prandtl=PR, gas_constant=1.0),
        freestream=FreeStreamSettings(mach=0.3, nondimensional=True),
        boundaries={"far": "farfield", "wall": "wall"},
    )
    return FlowSolver(mesh, s)


def _fluxes(mesh, w):
    out = []
    for visc in ("inviscid", "constant"):
        sol = _solver(mesh, visc)
        sol.set_primitive(w)
        sol.disc.residual(sol.u)
        out.append((sol, sol.disc.flux.copy()))
    return out


def _clean_cells(mesh, names=("far", "wall")):
    """Cells none of whose faces is in the patches ``names`` (whose boundary state is
    not the linear field)."""
    b = np.zeros(mesh.n_cells, bool)
    far = np.concatenate([np.arange(p.start, p.stop) for p in mesh.patches if p.name in names])
    b[mesh.face_left[far]] = True
    return ~b


def test_interior_viscous_flux_exact_for_linear_velocity(mesh):
    x = mesh.cell_centroid
    w = np.zeros((mesh.n_cells, 5))
    w[:, 0] = 1.0
    w[:, 1:4] = 0.2 + (x - 0.5) @ GRAD.T
    w[:, 4] = 1.0
    (_, f_inv), (sol, f_vis) = _fluxes(mesh, w)
    visc = f_inv - f_vis  # the viscous flux F_v S
    ok = _clean_cells(mesh)
    ni = mesh.n_interior
    faces = np.flatnonzero(ok[mesh.face_left[:ni]] & ok[mesh.face_right[:ni]])
    assert faces.size > 200
    div = np.trace(GRAD)
    tau = MU * (GRAD + GRAD.T - 2.0 / 3.0 * div * np.eye(3))
    sv = mesh.face_area_vec[faces]
    exact = sv @ tau.T
    assert np.abs(visc[faces, 1:4] - exact).max() < TOL
    # energy: face velocity (mean of the two cells) times tau.n; no heat flux (T uniform)
    uf = 0.5 * (w[mesh.face_left[faces], 1:4] + w[mesh.face_right[faces], 1:4])
    assert np.abs(visc[faces, 4] - np.sum(uf * exact, axis=1)).max() < TOL
    assert np.abs(visc[faces, 0]).max() == 0.0


def test_heat_flux_exact_for_linear_temperature(mesh):
    x = mesh.cell_centroid
    gt = np.array([0.4, -0.3, 0.8])
    w = np.zeros((mesh.n_cells, 5))
    w[:, 0] = 1.0
    w[:, 4] = 1.0 + (x - 0.5) @ gt  # rho = 1, R = 1: T = p is linear
    (_, f_inv), (sol, f_vis) = _fluxes(mesh, w)
    ok = _clean_cells(mesh)
    ni = mesh.n_interior
    faces = np.flatnonzero(ok[mesh.face_left[:ni]] & ok[mesh.face_right[:ni]])
    k = MU * sol.gas.cp / PR
    exact = k * mesh.face_area_vec[faces] @ gt
    assert np.abs((f_inv - f_vis)[faces, 4] - exact).max() < TOL
    assert np.abs((f_inv - f_vis)[faces, 1:4]).max() < TOL


def test_noslip_wall_shear_exact_for_linear_profile(mesh):
    """u = G (x - x_w) with u = 0 on the wall plane y = 0: wall traction tau . n exact."""
    g = GRAD.copy()
    g[:, 0] = 0.0
    g[:, 2] = 0.0  # u depends on y only, so it vanishes on the whole wall y = 0
    x = mesh.cell_centroid
    w = np.zeros((mesh.n_cells, 5))
    w[:, 0] = 1.0
    w[:, 1:4] = x @ g.T
    w[:, 4] = 1.0
    (_, _), (sol, _) = _fluxes(mesh, w)
    loads = sol.wall_loads(["wall"])
    ok = _clean_cells(mesh, ("far",))
    sel = ok[mesh.face_left[loads.faces]]
    assert sel.sum() > 10
    div = np.trace(g)
    tau = MU * (g + g.T - 2.0 / 3.0 * div * np.eye(3))
    n = loads.area_vec[sel] / loads.area[sel, None]
    assert np.abs(loads.shear[sel] - n @ tau.T).max() < TOL
    # traction on the wall = (p - p_inf) n - tau . n
    p_inf = sol.freestream.pressure
    assert (
        np.abs(loads.traction[sel] - ((loads.pressure[sel] - p_inf)[:, None] * n - n @ tau.T)).max()
        < TOL
    )
