"""The CFD-CSD time loop (paper Sec. 2.5, Fig. 2), independent of the fluid behind it.

:class:`CouplingDriver` advances a :class:`~fsi_core.coupling.partners.FluidPartner`
and the modal structure (Eq. 8) together, one physical step at a time:

weak (staggered), force predictor -- the paper's scheme::

    F_n = fluid loads at q_n                                  (Eq. 9)
    f1  = predictor(F_n, F_{n-1}, ...)                        ("none": f1 = F_n)
    (q, qdot)_{n+1} = integrator(q_n, qdot_n; f0 = F_n, f1)   (Eq. 8, RK4 by default)
    mesh -> x(q_{n+1}), mesh check, CFD step t_n -> t_{n+1}

weak, displacement predictor (fluid first)::

    q^P = q_n + h (3 qdot_n - qdot_{n-1}) / 2 ; CFD step with the mesh at q^P
    (q, qdot)_{n+1} = integrator(q_n, qdot_n; f0 = F_n, f1 = F_{n+1})

strong: the weak step repeated from the same start state (flow restored)
until the structure's end force ``f1`` and the fluid's new force
``F_{n+1}`` agree, ``|F_{n+1} - f1| <= tolerance * F_scale`` (``F_scale``:
the largest ``|F|`` seen so far in the run), with Aitken or IQN-ILS updates.

Energy balance (Piperno & Farhat 2001)
--------------------------------------
Per step and mode the driver books

* the work of the fluid on the interface, ``W_f = (F_n + F_{n+1}) / 2 .
  (qf_{n+1} - qf_n)``: the fluid sees its wall move linearly from ``qf_n`` to
  ``qf_{n+1}`` over the step (``qf`` the position of the mesh), with its
  forces at both ends, the trapezoidal rule of its own time integration;
* the work of the force the structure was given, ``W_in = (f0 + f1) / 2 .
  (q_{n+1} - q_n)`` (same trapezoidal rule, structure side);
* the energy the structure received, ``W_s = Delta E + D`` with
  ``E = mu (qdot^2 + omega^2 q^2) / 2`` and the damper dissipation
  ``D = h mu c (qdot_n^2 + qdot_{n+1}^2) / 2``.

``W_in - W_f`` is the energy the coupling scheme creates at the interface: of
first order in ``h`` for the zero-order hold (``-(F_{n+1} - F_n) Delta q / 2``
per step), of second order with a predictor, zero to the sub-iteration
tolerance in the strong mode. ``W_s - W_in`` is the structural integrator's
own quadrature error (``O(h^2)`` overall even for the exact integrator, which
integrates ``f q'`` exactly rather than by the trapezoidal rule), so
``W_s - W_f`` is the total energy error of the coupled discretisation.

Normalisation (:func:`interface_energy`). The errors are reported relative to
the *gross* work exchanged at the interface, ``G = sum_steps sum_modes
|Delta W_f|`` (the energy that went through the interface in either
direction), not to the net fluid work ``sum_modes |W_f|``: near neutral
stability (flutter) the fluid puts in per cycle as much as it takes out, the
net work goes to zero and a ratio to it blows up (293 % was seen at a flutter
point) although the scheme's error is as small as anywhere else. ``G`` grows
like the number of cycles times the cycle's energy exchange whatever the
sign of the net work, so ``|W_in - W_f| / G`` is the fraction of the
exchanged energy that the scheme created; it is bounded by the scheme's
per-step error (``O(h)`` for the hold, ``O(h^2)`` with a predictor). The
ratio to the peak structural energy is reported beside it.

Ends of a run
-------------
A displacement beyond ``max_displacement`` raises :class:`AmplitudeLimitReached`
before the mesh moves; a mesh check failure raises
:class:`~fsi_core.deform.MeshInvertedError` (with ``step``); a flow blow-up
raises :class:`~fsi_core.cfd.DivergenceError` - all with the accepted state
left at the last good step, for the caller to classify.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..config import ConfigError
from ..structure.integrators import make_integrator
from ..structure.modal import ModalModel
from .schemes import History, make_accelerator, make_predictor
from .settings import CouplingSettings

__all__ = [
    "CouplingDriver",
    "AmplitudeLimitReached",
    "SubiterationError",
    "COST_KEYS",
    "interface_energy",
]

log = logging.getLogger(__name__)

#: Components of the per-step cost accounting [s].
COST_KEYS = ("cfd", "interpolation", "structure", "mesh", "check", "subiteration_state")


def interface_energy(histories: dict) -> dict:
    """Energy balance of a coupled run, normalised so it stays meaningful at neutral stability.

    Parameters
    ----------
    histories : dict
        :meth:`CouplingDriver.histories` (or a run record's histories): the
        cumulative ``work_fluid``, ``work_input``, ``work_structure`` and
        ``energy_structure`` per accepted step and mode.

    Returns
    -------
    dict
        ``work_fluid``, ``work_input``, ``work_structure`` (final, per mode),
        ``interface_error = W_in - W_f`` and ``total_error = W_s - W_f`` (per
        mode), ``gross_work`` ``G`` (module docstring), ``peak_energy`` (the
        largest total structural energy of the run), the errors relative to
        ``G`` (``relative_interface_error``, ``relative_total_error``: the
        diagnostic) and to the peak energy, and, for comparison only,
        ``relative_interface_error_net`` (relative to ``sum |W_f|``, the old
        normalisation, which diverges where the net fluid work vanishes).
    """
    for k in ("work_fluid", "work_input", "work_structure"):
        if k not in histories:
            raise ConfigError(f"histories: no {k!r} (needs a coupled run's energy bookkeeping)")
    wf = np.atleast_2d(np.asarray(histories["work_fluid"], dtype=float))
    wi = np.atleast_2d(np.asarray(histories["work_input"], dtype=float))
    ws = np.atleast_2d(np.asarray(histories["work_structure"], dtype=float))
    inter, total = wi[-1] - wf[-1], ws[-1] - wf[-1]
    gross = float(np.abs(np.diff(wf, axis=0)).sum()) if wf.shape[0] > 1 else 0.0
    es = histories.get("energy_structure")
    peak = float(np.max(np.sum(np.atleast_2d(es), axis=1))) if es is not None and len(es) else 0.0
    net = float(np.abs(wf[-1]).sum())

    def rel(x, den):
        return float(np.abs(x).sum()) / den if den > 0 else float("nan")

    return {
        "work_fluid": wf[-1].tolist(),
        "work_input": wi[-1].tolist(),
        "work_structure": ws[-1].tolist(),
        "interface_error": inter.tolist(),
        "total_error": total.tolist(),
        "gross_work": gross,
        "peak_energy": peak,
        "relative_interface_error": rel(inter, gross),
        "relative_total_error": rel(total, gross),
        "interface_error_over_peak_energy": rel(inter, peak),
        "relative_interface_error_net": rel(inter, net),
        "note": "interface_error = work the structure was given minus work of the fluid "
        "(created by the coupling scheme); total_error adds the structural integrator's "
        "quadrature error; relative_* divide by the gross work exchanged at the interface "
        "(sum over steps and modes of |Delta W_fluid|), which does not vanish at neutral "
        "stability; relative_interface_error_net divides by the net fluid work (old "
        "normalisation, diverges at flutter)",
    }


class AmplitudeLimitReached(RuntimeError):
    """The structure's displacement passed the configured limit.

    A divergent result when the response grew past what its release alone can
    reach: ``release_envelope`` (the largest wall displacement of the undamped
    release, :meth:`CouplingDriver.release_envelope`) below the limit. When the
    envelope itself reaches the limit (``within_release_envelope``), the run says
    nothing about stability: the release was too large for the limit.
    """

    def __init__(self, step: int, amplitude: float, limit: float, q, release_envelope=None):
        self.step, self.amplitude, self.limit = int(step), float(amplitude), float(limit)
        self.q = np.asarray(q, dtype=float).copy()
        self.release_envelope = None if release_envelope is None else float(release_envelope)
        self.within_release_envelope = bool(
            self.release_envelope is not None and self.release_envelope >= self.limit
        )
        head = (
            f"displacement amplitude limit reached at step {step}: max wall displacement "
            f"{amplitude:.4g} m > max_displacement = {limit:.4g} m (q = "
            f"{np.array2string(self.q, precision=4)})"
        )
        if self.within_release_envelope:
            tail = (
                f"; the release alone reaches the limit (its undamped envelope is "
                f"{self.release_envelope:.4g} m >= {limit:.4g} m), so this is no stability "
                "verdict: lower the release (run.release_eta, run.qdot0 or run.q0) or raise "
                "run.max_displacement"
            )
        else:
            env = "" if self.release_envelope is None else (
                f" beyond its release envelope of {self.release_envelope:.4g} m"
            )
            tail = f"; the structure is diverging{env} - the run stops before the mesh inverts"
        super().__init__(head + tail)


class SubiterationError(RuntimeError):
    """The strongly coupled step did not converge and ``on_nonconvergence = "fail"``."""


class CouplingDriver:
    """Time loop of the coupled system (see the module docstring).

    Parameters
    ----------
    fluid : FluidPartner
    model : ModalModel
        The structure (frequencies, damping, generalized masses).
    settings : CouplingSettings
    dt : float
        Physical time step [s].
    max_displacement : float, optional
        Amplitude limit [m] on ``fluid.max_displacement(q)``.
    """

    def __init__(
        self,
        fluid,
        model: ModalModel,
        settings: CouplingSettings | None = None,
        *,
        dt: float,
        max_displacement: float | None = None,
    ):
        self.fluid = fluid
        self.model = model
        self.settings = settings or CouplingSettings()
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt = {dt!r}: the physical time step must be > 0")
        self.dt = float(dt)
        self.max_displacement = max_displacement
        s = self.settings
        self.integrator = make_integrator(s.integrator, model)
        self.predictor = make_predictor(s.predictor)
        self.accelerator = make_accelerator(
            s.accelerator,
            omega=s.omega,
            omega_max=s.omega_max,
            reuse=s.reuse,
            filter_tol=s.filter_tol,
        )
        m = model.n_modes
        if getattr(fluid, "n_modes", m) != m:
            raise ConfigError(f"fluid partner has {fluid.n_modes} modes, the model {m}")
        self.m = m
        self.mu = np.asarray(model.generalized_masses, dtype=float)
        self.k = np.asarray(model.stiffness, dtype=float)
        self.c = np.asarray(model.damping, dtype=float)
        self.n = 0
        self.t = 0.0
        self.q = np.zeros(m)
        self.qdot = np.zeros(m)
        self.q_fluid = np.zeros(m)
        self.loads = None
        self.hist = History()
        self.work_fluid = np.zeros(m)
        self.work_input = np.zeros(m)
        self.work_structure = np.zeros(m)
        self.f_scale = 0.0
        self.n_unconverged = 0
        self.rec: dict[str, list] = {}
        self.released = False

    # ------------------------------------------------------------------ bookkeeping
    def energy(self, q, qdot) -> np.ndarray:
        """Structural energy per mode, ``mu (qdot^2 + omega^2 q^2) / 2``."""
        return 0.5 * self.mu * (qdot * qdot + self.k * q * q)

    def _record(self, info: dict) -> None:
        L = self.loads
        row = {
            "t": self.t,
            "q": self.q.copy(),
            "qdot": self.qdot.copy(),
            "gaf": L.gaf.copy(),
            "force": L.force.copy(),
            "moment": L.moment.copy(),
            "monitor_displacement": self.fluid.monitor(self.q),
            "q_fluid": self.q_fluid.copy(),
            "energy_structure": self.energy(self.q, self.qdot),
            "work_fluid": self.work_fluid.copy(),
            "work_input": self.work_input.copy(),
            "work_structure": self.work_structure.copy(),
        }
        for k in ("inner_iterations", "inner_drop", "subiterations", "coupling_residual"):
            row[k] = float(info.get(k, 0.0))
        for k in COST_KEYS:
            row[f"cost_{k}"] = float(info.get(k, 0.0))
        for k, v in row.items():
            self.rec.setdefault(k, []).append(v)

    def histories(self) -> dict:
        """Recorded histories as arrays (first axis: accepted time levels)."""
        return {k: np.asarray(v, dtype=float) for k, v in self.rec.items()}

    def _check_amplitude(self, q, step) -> None:
        if self.max_displacement is None:
            return
        amp = self.fluid.max_displacement(q)
        if not np.isfinite(amp) or amp > self.max_displacement:
            raise AmplitudeLimitReached(
                step, amp, self.max_displacement, q, release_envelope=self.release_envelope()
            )

    def release_envelope(self) -> float | None:
        """Largest wall displacement [m] the release alone can reach (undamped, no loads).

        Mode ``i`` released at ``(q0_i, qdot0_i)`` swings with the amplitude
        ``A_i = sqrt(q0_i^2 + (qdot0_i / omega_i)^2)``; with incommensurate
        frequencies the modes' phases cover every combination, and the largest
        displacement norm of ``sum_i c_i A_i phi_i`` over ``c`` in ``[-1, 1]^m`` (a
        convex function) lies at a vertex: the maximum over the ``2^m`` sign patterns
        (the sum of the single-mode maxima, an upper bound, beyond 12 modes); infinite
        when a rigid-body mode is released moving. ``None`` before the release.
        """
        rec = self.rec
        if not rec.get("q"):
            return None
        q0 = np.asarray(rec["q"][0], dtype=float)
        v0 = np.asarray(rec["qdot"][0], dtype=float)
        w = np.asarray(self.model.omega, dtype=float)
        amp = np.hypot(q0, np.divide(v0, w, out=np.zeros_like(v0), where=w > 0))
        # a rigid-body mode (omega = 0) stays at its start, or drifts without bound if moving
        amp = np.where(w > 0, amp, np.where(v0 != 0.0, np.inf, np.abs(q0)))
        live = np.flatnonzero(amp > 0)
        if live.size == 0:
            return 0.0
        if not np.all(np.isfinite(amp[live])):
            return float("inf")
        if live.size > 12:
            return float(sum(self.fluid.max_displacement(np.where(np.arange(self.m) == i, amp, 0.0))
                             for i in live))
        best = 0.0
        for k in range(2 ** (live.size - 1)):  # +-c give the same norm: fix the first sign
            c = np.zeros(self.m)
            c[live] = amp[live] * np.array([1.0] + [-1.0 if (k >> j) & 1 else 1.0
                                                    for j in range(live.size - 1)])
            best = max(best, float(self.fluid.max_displacement(c)))
        return best

    def _accept(self, q1, v1, qf1, loads1, info, *, f1=None, structure: bool = True) -> None:
        F0, F1 = self.loads.gaf, loads1.gaf
        # work of the fluid on the interface motion (trapezoid, linear motion over the step)
        self.work_fluid += 0.5 * (F0 + F1) * (qf1 - self.q_fluid)
        if structure:
            self.work_input += 0.5 * (F0 + f1) * (q1 - self.q)
            dE = self.energy(q1, v1) - self.energy(self.q, self.qdot)
            diss = 0.5 * self.dt * self.mu * self.c * (self.qdot**2 + v1**2)
            self.work_structure += dE + diss
        self.q, self.qdot, self.q_fluid = (
            np.array(q1, float),
            np.array(v1, float),
            np.array(qf1, float),
        )
        self.loads = loads1
        self.t += self.dt
        self.n += 1
        self.f_scale = max(self.f_scale, float(np.linalg.norm(F1)))
        self.hist.push(self.t, self.q, self.qdot, F1)
        info["interpolation"] = info.get("interpolation", 0.0) + loads1.wall_s
        self._record(info)

    # ------------------------------------------------------------------ start
    def release(self, q0=None, qdot0=None, *, t0: float = 0.0) -> None:
        """Start the coupled march at ``t0`` from ``(q0, qdot0)`` (the fluid must sit at ``q0``).

        The loads ``F_0`` of the current fluid state are the first sample.
        """
        self.q = np.zeros(self.m) if q0 is None else np.array(q0, dtype=float).reshape(self.m)
        self.qdot = (
            np.zeros(self.m) if qdot0 is None else np.array(qdot0, dtype=float).reshape(self.m)
        )
        self.q_fluid = self.q.copy()
        self.t = float(t0)
        self.n = 0
        self.loads = self.fluid.loads()
        self.f_scale = float(np.linalg.norm(self.loads.gaf))
        self.hist = History()
        self.hist.push(self.t, self.q, self.qdot, self.loads.gaf)
        self.rec = {}
        self.work_fluid[:] = 0.0
        self.work_input[:] = 0.0
        self.work_structure[:] = 0.0
        self.released = True
        self._record({"interpolation": self.loads.wall_s})

    # ------------------------------------------------------------------ steps
    def _timed_integrate(self, f1, info):
        t0 = time.perf_counter()
        q1, v1 = self.integrator.step(self.q, self.qdot, self.dt, self.loads.gaf, f1)
        info["structure"] = info.get("structure", 0.0) + time.perf_counter() - t0
        return np.asarray(q1, float), np.asarray(v1, float)

    @staticmethod
    def _merge(info, adv):
        for k in ("cfd", "mesh", "check"):
            info[k] = info.get(k, 0.0) + adv.get(k, 0.0)
        info["inner_iterations"] = info.get("inner_iterations", 0) + adv.get("inner_iterations", 0)
        info["inner_drop"] = adv.get("inner_drop", 0.0)

    def step(self) -> dict:
        """One free-response step of the configured scheme; returns its info dict."""
        if not self.released:
            raise ConfigError("CouplingDriver.step: call release() first")
        s = self.settings
        t_next = self.t + self.dt
        step = self.n + 1
        info: dict = {"subiterations": 1}
        if s.scheme == "weak" and self.predictor.kind == "displacement":
            t0 = time.perf_counter()
            qp = self.predictor.displacement(t_next, self.hist)
            info["structure"] = time.perf_counter() - t0
            self._check_amplitude(qp, step)
            self._merge(info, self.fluid.advance(self.dt, qp))
            loads1 = self.fluid.loads()
            q1, v1 = self._timed_integrate(loads1.gaf, info)
            # the fluid has moved: the step is accepted, the limit acts on the next prediction
            self._accept(q1, v1, qp, loads1, info, f1=loads1.gaf)
            return info
        t0 = time.perf_counter()
        x = self.predictor.force(t_next, self.hist)
        info["structure"] = time.perf_counter() - t0
        if s.scheme == "weak":
            q1, v1 = self._timed_integrate(x, info)
            self._check_amplitude(q1, step)
            self._merge(info, self.fluid.advance(self.dt, q1))
            loads1 = self.fluid.loads()
            self._accept(q1, v1, q1, loads1, info, f1=x)
            return info
        # strong: fixed point of the end-of-step force
        t0 = time.perf_counter()
        snap = self.fluid.snapshot()
        info["subiteration_state"] = time.perf_counter() - t0
        self.accelerator.start_step()
        converged = False
        res = np.inf
        advanced = False
        try:
            for k in range(s.max_subiterations):
                q1, v1 = self._timed_integrate(x, info)
                self._check_amplitude(q1, step)
                if advanced:
                    t0 = time.perf_counter()
                    self.fluid.restore(snap)
                    advanced = False
                    info["subiteration_state"] += time.perf_counter() - t0
                advanced = True
                self._merge(info, self.fluid.advance(self.dt, q1))
                loads1 = self.fluid.loads()
                info["interpolation"] = info.get("interpolation", 0.0) + loads1.wall_s
                hx = loads1.gaf
                scale = max(self.f_scale, float(np.linalg.norm(hx)))
                res = float(np.linalg.norm(hx - x)) / scale if scale > 0 else 0.0
                info["subiterations"] = k + 1
                if res <= s.tolerance:
                    converged = True
                    break
                t0 = time.perf_counter()
                x = self.accelerator.update(x, hx)
                info["structure"] += time.perf_counter() - t0
        except BaseException:
            if advanced:  # leave the fluid at the last accepted state for the caller
                self.fluid.restore(snap)
            raise
        self.accelerator.end_step()
        info["coupling_residual"] = res
        if not converged:
            self.n_unconverged += 1
            msg = (
                f"strong coupling: step {step} did not converge in {s.max_subiterations} "
                f"sub-iterations (relative force residual {res:.3e} > {s.tolerance:g})"
            )
            if s.on_nonconvergence == "fail":
                raise SubiterationError(msg)
            log.warning(msg)
        # the loads were booked per sub-iteration above; _accept adds only the last again
        info["interpolation"] -= loads1.wall_s
        self._accept(q1, v1, q1, loads1, info, f1=x)
        return info

    def step_prescribed(self, q1, qdot1) -> dict:
        """One forced-motion step: the interface moves to the prescribed ``q1`` (no structure)."""
        if not self.released:
            raise ConfigError("CouplingDriver.step_prescribed: call release() first")
        q1 = np.asarray(q1, dtype=float).reshape(self.m)
        info: dict = {"subiterations": 1}
        self._check_amplitude(q1, self.n + 1)
        self._merge(info, self.fluid.advance(self.dt, q1))
        loads1 = self.fluid.loads()
        self._accept(q1, qdot1, q1, loads1, info, structure=False)
        return info

    def step_frozen(self) -> dict:
        """One step with the structure held (rigid run): the mesh does not move."""
        if not self.released:
            raise ConfigError("CouplingDriver.step_frozen: call release() first")
        info: dict = {"subiterations": 1}
        self._merge(info, self.fluid.advance(self.dt, None))
        loads1 = self.fluid.loads()
        self._accept(self.q, self.qdot, self.q, loads1, info, structure=False)
        return info

    # ------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict:
        """Everything the loop needs to continue bit-identically (plus the fluid's checkpoint)."""
        d = {
            "n": np.array(self.n),
            "t": np.array(self.t),
            "q": self.q,
            "qdot": self.qdot,
            "q_fluid": self.q_fluid,
            "gaf": self.loads.gaf,
            "force": self.loads.force,
            "moment": self.loads.moment,
            "work_fluid": self.work_fluid,
            "work_input": self.work_input,
            "work_structure": self.work_structure,
            "f_scale": np.array(self.f_scale),
            "n_unconverged": np.array(self.n_unconverged),
        }
        for k, v in self.hist.state_dict().items():
            d[f"hist_{k}"] = v
        for k, v in self.accelerator.state_dict().items():
            d[f"acc_{k}"] = v
        for k, v in self.histories().items():
            d[f"rec_{k}"] = v
        return d

    def load_state(self, d: dict) -> None:
        from .partners import Loads

        self.n = int(d["n"])
        self.t = float(d["t"])
        self.q, self.qdot, self.q_fluid = (
            np.array(d[k], dtype=float) for k in ("q", "qdot", "q_fluid")
        )
        self.loads = Loads(np.array(d["gaf"]), np.array(d["force"]), np.array(d["moment"]))
        self.work_fluid = np.array(d["work_fluid"], dtype=float)
        self.work_structure = np.array(d["work_structure"], dtype=float)
        self.work_input = np.array(d["work_input"], dtype=float)
        self.f_scale = float(d["f_scale"])
        self.n_unconverged = int(d["n_unconverged"])
        self.hist = History()
        self.hist.load_state({k[5:]: v for k, v in d.items() if k.startswith("hist_")})
        self.accelerator.load_state({k[4:]: v for k, v in d.items() if k.startswith("acc_")})
        self.rec = {k[4:]: list(np.asarray(v)) for k, v in d.items() if k.startswith("rec_")}
        self.released = True
