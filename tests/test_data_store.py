"""Dataset store: format round trip, run identity, index rebuild, atomicity, locking, selection."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pandas as pd
import pytest
from test_data_runners import base_config

from data import Dataset, DatasetLocked, run_config, run_id_for, settings_hash
from data.schema import canonical_json
from fsi_core.config import ConfigError
from fsi_core.coupling.record import RunRecord


def _records(n=3, **over):
    out = []
    for i, mach in enumerate(np.linspace(0.4, 0.8, n)):
        flight = {"mach": float(mach), "alpha_deg": 45.0 * (i % 2), **over}
        out.append(run_config(base_config(**flight), raise_errors=True))
    return out


@pytest.fixture
def ds3(tmp_path):
    ds = Dataset.create(tmp_path / "ds")
    recs = _records(3)
    for r in recs:
        ds.add(r)
    return ds, recs


# -- run identity ------------------------------------------------------------


def test_run_id_is_stable_canonical_hash():
    cfg = base_config()
    rid = run_id_for(cfg)
    assert len(rid) == 16 and int(rid, 16) >= 0
    # key order, int-vs-float spelling, numpy scalars and a JSON round trip do not change it
    shuffled = json.loads(json.dumps(dict(reversed(list(cfg.items())))))
    shuffled["structure"]["tau"] = 1  # TOML "tau = 1" vs "tau = 1.0"
    shuffled["flight"]["mach"] = np.float64(0.5)
    assert run_id_for(shuffled) == rid
    # any change of value changes it
    other = json.loads(json.dumps(cfg))
    other["flight"]["mach"] = 0.5000001
    assert run_id_for(other) != rid
    # settings hash ignores the flight condition, not the solver settings
    assert settings_hash(other) == settings_hash(cfg)
    other["solver"] = {"cfl": 3.0}
    assert settings_hash(other) != settings_hash(cfg)


def test_run_id_refuses_non_json_values():
    cfg = base_config()
    cfg["flight"]["mach"] = math.nan
    with pytest.raises(ConfigError, match=r"flight\.mach = nan"):
        run_id_for(cfg)
    cfg["flight"]["mach"] = object()
    with pytest.raises(ConfigError, match=r"flight\.mach"):
        canonical_json(cfg)


# -- round trip ---------------------------------------------------------------


def test_format_round_trip(ds3, tmp_path):
    ds, recs = ds3
    df = ds.runs
    assert len(df) == 3 and set(df["run_id"]) == {r.run_id for r in recs}
    for col in (
        "run_id",
        "kind",
        "mach",
        "q_dyn",
        "temperature",
        "alpha_deg",
        "beta_deg",
        "tau",
        "mesh_preset",
        "settings_hash",
        "code_version",
        "status",
        "reason",
        "delta_1",
        "class_1",
        "cd",
        "cl",
        "cm",
        "wall_s",
        "created",
        "divergent",
    ):
        assert col in df.columns, col
    assert "config_json" not in df.columns  # internal columns hidden
    for r in recs:
        row = df[df["run_id"] == r.run_id].iloc[0]
        assert row["mach"] == r.config["flight"]["mach"]
        assert row["delta_1"] == r.summary["delta"][0] and row["class_1"] == r.summary["class"][0]
        assert row["cd"] == r.summary["cd"]
        back = ds.record(r.run_id)
        assert back.config == r.config and back.status == r.status
        for k, v in r.histories.items():
            np.testing.assert_array_equal(ds.histories(r.run_id)[k], v)
        assert ds.config(r.run_id) == r.config
    assert str(df["created"].dtype).startswith("datetime64") and df["divergent"].dtype == "boolean"
    # the index is plain Parquet: pandas alone reads it, with the documented columns
    raw = pd.read_parquet(ds.index_path)
    assert {"config_json", "record_mtime_ns", "record_size"} <= set(raw.columns) and len(raw) == 3
    # a second Dataset object sees the same thing
    pd.testing.assert_frame_equal(Dataset(ds.path).runs, df)
    # histories as a frame indexed by time
    hf = ds.history_frame(recs[0].run_id)
    assert list(hf.columns) == ["q_1", "qdot_1", "gaf_1"] and hf.index.name == "t"
    np.testing.assert_array_equal(hf["q_1"].to_numpy(), recs[0].histories["q"][:, 0])


def test_reproduce_gives_the_same_run(ds3):
    ds, recs = ds3
    again = ds.reproduce(recs[1].run_id)
    assert again.run_id == recs[1].run_id
    np.testing.assert_array_equal(again.histories["q"], recs[1].histories["q"])
    assert again.summary["delta"] == recs[1].summary["delta"]


def test_select_filters(ds3):
    ds, recs = ds3
    # 0.6 matches the linspace value 0.6000000000000001 within the documented relative tolerance
    assert list(ds.select(mach=0.6)["run_id"]) == [recs[1].run_id]
    assert len(ds.select(kind="free_response", alpha_deg=[0.0, 45.0])) == 3
    assert len(ds.select(alpha_deg=0.0)) == 2
    assert len(ds.select(mach=lambda c: c > 0.55)) == 2
    assert len(ds.select(kind="forced_motion")) == 0
    with pytest.raises(ConfigError, match="unknown column 'mahc'"):
        ds.select(mahc=0.6)


def test_divergent_flag_semantics(tmp_path):
    ds = Dataset.create(tmp_path / "d")
    base = dict(kind="free_response", config={"flight": {"mach": 0.5}})
    cases = {
        "conv": (
            RunRecord(run_id="conv", **base, summary={"delta": [-0.1], "class": ["convergent"]}),
            False,
        ),
        "div": (
            RunRecord(run_id="div", **base, summary={"delta": [0.1], "class": ["divergent"]}),
            True,
        ),
        "inv": (
            RunRecord(run_id="inv", **base, status="mesh_inverted", reason="cell 7 inverted"),
            True,
        ),
        "flow": (RunRecord(run_id="flow", **base, status="diverged", reason="NaN density"), None),
        "fail": (RunRecord(run_id="fail", **base, status="failed", reason="boom"), None),
        "forced": (RunRecord(run_id="forced", kind="forced_motion", config={}), None),
    }
    for rec, _ in cases.values():
        ds.add(rec, flush=False)
    ds.flush()
    df = Dataset(ds.path).runs.set_index("run_id")
    for rid, (_, want) in cases.items():
        got = df.loc[rid, "divergent"]
        assert (got is pd.NA) if want is None else (bool(got) is want), rid
    assert df.loc["inv", "reason"] == "cell 7 inverted"


# -- index rebuild and atomicity --------------------------------------------


def test_index_rebuilt_when_missing_damaged_or_stale(ds3, caplog):
    ds, recs = ds3
    want = ds.runs
    # missing
    ds.index_path.unlink()
    pd.testing.assert_frame_equal(Dataset(ds.path).runs, want)
    assert ds.index_path.exists()  # a reader with no competing writer rewrote it
    # damaged (e.g. copied half-way): rebuilt with a warning
    ds.index_path.write_bytes(b"PAR1 not really parquet")
    with caplog.at_level("WARNING"):
        got = Dataset(ds.path).runs
    pd.testing.assert_frame_equal(got, want)
    assert "unreadable" in caplog.text
    # stale: a record written behind the index's back (crash between record and index update)
    extra = _records(1, alpha_deg=20.0)[0]
    extra.save(ds.record_path(extra.run_id))
    fresh = Dataset(ds.path)
    assert extra.run_id in fresh and len(fresh) == 4
    # a record replaced on disk is re-read; a deleted one leaves the index
    changed = RunRecord.load(ds.record_path(recs[0].run_id))
    changed.status, changed.reason = "failed", "edited"
    changed.save(ds.record_path(recs[0].run_id))
    ds.record_path(recs[2].run_id).unlink()
    fresh = Dataset(ds.path)
    assert (
        fresh.status(recs[0].run_id) == "failed" and recs[2].run_id not in fresh and len(fresh) == 3
    )
    # the internal stat columns make an unchanged dataset cheap: nothing is reloaded
    frame = fresh.index_frame()
    assert (frame["record_size"] > 0).all()


def test_touched_records_do_not_rewrite_the_index(ds3):
    """A copy or a git checkout changes every mtime but no content: the index file is left alone."""
    ds, recs = ds3
    want = ds.runs
    index_stat = ds.index_path.stat().st_mtime_ns
    for p in ds.records_dir.glob("*.h5"):
        os.utime(p, ns=(p.stat().st_atime_ns, p.stat().st_mtime_ns + 10**9))
    fresh = Dataset(ds.path)
    pd.testing.assert_frame_equal(fresh.runs, want)
    assert ds.index_path.stat().st_mtime_ns == index_stat
    fresh.rebuild_index()  # explicit: writes the new stats
    assert ds.index_path.stat().st_mtime_ns != index_stat


def test_partial_and_damaged_files_are_not_counted(ds3, caplog):
    ds, recs = ds3
    # what a writer killed mid-write leaves: a temporary next to the records and the index
    (ds.records_dir / f".{recs[0].run_id}.h5.12345.tmp").write_bytes(b"\x89HDF half a file")
    (ds.path / ".runs.parquet.12345.tmp").write_bytes(b"PAR1 half")
    # a damaged record under a real name (e.g. a truncated copy)
    (ds.records_dir / "deadbeefdeadbeef.h5").write_bytes(b"not hdf5")
    with caplog.at_level("WARNING"):
        fresh = Dataset(ds.path)
        assert len(fresh) == 3
    assert "deadbeefdeadbeef" in fresh.unreadable and "unreadable" in caplog.text
    assert fresh.status("deadbeefdeadbeef") is None  # so a sweep would run it again
    # temporaries are removed once old enough to be orphans
    assert fresh.clean_temporary(older_than_s=3600) == []
    removed = fresh.clean_temporary(older_than_s=0)
    assert len(removed) == 2 and not list(ds.path.rglob("*.tmp"))


def test_writer_lock_single_writer(ds3):
    ds, recs = ds3
    other = Dataset(ds.path)
    with ds.writer():
        with pytest.raises(DatasetLocked, match=f"pid {os.getpid()}"):
            with other.writer():
                pass
        # a reader still reads (and does not write the index) while the writer holds the lock
        extra = _records(1, alpha_deg=10.0)[0]
        extra.save(ds.record_path(extra.run_id))
        before = ds.index_path.stat().st_mtime_ns
        assert len(other) == 4
        assert ds.index_path.stat().st_mtime_ns == before
    with other.writer():  # released
        pass


def test_add_refuses_bad_input(tmp_path):
    ds = Dataset.create(tmp_path / "d")
    with pytest.raises(ConfigError, match="expected a RunRecord"):
        ds.add({"run_id": "x"})
    with pytest.raises(ConfigError, match=r"run_id = '\.\./evil'"):
        ds.add(RunRecord(run_id="../evil", kind="other", config={}))
    with pytest.raises(ConfigError, match="does not exist"):
        Dataset(tmp_path / "nope")
    with pytest.raises(ConfigError, match="no such run"):
        ds.record("0123456789abcdef")
    with pytest.raises(ConfigError, match="already exists"):
        Dataset.create(ds.path, exist_ok=False)
