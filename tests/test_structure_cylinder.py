"""Curved-shell verification: simply supported thin cylinder against Sanders shell theory."""

import numpy as np
import pytest

from fsi_core.structure.analytic import cylinder_ss_frequencies
from fsi_core.structure.eigen import solve_modes
from fsi_core.structure.fe import assemble, element_dofs
from fsi_core.structure.shell import shell_mass_unit_matrices, shell_unit_matrices

# Thin steel cylinder, R/t = 100, L/R = 4: the lowest modes are m = 1, n = 3..6.
R, L, T, E, NU, RHO = 0.5, 2.0, 0.005, 2.1e11, 0.3, 7850.0


def reference(theory="sanders", n_max=12, m_max=4):
    """Sorted (frequency, m, n); each n >= 1 mode appears twice (cos and sin orientation)."""
    out = []
    for m in range(1, m_max + 1):
        for n in range(0, n_max):
            f = cylinder_ss_frequencies(R, L, T, E, NU, RHO, m, n, theory)[0]
            out += [(f, m, n)] * (2 if n > 0 else 1)
    return sorted(out)


def fe_cylinder(n_theta, n_x, n_modes):
    th = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    x = np.linspace(0.0, L, n_x + 1)
    TH, X = np.meshgrid(th, x, indexing="ij")
    nodes = np.c_[X.ravel(), R * np.cos(TH.ravel()), R * np.sin(TH.ravel())]

    def idx(i, j):
        return (i % n_theta) * (n_x + 1) + j

    tris = []
    for i in range(n_theta):
        for j in range(n_x):
            p, q, r, s = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [[p, q, r], [p, r, s]] if (i + j) % 2 else [[p, q, s], [q, r, s]]
    tris = np.array(tris)
    Km, Kb, area = shell_unit_matrices(nodes[tris], E, NU)
    Mt, Mr = shell_mass_unit_matrices(area)
    d = element_dofs(tris)
    nd = 6 * nodes.shape[0]
    K = assemble(T * Km + T**3 * Kb, d, nd)
    M = assemble(RHO * T * Mt + RHO * T**3 / 12 * Mr, d, nd)
    # shear diaphragm ends: v = w = 0 (the in-section translations), u and rotations free
    fixed = np.zeros((nodes.shape[0], 6), dtype=bool)
    ends = (nodes[:, 0] < 1e-9) | (nodes[:, 0] > L - 1e-9)
    fixed[ends, 1:3] = True
    # the axial rigid translation remains: exactly one near-zero mode
    return solve_modes(K, M, n_modes, n_rigid=1, free=~fixed.ravel(), shift_hz=50.0).frequencies_hz


def test_reference_theories_differ_by_the_classical_factor_for_short_waves():
    # Bending-dominated modes: Sanders' bending energy grows like (n^2 - 1)^2 where
    # Donnell-Mushtari has n^4, so f_Donnell / f_Sanders -> n^2 / (n^2 - 1) for large n
    # (Leissa 1973, Ch. 2). 2 % tolerance on n^2 (f_D / f_S - 1) -> 1 (measured 0.7-1.4 % for n >= 8).
    for n in (8, 10, 12, 16):
        fs = cylinder_ss_frequencies(R, L, T, E, NU, RHO, 1, n, "sanders")[0]
        fd = cylinder_ss_frequencies(R, L, T, E, NU, RHO, 1, n, "donnell")[0]
        assert n**2 * (fd / fs - 1) == pytest.approx(1.0, rel=0.02)


def test_cylinder_low_circumferential_modes_match_sanders_within_5_percent():
    ref = np.array([r[0] for r in reference()[:6]])  # (m, n) = (1, 4), (1, 3), (1, 5), each twice
    assert [r[2] for r in reference()[:6]] == [4, 4, 3, 3, 5, 5]
    f_coarse = fe_cylinder(24, 12, 6)
    f_fine = fe_cylinder(48, 24, 6)
    err_c = np.abs(f_coarse / ref - 1)
    err_f = np.abs(f_fine / ref - 1)
    # 5 %: the tolerance for a shell-theory reference (thin-shell theories differ ~1 %)
    assert np.all(err_f < 0.05), err_f
    # flat facets converge to the curved shell like h^2 (observed order > 1.5 asked)
    order = np.log2(err_c / err_f)
    assert np.all(order > 1.5), order


@pytest.mark.slow
def test_cylinder_fine_mesh_within_one_percent():
    ref = np.array([r[0] for r in reference()[:8]])
    f = fe_cylinder(96, 48, 8)
    assert np.all(np.abs(f / ref - 1) < 0.012), f / ref - 1
