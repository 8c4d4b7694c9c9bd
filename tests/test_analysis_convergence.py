"""Discretisation studies: observed order, Richardson extrapolation, cheapest converged level."""

import math

import pytest

from fsi_core.analysis.convergence import (
    first_converged,
    observed_order,
    refinement_study,
    richardson_extrapolate,
)
from fsi_core.config import ConfigError


@pytest.mark.parametrize(
    "p, hs", [(2.0, (0.4, 0.2, 0.1)), (1.3, (1.0, 0.63, 0.4)), (3.0, (1.0, 0.5, 0.33))]
)
def test_observed_order_and_extrapolation_recover_a_known_sequence(p, hs):
    exact, c = 0.37, -1.9
    phi = [exact + c * h**p for h in hs]
    o = observed_order(hs, phi)
    assert o["monotone"] is True
    assert o["order"] == pytest.approx(p, rel=1e-6)
    assert o["extrapolated"] == pytest.approx(exact, rel=1e-6)
    # the fine-grid GCI bounds the fine level's true relative error (safety factor 1.25)
    assert o["gci_fine"] >= abs(phi[-1] - exact) / abs(phi[-1])


def test_oscillating_sequence_has_no_order():
    o = observed_order((1.0, 0.6, 0.36), (1.0, 1.2, 1.1))
    assert o["monotone"] is False and o["order"] is None and o["extrapolated"] is None
    assert "oscillat" in o["note"]


def test_richardson_two_levels_matches_the_formula():
    assert richardson_extrapolate(1.01, 1.04, 2.0, 2.0) == pytest.approx(1.0)
    with pytest.raises(ConfigError, match="ratio"):
        richardson_extrapolate(1.0, 1.1, 0.5, 2.0)


def test_refinement_study_handles_missing_values():
    r = refinement_study((1.0, 0.63, 0.4), (600.0, None, 500.0))
    assert r["relative_change"] == [None, None]
    assert r["observed"] is None
    r = refinement_study((1.0, 0.63), (600.0, 500.0))
    assert r["relative_change"] == [pytest.approx(-0.2)]


def test_levels_must_go_coarse_to_fine():
    with pytest.raises(ConfigError, match="coarse to fine"):
        refinement_study((0.4, 0.63, 1.0), (1.0, 2.0, 3.0))
    with pytest.raises(ConfigError, match="positive"):
        observed_order((1.0, 0.0, -1.0), (1.0, 2.0, 3.0))


def test_first_converged_needs_tolerance_and_interval():
    # level 0 within 10 % of level 1 but outside its interval; level 1 passes against 2
    sel = first_converged([900.0, 1000.0, 1040.0], [None, (960.0, 1040.0), (1000.0, 1100.0)])
    assert sel["index"] == 1
    assert sel["checks"][0]["within_tol"] is True and sel["checks"][0]["inside_ci"] is False
    # none passes: the answer is None, never the finest by default
    sel = first_converged([500.0, 800.0, None])
    assert sel["index"] is None
    assert not any(c["passes"] for c in sel["checks"])
    assert math.isclose(
        first_converged([99.0, 100.0], rel_tol=0.02)["checks"][0]["relative_difference"], 0.01
    )
