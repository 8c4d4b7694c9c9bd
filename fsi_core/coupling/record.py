"""The run record: everything one full-solver run produced, in one file.

A run record says how it was made (resolved config, mesh hash, code version)
and what came out (time histories and a summary). The dataset layer (package
``data``) stores one record per run; :meth:`RunRecord.save` writes it
atomically (temporary file + rename), so a killed process never leaves a
half-written record behind.

HDF5 layout (``.h5``)
---------------------
=========================  ==========================================================
path                       content
=========================  ==========================================================
``/`` attrs                ``format = "fairing-fsi-run"``, ``format_version``,
                           ``run_id``, ``kind``, ``status``, ``reason``,
                           ``mesh_hash``, ``code_version``, ``created`` (ISO 8601),
                           ``config`` (JSON), ``summary`` (JSON)
``/histories/<name>``      one float64 dataset per time history, first axis = time
=========================  ==========================================================

Conventional history names (the coupling loop writes these; others may be added):
``t`` (nt,), ``q``, ``qdot``, ``gaf`` (nt, n_modes) generalized displacement,
velocity and generalized aerodynamic force (Eq. 9), ``monitor_displacement``
(nt, 3), ``force`` and ``moment`` (nt, 3) integrated aerodynamic loads.

``status`` is one of :data:`STATUSES`. A run that ends because the structure
diverged far enough to invert a mesh cell has status ``"mesh_inverted"`` and is
a *divergent result*, not a failure; a run stopped by the configured
displacement-amplitude limit (``run.max_displacement``) is the same kind of
result and has the same status, with ``summary["stop"] = "amplitude_limit"``
(``"mesh_inverted"`` when a cell actually inverted) telling the two apart; ``"diverged"`` means the flow solution
itself blew up (NaN / negative pressure); ``"failed"`` is any other error.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError

__all__ = ["RunRecord", "STATUSES", "KINDS"]

FORMAT = "fairing-fsi-run"
FORMAT_VERSION = 1

STATUSES = ("completed", "mesh_inverted", "diverged", "failed", "running")
KINDS = ("free_response", "forced_motion", "steady", "rigid", "other")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


@dataclass
class RunRecord:
    """One run: provenance, status, time histories and summary.

    Parameters
    ----------
    run_id : str
        Unique id (the dataset layer derives it from the config hash).
    kind : str
        One of :data:`KINDS`.
    config : dict
        Fully resolved configuration; alone it reproduces the run.
    mesh_hash, code_version : str
        Provenance.
    status : str
        One of :data:`STATUSES`.
    reason : str
        Human-readable reason for a non-``completed`` status.
    histories : dict of str -> ndarray
        Time histories, first axis time.
    summary : dict
        JSON-serialisable scalars and small lists (delta per mode, class per
        mode, judging window, mean coefficients, wall time ...).
    """

    run_id: str
    kind: str
    config: dict
    mesh_hash: str = ""
    code_version: str = ""
    status: str = "completed"
    reason: str = ""
    histories: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    created: str = field(default_factory=_now)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ConfigError(f"RunRecord.status = {self.status!r}: must be one of {list(STATUSES)}")
        if self.kind not in KINDS:
            raise ConfigError(f"RunRecord.kind = {self.kind!r}: must be one of {list(KINDS)}")
        self.histories = {k: np.asarray(v) for k, v in self.histories.items()}
        lens = {k: v.shape[0] for k, v in self.histories.items() if v.ndim > 0}
        if len(set(lens.values())) > 1:
            raise ConfigError(f"RunRecord.histories: time axes differ in length: {lens}")

    @property
    def is_divergent_result(self) -> bool:
        """True where the physics diverged: mesh inversion, or delta-classified divergent."""
        if self.status == "mesh_inverted":
            return True
        classes = self.summary.get("class") or []
        return any(c == "divergent" for c in classes)

    # -- file format -------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the HDF5 record atomically (temporary file in the same folder + rename)."""
        import h5py

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            with h5py.File(tmp, "w") as h5:
                a = h5.attrs
                a["format"] = FORMAT
                a["format_version"] = FORMAT_VERSION
                for k in ("run_id", "kind", "status", "reason", "mesh_hash", "code_version", "created"):
                    a[k] = str(getattr(self, k))
                a["config"] = json.dumps(self.config, default=_json_default, sort_keys=True)
                a["summary"] = json.dumps(self.summary, default=_json_default, sort_keys=True)
                g = h5.create_group("histories")
                for name, arr in self.histories.items():
                    g.create_dataset(name, data=np.asarray(arr))
                h5.flush()
                os.fsync(h5.id.get_vfd_handle())
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        return path

    @classmethod
    def load(cls, path: str | Path, *, histories: bool = True) -> "RunRecord":
        """Read a record written by :meth:`save` (optionally without histories)."""
        import h5py

        path = Path(path)
        if not path.exists():
            raise ConfigError(f"run record {str(path)!r} does not exist")
        try:
            h5 = h5py.File(path, "r")
        except OSError as exc:
            raise ConfigError(f"run record {str(path)!r} is not a readable HDF5 file ({exc})") from None
        with h5:
            a = h5.attrs
            if a.get("format") != FORMAT:
                raise ConfigError(f"run record {str(path)!r}: format {a.get('format')!r} is not {FORMAT!r}")
            hist = {}
            if histories and "histories" in h5:
                hist = {k: np.asarray(v) for k, v in h5["histories"].items()}
            return cls(
                run_id=str(a["run_id"]), kind=str(a["kind"]), status=str(a["status"]),
                reason=str(a["reason"]), mesh_hash=str(a["mesh_hash"]),
                code_version=str(a["code_version"]), created=str(a["created"]),
                config=json.loads(a["config"]), summary=json.loads(a["summary"]), histories=hist,
            )
