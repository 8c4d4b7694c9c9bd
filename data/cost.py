"""Run-cost estimates from measured per-step cost, machine load, and budget sizing.

A full-solver run of the coupled procedure (the design notes, "Run procedure") costs a fixed
part - set-up, steady start, frozen steps - plus a part proportional to its released
steps::

    wall(n) = a + b n                                                       (1)

``b`` is the median CFD + coupling time of one released step that the run records
measured themselves (``summary["cost"]``: ``median_s_per_step["cfd"]`` plus
``coupling_s_per_step``, :meth:`fsi_core.coupling.run.CoupledSimulation.cost_summary`),
and ``a = wall_s - n b`` (:class:`RunCost`). Those figures were taken on the machine
that made the runs, under whatever load it had then; :func:`machine_load` measures
what competes for the cores *now*, and :func:`load_factor` turns it into the expected
slow-down of ``W`` more single-threaded runs under fair time-sharing.

:func:`size_runs` then picks the longest run (released steps) such that
``ceil(n_runs / workers)`` rounds fit the time left, and never returns a length it has
estimated will not fit: below the shortest judgeable length it says so (``fits`` False)
and the caller shortens the work (fewer runs) or skips it, with the reason.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from fsi_core.config import ConfigError

__all__ = [
    "RunCost",
    "MachineLoad",
    "machine_load",
    "load_factor",
    "min_judgeable_steps",
    "size_runs",
    "Sizing",
    "SOFTENING",
    "DURATION_QUANTUM",
]

#: Step of a sized run length, in time steps (0.25 s at dt = 0.005 s).
DURATION_QUANTUM = 50

#: Lowest response frequency assumed, as a fraction of the lowest structural one (the flow's
#: aerodynamic stiffness may soften a mode; the coarse fairing runs showed +12 % at 90 deg,
#: so 10 % softening is a bound with room, not a fit).
SOFTENING = 0.9


class CostError(ConfigError):
    """The records carry no timing from which a run's cost can be estimated."""


@dataclass(frozen=True)
class RunCost:
    """Wall time of one full-solver run against its released steps, Eq. (1): ``a + b n``.

    Attributes
    ----------
    fixed_s : float
        ``a``: set-up, steady start and frozen steps [s] (median over the records).
    per_step_s : float
        ``b``: CFD + coupling seconds per released step (median over the records).
    n_records : int
        Records the medians were taken over.
    """

    fixed_s: float
    per_step_s: float
    n_records: int

    def __post_init__(self):
        for name in ("fixed_s", "per_step_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"RunCost.{name} = {v!r}: must be a finite number >= 0")
        if not self.per_step_s > 0:
            raise ConfigError(f"RunCost.per_step_s = {self.per_step_s!r}: must be > 0")

    @classmethod
    def from_records(cls, records) -> "RunCost":
        """Medians of ``a`` and ``b`` over run records (``.summary``, ``.config``).

        A record without per-step figures charges its whole wall time to its steps
        (``a = 0``, ``b = wall / n``: conservative for the released part). A record that
        kept its CPU time (``summary["cpu_s"]``) and ran slower than that - it shared the
        cores - is brought back to an unshared machine: both parts are scaled by
        ``min(1, cpu_s / wall_s)`` (exact for a single-threaded run; a multi-threaded run
        has ``cpu_s > wall_s`` and is left as measured), so that :func:`load_factor`
        does not count the load of the past on top of today's. Records
        without a wall time or without released steps are skipped; if none is left
        :class:`CostError` is raised (nothing to budget from).
        """
        a, b = [], []
        for r in records:
            s = r.summary or {}
            n = int((r.config.get("run") or {}).get("n_steps", 0))
            wall = s.get("wall_s")
            if not wall or n <= 0:
                continue
            c = s.get("cost") or {}
            per = c.get("median_s_per_step") or {}
            if "cfd" in per:
                step = float(per["cfd"]) + float(c.get("coupling_s_per_step", 0.0))
                fixed = max(float(wall) - n * step, 0.0)
            else:
                step, fixed = float(wall) / n, 0.0
            cpu = s.get("cpu_s")
            share = min(1.0, float(cpu) / float(wall)) if cpu and cpu > 0 else 1.0
            a.append(fixed * share)
            b.append(step * share)
        if not b:
            raise CostError(
                "the run records carry no timing (summary wall_s and run.n_steps): the cost "
                "of a full-solver run cannot be estimated"
            )
        return cls(float(np.median(a)), float(np.median(b)), len(b))

    def seconds(self, n_steps: int) -> float:
        """Eq. (1) for ``n_steps`` released steps."""
        return self.fixed_s + self.per_step_s * int(n_steps)

    def scaled(self, factor: float) -> "RunCost":
        """The same runs on a machine ``factor`` times slower (e.g. shared with other jobs)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ConfigError(f"RunCost.scaled: factor = {factor!r}: must be > 0")
        return RunCost(self.fixed_s * factor, self.per_step_s * factor, self.n_records)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class MachineLoad:
    """What competes for the cores, measured over a short window.

    Attributes
    ----------
    cores : int
        Online CPUs.
    busy_fraction : float
        Fraction of CPU time not idle (nor waiting for I/O) over the window, from
        ``/proc/stat`` (all CPUs together), NaN where it is not available.
    running : int
        Runnable processes (``/proc/loadavg`` 4th field, numerator) minus the reading
        process itself; -1 where not available.
    load_1min : float
        The 1-minute load average (kept for the record: it lags by a minute and counts
        processes waiting on I/O, so it is not used alone).
    busy_cores : float
        ``max(busy_fraction * cores, running)``: the cores already taken. Both views are
        instantaneous: a short burst of work shows in the busy fraction, a crowd of
        runnable threads in the run queue; the larger is what new work competes with.
    window_s : float
    """

    cores: int
    busy_fraction: float
    running: int
    load_1min: float
    busy_cores: float
    window_s: float

    def to_dict(self) -> dict:
        d = asdict(self)
        if not math.isfinite(d["busy_fraction"]):
            d["busy_fraction"] = None
        return d


def _cpu_times():
    """``(busy, total)`` jiffies of all CPUs from ``/proc/stat``'s first line, or None."""
    try:
        with open("/proc/stat") as fh:
            parts = fh.readline().split()
    except OSError:
        return None
    if not parts or parts[0] != "cpu":
        return None
    v = [int(x) for x in parts[1:]]
    # user nice system idle iowait irq softirq steal (guest time is inside user)
    idle = v[3] + (v[4] if len(v) > 4 else 0)
    total = sum(v[:8])
    return total - idle, total


def _running() -> int:
    try:
        with open("/proc/loadavg") as fh:
            field = fh.read().split()[3]
        return max(int(field.split("/")[0]) - 1, 0)
    except (OSError, IndexError, ValueError):
        return -1


def machine_load(window_s: float = 0.5) -> MachineLoad:
    """Measure the machine's load over ``window_s`` seconds (see :class:`MachineLoad`)."""
    if not (math.isfinite(window_s) and 0 < window_s <= 10):
        raise ConfigError(f"machine_load: window_s = {window_s!r}: must lie in (0, 10] s")
    cores = os.cpu_count() or 1
    a = _cpu_times()
    run_a = _running()
    time.sleep(window_s)
    b = _cpu_times()
    run_b = _running()
    if a is None or b is None or b[1] <= a[1]:
        busy = math.nan
    else:
        busy = min(max((b[0] - a[0]) / (b[1] - a[1]), 0.0), 1.0)
    running = max(run_a, run_b)
    try:
        la = os.getloadavg()[0]
    except OSError:
        la = math.nan
    cands = [x for x in (busy * cores if math.isfinite(busy) else None, running) if x is not None]
    cands = [x for x in cands if x >= 0]
    if not cands:  # nothing measurable: fall back to the load average
        cands = [la if math.isfinite(la) else 0.0]
    return MachineLoad(
        cores=int(cores),
        busy_fraction=float(busy),
        running=int(running),
        load_1min=float(la),
        busy_cores=float(max(cands)),
        window_s=float(window_s),
    )


def load_factor(busy_cores: float, workers: int, cores: int) -> float:
    """Expected slow-down of ``workers`` single-threaded runs on ``cores`` cores of which
    ``busy_cores`` are taken: ``max(1, (busy + workers) / cores)`` (fair time-sharing)."""
    if not (math.isfinite(busy_cores) and busy_cores >= 0):
        raise ConfigError(f"load_factor: busy_cores = {busy_cores!r}: must be >= 0")
    if int(workers) < 1 or int(cores) < 1:
        raise ConfigError(f"load_factor: workers = {workers!r}, cores = {cores!r}: must be >= 1")
    return max(1.0, (float(busy_cores) + int(workers)) / int(cores))


def min_judgeable_steps(record, dt: float, quantum: int = DURATION_QUANTUM) -> int:
    """Shortest record (released steps, a multiple of ``quantum``) in which the decay analysis
    can judge the lowest mode.

    :func:`fsi_core.analysis.decay_rate` refuses a window shorter than ``min_cycles + 2``
    periods of the response frequency (one period goes to the running mean, about one to the
    per-cycle fits), and the window starts after ``transient_fraction`` of the record. The
    response frequency is taken as :data:`SOFTENING` times the lowest structural frequency::

        n >= (min_cycles + 2) / (SOFTENING f_1 (1 - transient_fraction) dt)
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"min_judgeable_steps: dt = {dt!r}: must be > 0")
    an = record.config.get("analysis") or {}
    frac = float(an.get("transient_fraction", 0.25))
    cycles = float(an.get("min_cycles", 3)) + 2.0
    freqs = (record.summary or {}).get("mode_frequencies_hz")
    if not freqs:
        raise CostError("min_judgeable_steps: the record has no mode_frequencies_hz")
    f_low = SOFTENING * float(np.min(freqs))
    n = cycles / (f_low * (1.0 - frac)) / dt
    return int(math.ceil(n / quantum) * quantum)


@dataclass(frozen=True)
class Sizing:
    """Outcome of :func:`size_runs`.

    Attributes
    ----------
    n_runs : int
        Runs that fit (at most the number asked for; 0 when none fits).
    n_steps : int
        Released steps per run.
    estimate_s : float
        Estimated wall time of those runs (``ceil(n_runs / workers)`` rounds).
    fits : bool
        All the runs asked for fit at a judgeable length.
    reason : str
        What was shortened, reduced or skipped, and why (empty when nothing was).
    """

    n_runs: int
    n_steps: int
    estimate_s: float
    fits: bool
    reason: str

    def to_dict(self) -> dict:
        return asdict(self)


def size_runs(
    n_runs: int,
    workers: int,
    time_left_s: float,
    cost: RunCost,
    *,
    full_steps: int,
    min_steps: int,
    quantum: int = DURATION_QUANTUM,
) -> Sizing:
    """Length and number of full-solver runs that fit ``time_left_s``.

    The longest ``n`` (a multiple of ``quantum``, at most ``full_steps``) such that
    ``ceil(n_runs / workers)`` rounds of ``cost.seconds(n)`` fit. When even ``min_steps``
    does not fit all the runs, the number of runs is reduced (whole rounds dropped) until
    the runs of ``min_steps`` fit; when not even one round fits, no run is started
    (``n_runs = 0``). The work is never sized to an estimate over ``time_left_s``.
    """
    n_runs, workers = int(n_runs), max(1, int(workers))
    if n_runs < 0 or full_steps < 1 or min_steps < 1:
        raise ConfigError(
            f"size_runs: n_runs = {n_runs!r}, full_steps = {full_steps!r}, min_steps = "
            f"{min_steps!r}: need n_runs >= 0 and positive lengths"
        )
    if n_runs == 0:
        return Sizing(0, int(full_steps), 0.0, True, "")
    left = max(float(time_left_s), 0.0)
    rounds = math.ceil(n_runs / workers)
    per_run = left / rounds
    n = int(math.floor((per_run - cost.fixed_s) / cost.per_step_s / quantum) * quantum)
    n = min(n, int(full_steps))
    if n >= min_steps:
        reason = (
            ""
            if n >= full_steps
            else f"shortened to {n} released steps (the training runs' {full_steps} do not fit)"
        )
        return Sizing(n_runs, n, rounds * cost.seconds(n), True, reason)
    one = cost.seconds(min_steps)
    fit_rounds = int(left // one) if one > 0 else 0
    k = min(n_runs, fit_rounds * workers)
    if k == 0:
        return Sizing(
            0,
            int(min_steps),
            0.0,
            False,
            f"skipped: one run of the shortest judgeable length ({min_steps} steps) needs "
            f"~{one / 60:.1f} min, {left / 60:.1f} min left",
        )
    return Sizing(
        k,
        int(min_steps),
        math.ceil(k / workers) * one,
        False,
        f"reduced to {k} of {n_runs} run(s) of {min_steps} steps (the shortest judgeable): "
        f"all {n_runs} need ~{rounds * one / 60:.1f} min, {left / 60:.1f} min left",
    )
