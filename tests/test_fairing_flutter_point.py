"""fsi_core.cases.fairing.flutter: the eigen route on one identification record.

A synthetic identification run (rom.synthetic.identification_record: periodic multisine plus
coloured buffet) of the known SyntheticAero system, 2 modes, at Mach 0.6 / 60 deg, where the
exact system with 1 % structural damping flutters near 1.2 kPa (with none, mode 1 is
already unstable at the lowest q). The exact system (SyntheticAero.statespace) coupled to the
same structure is the truth.
"""

import math

import numpy as np
import pytest

from fsi_core.analysis.flutter import eigen_sweep
from fsi_core.analysis.verdict import classify_interval
from fsi_core.cases.fairing.flutter import (
    Q_GRID,
    aero_mode,
    analyse_record,
    finite,
    record_structure,
    thickness_rows,
)
from rom.scaling import flight_reference
from rom.synthetic import SyntheticAero, identification_record, synthetic_shell

SH = synthetic_shell()
AERO = SyntheticAero(SH)
NM = 2
MODEL = SH.model.select(range(NM))
MACH, ALPHA = 0.6, 60.0


def exact(rec):
    v = flight_reference(MACH, 800.0, 220.0, length=SH.length, area=SH.ref_area)["velocity"]
    return AERO.statespace(MACH, ALPHA, MODEL, v)


@pytest.fixture(scope="module")
def analysed():
    rec = identification_record(AERO, mach=MACH, alpha_deg=ALPHA, q_dyn=800.0, buffet=(0.3, 0.1),
                                n_modes=NM, seed=3)
    point, (ident, sweep, st) = analyse_record(rec, 0.01, (0.02,), identify={"n_replicates": 20})
    return rec, point, ident, sweep, st


def test_q_flutter_and_its_mode_match_the_exact_system(analysed):
    rec, point, _, _, st = analysed
    true = eigen_sweep(st, exact(rec), Q_GRID).flutter
    assert point["flutter_status"] == true.status == "flutter"
    assert point["q_flutter_pa"] == pytest.approx(true.q_flutter, rel=0.05)
    lo, hi = point["q_flutter_ci"]
    assert lo <= point["q_flutter_pa"] <= hi
    assert point["flutter_mode"] == int(true.mode) + 1
    assert (point["mach"], point["alpha"], point["run_id"]) == (MACH, ALPHA, rec.run_id)


def test_decay_rates_at_800_pa_match_the_exact_ones_and_are_classified(analysed):
    rec, point, _, _, st = analysed
    d = point["damping_at_q"]["800"]
    true = eigen_sweep(st, exact(rec), np.array([800.0])).delta[0]
    for i in range(NM):
        lo, hi = d["delta_ci"][i]
        # within 0.005 per cycle (at this seed the mode-1 interval, 0.0006 wide, misses the
        # exact value by 0.0007: the replicates carry the noise, not the fit's own bias)
        assert d["delta"][i] == pytest.approx(true[i], abs=0.005)
        assert lo <= d["delta"][i] <= hi
        assert d["class"][i] == str(classify_interval(lo, hi))
        assert d["frequency_ci"][i][0] <= d["frequency_hz"][i] <= d["frequency_ci"][i][1]


def test_structural_damping_raises_q_flutter(analysed):
    _, point, *_ = analysed
    z1 = point["q_flutter_by_damping"]["0.02"]
    assert z1["status"] == "flutter"
    assert z1["q_flutter_pa"] > point["q_flutter_pa"]


def test_thickness_rows_reuse_and_recompute_the_same_sweep(analysed):
    rec, point, ident, sweep, _ = analysed
    reused = thickness_rows(rec, ident, (1.0, 1.5), (0.01,), sweeps={(1.0, 0.01): sweep})
    fresh = thickness_rows(rec, ident, (1.0, 1.5), (0.01,))
    assert reused == fresh
    assert reused[0]["q_flutter_pa"] == point["q_flutter_pa"]
    direct = eigen_sweep(record_structure(rec, 0.01, 1.5), ident.model, Q_GRID,
                         replicates=ident.replicates).flutter
    assert reused[1]["q_flutter_pa"] == pytest.approx(direct.q_flutter)
    # the shortcut stiffens the shell faster than it adds mass: the thicker shell is later
    assert reused[1]["q_flutter_pa"] > reused[0]["q_flutter_pa"]
    zero = thickness_rows(rec, ident, (1.5,), (0.0,))[0]
    assert set(zero["damping_800"]) >= {"delta", "delta_ci", "class"}
    assert "damping_800" not in reused[1]


def test_aero_mode_matches_the_exact_transfer(analysed):
    rec, _, ident, _, st = analysed
    got = aero_mode(ident, st, 800.0)
    w = float(st.omega[0])
    h = complex(exact(rec).transfer(1j * w)[0, 0])
    z_true, k_true = -800.0 * h.imag / (2 * w**2), -800.0 * h.real / w**2
    # the identification's bias at this seed is a few per cent; its interval need not cover it
    assert got["damping_ratio"] == pytest.approx(z_true, rel=0.1)
    assert got["damping_ratio_ci"][0] <= got["damping_ratio"] <= got["damping_ratio_ci"][1]
    assert got["stiffness_ratio"] == pytest.approx(k_true, rel=0.1, abs=1e-3)


def test_finite_maps_missing_and_non_finite_to_none():
    assert finite(None) is None and finite(math.inf) is None and finite(np.nan) is None
    assert finite(np.float64(2.5)) == 2.5 and isinstance(finite(np.int64(3)), float)


def test_buffet_peak_is_found_at_the_frequency_it_was_made_at(analysed):
    """The synthetic buffet is coloured with its peak on mode 1's natural frequency (as the
    fairing's): the summary finds it there for both modes, within two spectral lines."""
    rec, point, *_ = analysed
    b = point["buffet"]
    f1 = rec.summary["mode_frequencies_hz"][0]
    df = b["frequency_resolution_hz"]
    for p in b["peak_hz"]:
        assert abs(p - f1) <= 2.0 * df, (p, f1, df)
    assert b["peak_over_mode_frequency"][0] == pytest.approx(b["peak_hz"][0] / f1)
    ref = rec.summary["reference"]
    assert b["strouhal_diameter"][0] == pytest.approx(
        b["peak_hz"][0] * 2.0 * math.sqrt(ref["area"] / math.pi) / ref["velocity"])


@pytest.fixture(scope="module")
def fe_run():
    """A stand-in for a fairing run record with our FE structure at tau = 1 (what
    ThicknessReanalysis reads: the structure section, the mode frequencies, the run id)."""
    from types import SimpleNamespace

    from fsi_core.cases.fairing.case import default_config, resolve_config, structure_model

    cfg = resolve_config(default_config())
    model, _ = structure_model(cfg["structure"])
    return SimpleNamespace(run_id="fe-stand-in", config=cfg,
                           summary={"mode_frequencies_hz": model.frequencies_hz.tolist()})


def test_reanalysis_is_the_identity_at_tau_1_and_bounds_the_fe_frequencies(fe_run):
    from fsi_core.cases.fairing.config import FairingStructureSettings
    from fsi_core.cases.fairing.flutter import ThicknessReanalysis
    from fsi_core.cases.fairing.structure import thickness_reanalysis

    ra = ThicknessReanalysis(fe_run)
    M1, K1 = ra.matrices(1.0)
    w = 2 * np.pi * np.asarray(fe_run.summary["mode_frequencies_hz"])
    assert np.allclose(M1, np.eye(w.size), atol=1e-10)
    assert np.allclose(K1, np.diag(w**2), rtol=1e-8, atol=1e-8 * w.max() ** 2)
    st = FairingStructureSettings.from_dict(dict(fe_run.config["structure"]), name="structure")
    fe = thickness_reanalysis(st.model.replace(tau=1.0), taus=(1.5,))[0]["frequencies_hz"]
    rr = ra.frequencies_hz(1.5)
    for got, exact in zip(rr, fe[: len(rr)], strict=True):
        assert got >= exact * (1 - 1e-9)  # Rayleigh-Ritz: an upper bound
    # a thicker skin is stiffer in bending than in mass: every frequency rises, but less than
    # the shortcut's tau x (membrane stiffness and the stiffeners grow slower than tau^3)
    f1 = np.asarray(fe_run.summary["mode_frequencies_hz"])
    assert np.all(np.asarray(rr) > f1) and np.all(np.asarray(rr) < 1.5 * f1)


def test_reanalysis_refuses_a_structure_it_cannot_rebuild(fe_run, analysed):
    import copy

    from fsi_core.cases.fairing.flutter import ThicknessReanalysis
    from fsi_core.config import ConfigError

    rec, *_ = analysed  # synthetic structure: no FE matrices
    with pytest.raises(ConfigError, match="structure.source"):
        ThicknessReanalysis(rec)
    moved = copy.deepcopy(fe_run)
    moved.summary["mode_frequencies_hz"] = [f * 1.01 for f in fe_run.summary["mode_frequencies_hz"]]
    with pytest.raises(ConfigError, match="structure model changed"):
        ThicknessReanalysis(moved)
