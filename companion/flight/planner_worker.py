"""Where the planning steps of a flight run: a worker process (default) or a worker thread.

The event loop of the companion streams setpoints; a ``Planner.step`` is numpy work that holds
the GIL in bursts of milliseconds, so run in a thread of the same process it stalls the stream
(measured: up to ~110 ms on a loaded 2-core machine, more than PX4's 1 s offboard-loss timer at
speedup 10 allows; docs/benchmarks.md "Loopback flight"). :class:`PlannerWorker` therefore runs
the planner in **one spawned worker process** owned by the mission runner:

- the process is started (``start``) before takeoff; its initializer builds the obstacle set,
  config and bounds once, and its own ``numpy.random.Generator`` from the flight's seed;
- each cycle sends only ``(goal, current, previous)`` — three (2,) arrays — and gets the
  :class:`~companion.planning.planner.Step` back through ``loop.run_in_executor``;
- the world changes by deltas, never whole worlds: the worker holds a replica
  (:class:`~companion.world.World`) of the flight's world, built from the same obstacle set;
  ``await update(world)`` sends what changed since the replica's version (nothing when nothing
  did) and the replica applies it before the next step (one worker process: tasks run in order);
- ``close`` shuts it down (also on Ctrl-C and on errors: the runner calls it in ``finally``); the
  worker ignores SIGINT, so a Ctrl-C on the terminal (sent to the whole process group) reaches
  the companion, which holds the vehicle and then stops its worker — never the other way round;
- the worker dies with the companion: a companion killed outright (SIGKILL, OOM) cannot run
  ``close``, so the worker binds itself to its parent (:func:`companion.procguard.bind_to_parent`:
  PR_SET_PDEATHSIG on Linux, a parent-pid watchdog everywhere) and ends with it.

A fleet (companion/fleet/runner.py) shares one :class:`PlannerPool` of a few such processes:
each member's planner lives in one of them (its world replica and generator with it), keyed by
a flight id, so its steps and deltas still run in order and the results are the same as with a
process of its own.

With ``use_process=False`` (or when the process cannot be started: a sandbox without
``fork``/semaphores) the same steps run in a worker thread (``asyncio.to_thread``). Both ways
draw from one generator per flight seeded with ``seed`` and build the same planner, so the same
seed and the same inputs give the same sequence of steps in either mode.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import multiprocessing
import os
import pickle
import signal
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from companion.geo.obstacles import ObstacleSet
from companion.procguard import bind_to_parent, pdeathsig_safe
from companion.planning.compiled_step import warm_up
from companion.planning.config import PlannerConfig
from companion.planning.planner import Bounds, Planner, Step
from companion.world import World, WorldDelta

log = logging.getLogger(__name__)


class _PlanState:
    """The planner, world replica and generator of one flight, in whichever process runs the steps."""

    def __init__(self, obstacles: ObstacleSet | World, config: PlannerConfig, bounds: Bounds | None, seed: int) -> None:
        self.world = World.of(obstacles)
        self.config = config
        self.bounds = bounds
        self.rng = np.random.default_rng(seed)
        self._planner: Planner | None = None
        self._goal: tuple[float, float] | None = None
        #: seconds spent compiling (or loading from numba's cache) the compiled step, before
        #: the first step: a cold compile is seconds, and it must not fall inside the flight
        self.warm_up_s = warm_up() if config.engine == "compiled" else 0.0

    def step(self, goal_ne: np.ndarray, current_ne: np.ndarray, previous_ne: np.ndarray | None) -> Step:
        """One step towards ``goal_ne`` (2,) from ``current_ne`` (2,); ``previous_ne`` (2,) or None."""
        key = (float(goal_ne[0]), float(goal_ne[1]))
        if self._planner is None or self._goal != key:
            self._planner = Planner(np.asarray(key), self.config, self.bounds)
            self._goal = key
        return self._planner.step(self.world, current_ne, previous_ne, self.rng)

    def apply(self, delta: WorldDelta) -> int:
        """Apply a world delta to the replica; its new version."""
        self.world.apply(delta)
        return self.world.version


#: The worker process's state (set by :func:`_init_worker`; one flight per process).
_STATE: _PlanState | None = None
#: A pool worker's flights (:class:`PlannerPool`): flight id -> state.
_STATES: dict[str, _PlanState] = {}


def _init_worker(obstacles: ObstacleSet | World, config: PlannerConfig, bounds: Bounds | None, seed: int,
                 parent_pid: int | None = None, pdeathsig: bool = False) -> None:
    global _STATE
    # The parent owns this process: a terminal Ctrl-C (SIGINT to the whole process group) is the
    # parent's to handle — it holds the vehicle, then shuts this worker down.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:  # and a parent killed outright takes this worker with it
        bind_to_parent(parent_pid, pdeathsig=pdeathsig)
    _STATE = _PlanState(obstacles, config, bounds, seed)


def _worker_ready() -> tuple[int, float]:
    """The worker's pid and its warm-up time (the state is built by the initializer)."""
    return os.getpid(), 0.0 if _STATE is None else _STATE.warm_up_s


def _init_pool_worker(parent_pid: int | None = None, pdeathsig: bool = False) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        bind_to_parent(parent_pid, pdeathsig=pdeathsig)


def _pool_register(key: str, world: bytes, config: PlannerConfig, bounds: Bounds | None, seed: int) -> tuple[int, float]:
    st = _STATES[key] = _PlanState(pickle.loads(world), config, bounds, seed)
    return os.getpid(), st.warm_up_s


def _pool_step(key: str, goal_ne: np.ndarray, current_ne: np.ndarray, previous_ne: np.ndarray | None) -> Step:
    return _STATES[key].step(goal_ne, current_ne, previous_ne)


def _pool_apply(key: str, delta: WorldDelta) -> int:
    return _STATES[key].apply(delta)


def _pool_drop(key: str) -> None:
    _STATES.pop(key, None)


class PlannerPool:
    """``workers`` planner processes shared by several flights (a fleet). Each flight is placed
    on one of them, round robin, and stays there; :meth:`close` stops them all."""

    def __init__(self, workers: int, start_method: str = "spawn") -> None:
        self.workers = max(1, int(workers))
        self.start_method = start_method
        self._executors: list[concurrent.futures.ProcessPoolExecutor | None] = [None] * self.workers
        self._placed = 0

    def place(self) -> tuple[concurrent.futures.ProcessPoolExecutor, str]:
        """The executor (one process, tasks in order) for a new flight, and the flight's id."""
        i = self._placed % self.workers
        self._placed += 1
        ex = self._executors[i]
        if ex is None:
            ctx = multiprocessing.get_context(self.start_method)
            ex = self._executors[i] = concurrent.futures.ProcessPoolExecutor(
                max_workers=1, mp_context=ctx, initializer=_init_pool_worker, initargs=(os.getpid(), pdeathsig_safe()))
        return ex, f"flight-{self._placed}"

    def close(self) -> None:
        for i, ex in enumerate(self._executors):
            self._executors[i] = None
            if ex is not None:
                try:
                    ex.shutdown(wait=True, cancel_futures=True)
                except Exception as exc:  # noqa: BLE001 — cleanup
                    log.warning("planner pool shutdown: %s", exc)


def _worker_step(goal_ne: np.ndarray, current_ne: np.ndarray, previous_ne: np.ndarray | None) -> Step:
    assert _STATE is not None, "the planner worker was not initialised"
    return _STATE.step(goal_ne, current_ne, previous_ne)


def _worker_apply(delta: WorldDelta) -> int:
    assert _STATE is not None, "the planner worker was not initialised"
    return _STATE.apply(delta)


class PlannerWorker:
    """Runs the planning steps of one flight off the event loop (see the module docstring).

    Use as ``async with PlannerWorker(...) as w: step = await w.step(goal, cur, prev)``, or call
    :meth:`start` / :meth:`close` yourself (``close`` is idempotent and never raises). World
    changes: ``await w.update(world)`` (a :class:`~companion.world.World` that started from the
    same obstacle set, e.g. ``World.of(obstacles)``) or ``await w.apply(delta)``.
    """

    def __init__(self, obstacles: ObstacleSet, config: PlannerConfig, bounds: Bounds | None, seed: int,
                 use_process: bool = True, start_method: str = "spawn", pool: PlannerPool | None = None) -> None:
        self._args = (obstacles, config, bounds, seed)
        #: a shared pool (a fleet): this flight's planner lives in one of its processes under ``_key``
        self._shared = pool if use_process else None
        self._key: str | None = None
        self.use_process = use_process
        self.start_method = start_method
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None
        self._ready: concurrent.futures.Future | None = None
        self._local: _PlanState | None = None
        #: the parent's copy of the worker's world replica (deltas applied here too, so a thread
        #: that takes over from a dead process starts from the same world)
        self._mirror = World.of(obstacles)
        self.pid: int | None = None
        #: the worker's warm-up of the compiled step, seconds (0 until ready, and in thread mode)
        self.warm_up_s = 0.0
        #: "process" or "thread": where the steps actually run (a failed start falls back).
        self.mode = "process" if use_process else "thread"
        self.fallback_reason: str | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the worker process (returns at once; spawning takes ~0.5 s of the other core).

        The first :meth:`step` (or :meth:`wait_ready`) waits until it is up."""
        if self._pool is not None or self.mode == "thread":
            return
        if self._shared is not None:
            try:
                self._pool, self._key = self._shared.place()
                # the replica as it is now: a submitted task's arguments are pickled later, by the
                # executor's feeder thread, when deltas may already have moved the mirror on
                world = pickle.dumps(self._mirror)
                self._ready = self._pool.submit(_pool_register, self._key, world, *self._args[1:])
            except (OSError, ValueError, NotImplementedError, ImportError, RuntimeError) as exc:
                self._to_thread(f"cannot start a planner process ({type(exc).__name__}: {exc})")
            return
        try:
            ctx = multiprocessing.get_context(self.start_method)
            # the one worker is spawned by the submit below, from this thread
            # the replica starts from the parent's mirror: deltas applied before the start count
            initargs = (self._mirror, *self._args[1:], os.getpid(), pdeathsig_safe())
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=1, mp_context=ctx, initializer=_init_worker, initargs=initargs)
            self._ready = self._pool.submit(_worker_ready)  # spawns the process now
        except (OSError, ValueError, NotImplementedError, ImportError) as exc:
            self._to_thread(f"cannot start a planner process ({type(exc).__name__}: {exc})")

    async def wait_ready(self, timeout_s: float = 120.0) -> None:
        """Wait until the worker process runs its initializer, which builds the planner and
        warms the compiled step up (no-op in thread mode). The timeout allows a cold compile
        (~10–20 s on a loaded 2-core machine; later runs load numba's cache in under 1 s)."""
        self.start()
        if self.mode == "thread" or self._ready is None:
            return
        try:
            async with asyncio.timeout(timeout_s):
                self.pid, self.warm_up_s = await asyncio.wrap_future(self._ready)
        except (BrokenProcessPool, OSError, TimeoutError) as exc:
            self._to_thread(f"the planner process did not start ({type(exc).__name__}: {exc})")

    def close(self) -> None:
        """Stop the worker process and wait for it to exit (idempotent)."""
        pool, self._pool = self._pool, None
        if pool is not None and self._key is not None:  # a shared pool's process: only forget this flight
            try:
                pool.submit(_pool_drop, self._key)
            except Exception:  # noqa: BLE001 — the pool is closing anyway
                pass
            return
        if pool is not None:
            try:
                pool.shutdown(wait=True, cancel_futures=True)
            except Exception as exc:  # noqa: BLE001 — cleanup must not mask the flight's own outcome
                log.warning("planner worker shutdown: %s", exc)

    async def __aenter__(self) -> "PlannerWorker":
        self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        self.close()

    def _to_thread(self, reason: str) -> None:
        log.warning("%s; planning in a thread instead (setpoint gaps may grow)", reason)
        self.fallback_reason = reason
        self.mode = "thread"
        self.close()

    # ------------------------------------------------------------------ steps
    async def step(self, goal_ne: np.ndarray, current_ne: np.ndarray, previous_ne: np.ndarray | None) -> Step:
        """One planning step; ``goal_ne``, ``current_ne``, ``previous_ne`` are (2,) metres NED."""
        goal = np.asarray(goal_ne, dtype=float).reshape(2)
        cur = np.asarray(current_ne, dtype=float).reshape(2)
        prev = None if previous_ne is None else np.asarray(previous_ne, dtype=float).reshape(2)
        if self.mode == "process":
            if self.pid is None:
                await self.wait_ready()
            if self.mode == "process" and self._pool is not None:
                loop = asyncio.get_running_loop()
                try:
                    if self._key is not None:
                        return await loop.run_in_executor(self._pool, _pool_step, self._key, goal, cur, prev)
                    return await loop.run_in_executor(self._pool, _worker_step, goal, cur, prev)
                except BrokenProcessPool as exc:
                    # The generator's state died with the process: a fresh one keeps the vehicle
                    # flying (determinism is lost for the rest of this flight; the log says why).
                    self._to_thread(f"the planner process died ({exc})")
                    _, config, bounds, seed = self._args
                    self._local = _PlanState(self._mirror, config, bounds, seed + 1)
        if self._local is None:
            _, config, bounds, seed = self._args
            self._local = _PlanState(self._mirror, config, bounds, seed)
        return await asyncio.to_thread(self._local.step, goal, cur, prev)

    # ------------------------------------------------------------------ world changes
    @property
    def world_version(self) -> int:
        """The version of the world the worker plans in (of the world :meth:`update` follows)."""
        return self._mirror.version

    async def update(self, world: World) -> WorldDelta | None:
        """Send ``world``'s changes since :attr:`world_version` (``world`` must have started from
        the same obstacle set as this worker); None, and nothing sent, when there are none."""
        if world.version == self._mirror.version:
            return None
        delta = world.delta_since(self._mirror.version)
        await self.apply(delta)
        return delta

    async def apply(self, delta: WorldDelta) -> None:
        """Apply ``delta`` (from :attr:`world_version`) to the worker's replica before its next step."""
        self._mirror.apply(delta)  # raises (sending nothing) on a delta from another version
        if self.mode == "process" and self._pool is not None:
            if self.pid is None:
                await self.wait_ready()
            if self.mode == "process" and self._pool is not None:
                loop = asyncio.get_running_loop()
                try:
                    if self._key is not None:
                        await loop.run_in_executor(self._pool, _pool_apply, self._key, delta)
                    else:
                        await loop.run_in_executor(self._pool, _worker_apply, delta)
                except BrokenProcessPool as exc:  # the next step falls back to a thread on the mirror
                    self._to_thread(f"the planner process died ({exc})")
                    _, config, bounds, seed = self._args
                    self._local = _PlanState(self._mirror, config, bounds, seed + 1)
