"""Refused identification runs are screened out of ROM training by name, not raised deep inside."""

import pytest

from fsi_core.analysis.frf import IdentificationError, identify_gaf_from_record
from rom.synthetic import SyntheticAero, identification_record, synthetic_shell
from rom.validation import one_per_condition, screen_identification


def test_buffet_dominated_run_is_refused_with_its_run_id_and_the_rest_kept():
    aero = SyntheticAero(synthetic_shell())
    good = identification_record(
        aero, mach=0.5, alpha_deg=45.0, q_dyn=800.0, buffet=(0.3, 0.1), n_modes=2, seed=1
    )
    # the buffet 30x the motion-driven force in mode 1: its band coherence falls below 0.5
    bad = identification_record(
        aero, mach=0.6, alpha_deg=45.0, q_dyn=800.0, buffet=(30.0, 0.1), n_modes=2, seed=2
    )
    with pytest.raises(IdentificationError, match=rf"record {bad.run_id!r} \(Mach 0.6, alpha 45"):
        identify_gaf_from_record(bad, n_replicates=2)
    usable, refused = screen_identification([good, bad])
    assert [r.run_id for r in usable] == [good.run_id]
    assert [r["run_id"] for r in refused] == [bad.run_id]
    assert "coherence too low for mode 0" in refused[0]["reason"]


def test_one_identification_per_condition_keeps_the_smallest_step():
    aero = SyntheticAero(synthetic_shell())
    a = identification_record(
        aero, mach=0.5, alpha_deg=45.0, q_dyn=800.0, n_modes=2, seed=1, dt=0.01, period_s=4.0
    )
    b = identification_record(
        aero, mach=0.5, alpha_deg=45.0, q_dyn=800.0, n_modes=2, seed=2, dt=0.005, period_s=4.0
    )
    c = identification_record(aero, mach=0.6, alpha_deg=45.0, q_dyn=800.0, n_modes=2, seed=3)
    kept, left = one_per_condition([a, b, c])
    assert sorted(r.run_id for r in kept) == sorted([b.run_id, c.run_id])
    assert [x["run_id"] for x in left] == [a.run_id]
