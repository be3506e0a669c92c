"""Where the runs of a benchmark execute: ``--scheduler local``, ``dask-local:N`` or ``dask://host:port``.

Every executor runs the same function on the same task dicts, in worker
processes set up the same way, so a run's record does not depend on where it
ran (only its timings do):

* the worker is initialised by ``benchmarks.run._worker_init``: SIGINT
  ignored (the parent cancels and reports), one numba thread, and the user's
  ``--plugin`` modules imported, so their planners are registered;
* each task is ``benchmarks.run.execute(task)`` (dask: in the worker's task
  thread, after ``numba.set_num_threads(1)`` there too: numba's thread count is
  per thread).

``local`` (the default) is one process per ``--jobs``, each a single-worker
``concurrent.futures.ProcessPoolExecutor`` (spawn start method), so that a
task can be given to a chosen worker; a worker that dies costs only the run it
had in flight (an error record, retried on the next invocation) and is
replaced. ``dask-local:N`` starts a ``distributed.LocalCluster`` of N
single-threaded worker processes on 127.0.0.1 and stops it at the end;
``dask://host:port`` connects to a running scheduler (``dask scheduler`` /
``dask worker``, or dask-jobqueue) and leaves it running. A dask worker that
dies is restarted by its nanny (or not), and the scheduler hands its run to
another worker; only a run whose workers died three times over
(``distributed.scheduler.allowed-failures``) becomes an error record.

Scheduling: a worker builds a world's graphs once and keeps the last few
(``acoplan.world``), which costs far more than one ACO run, so the queue hands
each worker the tasks of the worlds it has built (:class:`TaskQueue`): a
free worker takes the next task of its own recent worlds, else of a world no
other worker is on, else (only if that world has many tasks ready) helps
with another worker's world. At most one task per worker slot is in flight.
The order changes no number: seeds and keys do not depend on it.
"""

from __future__ import annotations

import logging
import os
import re
import time
from collections import OrderedDict, deque
from concurrent.futures import FIRST_COMPLETED
from dataclasses import dataclass

__all__ = ["SchedulerSpec", "SchedulerError", "SchedulerLost", "WorkerLost", "parse_scheduler", "make_executor",
           "TaskRequeued", "LocalExecutor", "DaskExecutor", "TaskQueue", "run_task", "worker_setup"]


class SchedulerError(Exception):
    """A --scheduler that cannot be used (bad text, no dask, cannot connect): exit 2 with one line."""


class SchedulerLost(Exception):
    """The dask scheduler went away mid-sweep: finished runs are saved; rerun to resume."""


class WorkerLost(Exception):
    """The worker of a run died (its message says how): the run becomes an error record."""


class TaskRequeued(Exception):
    """The run was queued behind one whose worker died and never started: hand it out again."""


@dataclass(frozen=True)
class SchedulerSpec:
    kind: str                  # "local", "dask-local", "dask"
    workers: int | None = None  # dask-local: N
    address: str | None = None  # dask: tcp://host:port
    text: str = "local"


def parse_scheduler(text: str, jobs: int, jobs_given: bool) -> SchedulerSpec:
    """``local``, ``dask-local[:N]`` or ``dask://host:port`` (also ``tcp://``, ``tls://``). SchedulerError."""
    t = (text or "local").strip()
    if t == "local":
        return SchedulerSpec("local", text="local")
    m = re.fullmatch(r"dask-local(?::(\d{1,4}))?", t)
    if m:
        n = int(m[1]) if m[1] else jobs
        if n < 1:
            raise SchedulerError(f"--scheduler {t}: needs at least 1 worker")
        if m[1] and jobs_given and jobs != n:
            raise SchedulerError(f"--scheduler {t} starts {n} workers but --jobs says {jobs}: give one of them")
        return SchedulerSpec("dask-local", workers=n, text=f"dask-local:{n}")
    m = re.fullmatch(r"(dask|tcp|tls)://([^\s/:]+|\[[0-9A-Fa-f:]+\]):(\d{1,5})/?", t)
    if m:
        proto = "tcp" if m[1] == "dask" else m[1]
        return SchedulerSpec("dask", address=f"{proto}://{m[2]}:{m[3]}", text=t)
    raise SchedulerError(f"--scheduler {t!r}: expected local, dask-local:N or dask://host:port")


# ------------------------------------------------------------------------------------------ the queue

class TaskQueue:
    """Ready tasks grouped by world (scenario file hash), handed to worker slots by affinity.

    A slot is named ``group#i`` (dask: the worker address and a thread number) or just ``group``
    (local); worlds are cached per group (worker process).
    """

    RECENT = 4  # worlds a worker process keeps built (acoplan.world's cache holds 4)

    def __init__(self, tasks=(), steal_min: int = 8):
        self._worlds: OrderedDict[str, deque] = OrderedDict()
        self._n = 0
        self._owner: dict[str, str] = {}
        self._recent: dict[str, list] = {}
        self.steal_min = steal_min
        self.extend(tasks)

    @staticmethod
    def world(task) -> str:
        return task["scenario"]["sha256"]

    @staticmethod
    def group(slot: str) -> str:
        return slot.split("#", 1)[0]

    def __len__(self) -> int:
        return self._n

    def __bool__(self) -> bool:
        return self._n > 0

    def append(self, task) -> None:
        self._worlds.setdefault(self.world(task), deque()).append(task)
        self._n += 1

    def extend(self, tasks) -> None:
        for t in tasks:
            self.append(t)

    def _take(self, w: str, slot: str):
        q = self._worlds[w]
        task = q.popleft()
        if not q:
            del self._worlds[w]
        self._n -= 1
        g = self.group(slot)
        self._owner[w] = g
        rec = self._recent.setdefault(g, [])
        if w in rec:
            rec.remove(w)
        rec.insert(0, w)
        del rec[self.RECENT:]
        return task

    def pop_for(self, slot: str, live_groups, force: bool = False):
        """The next task for ``slot`` (None: better leave it idle for now; ``force``: never None while
        tasks remain)."""
        if not self._n:
            return None
        g = self.group(slot)
        for w in self._recent.get(g, ()):
            if w in self._worlds:
                return self._take(w, slot)
        live = set(live_groups)
        for w in self._worlds:
            owner = self._owner.get(w)
            if owner is None or owner == g or owner not in live:
                return self._take(w, slot)
        w = max(self._worlds, key=lambda k: len(self._worlds[k]))
        if force or len(self._worlds[w]) >= self.steal_min:
            return self._take(w, slot)
        return None


# ------------------------------------------------------------------------------------------ worker side

def worker_setup(plugins=()) -> int:
    """Set up a dask worker process as the local pool's initializer does (returns its PID)."""
    from .run import _worker_init

    _worker_init(tuple(plugins), None, die_with_parent=False)
    return os.getpid()


def run_task(task: dict) -> dict:
    """``benchmarks.run.execute(task)`` in a dask task thread, with one numba thread (as in the local pool's
    workers; numba's thread count is per thread)."""
    import numba

    from .run import execute

    if numba.get_num_threads() != 1:
        numba.set_num_threads(1)
    return execute(task)


def _missing_paths(paths) -> list:
    return [p for p in paths if not os.path.exists(p)]


_PLUGIN_CLASS = None


def _plugin_class():
    """The WorkerPlugin that runs :func:`worker_setup` in every dask worker, new ones included (defined
    on first use, so that importing this module does not import distributed)."""
    global _PLUGIN_CLASS
    if _PLUGIN_CLASS is None:
        from distributed.diagnostics.plugin import WorkerPlugin

        class AcoplanWorkerSetup(WorkerPlugin):
            idempotent = False

            def __init__(self, plugins=()):
                self.plugins = tuple(plugins)

            def setup(self, worker):
                worker_setup(self.plugins)

        AcoplanWorkerSetup.__module__ = __name__
        AcoplanWorkerSetup.__qualname__ = "AcoplanWorkerSetup"
        _PLUGIN_CLASS = AcoplanWorkerSetup
    return _PLUGIN_CLASS


def __getattr__(name):  # pickle finds the plugin class by name on the workers
    if name == "AcoplanWorkerSetup":
        return _plugin_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ------------------------------------------------------------------------------------------ executors

class LocalExecutor:
    """``--jobs`` worker processes (spawn), one single-worker ProcessPoolExecutor each."""

    kind = "local"
    #: runs in flight per worker process: the second waits in the pool's call queue, so the process
    #: starts it the moment the first ends instead of after the round trip through the parent
    depth = 2

    def __init__(self, jobs: int, plugins=(), parent_pid: int | None = None):
        self.jobs = int(jobs)
        self.plugins = tuple(plugins)
        self.parent_pid = os.getpid() if parent_pid is None else parent_pid
        self._pools: dict = {}
        self._slot_of: dict = {}
        self._pool_of: dict = {}  # future -> the pool it was submitted to
        self._submitted: dict = {}  # pool -> its futures in submission order (a one-process pool runs them so)
        self._culprit: dict = {}  # broken pool -> the future that was running when its process died

    def describe(self) -> str:
        return f"local process pool, {self.jobs} worker process(es)"

    def slots(self) -> list[str]:
        return [f"local{i}" for i in range(self.jobs)]

    def _pool(self, slot: str):
        pool = self._pools.get(slot)
        if pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            from .run import _worker_init

            pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                                       initargs=(self.plugins, self.parent_pid))
            self._pools[slot] = pool
        return pool

    def submit(self, slot: str, task: dict):
        from concurrent.futures.process import BrokenProcessPool

        from .run import execute

        try:
            fut = self._pool(slot).submit(execute, task)
        except BrokenProcessPool:  # its process died while idle: a fresh one takes the slot
            self._pools.pop(slot).shutdown(wait=False, cancel_futures=True)
            fut = self._pool(slot).submit(execute, task)
        pool = self._pools[slot]
        self._slot_of[fut] = slot
        self._pool_of[fut] = pool
        self._submitted.setdefault(pool, []).append(fut)
        return fut

    def wait(self, handles, timeout=None) -> set:
        from concurrent.futures import wait

        return wait(list(handles), timeout=timeout, return_when=FIRST_COMPLETED).done

    def result(self, handle) -> dict:
        from concurrent.futures.process import BrokenProcessPool

        slot = self._slot_of.pop(handle, None)
        pool = self._pool_of.pop(handle, None)
        try:
            return handle.result()
        except BrokenProcessPool as exc:
            if self._pools.get(slot) is pool and pool is not None:  # a fresh process takes the slot's next task
                self._pools.pop(slot).shutdown(wait=False, cancel_futures=True)
            order = self._submitted.get(pool, [])
            if pool not in self._culprit:
                # the process runs its futures in order: the first that did not end normally was running
                self._culprit[pool] = next((f for f in order if f.done() and f.exception() is not None), handle)
            culprit = self._culprit[pool]
            if handle is not culprit:
                raise TaskRequeued(f"queued behind a run whose worker process died ({exc})") from None
            raise WorkerLost(f"worker process died ({exc}) while this run was executing") from None
        finally:
            order = self._submitted.get(pool)
            if order is not None and handle in order:
                order.remove(handle)
                if not order and self._pools.get(slot) is not pool:  # a dead pool with nothing left to report
                    self._submitted.pop(pool, None)
                    self._culprit.pop(pool, None)

    def processes(self) -> list:
        return [p for pool in self._pools.values() for p in list(getattr(pool, "_processes", {}).values())]

    def close(self, interrupted: bool = False) -> None:
        if interrupted:
            for proc in self.processes():
                proc.terminate()  # our own workers: in-flight runs are abandoned
        for pool in self._pools.values():
            pool.shutdown(wait=True, cancel_futures=True)
        self._pools.clear()


class DaskExecutor:
    """Runs on a dask.distributed cluster: one it starts (dask-local:N) or one that is running."""

    depth = 2  # runs in flight per worker thread (see LocalExecutor.depth); a dead worker's are rerun
    slots_ttl_s = 0.5  # how long the worker list is reused before asking the scheduler again

    def __init__(self, spec: SchedulerSpec, plugins=(), paths=(), connect_timeout_s: float = 10.0):
        try:
            import distributed
        except ImportError:
            raise SchedulerError(f"--scheduler {spec.text} needs dask.distributed: pip install 'acoplan[dask]'") \
                from None
        self.spec = spec
        self.kind = spec.kind
        self.cluster = None
        self._token = os.urandom(4).hex()
        self._slot_of: dict = {}
        self._submitted = 0
        self._slots: tuple = (None, [])  # (monotonic time, slots) of the last answer
        self._distributed = distributed
        # paths the workers import (a plugin given as a .py file): absolute, as the workers' cwd may differ
        self.plugins = tuple(os.path.abspath(m) if m.endswith(".py") else m for m in plugins)
        try:
            if spec.kind == "dask-local":
                self.cluster = distributed.LocalCluster(
                    n_workers=spec.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, silence_logs=logging.ERROR)
                self.client = distributed.Client(self.cluster, set_as_default=False)
            else:
                self.client = distributed.Client(spec.address, timeout=f"{connect_timeout_s:g}s",
                                                 set_as_default=False)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise SchedulerError(f"--scheduler {spec.text}: cannot connect to the dask scheduler: {exc}") from None
        try:
            self.client.register_plugin(_plugin_class()(self.plugins), name="acoplan-benchmark-setup")
            if spec.kind == "dask":
                self.client.wait_for_workers(1, timeout=connect_timeout_s)
            missing = {w: m for w, m in self.client.run(_missing_paths, list(paths)).items() if m}
        except Exception as exc:  # a worker could not set up (a plugin it cannot import), or none came
            self.close()
            raise SchedulerError(f"--scheduler {spec.text}: the dask workers cannot run the benchmark: "
                                 f"{type(exc).__name__}: {exc}"[:1000]) from None
        if missing:
            w, m = next(iter(missing.items()))
            self.close()
            raise SchedulerError(f"--scheduler {spec.text}: worker {w} does not see {len(m)} of the files it needs "
                                 f"(e.g. {m[0]}): the scenario files, --out and --plugin .py files must be on a "
                                 "filesystem every worker sees at the same path")

    def describe(self) -> str:
        n = self.client.nthreads()
        where = "LocalCluster on 127.0.0.1" if self.cluster is not None else f"scheduler {self.spec.address}"
        return f"dask.distributed {self._distributed.__version__}, {where}, {len(n)} worker(s), " \
               f"{sum(n.values())} thread(s)"

    def worker_pids(self) -> dict:
        return self.client.run(os.getpid)

    def slots(self) -> list[str]:
        if self.client.status not in ("running", "connecting"):
            raise SchedulerLost(f"the dask client is {self.client.status}")
        t, cached = self._slots
        now = time.monotonic()
        if t is not None and now - t < self.slots_ttl_s and cached:
            return list(cached)
        try:
            n = self.client.nthreads()
        except Exception as exc:
            raise SchedulerLost(f"cannot reach the dask scheduler: {exc}") from None
        out = [f"{addr}#{i}" for addr, k in sorted(n.items()) for i in range(int(k))]
        self._slots = (now, out)
        return out

    def submit(self, slot: str, task: dict):
        addr = slot.split("#", 1)[0]
        self._submitted += 1
        fut = self.client.submit(run_task, task, key=f"acoplan-run-{task['key']}-{self._token}-{self._submitted}",
                                 workers=[addr], allow_other_workers=True, pure=False)
        self._slot_of[fut] = slot
        return fut

    def stranded(self, handles) -> list:
        """Those of ``handles`` (runs submitted to workers that are gone) that no live worker runs and that
        are not done: dask leaves a run restricted to a dead worker's address waiting for ever when no
        other worker could take it at that moment (a cluster of one worker, killed and restarted at a
        new address), instead of running it on the newcomer."""
        try:
            running = {k for keys in self.client.processing().values() for k in keys}
        except Exception:  # noqa: BLE001 - the scheduler is gone: slots() says so next
            return []
        return [h for h in handles if not h.done() and h.key not in running]

    def abandon(self, handle) -> None:
        """Forget a submitted run (it is handed out again)."""
        self._slot_of.pop(handle, None)
        try:
            self.client.cancel([handle], force=True)
        except Exception:  # noqa: BLE001
            pass

    def wait(self, handles, timeout=None) -> set:
        try:
            return set(self._distributed.wait(list(handles), timeout=timeout, return_when="FIRST_COMPLETED").done)
        except TimeoutError:
            return set()
        except Exception as exc:  # noqa: BLE001 - the scheduler or the connection is gone
            if self.client.status not in ("running", "connecting"):
                raise SchedulerLost(f"the dask client is {self.client.status}: {exc}") from None
            return {h for h in handles if h.done()}

    def result(self, handle) -> dict:
        from distributed import KilledWorker

        self._slot_of.pop(handle, None)
        try:
            return handle.result()
        except KilledWorker as exc:
            raise WorkerLost(f"dask worker(s) died while running this run ({exc})") from None
        except Exception as exc:  # cancelled (a lost scheduler), a communication failure
            if self.client.status not in ("running", "connecting"):
                raise SchedulerLost(f"the dask client is {self.client.status}: {exc}") from None
            raise WorkerLost(f"dask could not run this run: {type(exc).__name__}: {exc}") from None
        finally:
            handle.release()

    def close(self, interrupted: bool = False) -> None:
        client = getattr(self, "client", None)
        try:
            if client is not None:
                if self._slot_of:
                    try:
                        client.cancel(list(self._slot_of), force=True)
                    except Exception:  # noqa: BLE001 - closing anyway
                        pass
                client.close(timeout=10)
        finally:
            if self.cluster is not None:
                try:
                    self.cluster.close(timeout=20)
                except Exception:  # noqa: BLE001
                    pass
                self.cluster = None


def make_executor(spec: SchedulerSpec, jobs: int, plugins=(), paths=(), parent_pid=None):
    """The executor of a --scheduler (None: run in-process, --scheduler local --jobs 1)."""
    if spec.kind == "local":
        return LocalExecutor(jobs, plugins, parent_pid) if jobs > 1 else None
    return DaskExecutor(spec, plugins, paths)


def distributed_version() -> str | None:
    try:
        import importlib.metadata as md

        return md.version("distributed")
    except Exception:  # noqa: BLE001
        return None

