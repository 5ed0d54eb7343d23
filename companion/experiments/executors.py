"""Where experiment runs execute: in this process, on a local process pool, or on Dask.

Every executor offers ``imap_unordered(fn, shared, items)``: it yields ``fn(shared, item)`` for
each item as it finishes, in any order (the runner puts results back in their (row, run) place).
``shared`` (the scenario) is sent to a worker once per task on the pool, once per cluster on
Dask. Leaving the iterator early — an exception, Ctrl-C, ``close()`` of the generator — cancels
every run not yet started. Executors are context managers; they own their workers.

Pool workers die with their parent: a killed experiment (SIGKILL, OOM) cannot shut its pool
down, so every worker binds itself to the parent process (:mod:`companion.procguard`).

Dask is optional (``pip install -e '.[cluster]'``); it is imported only when asked for.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import signal
import threading
from typing import Any, Callable, Iterable, Iterator

from companion.errors import BeelineError
from companion.procguard import bind_to_parent, pdeathsig_safe

log = logging.getLogger(__name__)

EXECUTORS: tuple[str, ...] = ("inline", "process", "dask")
DASK_INSTALL_HINT = "pip install -e '.[cluster]'"
#: Most worker processes one executor starts (each is a Python interpreter with numpy).
MAX_WORKERS = 256


class ExecutorError(BeelineError):
    """An executor cannot be created (unknown kind, Dask missing, scheduler unreachable)."""


class InlineExecutor:
    """Runs every item in the calling process, in order (debugging, tests, profiling)."""

    name = "inline"

    def __init__(self) -> None:
        self.workers = 1

    def imap_unordered(self, fn: Callable, shared: Any, items: Iterable) -> Iterator:
        for item in items:
            yield fn(shared, item)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _ignore_sigint() -> None:
    # Ctrl-C in a terminal signals the whole process group: only the parent should react,
    # cancel what is pending and let running runs finish (each takes well under a second).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _init_pool_worker(parent_pid: int, pdeathsig: bool) -> None:
    """A pool worker: ignores SIGINT (see :func:`_ignore_sigint`) and dies with ``parent_pid``."""
    _ignore_sigint()
    bind_to_parent(parent_pid, pdeathsig=pdeathsig)


def _noop() -> None:
    return None


class ProcessExecutor:
    """A local :class:`concurrent.futures.ProcessPoolExecutor` (spawned workers, which ignore
    SIGINT — the parent handles Ctrl-C — and die with the parent). ``workers`` defaults to all
    cores. Every worker is spawned here, by the creating thread (so PR_SET_PDEATHSIG, which the
    kernel ties to that thread, is used only from the main thread)."""

    name = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise ExecutorError(f"--workers must be >= 1, got {workers}")
        self._pool = cf.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"), initializer=_init_pool_worker,
            initargs=(os.getpid(), pdeathsig_safe()),
        )
        # one no-op per worker: each submit spawns a worker while none is idle, so all of them
        # start now, from this thread, not later from whichever thread submits the runs
        for fut in [self._pool.submit(_noop) for _ in range(self.workers)]:
            fut.result()

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids (for tests and diagnostics)."""
        return sorted(self._pool._processes or {})  # noqa: SLF001 - no public accessor

    def imap_unordered(self, fn: Callable, shared: Any, items: Iterable) -> Iterator:
        futures = [self._pool.submit(fn, shared, item) for item in items]
        try:
            for fut in cf.as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _import_distributed():
    try:
        import dask.distributed as dd  # noqa: PLC0415 - optional extra, imported on demand
    except ImportError as e:
        raise ExecutorError(
            f"--executor dask needs Dask distributed, which is not installed ({e}); install it with: {DASK_INSTALL_HINT}"
        ) from None
    return dd


@contextlib.contextmanager
def _children_ignore_sigint():
    """Ignore SIGINT while worker processes are started: an ignored signal stays ignored across
    exec, and neither Python nor asyncio installs a KeyboardInterrupt handler over it, so a
    terminal Ctrl-C (sent to the whole process group) reaches only this process, which cancels
    the pending runs and shuts the workers down in order."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class DaskExecutor:
    """Dask distributed: ``Client(scheduler)`` when an address (``tcp://host:8786``) is given,
    else a :class:`LocalCluster` of ``workers`` processes (default: all cores), one thread each,
    dashboard off. The scenario is scattered to every worker once."""

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None, connect_timeout_s: float = 20.0) -> None:
        dd = _import_distributed()
        self._dd = dd
        self._cluster = None
        try:
            if scheduler:
                self._client = dd.Client(scheduler, timeout=connect_timeout_s)
            else:
                n = int(workers or os.cpu_count() or 1)
                with _children_ignore_sigint():
                    self._cluster = dd.LocalCluster(n_workers=n, processes=True, threads_per_worker=1,
                                                    dashboard_address=None, silence_logs=logging.ERROR)
                self._client = dd.Client(self._cluster)
        except (OSError, TimeoutError) as e:
            self._close_cluster()
            raise ExecutorError(f"cannot reach the Dask scheduler {scheduler or '(local cluster)'}: {e}") from None
        self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def imap_unordered(self, fn: Callable, shared: Any, items: Iterable) -> Iterator:
        shared_f = self._client.scatter(shared, broadcast=True, hash=False)
        futures = [self._client.submit(fn, shared_f, item, pure=False) for item in items]
        try:
            for fut in self._dd.as_completed(futures):
                yield fut.result()
        finally:
            self._client.cancel(futures)
            del shared_f

    def _close_cluster(self) -> None:
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def close(self) -> None:
        self._client.close()
        self._close_cluster()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_executor(kind: str = "process", workers: int | None = None, scheduler: str | None = None):
    """Create the executor named ``kind`` (inline | process | dask)."""
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise ExecutorError(f"--workers must be from 1 to {MAX_WORKERS}, got {workers}")
    if scheduler and kind != "dask":
        raise ExecutorError("--scheduler needs --executor dask")
    if kind == "inline":
        return InlineExecutor()
    if kind == "process":
        return ProcessExecutor(workers)
    if kind == "dask":
        return DaskExecutor(workers, scheduler)
    raise ExecutorError(f"--executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")
