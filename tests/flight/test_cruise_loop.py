"""The continuous-flight loop (companion/flight/cruise_loop.py) against a scripted vehicle and
planner: steps are planned from the end of the route, every streamed target is checked from the
measured position, and a vehicle gone wide of the route gets a fresh route from where it is."""

from __future__ import annotations

import asyncio
import math
from types import SimpleNamespace

import numpy as np
import pytest
from shapely.geometry import LineString, box

from companion.flight.cruise import Pace
from companion.flight.cruise_loop import ARRIVED, Cruising
from companion.flight.failsafes import FailsafeConfig, StuckDetector
from companion.flight.flightlog import FlightLog
from companion.flight.mission_config import MissionConfig
from companion.flight.mission_result import MissionResult
from companion.geo.obstacles import ObstacleSet
from companion.planning.planner import Step

ZONE = (20.0, -30.0, 30.0, -4.0)   # north 20..30, east -30..-4: beside a route along east = 0
GOAL = np.array([60.0, 0.0])


class _Vehicle:
    """Moves 0.6 m towards its target per setpoint tick (about 6 m/s at 10 Hz), no lag."""

    def __init__(self) -> None:
        self.pos = np.zeros(2)
        self.setpoint_ne: np.ndarray | None = None
        self.t = 0.0
        self.commanding = True
        self.dialect = SimpleNamespace(is_px4=False)
        self.trust = SimpleNamespace(reason=lambda now: None)
        self.state = SimpleNamespace(velocity_ned=(0.0, 0.0, 0.0), mode="GUIDED", tilt_rad=None)
        self.teleport: tuple[float, np.ndarray] | None = None

    def position_age_s(self) -> float:
        return 0.0

    def vehicle_time_s(self) -> float:
        return self.t

    def position_ne(self) -> np.ndarray:
        return self.pos.copy()

    def tick(self) -> None:
        self.t += 0.1
        if self.teleport is not None and self.t >= self.teleport[0]:
            self.pos, self.teleport = self.teleport[1].copy(), None
            return
        if self.setpoint_ne is not None:
            way = self.setpoint_ne - self.pos
            d = float(np.hypot(*way))
            step = way if d <= 0.6 else way * (0.6 / d)
            self.pos = self.pos + step
            self.state.velocity_ned = (step[0] * 10, step[1] * 10, 0.0)


class _Planner:
    """Steps 5 m straight towards the goal (the goal itself once within 5 m); records each start."""

    def __init__(self) -> None:
        self.starts: list[np.ndarray] = []

    async def step(self, goal, current, previous) -> Step:
        self.starts.append(np.array(current, dtype=float))
        way = goal - current
        d = float(np.hypot(*way))
        nxt = goal.copy() if d <= 5.0 else current + way * (5.0 / d)
        return Step(nxt, d <= 5.0, True, 0.0, 0, 1, 1e-3, cost_to_go_m=d)


class _Loop(Cruising):
    def __init__(self) -> None:
        self.vehicle = _Vehicle()
        self.cfg = MissionConfig()
        self.flog = FlightLog(None)
        self.stuck = StuckDetector(FailsafeConfig(), clock=self.vehicle.vehicle_time_s)
        self.result = MissionResult(legs=1)
        self.planner = _Planner()
        self._leg = 0
        self._last_plan_s = math.nan
        self._obs = ObstacleSet.from_rects(np.array([ZONE]), margin_m=2.0)
        self.streamed: list[tuple[np.ndarray, np.ndarray]] = []
        self.velocities: list[np.ndarray | None] = []

    @property
    def obstacles(self) -> ObstacleSet:
        return self._obs

    async def _sync_world(self) -> None:
        return None

    def step_is_clear(self, a, b) -> bool:
        return bool(self._obs.steps_valid(np.asarray(a, float), np.asarray(b, float)[None])[0])

    def _admitted(self, current, target) -> bool:
        return True

    def _stream(self, current, target, alt_m, vel_ne=None) -> None:
        self.streamed.append((np.array(current), np.array(target)))
        self.velocities.append(None if vel_ne is None else np.array(vel_ne))
        self.vehicle.setpoint_ne = np.array(target)


async def _fly(loop: _Loop, monkeypatch) -> str:
    """One vehicle tick per setpoint tick of the loop (its ``asyncio.sleep``), deterministic."""
    import companion.flight.cruise_loop as cl

    real_sleep = asyncio.sleep

    async def tick(_dt: float) -> None:
        loop.vehicle.tick()
        await real_sleep(0)

    monkeypatch.setattr(cl, "asyncio", SimpleNamespace(sleep=tick))
    async with asyncio.timeout(20):
        return await loop._cruise(GOAL, 10.0, Pace(5.0, 5.0, 2.5, "test"))


def _clear_of_margin(a, b) -> bool:
    return box(*ZONE).distance(LineString([a, b]) if not np.array_equal(a, b) else LineString([a, a + 1e-9])) >= 2.0 - 1e-9


async def test_it_plans_from_the_end_of_the_route_and_checks_every_target_from_the_vehicle(monkeypatch):
    loop = _Loop()
    assert await _fly(loop, monkeypatch) == ARRIVED
    starts = loop.planner.starts
    # every step after the first is planned from where the previous one ended, 5 m further on
    assert len(starts) >= 10
    assert all(np.allclose(b - a, [5.0, 0.0]) for a, b in zip(starts, starts[1:-1]))
    # handed over: many targets streamed, none of them a planned step the vehicle stopped at
    assert len(loop.streamed) > 3 * len(starts)
    assert all(_clear_of_margin(p, t) for p, t in loop.streamed)


async def test_a_vehicle_gone_wide_gets_a_fresh_route_from_where_it_is(monkeypatch):
    loop = _Loop()
    # at 2 s (about 12 m along) a gust puts it south-west of the zone, where no carrot on the
    # route (east = 0) can be seen past the zone's margin, while the straight way to the goal is clear
    wide = np.array([25.0, -40.0])
    loop.vehicle.teleport = (2.0, wide)
    result = await _fly(loop, monkeypatch)
    assert result == ARRIVED
    # the planner was asked for a step from the measured position (a fresh route), not only
    # from the end of the old one
    assert any(np.allclose(s, wide, atol=1.0) for s in loop.planner.starts)
    assert all(_clear_of_margin(p, t) for p, t in loop.streamed)


async def test_targets_carry_the_trajectorys_velocity_within_the_limits(monkeypatch):
    loop = _Loop()
    assert await _fly(loop, monkeypatch) == ARRIVED
    vels = [v for v in loop.velocities if v is not None]
    assert len(vels) == len(loop.velocities)           # position + velocity targets by default
    speeds = np.hypot(*np.asarray(vels).T)
    assert speeds.max() <= 5.0 + 1e-9                   # the pace's speed
    assert speeds.max() > 2.0                           # and it does fly


async def test_position_only_carrots_are_still_there(monkeypatch):
    from dataclasses import replace

    from companion.flight.cruise import CruiseConfig

    loop = _Loop()
    loop.cfg = replace(loop.cfg, cruise=CruiseConfig(feed_forward=False))
    assert await _fly(loop, monkeypatch) == ARRIVED
    assert all(v is None for v in loop.velocities)
    assert all(_clear_of_margin(p, t) for p, t in loop.streamed)


def test_the_lean_governor_slows_a_saturated_vehicle_and_gives_the_speed_back():
    import math

    from companion.flight.cruise_loop import LeanGovernor
    from companion.flight.trajectory import Limits

    tuned = []
    course = SimpleNamespace(retune=tuned.append)
    pl = SimpleNamespace(flog=SimpleNamespace(write=lambda *a, **k: None))
    lim = Limits(5.0, 2.0, 2.0, 3.0)
    g = LeanGovernor(math.radians(30.0), hover_tilt_rad=math.radians(22.0))
    g.observe(pl, course, lim, math.radians(20.0), 4.8, 0.0)
    assert tuned == []  # well inside the limit: nothing to do
    g.observe(pl, course, lim, math.radians(29.0), 2.0, 1.0)
    assert tuned[-1].speed_mps == 2.5  # saturated at 2 m/s over the ground: ask 0.5 m/s more
    g.observe(pl, course, lim, math.radians(20.0), 2.4, 1.5)
    assert len(tuned) == 1  # at most one change a second
    for k, want in enumerate((3.0, 3.5, 4.0, 4.5, 5.0)):
        g.observe(pl, course, lim, math.radians(24.0), 3.0, 2.0 + k)  # below half-way from 22° to 30°
        assert tuned[-1].speed_mps == want
    assert g.speed_mps is None and LeanGovernor(None).limits(lim) is lim


def test_the_lean_governor_leaves_a_vehicle_on_its_planned_speed_alone():
    """In a wind, at its tilt limit but as fast as the trajectory plans where it is (accelerating),
    the vehicle is not behind: nothing governed; behind the planned speed at the same lean, it is.
    In calm air (PX4 SIH cruises 10 m/s at 45° of 45°) nothing is governed at all."""
    import math

    from companion.flight.cruise_loop import LeanGovernor
    from companion.flight.trajectory import Limits

    tuned = []
    course = SimpleNamespace(retune=tuned.append)
    pl = SimpleNamespace(flog=SimpleNamespace(write=lambda *a, **k: None))
    lim = Limits(10.0, 2.5, 2.5, 1.0)
    g = LeanGovernor(math.radians(45.0), hover_tilt_rad=math.radians(20.0))
    for k, (ground, planned) in enumerate(((4.0, 4.2), (6.5, 6.8), (9.8, 10.0))):
        g.observe(pl, course, lim, math.radians(44.0), ground, float(k), planned_mps=planned)
    assert tuned == [] and g.speed_mps is None
    g.observe(pl, course, lim, math.radians(44.0), 6.0, 5.0, planned_mps=10.0)
    assert tuned[-1].speed_mps == 6.5
    calm = LeanGovernor(math.radians(45.0), hover_tilt_rad=math.radians(1.0))
    calm.observe(pl, course, lim, math.radians(44.0), 4.0, 10.0, planned_mps=10.0)
    assert len(tuned) == 1 and calm.speed_mps is None


def test_the_lean_governor_slows_a_saturated_vehicle_blown_off_its_route():
    """On its planned speed along the route but pushed 3 m across it at the lean limit (into a wind
    the airspeed, so the drag, grows with the ground speed): slower, once a second, to 1 m/s at
    least; off the route below the lean limit, or near the route, or in calm air, nothing."""
    import math

    from companion.flight.cruise_loop import LeanGovernor
    from companion.flight.trajectory import Limits

    tuned = []
    course = SimpleNamespace(retune=tuned.append)
    pl = SimpleNamespace(flog=SimpleNamespace(write=lambda *a, **k: None))
    lim = Limits(5.0, 2.0, 2.0, 3.0)
    g = LeanGovernor(math.radians(30.0), hover_tilt_rad=math.radians(22.0))
    g.observe(pl, course, lim, math.radians(29.5), 2.8, 0.0, planned_mps=2.8, off_route_m=0.6)
    g.observe(pl, course, lim, math.radians(20.0), 2.8, 1.0, planned_mps=2.8, off_route_m=3.0)
    assert tuned == []
    g.observe(pl, course, lim, math.radians(29.5), 2.8, 2.0, planned_mps=2.8, off_route_m=3.0)
    assert tuned[-1].speed_mps == pytest.approx(2.3)
    for k in range(4):
        g.observe(pl, course, lim, math.radians(29.5), 2.8, 3.0 + k, planned_mps=2.3, off_route_m=3.0)
    assert tuned[-1].speed_mps == 1.0 and len(tuned) == 4
    calm = LeanGovernor(math.radians(45.0), hover_tilt_rad=math.radians(1.0))  # PX4 in a calm corner at 10 m/s
    calm.observe(pl, course, Limits(10.0, 3.0, 3.0, 1.0), math.radians(44.0), 6.0, 10.0, planned_mps=6.0,
                 off_route_m=2.4)
    assert len(tuned) == 4 and calm.speed_mps is None
