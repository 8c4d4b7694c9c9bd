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


def _git(*args: str) -> str:
    root = Path(__file__).resolve().parent.parent
    return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                          timeout=5, check=True).stdout.strip()


#: Tracked paths that are outputs, not sources: a benchmark rewriting its own committed
#: result or plot does not make the tree it runs from dirty.
OUTPUT_PATHS = ("benchmarks/results",)


def source_commit() -> str | None:
    """The git commit of the source tree, with ``-dirty`` if tracked files have changes.

    Written into every benchmark result (``git_commit``), so a result says whether it was
    made from a committed tree. Changes under :data:`OUTPUT_PATHS` (the benchmarks' own
    results and plots) do not count. None outside a git checkout.
    """
    try:
        sha = _git("rev-parse", "HEAD")
        dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".",
                     *(f":(exclude){p}" for p in OUTPUT_PATHS))
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("-dirty" if dirty else "")


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """Package version plus the git commit (``+dirty`` if the tree has changes).

    Written into every result file so that a result can say how it was made.
    Falls back to the bare version outside a git checkout.
    """
    commit = source_commit()
    if commit is None:
        return __version__
    sha = commit.removesuffix("-dirty")[:12]
    return f"{__version__}+g{sha}" + (".dirty" if commit.endswith("-dirty") else "")


def machine_description() -> str:
    """CPU model, core count, memory and OS of this machine, in words (for result records)."""
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(next(line for line in Path("/proc/meminfo").read_text().splitlines()
                      if line.startswith("MemTotal")).split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, StopIteration, ValueError):
        pass
    return f"{cpu}, {os.cpu_count()} cores{mem}, {platform.system()} {platform.release()}"
