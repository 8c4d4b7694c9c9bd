"""The scikit-learn estimator contract of every registered ROM family, save/load and stepping."""

import warnings

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

from fsi_core.config import ConfigError
from rom import ExtrapolationError, ExtrapolationWarning, load_families, load_model
from rom import testing as T
from rom.scaling import sequence_from_record

FAMILIES = load_families()
NAMES = FAMILIES.names()


def _unfitted(name, **kw):
    return FAMILIES.get(name)(**dict(T.TINY_PARAMS.get(name, {}), **kw))


def test_the_families_are_registered():
    assert {"volterra", "neural", "quasi_steady"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_init_only_stores_hyper_parameters(name):
    est = _unfitted(name)
    learned = [k for k in vars(est) if k.endswith("_") and not k.startswith("__")]
    assert learned == []
    params = est.get_params()
    assert params == clone(est).get_params()
    for k, v in T.TINY_PARAMS.get(name, {}).items():
        assert params[k] == v


@pytest.mark.parametrize("name", NAMES)
def test_unfitted_model_is_refused(name, tmp_path):
    est = _unfitted(name)
    rec = T.training_records()[0]
    for call in (
        lambda: est.predict(rec),
        lambda: est.predict_coefficients(rec),
        lambda: est.stepper(0.5, 45.0, 0.1),
        lambda: est.trusted(0.5, 45.0),
        lambda: est.save(tmp_path / "m"),
        lambda: est.simulate(
            T.shell().model,
            mach=0.5,
            alpha_deg=45.0,
            q_dyn=800.0,
            temperature=220.0,
            t=np.arange(10) * 0.005,
        ),
    ):
        with pytest.raises(NotFittedError):
            call()


@pytest.mark.parametrize("name", NAMES)
def test_fit_returns_self_with_learned_attributes(name):
    est = T.tiny_model(name)
    assert est.n_modes_ == 4 and est.n_train_runs_ == len(T.training_records())
    np.testing.assert_array_equal(
        np.sort(est.conditions_, axis=0), np.sort(np.array(T.TRAIN_CONDITIONS), axis=0)
    )
    assert est.ref_length_ == T.shell().length and est.ref_area_ == T.shell().ref_area
    fresh = _unfitted(name)
    assert fresh.fit(list(T.training_records()[:2])) is fresh


@pytest.mark.parametrize("name", NAMES)
def test_bad_input_is_refused_with_a_clear_error(name):
    with pytest.raises(ConfigError, match="no usable training runs"):
        _unfitted(name).fit([])
    with pytest.raises(ConfigError, match="y must be None"):
        _unfitted(name).fit(list(T.training_records()[:2]), np.zeros(3))
    with pytest.raises(ConfigError, match="extrapolation = 'sometimes'"):
        _unfitted(name, extrapolation="sometimes").fit(list(T.training_records()[:2]))


def test_bad_hyper_parameters_name_the_field():
    from rom import NeuralGAF, VolterraGAF

    recs = list(T.training_records()[:2])
    with pytest.raises(ConfigError, match=r"VolterraGAF.n_basis2 = 7"):
        VolterraGAF(n_basis=6, n_basis2=7).fit(recs)
    with pytest.raises(ConfigError, match=r"VolterraGAF.basis = 'fourier'"):
        VolterraGAF(basis="fourier").fit(recs)
    with pytest.raises(ConfigError, match=r"NeuralGAF.n_lags = 15"):
        NeuralGAF(n_lags=15, kernel_size=4).fit(recs)
    with pytest.raises(ConfigError, match=r"NeuralGAF.validation_fraction = 1.5"):
        NeuralGAF(validation_fraction=1.5).fit(recs)


@pytest.mark.parametrize("name", NAMES)
def test_save_load_round_trip_gives_identical_predictions(name, tmp_path):
    est = T.tiny_model(name)
    rec = T.held_out_records()[1]
    path = est.save(tmp_path / f"{name}-model")
    assert path.suffix == est.file_suffix
    back = load_model(path)
    assert type(back) is type(est)
    assert back.get_params() == est.get_params()
    np.testing.assert_array_equal(back.predict(rec), est.predict(rec))
    np.testing.assert_array_equal(back.trusted([0.5, 0.9], [45.0, 45.0]), [True, False])
    # the containers hold no pickled objects
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            assert all(z[k].dtype != object for k in z.files)
    else:
        import torch

        torch.load(path, weights_only=True)


def test_load_refuses_foreign_files(tmp_path):
    bad = tmp_path / "x.npz"
    np.savez(bad, a=np.zeros(3))
    with pytest.raises(ConfigError, match="__meta__"):
        load_model(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_model(tmp_path / "missing.npz")


@pytest.mark.parametrize("name", NAMES)
def test_extrapolation_warns_by_default_and_errors_on_request(name):
    est = T.tiny_model(name)
    outside = T.training_records()[0]
    cfg = dict(outside.config, flight=dict(outside.config["flight"], mach=0.9))
    from fsi_core.coupling import RunRecord

    rec = RunRecord(
        run_id="outside",
        kind="forced_motion",
        config=cfg,
        histories=outside.histories,
        summary=outside.summary,
    )
    with pytest.warns(ExtrapolationWarning, match="outside its training hull"):
        est.predict(rec)
    strict = clone(est).set_params(extrapolation="error")
    strict.__dict__.update({k: v for k, v in vars(est).items() if k.endswith("_")})
    with pytest.raises(ExtrapolationError):
        strict.predict(rec)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ExtrapolationWarning)
        est.predict(T.held_out_records()[1])  # inside: silent


@pytest.mark.parametrize("name", NAMES)
def test_stepping_reproduces_the_sequence_prediction(name):
    """The coupling path (one step at a time) and predict() are the same model."""
    est = T.tiny_model(name)
    rec = T.held_out_records()[1]
    sq = sequence_from_record(rec)
    full = est._predict(sq)  # (K, nt, m)
    st = est.stepper(sq.mach, sq.alpha_deg, sq.ds)
    K = st.n_members
    out = [
        st.start(np.broadcast_to(sq.eta[0], (K, 1, 4)), np.broadcast_to(sq.eta_dot[0], (K, 1, 4)))
    ]
    for n in range(1, sq.n_samples):
        out.append(
            st.step(
                np.broadcast_to(sq.eta[n], (K, 1, 4)), np.broadcast_to(sq.eta_dot[n], (K, 1, 4))
            )
        )
    stepped = np.array(out)[:, :, 0, :].transpose(1, 0, 2)
    scale = np.abs(full).max()
    # float64 paths: round-off; the neural net runs in float32 (both paths)
    tol = 1e-9 if name != "neural" else 1e-5
    np.testing.assert_allclose(stepped, full, rtol=0, atol=tol * scale)
