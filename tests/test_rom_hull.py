"""Training hull and interpolation over (Mach, alpha) (rom.hull)."""

import warnings

import numpy as np
import pytest

from fsi_core.config import ConfigError
from rom.hull import (
    ConditionHull,
    ExtrapolationError,
    ExtrapolationWarning,
    check_trusted,
    condition_interpolators,
    interpolation_weights,
)

#: Interpolation weights are exact for affine fields up to round-off of a few
#: barycentric / RBF solves on O(1) unit-box coordinates.
EXACT = 1e-9

GRID = np.array([(m, a) for m in (0.3, 0.5, 0.8) for a in (0.0, 45.0, 90.0)])


def _affine(p):
    return 0.3 + 2.0 * p[:, 0] - 0.01 * p[:, 1]


def test_two_dimensional_hull_membership():
    h = ConditionHull(GRID)
    assert h.dim == 2
    inside = h.contains([0.3, 0.8, 0.55, 0.4], [0.0, 90.0, 30.0, 89.9])
    assert inside.tolist() == [True, True, True, True]
    outside = h.contains([0.29, 0.85, 0.5, 0.5], [0.0, 45.0, -1.0, 91.0])
    assert not outside.any()
    assert h.contains(np.full((2, 3), 0.5), 45.0).shape == (2, 3)


@pytest.mark.parametrize("method", condition_interpolators.names())
def test_weights_reproduce_training_values(method):
    h = ConditionHull(GRID)
    w = interpolation_weights(h, GRID[:, 0], GRID[:, 1], method)
    np.testing.assert_allclose(w, np.eye(GRID.shape[0]), atol=EXACT)


@pytest.mark.parametrize("method", ["linear", "rbf", "quintic"])
def test_weights_are_exact_for_affine_fields_inside(method):
    h = ConditionHull(GRID)
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(0.3, 0.8, 50), rng.uniform(0.0, 90.0, 50)])
    w = interpolation_weights(h, q[:, 0], q[:, 1], method)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=EXACT)
    np.testing.assert_allclose(w @ _affine(GRID), _affine(q), atol=EXACT)


def test_quintic_is_exact_for_quadratic_fields():
    h = ConditionHull(GRID)
    rng = np.random.default_rng(1)
    q = np.column_stack([rng.uniform(0.3, 0.8, 30), rng.uniform(0.0, 90.0, 30)])

    def quad(p):
        return 1.0 + p[:, 0] ** 2 - 3e-4 * p[:, 1] ** 2 + 0.02 * p[:, 0] * p[:, 1]

    w = interpolation_weights(h, q[:, 0], q[:, 1], "quintic")
    np.testing.assert_allclose(w @ quad(GRID), quad(q), atol=EXACT)
    # too few conditions for the quadratic part: it falls back to the thin-plate spline
    small = ConditionHull(GRID[[0, 2, 6, 8, 4]])
    np.testing.assert_allclose(
        interpolation_weights(small, [0.5], [30.0], "quintic"),
        interpolation_weights(small, [0.5], [30.0], "rbf"),
        atol=EXACT,
    )


def test_linear_outside_is_nearest_and_rbf_extrapolates_affinely():
    h = ConditionHull(GRID)
    w_lin = interpolation_weights(h, [0.9], [100.0], "linear")
    assert (
        w_lin[0].tolist()
        == np.eye(9)[np.argmin(np.hypot(GRID[:, 0] - 0.9, GRID[:, 1] - 100))].tolist()
    )
    w_rbf = interpolation_weights(h, [0.9], [100.0], "rbf")
    assert w_rbf @ _affine(GRID) == pytest.approx(_affine(np.array([[0.9, 100.0]])), abs=EXACT)


def test_one_dimensional_hull_is_a_segment():
    pts = np.array([(0.3, 45.0), (0.5, 45.0), (0.8, 45.0)])
    h = ConditionHull(pts)
    assert h.dim == 1
    assert h.contains([0.3, 0.65, 0.8], 45.0).all()
    assert not h.contains([0.65, 0.2, 0.85], [50.0, 45.0, 45.0]).any()
    w = interpolation_weights(h, [0.4, 0.65], [45.0, 45.0], "linear")
    np.testing.assert_allclose(w, [[0.5, 0.5, 0.0], [0.0, 0.5, 0.5]], atol=EXACT)
    for method in ("linear", "rbf"):
        wq = interpolation_weights(h, [0.42], [45.0], method)
        assert wq @ pts[:, 0] == pytest.approx(0.42, abs=EXACT)


def test_single_condition_hull_is_the_point():
    h = ConditionHull([(0.6, 45.0)])
    assert h.dim == 0
    assert h.contains(0.6, 45.0)
    assert not h.contains(0.6, 45.1)
    assert interpolation_weights(h, [0.1, 0.9], [0.0, 90.0]).tolist() == [[1.0], [1.0]]


def test_extrapolation_policy():
    h = ConditionHull(GRID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_trusted(h, 0.5, 45.0, "warn").all()  # inside: silent
    with pytest.warns(ExtrapolationWarning, match="outside its training hull"):
        mask = check_trusted(h, [0.5, 0.9], [45.0, 45.0], "warn")
    assert mask.tolist() == [True, False]
    with pytest.raises(ExtrapolationError, match="Mach 0.9"):
        check_trusted(h, 0.9, 45.0, "error")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_trusted(h, 0.9, 45.0, "ignore")
    with pytest.raises(ConfigError, match="extrapolation = 'maybe'"):
        check_trusted(h, 0.5, 45.0, "maybe")
