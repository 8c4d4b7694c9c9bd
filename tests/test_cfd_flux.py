"""Pointwise convective fluxes: consistency, conservation, invariance, upwinding.

Parametrised over the Riemann-solver registry, so a new solver is tested the day
it is registered.
"""

import numpy as np
import pytest

from fsi_core.cfd.flux import riemann_params, riemann_solvers
from fsi_core.cfd.flux.kernels import ale_flux

GAMMA = 1.4
# Round-off tolerance: fluxes are O(1)-O(10) sums of a few dozen products, so
# their round-off is a few ulps of 10 (~1e-14); 1e-12 leaves margin, yet any
# formula error (O(1) differences) fails by orders of magnitude.
TOL = 1e-12


def random_states(rng, n):
    rho = rng.uniform(0.2, 3.0, n)
    vel = rng.normal(0.0, 1.0, (n, 3))
    p = rng.uniform(0.2, 3.0, n)
    return np.column_stack([rho, vel, p])


def unit(rng):
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


@pytest.fixture(scope="module")
def rp():
    return riemann_params(GAMMA, entropy_fix=0.1, cutoff_mach=0.3)


@pytest.mark.parametrize("name", riemann_solvers.names())
def test_consistency_with_grid_velocity(name, rp):
    """F(w, w; n, vg) equals the physical ALE flux for any state, normal and grid speed."""
    k = riemann_solvers.get(name).kernel
    rng = np.random.default_rng(1)
    out, ref = np.empty(5), np.empty(5)
    for w in random_states(rng, 100):
        n, vg = unit(rng), rng.normal()
        k(w, w, n, vg, rp, out)
        ale_flux(w, n, vg, GAMMA, ref)
        assert np.max(np.abs(out - ref)) < TOL * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("name", riemann_solvers.names())
def test_conservation_antisymmetry(name, rp):
    """F(wl, wr; n, vg) = -F(wr, wl; -n, -vg): what leaves one cell enters the other."""
    k = riemann_solvers.get(name).kernel
    rng = np.random.default_rng(2)
    a, b = np.empty(5), np.empty(5)
    ws = random_states(rng, 200)
    for wl, wr in zip(ws[:100], ws[100:], strict=True):
        n, vg = unit(rng), rng.normal()
        k(wl, wr, n, vg, rp, a)
        k(wr, wl, -n, -vg, rp, b)
        assert np.max(np.abs(a + b)) < TOL * max(1.0, np.max(np.abs(a)))


def rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.mark.parametrize("name", riemann_solvers.names())
def test_rotational_invariance(name, rp):
    """Rotating both states and the normal rotates the momentum flux the same way."""
    k = riemann_solvers.get(name).kernel
    rng = np.random.default_rng(3)
    a, b = np.empty(5), np.empty(5)
    ws = random_states(rng, 100)
    for wl, wr in zip(ws[:50], ws[50:], strict=True):
        n, vg, q = unit(rng), rng.normal(), rotation(rng)
        k(wl, wr, n, vg, rp, a)
        wl2, wr2 = wl.copy(), wr.copy()
        wl2[1:4] = q @ wl[1:4]
        wr2[1:4] = q @ wr[1:4]
        k(wl2, wr2, q @ n, vg, rp, b)
        assert abs(a[0] - b[0]) < TOL * 10 and abs(a[4] - b[4]) < TOL * 10
        assert np.max(np.abs(q @ a[1:4] - b[1:4])) < TOL * 10


@pytest.mark.parametrize(
    "name", [n for n in riemann_solvers.names() if riemann_solvers.get(n).upwind]
)
def test_supersonic_upwinding(name, rp):
    """Flow supersonic from left to right (relative to the moving face): F = F(w_L)."""
    k = riemann_solvers.get(name).kernel
    rng = np.random.default_rng(4)
    out, ref = np.empty(5), np.empty(5)
    for _ in range(50):
        n, vg = unit(rng), rng.normal()
        wl, wr = random_states(rng, 2)
        for w in (wl, wr):  # normal Mach number 3 relative to the face
            c = np.sqrt(GAMMA * w[4] / w[0])
            w[1:4] += (3.0 * c + vg - w[1:4] @ n) * n
        k(wl, wr, n, vg, rp, out)
        ale_flux(wl, n, vg, GAMMA, ref)
        assert np.max(np.abs(out - ref)) < TOL * np.max(np.abs(ref))


@pytest.mark.parametrize(
    "name", [n for n in riemann_solvers.names() if riemann_solvers.get(n).exact_contact]
)
def test_stationary_contact_is_exact(name, rp):
    """A contact at rest (density jump, equal p, zero normal velocity) gives zero mass flux
    and the pressure flux p n exactly (no numerical diffusion of the contact)."""
    k = riemann_solvers.get(name).kernel
    rng = np.random.default_rng(5)
    out = np.empty(5)
    for _ in range(50):
        n = unit(rng)
        t = np.cross(n, unit(rng))  # tangential velocity (a shear layer at rest)
        wl = np.array([rng.uniform(0.2, 3), *(0.7 * t), 1.3])
        wr = np.array([rng.uniform(0.2, 3), *(0.7 * t), 1.3])
        k(wl, wr, n, 0.0, rp, out)
        assert abs(out[0]) < TOL
        assert np.max(np.abs(out[1:4] - 1.3 * n)) < TOL
        assert abs(out[4]) < TOL


def test_registry_refuses_unknown_name():
    with pytest.raises(KeyError, match="unknown Riemann solver 'roe2'"):
        riemann_solvers.get("roe2")
