"""CFD-CSD coupling loop (paper Sec. 2.5, Fig. 2) and the run record."""

from .record import KINDS, STATUSES, RunRecord

__all__ = ["RunRecord", "STATUSES", "KINDS"]
