"""ModalModel: validation, derived quantities, file round trip."""

import numpy as np
import pytest

from fsi_core.config import ConfigError
from fsi_core.structure import ModalModel


def _model(m=3, n=5, seed=0):
    rng = np.random.default_rng(seed)
    return ModalModel(node_coords=rng.normal(size=(n, 3)), frequencies_hz=np.arange(1, m + 1) * 1.5,
                      damping_ratios=0.01, mode_shapes=rng.normal(size=(m, n, 3)),
                      mode_names=[f"m{i}" for i in range(m)], metadata={"source": "test"})


def test_derived():
    mm = _model()
    np.testing.assert_allclose(mm.omega, 2 * np.pi * np.array([1.5, 3.0, 4.5]))
    np.testing.assert_allclose(mm.stiffness, mm.omega**2)
    np.testing.assert_allclose(mm.damping, 2 * 0.01 * mm.omega)
    q = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(mm.displacement(q), np.einsum("i,ijk->jk", q, mm.mode_shapes))


def test_mass_normalisation():
    mm = _model()
    gm = np.array([4.0, 9.0, 0.25])
    raw = ModalModel(mm.node_coords, mm.frequencies_hz, mm.damping_ratios, mm.mode_shapes,
                     generalized_masses=gm)
    nm = raw.mass_normalised()
    assert nm.is_mass_normalised and not raw.is_mass_normalised
    np.testing.assert_allclose(nm.mode_shapes, mm.mode_shapes / np.sqrt(gm)[:, None, None])


def test_roundtrip(tmp_path):
    mm = _model()
    p = mm.save(tmp_path / "modes.npz")
    back = ModalModel.load(p)
    for k in ("node_coords", "frequencies_hz", "damping_ratios", "mode_shapes", "generalized_masses", "node_ids"):
        np.testing.assert_array_equal(getattr(back, k), getattr(mm, k))
    assert back.mode_names == mm.mode_names and back.metadata == {"source": "test"}


@pytest.mark.parametrize("change, needle", [
    ({"frequencies_hz": [1.0, -2.0, 3.0]}, r"frequencies_hz\[1\] = -2\.0"),
    ({"damping_ratios": [0.0, 1.0, 0.0]}, r"damping_ratios\[1\] = 1\.0"),
    ({"mode_shapes": np.zeros((3, 4, 3))}, r"mode_shapes: expected shape \(3, 5, 3\)"),
    ({"node_coords": np.full((5, 3), np.nan)}, "node_coords: non-finite value nan"),
])
def test_invalid(change, needle):
    mm = _model()
    with pytest.raises(ConfigError, match=needle):
        mm._replace(**change)


def test_load_refuses_foreign_file(tmp_path):
    p = tmp_path / "x.npz"
    np.savez(p, a=np.ones(3))
    with pytest.raises(ConfigError, match="missing entries"):
        ModalModel.load(p)
