"""The validation protocol (rom.validation): held-out conditions and issue 7's metrics."""

import numpy as np
import pytest

from fsi_core.config import ConfigError
from rom import VolterraGAF
from rom import testing as T
from rom.hull import ConditionHull
from rom.validation import evaluate_family, split_by_condition


def _records():
    free = [T.free_response(0.55, 45.0, q, 1.0) for q in (700.0, 1000.0)]
    return list(T.training_records()) + free


def test_split_holds_out_whole_conditions_inside_the_training_hull():
    recs = _records()
    train, test_forced, test_free, held = split_by_condition(recs, held_out_fraction=0.5)
    assert held == [(0.55, 45.0)]  # the only condition inside the others' hull
    cond = {(r.config["flight"]["mach"], r.config["flight"]["alpha_deg"]) for r in train}
    assert not cond & set(held)
    assert all(r.kind == "forced_motion" for r in train)
    assert len(test_forced) == 2 and len(test_free) == 2
    hull = ConditionHull(np.array(sorted(cond)))
    assert hull.contains(0.55, 45.0)
    with pytest.raises(ConfigError, match="held_out_fraction"):
        split_by_condition(recs, held_out_fraction=1.0)


def test_evaluate_family_reports_issue_7_metrics():
    recs = _records()
    train, test_forced, test_free, _ = split_by_condition(recs, held_out_fraction=0.5)
    rom = VolterraGAF(n_basis=6, pole=0.8).fit(train)
    out = evaluate_family(rom, test_forced, test_free)
    m = out["metrics"]
    keys = ("gaf_nrmse", "delta_mae", "class_agreement", "speedup", "n_train_runs", "n_test_runs")
    assert all(k in m for k in keys)
    assert m["n_train_runs"] == len(train) and m["n_test_runs"] == 4
    assert np.isfinite(m["gaf_nrmse"]) and m["gaf_nrmse_fluctuating"] <= m["gaf_nrmse"] + 1e-12
    assert 0.0 <= m["class_agreement"] <= 1.0 and m["delta_mae"] >= 0.0
    assert len(out["free"]) == 2 and out["free"][0]["q_rom"].shape == out["free"][0]["q_full"].shape


def _stub(kind, mach, alpha, q=800.0, divergent=False):
    from types import SimpleNamespace

    return SimpleNamespace(
        kind=kind,
        status="completed",
        config={"flight": {"mach": mach, "alpha_deg": alpha, "q_dyn": q}},
        is_divergent_result=divergent,
        run_id=f"{kind}-{mach}-{alpha}-{q}",
    )


def test_split_of_the_reference_layout():
    """Forced motion on a Mach x alpha grid, free responses at conditions of their own
    (the reference dataset's design): every free response is a test run, one forced
    condition strictly inside the others' hull is held out for the GAF error, and the
    free-response conditions stay inside the training hull."""
    forced = [_stub("forced_motion", m, a) for m in (0.2, 0.4, 0.6, 0.85) for a in (0.0, 45.0, 90.0)]
    forced.append(_stub("forced_motion", 0.6, 45.0, q=500.0))
    free = [_stub("free_response", m, a) for m in (0.3, 0.5, 0.7) for a in (20.0, 45.0, 70.0)]
    for seed in range(4):
        train, test_forced, test_free, held = split_by_condition(forced + free, seed=seed)
        assert len(test_free) == 9
        gaf_held = sorted({(r.config["flight"]["mach"], r.config["flight"]["alpha_deg"])
                           for r in test_forced})
        assert gaf_held in ([(0.4, 45.0)], [(0.6, 45.0)])  # the two interior grid points
        assert len(train) + len(test_forced) == len(forced)
        train_c = {(r.config["flight"]["mach"], r.config["flight"]["alpha_deg"]) for r in train}
        assert not train_c & set(held)
        hull = ConditionHull(np.array(sorted(train_c)))
        assert hull.contains(np.array(held)[:, 0], np.array(held)[:, 1], tol=1e-6).all()
    # no GAF hold-out asked: all forced runs train
    train, test_forced, test_free, _ = split_by_condition(forced + free, gaf_holdout=0)
    assert len(train) == len(forced) and not test_forced and len(test_free) == 9
    with pytest.raises(ConfigError, match="gaf_holdout"):
        split_by_condition(forced + free, gaf_holdout=-1)


def test_dynamic_pressure_check_on_a_system_that_scales():
    """The synthetic aerodynamics are dimensional and obey the q-scaling exactly: two
    forced runs with the same non-dimensional motion at 600 and 1000 Pa (same velocity,
    so the same reduced-time grid) collapse to round-off (measured 1e-14; asserted
    1e-10), and a Volterra ROM fitted on the 600 Pa run alone predicts the 1000 Pa run
    exactly as well as its own training run (the same non-dimensional prediction)."""
    from rom.synthetic import forced_motion_record
    from rom.validation import dynamic_pressure_check

    runs = [
        forced_motion_record(T.aero(), mach=0.55, q_dyn=q, alpha_deg=45.0, signal="random",
                             seed=3, duration=3.0)
        for q in (600.0, 1000.0, 600.0)
    ]
    runs[2].run_id = "another-600"
    rom = VolterraGAF(n_basis=6, pole=0.8).fit(runs[:1])
    out = dynamic_pressure_check(runs[:2], {"volterra": rom})
    assert len(out) == 1
    e = out[0]
    # equal run counts: the higher dynamic pressure is the reference
    assert e["q_dyn"] == [1000.0, 600.0] and e["condition"] == [0.55, 45.0]
    assert e["collapse"]["eta_mismatch"] < 1e-10 and e["collapse"]["coeff_nrmse"] < 1e-10
    m = e["models"]["volterra"]
    assert m["in_training"] == [False, True]
    assert m["gaf_nrmse"][0] == pytest.approx(m["gaf_nrmse"][1], rel=1e-9)
    # one dynamic pressure only: nothing to check
    assert dynamic_pressure_check([runs[0], runs[2]]) == []
