"""Shell element verification on flat plates: patch tests, Leissa's plate frequencies, mesh convergence."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from fsi_core.structure.analytic import cantilever_square_plate_frequencies, ss_plate_frequencies
from fsi_core.structure.eigen import solve_modes
from fsi_core.structure.fe import assemble, element_dofs
from fsi_core.structure.shell import (dkt_curvature_matrix, opt_membrane_stiffness, plane_stress_matrix,
                                      shell_mass_unit_matrices, shell_unit_matrices)

E, NU, RHO, T, A = 2.1e11, 0.3, 7850.0, 0.01, 1.0


def rect_mesh(nx, ny, lx, ly, y0=0.0, pattern="alternate"):
    x = np.linspace(0.0, lx, nx + 1)
    y = np.linspace(y0, y0 + ly, ny + 1)
    X, Y = np.meshgrid(x, y, indexing="ij")
    nodes = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]

    def idx(i, j):
        return i * (ny + 1) + j

    tris = []
    for i in range(nx):
        for j in range(ny):
            p, q, r, s = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            if pattern == "alternate" and (i + j) % 2:
                tris += [[p, q, s], [q, r, s]]
            else:
                tris += [[p, q, r], [p, r, s]]
    return nodes, np.array(tris)


def plate_matrices(nodes, tris, t=T):
    Km, Kb, area = shell_unit_matrices(nodes[tris], E, NU)
    Mt, Mr = shell_mass_unit_matrices(area)
    dofs = element_dofs(tris)
    nd = 6 * nodes.shape[0]
    K = assemble(t * Km + t**3 * Kb, dofs, nd)
    M = assemble(RHO * t * Mt + RHO * t**3 / 12 * Mr, dofs, nd)
    return K, M


def plate_frequencies(n, bc, n_modes=5):
    nodes, tris = rect_mesh(n, n, A, A)
    K, M = plate_matrices(nodes, tris)
    fixed = np.zeros((nodes.shape[0], 6), dtype=bool)
    fixed[:, [0, 1, 5]] = True  # in-plane (membrane) DOFs: uncoupled from bending in a flat plate
    x, y = nodes[:, 0], nodes[:, 1]
    tol = 1e-9
    if bc == "ssss":
        fixed[(x < tol) | (x > A - tol) | (y < tol) | (y > A - tol), 2] = True
        # Kirchhoff simple support: the edge-tangent slope dw/ds = 0 too
        fixed[(x < tol) | (x > A - tol), 3] = True  # edge along y: theta_x = dw/dy
        fixed[(y < tol) | (y > A - tol), 4] = True  # edge along x: theta_y = -dw/dx
    else:  # cantilever, clamped at x = 0
        fixed[x < tol, 2:5] = True
    sol = solve_modes(K, M, n_modes, n_rigid=0, free=~fixed.ravel(), shift_hz=1.0)
    return sol.frequencies_hz


def test_dkt_reproduces_constant_curvature_exactly():
    # Patch test: w = a x^2/2 + b y^2/2 + c x y; beta = -grad w, theta_x = w_y, theta_y = -w_x
    xy = np.array([[[0.0, 0.0], [2.0, 0.3], [0.7, 1.6]]])
    a, b, c = 1.3, -0.7, 0.4
    U = []
    for x, y in xy[0]:
        U += [0.5 * a * x * x + 0.5 * b * y * y + c * x * y, b * y + c * x, -(a * x + c * y)]
    for xi, eta in ((0.2, 0.3), (0.5, 0.1), (1 / 3, 1 / 3)):
        kappa = dkt_curvature_matrix(xy, xi, eta)[0] @ np.array(U)
        np.testing.assert_allclose(kappa, [-a, -b, -2 * c], rtol=0, atol=1e-12)


def test_flat_shell_element_has_exactly_six_rigid_modes_in_any_orientation():
    rng = np.random.default_rng(3)
    X = np.array([[0.0, 0.0, 0.0], [2.0, 0.3, 0.0], [0.7, 1.6, 0.0]])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    X = X @ Q.T + rng.normal(size=3)
    Km, Kb, _ = shell_unit_matrices(X[None], 1.0, 0.3)
    ev = np.linalg.eigvalsh(Km[0] + Kb[0])
    # zero to round-off (relative to the largest eigenvalue) exactly 6 times
    assert np.sum(np.abs(ev) < 1e-10 * ev.max()) == 6
    assert np.all(ev[6:] > 1e-4 * ev.max())


def test_opt_membrane_is_nearly_exact_in_in_plane_bending():
    # Cantilever strip 10 x 1 in plane stress (nu = 0) under an end couple: exact tip
    # deflection M L^2 / (2 E I). A constant-strain triangle locks badly on this coarse
    # 4 x 2 mesh; the OPT element is built to be (nearly) exact for pure in-plane
    # bending of rectangular patterns; 1 % covers the diagonal split (measured 0.13 %).
    Lb, H, t = 10.0, 1.0, 1.0
    nodes, tris = rect_mesh(4, 2, Lb, H, y0=-H / 2, pattern="same")
    Km, _, _ = shell_unit_matrices(nodes[tris], 1.0, 0.0)
    K = assemble(t * Km, element_dofs(tris), 6 * nodes.shape[0])
    fixed = np.zeros((nodes.shape[0], 6), dtype=bool)
    fixed[:, [2, 3, 4]] = True
    x0 = nodes[:, 0] < 1e-9
    fixed[x0, 0] = True
    fixed[x0 & (np.abs(nodes[:, 1]) < 1e-9), 1] = True
    I = t * H**3 / 12
    F = np.zeros((nodes.shape[0], 6))
    end = np.flatnonzero(nodes[:, 0] > Lb - 1e-9)
    end = end[np.argsort(nodes[end, 1])]
    ye = nodes[end, 1]
    for a, b in zip(range(len(end) - 1), range(1, len(end))):  # consistent loads of s_x = -M y / I
        h = ye[b] - ye[a]
        sa, sb = -ye[a] / I * t, -ye[b] / I * t
        F[end[a], 0] += h * (2 * sa + sb) / 6
        F[end[b], 0] += h * (sa + 2 * sb) / 6
    f = ~fixed.ravel()
    u = np.zeros(6 * nodes.shape[0])
    u[f] = spla.spsolve(K[f][:, f].tocsc(), F.ravel()[f])
    tip = np.flatnonzero((nodes[:, 0] > Lb - 1e-9) & (np.abs(nodes[:, 1]) < 1e-9))[0]
    assert u[6 * tip + 1] / (Lb**2 / (2 * I)) == pytest.approx(1.0, rel=0.01)


def test_opt_membrane_passes_patch_test_for_constant_strain():
    xy = np.array([[[0.0, 0.0], [2.0, 0.3], [0.7, 1.6]]])
    C = plane_stress_matrix(1.0, 0.3)
    K = opt_membrane_stiffness(xy, C, 0.3)[0]
    # linear field u = e_xx x, v = e_yy y + g x (with its rigid rotation as drilling DOF)
    exx, eyy, g = 0.01, -0.003, 0.004
    U = []
    for x, y in xy[0]:
        U += [exx * x, eyy * y + g * x, 0.5 * g]
    U = np.array(U)
    # strain energy must equal the continuum value A/2 eps^T C eps
    d1, d2 = xy[0, 1] - xy[0, 0], xy[0, 2] - xy[0, 0]
    area = 0.5 * abs(d1[0] * d2[1] - d1[1] * d2[0])
    eps = np.array([exx, eyy, g])
    assert 0.5 * U @ K @ U == pytest.approx(0.5 * area * eps @ C @ eps, rel=1e-12)


@pytest.mark.parametrize("bc", ["ssss", "cfff"])
def test_plate_frequencies_match_leissa_and_converge_at_second_order(bc):
    # Reference: Navier (exact) for SSSS, Leissa (1973) for the CFFF square plate.
    if bc == "ssss":
        ref = ss_plate_frequencies(A, A, T, E, NU, RHO, n_modes=5)
        n_check = 3  # modes 4-5 need n = 32 for 2 %: see the slow test
    else:
        ref = cantilever_square_plate_frequencies(A, T, E, RHO, NU)
        n_check = 5
    f8 = plate_frequencies(8, bc)
    f16 = plate_frequencies(16, bc)
    err8 = np.abs(f8 / ref - 1)
    err16 = np.abs(f16 / ref - 1)
    # 2 %: the accuracy target on a fine enough mesh (16 x 16 x 2 triangles)
    assert np.all(err16[:n_check] < 0.02), err16
    if bc == "ssss":
        # DKT frequencies converge like h^2: halving h divides the error by ~4 (>= 3 asked)
        order = np.log2(err8[:3] / err16[:3])
        assert np.all(order > 1.6), order


@pytest.mark.slow
def test_plate_frequencies_fine_mesh_within_one_percent():
    for bc, ref in (("ssss", ss_plate_frequencies(A, A, T, E, NU, RHO, n_modes=5)),
                    ("cfff", cantilever_square_plate_frequencies(A, T, E, RHO, NU))):
        f = plate_frequencies(32, bc)
        assert np.all(np.abs(f / ref - 1) < 0.01), (bc, f / ref - 1)
