"""Verification along the time-varying descent: one coupled run whose far field follows the path.

The segment checks of :mod:`planner.verify` freeze the flight condition at one
point per segment. Along the real descent the Mach number, the dynamic
pressure and the flow angle change while the shell responds; this module runs
*one* coupled full-solver simulation whose far-field state follows the planned
trajectory (:meth:`fsi_core.cfd.FlowSolver.set_freestream` before every step;
the mesh stays fixed to the body, the flow angle turns through the far-field
velocity ``d = (cos a cos b, sin a cos b, sin b)``), from a lead-in above the
band to chute opening, at the plan's thickness factor.

Procedure (the full solver's, the design notes, "Run procedure"): steady start and
frozen steps at the path's first state, release with the training runs'
perturbation, then the coupled march with the far field updated each step to
the path's state at the step's end time ``t_{n+1}`` (weak coupling: one flow
step per structural step, so the far field is piecewise constant per step).

Growth along the path
---------------------
For each mode ``j`` the generalized coordinate is band-passed around the
mode's structural frequency ``f_j`` (+/- :data:`BAND`), its amplitude envelope
is the modulus of the analytic signal (Hilbert transform), and the *running
growth rate per cycle* is the local slope of the log-envelope over a window of
:data:`WINDOW_CYCLES` periods, times the period::

    delta_j(t) = T_j d ln A_j / dt  (least-squares slope over [t - W/2, t + W/2])

the paper's Eq. 23 (``delta = ln(x_n / x_0) / n``) applied locally; it is
positive where the response grows. The first period (filter transient) and a
half window at each end are not judged. Per segment of the band the median of
``delta_j`` over the segment's time is set beside the planner's predicted
score (the ROM's ``delta + k sigma``); the run *agrees with the plan* when, in
every flown segment it covered, a segment the plan calls stable shows a median
growth rate < 0 for every judged mode.

Cost: the run costs what a free response of the same number of steps costs
(:class:`data.cost.RunCost`); the path through the paper's band is about 160 s
of flight, ~32,000 steps at dt = 0.005 s, i.e. ~3 h of one core on the coarse
preset (0.33 s per step). A ``deadline`` stops the march at the last step that
fits, and the result states the part of the path covered.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from fsi_core.config import ConfigError

__all__ = [
    "DescentPath",
    "DescentRunResult",
    "descent_path",
    "run_descent",
    "running_growth",
    "compare_with_plan",
    "BAND",
    "WINDOW_CYCLES",
]

log = logging.getLogger(__name__)

#: Half-width of the band-pass around each mode's frequency, as a fraction of it (covers the
#: +/- 10 % aerodynamic shift of the frequency, data.cost.SOFTENING, with room).
BAND = 0.35
#: Window of the running log-envelope slope, in periods of the mode (2 periods: shorter than
#: the time the path spends in any segment of the coarse plans, long enough that the slope of
#: a steady oscillation with buffet is not dominated by one cycle).
WINDOW_CYCLES = 2.0


@dataclass
class DescentPath:
    """The far-field schedule of a descent run, sampled at the run's step.

    Attributes
    ----------
    t : ndarray (n,)
        Time since the release [s] (0 at the path's start).
    t_flight : ndarray (n,)
        The trajectory's own time [s].
    mach, q_dyn, temperature, alpha_deg : ndarray (n,)
    region : ndarray (n,) of int
        0 before the band, s + 1 in segment s (planner.descent).
    tau : float
    chute_mach : float
    label : str
        Which plan the path belongs to (``"plan"``, or ``"no-measure path"``).
    """

    t: np.ndarray
    t_flight: np.ndarray
    mach: np.ndarray
    q_dyn: np.ndarray
    temperature: np.ndarray
    alpha_deg: np.ndarray
    region: np.ndarray
    tau: float
    chute_mach: float
    label: str = "plan"

    @property
    def n_steps(self) -> int:
        return int(self.t.size - 1)

    def head(self, n_steps: int) -> "DescentPath":
        """The first ``n_steps`` steps of the path."""
        k = int(n_steps) + 1
        return DescentPath(
            self.t[:k], self.t_flight[:k], self.mach[:k], self.q_dyn[:k],
            self.temperature[:k], self.alpha_deg[:k], self.region[:k], self.tau,
            self.chute_mach, self.label,
        )

    def describe(self) -> str:
        return (
            f"{self.label}: Mach {self.mach[0]:.3f} -> {self.mach[-1]:.3f}, q "
            f"{self.q_dyn.min():.0f}-{self.q_dyn.max():.0f} Pa, alpha "
            f"{sorted(set(np.round(self.alpha_deg, 3).tolist()))} deg, tau {self.tau:g}, "
            f"{self.t[-1]:.2f} s ({self.n_steps} steps)"
        )


def descent_path(planner, result, dt: float, *, lead_in_s: float, label: str = "plan"):
    """The path of ``result``'s plan from ``lead_in_s`` before the band to chute opening.

    Parameters
    ----------
    planner : RecoveryPlanner
    result : PlanResult
        A plan (its trajectory is flown again with the chute, :meth:`fly_plan`).
    dt : float
        The run's time step [s].
    lead_in_s : float
        Time flown before the band's first edge (so the growth rate is judgeable at the
        band's entry: a few periods of the lowest mode).
    """
    if result.plan is None:
        raise ConfigError(f"descent_path: the {result.method!r} result has no plan")
    if not (dt > 0 and lead_in_s >= 0):
        raise ConfigError(f"descent_path: dt = {dt!r}, lead_in_s = {lead_in_s!r}")
    traj = planner.fly_plan(result.plan, chute=True)
    entry = traj.first_crossing(0, -1)
    if entry is None:
        raise ConfigError("descent_path: the trajectory never enters the band")
    t0 = max(float(traj.t[0]), entry.t - float(lead_in_s))
    t1 = float(traj.t[-1])  # chute opening (or the end of the flown span)
    n = max(int(math.floor((t1 - t0) / dt + 1e-9)), 1)
    tf = t0 + dt * np.arange(n + 1)
    st = traj.state_at(tf)
    return DescentPath(
        t=tf - t0,
        t_flight=tf,
        mach=np.asarray(st["mach"], float),
        q_dyn=np.asarray(st["q_dyn"], float),
        temperature=np.asarray(st["temperature"], float),
        alpha_deg=np.asarray(st["alpha_deg"], float),
        region=np.asarray(st["region"], int),
        tau=float(result.plan.tau),
        chute_mach=float(result.plan.chute_mach),
        label=label,
    )


def descent_config(base_config: dict, path: DescentPath) -> dict:
    """The fairing config of a descent run: ``base_config`` (solver, mesh, structure,
    procedure of the training runs) at the path's first state, the plan's tau, a free
    response of the path's length, the mesh's wake refinement along every angle flown."""
    cfg = copy.deepcopy(base_config)
    cfg["flight"] = {
        "mach": float(path.mach[0]),
        "q_dyn": float(path.q_dyn[0]),
        "temperature": float(path.temperature[0]),
        "alpha_deg": float(path.alpha_deg[0]),
        "beta_deg": 0.0,
    }
    st = dict(cfg.get("structure") or {})
    st["tau"] = float(path.tau)
    cfg["structure"] = st
    mesh = dict(cfg.get("mesh") or {})
    mesh["wake_alpha_deg"] = sorted({float(a) for a in np.round(path.alpha_deg, 6)})
    cfg["mesh"] = mesh
    run = dict(cfg.get("run") or {})
    run.update(kind="free_response", n_steps=int(path.n_steps))
    cfg["run"] = run
    return cfg


@dataclass
class DescentRunResult:
    """Outcome of :func:`run_descent` (JSON-ready through :meth:`to_dict`)."""

    status: str
    reason: str
    wall_s: float
    setup_s: float
    n_steps_planned: int
    n_steps_done: int
    stopped_by: str
    covered: dict
    frequencies_hz: list
    growth: dict
    per_step_s: float
    path: dict = field(default_factory=dict)
    comparison: dict = field(default_factory=dict)

    @property
    def max_growth_rate_per_mode(self) -> list:
        return self.growth.get("max_growth_rate_per_mode", [])

    def to_dict(self) -> dict:
        return _json(asdict(self))


def _json(o):
    if isinstance(o, dict):
        return {str(k): _json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json(v) for v in o]
    if isinstance(o, np.ndarray):
        return _json(o.tolist())
    if isinstance(o, (float, np.floating)):
        v = float(o)
        return v if math.isfinite(v) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def running_growth(t, q, frequencies_hz, *, window_cycles: float = WINDOW_CYCLES, band=BAND):
    """Amplitude envelope and running growth rate per cycle of each mode (module docstring).

    Parameters
    ----------
    t : ndarray (n,)
        Uniform sample times [s].
    q : ndarray (n, m)
        Generalized coordinates.
    frequencies_hz : sequence of float (m,)

    Returns
    -------
    dict with ``t`` (n,), ``envelope`` (n, m), ``growth`` (n, m; NaN where not judged),
    ``judged`` (m,) bool, ``max_growth_rate_per_mode`` (m,; NaN for a mode with no judged
    sample) and ``window_cycles``.
    """
    from scipy.signal import firwin, hilbert, lfilter

    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[0] != t.size:
        raise ConfigError(f"running_growth: q has shape {q.shape}, t {t.shape}")
    n, m = q.shape
    f = np.asarray(frequencies_hz, dtype=float)
    if f.size != m or np.any(~(f > 0)):
        raise ConfigError(f"running_growth: frequencies_hz = {f.tolist()} for {m} modes")
    env = np.full((n, m), np.nan)
    growth = np.full((n, m), np.nan)
    if n < 8:
        return {"t": t, "envelope": env, "growth": growth, "judged": np.zeros(m, bool),
                "max_growth_rate_per_mode": np.full(m, np.nan), "window_cycles": window_cycles}
    dt = float(np.median(np.diff(t)))
    for j in range(m):
        x = q[:, j] - q[:, j].mean()
        period = 1.0 / f[j]
        ntap = int(2 * round(1.5 * period / dt)) + 1  # ~1.5 periods: resolves +/- BAND
        if ntap >= n or f[j] * (1 + band) >= 0.5 / dt:
            continue
        h = firwin(ntap, [f[j] * (1 - band), f[j] * (1 + band)], pass_zero=False, fs=1.0 / dt)
        # zero-phase: forward-backward FIR (the envelope's time is the signal's)
        y = lfilter(h, 1.0, lfilter(h, 1.0, x)[::-1])[::-1]
        a = np.abs(hilbert(y))
        env[:, j] = a
        w = max(int(round(window_cycles * period / dt)), 4)
        half = w // 2
        start = ntap  # filter transient at both ends
        stop = n - ntap
        with np.errstate(divide="ignore"):
            la = np.log(a)
        # running least-squares slope of ln A over [i - half, i + half]
        for i in range(start + half, stop - half):
            seg = la[i - half : i + half + 1]
            if not np.all(np.isfinite(seg)):
                continue
            tt = t[i - half : i + half + 1] - t[i]
            growth[i, j] = period * float(np.dot(tt, seg - seg.mean()) / np.dot(tt, tt))
    judged = np.any(np.isfinite(growth), axis=0)
    with np.errstate(invalid="ignore"):
        mx = np.array(
            [np.nanmax(growth[:, j]) if judged[j] else np.nan for j in range(m)], dtype=float
        )
    return {"t": t, "envelope": env, "growth": growth, "judged": judged,
            "max_growth_rate_per_mode": mx, "window_cycles": window_cycles}


def compare_with_plan(path: DescentPath, growth: dict, segments, *, modes=()) -> dict:
    """Median running growth per segment beside the planner's prediction (module docstring).

    Returns ``{"segments": [...], "agrees_with_plan": bool or None, "note": str}``; None
    when the run covered no flown segment with a judged growth rate.
    """
    g = np.asarray(growth["growth"])
    n = min(g.shape[0], path.region.size)
    g, region = g[:n], path.region[:n]
    m = g.shape[1]
    idx = list(modes) if len(modes) else list(range(m))
    rows, agree = [], []
    for seg in segments:
        s = int(seg["segment"])
        sel = region == s + 1
        if not sel.any():
            continue
        med = []
        for j in idx:
            v = g[sel, j]
            v = v[np.isfinite(v)]
            med.append(float(np.median(v)) if v.size else math.nan)
        flown = bool(seg.get("flown", False))
        stable = seg.get("stable_with_margin")
        row = {
            "segment": s,
            "mach_range": seg["mach_range"],
            "flown": flown,
            "predicted_score_worst": (
                max(seg["score"]) if seg.get("score") and np.all(np.isfinite(seg["score"]))
                else None
            ),
            "predicted_stable": stable,
            "median_growth_per_mode": med,
            "steps": int(sel.sum()),
        }
        if flown and stable is not None and np.all(np.isfinite(med)):
            ok = (not stable) or all(v < 0 for v in med)
            row["agrees"] = bool(ok)
            agree.append(ok)
        else:
            row["agrees"] = None
        rows.append(row)
    if agree:
        return {"segments": rows, "agrees_with_plan": bool(all(agree)), "note": ""}
    return {
        "segments": rows,
        "agrees_with_plan": None,
        "note": "the run covered no flown segment of the band with a judged growth rate",
    }


def run_descent(
    base_config: dict,
    path: DescentPath,
    *,
    deadline: float | None = None,
    max_steps: int | None = None,
    progress=None,
    threads: int | None = None,
    segments=None,
    modes=(),
) -> DescentRunResult:
    """Run the coupled descent along ``path`` (module docstring).

    Parameters
    ----------
    base_config : dict
        Fairing config sections shared with the training runs (solver, mesh, structure,
        interface, coupling, analysis, run procedure); flight, tau and length come from
        ``path`` (:func:`descent_config`).
    path : DescentPath
    deadline : float, optional
        ``time.time()`` by which the run must end: the march stops before a step whose
        measured cost would pass it (``stopped_by = "budget"``).
    max_steps : int, optional
        Steps at most (``stopped_by = "max_steps"``).
    progress : callable, optional
        ``progress(text)`` about every 10 % of the march (and at the stages).
    threads : int, optional
        Numba threads of the flow solver (``solver.threads``), e.g. 1 beside a sweep.
    segments : list of dict, optional
        The plan's ``PlanResult.segments``: the growth is then set beside the planner's
        prediction (:func:`compare_with_plan`, ``comparison``).
    modes : sequence of int
        Judged modes (default all).
    """
    from fsi_core.cases.fairing.case import FairingCase
    from fsi_core.cfd.gas import FreeStream
    from fsi_core.coupling.run import CoupledSimulation, load_case

    t_start = time.perf_counter()
    say = progress or (lambda text: None)
    cfg = descent_config(base_config, path)
    if threads:
        cfg.setdefault("solver", {})["threads"] = int(threads)
    case = FairingCase(cfg)
    sim = CoupledSimulation(case.mesh, case.model, load_case(case.case_config(show_progress=False)))
    gas = sim.solver.gas
    beta = 0.0
    freqs = [float(f) for f in case.model.frequencies_hz]
    say(f"descent run: {path.describe()}; mesh {case.mesh.n_cells} cells")
    sim.prepare(show=False)
    sim.release()
    setup_s = time.perf_counter() - t_start
    d = sim.driver
    total = path.n_steps if max_steps is None else min(path.n_steps, int(max_steps))
    stopped, status, reason = "end", "completed", ""
    step_s = []
    next_report = 0.1
    t_loop = time.perf_counter()
    try:
        while d.n < total:
            if deadline is not None and step_s:
                per = float(np.median(step_s[-20:]))
                if time.time() + per > deadline:
                    stopped = "budget"
                    break
            k = d.n + 1
            fs = FreeStream.from_flight(
                gas, float(path.mach[k]), float(path.q_dyn[k]), float(path.temperature[k]),
                float(path.alpha_deg[k]), beta,
            )
            sim.solver.set_freestream(fs)
            t0 = time.perf_counter()
            d.step()
            step_s.append(time.perf_counter() - t0)
            if d.n / max(total, 1) >= next_report:
                say(
                    f"descent run: step {d.n}/{total} (t {d.t:.2f} s, Mach {path.mach[k]:.3f}, "
                    f"q {path.q_dyn[k]:.0f} Pa, alpha {path.alpha_deg[k]:g} deg), "
                    f"{time.perf_counter() - t_loop:.0f} s"
                )
                next_report += 0.1
        if stopped == "end" and d.n < path.n_steps:
            stopped = "max_steps"
    except Exception as exc:  # noqa: BLE001 - a run that breaks is a result, as in run_coupled
        from fsi_core.deform import MeshInvertedError

        status = "mesh_inverted" if isinstance(exc, MeshInvertedError) else "failed"
        reason = f"{type(exc).__name__}: {exc}"
        stopped = status
        log.warning("descent run ended with %s", reason)
    h = d.histories() if d.released else {}
    nd = int(d.n)
    fs_end = sim.solver.freestream
    final_freestream = {"mach": float(fs_end.mach), "q_dyn": float(fs_end.q_dyn),
                        "alpha_deg": float(fs_end.alpha_deg)}
    covered = {
        "steps": nd,
        "t_s": float(path.t[nd]),
        "mach": [float(path.mach[0]), float(path.mach[nd])],
        "q_dyn": [float(path.q_dyn[: nd + 1].min()), float(path.q_dyn[: nd + 1].max())],
        "alpha_deg": sorted({float(a) for a in np.round(path.alpha_deg[: nd + 1], 6)}),
        "fraction_of_path": nd / max(path.n_steps, 1),
        "final_freestream": final_freestream,
    }
    if "q" in h and len(h["q"]) >= 8:
        gr = running_growth(np.asarray(h["t"]), np.asarray(h["q"]), freqs)
    else:
        gr = running_growth(np.zeros(0), np.zeros((0, len(freqs))), freqs)
    # decimate the series for the record (every ~period/8 of the highest mode, at most 2000)
    step = max(1, int(gr["t"].size // 2000))
    growth = {
        "t": gr["t"][::step],
        "envelope": gr["envelope"][::step],
        "growth": gr["growth"][::step],
        "judged": gr["judged"],
        "max_growth_rate_per_mode": gr["max_growth_rate_per_mode"],
        "window_cycles": gr["window_cycles"],
    }
    comparison = {}
    if segments is not None:
        comparison = compare_with_plan(path.head(nd), gr, segments, modes=modes)
    wall = time.perf_counter() - t_start
    say(
        f"descent run: {nd} of {path.n_steps} steps in {wall:.0f} s ({stopped}); max growth "
        "per cycle per mode "
        + ", ".join("-" if not np.isfinite(v) else f"{v:+.3f}" for v in gr["max_growth_rate_per_mode"])
    )
    return DescentRunResult(
        status=status,
        reason=reason,
        wall_s=wall,
        setup_s=setup_s,
        n_steps_planned=int(path.n_steps),
        n_steps_done=nd,
        stopped_by=stopped,
        covered=covered,
        frequencies_hz=freqs,
        growth=growth,
        per_step_s=float(np.median(step_s)) if step_s else math.nan,
        path={"label": path.label, "tau": path.tau, "chute_mach": path.chute_mach,
              "describe": path.describe()},
        comparison=comparison,
    )
