"""Neural GAF model: accuracy against the quasi-steady baseline, determinism, ensembles."""

import numpy as np

from rom import NeuralGAF
from rom import testing as T


def test_beats_quasi_steady_on_held_out_runs():
    """Issue 7's CI check, neural family (held-out motions, q, tau at training conditions)."""
    nn = T.tiny_model("neural")
    qs = T.tiny_model("quasi_steady")
    held = T.held_out_records()[:2]
    e_nn = np.array([nn.nrmse(r) for r in held])
    e_qs = np.array([qs.nrmse(r) for r in held])
    assert np.all(e_nn < e_qs), (e_nn, e_qs)
    hist = nn.training_history_[0]
    assert hist["static_loss"] < 1e-8  # stage 1 fits the static part exactly
    assert min(hist["val_loss"]) < hist["val_loss"][0]  # stage 2 improved on the start


def test_fit_is_deterministic_for_a_seed():
    recs = list(T.training_records()[:4])
    params = dict(T.TINY_PARAMS["neural"], max_epochs=5)
    a = NeuralGAF(**params, seed=7).fit(recs)
    b = NeuralGAF(**params, seed=7).fit(recs)
    c = NeuralGAF(**params, seed=8).fit(recs)
    rec = T.held_out_records()[1]
    pa, pb, pc = a.predict(rec), b.predict(rec), c.predict(rec)
    np.testing.assert_array_equal(pa, pb)
    assert np.max(np.abs(pa - pc)) > 0
    for k, v in a.members_[0].items():
        assert np.array_equal(v.numpy(), b.members_[0][k].numpy()), k


def test_validation_runs_leave_every_condition_in_training():
    nn = T.tiny_model("neural")
    ids = {r.run_id: r for r in T.training_records()}
    held = [ids[i] for i in nn.validation_run_ids_]
    assert len(held) == 2  # 20 % of 10 runs
    conds = {(r.config["flight"]["mach"], r.config["flight"]["alpha_deg"]) for r in held}
    assert len(conds) == len(held)  # never both runs of one condition


def test_ensemble_members_give_a_spread():
    recs = list(T.training_records()[:4])
    ens = NeuralGAF(**dict(T.TINY_PARAMS["neural"], max_epochs=5), n_members=2, seed=1).fit(recs)
    rec = T.held_out_records()[1]
    assert ens.n_members_ == 2
    mean, sigma = ens.predict_coefficients(rec, return_std=True)
    members = ens._predict(__import__("rom").sequence_from_record(rec))
    np.testing.assert_allclose(mean, members.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(sigma, members.std(axis=0, ddof=1), rtol=1e-12)
    assert np.all(sigma.max(axis=0) > 0)


def test_window_is_resampled_at_any_step():
    """The same motion sampled at half the step gives the same prediction at the common times.

    At half the step the lags ``j * lag_step`` fall on samples of both runs, so
    the interpolated windows coincide exactly at common times.
    """
    from fsi_core.coupling import RunRecord
    from rom.scaling import flight_reference
    from rom.synthetic import forced_motion_record

    nn = T.tiny_model("neural")
    v = flight_reference(0.4, 800.0, 220.0, length=9.0, area=27.0)["velocity"]
    step = nn.lag_step_ * 9.0 / v  # one lag per coarse sample
    fine = forced_motion_record(
        T.aero(),
        mach=0.4,
        alpha_deg=90.0,
        q_dyn=800.0,
        dt=step / 2,
        duration=200 * step,
        signal="random",
        seed=5,
    )
    coarse = RunRecord(
        run_id="coarse",
        kind=fine.kind,
        config=fine.config,
        summary=fine.summary,
        histories={k: v[::2] for k, v in fine.histories.items()},
    )
    pf, pc = nn.predict_coefficients(fine), nn.predict_coefficients(coarse)
    # float32 network: 1e-5 of the signal
    np.testing.assert_allclose(pf[::2], pc, rtol=0, atol=1e-5 * np.abs(pc).max())


def _kernel_problem(transferable, seed=0):
    """Windows and targets at a 3 x 3 grid of conditions: one shared kernel (a GAF that
    carries over between conditions) or an unrelated kernel per condition."""
    rng = np.random.default_rng(seed)
    g = np.linspace(-1.0, 1.0, 3)
    ucond = np.array([(a, b) for a in g for b in g])
    hc = np.tanh(ucond @ rng.normal(size=(2, 8)) + rng.normal(size=8))
    n, m, P = 400, 2, 6
    z = rng.normal(size=(ucond.shape[0] * n, 1, P))
    cid = np.repeat(np.arange(ucond.shape[0]), n)
    shared = rng.normal(size=(m, P))
    Wc = shared[None] if transferable else 5.0 * rng.normal(size=(ucond.shape[0], m, P))
    W = np.broadcast_to(Wc, (ucond.shape[0], m, P))[cid]
    Y = np.einsum("np,nmp->nm", z[:, 0], W) + 0.1 * rng.normal(size=(cid.size, m))
    return z, Y, cid, ucond, hc, np.broadcast_to(Wc, (ucond.shape[0], m, P))


def test_linear_kernels_are_kept_where_they_carry_over_and_shrunk_where_not():
    """Leave-one-condition-out choice of the kernels' penalty (NeuralGAF._condition_fits):
    a kernel shared by all conditions is recovered to the noise level (noise 0.1 on
    unit-variance windows, 400 samples: measured 0.6 % of the kernel; asserted 2 %);
    unrelated per-condition kernels (not predictable from the neighbours) are shrunk far
    below the exact per-condition ones (measured norm ratio 0.09; asserted < 0.5), which
    would blow up between conditions."""
    from rom.neural import NeuralGAF

    z, Y, cid, ucond, hc, true = _kernel_problem(True)
    W, _ = NeuralGAF._condition_fits(z, Y, cid, ucond, hc)
    W = W.reshape(true.shape)
    assert np.max(np.linalg.norm(W - true, axis=(1, 2))) < 0.02 * np.linalg.norm(true[0])
    z, Y, cid, ucond, hc, true = _kernel_problem(False)
    W, _ = NeuralGAF._condition_fits(z, Y, cid, ucond, hc)
    assert np.linalg.norm(W) < 0.5 * np.linalg.norm(true)


def test_static_part_is_the_head_at_training_conditions_and_interpolated_between():
    """The fitted static part is the hull interpolant of the heads' per-condition values:
    at the training conditions it equals the static head (fitted to 1e-8 in loss, i.e.
    ~1e-4 of the spread; float32), between them it is the interpolant, bounded by the
    training values for the barycentric ('linear') choice."""
    import torch

    nn = T.tiny_model("neural")
    conds = nn.conditions_
    for k in range(nn.n_members_):
        cc = nn._condition_parts(k, conds[:, 0], conds[:, 1])
        with torch.no_grad():
            head = nn._networks()[k].static(torch.as_tensor(nn._cond(conds[:, 0], conds[:, 1]),
                                                            dtype=torch.float32))
        np.testing.assert_allclose(cc["static"].numpy(), head.numpy(), rtol=0, atol=1e-3)
    assert nn.static_interpolation_ in ("linear", "rbf", "quintic")
    mid = nn._condition_parts(0, [0.5], [20.0])["static"].numpy()[0]
    lo, hi = nn.static_conditions_[0].min(axis=0), nn.static_conditions_[0].max(axis=0)
    if nn.static_interpolation_ == "linear":
        assert np.all((mid >= lo - 1e-9) & (mid <= hi + 1e-9))
    assert np.all(np.isfinite(mid))
