"""The step rule with sensing: a step is never streamed into space a fresh reading shows occupied.
The plan loop fuses right before the plan and again right before the re-check, so a reading that
arrives while the planner works (here: during the stub planner's step) stops a step through it."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from companion.flight.mission_config import MissionConfig
from companion.flight.plan_loop import PlanLoop
from companion.flight.target_ledger import TargetLedger
from companion.geo.fences import FenceSet
from companion.planning.planner import Step
from companion.sensing import SensorConfig
from tests.sensing.scenes import obstacle_distance, union

pytestmark = pytest.mark.timeout(30)

WALL = union([(5.0, -6.0, 6.0, 6.0)])  # across the way north


class FakeVehicle:
    """Just what the plan loop touches: commanded, trusted, at a fixed place until a target arrives."""

    def __init__(self) -> None:
        self.target = (1, 1)
        self.dialect = SimpleNamespace(name="ArduPilot", hold_mode="BRAKE", guided_mode="GUIDED", is_px4=False)
        self.origin_source = "GPS_GLOBAL_ORIGIN"
        self.time_scale = 1.0
        self.commanding = True
        self.trust = SimpleNamespace(reason=lambda now: None, jumps=0)
        self.state = SimpleNamespace(mode="GUIDED")
        self.pos = np.zeros(2)
        self.setpoint_ne: np.ndarray | None = None
        self.sent: list[tuple[float, float]] = []
        self.now = 100.0
        self.link = None
        self.sink = None
        self.targets = TargetLedger()  # nothing sent through a link: never a late target

    def vehicle_time_s(self, monotonic_s=None) -> float:
        return self.now

    def attach_sensors(self, pose, sink, components=()) -> None:
        self.pose, self.sink = pose, sink

    def position_age_s(self) -> float:
        return 0.0

    def position_ne(self) -> np.ndarray:
        return self.pos.copy()

    def altitude_m(self) -> float:
        return 10.0

    def set_setpoint(self, ne, alt_m) -> None:
        self.setpoint_ne = np.asarray(ne, dtype=float)
        self.sent.append((float(ne[0]), float(ne[1])))
        self.pos = self.setpoint_ne.copy()  # arrives at once

    def hold_here(self) -> None:
        self.setpoint_ne = self.pos.copy()


class StubPlanner:
    """Step 1 goes straight north through where the wall is; a reading of the wall arrives while
    it "plans". Then a step east (clear), then the test ends."""

    def __init__(self, loop: PlanLoop, vehicle: FakeVehicle) -> None:
        self.loop, self.v, self.calls = loop, vehicle, 0
        self.world_versions: list[int] = []

    async def update(self, world) -> None:
        self.world_versions.append(world.version)

    async def step(self, goal, cur, previous):
        self.calls += 1
        if self.calls == 1:
            v = self.v
            v.pose.add_position(v.now - 0.05, 0.0, 0.0)
            v.pose.add_yaw(v.now - 0.05, math.radians(20.0))
            v.sink(obstacle_distance(WALL, (0.0, 0.0), math.radians(20.0), t_s=v.now - 0.02), v.now)
            return Step(np.array([9.0, 0.0]), False, True, 0.0, 1, 0, 0.001)
        if self.calls == 2:
            return Step(np.array([0.0, 3.0]), False, True, 0.0, 1, 0, 0.001)
        raise _Done


class _Done(Exception):
    pass


async def test_a_reading_that_arrives_during_the_step_stops_a_step_through_it():
    v = FakeVehicle()
    cfg = MissionConfig(sensors=SensorConfig(stale_s=5.0))
    loop = PlanLoop(v, FenceSet(), np.array([[20.0, 0.0]]), cfg)  # type: ignore[arg-type]
    loop.planner = StubPlanner(loop, v)  # type: ignore[assignment]
    with pytest.raises(_Done):
        await loop._fly_leg(np.array([20.0, 0.0]), 10.0)
    assert (9.0, 0.0) not in v.sent  # planned before the reading, re-checked after it: never streamed
    assert v.sent == [(0.0, 3.0)]
    cycles = [r for r in loop.flog.records if r["kind"] == "cycle"]
    assert cycles[0]["clear"] is False and cycles[1]["clear"] is True
    assert loop.world.dynamic and all(o.source == "sensor" for o in loop.world.dynamic)
    # the next plan was made on the world with the wall: fused, then shipped before the step
    assert loop.planner.world_versions[-1] == loop.world.version > 0
    assert loop.result.fuse_times_s and len(loop.result.fuse_times_s) == len(loop.result.plan_times_s)


async def test_sensors_lost_holds_and_gives_up_with_exit_11():
    from companion.exits import EXIT_SENSORS
    from companion.flight.errors import SensorsLost

    v = FakeVehicle()
    holds: list = []

    async def hold() -> None:
        holds.append(v.now)

    v.hold = hold  # type: ignore[attr-defined]
    cfg = MissionConfig(rate_hz=50.0, sensors=SensorConfig(stale_s=1.0, give_up_s=2.0))
    loop = PlanLoop(v, FenceSet(), np.array([[20.0, 0.0]]), cfg)  # type: ignore[arg-type]
    loop.planner = StubPlanner(loop, v)  # type: ignore[assignment]
    loop.watch = SimpleNamespace(own_mode_change=lambda: None)  # type: ignore[assignment]
    v.now += 1.5  # no reading ever: stale

    async def clock():
        while True:
            await __import__("asyncio").sleep(0.005)
            v.now += 0.1

    import asyncio
    tick = asyncio.create_task(clock())
    try:
        with pytest.raises(SensorsLost) as err:
            await loop._fly_leg(np.array([20.0, 0.0]), 10.0)
    finally:
        tick.cancel()
        await asyncio.gather(tick, return_exceptions=True)
    assert err.value.exit_code == EXIT_SENSORS == 11 and "sensors lost" in str(err.value)
    assert holds and v.sent == [] and loop.planner.calls == 0
    ev = [e for e in loop.result.events if e["event"] == "sensors_lost"]
    assert ev and "no proximity reading" in ev[0]["reason"]
