"""Where a sweep's runs execute: a local pool of worker processes (the default) or an
existing Dask distributed cluster (``--scheduler``).

Both take picklable jobs, call ``fn(job)`` elsewhere and hand back ``(job, reply)`` as
each job ends, in the calling process, which alone writes the results. A job that raised
(other than the results ``fn`` returns, which include simulation failures) or whose worker
died comes back as a :class:`Crash`. Leaving the ``with`` block by an exception (an
interrupt) ends the work at once: no queued job starts, local workers are terminated.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing import connection

from rover_sim.studies import interrupts

GRACE_S = 1.0  # how long terminated workers get to remove their temporary files
PR_SET_PDEATHSIG = 1  # linux/prctl.h


@dataclass(frozen=True)
class Crash:
    """A job that raised an unexpected exception, or whose worker process died."""

    message: str


def _die_with_parent(parent: int) -> None:
    """Have the kernel kill this process when its parent dies, even by SIGKILL (Linux).
    Elsewhere a worker whose parent died ends at its next read of the closed pipe."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _work(conn: connection.Connection, fn: Callable, parent: int) -> None:
    _die_with_parent(parent)
    interrupts.for_worker()
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        try:
            reply = fn(job)
        except Exception as err:
            reply = Crash(f"{type(err).__name__}: {err}")
        conn.send(reply)


class _Worker:
    def __init__(self, ctx, fn: Callable):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_work, args=(child, fn, os.getpid()), daemon=True)
        self.process.start()
        child.close()  # so that a dead worker's pipe reads as EOF here


class ProcessPool:
    """``workers`` long-lived worker processes fed one job at a time.

    Workers are forked (they inherit the imported modules) where the process has no other
    thread, as a command creating its pool before its first progress bar; else spawned,
    each a new interpreter: a fork copies the locks other threads hold (a Jupyter
    kernel's, a test runner's), and a child may wait on one forever. They are started by
    :meth:`results`, so no more start than there are jobs.
    """

    def __init__(self, fn: Callable, workers: int):
        self.fn, self.workers = fn, workers
        alone = threading.active_count() == 1
        method = "fork" if alone and "fork" in multiprocessing.get_all_start_methods() else "spawn"
        self._ctx = multiprocessing.get_context(method)
        self._pool: list[_Worker] = []

    def __enter__(self) -> ProcessPool:
        return self

    def results(self, jobs: Iterable) -> Iterator[tuple[object, object]]:
        queue = deque(jobs)
        # Workers stay for the next call (a search runs round after round).
        while len(self._pool) < min(self.workers, len(queue)):
            self._pool.append(_Worker(self._ctx, self.fn))
        busy: dict[_Worker, object] = {}
        while queue or busy:
            for worker in self._pool:
                if worker not in busy and queue:
                    busy[worker] = queue.popleft()
                    worker.conn.send(busy[worker])
            ready = set(
                connection.wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            )
            for worker in [w for w in busy if w.conn in ready or w.process.sentinel in ready]:
                job = busy.pop(worker)
                try:
                    reply = worker.conn.recv()
                except (EOFError, OSError):
                    worker.process.join()
                    reply = Crash(f"worker process died (exit code {worker.process.exitcode})")
                    self._pool[self._pool.index(worker)] = _Worker(self._ctx, self.fn)
                yield job, reply

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            for worker in self._pool:
                with contextlib.suppress(OSError):  # a worker that died has no pipe
                    worker.conn.send(None)
        else:
            for worker in self._pool:
                if worker.process.is_alive():
                    worker.process.terminate()
        for worker in self._pool:
            worker.process.join(GRACE_S)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.conn.close()


class DaskCluster:
    """The jobs as tasks on an existing Dask distributed scheduler at ``address``.

    Workers need this package installed (``pip install '.[dask]'``); they return the run's
    summary and files, which this process writes. On an interrupt the queued tasks are
    cancelled; a task already running on a remote worker finishes there and is dropped.
    """

    def __init__(self, fn: Callable, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise ValueError(
                "--scheduler needs Dask distributed: pip install 'smac-rover-testbed[dask]'"
            ) from None
        self.fn = fn
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, ValueError, TimeoutError) as err:
            raise ValueError(f"--scheduler {address}: cannot connect ({err})") from None
        self._futures: list = []

    def __enter__(self) -> DaskCluster:
        return self

    def results(self, jobs: Iterable) -> Iterator[tuple[object, object]]:
        from distributed import as_completed

        by_future = {self.client.submit(self.fn, job, pure=False): job for job in jobs}
        self._futures = list(by_future)
        for future in as_completed(self._futures):
            try:
                reply = future.result()
            except Exception as err:
                reply = Crash(f"{type(err).__name__}: {err}")
            yield by_future[future], reply

    def __exit__(self, kind, value, tb) -> None:
        if kind is not None and self._futures:
            self.client.cancel(self._futures)
        self.client.close()
