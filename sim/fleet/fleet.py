"""Several mock vehicles on one event loop, and the fleet's truth: how close they came to each other.

`MockFleet` starts one `MockVehicle` per config (each its own UDP endpoint and sysid) and one
monitor task that samples every vehicle's TRUE position (its `state` snapshot, local NED about its
own home) at `sample_hz` of simulated time, puts them into one common frame — local NED about the
first vehicle's home (`fleet.origin`), through ECEF, exact on the WGS-84 ellipsoid — and records
the minimum pair distance (3-D: at one altitude it is the horizontal distance; a vehicle flying
over one that landed is its altitude apart), the pair and the time, and the separation violations
(a pair going below `separation_m`, counted once per episode). Every sample counts, also while
vehicles sit on the ground: before take-off the minimum separation is the home spacing.

The sample time is the first vehicle's simulated clock; each vehicle's position is the one of its
latest snapshot (the vehicles step their own clocks on the same loop, a tick apart at most).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
from typing import Any, Sequence

import numpy as np
import pymap3d

from ..config import VehicleConfig
from ..log import TruthLog
from ..world.traffic import TrafficSet
from ..vehicle import MockVehicle

FLEET_LOG_RATE_HZ = 5.0     # fleet_sample records per simulated second at most
MIN_TICK_WALL_S = 0.002


def min_pair_distance(points: Any) -> tuple[float, int, int]:
    """The closest pair of (N, 2) or (N, 3) points: (distance, i, j) with i < j; (inf, -1, -1) for N < 2."""
    p = np.asarray(points, dtype=float)
    n = len(p) if p.ndim >= 2 else p.size // 2
    if n < 2:
        return math.inf, -1, -1
    p = p.reshape(n, -1)
    d = np.sqrt(np.sum((p[:, None, :] - p[None, :, :]) ** 2, axis=-1))
    d[np.tril_indices(n)] = np.inf
    k = int(np.argmin(d))
    i, j = divmod(k, n)
    return float(d[i, j]), i, j


def _to_common(home: tuple[float, float, float], origin: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) with common_ned = A @ ned + b: NED about `home` -> ECEF -> NED about `origin` is affine."""
    def f(ned: np.ndarray) -> np.ndarray:
        x, y, z = pymap3d.ned2ecef(ned[0], ned[1], ned[2], *home)
        n, e, d = pymap3d.ecef2ned(x, y, z, *origin)
        return np.array([float(n), float(e), float(d)])
    # unit steps of 1 km keep the differences well above the float noise of ECEF coordinates
    b = f(np.zeros(3))
    a = np.column_stack([(f(1000.0 * np.eye(3)[k]) - b) / 1000.0 for k in range(3)])
    return a, b


class MockFleet:
    """`async with MockFleet([cfg1, cfg2, ...]) as fleet:` — every vehicle running, the truth sampled."""

    def __init__(self, configs: Sequence[VehicleConfig], separation_m: float = 5.0, log_path: str | None = None,
                 traffic: TrafficSet | None = None, sample_hz: float = 20.0):
        configs = list(configs)
        if not configs:
            raise ValueError("a fleet needs at least one vehicle config")
        sysids = [c.sysid for c in configs]
        dup = sorted({s for s in sysids if sysids.count(s) > 1})
        if dup:
            raise ValueError(f"duplicate sysid {dup[0]} in the fleet (every vehicle needs its own)")
        speedups = {c.speedup for c in configs}
        if len(speedups) != 1:
            raise ValueError(f"all vehicles of a fleet must share one speedup, got {sorted(speedups)}")
        for name, value in (("separation_m", separation_m), ("sample_hz", sample_hz)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0, got {value!r}")
        if traffic is not None and not isinstance(traffic, TrafficSet):
            raise ValueError(f"traffic must be a TrafficSet or None, got {type(traffic).__name__}")
        if traffic is not None:
            configs = [c if c.traffic is not None else dataclasses.replace(c, traffic=traffic) for c in configs]
        self.configs = configs
        self.separation_m = float(separation_m)
        self.sample_hz = float(sample_hz)
        self.log_path = log_path
        self.speedup = configs[0].speedup
        self.vehicles: list[MockVehicle] = [MockVehicle(c) for c in configs]
        self.sysids = sysids
        h = configs[0].home
        self.origin: tuple[float, float, float] = (h[0], h[1], h[2])
        maps = [_to_common((c.home[0], c.home[1], c.home[2]), self.origin) for c in configs]
        self._a = np.stack([m[0] for m in maps])        # (N, 3, 3)
        self._b = np.stack([m[1] for m in maps])        # (N, 3)
        self._times: list[float] = []
        self._positions: list[np.ndarray] = []          # per sample (N, 3): north_m, east_m, down_m (common)
        self.min_separation_m = math.inf
        self.min_separation_pair: tuple[int, int] | None = None
        self.min_separation_t_s: float | None = None
        self.separation_violations = 0
        self._below = np.zeros((len(configs), len(configs)), dtype=bool)
        self._next_log_s = 0.0
        self._log: TruthLog | None = None
        self._stack: contextlib.AsyncExitStack | None = None
        self._task: asyncio.Task | None = None
        self._closed = False

    # ---------------------------------------------------------------------------------------
    # lifecycle

    async def __aenter__(self) -> "MockFleet":
        stack = contextlib.AsyncExitStack()
        try:
            if self.log_path is not None:
                self._log = TruthLog(self.log_path)
            for v in self.vehicles:
                await stack.enter_async_context(v)
        except BaseException:
            await stack.aclose()
            if self._log is not None:
                self._log.close()
            raise
        self._stack = stack
        if self._log is not None:
            self._log.write({"event": "fleet_start", "separation_m": self.separation_m, "origin": list(self.origin),
                             "speedup": self.speedup, "sample_hz": self.sample_hz,
                             "vehicles": [{"sysid": v.config.sysid, "dialect": v.dialect.name,
                                           "home": list(v.config.home[:3]), "listen": list(v.listen_address)}
                                          for v in self.vehicles]})
        self.sample()
        self._task = asyncio.get_running_loop().create_task(self._monitor(), name="sim-fleet-monitor")
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Stop the monitor (one last sample), close every vehicle (also when one fails), write
        fleet_stop and close the log. Re-raises a monitor or (strict) vehicle failure afterwards."""
        if self._closed:
            return
        self._closed = True
        error: BaseException | None = None
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
            except Exception as exc:  # noqa: BLE001  (the monitor's own bug: report after closing)
                error = exc
            self._task = None
        try:
            if self._stack is not None:
                self.sample()
                await self._stack.aclose()
        except Exception as exc:  # noqa: BLE001
            error = error or exc
        finally:
            if self._log is not None:
                self._log.write({"event": "fleet_stop", **self.summary()})
                self._log.close()
        if error is not None:
            raise error

    async def wait_failed(self) -> None:
        """Return once any (strict) vehicle has failed."""
        waits = [asyncio.ensure_future(v.wait_failed()) for v in self.vehicles]
        try:
            await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for w in waits:
                w.cancel()

    # ---------------------------------------------------------------------------------------
    # the truth

    async def _monitor(self) -> None:
        interval_s = 1.0 / self.sample_hz
        tick = max(MIN_TICK_WALL_S, interval_s / self.speedup / 2)
        next_s = self._times[-1] + interval_s if self._times else 0.0
        while True:
            await asyncio.sleep(tick)
            t = self.vehicles[0].state.time_s
            if t + 1e-9 >= next_s:
                self.sample()
                next_s = next_s + interval_s if next_s + interval_s > t else t + interval_s

    def positions(self) -> np.ndarray:
        """Every vehicle's true position now, (N, 3) north_m, east_m, down_m about `origin`."""
        ned = np.array([[s.north_m, s.east_m, s.down_m] for s in (v.state for v in self.vehicles)])
        return np.einsum("nij,nj->ni", self._a, ned) + self._b

    def sample(self) -> None:
        """Take one sample now (the monitor does this at sample_hz simulated)."""
        t = float(self.vehicles[0].state.time_s)
        if self._times and t <= self._times[-1]:
            return
        pos = self.positions()
        self._times.append(t)
        self._positions.append(pos)
        # 3-D: two vehicles at one altitude are apart horizontally, one flying over another that
        # landed at its goal is its altitude apart (the companion plans in 2-D over the airborne ones)
        d, i, j = min_pair_distance(pos)
        if d < self.min_separation_m:
            self.min_separation_m = d
            self.min_separation_pair = (self.sysids[i], self.sysids[j])
            self.min_separation_t_s = t
        n = len(pos)
        if n >= 2:
            dist = np.sqrt(np.sum((pos[:, None, :] - pos[None, :, :]) ** 2, axis=-1))
            below = np.triu(dist < self.separation_m, k=1)
            self.separation_violations += int(np.count_nonzero(below & ~self._below))
            self._below = below
        if self._log is not None and t + 1e-9 >= self._next_log_s:
            self._next_log_s = t + 1.0 / FLEET_LOG_RATE_HZ
            self._log.write({"event": "fleet_sample", "t_s": round(t, 3),
                             "pos": [[sid, round(float(p[0]), 3), round(float(p[1]), 3), round(float(-p[2]), 3)]
                                     for sid, p in zip(self.sysids, pos)],
                             "min_sep_m": None if not math.isfinite(d) else round(d, 3)})

    @property
    def breaches(self) -> dict[int, int]:
        return {v.config.sysid: v.breach_count for v in self.vehicles}

    @property
    def collisions(self) -> dict[int, int]:
        return {v.config.sysid: v.collision_count for v in self.vehicles}

    @property
    def min_traffic_m(self) -> dict[int, float]:
        return {v.config.sysid: v.min_traffic_distance_m for v in self.vehicles}

    def tracks(self) -> dict[int, np.ndarray]:
        """Per sysid: (K, 3) [t_s, north_m, east_m] in the common frame about `origin`."""
        t = np.asarray(self._times, dtype=float)
        if not self._positions:
            return {sid: np.zeros((0, 3)) for sid in self.sysids}
        pos = np.stack(self._positions)                  # (K, N, 3)
        return {sid: np.column_stack([t, pos[:, k, 0], pos[:, k, 1]]) for k, sid in enumerate(self.sysids)}

    def summary(self) -> dict[str, Any]:
        """The fleet_stop record's fields (inf as None)."""
        def fin(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else round(x, 3)
        return {"min_separation_m": fin(self.min_separation_m),
                "pair": list(self.min_separation_pair) if self.min_separation_pair else None,
                "at_t_s": fin(self.min_separation_t_s), "separation_violations": self.separation_violations,
                "breaches": {str(k): n for k, n in self.breaches.items()},
                "collisions": {str(k): n for k, n in self.collisions.items()},
                "min_traffic_m": {str(k): fin(d) for k, d in self.min_traffic_m.items()}}

    def vehicle(self, sysid: int) -> MockVehicle:
        return self.vehicles[self.sysids.index(sysid)]
