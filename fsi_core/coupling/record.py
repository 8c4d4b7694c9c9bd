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

Integrity (format version 2)
----------------------------
Every history dataset carries the attribute ``sha256``, the SHA-256 of its
dtype, shape and bytes (:func:`array_digest`), and the root carries
``checksum``, the SHA-256 of the canonical JSON of every other root attribute
together with those digests (:func:`record_checksum`). :meth:`RunRecord.load`
recomputes both and refuses a record whose bytes changed
(:class:`RecordCorrupted`, naming the run, the file and what differs), and
refuses a ``format_version`` it does not know (:class:`RecordFormatError`).
Version 1 records (no checksums) are read as they are.

``status`` is one of :data:`STATUSES`. A run that ends because the structure
diverged far enough to invert a mesh cell has status ``"mesh_inverted"`` and is
a *divergent result*, not a failure; a run stopped by the configured
displacement-amplitude limit (``run.max_displacement``) is the same kind of
result and has the same status, with ``summary["stop"] = "amplitude_limit"``
(``"mesh_inverted"`` when a cell actually inverted) telling the two apart. A
limit that the release's own undamped envelope reaches is no result: status
``"failed"``, ``summary["stop"] = "release_reaches_limit"``.
``"numerical_failure"`` means the numerics failed
(:class:`fsi_core.cfd.errors.NumericalFailure`: the flow solution blew up
with NaN or a negative density or pressure, or an inner solve stalled): it is
*no stability verdict*, neither divergent nor convergent. ``"diverged"`` is
the name version 1 records gave a flow blow-up; it is read as a numerical
failure (:data:`NUMERICAL_FAILURE_STATUSES`). ``"failed"`` is any other error.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError

__all__ = [
    "RunRecord",
    "RecordCorrupted",
    "RecordFormatError",
    "STATUSES",
    "KINDS",
    "NUMERICAL_FAILURE_STATUSES",
    "FORMAT_VERSION",
    "array_digest",
    "record_checksum",
    "EXECUTION_PATHS",
    "physics_config",
]

FORMAT = "fairing-fsi-run"
#: 2: per-history ``sha256`` and the root ``checksum`` (1: no checksums, still read).
FORMAT_VERSION = 2
_READABLE_VERSIONS = (1, 2)

STATUSES = ("completed", "mesh_inverted", "numerical_failure", "diverged", "failed", "running")
KINDS = ("free_response", "forced_motion", "steady", "rigid", "other")
#: Statuses of a run ended by its numerics (no stability verdict); ``diverged`` is the
#: version-1 name of a flow blow-up.
NUMERICAL_FAILURE_STATUSES = ("numerical_failure", "diverged")

#: Root attributes covered by the record checksum (with the history digests).
_HEADER_ATTRS = (
    "format",
    "format_version",
    "run_id",
    "kind",
    "status",
    "reason",
    "mesh_hash",
    "code_version",
    "created",
    "config",
    "summary",
)


#: Entries of a run config that say how a run is executed, not what it computes (where
#: checkpoints and output go, how often, resumption, progress bars). A run's identity (the
#: record's run id, the data layer's run id) leaves them out: a run checkpointed elsewhere
#: or more often is the same run.
EXECUTION_PATHS = (
    ("run", "directory"),
    ("run", "checkpoint_every"),
    ("run", "resume"),
    ("run", "show_progress"),
    ("solver", "output", "directory"),
)


#: Settings added after runs were stored, with the value that reproduces the computation
#: those runs made (bit for bit). An entry at that value is left out of a run's identity, so
#: adding the setting does not change the id of any run made before it; any other value
#: is part of the identity.
NEUTRAL_DEFAULTS = (
    (("solver", "time", "initial_guess"), "previous"),
)


def _pop(cfg: dict, path, value=None, only_if_equal: bool = False) -> None:
    node = cfg
    for k in path[:-1]:
        node = node.get(k) if isinstance(node, dict) else None
        if node is None:
            return
    if isinstance(node, dict) and path[-1] in node:
        if not only_if_equal or node[path[-1]] == value:
            node.pop(path[-1])


def physics_config(config: dict) -> dict:
    """A deep copy of ``config`` without its :data:`EXECUTION_PATHS` entries and without
    the :data:`NEUTRAL_DEFAULTS` entries that hold their neutral value."""
    import copy

    cfg = copy.deepcopy(config)
    for path in EXECUTION_PATHS:
        _pop(cfg, path)
    for path, value in NEUTRAL_DEFAULTS:
        _pop(cfg, path, value, only_if_equal=True)
    return cfg


class RecordCorrupted(ConfigError):
    """A record file whose bytes no longer match its checksums (damaged or edited)."""


class RecordFormatError(ConfigError):
    """A record file of another format or of a format version this code cannot read."""


def array_digest(a) -> str:
    """SHA-256 (hex) of an array's dtype, shape and C-order bytes.

    Two arrays have the same digest exactly when they are bit for bit equal
    with the same dtype and shape (up to SHA-256 collisions).
    """
    a = np.ascontiguousarray(np.asarray(a))
    if a.dtype == object:
        raise ConfigError("array_digest: an object array has no byte representation")
    h = hashlib.sha256(f"{a.dtype.str}|{a.shape}|".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def record_checksum(attrs: dict, history_digests: dict) -> str:
    """SHA-256 (hex) of a record's root attributes (:data:`_HEADER_ATTRS`) and history digests."""
    payload = {k: str(attrs.get(k, "")) for k in _HEADER_ATTRS}
    payload["histories"] = dict(sorted(history_digests.items()))
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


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
    #: The record checksum of the file it was read from / last written to ("" if none).
    checksum: str = field(default="", compare=False)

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
        """True where the physics diverged: mesh inversion, or delta-classified divergent.

        Never for a numerical failure (:data:`NUMERICAL_FAILURE_STATUSES`): a run
        its numerics ended says nothing about the stability of the structure.
        """
        if self.status in NUMERICAL_FAILURE_STATUSES:
            return False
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
                header = {"format": FORMAT, "format_version": FORMAT_VERSION}
                for k in ("run_id", "kind", "status", "reason", "mesh_hash", "code_version", "created"):
                    header[k] = str(getattr(self, k))
                header["config"] = json.dumps(self.config, default=_json_default, sort_keys=True)
                header["summary"] = json.dumps(self.summary, default=_json_default, sort_keys=True)
                for k, v in header.items():
                    a[k] = v
                g = h5.create_group("histories")
                digests = {}
                for name, arr in self.histories.items():
                    arr = np.asarray(arr)
                    digests[name] = array_digest(arr)
                    ds = g.create_dataset(name, data=arr)
                    ds.attrs["sha256"] = digests[name]
                checksum = record_checksum(header, digests)
                a["checksum"] = checksum
                h5.flush()
                os.fsync(h5.id.get_vfd_handle())
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        self.checksum = checksum
        return path

    @classmethod
    def load(cls, path: str | Path, *, histories: bool = True, verify: bool = True) -> "RunRecord":
        """Read a record written by :meth:`save` (optionally without histories).

        Parameters
        ----------
        path : str or Path
        histories : bool
            Read the time histories (else ``histories == {}``).
        verify : bool
            Check the record's checksums (format version 2): the header
            always, the history bytes too (read, and with ``histories=False``
            dropped after the check). A mismatch raises
            :class:`RecordCorrupted`.

        Raises
        ------
        RecordFormatError
            Not a run record, or a ``format_version`` this code cannot read.
        RecordCorrupted
            The checksums do not match the bytes (damaged or edited file).
        """
        import h5py

        path = Path(path)
        if not path.exists():
            raise ConfigError(f"run record {str(path)!r} does not exist")
        try:
            h5 = h5py.File(path, "r")
        except OSError as exc:
            raise RecordCorrupted(f"run record {str(path)!r} is not a readable HDF5 file ({exc})") from None
        try:
            with h5:
                return cls._read_open(h5, path, histories=histories, verify=verify)
        except ConfigError:
            raise
        except (OSError, KeyError, ValueError, TypeError, UnicodeDecodeError) as exc:
            # h5py / json errors on damaged bytes (e.g. a chunk of the file zeroed)
            raise RecordCorrupted(
                f"run record {str(path)!r} is damaged: {type(exc).__name__}: {exc}"
            ) from None

    @classmethod
    def _read_open(cls, h5, path: Path, *, histories: bool, verify: bool) -> "RunRecord":
        a = h5.attrs
        if a.get("format") != FORMAT:
            raise RecordFormatError(
                f"run record {str(path)!r}: format {a.get('format')!r} is not {FORMAT!r}"
            )
        raw_version = a.get("format_version")
        try:
            version = int(raw_version)
        except (TypeError, ValueError):
            version = raw_version
        if version not in _READABLE_VERSIONS:
            shown = raw_version.item() if isinstance(raw_version, np.generic) else raw_version
            raise RecordFormatError(
                f"run record {str(path)!r}: format_version {shown!r} is not "
                f"one this code reads (versions {list(_READABLE_VERSIONS)}; it writes "
                f"{FORMAT_VERSION})"
            )
        run_id = str(a.get("run_id", "?"))
        where = f"run {run_id!r} (file {str(path)!r})"
        stored = str(a["checksum"]) if version >= 2 else ""
        if version >= 2 and not stored:
            raise RecordCorrupted(f"{where}: format_version {version} record without a checksum")
        hist = {}
        digests = {}
        if "histories" in h5 and (histories or (verify and stored)):
            for k, v in h5["histories"].items():
                try:
                    arr = np.asarray(v)
                    digest = array_digest(arr) if verify and stored else ""
                except Exception as exc:  # noqa: BLE001 - h5py errors, or garbage read as objects
                    raise RecordCorrupted(
                        f"{where} is damaged: history {k!r} cannot be read "
                        f"({type(exc).__name__}: {exc})"
                    ) from None
                if verify and stored:
                    want = str(v.attrs.get("sha256", ""))
                    if digest != want:
                        raise RecordCorrupted(
                            f"{where} is damaged: history {k!r} does not match its checksum "
                            f"(sha256 {digest[:12]}... stored {want[:12] or 'none'}...); "
                            "re-run it or restore the file"
                        )
                    digests[k] = want
                if histories:
                    hist[k] = arr
        if verify and stored:
            header = {k: a[k] for k in _HEADER_ATTRS if k in a}
            got = record_checksum(header, digests)
            if got != stored:
                raise RecordCorrupted(
                    f"{where} is damaged: its header (status, config, summary ...) does not "
                    f"match the record checksum (sha256 {got[:12]}... stored {stored[:12]}...); "
                    "re-run it or restore the file"
                )
        rec = cls(
            run_id=run_id,
            kind=str(a["kind"]),
            status=str(a["status"]),
            reason=str(a["reason"]),
            mesh_hash=str(a["mesh_hash"]),
            code_version=str(a["code_version"]),
            created=str(a["created"]),
            config=json.loads(a["config"]),
            summary=json.loads(a["summary"]),
            histories=hist,
        )
        rec.checksum = stored
        return rec
