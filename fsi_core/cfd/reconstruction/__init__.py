"""MUSCL reconstruction: least-squares gradients and the slope-limiter registry.

Limiters are registered by name; each entry carries the integer code the
compiled limiter kernel dispatches on (one compiled kernel for all of them)::

    from fsi_core.cfd.reconstruction import limiters
    limiters.names()   # ['barth_jespersen', 'none', 'venkatakrishnan']
"""

from __future__ import annotations

from dataclasses import dataclass

from ...registry import Registry
from . import kernels as _k

__all__ = ["Limiter", "limiters"]


@dataclass(frozen=True)
class Limiter:
    """A registered slope limiter: name, kernel dispatch code, description."""

    name: str
    code: int
    description: str


limiters = Registry("limiter")
limiters.add("none", Limiter("none", _k.NONE, "unlimited (smooth flows)"))
limiters.add(
    "barth_jespersen",
    Limiter("barth_jespersen", _k.BARTH_JESPERSEN, "Barth & Jespersen (1989) min-max limiter"),
)
limiters.add(
    "venkatakrishnan",
    Limiter(
        "venkatakrishnan",
        _k.VENKATAKRISHNAN,
        "Venkatakrishnan (1995) smooth limiter, eps^2 = (K h)^3",
    ),
)
