"""Where a Monte Carlo's chunks run: ``local`` (this machine's processes) or ``dask`` (dask.distributed:
an existing cluster, or a LocalCluster started for the campaign and closed after it).

An engine maps a pure function of one chunk of run indices (``task(indices) -> list of rows``) over
the chunks and yields each chunk's rows as it finishes, in any order. The rows depend only on the
indices, never on the engine, the worker or the chunking, so every engine gives the same table."""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from zgtool.errors import ParameterError

ENGINES = ("local", "dask")
#: Chunks per worker: enough that the last chunks to finish leave little idle time (runs differ
#: in length: a motor cut at 8 s against a 60 s timeout) and the progress moves often.
CHUNKS_PER_WORKER = 8
#: Most runs in one chunk: bounds a chunk's memory and the progress step on huge campaigns.
CHUNK_RUNS_MAX = 32
#: How long (s) to wait for a Dask scheduler to answer and to have at least one worker.
CONNECT_TIMEOUT_S = 10.0
#: How often (s) a local worker checks that the process that started it is still alive.
PARENT_CHECK_S = 0.5

Task = Callable[[Sequence[int]], list]


def chunk_indices(n: int, workers: int, runs: int | None = None) -> list[range]:
    """Runs 0..n-1 in consecutive chunks of ``runs`` (default: about CHUNKS_PER_WORKER chunks per
    worker, at most CHUNK_RUNS_MAX runs each)."""
    size = runs or max(1, min(CHUNK_RUNS_MAX, math.ceil(n / (CHUNKS_PER_WORKER * max(1, workers)))))
    return [range(start, min(start + size, n)) for start in range(0, n, size)]


def open_engine(name: str, workers: int | None = None, scheduler: str | None = None):
    """The engine called ``name`` (not started: use it as a context manager). ``workers``: local
    processes, or the LocalCluster's (default: every core); ``scheduler``: a Dask scheduler's
    address (engine ``dask`` only)."""
    if name not in ENGINES:
        raise ParameterError({"engine": name}, f"unknown engine; one of {', '.join(ENGINES)}")
    if scheduler is not None and name != "dask":
        raise ParameterError({"scheduler": scheduler}, "a scheduler address needs engine 'dask'")
    if name == "dask":
        return DaskEngine(workers, scheduler)
    return LocalEngine(workers)


class LocalEngine:
    """Processes on this machine; with one worker (or one chunk) the chunks run in this process."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def map(self, task: Task, chunks: list[Sequence[int]]) -> Iterator[list]:
        workers = min(self.workers, len(chunks))
        if workers <= 1:
            return (task(chunk) for chunk in chunks)
        return _pool_map(task, chunks, workers)


def _pool_map(task: Task, chunks, workers: int) -> Iterator[list]:
    """Rows as chunks finish, at most two chunks queued per worker (bounded memory); on any exit
    the pool is shut down and queued chunks cancelled."""
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_exit_with_parent, initargs=(os.getpid(),))
    pending = set()
    try:
        for chunk in chunks:
            pending.add(pool.submit(task, chunk))
            if len(pending) >= 2 * workers:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                yield from (f.result() for f in finished)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            yield from (f.result() for f in finished)
    finally:
        pool.shutdown(wait=not pending, cancel_futures=True)


def _exit_with_parent(parent_pid: int) -> None:
    """Worker initializer: a daemon thread ends the worker once its parent is gone (re-parented
    to another process), so a killed Monte Carlo leaves no idle workers behind."""
    def watch():
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        os._exit(1)

    threading.Thread(target=watch, name="zgtool-parent-watch", daemon=True).start()


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ParameterError({"engine": "dask"}, "needs dask.distributed, which is not installed: "
                             "pip install 'zgtool[dask]'") from None
    return distributed


class DaskEngine:
    """Chunks as dask.distributed futures: on the cluster at ``scheduler``, else on a LocalCluster
    (one single-threaded worker process per core: the runs hold the GIL) that lives as long as the
    context. ``workers`` is the cluster's thread count once connected."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        self._dd = _distributed()
        self.scheduler = scheduler
        self.workers = None if scheduler is not None else (workers or os.cpu_count() or 1)
        self._stack = contextlib.ExitStack()

    def __enter__(self):
        dd = self._dd
        try:
            if self.scheduler is None:
                # ":0": its HTTP endpoint on a free port, so campaigns side by side do not collide
                cluster = self._stack.enter_context(dd.LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                    silence_logs=logging.ERROR))
                self.client = self._stack.enter_context(dd.Client(cluster))
            else:
                self.client = self._stack.enter_context(self._connect())
                self.workers = sum(self.client.nthreads().values())
        except BaseException:
            self._stack.close()
            raise
        return self

    def _connect(self):
        """A client of the scheduler, refusing (one line) an address that is malformed, does not
        answer within CONNECT_TIMEOUT_S, or has no worker by then."""
        fail = {"scheduler": self.scheduler}
        try:
            client = self._dd.Client(self.scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, ValueError, TypeError) as exc:
            raise ParameterError(fail, f"cannot connect to the Dask scheduler: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError):
            client.close()
            raise ParameterError(fail, f"the Dask scheduler has no worker after {CONNECT_TIMEOUT_S:g} s") from None
        return client

    def __exit__(self, *exc):
        return self._stack.__exit__(*exc)

    def map(self, task: Task, chunks: list[Sequence[int]]) -> Iterator[list]:
        """Rows as the chunks' futures complete. The task (vehicle, gains, configuration) is sent
        to every worker once, not once per chunk; on any exit the futures left are cancelled."""
        shared = self.client.scatter(task, broadcast=True)
        futures = self.client.map(_call, chunks, task=shared, pure=False)
        try:
            for future in self._dd.as_completed(futures):
                yield future.result()
                future.release()
        finally:
            self.client.cancel(futures)


def _call(chunk: Sequence[int], task: Task) -> list:
    return task(chunk)
