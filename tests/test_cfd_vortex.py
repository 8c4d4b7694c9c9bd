"""Isentropic vortex advection: observed order of accuracy of the smooth-flow scheme.

The vortex (Shu 1998) is an exact solution that translates with the free stream;
on irregular triangles (prisms in 2-D) with least-squares MUSCL and explicit
SSP-RK3 the L2 density error must fall at the design rate 2.
"""

import math

import numpy as np
import pytest

from fsi_core.cfd import (
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.cfd.exact import isentropic_vortex
from fsi_core.mesh import rectangle


def vortex_error(n, riemann, limiter, t_end=0.5):
    mesh = rectangle(n, n, lengths=(10.0, 10.0), origin=(-5.0, -5.0), cell="tri")
    # free stream rho = u = 1 with p = 1 (Shu's units): M = 1/sqrt(gamma)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=1.0 / math.sqrt(1.4), nondimensional=True),
        numerics=NumericsSettings(riemann=riemann, limiter=limiter),
        time=TimeSettings(mode="unsteady", scheme="rk3", dt=1.0, cfl=0.8),
        boundaries={k: "farfield" for k in ("xmin", "xmax", "ymin", "ymax")},
    )
    sol = FlowSolver(mesh, s)
    x, y = mesh.cell_centroid[:, 0], mesh.cell_centroid[:, 1]
    sol.set_primitive(isentropic_vortex(x, y, 0.0, centre=(-0.5, 0.0)))
    sol.advance_to(t_end)
    exact = isentropic_vortex(x, y, t_end, centre=(-0.5, 0.0))
    vol = mesh.cell_volume
    return math.sqrt(np.sum((sol.primitive()[:, 0] - exact[:, 0]) ** 2 * vol) / vol.sum())


@pytest.mark.parametrize(
    "riemann,limiter",
    [
        ("roe", "none"),
        pytest.param("hllc", "venkatakrishnan", marks=pytest.mark.slow),
    ],
)
def test_vortex_observed_order_is_two(riemann, limiter):
    errs = [vortex_error(n, riemann, limiter) for n in (16, 32, 64)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    # design order 2; the coarsest grid (h = 0.6 vs vortex radius 1) is pre-asymptotic,
    # so require > 1.7 on the finest pair and > 1.4 on the coarse pair.
    assert orders[1] > 1.7 and orders[0] > 1.4, (errs, orders)


def test_first_order_scheme_is_first_order():
    """Control: order = 1 gives about first order (so the test above can fail)."""

    def err(n):
        mesh = rectangle(n, n, lengths=(10.0, 10.0), origin=(-5.0, -5.0), cell="tri")
        s = SolverSettings(
            freestream=FreeStreamSettings(mach=1.0 / math.sqrt(1.4), nondimensional=True),
            numerics=NumericsSettings(order=1),
            time=TimeSettings(mode="unsteady", scheme="rk3", dt=1.0, cfl=0.8),
            boundaries={k: "farfield" for k in ("xmin", "xmax", "ymin", "ymax")},
        )
        sol = FlowSolver(mesh, s)
        x, y = mesh.cell_centroid[:, 0], mesh.cell_centroid[:, 1]
        sol.set_primitive(isentropic_vortex(x, y, 0.0, centre=(-0.5, 0.0)))
        sol.advance_to(0.5)
        ex = isentropic_vortex(x, y, 0.5, centre=(-0.5, 0.0))
        return np.sqrt(np.mean((sol.primitive()[:, 0] - ex[:, 0]) ** 2))

    e1, e2 = err(16), err(32)
    assert math.log2(e1 / e2) < 1.3
