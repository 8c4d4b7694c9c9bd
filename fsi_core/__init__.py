"""fairing-fsi full solver: mesh, CFD, structure, interpolation, mesh deformation,
CFD-CSD coupling and response analysis.

Data flows one way through the project: ``fsi_core`` -> ``data`` -> ``rom`` ->
``planner``. Nothing in ``fsi_core`` imports the higher layers.
"""

from __future__ import annotations

import functools
import logging
import subprocess
from pathlib import Path

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """Package version plus the git commit (``+dirty`` if the tree has changes).

    Written into every result file so that a result can say how it was made.
    Falls back to the bare version outside a git checkout.
    """
    root = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return __version__
    return f"{__version__}+g{sha}" + (".dirty" if dirty else "")
