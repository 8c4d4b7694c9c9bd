"""The planner's injected collaborators as :class:`typing.Protocol` types.

The planner depends on no ROM and no solver: it takes a *stability predictor*
(what is stable where) and, to verify a plan, a *run function* (the full
solver). Their contracts are stated here; ``tests/test_planner_contract.py``
checks them with the real implementations (:class:`rom.ROMStabilityPredictor`
built by :mod:`rom.factory`, and :func:`planner.verify.sweep_run_conditions`).
The project's Interfaces documentation describes the whole set of interfaces.

Stability predictor
-------------------
A :class:`StabilityPredictor` returns, per condition and mode, a **score** and
its 1-sigma uncertainty; the planner requires, at every sample of every flown
segment and for every judged mode (:class:`planner.PlannerConfig`)::

    score + k_sigma * sigma <= -margin                                   (1)

Two implementations are meant:

* the ROM-coupled decay rate (:class:`rom.ROMStabilityPredictor`): score =
  delta, the logarithmic decay rate per cycle of the paper's Eq. 23
  (> 0 grows), sigma its ensemble/family spread;
* a flutter boundary (:class:`FlutterBoundaryPredictor`, through
  :class:`planner.flutter.FlutterMarginPredictor`): score = ``1 - q_f_lo / q``
  with ``q_f_lo`` the lower end of the flutter dynamic pressure's confidence
  interval at (Mach, alpha, tau) and sigma = 0 (the interval already carries
  the uncertainty); with ``k_sigma = 0`` condition (1) reads
  ``q <= q_f_lo / (1 + margin)``.

Shapes: the four inputs broadcast to a shape ``S``; ``predict_delta`` returns
two float arrays of shape ``S + (n_modes,)`` (NaN where the predictor cannot
judge: the planner treats NaN as unsafe); ``trusted`` returns a bool array of
the broadcast shape of its two inputs (False outside the data the predictor
was built from: the planner forbids those candidates unless
``PlannerConfig.untrusted = "allow"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = [
    "StabilityPredictor",
    "FlutterBoundary",
    "FlutterBoundaryPredictor",
    "RunConditions",
    "check_predictor",
]


@runtime_checkable
class StabilityPredictor(Protocol):
    """What the planner asks of a stability predictor (module docstring, Eq. 1)."""

    @property
    def n_modes(self) -> int:
        """Number of modes scored."""
        ...

    def predict_delta(self, mach, alpha_deg, q_dyn, tau) -> tuple[np.ndarray, np.ndarray]:
        """``(score, sigma)`` of shape ``S + (n_modes,)`` for inputs broadcasting to ``S``."""
        ...

    def trusted(self, mach, alpha_deg) -> np.ndarray:
        """Bool array: inside the conditions the predictor was built from."""
        ...


@dataclass(frozen=True)
class FlutterBoundary:
    """Flutter dynamic pressure per condition and mode, with its confidence interval.

    Attributes
    ----------
    q_f, q_f_lower, q_f_upper : ndarray, shape S + (n_modes,)
        Point estimate and the ends of the confidence interval [Pa]. A mode with no
        flutter in the dynamic-pressure range searched has ``q_f = inf`` and
        ``q_f_lower = q_max`` (the flutter point, if any, lies above the range: the
        range's end is a valid lower bound).
    q_max : ndarray, shape S
        Upper end of the dynamic-pressure range searched.
    level : float
        Confidence level of the interval (e.g. 0.95).
    structural_damping : float
        The structural damping ratio assumed (a stated input, 0 for the paper's runs).
    """

    q_f: np.ndarray
    q_f_lower: np.ndarray
    q_f_upper: np.ndarray
    q_max: np.ndarray
    level: float
    structural_damping: float


@runtime_checkable
class FlutterBoundaryPredictor(Protocol):
    """A flutter boundary ``q_f(Mach, alpha, tau)`` with its interval (issue 11's analysis).

    ``structural_damping`` is an input of the boundary, stated by whoever built the
    predictor; the planner reports it beside every plan that uses it.
    """

    @property
    def n_modes(self) -> int: ...

    @property
    def structural_damping(self) -> float: ...

    def flutter_boundary(self, mach, alpha_deg, tau) -> FlutterBoundary:
        """The boundary at conditions broadcasting to a shape ``S``."""
        ...

    def trusted(self, mach, alpha_deg) -> np.ndarray: ...


@runtime_checkable
class RunConditions(Protocol):
    """The verifier's full-solver run function (:mod:`planner.verify`)."""

    def __call__(self, conditions: list) -> list:
        """One result per condition dict (``mach``, ``q_dyn``, ``temperature``, ``alpha_deg``,
        ``beta_deg``, ``tau``): a delta per mode, or a dict with ``delta``, ``class``,
        ``status``, ``run_id``; None when the run gave nothing."""
        ...


def check_predictor(predictor, *, where: str = "predictor") -> None:
    """Raise :class:`fsi_core.config.ConfigError` naming what ``predictor`` lacks."""
    from fsi_core.config import ConfigError

    missing = [a for a in ("n_modes", "predict_delta", "trusted") if not hasattr(predictor, a)]
    if missing:
        raise ConfigError(
            f"{where} {type(predictor).__name__}: lacks {missing} of the StabilityPredictor "
            "protocol (planner.protocols)"
        )
    n = predictor.n_modes
    if not (isinstance(n, (int, np.integer)) and int(n) >= 1):
        raise ConfigError(f"{where} {type(predictor).__name__}: n_modes = {n!r}: must be >= 1")
