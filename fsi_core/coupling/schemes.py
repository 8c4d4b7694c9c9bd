"""Coupling-scheme pieces: predictors and fixed-point accelerators (registries).

Predictors (:data:`predictors`)
-------------------------------
The paper's weak scheme (Sec. 2.5, Fig. 2) computes the aerodynamic force
``F_n`` with the structure at ``q_n``, advances the structure over
``[t_n, t_{n+1}]`` and then moves the mesh. The structure needs the force over
the step; a *force predictor* supplies the end value ``f1`` of the linear
force ramp ``f0 = F_n -> f1`` that the integrators take:

``"none"``
    ``f1 = F_n`` (zero-order hold): the paper's scheme, first order in the
    interface force.
``"force_linear"``
    ``f1 = F_n + (F_n - F_{n-1}) h / h'`` (``h``, ``h'`` current and previous
    step): second order.
``"force_quadratic"``
    Lagrange extrapolation through the last three forces: third order.

A *displacement predictor* turns the order round (Piperno & Farhat 2001,
"conventional serial staggered" scheme with a structural predictor): the
fluid moves first to a predicted position ``q^P_{n+1}``, then the structure is
advanced with the fluid's new force, ``f0 = F_n``, ``f1 = F_{n+1}``:

``"displacement_first_order"``
    ``q^P = q_n + h qdot_n``.
``"displacement_second_order"``
    ``q^P = q_n + h (qdot_n + h / (2 h') (qdot_n - qdot_{n-1}))``, i.e.
    ``q_n + h (3 qdot_n - qdot_{n-1}) / 2`` for a constant step (Piperno &
    Farhat 2001, Eq. 17).

Accelerators (:data:`accelerators`)
-----------------------------------
The strongly coupled mode iterates the step to a fixed point of the force at
``t_{n+1}``: for an input ``x`` (the structure's ``f1``), ``H(x)`` is the
fluid force after the structure was advanced with ``x`` and the fluid re-did
the step from its start state with the resulting mesh. The residual is
``r = H(x) - x``; the accelerators propose the next ``x``:

``"constant"``
    ``x_{k+1} = x_k + omega r_k``.
``"aitken"``
    Aitken's dynamic relaxation (Irons & Tuck 1969; Kuettler & Wall 2008,
    Eq. 44): ``omega_k = -omega_{k-1} r_{k-1} . (r_k - r_{k-1}) / |r_k - r_{k-1}|^2``.
``"iqn_ils"``
    Interface quasi-Newton with an inverse Jacobian from a least-squares
    model (Degroote, Bathe & Vierendeels 2009, Eq. 20-24): with
    ``V = [Delta r_i]``, ``W = [Delta H_i]`` from this step's iterations (and
    those of the last ``reuse`` steps), ``c = argmin |V c + r_k|`` and
    ``x_{k+1} = H(x_k) + W c``; linearly dependent columns are filtered by a
    QR decomposition (Haelterman et al. 2016). The first iteration of the
    first step is a constant relaxation.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError
from ..registry import Registry

__all__ = ["predictors", "accelerators", "Predictor", "Accelerator", "History"]

#: Registry of interface predictors (name -> class).
predictors = Registry("coupling predictor")
#: Registry of fixed-point accelerators for the strongly coupled mode (name -> class).
accelerators = Registry("coupling accelerator")


class History:
    """The last few accepted time levels ``(t, q, qdot, F)`` (newest last).

    ``q`` is the position the *fluid* saw (the mesh), which with a
    displacement predictor differs from the structure's own ``q``.
    """

    depth = 3

    def __init__(self):
        self.t: list[float] = []
        self.q: list[np.ndarray] = []
        self.qdot: list[np.ndarray] = []
        self.force: list[np.ndarray] = []

    def push(self, t, q, qdot, force) -> None:
        for lst, v in (
            (self.t, float(t)),
            (self.q, np.array(q, dtype=float)),
            (self.qdot, np.array(qdot, dtype=float)),
            (self.force, np.array(force, dtype=float)),
        ):
            lst.append(v)
            if len(lst) > self.depth:
                del lst[0]

    def __len__(self) -> int:
        return len(self.t)

    def state_dict(self) -> dict:
        return {
            "t": np.array(self.t),
            "q": np.array(self.q),
            "qdot": np.array(self.qdot),
            "force": np.array(self.force),
        }

    def load_state(self, d: dict) -> None:
        self.t = [float(v) for v in np.atleast_1d(d["t"])]
        self.q = [np.array(v) for v in d["q"]]
        self.qdot = [np.array(v) for v in d["qdot"]]
        self.force = [np.array(v) for v in d["force"]]


# ---------------------------------------------------------------------------
# Predictors
# ---------------------------------------------------------------------------


class Predictor:
    """Base class: ``kind`` is "force" (structure first) or "displacement" (fluid first)."""

    name = ""
    kind = "force"
    order = 0

    def force(self, t_next: float, hist: History) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def displacement(self, t_next: float, hist: History) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


@predictors.register("none")
class ZeroOrderHold(Predictor):
    """``f1 = F_n``: the paper's weak scheme (force held over the step)."""

    name, kind, order = "none", "force", 0

    def force(self, t_next, hist):
        return hist.force[-1].copy()


@predictors.register("force_linear")
class LinearForce(Predictor):
    """``f1 = F_n + (F_n - F_{n-1}) h / h'`` (``f1 = F_n`` on the first step)."""

    name, kind, order = "force_linear", "force", 1

    def force(self, t_next, hist):
        if len(hist) < 2:
            return hist.force[-1].copy()
        t0, t1 = hist.t[-2], hist.t[-1]
        s = (t_next - t1) / (t1 - t0)
        return hist.force[-1] + s * (hist.force[-1] - hist.force[-2])


@predictors.register("force_quadratic")
class QuadraticForce(Predictor):
    """Quadratic Lagrange extrapolation through the last three forces (linear before)."""

    name, kind, order = "force_quadratic", "force", 2

    def force(self, t_next, hist):
        if len(hist) < 3:
            return LinearForce().force(t_next, hist)
        ts, fs = hist.t[-3:], hist.force[-3:]
        out = np.zeros_like(fs[-1])
        for j in range(3):  # Lagrange basis l_j(t_next)
            lj = 1.0
            for k in range(3):
                if k != j:
                    lj *= (t_next - ts[k]) / (ts[j] - ts[k])
            out = out + lj * fs[j]
        return out


@predictors.register("displacement_first_order")
class FirstOrderDisplacement(Predictor):
    """``q^P = q_n + h qdot_n`` (fluid first)."""

    name, kind, order = "displacement_first_order", "displacement", 1

    def displacement(self, t_next, hist):
        h = t_next - hist.t[-1]
        return hist.q[-1] + h * hist.qdot[-1]


@predictors.register("displacement_second_order")
class SecondOrderDisplacement(Predictor):
    """``q^P = q_n + h (qdot_n + h/(2 h') (qdot_n - qdot_{n-1}))`` (Piperno & Farhat 2001)."""

    name, kind, order = "displacement_second_order", "displacement", 2

    def displacement(self, t_next, hist):
        h = t_next - hist.t[-1]
        if len(hist) < 2:
            return hist.q[-1] + h * hist.qdot[-1]
        hp = hist.t[-1] - hist.t[-2]
        return hist.q[-1] + h * (hist.qdot[-1] + 0.5 * h / hp * (hist.qdot[-1] - hist.qdot[-2]))


# ---------------------------------------------------------------------------
# Accelerators
# ---------------------------------------------------------------------------


class Accelerator:
    """Base class of the fixed-point accelerators of the strongly coupled step.

    Parameters
    ----------
    omega : float
        Constant relaxation factor (and the first factor of the dynamic ones).
    omega_max : float
        Upper bound of Aitken's factor.
    reuse : int
        IQN-ILS: number of previous time steps whose secant pairs are kept.
    filter_tol : float
        IQN-ILS: QR filter, columns with ``|R_ii| < filter_tol |R|`` are dropped.
    """

    name = ""

    def __init__(
        self, omega: float = 0.5, omega_max: float = 1.0, reuse: int = 8, filter_tol: float = 1e-10
    ):
        self.omega0 = float(omega)
        self.omega_max = float(omega_max)
        self.reuse = int(reuse)
        self.filter_tol = float(filter_tol)

    def start_step(self) -> None:
        """Forget this step's iterates (called at the start of every time step)."""

    def update(self, x: np.ndarray, hx: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def end_step(self) -> None:
        """Called after a step converged (or hit the iteration limit)."""

    def state_dict(self) -> dict:
        return {}

    def load_state(self, d: dict) -> None:
        pass


@accelerators.register("constant")
class ConstantRelaxation(Accelerator):
    """``x_{k+1} = x_k + omega r_k``."""

    name = "constant"

    def update(self, x, hx):
        return x + self.omega0 * (hx - x)


@accelerators.register("aitken")
class AitkenRelaxation(Accelerator):
    """Aitken's dynamic relaxation (Kuettler & Wall 2008, Eq. 44).

    The first factor of every step is the previous step's last factor, clipped
    to ``omega_max`` (Kuettler & Wall recommend carrying it over); the very first
    is ``omega``.
    """

    name = "aitken"

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.omega = self.omega0
        self._r_prev = None

    def start_step(self):
        self._r_prev = None
        self.omega = (
            min(abs(self.omega), self.omega_max) if math.isfinite(self.omega) else self.omega0
        )

    def update(self, x, hx):
        r = hx - x
        if self._r_prev is not None:
            dr = r - self._r_prev
            den = float(dr @ dr)
            if den > 0.0:
                self.omega = -self.omega * float(self._r_prev @ dr) / den
        self._r_prev = r.copy()
        return x + self.omega * r

    def state_dict(self):
        return {"omega": np.array(self.omega)}

    def load_state(self, d):
        if "omega" in d:
            self.omega = float(d["omega"])


@accelerators.register("iqn_ils")
class IQNILS(Accelerator):
    """Interface quasi-Newton, inverse Jacobian by least squares (Degroote et al. 2009)."""

    name = "iqn_ils"

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._old_V: list[np.ndarray] = []  # per past step: (m, k) secant columns
        self._old_W: list[np.ndarray] = []
        self._V: list[np.ndarray] = []
        self._W: list[np.ndarray] = []
        self._r_prev = None
        self._hx_prev = None

    def start_step(self):
        self._V, self._W = [], []
        self._r_prev = None
        self._hx_prev = None

    def _matrices(self):
        cols_v = list(reversed(self._V))  # newest first
        cols_w = list(reversed(self._W))
        for v, w in zip(reversed(self._old_V), reversed(self._old_W), strict=True):
            cols_v.extend(v.T)
            cols_w.extend(w.T)
        if not cols_v:
            return None, None
        return np.stack(cols_v, axis=1), np.stack(cols_w, axis=1)

    def update(self, x, hx):
        r = hx - x
        if self._r_prev is not None:
            self._V.append(r - self._r_prev)
            self._W.append(hx - self._hx_prev)
        self._r_prev = r.copy()
        self._hx_prev = hx.copy()
        V, W = self._matrices()
        if V is None:
            return x + self.omega0 * r
        # at most m independent secants in m unknowns (newest first); then the QR
        # filter drops columns that are (nearly) linearly dependent on newer ones
        keep = list(range(min(V.shape[1], V.shape[0])))
        while keep:
            Q, R = np.linalg.qr(V[:, keep])
            d = np.abs(np.diag(R))
            if d.size == 0:
                break
            bad = np.flatnonzero(d < self.filter_tol * max(np.linalg.norm(R), 1e-300))
            if not bad.size:
                break
            del keep[int(bad[0])]
        if not keep:
            return x + self.omega0 * r
        # c = argmin |V c + r|, x_{k+1} = H(x_k) + W c   (Degroote et al. 2009, Eq. 23-24)
        c = np.linalg.solve(R, -(Q.T @ r))
        return hx + W[:, keep] @ c

    def end_step(self):
        if self._V and self.reuse > 0:
            self._old_V.append(np.stack(self._V, axis=1))
            self._old_W.append(np.stack(self._W, axis=1))
            del self._old_V[: -self.reuse]
            del self._old_W[: -self.reuse]

    def state_dict(self):
        d = {"n_old": np.array(len(self._old_V))}
        for i, (v, w) in enumerate(zip(self._old_V, self._old_W, strict=True)):
            d[f"V{i}"], d[f"W{i}"] = v, w
        return d

    def load_state(self, d):
        n = int(d.get("n_old", 0))
        self._old_V = [np.array(d[f"V{i}"]) for i in range(n)]
        self._old_W = [np.array(d[f"W{i}"]) for i in range(n)]


def make_predictor(name: str) -> Predictor:
    """Instance of the registered predictor ``name``."""
    return predictors.get(name)()


def make_accelerator(name: str, **options) -> Accelerator:
    """Instance of the registered accelerator ``name``."""
    acc = accelerators.get(name)(**options)
    if not (0.0 < acc.omega0 <= 2.0):
        raise ConfigError(f"omega = {acc.omega0!r}: the relaxation factor must lie in (0, 2]")
    return acc
