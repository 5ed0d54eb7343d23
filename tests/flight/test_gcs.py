"""STATUSTEXT for the ground station, the --show-route mission, and the mock vehicle's geofence bits
(companion/flight/gcs.py, sim/vehicle.py SYS_STATUS)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight import gcs
from companion.flight.demo import place_map, vehicle_fence_file
from companion.geo.obstacles import ObstacleSet

REPO = Path(__file__).resolve().parents[2]
MAP1 = REPO / "geofences" / "map1.json"


class FakeLink:
    def __init__(self) -> None:
        self.sent: list = []

    def send(self, msg) -> None:
        self.sent.append(msg)


class BrokenLink:
    def send(self, msg) -> None:
        raise OSError("closed")


EVENTS = [
    ("takeoff", {"alt_m": 10.0}), ("leg", {"index": 0, "goal_ne": np.array([45.0, 45.0])}),
    ("leg_reached", {"index": 0}), ("position_untrusted", {"reason": "GPS glitch: the EKF says so " * 4}),
    ("position_trusted", {}), ("stuck", {"reason": "no progress for 20 s " * 5, "retries_left": 0}),
    ("retry", {}), ("link_lost", {"silent_s": 3.0}), ("link_back", {"action": "resume"}),
    ("then", {"action": "land"}), ("error", {"type": "LinkLost", "message": "x" * 300}),
    ("track_breach", {"pos_ne": [1.0, 2.0]}), ("interrupted", {}),
]


def test_every_text_is_a_prefixed_statustext_of_at_most_50_characters():
    link = FakeLink()
    rep = gcs.GcsReporter(link, legs=3)
    for name, fields in EVENTS:
        rep.on_event(name, fields)
    rep.on_end("FAILED", 1, 3, "vehicle link lost and not back within 30 s")
    assert len(link.sent) == len(EVENTS) + 1
    for m in link.sent:
        assert m.get_type() == "STATUSTEXT"
        raw = m.pack(mav2.MAVLink(None, srcSystem=1, srcComponent=191))  # it encodes: fits the 50-char field
        assert raw
        text = m.text if isinstance(m.text, str) else m.text.decode("ascii")
        assert text.startswith("Beeline: ") and len(text) <= gcs.TEXT_MAX


def test_severities_info_for_phases_warning_for_holds():
    link = FakeLink()
    rep = gcs.GcsReporter(link, legs=2)
    for name, fields in EVENTS:
        rep.on_event(name, fields)
    sev = {t: s for s, t in rep.sent}
    assert sev["Beeline: takeoff to 10 m"] == mav2.MAV_SEVERITY_INFO
    assert sev["Beeline: leg 1/2 start to 45,45"] == mav2.MAV_SEVERITY_INFO
    assert sev["Beeline: leg 1/2 reached"] == mav2.MAV_SEVERITY_INFO
    assert sev["Beeline: all legs reached, landing"] == mav2.MAV_SEVERITY_INFO
    holds = [(s, t) for s, t in rep.sent if t.startswith("Beeline: hold:")]
    assert {t.split("(")[0].strip() for _s, t in holds} == {"Beeline: hold: position untrusted", "Beeline: hold: stuck",
                                                           "Beeline: hold: vehicle link lost"}
    assert all(s == mav2.MAV_SEVERITY_WARNING for s, _t in holds)
    assert any("(GPS glitch" in t for _s, t in holds)  # the reason is said
    assert sev["Beeline: ZONE BREACH at 1,2"] == mav2.MAV_SEVERITY_CRITICAL


def test_end_verdict_and_unknown_events():
    link = FakeLink()
    rep = gcs.GcsReporter(link)
    rep.on_event("planner", {"mode": "process"})  # not for the GCS
    rep.on_end("OK", 1, 1, "goal reached")
    rep.on_end("BREACH", 1, 1, "ZONE BREACH: 1 breach(es)")
    assert rep.sent[0] == (mav2.MAV_SEVERITY_INFO, "Beeline: end OK 1/1 legs")
    sev, text = rep.sent[1]
    assert sev == mav2.MAV_SEVERITY_CRITICAL and text.startswith("Beeline: end BREACH 1/1 legs: ZONE")
    assert len(text) <= gcs.TEXT_MAX and len(rep.sent) == 2


def test_a_repeated_text_is_not_flooded_and_a_broken_link_never_raises():
    t = [0.0]
    link = FakeLink()
    rep = gcs.GcsReporter(link, clock=lambda: t[0])
    for _ in range(5):
        rep.on_event("link_lost", {})
    t[0] = 2.0
    rep.on_event("link_lost", {})
    assert len(link.sent) == 2
    gcs.GcsReporter(BrokenLink()).on_event("takeoff", {"alt_m": 5})  # logged, not raised


@pytest.mark.skipif(not MAP1.exists(), reason="map #1 not in the tree")
def test_route_is_clear_of_the_inflated_zones_and_ends_at_each_goal():
    fs, anchor, start, goal, _ = place_map(MAP1)
    obs = ObstacleSet.from_fences(fs, margin_m=2.0)
    legs = np.array([goal, start + np.array([0.0, 5.0])])
    routes = gcs.route_ne(obs, start, legs, fs.bounds)
    assert len(routes) == 2
    prev = start
    for path, g in zip(routes, legs):
        assert np.allclose(path[0], prev) and np.allclose(path[-1], g)
        assert obs.segments_clear(path[:-1], path[1:]).all()
        prev = g
    items = gcs.route_items(anchor, routes, [10.0, 20.0], ardupilot=True, home=(anchor.lat_deg, anchor.lon_deg, 100.0))
    assert items[0].seq == 0 and items[0].frame == mav2.MAV_FRAME_GLOBAL  # ArduPilot's home
    assert [it.seq for it in items] == list(range(len(items)))
    wps = items[1:]
    assert len(wps) == sum(len(p) - 1 for p in routes)
    assert all(it.command == mav2.MAV_CMD_NAV_WAYPOINT and it.frame == mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
               for it in wps)
    back = anchor.to_local(np.array([it.lat_e7 / 1e7 for it in wps]), np.array([it.lon_e7 / 1e7 for it in wps]))
    assert np.hypot(*(back[len(routes[0]) - 2] - legs[0])) < 0.05
    assert {it.alt_m for it in wps} == {10.0, 20.0}
    px4 = gcs.route_items(anchor, routes, [10.0, 20.0], ardupilot=False)
    assert len(px4) == len(wps) and px4[0].current == 1


@pytest.mark.skipif(not MAP1.exists(), reason="map #1 not in the tree")
def test_no_route_is_given_for_a_goal_inside_a_zone():
    fs, anchor, start, goal, _ = place_map(MAP1)
    obs = ObstacleSet.from_fences(fs, margin_m=2.0)
    inside = np.asarray(fs.exclusions[0].to_shapely().representative_point().coords[0])
    with pytest.raises(ValueError, match="leg 1"):
        gcs.route_ne(obs, start, inside[None], fs.bounds)


# ------------------------------------------------------------------ the mock vehicle's SYS_STATUS
async def _sys_status(tmp_path: Path, home_ne: np.ndarray | None, with_fences: bool = True):
    from companion.mavlink.link import LinkConfig, open_link
    from sim import MockVehicle, VehicleConfig

    fs, anchor, start, goal, scenario = place_map(MAP1)
    p = home_ne if home_ne is not None else start
    lat, lon = anchor.to_geodetic(np.asarray(p, dtype=float)[None])
    fences = str(vehicle_fence_file(tmp_path, fs, anchor, scenario)) if with_fences else None
    cfg = VehicleConfig(dialect="ardupilot", home=(float(lat[0]), float(lon[0]), anchor.alt_m, 0.0), speedup=10.0,
                        listen=("127.0.0.1", 0), out=None, fences_path=fences)
    async with MockVehicle(cfg) as v:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{v.listen_address[1]}")) as link:
            sysid, compid = await link.wait_target(10)
            # ArduPilot streams nothing until asked (SRn_* default 0): SYS_STATUS at 1 Hz
            link.send(mav2.MAVLink_command_long_message(sysid, compid, mav2.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                        mav2.MAVLINK_MSG_ID_SYS_STATUS, 1e6, 0, 0, 0, 0, 0))
            await link.recv_match("SYS_STATUS", timeout_s=10)  # the fence monitor has run by the next one
            return await link.recv_match("SYS_STATUS", timeout_s=10)


@pytest.mark.skipif(not MAP1.exists(), reason="map #1 not in the tree")
async def test_mock_sys_status_geofence_present_and_healthy(tmp_path):
    bit = mav2.MAV_SYS_STATUS_GEOFENCE
    st = await asyncio.wait_for(_sys_status(tmp_path, None), 30)
    assert st.onboard_control_sensors_present & bit
    assert not st.onboard_control_sensors_enabled & bit  # FENCE_ENABLE 0 by default, as ArduPilot
    assert st.onboard_control_sensors_health & bit  # not breached: MAVProxy says no "fence breach"
    st = await asyncio.wait_for(_sys_status(tmp_path, None, with_fences=False), 30)
    assert not st.onboard_control_sensors_present & bit and st.onboard_control_sensors_health & bit


@pytest.mark.skipif(not MAP1.exists(), reason="map #1 not in the tree")
async def test_mock_sys_status_geofence_unhealthy_inside_a_zone(tmp_path):
    fs, anchor, *_ = place_map(MAP1)
    z = fs.exclusions[0].to_shapely().representative_point()
    st = await asyncio.wait_for(_sys_status(tmp_path, np.array([z.x, z.y])), 30)
    assert st.onboard_control_sensors_present & mav2.MAV_SYS_STATUS_GEOFENCE
    assert not st.onboard_control_sensors_health & mav2.MAV_SYS_STATUS_GEOFENCE

