"""Convective fluxes: the registry of approximate Riemann solvers.

Each entry is a :class:`RiemannSolver` holding the pointwise numba kernel
``kernel(wl, wr, n, vg, rp, out)`` (see :mod:`fsi_core.cfd.flux.kernels`) and
the integer code through which the compiled face loop dispatches to it::

    from fsi_core.cfd.flux import riemann_solvers
    riemann_solvers.get("roe").kernel(wl, wr, n, 0.0, params, out)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ...registry import Registry
from . import kernels as _k

__all__ = ["RiemannSolver", "riemann_solvers", "riemann_params"]


@dataclass(frozen=True)
class RiemannSolver:
    """A registered convective flux: name, pointwise kernel, dispatch code, description."""

    name: str
    kernel: Callable
    code: int
    description: str
    upwind: bool = True  # returns F(W_L) exactly for supersonic flow L -> R
    exact_contact: bool = True  # resolves a stationary contact exactly (zero mass flux)


riemann_solvers = Registry("Riemann solver")

riemann_solvers.add(
    "roe",
    RiemannSolver("roe", _k.roe, _k.ROE, "Roe flux-difference splitting with Harten entropy fix"),
)
riemann_solvers.add(
    "roe_lm",
    RiemannSolver("roe_lm", _k.roe_lm, _k.ROE_LM, "low-Mach Roe (Rieper 2011), for M << 1 flows"),
)
riemann_solvers.add(
    "roe_precond",
    RiemannSolver(
        "roe_precond",
        _k.roe_precond,
        _k.ROE_PRECOND,
        "Roe with low-Mach preconditioned dissipation (Turkel / Weiss-Smith)",
    ),
)
riemann_solvers.add(
    "hllc",
    RiemannSolver(
        "hllc", _k.hllc, _k.HLLC, "HLLC (Toro, Spruce & Speares 1994), Einfeldt wave speeds"
    ),
)
riemann_solvers.add(
    "ausm_up",
    RiemannSolver("ausm_up", _k.ausm_up, _k.AUSM_UP, "AUSM+-up for all speeds (Liou 2006)"),
)
riemann_solvers.add(
    "rusanov",
    RiemannSolver(
        "rusanov",
        _k.rusanov,
        _k.RUSANOV,
        "Rusanov / local Lax-Friedrichs",
        upwind=False,
        exact_contact=False,
    ),
)


def riemann_params(gamma: float, entropy_fix: float = 0.1, cutoff_mach: float = 0.1) -> np.ndarray:
    """Parameter vector ``rp`` shared by the Riemann kernels.

    Parameters
    ----------
    gamma : float
        Ratio of specific heats.
    entropy_fix : float
        Harten entropy-fix fraction ``delta / (|q| + c)`` of the Roe solver.
    cutoff_mach : float
        Reference/cut-off Mach number ``M_co`` of AUSM+-up (typically the free-stream Mach).

    ``rp[3]`` and ``rp[4]`` (the lower and unsteady bounds of the preconditioning
    reference velocity used by ``roe_precond``) are set by the solver.
    """
    return np.array([gamma, entropy_fix, cutoff_mach, 0.0, 0.0], dtype=np.float64)
