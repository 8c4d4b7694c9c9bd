"""rom.validation.flutter_validation: issue 13's eigen-route metrics on held-out conditions.

Synthetic identification runs (rom.synthetic.identification_record: periodic multisine plus
coloured buffet) of the known SyntheticAero system, 2 modes, on a 3 x 3 grid; the centre is
held out. Its own identification is the reference (the eigen route on the held-out full run);
the exact system (SyntheticAero.statespace) is the truth.
"""

import warnings

import numpy as np
import pytest

from rom.parametric import ParametricAero
from rom.scaling import flight_reference
from rom.synthetic import SyntheticAero, free_response_record, identification_record, synthetic_shell
from rom.validation import flutter_reference, flutter_validation

SH = synthetic_shell()
AERO = SyntheticAero(SH)
NM = 2
MODEL = SH.model.select(range(NM))
GRID = [(m, a) for m in (0.5, 0.6, 0.7) for a in (45.0, 60.0, 75.0)]
HELD = (0.6, 60.0)
Q = np.geomspace(100.0, 20000.0, 40)


def truth(mach, alpha, velocity):
    return AERO.statespace(mach, alpha, MODEL, velocity)


@pytest.fixture(scope="module")
def setup():
    recs = {c: identification_record(AERO, mach=c[0], alpha_deg=c[1], q_dyn=800.0,
                                     buffet=(0.3, 0.1), n_modes=NM, seed=k)
            for k, c in enumerate(GRID)}
    train = [r for c, r in recs.items() if c != HELD]
    free = [free_response_record(AERO, mach=HELD[0], alpha_deg=HELD[1], q_dyn=q, n_modes=NM)
            for q in (600.0, 2500.0)]
    ref = flutter_reference([recs[HELD]], identify={"n_replicates": 20})
    pa = ParametricAero(identify={"n_replicates": 10}, max_poles=4).fit(train)
    own = ParametricAero(identify={"n_replicates": 10}, max_poles=4).fit(list(recs.values()))
    return recs, train, free, ref, pa, own


def test_reference_eigen_route_recovers_the_truth(setup):
    """The held-out run's own identification gives q_f within 5 % of the exact system's (the
    eigen route's accuracy on one run with buffet; issue 11's target for it)."""
    *_, ref, _, _ = setup
    res = flutter_validation({}, ref, MODEL, Q, truth=truth)
    assert res == {}
    from fsi_core.analysis.flutter import ModalStructure, eigen_sweep

    st = ModalStructure.from_modal_model(MODEL)
    r = ref[0]
    qt = eigen_sweep(st, truth(r["mach"], r["alpha_deg"], r["velocity"]), Q).flutter.q_flutter
    qr = eigen_sweep(st, r["aero"], Q).flutter.q_flutter
    assert qr == pytest.approx(qt, rel=0.05)


def test_metrics_and_controls(setup):
    """A model that saw the held-out condition (``own``, fitted with it) is near the reference
    (q_f within 3 %: the common-basis refit vs the condition's own order); the interpolating
    model's numbers are what they are, but must be the mean of its per-point rows, and the
    quasi-steady control's flag is None. Free responses: the convergent (600 Pa) and divergent
    (2500 Pa, above q_f ~ 1.2 kPa) synthetic runs are decisive and the eigen route of the model
    that saw the condition gets both classes."""
    _, _, free, ref, pa, own = setup
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = flutter_validation({"parametric_aero": pa, "quasi_steady": own}, ref, MODEL, Q,
                                 free_records=free, truth=truth)
    qs = res["quasi_steady"]
    assert qs["q_flutter_rel_error"] < 0.03
    assert qs["beats_quasi_steady"] is None
    p = res["parametric_aero"]
    assert p["q_flutter_rel_error"] == pytest.approx(np.mean([r["rel_error"] for r in p["points"]]))
    assert isinstance(p["beats_quasi_steady"], bool)
    assert p["beats_quasi_steady"] == (p["q_flutter_rel_error"] < qs["q_flutter_rel_error"])
    assert qs["n_decisive"] == 2
    assert qs["class_agreement_decisive"] == 1.0
    assert np.isfinite(p["frf_rel_error"]) and np.isfinite(p["mode1_damping_mae"])
    assert "q_flutter_rel_error_vs_truth" in p
    v = flight_reference(0.6, 800.0, 220.0, length=SH.length, area=SH.ref_area)["velocity"]
    assert ref[0]["velocity"] == pytest.approx(float(v))


def test_a_model_that_cannot_be_swept_is_counted_failed_not_raised(setup):
    """A family whose predicted model has an apparent mass making M - q D2 indefinite in the q
    range fails at that point (n_failed, infinite q_f error) instead of stopping the validation."""
    import copy

    from fsi_core.analysis.statespace import AeroStateSpace

    *_, ref, pa, _ = setup
    bad = copy.deepcopy(pa)
    real = bad.members

    def members(mach, alpha_deg, *, velocity):
        out = []
        for m in real(mach, alpha_deg, velocity=velocity):
            out.append(AeroStateSpace(A=m.A, B=m.B, C=m.C, D0=m.D0, D1=m.D1,
                                      D2=m.D2 + np.eye(m.n_modes), meta=m.meta))
        return out

    bad.members = members
    res = flutter_validation({"bad": bad, "good": pa}, ref, MODEL, Q)
    assert res["bad"]["n_failed"] == 1
    assert "M - q D2" in res["bad"]["failures"][0]
    assert res["bad"]["q_flutter_rel_error"] == float("inf")
    assert res["good"]["n_failed"] == 0 and np.isfinite(res["good"]["q_flutter_rel_error"])


def test_a_reference_unstable_at_the_first_q_counts_as_the_bottom_of_the_range(setup):
    """With no structural damping the held-out system's mode 1 already grows at the first q:
    its q_f lies below the sweep, so it counts as the bottom of the range (not the top, which
    would call it stable), and a model beyond the same end is counted as censored."""
    *_, ref, _, own = setup
    res = flutter_validation({"quasi_steady": own}, ref, MODEL, Q, damping_ratios=0.0)
    p = res["quasi_steady"]["points"][0]
    assert p["reference_status"] == "unstable_at_start"
    assert p["q_flutter_ref_pa"] == pytest.approx(Q[0])
    assert res["quasi_steady"]["n_reference_crossing"] == 0
    assert res["quasi_steady"]["n_both_censored"] == (p["status"] == "unstable_at_start")
