"""Sweep execution backends: where the runs of a sweep execute.

Every backend is registered in :data:`backends` and has one job: take task
dicts (see :func:`data.runners.execute_task`) and yield ``(task, outcome)``
pairs as runs finish, in any order. The coordinator (:func:`data.sweep.run_sweep`)
does everything else; workers only run :func:`~data.runners.execute_task`,
which writes the run's record file atomically. Nothing in ``fsi_core``
knows about backends.

``serial``
    In this process, one run after another (debugging, profiling).
``local`` (default)
    A :class:`concurrent.futures.ProcessPoolExecutor` with ``n_workers``
    processes started by ``spawn`` (safe with numba/OpenMP threads; runners
    are named by dotted path, so nothing unpicklable crosses). At most
    ``n_workers`` runs are in flight, so a kill loses at most that many. Each
    worker gets ``threads_per_worker`` numba/OpenMP/BLAS threads (default: the
    cores divided among the workers). A run that kills its worker process
    (segfault, out of memory) is re-run alone in a fresh process to find the
    culprit, which gets a ``failed`` record; the runs that were merely in
    flight beside it are not blamed.
``dask``
    A ``distributed.Client``: give ``client=``, ``cluster=`` (any Dask
    cluster object: ``LocalCluster``, or ``dask_jobqueue.SLURMCluster`` /
    ``PBSCluster``...), ``scheduler="tcp://host:8786"``,
    ``scheduler_file=`` (as written by ``dask-scheduler --scheduler-file`` or
    dask-mpi), or ``local_cluster=True`` (a ``LocalCluster`` of ``n_workers``
    single-threaded processes). The dataset folder must be on a file system
    that the workers share with the coordinator, since workers write their
    records there (or sweep with ``worker_writes=False`` to ship records back
    through the scheduler). A task that kills its worker is retried by Dask's
    scheduler (``distributed.scheduler.allowed-failures``) and then recorded as
    ``failed``.

On SLURM with dask-jobqueue (one run per worker process, each run using the
cores of its job through numba threads)::

    from dask_jobqueue import SLURMCluster
    from data.sweep import run_sweep

    cluster = SLURMCluster(cores=16, processes=1, memory="60GB", walltime="08:00:00",
                           job_script_prologue=["export NUMBA_NUM_THREADS=16"],
                           worker_extra_args=["--nthreads", "1"])
    cluster.scale(jobs=8)            # or cluster.adapt(minimum_jobs=1, maximum_jobs=32)
    run_sweep("spec.toml", "/scratch/me/ds", backend="dask", cluster=cluster)

or start the cluster elsewhere and pass its address (``--scheduler``) or
scheduler file (``--scheduler-file``) to ``python -m data.sweep``.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import logging
import multiprocessing
import os
import sys
import uuid
from concurrent.futures.process import BrokenProcessPool
from typing import Iterable, Iterator

from fsi_core.config import ConfigError
from fsi_core.registry import Registry

from .runners import execute_task

__all__ = [
    "backends",
    "make_backend",
    "Backend",
    "SerialBackend",
    "LocalBackend",
    "DaskBackend",
    "lost_outcome",
]

log = logging.getLogger(__name__)

#: Registry of sweep backends (classes; ``backends.get(name)(**options)``).
backends = Registry("sweep backend")

#: Thread-count variables of OpenMP / BLAS set in each worker (numba is handled apart).
_BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def lost_outcome(task: dict, reason: str) -> dict:
    """Outcome of a task whose worker died or was lost (the coordinator records it as failed)."""
    return {"run_id": task["run_id"], "status": "failed", "lost": reason}


class Backend:
    """Base class: a context manager whose :meth:`run` yields ``(task, outcome)`` pairs."""

    name = ""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self) -> None:
        """Release processes / connections."""

    def run(self, tasks: Iterable[dict]) -> Iterator[tuple[dict, dict]]:  # pragma: no cover
        raise NotImplementedError

    def describe(self) -> str:
        return self.name


@backends.register("serial")
class SerialBackend(Backend):
    """Runs every task in this process, in order."""

    name = "serial"

    def run(self, tasks):
        for task in tasks:
            yield task, execute_task(task)


def _init_worker(threads: int | None) -> None:
    """Process-pool initializer: pin the thread count of numba / OpenMP / BLAS in a worker.

    A spawned worker has usually imported numba already (unpickling this initializer
    imports :mod:`data`), and numba refuses every later compilation once its
    ``NUMBA_NUM_THREADS`` environment variable differs from the value it read at
    import ("Cannot set NUMBA_NUM_THREADS ... once the threads have been launched").
    So numba's variable is only set while numba is not loaded; otherwise the limit is
    applied with :func:`numba.set_num_threads` and published as ``FSI_NUM_THREADS``,
    the ceiling the flow solver's automatic thread count honours.
    """
    if threads is None:
        return
    for var in _BLAS_THREAD_VARS:
        os.environ[var] = str(threads)
    os.environ["FSI_NUM_THREADS"] = str(threads)
    if "numba" in sys.modules:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    else:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)


@backends.register("local")
class LocalBackend(Backend):
    """A local process pool.

    Parameters
    ----------
    n_workers : int, optional
        Number of worker processes (default: ``os.cpu_count()``).
    threads_per_worker : int, optional
        Threads for numba / OpenMP / BLAS in each worker (default:
        ``max(1, cpu_count // n_workers)`` unless ``NUMBA_NUM_THREADS`` or
        ``FSI_NUM_THREADS`` is already set in the environment).
    mp_context : {"spawn", "forkserver", "fork"}
        Start method; ``spawn`` (default) is safe with threaded libraries.
    max_tasks_per_child : int, optional
        Restart a worker after this many runs (guards against leaks).
    """

    name = "local"

    def __init__(
        self,
        n_workers: int | None = None,
        threads_per_worker: int | None = None,
        mp_context: str = "spawn",
        max_tasks_per_child: int | None = None,
    ):
        cpus = os.cpu_count() or 1
        self.n_workers = int(n_workers) if n_workers is not None else cpus
        if self.n_workers < 1:
            raise ConfigError(f"n_workers = {n_workers!r}: must be >= 1")
        if threads_per_worker is None and not (
            {"NUMBA_NUM_THREADS", "FSI_NUM_THREADS"} & set(os.environ)
        ):
            threads_per_worker = max(1, cpus // self.n_workers)
        if threads_per_worker is not None and int(threads_per_worker) < 1:
            raise ConfigError(f"threads_per_worker = {threads_per_worker!r}: must be >= 1")
        self.threads_per_worker = None if threads_per_worker is None else int(threads_per_worker)
        if mp_context not in multiprocessing.get_all_start_methods():
            raise ConfigError(
                f"mp_context = {mp_context!r}: must be one of "
                f"{multiprocessing.get_all_start_methods()}"
            )
        self.mp_context = mp_context
        self.max_tasks_per_child = max_tasks_per_child

    def describe(self) -> str:
        return f"local process pool ({self.n_workers} workers, {self.mp_context})"

    def _pool(self, n: int) -> cf.ProcessPoolExecutor:
        kw = {}
        if self.max_tasks_per_child is not None:
            kw["max_tasks_per_child"] = self.max_tasks_per_child
        return cf.ProcessPoolExecutor(
            max_workers=n,
            mp_context=multiprocessing.get_context(self.mp_context),
            initializer=_init_worker,
            initargs=(self.threads_per_worker,),
            **kw,
        )

    def _run_alone(self, task: dict):
        """Re-run, alone, a task that was in flight when its pool broke: is it the culprit?"""
        pool = self._pool(1)
        try:
            return pool.submit(execute_task, task).result()
        except BrokenProcessPool:
            return lost_outcome(
                task,
                "worker process died during the run (killed by a signal, a crash "
                "in compiled code, or out of memory)",
            )
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def run(self, tasks):
        pending = collections.deque(tasks)
        suspects: collections.deque = collections.deque()
        while pending or suspects:
            while suspects:
                task = suspects.popleft()
                yield task, self._run_alone(task)
            if not pending:
                break
            pool = self._pool(self.n_workers)
            in_flight: dict[cf.Future, dict] = {}
            broken = False
            clean_exit = False
            try:
                while pending or in_flight:
                    # keep exactly n_workers runs in flight: a kill loses at most these
                    while pending and len(in_flight) < self.n_workers and not broken:
                        task = pending.popleft()
                        in_flight[pool.submit(execute_task, task)] = task
                    if not in_flight:
                        break
                    done, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
                    for fut in done:
                        task = in_flight.pop(fut)
                        try:
                            out = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            suspects.append(task)
                            continue
                        yield task, out
                    if broken:
                        log.warning(
                            "a worker process died; re-running the %d runs in flight one by one",
                            len(in_flight) + len(suspects),
                        )
                        suspects.extend(in_flight.values())
                        in_flight.clear()
                        break
                clean_exit = True
            finally:
                # interrupted (Ctrl-C, generator closed): do not wait for the runs in flight
                pool.shutdown(wait=clean_exit and not broken, cancel_futures=True)


@backends.register("dask")
class DaskBackend(Backend):
    """A Dask distributed cluster (see the module docstring for the ways to name one).

    Parameters
    ----------
    client : distributed.Client, optional
    cluster : dask cluster object, optional
    scheduler : str, optional
        Scheduler address, e.g. ``"tcp://10.0.0.5:8786"``.
    scheduler_file : str, optional
    local_cluster : bool or dict, optional
        Start a ``LocalCluster`` (a dict gives its keyword arguments).
    n_workers : int, optional
        Workers of the local cluster (default 2).
    resources : dict, optional
        Dask worker resources each run claims, e.g. ``{"run": 1}`` with
        workers started ``--resources run=1`` to allow one run per worker
        whatever its thread count.
    timeout_s : float, optional
        How long to try to connect to the scheduler (Dask's default if None).
    """

    name = "dask"

    def __init__(
        self,
        client=None,
        cluster=None,
        scheduler: str | None = None,
        scheduler_file: str | None = None,
        local_cluster=False,
        n_workers: int | None = None,
        resources: dict | None = None,
        timeout_s: float | None = None,
    ):
        given = [
            k
            for k, v in (
                ("client", client),
                ("cluster", cluster),
                ("scheduler", scheduler),
                ("scheduler_file", scheduler_file),
                ("local_cluster", local_cluster),
            )
            if v
        ]
        if not given:
            raise ConfigError(
                "dask backend: give one of client=, cluster=, scheduler='tcp://host:port', "
                "scheduler_file= or local_cluster=True"
            )
        if len(given) > 1:
            raise ConfigError(f"dask backend: give only one of {given}")
        self._client_arg, self._cluster_arg = client, cluster
        self.scheduler, self.scheduler_file = scheduler, scheduler_file
        self.local_cluster = local_cluster
        self.n_workers = n_workers
        self.resources = resources
        self.timeout_s = timeout_s
        self.client = None
        self._own_client = False
        self._own_cluster = None

    def __enter__(self):
        try:
            import distributed
        except ImportError as exc:  # pragma: no cover - dask[distributed] is a dependency
            raise ConfigError(f"dask backend needs the 'distributed' package ({exc})") from None
        if self._client_arg is not None:
            self.client = self._client_arg
        else:
            if self._cluster_arg is not None:
                target = {"address": self._cluster_arg}
            elif self.scheduler:
                target = {"address": self.scheduler}
            elif self.scheduler_file:
                target = {"scheduler_file": self.scheduler_file}
            else:
                opts = dict(
                    n_workers=self.n_workers or 2,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                )
                if isinstance(self.local_cluster, dict):
                    opts.update(self.local_cluster)
                self._own_cluster = distributed.LocalCluster(**opts)
                target = {"address": self._own_cluster}
            try:
                extra = {} if self.timeout_s is None else {"timeout": self.timeout_s}
                self.client = distributed.Client(**target, set_as_default=False, **extra)
            except (OSError, TimeoutError) as exc:
                where = self.scheduler or self.scheduler_file or "the cluster"
                raise ConfigError(f"dask backend: cannot connect to {where!r} ({exc})") from None
            self._own_client = True
        return self

    def close(self) -> None:
        if self._own_client and self.client is not None:
            self.client.close()
        self.client = None
        if self._own_cluster is not None:
            self._own_cluster.close()
            self._own_cluster = None

    def describe(self) -> str:
        if self.client is None:
            return "dask (not connected)"
        return f"dask cluster at {self.client.scheduler.address}"

    def run(self, tasks):
        import distributed

        if self.client is None:
            raise RuntimeError("DaskBackend.run outside 'with backend:'")
        nonce = uuid.uuid4().hex[:8]
        by_key: dict[str, dict] = {}
        futures = []
        for task in tasks:
            key = f"fsi-run-{task['run_id']}-{task.get('attempt', 1)}-{nonce}"
            fut = self.client.submit(
                execute_task, task, key=key, pure=False, resources=self.resources
            )
            by_key[fut.key] = task
            futures.append(fut)
        done_keys = set()
        try:
            for fut in distributed.as_completed(futures, loop=self.client.loop):
                task = by_key[fut.key]
                try:
                    out = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker, lost connection ...
                    out = lost_outcome(task, f"dask task lost: {type(exc).__name__}: {exc}")
                done_keys.add(fut.key)
                fut.release()
                yield task, out
        finally:
            left = [f for f in futures if f.key not in done_keys]
            if left:
                self.client.cancel(left)


def make_backend(backend="local", **options) -> Backend:
    """A backend instance from a registry name (or pass an instance through)."""
    if isinstance(backend, Backend):
        if options:
            raise ConfigError(f"backend options {sorted(options)} given with a backend instance")
        return backend
    try:
        cls = backends.get(backend)
    except KeyError as exc:
        raise ConfigError(f"backend = {backend!r}: {exc.args[0]}") from None
    try:
        return cls(**options)
    except TypeError as exc:
        raise ConfigError(f"backend {backend!r}: bad options {sorted(options)} ({exc})") from None
