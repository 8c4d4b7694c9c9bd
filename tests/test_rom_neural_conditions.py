"""Neural ROM with one run per condition: early stopping on held-out training conditions."""

import numpy as np

from rom import testing as T
from rom.hull import ConditionHull
from rom.neural import NeuralGAF

#: A 3 x 3 grid, one forced run each (the reference dataset's design): five conditions lie
#: inside the hull of the others, enough to hold some out for early stopping.
GRID = tuple((m, a) for m in (0.4, 0.55, 0.7) for a in (0.0, 45.0, 90.0))


def test_epochs_are_chosen_on_held_out_conditions_then_all_runs_are_used(tmp_path):
    # short runs, few epochs, one member: the test is of the protocol, not of the fit
    runs = list(T.training_records(conditions=GRID, signals=("random",), seed=21,
                                   duration=1.5))
    params = dict(T.TINY_PARAMS["neural"], max_epochs=4, patience=2, n_members=1,
                  skip_basis="auto", cond_hidden="auto")
    nn = NeuralGAF(**params).fit(runs)
    # the skip's size is the candidate pair with the least leave-one-condition-out error
    from rom.neural import COND_HIDDEN_CANDIDATES, SKIP_BASIS_CANDIDATES

    cv = nn.size_cv_
    assert set(cv) == {f"{a},{b}" for a in SKIP_BASIS_CANDIDATES for b in COND_HIDDEN_CANDIDATES}
    assert f"{nn.skip_basis_},{nn.cond_hidden_}" == min(cv, key=cv.get)
    # validation = whole runs of ~20 % of the conditions (2 of 9), each inside the hull of
    # the conditions left for training (interpolation, the ROM's use)
    by_id = {r.run_id: (r.config["flight"]["mach"], r.config["flight"]["alpha_deg"])
             for r in runs}
    held = [by_id[i] for i in nn.validation_run_ids_]
    assert len(held) == 2
    rest = np.array([c for c in GRID if c not in held])
    assert np.all(ConditionHull(rest).contains(*np.array(held).T, tol=1e-6))
    for h in nn.training_history_:
        cv = h["condition_validation"]
        # the member is retrained on every run for the epoch count early stopping chose,
        # keeping the least-squares start unless an epoch lowers the training loss
        assert h["stopped"] in ("fixed_epochs", "max_epochs")
        assert h["epochs"] == cv["best_epoch"] + 1
        assert h["best_epoch"] < h["epochs"]
        assert cv["best_val_loss"] <= cv["initial_val_loss"]
        assert cv["best_val_loss"] == min([cv["initial_val_loss"]] + cv["val_loss"])
        if cv["best_epoch"] >= 0:
            assert cv["val_loss"][cv["best_epoch"]] == cv["best_val_loss"]
    # every condition is in the final model (the static part is exact at each of them)
    assert nn.static_conditions_.shape[1] == len(GRID)
    # the drift order was chosen by leave-one-condition-out among the candidates
    assert nn.drift_order_ in (0, 2, 4) and set(nn.drift_cv_) == {"0", "2", "4"}
    # the per-condition offsets of the epoch-count pass were exact: the static part of the
    # final model is each training condition's (noise-free data: to the ridge bias)
    c = nn.predict_coefficients(runs[4])
    from rom.scaling import sequence_from_record

    sq = sequence_from_record(runs[4])
    scale = (sq.coeff - sq.coeff.mean(0)).std(0)
    assert np.all(np.abs(c.mean(0) - sq.coeff.mean(0)) < 0.2 * scale)
    # the chosen sizes and the drift order travel with the file
    back = NeuralGAF.load(nn.save(tmp_path / "nn"))
    assert (back.skip_basis_, back.cond_hidden_, back.drift_order_) == (
        nn.skip_basis_, nn.cond_hidden_, nn.drift_order_)
    np.testing.assert_array_equal(back.predict_coefficients(runs[0]),
                                  nn.predict_coefficients(runs[0]))
