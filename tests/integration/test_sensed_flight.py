"""Flying a world the vehicle discovers (issue 12): the mock vehicle holds obstacles no fence file
has and reads them with its 360° proximity sensor; the companion fuses OBSTACLE_DISTANCE /
DISTANCE_SENSOR into its world and flies around them. Loopback against the mock vehicle, the
truth from its collision count and track."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
import shapely

from companion.exits import EXIT_OK, EXIT_SENSORS
from companion.flight.commands import FlyOptions, fly_async
from companion.flight.failsafes import FailsafeConfig
from companion.flight.flightlog import FlightLog
from companion.flight.mission import FLIGHT_TRACKING_BUDGET_M, MissionConfig
from companion.planning.config import PlannerConfig
from companion.sensing import SensorConfig
from sim import MockVehicle, VehicleConfig
from sim.physics.tracking import PX4_TRACKING

pytestmark = [pytest.mark.timeout(150), pytest.mark.slow]

SPEEDUP = 10.0
MARGIN_M = 2.0
GOAL_NE = (60.0, 0.0)
SENSOR_RANGE_M = 12.0  # the mock's proximity range (VehicleConfig.sensor_range_m's default)
WALL = (30.0, -12.0, 33.0, 12.0)  # north 30–33 m, east ±12 m: across the straight route, in no fence file


def _mission(sensors: SensorConfig | None = None, **kw) -> MissionConfig:
    return MissionConfig(planner=PlannerConfig(profile="guided", sensing="known", margin_m=MARGIN_M,
                                               tracking_budget_m=FLIGHT_TRACKING_BUDGET_M),
                         time_scale=SPEEDUP, failsafe=FailsafeConfig(), sensors=sensors or SensorConfig(), **kw)


async def _fly(dialect: str, mcfg: MissionConfig, *, seed: int = 0, unmapped=(WALL,), log=None, **vkw):
    # heading 30° at home: PX4 keeps it (OFFBOARD, yaw ignored), ArduCopter turns to the travel: yaw ≠ 0 in both
    cfg = VehicleConfig(dialect=dialect, speedup=SPEEDUP, out=None, listen=("127.0.0.1", 0), seed=seed,
                        unmapped=unmapped, home=(47.3977, 8.5456, 488.0, 30.0), **vkw)
    running: dict = {}
    async with asyncio.timeout(140):
        async with MockVehicle(cfg) as v:
            opts = FlyOptions(connect=f"udpout:127.0.0.1:{v.listen_address[1]}", goal_ne=GOAL_NE, mission_cfg=mcfg,
                              allow_no_fences=True, log_path=log)
            result = await fly_async(opts, running=running)
            track = np.array([(n, e) for _, n, e, _ in v.track])
            return result, v.collision_count, track, running.get("runner")


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_a_flight_through_an_unmapped_wall_arrives_without_a_collision(dialect):
    result, collisions, track, runner = await _fly(dialect, _mission())
    assert result.exit_code == EXIT_OK, result.reason
    assert collisions == 0
    wall = shapely.box(*WALL)
    assert float(np.min(shapely.distance(shapely.points(track), wall))) > MARGIN_M - FLIGHT_TRACKING_BUDGET_M - 0.5
    assert np.hypot(*(track[-1] - np.array(GOAL_NE))) < 2.0
    assert result.sensing and result.obstacles_discovered >= 1 and result.sensor_readings > 100
    assert "sensed" in result.summary() and "obstacles from" in result.summary()["sensed"]
    fused = [o.shape.to_shapely() for o in runner.world.dynamic if o.source == "sensor"]
    assert fused and shapely.Point(WALL[0], 0.0).within(shapely.union_all(fused).buffer(1.0))  # the face met
    # the summary's clearance to what was sensed stands apart from the zones' (here: none known)
    sm = result.summary()
    oracle = float(np.min(shapely.distance(shapely.points(result.track_ne), shapely.union_all(fused))))
    assert sm["min_sensed_clearance_m"] == pytest.approx(oracle, abs=0.02)
    if dialect == "px4":
        # OBSTACLE_DISTANCE's 5° beams: what was fused lies on the wall, within a cell, the pad and
        # the error of the estimate it was placed from (PX4's drifts: 0.2 m per axis, 3 sigma)
        drift = 3 * PX4_TRACKING.ekf_h_sigma_m * np.sqrt(2)
        assert all(f.within(wall.buffer(1.0 + drift)) for f in fused)
    else:
        # ArduPilot's 45° sectors: a reading is the nearest hit somewhere on its arc, so a fused box
        # lies within the arc's chord (2 R sin 22.5°) of the wall, never on the way the vehicle flew
        chord = 2 * SENSOR_RANGE_M * np.sin(np.radians(22.5))
        assert all(f.within(wall.buffer(chord + 1.0)) for f in fused)
        assert min(f.distance(shapely.LineString(track)) for f in fused) > MARGIN_M - FLIGHT_TRACKING_BUDGET_M - 0.5
    assert runner.planner.world_version == runner.world.version


def _side(track: np.ndarray) -> float:
    """East of the track where it passes the wall's latitude (which end it went round)."""
    k = int(np.argmin(np.abs(track[:, 0] - 31.5)))
    return float(track[k, 1])


async def test_a_sensor_outage_holds_with_the_reason_and_resumes():
    # 8 s of vehicle time with no sensor message, mid-flight (takeoff takes ~10 s)
    result, collisions, track, runner = await _fly("ardupilot", _mission(), sensor_outage=(25.0, 8.0))
    assert result.exit_code == EXIT_OK, result.reason
    assert collisions == 0
    names = [e["event"] for e in result.events]
    assert "sensors_lost" in names and "sensors_back" in names
    lost = next(e for e in result.events if e["event"] == "sensors_lost")
    assert "no proximity reading" in lost["reason"]
    assert any("sensors lost" in text for _, text in runner.gcs.sent)


async def test_a_sensor_stream_that_never_comes_back_exits_11():
    mcfg = _mission(SensorConfig(give_up_s=5.0))
    result, collisions, _, runner = await _fly("ardupilot", mcfg, sensor_outage=(25.0, 1000.0))
    assert result.exit_code == EXIT_SENSORS == 11, result.reason
    assert "sensors lost" in result.reason and collisions == 0
    assert [e["event"] for e in result.events].count("sensors_lost") == 1


async def test_same_seed_same_flight():
    # PX4's 72-beam OBSTACLE_DISTANCE: ArduPilot's 8 sectors place each reading over a 45° arc,
    # which makes the wall's near end look longer (the arcs test above)
    wall = (30.0, -6.0, 33.0, 18.0)  # shorter round the west end: a wall with no tie to break
    runs = [await _fly("px4", _mission(), seed=5, unmapped=(wall,)) for _ in range(2)]
    (a, ca, ta, ra), (b, cb, tb, rb) = runs
    assert a.exit_code == b.exit_code == EXIT_OK and ca == cb == 0
    assert a.obstacles_discovered == b.obstacles_discovered
    # the same way round the same wall; the loopback's timing is the wall clock's, so not bit for bit
    assert _side(ta) < -6.0 and _side(tb) < -6.0
    assert shapely.hausdorff_distance(shapely.LineString(ta), shapely.LineString(tb)) < 5.0
