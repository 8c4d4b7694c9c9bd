"""Shared pytest set-up: headless plotting, quiet progress bars."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("FSI_PROGRESS", "0")
