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
