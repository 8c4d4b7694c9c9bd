"""ROM files: no pickle of arbitrary objects.

Two containers, chosen by the family:

``.npz`` (numpy; Volterra and quasi-steady families)
    ``np.savez`` of plain float/int arrays plus one entry ``__meta__`` holding a
    JSON string; read back with ``np.load(..., allow_pickle=False)``.
``.pt`` (torch; neural family)
    ``torch.save`` of a dict whose values are only str (the JSON meta), tensors
    and lists of ``state_dict`` s; read back with
    ``torch.load(..., weights_only=True)``, which refuses anything else.

The JSON meta always holds ``format = "fairing-fsi-rom"``, ``format_version``,
``family`` (the :data:`rom.base.families` key), ``hyper_parameters`` (the
estimator's ``get_params()``), ``code_version`` and family-specific scalars.
Files are written atomically (temporary file + rename).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from fsi_core.config import ConfigError

__all__ = ["FORMAT", "FORMAT_VERSION", "write_npz", "read_npz", "write_pt", "read_pt", "read_meta"]

FORMAT = "fairing-fsi-rom"
FORMAT_VERSION = 1


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, (tuple, set)):
        return list(o)
    raise TypeError(f"ROM metadata value of type {type(o).__name__} is not JSON serialisable")


def _header(meta: dict) -> str:
    out = {"format": FORMAT, "format_version": FORMAT_VERSION}
    out.update(meta)
    return json.dumps(out, default=_json_default, sort_keys=True)


def _check_header(meta: dict, path: Path) -> dict:
    if meta.get("format") != FORMAT:
        raise ConfigError(
            f"ROM file {str(path)!r}: format {meta.get('format')!r} is not {FORMAT!r}"
        )
    if int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise ConfigError(
            f"ROM file {str(path)!r}: format_version {meta['format_version']} "
            f"is newer than {FORMAT_VERSION}"
        )
    return meta


def _atomic(path: Path, write):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("wb") as fh:
            write(fh)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_npz(path, meta: dict, arrays: dict) -> Path:
    path = Path(path)
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype == object:
            raise ConfigError(f"ROM array {k!r} has dtype object; only numeric arrays are stored")
    if "__meta__" in arrays:
        raise ConfigError("ROM array name '__meta__' is reserved")
    return _atomic(
        path,
        lambda fh: np.savez(
            fh, __meta__=np.array(_header(meta)), **{k: np.asarray(v) for k, v in arrays.items()}
        ),
    )


def read_npz(path) -> tuple[dict, dict]:
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise ConfigError(f"ROM file {str(path)!r} does not exist") from None
    except (ValueError, OSError) as exc:
        raise ConfigError(f"ROM file {str(path)!r} is not a readable .npz ({exc})") from None
    with z:
        if "__meta__" not in z.files:
            raise ConfigError(f"ROM file {str(path)!r}: no '__meta__' entry")
        meta = _check_header(json.loads(str(z["__meta__"])), path)
        arrays = {k: np.array(z[k]) for k in z.files if k != "__meta__"}
    return meta, arrays


def write_pt(path, meta: dict, tensors: dict, members: list) -> Path:
    import torch

    path = Path(path)
    payload = {
        "meta": _header(meta),
        "tensors": {k: torch.as_tensor(np.asarray(v)) for k, v in tensors.items()},
        "members": [{k: v.detach().cpu().clone() for k, v in sd.items()} for sd in members],
    }
    return _atomic(path, lambda fh: torch.save(payload, fh))


def read_pt(path) -> tuple[dict, dict, list]:
    import pickle

    import torch

    path = Path(path)
    if not path.exists():
        raise ConfigError(f"ROM file {str(path)!r} does not exist")
    try:
        payload = torch.load(path, weights_only=True, map_location="cpu")
    except (pickle.UnpicklingError, RuntimeError, OSError, EOFError) as exc:
        raise ConfigError(
            f"ROM file {str(path)!r} is not a readable weights-only torch file ({exc})"
        ) from None
    if not isinstance(payload, dict) or "meta" not in payload:
        raise ConfigError(f"ROM file {str(path)!r}: not a fairing-fsi ROM file")
    meta = _check_header(json.loads(payload["meta"]), path)
    tensors = {k: v.numpy() for k, v in payload.get("tensors", {}).items()}
    return meta, tensors, list(payload.get("members", []))


def read_meta(path) -> dict:
    """The JSON meta of either container (to find the family before loading)."""
    path = Path(path)
    if path.suffix == ".pt":
        return read_pt(path)[0]
    return read_npz(path)[0]
