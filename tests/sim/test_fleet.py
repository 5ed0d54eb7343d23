"""The mock fleet (sim/fleet/fleet.py): several vehicles on one loop, the separation truth and its log."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import threading
from typing import Any, Iterator

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from sim import VehicleConfig
from sim.fleet.fleet import MockFleet, min_pair_distance
from sim.world.fences import Origin
from sim.log import read_log
from sim.world.traffic import TrafficSet

MAV = mavutil.mavlink
LAT0, LON0, ALT0 = 47.3977, 8.5456, 488.0


def _homes(spacing_m: float, n: int) -> list[tuple[float, float, float, float]]:
    o = Origin(LAT0, LON0, ALT0)
    return [(*o.to_latlon(0.0, spacing_m * i), ALT0, 0.0) for i in range(n)]


def _configs(n: int, spacing_m: float = 10.0, **kw: Any) -> list[VehicleConfig]:
    kw.setdefault("speedup", 10.0)
    return [VehicleConfig(sysid=i + 1, home=h, listen=("127.0.0.1", 0), **kw) for i, h in enumerate(_homes(spacing_m, n))]


@contextlib.contextmanager
def running(fleet: MockFleet) -> Iterator[MockFleet]:
    """Run the fleet on its own event loop in a background thread (so blocking pymavlink clients can talk)."""
    loop = asyncio.new_event_loop()
    ready = threading.Event()
    box: dict[str, Any] = {}

    async def main() -> None:
        box["stop"] = asyncio.Event()
        try:
            async with fleet:
                ready.set()
                await box["stop"].wait()
        except BaseException as exc:  # noqa: BLE001
            box["error"] = exc
            raise
        finally:
            ready.set()

    t = threading.Thread(target=lambda: loop.run_until_complete(main()), daemon=True)
    t.start()
    ready.wait(20)
    try:
        if "error" in box:
            raise box["error"]
        yield fleet
    finally:
        if "stop" in box:
            loop.call_soon_threadsafe(box["stop"].set)
        t.join(20)
        loop.close()
    if "error" in box:
        raise box["error"]


def _command(c: Any, sysid: int, command: int, *params: float) -> int | None:
    p = list(params) + [0.0] * (7 - len(params))
    c.drain()
    for _ in range(8):
        c.m.mav.command_long_send(sysid, 1, command, 0, *p)
        ack = c.recv("COMMAND_ACK", 0.5, cond=lambda a: a.command == command and a.get_srcSystem() == sysid)
        if ack is not None:
            return int(ack.result)
    return None


def _airborne(v: Any, c: Any, sysid: int, alt: float = 4.0) -> None:
    assert _command(c, sysid, MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert _command(c, sysid, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert _command(c, sysid, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == 0


def _goto(c: Any, sysid: int, n: float, e: float, alt: float = 4.0) -> None:
    c.m.mav.set_position_target_local_ned_send(0, sysid, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, n, e, -alt,
                                               0, 0, 0, 0, 0, 0, 0, 0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)), min_size=0, max_size=12))
def test_min_pair_distance_matches_brute_force(pts):
    d, i, j = min_pair_distance(np.array(pts, dtype=float).reshape(-1, 2))
    if len(pts) < 2:
        assert (d, i, j) == (math.inf, -1, -1)
        return
    best = min(math.hypot(pts[a][0] - pts[b][0], pts[a][1] - pts[b][1])
               for a in range(len(pts)) for b in range(a + 1, len(pts)))
    assert i < j and d == pytest.approx(best, rel=1e-12, abs=1e-9)
    assert d == pytest.approx(math.hypot(pts[i][0] - pts[j][0], pts[i][1] - pts[j][1]), rel=1e-12, abs=1e-9)


def test_bad_fleets_are_refused():
    cfgs = _configs(2)
    with pytest.raises(ValueError, match="duplicate sysid 1"):
        MockFleet([cfgs[0], cfgs[0]])
    with pytest.raises(ValueError, match="one speedup"):
        MockFleet([cfgs[0], VehicleConfig(sysid=2, speedup=2.0)])
    with pytest.raises(ValueError, match="at least one"):
        MockFleet([])
    with pytest.raises(ValueError, match="separation_m"):
        MockFleet(cfgs, separation_m=0.0)


@pytest.mark.timeout(60)
def test_three_vehicles_bind_distinct_ports_and_answer_with_their_sysids(tmp_path, client_factory):
    with running(MockFleet(_configs(3), log_path=str(tmp_path / "fleet.jsonl"))) as fleet:
        ports = [v.listen_address[1] for v in fleet.vehicles]
        assert len(set(ports)) == 3
        for sysid, port in zip((1, 2, 3), ports):
            c = client_factory(port)
            hb = c.wait_heartbeat()
            assert hb is not None and hb.get_srcSystem() == sysid
            assert _command(c, sysid, MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        fleet.vehicles[0].wait_until_blocking(lambda s: s.time_s > 3.0, 10)
    # on the ground at homes 10 m apart: the minimum separation is the home spacing
    assert fleet.min_separation_m == pytest.approx(10.0, abs=0.5)
    assert fleet.min_separation_pair in ((1, 2), (2, 3)) and fleet.separation_violations == 0
    tr = fleet.tracks()
    assert set(tr) == {1, 2, 3} and tr[1].shape[1] == 3 and len(tr[1]) > 5
    assert np.allclose(tr[3][:, 1:], [0.0, 20.0], atol=0.05)  # vehicle 3 sat 20 m east of the origin
    assert fleet.breaches == {1: 0, 2: 0, 3: 0} and fleet.collisions == {1: 0, 2: 0, 3: 0}
    assert fleet.min_traffic_m == {1: math.inf, 2: math.inf, 3: math.inf}
    assert all(v.link.transport is None or v.link.transport.is_closing() for v in fleet.vehicles)
    recs = read_log(tmp_path / "fleet.jsonl")
    first, last = recs[0], recs[-1]
    assert first["event"] == "fleet_start" and first["separation_m"] == 5.0
    assert first["origin"] == [LAT0, LON0, ALT0]
    assert [(v["sysid"], v["dialect"], v["listen"]) for v in first["vehicles"]] == \
        [(i + 1, "ardupilot", ["127.0.0.1", p]) for i, p in enumerate(ports)]
    assert first["vehicles"][2]["home"][:2] == pytest.approx(_homes(10.0, 3)[2][:2])
    samples = [r for r in recs if r.get("event") == "fleet_sample"]
    assert len(samples) >= 5 and all(b["t_s"] - a["t_s"] >= 0.2 - 1e-6 for a, b in zip(samples, samples[1:]))
    assert [p[0] for p in samples[0]["pos"]] == [1, 2, 3] and samples[0]["min_sep_m"] == pytest.approx(10.0, abs=0.5)
    assert last["event"] == "fleet_stop" and last["min_separation_m"] == pytest.approx(10.0, abs=0.5)
    assert last["separation_violations"] == 0 and last["breaches"] == {"1": 0, "2": 0, "3": 0}
    assert last["collisions"] == {"1": 0, "2": 0, "3": 0} and last["min_traffic_m"] == {"1": None, "2": None, "3": None}
    assert tuple(last["pair"]) == fleet.min_separation_pair and last["at_t_s"] is not None


def test_one_vehicle_has_no_separation(tmp_path):
    async def run() -> MockFleet:
        async with MockFleet(_configs(1), log_path=str(tmp_path / "one.jsonl")) as fleet:
            await fleet.vehicles[0].wait_until(lambda s: s.time_s > 1.0, 5)
        return fleet
    fleet = asyncio.run(run())
    assert fleet.min_separation_m == math.inf and fleet.min_separation_pair is None
    last = read_log(tmp_path / "one.jsonl")[-1]
    assert last["min_separation_m"] is None and last["pair"] is None and last["at_t_s"] is None


@pytest.mark.timeout(90)
def test_two_vehicles_flown_towards_each_other_lose_separation_once(client_factory):
    # homes 20 m apart; A flies 8 m east, B 8 m west: 4 m apart (< 5 m) at the end; then A back home
    traffic = TrafficSet.from_obj({"aircraft": [{"icao": 1, "track": [[0, LAT0 + 0.01, LON0, 900],
                                                                      [1e5, LAT0 + 0.01, LON0, 900]]}]})
    fleet = MockFleet(_configs(2, spacing_m=20.0, ideal=True), separation_m=5.0, traffic=traffic)
    assert all(c.traffic is traffic for c in fleet.configs)
    with running(fleet):
        a, b = fleet.vehicles
        ca, cb = client_factory(a.listen_address[1]), client_factory(b.listen_address[1])
        with ca.heartbeating(), cb.heartbeating():
            _airborne(a, ca, 1)
            _airborne(b, cb, 2)
            a.wait_until_blocking(lambda s: s.rel_alt_m > 3.7, 30)
            b.wait_until_blocking(lambda s: s.rel_alt_m > 3.7, 30)
            assert fleet.separation_violations == 0
            _goto(ca, 1, 0.0, 8.0)
            _goto(cb, 2, 0.0, -8.0)
            a.wait_until_blocking(lambda s: abs(s.east_m - 8.0) < 0.2 and abs(s.ve) < 0.1, 30)
            b.wait_until_blocking(lambda s: abs(s.east_m + 8.0) < 0.2 and abs(s.ve) < 0.1, 30)
            t_close = a.state.time_s
            a.wait_until_blocking(lambda s: s.time_s > t_close + 1.0, 10)
            assert fleet.separation_violations == 1
            _goto(ca, 1, 0.0, 0.0)
            a.wait_until_blocking(lambda s: abs(s.east_m) < 0.2 and abs(s.ve) < 0.1, 30)
            t_apart = a.state.time_s
            a.wait_until_blocking(lambda s: s.time_s > t_apart + 1.0, 10)
    # each vehicle overshoots its 8 m step by a few decimetres, as ArduCopter does
    assert 3.0 < fleet.min_separation_m < 4.0 and fleet.min_separation_pair == (1, 2)
    assert fleet.separation_violations == 1  # one episode, however many samples it lasted
    tr = fleet.tracks()
    sep = np.hypot(tr[1][:, 1] - tr[2][:, 1], tr[1][:, 2] - tr[2][:, 2])
    assert sep[0] == pytest.approx(20.0, abs=0.1) and sep.min() == pytest.approx(fleet.min_separation_m)
    assert sep[-1] > 11.0
    # the traffic 0.01 deg north (~1.1 km) is the truth's nearest aircraft for both
    far = pymap3d.geodetic2ned(LAT0 + 0.01, LON0, ALT0, LAT0, LON0, ALT0)[0]
    assert fleet.min_traffic_m[1] == pytest.approx(far, rel=0.01) and fleet.min_traffic_m[2] > far


@pytest.mark.timeout(30)
def test_a_vehicle_that_cannot_bind_closes_the_others():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        busy = s.getsockname()[1]
        cfgs = _configs(2)
        cfgs[1] = VehicleConfig(sysid=2, speedup=10.0, listen=("127.0.0.1", busy))
        fleet = MockFleet(cfgs)

        async def run() -> None:
            async with fleet:
                pass
        with pytest.raises(OSError):
            asyncio.run(run())
    first = fleet.vehicles[0]
    assert first._task is None and first.link.transport is not None and first.link.transport.is_closing()


def test_min_pair_distance_is_3d_for_3d_points():
    """A vehicle flying over one that landed is its altitude apart, not 0."""
    d, i, j = min_pair_distance(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -10.0], [30.0, 0.0, -10.0]]))
    assert (d, i, j) == (10.0, 0, 1)
