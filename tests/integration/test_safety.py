"""Issues 9 and 10 in loopback flights: judged by the vehicle's truth, no planning from a glitch,
the autopilots' own failsafes understood, a return home around the zones, clear refusals.

The mock vehicle tracks like a real one (tracking error, EKF noise) unless a test says ``ideal``.
Assertions are about outcomes (exit codes, events, the vehicle's truth), never timings.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import shapely

from companion.app.demo import run_demo
from companion.flight.demo import place_map
from companion.flight.errors import EXIT_BAD_INPUT, EXIT_BREACH, EXIT_FENCES, EXIT_OK, EXIT_REJECTED
from companion.flight.failsafes import FailsafeConfig
from companion.flight.mission import FLIGHT_TRACKING_BUDGET_M, MissionConfig
from companion.geo.frames import LocalFrame
from companion.planning.config import PlannerConfig
from tests.integration.test_flights import TOUCHDOWN_BOUND_M

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]


def speedup(dialect: str) -> float:
    return 5.0 if dialect == "px4" else 10.0  # PX4's 1 s offboard timer: see test_flights.py


async def after_takeoff(v, alt_m: float = 8.0, moved_m: float = 10.0, timeout_s: float = 30.0):
    await v.wait_until(lambda s: s.rel_alt_m > alt_m and np.hypot(s.north_m, s.east_m) > moved_m, timeout_s)


def raw_zones(map_path, home) -> list:
    fs, *_ = place_map(map_path)
    return [z.to_shapely() for z in fs.with_frame(LocalFrame(*home)).exclusions]


def min_clearance_m(track_ne: np.ndarray, zones) -> float:
    """Signed clearance of the track from ``zones`` (shapely oracle; > 0 outside)."""
    line = shapely.LineString(track_ne) if len(track_ne) > 1 else shapely.Point(track_ne[0])
    return float(min(-line.intersection(z).length if line.intersects(z) else line.distance(z) for z in zones))


def cfg(dialect: str, **kw) -> MissionConfig:
    return MissionConfig(planner=PlannerConfig(profile="guided", sensing="known", margin_m=2.0,
                                                       tracking_budget_m=FLIGHT_TRACKING_BUDGET_M),
                         time_scale=kw.pop("time_scale", speedup(dialect)),
                         failsafe=kw.pop("failsafe", FailsafeConfig()), **kw)


def names(res) -> list[str]:
    return [e["event"] for e in res.flight.events]


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_gps_glitch_is_held_through_and_never_ends_in_success_with_a_breach(map1, dialect):
    async def glitch(v):
        await after_takeoff(v)
        v.start_gps_glitch()

    res = await run_demo(map1, dialect, speedup(dialect), mission_cfg=cfg(dialect), during=glitch)
    assert "position_untrusted" in names(res) and "position_trusted" in names(res), names(res)
    # held in place at its own estimate (the mock's controller flies the estimate, as a real EKF does):
    # no breach, and the flight goes on once the estimate is healthy again
    assert res.breaches == 0 and res.flight.breaches == 0
    assert res.exit_code == EXIT_OK, res.flight.reason


async def test_a_breach_the_vehicle_counts_is_never_success(map1, tmp_path):
    """The companion flies without the zones the vehicle knows: the vehicle counts breaches → exit 8."""
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"frame": "local_ned", "bounds": [-50, -50, 150, 150], "obstacles": []}),
                     encoding="utf-8")
    res = await run_demo(map1, "ardupilot", speedup("ardupilot"), mission_cfg=cfg("ardupilot"),
                         fly_overrides={"fences": str(empty)})
    assert res.breaches > 0
    assert res.flight.reached  # it did get there ...
    assert res.flight.exit_code == EXIT_BREACH and res.exit_code == EXIT_BREACH  # ... but never as success
    assert res.flight.breaches > 0 and "ZONE BREACH" in res.flight.reason
    assert res.flight.summary()["verdict"] == "BREACH"


async def test_px4_geofence_breach_is_counted_and_its_hold_is_the_autopilots_geofence(map1, tmp_path):
    """The companion flies without the zones PX4 holds (GF_ACTION 2): PX4 reports
    check_gf_violation_custom_gf (its only breach report: no FENCE_STATUS, no STATUSTEXT to a
    companion) and holds (AUTO.LOITER). That is a breach (exit 8, named) and the autopilot's
    geofence, not a pilot's takeover."""
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"frame": "local_ned", "bounds": [-50, -50, 150, 150], "obstacles": []}),
                     encoding="utf-8")
    res = await run_demo(map1, "px4", speedup("px4"), mission_cfg=cfg("px4"), fly_overrides={"fences": str(empty)})
    assert res.breaches > 0
    assert res.flight.exit_code == EXIT_BREACH, res.flight.reason
    assert "Geofence violation: approaching or outside geofence" in res.flight.reason, res.flight.reason
    assert "took over" not in res.flight.reason and res.flight.exit_code != 5
    assert res.flight.breach_detail["statustext"] >= 1
    assert res.flight.summary()["verdict"] == "BREACH"


async def test_px4_geofence_warning_only_still_names_the_breach(map1, tmp_path):
    """GF_ACTION 1 (warn): PX4 reports check_gf_violation_custom_gf and flies on; the flight
    reaches its goal, exits 8 and its reason quotes what the vehicle said (as on PX4 SITL)."""
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"frame": "local_ned", "bounds": [-50, -50, 150, 150], "obstacles": []}),
                     encoding="utf-8")
    res = await run_demo(map1, "px4", speedup("px4"), mission_cfg=cfg("px4"), fly_overrides={"fences": str(empty)},
                         vehicle_overrides={"params": {"GF_ACTION": 1}})
    assert res.breaches > 0 and res.flight.reached
    assert res.flight.exit_code == EXIT_BREACH, res.flight.reason
    assert 'the vehicle said "Geofence violation: approaching or outside geofence"' in res.flight.reason, res.flight.reason


@pytest.mark.parametrize("outage_s", [2.5, 4.5])
async def test_px4_outage_resumes_and_is_not_a_takeover(map1, outage_s):
    """2.5 s: shorter than the link-loss timeout, long enough for PX4's offboard-loss RTL (≈ 1.95 s) —
    the case real PX4 SITL showed; 4.5 s: a link loss the companion notices itself."""
    async def outage(v):
        await after_takeoff(v)
        v.start_outage(outage_s)

    res = await run_demo(map1, "px4", speedup("px4"), mission_cfg=cfg("px4"), during=outage)
    assert res.flight.exit_code == EXIT_OK, (res.flight.reason, names(res))  # never "pilot took over"
    assert res.breaches == 0
    if outage_s > 3.0:
        assert "link_lost" in names(res) and ("offboard_reengaged" in names(res) or "resumed" in names(res)), names(res)
    back = [e for e in res.flight.events if e["event"] == "link_back"]
    for e in back:  # measured from the vehicle's last message to its first, not from our detection
        assert e["outage_s"] >= outage_s * 0.8
    # PX4's failsafe EVENT was sent inside the outage: asked for again (REQUEST_EVENT), it is in the
    # log's mode history, beside the modes CURRENT_MODE / HEARTBEAT showed
    modes = [e for e in res.flight.events if e["event"] == "autopilot_mode"]
    assert any(e["source"] == "EVENT" and e.get("text") == "Failsafe activated: switching to RTL"
               and e["mode"] == "AUTO.RTL" for e in modes), modes  # the mode the EVENT names, when no HEARTBEAT showed it


# each dialect once and each map once (the four combinations cost 55 s of CI for no new path)
@pytest.mark.parametrize(("dialect", "map_name"), [("ardupilot", "map1.json"), ("px4", "map2.json")])
async def test_then_rtl_flies_home_around_the_zones(map1, dialect, map_name):
    path = map1.parent / map_name
    res = await run_demo(path, dialect, speedup(dialect), mission_cfg=cfg(dialect, then="rtl"))
    assert res.exit_code == EXIT_OK, (res.flight.reason, names(res))
    assert res.flight.returned_home and "home_reached" in names(res)
    assert res.flight.reason == "goal reached; returned home around the zones"
    assert res.breaches == 0
    # held over home until stopped, then LAND: it touches down there (the vehicle's frame is its home)
    assert float(np.hypot(*res.track_ne[-1])) <= TOUCHDOWN_BOUND_M[dialect]
    assert res.flight.summary()["touchdown_offset_m"] <= TOUCHDOWN_BOUND_M[dialect]
    # the truth track keeps out of the margin but for the tracking budget
    assert min_clearance_m(res.track_ne, raw_zones(path, res.home)) >= 2.0 - FLIGHT_TRACKING_BUDGET_M


async def test_vehicle_outside_the_fence_file_is_one_clear_error_with_an_end_record(map1, tmp_path):
    log = tmp_path / "f.jsonl"
    res = await run_demo(map1, "ardupilot", speedup("ardupilot"), mission_cfg=cfg("ardupilot"), log_path=log,
                         vehicle_overrides={"home": (-33.9, 151.2, 10.0, 0.0)})  # Sydney, not Zurich
    assert res.flight.exit_code == EXIT_BAD_INPUT
    assert "wrong fence file" in res.flight.reason
    recs = [json.loads(line) for line in log.read_text().splitlines()]
    assert recs[-1]["kind"] == "end" and recs[-1]["exit_code"] == EXIT_BAD_INPUT
    assert res.flight.summary()["origin"] is not None


async def test_fences_from_a_vehicle_with_no_zones_refuse_to_fly(map1, tmp_path):
    res = await run_demo(map1, "px4", speedup("px4"), mission_cfg=cfg("px4"), fences_from_vehicle=True,
                         vehicle_overrides={"fences_path": None})  # the vehicle holds no fence at all
    assert res.flight.exit_code == EXIT_FENCES and "--allow-no-fences" in res.flight.reason
    assert len(res.track_ne) == 0 or float(np.max(np.abs(res.track_ne))) < 0.5  # never took off


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_map1_fences_too_many_for_the_autopilot_are_fitted_and_flown(map1, dialect, tmp_path):
    """Map #1 is 80 fence items (20 rectangles, 684 B); ArduCopter takes 560 B (and 70 items),
    PX4 64 items: the refused upload is fitted and retried. 70 items of rectangles are always
    over 560 B on ArduCopter, so a fit by item count alone is refused a second time."""
    from sim.world.fences import storage_bytes

    log = tmp_path / "f.jsonl"
    held = []

    async def keep(v):
        held.append(v)

    res = await run_demo(map1, dialect, speedup(dialect), mission_cfg=cfg(dialect), log_path=log,
                         fly_overrides={"upload_fences": True}, during=keep)
    recs = [json.loads(line) for line in log.read_text().splitlines()]
    up = [r for r in recs if r.get("event") == "fences_uploaded"]
    assert up and "zones uploaded" in up[0]["summary"] and "the vehicle refused 80 items, 684 B" in up[0]["summary"], up
    assert res.exit_code == EXIT_OK, res.flight.reason
    assert res.breaches == 0
    stored = held[0].fence.zones
    assert sum(len(z.polygon_ne) if z.polygon_ne is not None else 1 for z in stored) <= (70 if dialect == "ardupilot" else 64)
    if dialect == "ardupilot":
        assert storage_bytes(stored) <= 559 and "B of ArduCopter's 560 B fence storage" in up[0]["summary"]


async def test_readiness_over_a_slow_link_at_speedup(map1):
    """200 ms each way at speedup 20: 1 s of vehicle time is 50 ms of wall time, shorter than the
    network's 400 ms round trip — ACK waits are never scaled below 0.5 s of wall time (it used to give
    "no COMMAND_ACK" after 6 x 50 ms). A short hop, since 200 ms of latency is 4 s of vehicle time."""
    res = await run_demo(map1, "ardupilot", 20.0, mission_cfg=cfg("ardupilot", time_scale=20.0),
                         vehicle_overrides={"latency_ms": 200.0}, fly_overrides={"goal_ne": (0.0, 4.0)})
    assert "COMMAND_ACK" not in res.flight.reason, res.flight.reason
    assert res.flight.legs_reached == 1, res.flight.reason


async def test_px4_refusal_reason_arrives_as_an_event(map1, caplog):
    """PX4 sends STATUSTEXT only to ground stations: the arm refusal's reason comes as EVENT (id 410).
    PX4 sends the failing check and its generic "Resolve system health failures first" (the latest):
    the reason shown is the check; the vehicle never armed, so no retry "after it disarmed", and the
    summary of a flight that never left the ground has no flight time, path or clearance."""
    res = await run_demo(map1, "px4", speedup("px4"), mission_cfg=cfg("px4"), vehicle_overrides={"reject_arm": True})
    assert res.flight.exit_code == EXIT_REJECTED
    assert "No connection to the ground control station" in res.flight.reason, res.flight.reason
    assert "disarmed on the ground" not in caplog.text
    sm = res.flight.summary()
    assert sm["flight"] == "never left the ground"
    assert sm["flight_time_s"] is None and sm["path_length_m"] is None and sm["min_clearance_m"] is None


async def test_takeoff_survives_the_vehicle_disarming_itself_during_an_outage(map1):
    """An outage right after arming outlasts ArduCopter's DISARM_DELAY: the NAV_TAKEOFF that gets
    through is refused (disarmed) — the companion arms again instead of giving up."""
    async def outage_after_arming(v):
        await v.wait_until(lambda s: s.armed, 30)
        v.start_outage(4.5)

    # DISARM_DELAY 3 s of vehicle time = 0.3 s of wall time at x10: room for an ACK after re-arming
    res = await run_demo(map1, "ardupilot", speedup("ardupilot"), mission_cfg=cfg("ardupilot"),
                         vehicle_overrides={"params": {"DISARM_DELAY": 3.0}}, during=outage_after_arming)
    assert res.exit_code == EXIT_OK, res.flight.reason


async def test_a_glitch_before_takeoff_is_waited_out_not_judged(map1):
    """The GPS glitch is on when the flight starts: the jumped position is neither checked against the
    map (it would read "outside the map") nor flown from; the companion waits for a healthy estimate."""
    res = await run_demo(map1, "ardupilot", speedup("ardupilot"), mission_cfg=cfg("ardupilot"),
                         vehicle_overrides={"gps_glitch_at_s": 0.0})
    assert res.exit_code == EXIT_OK, res.flight.reason
    ev = [e for e in res.flight.events if e["event"] == "position_untrusted"]
    assert ev and ev[0].get("phase") == "before takeoff"
