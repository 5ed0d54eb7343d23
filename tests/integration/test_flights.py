"""Loopback flights: the real companion (link, vehicle, mission loop, failsafes) against the mock
vehicle over UDP on 127.0.0.1, both dialects, with the vehicle's fault injection.

The mock vehicle runs --speedup 10 in the same event loop; the companion's time scale matches,
so vehicle-time rules (PX4's 1 s offboard-loss timer, a 3 s outage) mean what they say.
Assertions are about outcomes (reached, breaches, exit codes, the track), never timings.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
import shapely

from companion.flight import transfer
from companion.app.demo import run_demo
from companion.flight.demo import place_map
from companion.flight.errors import EXIT_LINK, EXIT_OK, EXIT_PILOT, EXIT_REJECTED, EXIT_SIGNING
from companion.flight.failsafes import FailsafeConfig
from companion.flight.mission import FLIGHT_TRACKING_BUDGET_M, MissionConfig
from companion.geo.frames import LocalFrame
from companion.planning.config import PlannerConfig

pytestmark = [pytest.mark.timeout(90), pytest.mark.slow]

SPEEDUP = 10.0
#: PX4 leaves OFFBOARD after COM_OF_LOSS_T = 1 s of *vehicle* time without a setpoint: at speedup 10
#: that is 0.1 s of wall time, which a loaded 2-core CI box can stall the event loop for. The PX4
#: flights run at 5 (0.2 s) so the test is about the companion, not the CI machine's scheduler.
PX4_SPEEDUP = 5.0


def speedup(dialect: str) -> float:
    return PX4_SPEEDUP if dialect == "px4" else SPEEDUP
MARGIN_M = 2.0
KEY = bytes(range(1, 33))
#: How far from the point it was told to land on a vehicle touches down (m, truth). PX4's estimate
#: drifts and its held point wanders (0.2 m, 0.25 m per axis, as SIH's did): on SITL 7 of 9 PX4
#: touchdowns were within 1 m and the others 1.00 and 1.15 m (docs/benchmarks.md); the mock's PX4
#: LAND holds where its smoothed stop ended, which put one RTL touchdown 1.25 m off.
TOUCHDOWN_BOUND_M = {"ardupilot": 1.0, "px4": 1.5}


def mission_cfg(dialect: str = "ardupilot", **kw) -> MissionConfig:
    fs = kw.pop("failsafe", FailsafeConfig())
    return MissionConfig(planner=PlannerConfig(profile="guided", sensing="known", margin_m=MARGIN_M,
                                               tracking_budget_m=FLIGHT_TRACKING_BUDGET_M),  # the flight default
                         time_scale=speedup(dialect), failsafe=fs, **kw)


def raw_distance_m(track_ne: np.ndarray, map_path, home) -> float:
    """The truth track's smallest distance to a raw zone (shapely oracle; 0 inside one)."""
    fs, *_ = place_map(map_path)
    union = shapely.union_all([z.to_shapely() for z in fs.with_frame(LocalFrame(*home)).exclusions])
    return float(np.min(shapely.distance(shapely.points(track_ne), union)))


def inflated_zones(map_path, home) -> list:
    fs, *_ = place_map(map_path)
    fs = fs.with_frame(LocalFrame(*home))
    return [z.to_shapely().buffer(MARGIN_M, quad_segs=32) for z in fs.exclusions]


def min_clearance_m(track_ne: np.ndarray, zones_shapely) -> float:
    """Signed clearance of the flown track from the inflated zones (shapely oracle; > 0 outside)."""
    line = shapely.LineString(track_ne) if len(track_ne) > 1 else shapely.Point(track_ne[0])
    worst = np.inf
    for z in zones_shapely:
        worst = min(worst, -line.intersection(z).length if line.intersects(z) else line.distance(z))
    return float(worst)


async def after_takeoff(v, alt_m: float = 8.0, moved_m: float = 10.0, timeout_s: float = 30.0):
    """Wait until the mock vehicle is in the air and on its way."""
    await v.wait_until(lambda s: s.rel_alt_m > alt_m and np.hypot(s.north_m, s.east_m) > moved_m, timeout_s)


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_fly_map1_to_the_goal_and_land(map1, dialect, tmp_path):
    res = await run_demo(map1, dialect, speedup(dialect), out=tmp_path / "t.png", log_path=tmp_path / "f.jsonl",
                         mission_cfg=mission_cfg(dialect))
    assert res.flight.reached, res.flight.reason
    assert res.flight.exit_code == EXIT_OK
    assert res.breaches == 0
    # the vehicle tracks like a real one (tracking error, EKF noise): it may stray into the margin,
    # but by less than the tracking budget the targets keep
    assert raw_distance_m(res.track_ne, map1, res.home) >= MARGIN_M - FLIGHT_TRACKING_BUDGET_M
    assert res.flight.origin_source == "GPS_GLOBAL_ORIGIN"
    assert (tmp_path / "t.png").stat().st_size > 0
    assert res.flight.setpoints_sent > 0
    # the cruise figures of the summary (issue 16's yardstick): the measured track's least
    # clearance to the raw zones (shapely oracle), and a mean speed the vehicle can fly
    sm = res.flight.summary()
    assert sm["min_clearance_m"] == pytest.approx(raw_distance_m(res.flight.track_ne, map1, res.home), abs=0.01)
    assert sm["takeoff_to_arrival_s"] > 0
    assert 0 < sm["mean_speed_mps"] <= 1.05 * 5.0  # the mock's default WPNAV_SPEED / MPC_XY_CRUISE
    # beyond the margin asked for: PX4's position hold (0.6 m) and, on both, how far the autopilot's
    # own local frame (a sphere) puts map #1's farthest corner from where WGS-84 does (0.2-0.3 m)
    assert sm["margin_m"] == MARGIN_M
    hold = 0.6 if dialect == "px4" else 0.0
    assert hold + 0.15 <= sm["standoff_m"] <= hold + 0.35
    # the companion's figure is its estimate's: the truth is no nearer than it less the vehicle's stated error
    assert sm["clearance_error_m"] > 0
    assert raw_distance_m(res.track_ne, map1, res.home) >= sm["min_clearance_bound_m"] - 0.01
    # it lands where told: held over the goal until stopped, then LAND (the vehicle's truth)
    bound = TOUCHDOWN_BOUND_M[dialect]
    assert touchdown_from(res, map1) <= bound
    assert sm["touchdown_offset_m"] <= bound


def touchdown_from(res, scenario_path) -> float:
    """Horizontal distance (m) of the vehicle's true final position from the scenario's goal."""
    from companion.flight.demo import place_map
    from companion.geo.frames import LocalFrame

    _fs, anchor, _start, goal, _sc = place_map(scenario_path)
    glat, glon = anchor.to_geodetic(goal[None])
    g = LocalFrame(*res.home).to_local(glat, glon)[0]
    return float(np.hypot(*(res.track_ne[-1] - g)))


async def test_fences_from_vehicle_equal_the_file(map1):
    from companion.geo.formats import FenceItem, fences_from_items
    from companion.geo.obstacles import ObstacleSet
    from companion.mavlink.link import LinkConfig, open_link
    from companion.flight.vehicle import Vehicle
    from sim import MockVehicle, VehicleConfig

    fs, anchor, start, goal, scenario = place_map(map1)
    lat, lon = anchor.to_geodetic(start[None])
    home = (float(lat[0]), float(lon[0]), anchor.alt_m)
    vf = LocalFrame(*home)
    # room for all 80 items: the round trip is the point here (capacity: tests/integration/test_safety.py)
    async with MockVehicle(VehicleConfig(dialect="px4", home=(*home, 0.0), speedup=SPEEDUP, listen=("127.0.0.1", 0),
                                         fence_capacity=200)) as v:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{v.listen_address[1]}")) as link:
            veh = Vehicle(link)
            try:
                await veh.wait_ready(10)
                from companion.geo.formats import fence_items

                items = [transfer.MissionItem(seq=i, frame=f.frame, command=f.command, param1=f.param1, lat_e7=f.lat_e7,
                                              lon_e7=f.lon_e7, mission_type=transfer.FENCE)
                         for i, f in enumerate(fence_items(fs))]
                await veh.upload(items, transfer.FENCE)
                got = await veh.download(transfer.FENCE)
            finally:
                veh.close()
    down = fences_from_items([FenceItem(g.command, g.param1, lat_e7=g.lat_e7, lon_e7=g.lon_e7) for g in got], vf)
    a = ObstacleSet.from_fences(fs.with_frame(vf), margin_m=MARGIN_M)
    b = ObstacleSet.from_fences(down, margin_m=MARGIN_M)
    assert a.count == b.count == len(fs.exclusions)
    rng = np.random.default_rng(0)
    lo, hi = np.array(fs.with_frame(vf).extent(10)[:2]), np.array(fs.with_frame(vf).extent(10)[2:])
    pts = rng.uniform(lo, hi, size=(4000, 2))
    va, vb = a.point_violations(pts), b.point_violations(pts)
    assert np.mean(va != vb) < 0.002  # degE7 rounding (~1 cm) only moves points right on an edge


async def test_three_waypoint_mission_from_vehicle_is_flown_in_order(map1):
    from sim import MockVehicle  # noqa: F401  (the mission is uploaded through the companion's own protocol code)

    fs, anchor, start, goal, _ = place_map(map1)
    # three free waypoints around the map, in the scenario's local frame
    wps_local = np.array([[25.0, 25.0], [60.0, 15.0], goal])
    from companion.geo.obstacles import ObstacleSet

    assert not ObstacleSet.from_fences(fs, margin_m=2 * MARGIN_M).point_violations(wps_local).any()
    lat, lon = anchor.to_geodetic(wps_local)
    items = [transfer.MissionItem(seq=0, frame=0, command=16, lat_e7=0, lon_e7=0)]  # home row (ArduPilot keeps it at 0)
    items += [transfer.MissionItem(seq=i + 1, frame=3, command=16, lat_e7=round(a * 1e7), lon_e7=round(o * 1e7), alt_m=10)
              for i, (a, o) in enumerate(zip(lat, lon))]

    async def upload_first(v):
        return None

    from companion.flight import commands

    orig = commands._legs

    async def legs_after_upload(opts, vehicle, fences):
        await vehicle.upload(items, transfer.MISSION)
        return await orig(opts, vehicle, fences)

    commands._legs = legs_after_upload
    try:
        res = await run_demo(map1, "ardupilot", SPEEDUP, mission_cfg=mission_cfg(),
                             fly_overrides={"mission_from_vehicle": True})
    finally:
        commands._legs = orig
    assert res.flight.reached, res.flight.reason
    assert res.flight.legs == 3 and res.flight.legs_reached == 3
    order = [e["index"] for e in res.flight.events if e["event"] == "leg_reached"]
    assert order == [0, 1, 2]
    # the true track passes each waypoint, in order
    vf = LocalFrame(*res.home)
    wps = vf.to_local(lat, lon)
    first_pass = [int(np.argmin(np.hypot(*(res.track_ne - w).T))) for w in wps]
    assert all(np.min(np.hypot(*(res.track_ne - w).T)) < 2.0 for w in wps)
    assert first_pass == sorted(first_pass)
    assert res.breaches == 0


async def test_mission_file_waypoints_are_flown_at_their_own_altitudes(map1, tmp_path):
    from companion.geo.fences import FenceSet
    from companion.geo.formats import save_fences

    fs, anchor, start, goal, _ = place_map(map1)
    wps_local = np.array([[25.0, 25.0], [60.0, 15.0], goal])
    alts = (6.0, 18.0, 12.0)
    plan = tmp_path / "mission.plan"
    save_fences(FenceSet(frame=anchor, waypoints_ne=wps_local, altitudes_m=alts), plan)
    res = await run_demo(map1, "px4", speedup("px4"), mission_cfg=mission_cfg("px4"),
                         fly_overrides={"mission": str(plan)})
    assert res.flight.reached, res.flight.reason
    assert res.flight.legs_reached == 3 and res.breaches == 0
    assert [e["alt_m"] for e in res.flight.events if e["event"] == "leg"] == list(alts)
    assert [e["alt_m"] for e in res.flight.events if e["event"] == "takeoff"] == [alts[0]]
    # the true track passes over each waypoint, in order, at that waypoint's altitude
    wps = LocalFrame(*res.home).to_local(*anchor.to_geodetic(wps_local))
    ned = res.track_ned
    passes = []
    for w, alt in zip(wps, alts):
        near = np.flatnonzero(np.hypot(*(ned[:, :2] - w).T) < 1.5)
        assert len(near), f"never within 1.5 m of {w}"
        passes.append(int(near[0]))
        assert np.any(np.abs(-ned[near, 2] - alt) < 1.5), (alt, -ned[near, 2].min(), -ned[near, 2].max())
    assert passes == sorted(passes)


async def test_twenty_percent_packet_loss_still_arrives(map1):
    res = await run_demo(map1, "px4", PX4_SPEEDUP, mission_cfg=mission_cfg("px4"), vehicle_overrides={"loss": 0.2, "seed": 3})
    assert res.flight.reached, res.flight.reason
    assert res.breaches == 0
    assert res.flight.link_counters["drops"] > 0


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_link_outage_mid_flight_triggers_link_loss_rule_and_resumes(map1, dialect):
    async def outage(v):
        await after_takeoff(v)
        v.start_outage(3.0)

    res = await run_demo(map1, dialect, speedup(dialect), mission_cfg=mission_cfg(dialect, failsafe=FailsafeConfig(link_loss_s=1.5)),
                         during=outage)
    names = [e["event"] for e in res.flight.events]
    assert "link_lost" in names and "link_back" in names
    if dialect == "px4":  # PX4 left OFFBOARD on its own offboard-loss timer, the companion re-engaged
        assert "offboard_reengaged" in names
    assert res.flight.reached, res.flight.reason
    assert res.breaches == 0


async def test_link_outage_with_abort_rule_holds_and_exits(map1):
    async def outage(v):
        await after_takeoff(v)
        v.start_outage(3.0)

    res = await run_demo(map1, "ardupilot", SPEEDUP,
                         mission_cfg=mission_cfg(failsafe=FailsafeConfig(link_loss_s=1.5, on_link_loss="abort")),
                         during=outage)
    assert not res.flight.reached
    assert res.flight.exit_code == EXIT_LINK
    assert "abort" in res.flight.reason
    # blind for 3 s, the vehicle flew on along its last target's velocity (GUID_TIMEOUT), then
    # braked: what that committed it to was kept clear of the zones, so it stopped outside them
    assert res.breaches == 0
    assert raw_distance_m(res.track_ne, map1, res.home) >= MARGIN_M - FLIGHT_TRACKING_BUDGET_M


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_pilot_mode_change_stops_all_commanding(map1, dialect):
    got = {}
    mode = "LOITER" if dialect == "ardupilot" else "POSCTL"

    async def pilot(v):
        got["v"] = v
        await after_takeoff(v)
        got["before"] = dict(v.counters)
        v.pilot_set_mode(mode)  # the RC switch: no MAVLink involved

    res = await run_demo(map1, dialect, speedup(dialect), mission_cfg=mission_cfg(dialect), during=pilot)
    assert res.flight.exit_code == EXIT_PILOT
    assert "took over" in res.flight.reason and mode in res.flight.reason
    assert not res.flight.reached
    v, before = got["v"], got["before"]
    # no command at all after the switch (no hold, no mode change back), and the stream stopped on
    # the first HEARTBEAT showing the new mode: it comes at 1 Hz (as on the real autopilots), so up to
    # one second of the 10 Hz stream, plus those already on their way, reached the vehicle
    assert v.counters["commands"] == before["commands"]
    assert v.counters["setpoints"] - before["setpoints"] < 20
    assert v.state.mode == mode


async def test_refused_arm_gives_clear_error_and_exit_code(map1):
    res = await run_demo(map1, "ardupilot", SPEEDUP, mission_cfg=mission_cfg(), vehicle_overrides={"reject_arm": True})
    assert res.flight.exit_code == EXIT_REJECTED
    assert "COMPONENT_ARM_DISARM" in res.flight.reason and "Arming denied" in res.flight.reason
    assert np.max(np.hypot(*res.track_ne.T)) < 0.1


async def test_signing_key_on_both_ends_flies(map1):
    res = await run_demo(map1, "px4", PX4_SPEEDUP, mission_cfg=mission_cfg("px4"),
                         vehicle_overrides={"signing_key": KEY, "require_signing": True},
                         fly_overrides={"signing_key": KEY})
    assert res.flight.reached, res.flight.reason
    assert res.breaches == 0


async def test_vehicle_requiring_signing_refuses_an_unsigned_companion(map1):
    res = await run_demo(map1, "ardupilot", SPEEDUP, mission_cfg=mission_cfg(),
                         vehicle_overrides={"signing_key": KEY, "require_signing": True})
    assert res.flight.exit_code == EXIT_SIGNING
    assert "signing" in res.flight.reason
    assert len(res.track_ne) == 0 or np.max(np.abs(res.track_ne)) < 0.1  # the vehicle never moved
