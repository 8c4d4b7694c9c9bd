"""Native Nastran readers/writers against files written by pyNastran 1.4.1 (tests/data/nastran)."""

import json
from pathlib import Path

import numpy as np
import pytest

from fsi_core.config import ConfigError
from fsi_core.structure.modal import ModalModel
from fsi_core.structure.nastran import (NastranError, export_nastran, nastran_float, read_bdf, read_nastran_modes,
                                        read_op2, read_punch, write_bdf, write_op2, write_punch)

DATA = Path(__file__).resolve().parent / "data" / "nastran"
REF = json.loads((DATA / "tiny_reference.json").read_text())
XYZ = np.array(REF["xyz_basic"])
PHI_BASIC = np.array(REF["eigenvectors_basic"])  # (modes, grids, 6)
# Tolerances: OP2 stores float32 (relative 6e-8, |phi| <= ~2 -> 1e-6 absolute is ample);
# punch prints 7 significant digits (E18.6): 5e-7 relative -> 2e-6 absolute.
TOL_OP2 = 1e-6
TOL_PCH = 2e-6


def to_basic(grids, res):
    sh = res.shapes
    if res.basic:
        return sh
    return np.concatenate([grids.to_basic(res.node_ids, sh[..., :3]), grids.to_basic(res.node_ids, sh[..., 3:])], -1)


def test_reference_files_are_present_and_small():
    for name in ("tiny_small.bdf", "tiny_large.bdf", "tiny_free.bdf", "tiny.op2", "tiny_basic.op2", "tiny.pch"):
        assert (DATA / name).stat().st_size < 20_000
    assert REF["pyNastran"] == "1.4.1"


@pytest.mark.parametrize("name", ["tiny_small.bdf", "tiny_large.bdf", "tiny_free.bdf"])
def test_bdf_grids_match_pynastran_positions(name):
    g = read_bdf(DATA / name)
    assert g.ids.tolist() == REF["grid_ids"]
    # CORD2R / CORD2C (nested in a CORD2R) / CORD2S positions: identical to pyNastran's to round-off
    np.testing.assert_allclose(g.xyz, XYZ, rtol=0, atol=1e-12 * np.abs(XYZ).max())
    assert sorted(g.coords) == [0, 1, 2, 3]


@pytest.mark.parametrize("name,tol", [("tiny.op2", TOL_OP2), ("tiny_basic.op2", TOL_OP2), ("tiny.pch", TOL_PCH)])
def test_eigenvectors_in_basic_match_reference(name, tol):
    g = read_bdf(DATA / "tiny_large.bdf")
    res = read_op2(DATA / name) if name.endswith(".op2") else read_punch(DATA / name)
    assert res.basic == (name == "tiny_basic.op2")
    assert res.node_ids.tolist() == REF["grid_ids"]  # the SPOINT is dropped
    assert res.modes.tolist() == REF["modes"]
    np.testing.assert_allclose(res.eigenvalues, REF["eigenvalues"], rtol=1e-6)
    np.testing.assert_allclose(to_basic(g, res), PHI_BASIC, rtol=0, atol=tol)


def test_cd_frame_components_are_read_unrotated():
    res = read_op2(DATA / "tiny.op2")
    np.testing.assert_allclose(res.shapes, np.array(REF["eigenvectors_cd"]), rtol=0, atol=TOL_OP2)


def test_modal_model_from_nastran_drops_rigid_mode():
    for results in ("tiny.op2", "tiny.pch", "tiny_basic.op2"):
        m = read_nastran_modes(DATA / "tiny_small.bdf", DATA / results)
        assert isinstance(m, ModalModel)
        assert m.metadata["nastran_modes"] == [2, 3, 4]  # mode 1 (1e-4 Hz) is rigid
        np.testing.assert_allclose(m.frequencies_hz, [1.5, 4.0, 7.25], rtol=1e-6)
        np.testing.assert_allclose(m.node_coords, XYZ, atol=1e-12 * np.abs(XYZ).max())
        np.testing.assert_allclose(m.mode_shapes, PHI_BASIC[1:, :, :3], atol=TOL_PCH)
        assert m.node_ids.tolist() == REF["grid_ids"]
    sel = read_nastran_modes(DATA / "tiny_small.bdf", DATA / "tiny.op2", modes=[4, 2])
    np.testing.assert_allclose(sel.frequencies_hz, [7.25, 1.5], rtol=1e-6)
    with pytest.raises(ConfigError, match="mode 9"):
        read_nastran_modes(DATA / "tiny_small.bdf", DATA / "tiny.op2", modes=[9])


def test_round_trip_of_a_modal_model_through_every_format(tmp_path):
    rng = np.random.default_rng(7)
    n = 25
    model = ModalModel(node_coords=rng.uniform(-5, 5, (n, 3)), frequencies_hz=[2.2, 5.8, 9.1],
                       damping_ratios=0.0, mode_shapes=rng.normal(size=(3, n, 3)) * 0.01,
                       generalized_masses=[1.0, 1.0, 2.0], node_ids=np.arange(101, 101 + n),
                       metadata={"source": "test"})
    for field in ("small", "large", "free"):
        paths = export_nastran(model, tmp_path / f"m_{field}", field=field)
        g = read_bdf(paths["bdf"])
        # 8-character fields keep ~6-7 digits; 16-character fields ~10
        tol = 1e-8 if field == "large" else 5e-5
        np.testing.assert_allclose(g.xyz, model.node_coords, atol=tol * 5)
        for fmt, rtol in (("op2", 1e-6), ("pch", 1e-6)):
            back = read_nastran_modes(paths["bdf"], paths[fmt])
            np.testing.assert_allclose(back.frequencies_hz, model.frequencies_hz, rtol=rtol)
            np.testing.assert_allclose(back.mode_shapes, model.mode_shapes, atol=rtol * 0.05)
            assert back.node_ids.tolist() == model.node_ids.tolist()
        # generalized masses travel in the OP2 LAMA table
        back = read_nastran_modes(paths["bdf"], paths["op2"])
        np.testing.assert_allclose(back.generalized_masses, [1.0, 1.0, 2.0], rtol=1e-6)
        assert back.metadata["normalisation"] == "LAMA"


@pytest.mark.parametrize("text,value", [("1.", 1.0), (".5", 0.5), ("-.5", -0.5), ("1.5-3", 1.5e-3),
                                        ("-2.+4", -2e4), ("1.5D-3", 1.5e-3), ("1.5E+2", 150.0),
                                        ("  3.25  ", 3.25), ("7", 7.0), ("", None)])
def test_nastran_real_formats(text, value):
    assert nastran_float(text) == value


def test_bdf_features_and_errors(tmp_path):
    inc = tmp_path / "grids.inc"
    inc.write_text("GRID*                  5                             1.0             2.0\n"
                   "*                    3.0\n")
    deck = tmp_path / "deck.bdf"
    deck.write_text(
        "SOL 103\nCEND\nTITLE = x\nBEGIN BULK\n"
        "$ comment line\n"
        "GRDSET          2\n"                            # default CP = 2
        "CORD2C         2       0      0.      0.      0.      0.      0.      1.\n"
        "              1.      0.      0.\n"            # implicit (blank field 1) continuation
        "GRID           1              1.     90.      2.\n"   # CP from GRDSET: (r, theta, z)
        "GRID,2,0,1.5-1,0.,0.     $ free field, trailing comment\n"
        "INCLUDE 'grids.inc'\n"
        "ENDDATA\nGRID           9       0      9.      9.      9.\n")
    g = read_bdf(deck)
    assert g.ids.tolist() == [1, 2, 5]
    # grid 5 (included, CP blank) takes the GRDSET default CP = 2: (r, theta, z) = (1, 2 deg, 3)
    c2, s2 = np.cos(np.radians(2.0)), np.sin(np.radians(2.0))
    np.testing.assert_allclose(g.xyz, [[0.0, 1.0, 2.0], [0.15, 0.0, 0.0], [c2, s2, 3.0]], atol=1e-12)
    bad = tmp_path / "bad.bdf"
    bad.write_text("GRID           1       7      1.      0.      0.\n")
    with pytest.raises(NastranError, match="coordinate system 7"):
        read_bdf(bad)
    bad.write_text("CORD1R         4       1       2       3\nGRID           1              0.      0.      0.\n")
    with pytest.raises(NastranError, match="CORD1R"):
        read_bdf(bad)
    bad.write_text("GRID           1              0.      0.      0.\nGRID           1              1.      0.      0.\n")
    with pytest.raises(NastranError, match="GRID 1 is defined twice"):
        read_bdf(bad)
    bad.write_text("GRID           1              0.     abc      0.\n")
    with pytest.raises(NastranError, match="abc"):
        read_bdf(bad)


def test_damaged_op2_is_refused(tmp_path):
    data = (DATA / "tiny.op2").read_bytes()
    trunc = tmp_path / "trunc.op2"
    trunc.write_bytes(data[: len(data) // 2 + 3])
    with pytest.raises(NastranError, match="record"):
        read_op2(trunc)
    nomodes = tmp_path / "empty.op2"
    write_op2(nomodes, [1], [1.0], np.zeros((1, 1, 6)))
    cut = nomodes.read_bytes()
    nomodes.write_bytes(cut[:60] + cut[-12:])  # header and end markers only
    with pytest.raises(NastranError):
        read_op2(nomodes)


def test_writers_produce_what_the_readers_read(tmp_path):
    ids = np.array([3, 7, 11])
    shapes = np.arange(2 * 3 * 6, dtype=float).reshape(2, 3, 6) / 7.0
    eig = np.array([10.0, 250.0])
    for big in ("<", ">"):
        p = write_op2(tmp_path / f"w{big == '>'}.op2", ids, eig, shapes, endian=big, table="BOPHIG")
        r = read_op2(p)
        assert r.basic
        np.testing.assert_allclose(r.shapes, shapes, rtol=1e-6)
    r = read_punch(write_punch(tmp_path / "w.pch", ids, eig, shapes))
    np.testing.assert_allclose(r.shapes, shapes, rtol=1e-6)
    g = read_bdf(write_bdf(tmp_path / "w.bdf", ids, shapes[0, :, :3], field="large"))
    np.testing.assert_allclose(g.xyz, shapes[0, :, :3], rtol=1e-9)

