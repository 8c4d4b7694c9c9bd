"""The shipped identification dataset (data/identification): intact, made by its filed specs, small.

It holds the identification runs (forced periodic multisines) and the free responses
that check them (lag-free predictor, large release; one held-force run for the coupling
bias)."""

from pathlib import Path

from data import Dataset
from data.schema import run_id_for

REF = Path(__file__).resolve().parent.parent / "data" / "identification"
#: "a few MB": the folder stays below this (clones stay light).
MAX_BYTES = 8 * 2**20


def test_identification_runs_are_intact_and_identify_themselves():
    ds = Dataset(REF)
    assert ds.verify() == {}  # every record's checksums hold
    runs = ds.runs
    done = runs[runs["status"] == "completed"]
    assert len(done) >= 5
    kinds = set()
    for rid in runs["run_id"]:
        rec = ds.record(rid, histories=False)
        assert run_id_for(rec.config) == rid
        kinds.add(rec.kind)
        if rec.kind == "forced_motion":
            assert rec.config["run"]["excitation"]["signal"] == "periodic_multisine"
        else:
            assert rec.kind == "free_response"
            assert rec.config["coupling"]["predictor"] in ("force_linear", "none")
            assert rec.config["run"]["release_eta"] >= 5e-3  # the large releases of the check
    assert kinds == {"forced_motion", "free_response"}
    assert len(ds.specs()) >= 4


def test_identification_dataset_is_small():
    size = sum(p.stat().st_size for p in REF.rglob("*") if p.is_file())
    assert size < MAX_BYTES, f"data/identification is {size / 2**20:.1f} MiB"
