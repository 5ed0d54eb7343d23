"""A mock fleet in its own process: "the other computer", as SITL instances are.

Several vehicles and the companion flying them in one Python process share one core: the
vehicles' physics, telemetry and the companion's parsing of it all queue on one event loop, and
at speedup 5 six vehicles already delay position reports enough to look like jumps. So the fleet
demo runs :class:`~sim.fleet.MockFleet` in a spawned child process: ``async with
FleetProcess(configs, ...) as fp`` starts it and returns once every vehicle is bound
(``fp.addresses``); leaving stops it and collects the truth (:class:`FleetTruth`). The child
stops by itself when its parent dies (it polls its parent's pid).
"""

from __future__ import annotations

import asyncio
import math
import multiprocessing
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..config import VehicleConfig
from ..world.traffic import TrafficSet


@dataclass
class FleetTruth:
    """What the mock fleet measured: see :class:`~sim.fleet.MockFleet` (same names)."""

    origin: tuple[float, float, float]
    min_separation_m: float = math.inf
    min_separation_pair: tuple[int, int] | None = None
    min_separation_t_s: float | None = None
    separation_violations: int = 0
    breaches: dict[int, int] = field(default_factory=dict)
    collisions: dict[int, int] = field(default_factory=dict)
    min_traffic_m: dict[int, float] = field(default_factory=dict)
    tracks: dict[int, np.ndarray] = field(default_factory=dict)


def _child(conn: Any, configs: list[VehicleConfig], separation_m: float, log_path: str | None,
           traffic: TrafficSet | None, sample_hz: float, parent: int) -> None:
    from .fleet import MockFleet

    async def main() -> None:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()

        def wait_stop() -> None:
            try:
                while os.getppid() == parent:  # the parent died (re-parented): stop with it
                    if conn.poll(0.2):
                        conn.recv()  # "stop" — or EOFError: the parent's end closed (it died)
                        break
            except (EOFError, OSError):
                pass
            finally:
                loop.call_soon_threadsafe(stop.set)

        async with MockFleet(configs, separation_m=separation_m, log_path=log_path, traffic=traffic,
                             sample_hz=sample_hz) as fleet:
            conn.send(("ready", [tuple(v.listen_address[:2]) for v in fleet.vehicles]))
            threading.Thread(target=wait_stop, name="fleet-stop", daemon=True).start()
            await stop.wait()
            fleet.sample()
            truth = FleetTruth(fleet.origin, fleet.min_separation_m, fleet.min_separation_pair,
                               fleet.min_separation_t_s, fleet.separation_violations, dict(fleet.breaches),
                               dict(fleet.collisions), dict(fleet.min_traffic_m), fleet.tracks())
        conn.send(("truth", truth))

    try:
        asyncio.run(main())
    except BaseException as exc:  # noqa: BLE001 — reported to the parent, which raises it
        try:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))
        except Exception:  # noqa: BLE001
            pass


class FleetProcess:
    """``async with FleetProcess(configs, separation_m, log_path, traffic) as fp``: the fleet runs
    in a child process; ``fp.addresses`` [(host, port)] in config order; ``fp.truth`` after exit."""

    def __init__(self, configs: Sequence[VehicleConfig], separation_m: float = 5.0, log_path: str | None = None,
                 traffic: TrafficSet | None = None, sample_hz: float = 20.0, start_timeout_s: float = 60.0) -> None:
        self.configs = list(configs)
        self.args = (separation_m, log_path, traffic, sample_hz)
        self.start_timeout_s = start_timeout_s
        self.addresses: list[tuple[str, int]] = []
        self.truth: FleetTruth | None = None
        self._proc: Any = None
        self._conn: Any = None

    async def _recv(self, timeout_s: float) -> tuple[str, Any]:
        conn = self._conn
        deadline = time.monotonic() + timeout_s
        while not conn.poll(0):
            if time.monotonic() > deadline:
                raise TimeoutError(f"the mock fleet process did not answer in {timeout_s:g} s")
            if not self._proc.is_alive() and not conn.poll(0):
                raise RuntimeError(f"the mock fleet process exited (code {self._proc.exitcode})")
            await asyncio.sleep(0.05)
        return conn.recv()

    async def __aenter__(self) -> "FleetProcess":
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_child, args=(child, self.configs, *self.args, os.getpid()),
                                 name="mock-fleet", daemon=True)
        self._proc.start()
        child.close()
        try:
            kind, value = await self._recv(self.start_timeout_s)
            if kind != "ready":
                raise RuntimeError(f"the mock fleet failed to start: {value}")
            self.addresses = [(str(h), int(p)) for h, p in value]
        except BaseException:
            self._kill()
            raise
        return self

    async def __aexit__(self, *exc: Any) -> None:
        try:
            self._conn.send("stop")
            kind, value = await self._recv(30.0)
            if kind == "truth":
                self.truth = value
            elif exc[0] is None:
                raise RuntimeError(f"the mock fleet failed: {value}")
        finally:
            await asyncio.to_thread(self._proc.join, 10.0)
            self._kill()

    def _kill(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)
        if self._conn is not None:
            self._conn.close()
            self._conn = None
