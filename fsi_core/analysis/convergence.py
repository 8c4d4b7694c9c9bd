"""Discretisation studies: observed order, Richardson extrapolation, the cheapest converged level.

A study runs one quantity ``phi`` at levels of a discretisation parameter ``h``
(a cell size, a time step, ...), ordered **coarse to fine** (``h`` decreasing).
With three levels of a monotone sequence the observed order follows the
procedure of Celik et al. (ASME J. Fluids Eng. 130, 078001, 2008; Roache's
grid convergence index), which allows non-constant refinement ratios:

    e21 = phi_1 - phi_2,  e32 = phi_2 - phi_3   (1 = finest)
    p = | ln|e32 / e21| + ln((r21^p - s) / (r32^p - s)) | / ln r21,  s = sign(e32 / e21)

solved by fixed-point iteration, then

    phi_ext = (r21^p phi_1 - phi_2) / (r21^p - 1),
    GCI_fine = 1.25 |(phi_1 - phi_2) / phi_1| / (r21^p - 1).

An oscillating sequence (``s < 0``) or one whose differences vanish has no
observed order; it is reported as such, never extrapolated.

:func:`first_converged` picks the cheapest level whose value lies within a
relative tolerance of the next finer level's value **and** inside that level's
confidence interval: the rule for choosing a default mesh (or time step) for
verdicts.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError

__all__ = ["richardson_extrapolate", "observed_order", "refinement_study", "first_converged"]


def _positive_decreasing(h) -> np.ndarray:
    h = np.asarray(h, dtype=float)
    if h.ndim != 1 or h.size < 2:
        raise ConfigError(f"h = {h.tolist()!r}: need at least two levels")
    if not np.all(np.isfinite(h)) or np.any(h <= 0.0):
        raise ConfigError(f"h = {h.tolist()!r}: every level's size must be finite and positive")
    if np.any(np.diff(h) >= 0.0):
        raise ConfigError(f"h = {h.tolist()!r}: levels must go from coarse to fine (h decreasing)")
    return h


def richardson_extrapolate(fine: float, coarse: float, ratio: float, order: float) -> float:
    """``fine + (fine - coarse) / (ratio^order - 1)``: the zero-spacing estimate of two levels.

    ``ratio = h_coarse / h_fine > 1``; ``order`` the (formal or observed) order of accuracy.
    """
    ratio, order = float(ratio), float(order)
    if not (math.isfinite(ratio) and ratio > 1.0):
        raise ConfigError(f"ratio = {ratio!r}: must be h_coarse / h_fine > 1")
    if not (math.isfinite(order) and order > 0.0):
        raise ConfigError(f"order = {order!r}: must be positive")
    return float(fine) + (float(fine) - float(coarse)) / (ratio**order - 1.0)


def observed_order(h, phi, *, max_iter: int = 200, tol: float = 1e-10) -> dict:
    """Observed order of three levels (coarse to fine), Celik et al. (2008).

    Returns ``{"order", "monotone", "extrapolated", "gci_fine", "ratios"}``; ``order``,
    ``extrapolated`` and ``gci_fine`` are ``None`` where the sequence oscillates, where
    a difference vanishes, or where the iteration does not settle (the reason is in
    ``"note"``).
    """
    h = _positive_decreasing(h)
    phi = np.asarray(phi, dtype=float)
    if h.size != 3 or phi.shape != (3,):
        raise ConfigError(
            f"observed order needs exactly three levels, got h {h.tolist()!r}, phi {phi.tolist()!r}"
        )
    if not np.all(np.isfinite(phi)):
        raise ConfigError(f"phi = {phi.tolist()!r}: every level's value must be finite")
    h3, h2, h1 = h  # 3 = coarsest, 1 = finest
    p3, p2, p1 = phi
    r21, r32 = h2 / h1, h3 / h2
    e21, e32 = p2 - p1, p3 - p2
    out = {
        "ratios": [float(r32), float(r21)],
        "order": None,
        "extrapolated": None,
        "gci_fine": None,
        "monotone": None,
    }
    if e21 == 0.0 or e32 == 0.0:
        out["note"] = "a difference between levels is zero: no observed order"
        return out
    s = math.copysign(1.0, e32 / e21)
    out["monotone"] = bool(s > 0)
    if s < 0:
        out["note"] = "oscillating: the change reverses sign between refinements; not extrapolated"
        return out
    p = abs(math.log(abs(e32 / e21))) / math.log(r21)
    for _ in range(max_iter):
        arg = (r21**p - s) / (r32**p - s)
        if not arg > 0.0:
            out["note"] = "the order iteration left its domain"
            return out
        p_new = abs(math.log(abs(e32 / e21)) + math.log(arg)) / math.log(r21)
        if abs(p_new - p) < tol * max(1.0, p):
            p = p_new
            break
        p = p_new
    else:
        out["note"] = f"the order iteration did not settle in {max_iter} steps"
        return out
    if p <= 0.0 or not math.isfinite(p):
        out["note"] = f"observed order {p!r} is not positive"
        return out
    out["order"] = float(p)
    out["extrapolated"] = float((r21**p * p1 - p2) / (r21**p - 1.0))
    out["gci_fine"] = float(1.25 * abs((p1 - p2) / p1) / (r21**p - 1.0)) if p1 != 0.0 else None
    return out


def refinement_study(h, phi) -> dict:
    """Change per refinement of a quantity (coarse to fine), and its observed order if three levels.

    ``phi`` may hold ``None`` / non-finite entries (a level that gave no value); the
    changes next to them are ``None`` and no order is computed. Returns
    ``{"h", "values", "relative_change", "observed"}`` where ``relative_change[i]`` is
    ``(phi[i+1] - phi[i]) / |phi[i+1]|`` and ``observed`` the last three levels'
    :func:`observed_order` (or ``None``).
    """
    h = _positive_decreasing(h)
    vals = [None if v is None or not math.isfinite(float(v)) else float(v) for v in phi]
    if len(vals) != h.size:
        raise ConfigError(f"{len(vals)} values for {h.size} levels")
    rel = []
    for a, b in zip(vals[:-1], vals[1:], strict=True):
        rel.append(None if a is None or b is None or b == 0.0 else (b - a) / abs(b))
    observed = None
    if h.size >= 3 and all(v is not None for v in vals[-3:]):
        observed = observed_order(h[-3:], vals[-3:])
    return {"h": h.tolist(), "values": vals, "relative_change": rel, "observed": observed}


def first_converged(values, intervals=None, *, rel_tol: float = 0.10) -> dict:
    """The cheapest level (coarse to fine) whose value agrees with the next finer level's.

    Level ``i`` is converged when ``|v_i - v_{i+1}| <= rel_tol |v_{i+1}|`` and, where the
    finer level has an interval ``(lo, hi)``, ``lo <= v_i <= hi``. A level with no value
    (``None``) agrees with nothing. Returns ``{"index", "criterion", "checks"}`` with
    ``index`` ``None`` when no level passes (the finest level has no finer one to pass).
    """
    rel_tol = float(rel_tol)
    if not (math.isfinite(rel_tol) and rel_tol > 0.0):
        raise ConfigError(f"rel_tol = {rel_tol!r}: must be positive")
    vals = [None if v is None or not math.isfinite(float(v)) else float(v) for v in values]
    ivs = list(intervals) if intervals is not None else [None] * len(vals)
    if len(ivs) != len(vals):
        raise ConfigError(f"{len(ivs)} intervals for {len(vals)} levels")
    checks = []
    index = None
    for i in range(len(vals) - 1):
        a, b, iv = vals[i], vals[i + 1], ivs[i + 1]
        if a is None or b is None:
            checks.append(
                {
                    "level": i,
                    "within_tol": None,
                    "inside_ci": None,
                    "passes": False,
                    "note": "a level has no value",
                }
            )
            continue
        within = abs(a - b) <= rel_tol * abs(b)
        inside = None
        if iv is not None and iv[0] is not None and iv[1] is not None:
            inside = bool(float(iv[0]) <= a <= float(iv[1]))
        passes = bool(within and inside is not False)
        checks.append(
            {
                "level": i,
                "relative_difference": (abs(a - b) / abs(b) if b else None),
                "within_tol": bool(within),
                "inside_ci": inside,
                "passes": passes,
            }
        )
        if passes and index is None:
            index = i
    return {
        "index": index,
        "checks": checks,
        "criterion": (
            f"|v_i - v_(i+1)| <= {rel_tol:g} |v_(i+1)| and v_i inside the finer level's interval"
        ),
    }
