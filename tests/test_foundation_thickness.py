"""Thickness shortcut of the paper (Sec. 6.1): M x tau, K x tau^3."""

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from fsi_core.config import ConfigError
from fsi_core.structure.modal import ModalModel
from fsi_core.structure.thickness import scale_thickness

# Dense eigen-solutions of a 30-DOF system are accurate to ~1e-13 relative;
# 1e-10 leaves three orders of margin for the products checked below.
RTOL = 1e-10


def spring_mass_system(n_nodes=10, seed=3):
    """3-D lumped masses joined by axial springs and grounded by weak springs:
    returns coordinates, M, K (3 n x 3 n, node-major x,y,z)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n_nodes, 3))
    ndof = 3 * n_nodes
    k = np.zeros((ndof, ndof))
    for i in range(n_nodes):
        for j in range(i + 1, n_nodes):
            d = x[j] - x[i]
            e = d / np.linalg.norm(d)
            kij = rng.uniform(1e3, 1e4) * np.outer(e, e)
            for a, b, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
                k[3 * a:3 * a + 3, 3 * b:3 * b + 3] += s * kij
    k += 50.0 * np.eye(ndof)  # grounding springs: no rigid-body modes
    m = np.diag(np.repeat(rng.uniform(0.5, 2.0, n_nodes), 3))
    return x, m, k


def modal_model(x, m, k, n_modes=4):
    w2, v = eigh(k, m, subset_by_index=[0, n_modes - 1])  # v^T M v = I
    shapes = v.T.reshape(n_modes, x.shape[0], 3)
    return ModalModel(node_coords=x, frequencies_hz=np.sqrt(w2) / (2 * np.pi),
                      damping_ratios=0.01, mode_shapes=shapes, metadata={"source": "test"})


@pytest.mark.parametrize("tau", [0.7, 1.2, 1.5, 1.8])
def test_scaled_model_is_mass_normalised_eigenpair(tau):
    x, m, k = spring_mass_system()
    model = modal_model(x, m, k)
    scaled = scale_thickness(model, tau)
    phi = scaled.mode_shapes.reshape(model.n_modes, -1).T  # (ndof, m)
    m_t, k_t = tau * m, tau**3 * k
    # generalized mass under the scaled mass matrix is still I
    assert np.allclose(phi.T @ m_t @ phi, np.eye(model.n_modes), rtol=RTOL, atol=RTOL)
    # generalized stiffness is diag(omega'^2) and (K', M') phi' = omega'^2 phi'
    w_t = 2 * np.pi * scaled.frequencies_hz
    assert np.allclose(phi.T @ k_t @ phi, np.diag(w_t**2), rtol=RTOL, atol=RTOL * w_t.max() ** 2)
    assert np.allclose(k_t @ phi, m_t @ phi * w_t**2, rtol=RTOL, atol=RTOL * np.abs(k_t @ phi).max())
    # and those are the eigenvalues of the scaled system
    ref = np.sqrt(eigh(k_t, m_t, eigvals_only=True, subset_by_index=[0, model.n_modes - 1]))
    assert np.allclose(w_t, ref, rtol=RTOL)
    assert np.allclose(scaled.frequencies_hz, tau * model.frequencies_hz, rtol=1e-15)
    assert np.allclose(scaled.mode_shapes, model.mode_shapes / math.sqrt(tau), rtol=1e-15)
    assert scaled.metadata["tau"] == tau and scaled.metadata["source"] == "test"
    assert np.array_equal(scaled.damping_ratios, model.damping_ratios)


def test_paper_numbers_and_composition():
    x = np.zeros((1, 3))
    model = ModalModel(node_coords=x, frequencies_hz=[2.2, 5.8, 9.1, 11.5], damping_ratios=0.0,
                       mode_shapes=np.ones((4, 1, 3)))
    s = scale_thickness(model, 1.5)
    # the paper quotes 3.3, 8.7, 13.7 and 17.3 Hz (rounded to 0.1 Hz) at tau = 1.5
    assert np.allclose(s.frequencies_hz, [3.3, 8.7, 13.65, 17.25], rtol=1e-14)
    # within half a unit of the paper's last digit
    assert np.all(np.abs(s.frequencies_hz - [3.3, 8.7, 13.7, 17.3]) <= 0.05 + 1e-12)
    twice = scale_thickness(scale_thickness(model, 1.2), 1.5)
    assert twice.metadata["tau"] == pytest.approx(1.8)
    assert np.allclose(twice.frequencies_hz, 1.8 * model.frequencies_hz, rtol=1e-14)


def test_generalized_masses_kept_for_unnormalised_shapes():
    x = np.zeros((1, 3))
    model = ModalModel(node_coords=x, frequencies_hz=[1.0, 2.0], damping_ratios=0.0,
                       mode_shapes=np.ones((2, 1, 3)), generalized_masses=[3.0, 0.5])
    s = scale_thickness(model, 2.0)
    assert np.array_equal(s.generalized_masses, model.generalized_masses)
    assert np.allclose(s.mode_shapes, model.mode_shapes / math.sqrt(2.0))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "thick"])
def test_bad_tau_refused(bad):
    x = np.zeros((1, 3))
    model = ModalModel(node_coords=x, frequencies_hz=[1.0], damping_ratios=0.0,
                       mode_shapes=np.ones((1, 1, 3)))
    with pytest.raises(ConfigError, match="tau"):
        scale_thickness(model, bad)
