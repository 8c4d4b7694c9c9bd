"""Fault injection (issue 15): kill -9 the sweep coordinator or one of its workers mid-sweep,
damage a record, kill a coupled run mid-march - and after re-running, the results are bit for
bit those of an uninterrupted run.

The sweeps use a tiny deterministic runner (``test_data_runners:sleepy``: the closed-form-checked
oscillator of tests/test_data_runners.py after a short sleep, so that kills land mid-sweep);
the coupled run is the small 2-D cylinder of tests/test_coupling_loop.py."""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from data import Dataset, run_sweep
from fsi_core.coupling.record import RecordCorrupted

psutil = pytest.importorskip("psutil")

TESTS = Path(__file__).resolve().parent
N_RUNS = 8
#: seconds each run sleeps in the killed sweeps (so that a kill lands while runs are in flight;
#: set through the environment, so that the configs - and run ids - equal the reference's)
SLEEP_S = 0.5
#: environment variables read by :func:`logged`: where to note each run's start, how long to sleep
START_LOG = "FSI_TEST_START_LOG"
SLEEP_ENV = "FSI_TEST_SLEEP_S"


def logged(config):
    """The sweep runner of this module: notes its pid in START_LOG/<mach>.log, sleeps, and
    returns the oscillator of tests/test_data_runners.py (deterministic)."""
    from test_data_runners import oscillator

    folder = os.environ.get(START_LOG)
    if folder:
        with open(os.path.join(folder, f"{config['flight']['mach']}.log"), "a") as fh:
            fh.write(f"{os.getpid()}\n")
    time.sleep(float(os.environ.get(SLEEP_ENV, "0")))
    return oscillator(config)


def _starts(folder: Path) -> dict:
    return {p.stem: p.read_text().split() for p in folder.glob("*.log")}
#: summary entries that describe the execution (host, pid, attempt, time), not the run
VOLATILE_SUMMARY = ("wall_s", "worker")
#: index columns of the same kind
VOLATILE_COLUMNS = ["wall_s", "created", "code_version"]
#: seconds a worker may take to notice that its coordinator died (watcher polls every 0.5 s)
ORPHAN_GRACE_S = 10.0


def _spec(tmp_path: Path) -> Path:
    machs = [round(0.3 + 0.04 * i, 2) for i in range(N_RUNS)]
    p = tmp_path / "spec.toml"
    p.write_text(
        textwrap.dedent(
            f"""
            [sweep]
            name = "faults"
            runner = "test_fault_injection:logged"
            [base]
            run = {{ kind = "free_response", n_steps = 400 }}
            flight = {{ q_dyn = 600.0, temperature = 220.0 }}
            [grid]
            mach = {machs}
            """
        )
    )
    return p


def _env(**extra) -> dict:
    return {
        **os.environ,
        **extra,
        "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
        "FSI_PROGRESS": "0",
    }


def _start_sweep(spec: Path, ds: Path, **env) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "data.sweep", str(spec), "--dataset", str(ds),
           "--backend", "local", "--n-workers", "2", "--threads-per-worker", "1"]
    env = {SLEEP_ENV: str(SLEEP_S), **env}
    return subprocess.Popen(cmd, env=_env(**env), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _wait_for(cond, proc, what: str, timeout_s: float = 90.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended before {what}: {proc.stdout.read().decode()[-2000:]}")
        time.sleep(0.02)
    pytest.fail(f"timed out waiting for {what}")


def _n_records(ds: Path) -> int:
    d = ds / "runs"
    return len(list(d.glob("*.h5"))) if d.is_dir() else 0


def _workers(proc) -> list:
    try:
        return [c for c in psutil.Process(proc.pid).children() if c.is_running()]
    except psutil.NoSuchProcess:
        return []


def assert_same_dataset(a: Dataset, b: Dataset) -> None:
    """Same runs, same index rows, histories and summaries bit for bit (execution facts aside)."""
    fa = a.runs.drop(columns=VOLATILE_COLUMNS).sort_values("run_id").reset_index(drop=True)
    fb = b.runs.drop(columns=VOLATILE_COLUMNS).sort_values("run_id").reset_index(drop=True)
    assert list(fa["run_id"]) == list(fb["run_id"])
    import pandas as pd

    pd.testing.assert_frame_equal(fa, fb)
    for rid in fa["run_id"]:
        ra, rb = a.record(rid), b.record(rid)
        assert ra.status == rb.status and ra.config == rb.config
        assert ra.histories.keys() == rb.histories.keys()
        for k in ra.histories:
            assert ra.histories[k].tobytes() == rb.histories[k].tobytes(), (rid, k)
        sa = {k: v for k, v in ra.summary.items() if k not in VOLATILE_SUMMARY}
        sb = {k: v for k, v in rb.summary.items() if k not in VOLATILE_SUMMARY}
        assert sa == sb, rid


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted sweep (serial: the runner is deterministic, the backend must not matter)."""
    tmp = tmp_path_factory.mktemp("reference")
    sys.path.insert(0, str(TESTS))
    res = run_sweep(_spec(tmp), tmp / "ds", backend="serial")
    assert res.complete and res.counts == {"completed": N_RUNS}
    return res.dataset


def test_kill_9_of_the_coordinator_leaves_no_worker_and_resumes_bit_for_bit(tmp_path, reference):
    spec, ds = _spec(tmp_path), tmp_path / "ds"
    proc = _start_sweep(spec, ds)
    try:
        _wait_for(lambda: _n_records(ds) >= 2, proc, "two records")
        workers = _wait_for(lambda: _workers(proc), proc, "the workers")
        pids = [w.pid for w in workers]
        os.kill(proc.pid, signal.SIGKILL)  # the coordinator only, at whatever it was doing
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    # before: the workers finished their runs and then blocked forever (~365 MB each)
    gone, alive = psutil.wait_procs([psutil.Process(p) for p in pids if psutil.pid_exists(p)],
                                    timeout=ORPHAN_GRACE_S)
    for p in alive:
        p.kill()
    assert not alive, f"workers {[p.pid for p in alive]} outlived their coordinator"
    done = _n_records(ds)
    assert 2 <= done < N_RUNS, "the kill came after the sweep had finished"
    resumed = run_sweep(spec, ds, backend="serial")
    assert resumed.complete and resumed.n_skipped + resumed.n_executed == N_RUNS
    assert resumed.n_skipped >= 2
    assert_same_dataset(Dataset(ds), reference)


def test_kill_9_of_a_worker_costs_only_its_run_and_a_rerun_completes_bit_for_bit(
    tmp_path, reference
):
    spec, ds = _spec(tmp_path), tmp_path / "ds"
    log_dir = tmp_path / "starts"
    log_dir.mkdir()
    from data.schema import run_id_for
    from data.spec import SweepSpec

    id_of = {str(c["flight"]["mach"]): run_id_for(c) for c in SweepSpec.from_toml(spec).expand()}
    proc = _start_sweep(spec, ds, **{START_LOG: str(log_dir)})

    def busy_worker():
        # a worker with a run started and not yet recorded: killing it loses that run
        for mach, pids in _starts(log_dir).items():
            if len(pids) == 1 and not (ds / "runs" / f"{id_of[mach]}.h5").exists():
                return int(pids[0]), mach
        return None

    try:
        victim, victim_mach = _wait_for(busy_worker, proc, "a worker in the middle of a run")
        os.kill(victim, signal.SIGKILL)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, out.decode()[-2000:]  # one run failed
    dsd = Dataset(ds)
    counts = dsd.status_counts()
    assert counts == {"completed": N_RUNS - 1, "failed": 1}, counts
    failed = dsd.runs.query("status == 'failed'")
    assert failed["reason"].str.contains("worker process died").all()
    lost = [m for m in _starts(log_dir) if id_of[m] == failed["run_id"].iloc[0]]
    assert lost == [victim_mach] or (len(lost) == 1 and str(victim) in _starts(log_dir)[lost[0]])
    # before: the dead worker broke the whole pool, and the run in flight on the other worker
    # was thrown away and run again; now every other run started exactly once
    starts = _starts(log_dir)
    assert len(starts) == N_RUNS
    assert all(len(p) == 1 for m, p in starts.items()), starts
    again = run_sweep(spec, ds, backend="serial")  # retries the failed run
    assert again.complete and again.n_executed == 1
    assert_same_dataset(Dataset(ds), reference)


def test_a_damaged_record_is_detected_and_run_again(tmp_path, reference):
    spec, ds = _spec(tmp_path), tmp_path / "ds"
    run_sweep(spec, ds, backend="serial")
    rid = sorted(Dataset(ds).run_ids)[3]
    path = Dataset(ds).record_path(rid)
    data = bytearray(path.read_bytes())
    cut = int(0.6 * len(data))
    data[cut:] = bytes(len(data) - cut)  # the probe: last 40 % zeroed, size kept
    path.write_bytes(bytes(data))
    fresh = Dataset(ds)
    assert rid not in fresh.run_ids and rid in fresh.unreadable
    with pytest.raises(RecordCorrupted, match=rid):
        fresh.record(rid)
    again = run_sweep(spec, ds, backend="serial")
    assert again.n_executed == 1 and again.complete
    assert_same_dataset(Dataset(ds), reference)


# -- a coupled run killed mid-march and restarted from its checkpoint ------------------------

RUN_SCRIPT = """
import copy, sys, pickle
sys.path.insert(0, {tests!r})
from test_coupling_loop import _cyl_case, _viv_model
from fsi_core.coupling import run_coupled
from fsi_core.mesh import gmsh_cases
mesh = gmsh_cases.cylinder_2d(n_quarter=6, n_radial=5, first_cell=0.05, wake_size=1.0,
                              far_size=3.0, domain=(-6.0, 12.0, -6.0, 6.0))
case = _cyl_case(n_steps={n_steps}, qdot0=[0.2], checkpoint_every=2, directory={directory!r})
case["solver"]["time"]["inner_solver"] = {inner!r}
print("started", flush=True)
run_coupled(mesh, _viv_model(), case)
"""


# with Newton-Krylov the checkpoint carries the preconditioner factors and their refresh
# bookkeeping (before: writing one invalidated the preconditioner, which changed the run)
@pytest.mark.parametrize("inner", ["lusgs", "newton_krylov"])
def test_a_coupled_run_killed_mid_march_resumes_bit_identical(tmp_path, inner):
    from test_coupling_loop import _cyl_case, _viv_model

    def case(**run):
        c = _cyl_case(**run)
        c["solver"]["time"]["inner_solver"] = inner
        return c

    from fsi_core.coupling import run_coupled
    from fsi_core.coupling.run import CHECKPOINT_NAME
    from fsi_core.mesh import gmsh_cases

    n_steps = 8
    killed_dir = tmp_path / "killed"
    script = RUN_SCRIPT.format(tests=str(TESTS), n_steps=n_steps, directory=str(killed_dir),
                               inner=inner)
    proc = subprocess.Popen([sys.executable, "-c", script], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    ckpt = killed_dir / CHECKPOINT_NAME
    try:
        _wait_for(ckpt.exists, proc, "the first coupled checkpoint", timeout_s=240)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    mesh = gmsh_cases.cylinder_2d(n_quarter=6, n_radial=5, first_cell=0.05, wake_size=1.0,
                                  far_size=3.0, domain=(-6.0, 12.0, -6.0, 6.0))
    model = _viv_model()
    resumed = run_coupled(copy.deepcopy(mesh), model,
                          case(n_steps=n_steps, qdot0=[0.2], checkpoint_every=2,
                               directory=str(killed_dir)))
    assert resumed.status == "completed" and 2 <= resumed.summary["resumed_from_step"] < n_steps
    straight = run_coupled(copy.deepcopy(mesh), model, case(n_steps=n_steps, qdot0=[0.2]))
    assert straight.run_id == resumed.run_id
    for k, v in straight.histories.items():
        if k.startswith("cost_"):  # wall-clock timings per step
            continue
        assert resumed.histories[k].tobytes() == v.tobytes(), k
    for k in ("delta", "class", "cd", "cl", "amplitude", "frequency_hz", "steady"):
        assert resumed.summary.get(k) == straight.summary.get(k), k
