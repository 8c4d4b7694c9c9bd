"""Logging and progress-bar helpers shared by long-running drivers."""

from __future__ import annotations

import logging
import os
import sys

from tqdm.auto import tqdm

__all__ = ["progress", "get_logger"]


def get_logger(name: str) -> logging.Logger:
    """Module logger; the library never configures handlers itself."""
    return logging.getLogger(name)


def progress(iterable=None, *, total=None, desc: str | None = None, disable: bool | None = None, **kw):
    """A tqdm progress bar for anything that runs longer than a few seconds.

    Disabled automatically when stderr is not a terminal unless
    ``FSI_PROGRESS=1`` is set; ``FSI_PROGRESS=0`` always disables it.
    """
    if disable is None:
        env = os.environ.get("FSI_PROGRESS")
        disable = (env == "0") if env is not None else not sys.stderr.isatty()
    return tqdm(iterable, total=total, desc=desc, disable=disable, dynamic_ncols=True, **kw)
