"""RunRecord: atomic HDF5 round trip and status validation."""

import numpy as np
import pytest

from fsi_core.config import ConfigError
from fsi_core.coupling import RunRecord


def test_roundtrip(tmp_path):
    t = np.linspace(0, 1, 11)
    rec = RunRecord(run_id="abc", kind="free_response", config={"mach": 0.6, "nested": {"a": [1, 2]}},
                    mesh_hash="h", code_version="v", histories={"t": t, "q": np.outer(t, [1, 2])},
                    summary={"delta": [0.1, -0.2], "class": ["divergent", "convergent"]})
    p = rec.save(tmp_path / "runs" / "abc.h5")
    assert not list(p.parent.glob("*.tmp"))
    back = RunRecord.load(p)
    assert back.config == rec.config and back.summary == rec.summary and back.status == "completed"
    np.testing.assert_array_equal(back.histories["q"], rec.histories["q"])
    assert back.is_divergent_result
    assert RunRecord.load(p, histories=False).histories == {}


def test_bad_status_and_lengths():
    with pytest.raises(ConfigError, match="status = 'weird'"):
        RunRecord(run_id="a", kind="free_response", config={}, status="weird")
    with pytest.raises(ConfigError, match="time axes differ"):
        RunRecord(run_id="a", kind="free_response", config={}, histories={"t": np.ones(3), "q": np.ones(4)})
