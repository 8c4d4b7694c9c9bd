"""Run identity and the index schema: canonical config JSON, run ids, index rows.

This module is deliberately light (no pandas): sweep workers import it to
build the index row of the record they have just written.

Run identity
------------
A run is identified by its *resolved* configuration alone. The run id is the
first 16 hex digits (64 bits) of the SHA-256 of the canonical JSON of that
config (:func:`canonical_json`): keys sorted, no whitespace, floats written by
their shortest round-trip ``repr`` with integral floats written as integers
(so ``tau = 1`` and ``tau = 1.0`` name the same run) and ``-0.0`` as ``0``.
The id therefore survives a JSON round trip through a record file, which is
what lets :meth:`data.Dataset.reproduce` re-run a stored config and get the
same id back. NaN and infinity are refused: a config holding them cannot
identify anything.

A file the run reads is named in the config by a table of exactly ``path`` and
``sha256`` (:class:`fsi_core.config.FileRef`, e.g. a Nastran modal model): the
run id hashes such a table without its ``path``
(:func:`fsi_core.config.content_identity`), so the run is identified by the
file's content, not by where the file lies.

Entries that only say how a run is executed (:data:`EXECUTION_PATHS`:
``run.directory``, ``run.checkpoint_every``, ``run.resume``,
``run.show_progress``, ``solver.output.directory``) are left out of the run
id: a run checkpointed elsewhere or more often is the same run. So are settings
added after runs were stored while they hold the value that reproduces those runs
(:data:`fsi_core.coupling.record.NEUTRAL_DEFAULTS`): adding a setting does not
re-key the stored runs.

The *settings hash* groups runs made with the same numerics: it is the same
hash restricted to the config's ``runner``, ``mesh`` and ``solver`` entries
(:data:`SETTINGS_SECTIONS`), so two runs at different flight conditions but
with equal mesh and solver settings share it.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import re
from typing import Any

import numpy as np

from fsi_core.config import ConfigError, content_identity
from fsi_core.coupling.record import EXECUTION_PATHS, NUMERICAL_FAILURE_STATUSES, physics_config

__all__ = [
    "canonical_json",
    "config_hash",
    "run_id_for",
    "physics_config",
    "EXECUTION_PATHS",
    "settings_hash",
    "check_run_id",
    "get_path",
    "set_path",
    "deep_merge",
    "record_row",
    "FINAL_STATUSES",
    "VERDICT_STATUSES",
    "NUMERICAL_FAILURE_STATUSES",
    "PARAMETER_PATHS",
    "SETTINGS_SECTIONS",
    "BASE_COLUMNS",
    "INTERNAL_COLUMNS",
    "RUN_ID_LENGTH",
]

#: Hex digits of SHA-256 kept in a run id (64 bits: a collision among a
#: million runs has probability ~3e-8).
RUN_ID_LENGTH = 16

#: Statuses that are results: a sweep never re-runs them unless asked to.
#: ``failed`` (an error in the code or the machine) and ``running`` (a stale
#: in-progress record) are unfinished. ``numerical_failure`` (and ``diverged``,
#: its name in version-1 records) is final - the same config fails the same way
#: again - but it is no stability verdict (:data:`VERDICT_STATUSES`).
FINAL_STATUSES = ("completed", "mesh_inverted", "numerical_failure", "diverged")

#: Final statuses whose record can carry a stability verdict (a numerical failure cannot).
VERDICT_STATUSES = ("completed", "mesh_inverted")

#: Sweep parameter short names -> their path in the resolved config
#: (the run-record config layout of the Interfaces documentation: flight / structure /
#: mesh / run sections).
PARAMETER_PATHS = {
    "mach": ("flight", "mach"),
    "q_dyn": ("flight", "q_dyn"),
    "temperature": ("flight", "temperature"),
    "alpha_deg": ("flight", "alpha_deg"),
    "beta_deg": ("flight", "beta_deg"),
    "tau": ("structure", "tau"),
    "kind": ("run", "kind"),
    "mesh_preset": ("mesh", "preset"),
}

#: Config entries that make up the solver-settings hash.
SETTINGS_SECTIONS = ("runner", "mesh", "solver")

#: Index columns in their order; per-mode columns ``delta_i``,
#: ``delta_stderr_i`` and ``class_i`` (i = 1..m) follow, then extras.
BASE_COLUMNS = (
    "run_id",
    "kind",
    "runner",
    "mach",
    "q_dyn",
    "temperature",
    "alpha_deg",
    "beta_deg",
    "tau",
    "mesh_preset",
    "settings_hash",
    "mesh_hash",
    "code_version",
    "status",
    "reason",
    "divergent",
    "n_modes",
)
TRAILING_COLUMNS = ("cd", "cl", "cm", "wall_s", "created")

#: Columns kept in ``runs.parquet`` for the store's own bookkeeping and hidden
#: from :attr:`data.Dataset.runs`: the config JSON (so the index alone can
#: reproduce a run) and the record file's size and mtime (staleness check).
INTERNAL_COLUMNS = ("config_json", "record_mtime_ns", "record_size")
#: Optional internal column: the record checksum (format-version-2 records; an
#: index written before checksums existed lacks it and stays valid).
CHECKSUM_COLUMN = "record_checksum"

_RUN_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")


# ---------------------------------------------------------------------------
# Canonical JSON and hashes
# ---------------------------------------------------------------------------


def _canonical(obj: Any, path: str):
    """Plain-JSON form of ``obj`` with numbers normalised; refuses what JSON cannot hold."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise ConfigError(f"{path or 'config'}: key {k!r} is not a string")
            out[k] = _canonical(v, f"{path}.{k}" if path else k)
        return out
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_canonical(v, f"{path}[{i}]") for i, v in enumerate(list(obj))]
    if obj is None or isinstance(obj, (bool, np.bool_, str)):
        return obj.item() if isinstance(obj, np.bool_) else obj
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if not math.isfinite(v):
            raise ConfigError(f"{path or 'config'} = {v!r}: a run config must hold finite numbers")
        if v.is_integer() and abs(v) < 2**53:
            return int(v)  # 1.0 -> 1 and -0.0 -> 0: the same run
        return v
    if isinstance(obj, (_dt.date, _dt.time)):
        return obj.isoformat()
    raise ConfigError(f"{path or 'config'} = {obj!r}: {type(obj).__name__} is not a JSON value")


def canonical_json(config: dict) -> str:
    """Canonical JSON text of a config (sorted keys, normalised numbers, no spaces)."""
    if not isinstance(config, dict):
        raise ConfigError(f"config: expected a dict, got {type(config).__name__}")
    return json.dumps(
        _canonical(config, ""),
        sort_keys=True,
        separators=(",", ":"),
        ensure_ascii=False,
        allow_nan=False,
    )


def plain_config(config: dict) -> dict:
    """A deep copy of ``config`` in plain JSON types (numpy scalars, tuples, dates converted)."""
    return json.loads(canonical_json(config))


def config_hash(obj: dict, length: int = RUN_ID_LENGTH) -> str:
    """First ``length`` hex digits of SHA-256 of :func:`canonical_json` of ``obj``."""
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()[:length]


def run_id_for(config: dict) -> str:
    """The stable run id of a resolved config: the hash of its physics
    (:func:`physics_config`, file references by content; see the module docstring)."""
    if not isinstance(config, dict):
        raise ConfigError(f"config: expected a dict, got {type(config).__name__}")
    return config_hash(content_identity(physics_config(plain_config(config))))


def settings_hash(config: dict) -> str:
    """Hash of the numerics of a run: its ``runner``, ``mesh`` and ``solver`` entries (less
    the execution entries and the neutral defaults, as the run id)."""
    cfg = physics_config(plain_config(config))
    return config_hash(content_identity({k: cfg.get(k) for k in SETTINGS_SECTIONS}))


def check_run_id(run_id: str) -> str:
    """Refuse run ids that are not safe file names."""
    if not isinstance(run_id, str) or not _RUN_ID_RE.match(run_id):
        raise ConfigError(
            f"run_id = {run_id!r}: must be 1-128 characters [A-Za-z0-9_.-] "
            "not starting with '.' or '-'"
        )
    return run_id


# ---------------------------------------------------------------------------
# Nested-dict helpers
# ---------------------------------------------------------------------------


def get_path(config: dict, path, default=None):
    """``config[a][b]...`` for ``path = ("a", "b", ...)`` or ``"a.b"``; ``default`` if absent."""
    keys = path.split(".") if isinstance(path, str) else path
    node = config
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            return default
        node = node[k]
    return node


def set_path(config: dict, path, value) -> None:
    """Set ``config[a][b]... = value``, creating intermediate tables."""
    keys = path.split(".") if isinstance(path, str) else list(path)
    node = config
    for i, k in enumerate(keys[:-1]):
        nxt = node.get(k)
        if nxt is None:
            nxt = node[k] = {}
        elif not isinstance(nxt, dict):
            raise ConfigError(
                f"{'.'.join(keys[: i + 1])} = {nxt!r}: is a value, cannot hold key {keys[i + 1]!r}"
            )
        node = nxt
    node[keys[-1]] = value


def deep_merge(base: dict, override: dict) -> dict:
    """New dict: ``base`` with ``override`` merged in, tables merged recursively."""
    out = {k: (deep_merge(v, {}) if isinstance(v, dict) else v) for k, v in base.items()}
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = deep_merge(v, {}) if isinstance(v, dict) else v
    return out


# ---------------------------------------------------------------------------
# Index rows
# ---------------------------------------------------------------------------


def _num(v) -> float:
    """A float for the index (NaN where absent or not numeric)."""
    if v is None or isinstance(v, bool):
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _str(v):
    return None if v is None else str(v)


def divergent_flag(record) -> bool | None:
    """True / False / None (unknown) for the index column ``divergent``.

    True where the physics diverged (:attr:`RunRecord.is_divergent_result`:
    mesh inversion, or a mode classified divergent). False only for a run
    that finished (``completed``) with a class for each mode and none
    divergent. Unknown otherwise: a failed run, a numerical failure
    (``numerical_failure``, or ``diverged`` in version-1 records: the *numerics*
    failed, which is not a structural verdict), or a run kind that is not
    judged by delta (e.g. forced motion).
    """
    if record.status in NUMERICAL_FAILURE_STATUSES:
        return None
    if record.is_divergent_result:
        return True
    classes = record.summary.get("class") or []
    if record.status == "completed" and classes and all(c is not None for c in classes):
        return False
    return None


def record_row(record, *, mtime_ns: int | None = None, size: int | None = None) -> dict:
    """The ``runs.parquet`` row of a :class:`~fsi_core.coupling.record.RunRecord`."""
    cfg = record.config or {}
    s = record.summary or {}
    row = {
        "run_id": record.run_id,
        "kind": record.kind,
        "runner": _str(cfg.get("runner")),
        "mesh_preset": _str(get_path(cfg, PARAMETER_PATHS["mesh_preset"])),
        "settings_hash": settings_hash(cfg) if cfg else None,
        "mesh_hash": record.mesh_hash,
        "code_version": record.code_version,
        "status": record.status,
        "reason": record.reason,
        "divergent": divergent_flag(record),
        "cd": _num(s.get("cd")),
        "cl": _num(s.get("cl")),
        "cm": _num(s.get("cm")),
        "wall_s": _num(s.get("wall_s")),
        "created": record.created,
        "config_json": canonical_json(cfg) if cfg else "{}",
        CHECKSUM_COLUMN: getattr(record, "checksum", "") or None,
        "record_mtime_ns": mtime_ns,
        "record_size": size,
    }
    for name in ("mach", "q_dyn", "temperature", "alpha_deg", "beta_deg", "tau"):
        row[name] = _num(get_path(cfg, PARAMETER_PATHS[name]))
    delta = s.get("delta") or []
    stderr = s.get("delta_stderr") or []
    classes = s.get("class") or []
    n_modes = max(len(delta), len(classes))
    row["n_modes"] = n_modes
    if record.status in NUMERICAL_FAILURE_STATUSES:
        # the numerics ended the run: whatever its histories gave up to there is not a
        # stability verdict, so the index carries none (the record's summary keeps them)
        delta, stderr, classes = [], ([math.nan] * n_modes if stderr else []), []
    for i in range(n_modes):
        row[f"delta_{i + 1}"] = _num(delta[i]) if i < len(delta) else math.nan
        row[f"class_{i + 1}"] = _str(classes[i]) if i < len(classes) else None
        if stderr:
            row[f"delta_stderr_{i + 1}"] = _num(stderr[i]) if i < len(stderr) else math.nan
    return row


def column_order(columns) -> list[str]:
    """Index columns in documented order: base, per-mode, trailing, extras, internal."""
    cols = list(columns)
    per_mode = []
    for prefix in ("delta_", "delta_stderr_", "class_"):
        idx = sorted(
            int(c[len(prefix) :])
            for c in cols
            if c.startswith(prefix) and c[len(prefix) :].isdigit()
        )
        per_mode.append([f"{prefix}{i}" for i in idx])
    ordered = [c for c in BASE_COLUMNS if c in cols]
    # delta_i, delta_stderr_i, class_i grouped by kind of column
    for group in per_mode:
        ordered += group
    ordered += [c for c in TRAILING_COLUMNS if c in cols]
    internal = (*INTERNAL_COLUMNS, CHECKSUM_COLUMN)
    known = set(ordered) | set(internal)
    ordered += sorted(c for c in cols if c not in known)
    ordered += [c for c in internal if c in cols]
    return ordered
