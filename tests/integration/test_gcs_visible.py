"""What a ground station sees of a loopback flight (issue 15, items 4 and 5).

One flight: the companion flies map #1 against the mock vehicle through a UDP relay that, like
an autopilot forwarding to its telemetry radio, copies every datagram to a pymavlink GCS client.
The GCS client sees the companion's STATUSTEXT; ``show_route`` leaves the planned route in the
vehicle's mission while the vehicle never enters AUTO; the ``.tlog`` beside the JSON log reads
back with ``mavutil.mavlink_connection`` and holds every setpoint sent; ``beeline plot`` draws it.
"""

from __future__ import annotations

import asyncio
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest
import shapely

from companion.app.plot import plot as plot_command
from companion.flight.commands import FlyOptions, fly_async
from companion.flight.demo import place_map, vehicle_fence_file
from companion.flight.errors import EXIT_OK
from companion.flight.failsafes import FailsafeConfig
from companion.flight.mission import FLIGHT_TRACKING_BUDGET_M, MissionConfig
from companion.geo.frames import LocalFrame
from companion.planning.config import PlannerConfig

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]

SPEEDUP = 10.0
MARGIN_M = 2.0


class _Side(asyncio.DatagramProtocol):
    def __init__(self, on_datagram) -> None:
        self.on_datagram = on_datagram

    def datagram_received(self, data: bytes, addr) -> None:
        self.on_datagram(data, addr)


class Relay:
    """companion ⇄ relay ⇄ vehicle on 127.0.0.1, every datagram also copied to ``gcs``."""

    def __init__(self, vehicle_addr, gcs_addr) -> None:
        self.vehicle_addr, self.gcs_addr = vehicle_addr, gcs_addr
        self.companion_addr = None

    async def __aenter__(self) -> "Relay":
        loop = asyncio.get_running_loop()
        here = ("127.0.0.1", 0)
        self.comp, _ = await loop.create_datagram_endpoint(lambda: _Side(self._from_companion), local_addr=here)
        self.veh, _ = await loop.create_datagram_endpoint(lambda: _Side(self._from_vehicle), local_addr=here)
        self.port = self.comp.get_extra_info("sockname")[1]
        return self

    async def __aexit__(self, *exc) -> None:
        self.comp.close()
        self.veh.close()

    def _from_companion(self, data: bytes, addr) -> None:
        self.companion_addr = addr
        self.veh.sendto(data, self.vehicle_addr)
        self.veh.sendto(data, self.gcs_addr)

    def _from_vehicle(self, data: bytes, addr) -> None:
        if self.companion_addr is not None:
            self.comp.sendto(data, self.companion_addr)
        self.veh.sendto(data, self.gcs_addr)


class GcsClient:
    """A pymavlink GCS (``mavutil.mavlink_connection('udpin:...')``) collecting STATUSTEXT in a thread."""

    def __init__(self) -> None:
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", dialect="ardupilotmega")
        self.port = self.conn.port.getsockname()[1]
        self.texts: list[tuple[int, int, int, str]] = []  # (sysid, compid, severity, text)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if m is not None:
                self.texts.append((m.get_srcSystem(), m.get_srcComponent(), m.severity, m.text))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.conn.close()


async def test_gcs_sees_statustext_route_and_tlog(map1, tmp_path):
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from sim import MockVehicle, VehicleConfig

    fs, anchor, start, goal, scenario = place_map(map1)
    lat, lon = anchor.to_geodetic(start[None])
    home = (float(lat[0]), float(lon[0]), anchor.alt_m)
    glat, glon = anchor.to_geodetic(goal[None])
    mcfg = MissionConfig(planner=PlannerConfig(profile="guided", sensing="known", margin_m=MARGIN_M,
                                               tracking_budget_m=FLIGHT_TRACKING_BUDGET_M),
                         time_scale=SPEEDUP, failsafe=FailsafeConfig())
    log_path = tmp_path / "flight.jsonl"
    gcs = GcsClient()
    try:
        with tempfile.TemporaryDirectory() as tmpd:
            vfences = vehicle_fence_file(Path(tmpd), fs, anchor, scenario)
            cfg = VehicleConfig(dialect="ardupilot", sysid=1, home=(*home, 0.0), speedup=SPEEDUP, out=None,
                                listen=("127.0.0.1", 0), fences_path=str(vfences))
            async with MockVehicle(cfg) as v:
                async with Relay(v.listen_address[:2], ("127.0.0.1", gcs.port)) as relay:
                    opts = FlyOptions(connect=f"udpout:127.0.0.1:{relay.port}", goal=(float(glat[0]), float(glon[0])),
                                      mission_cfg=mcfg, log_path=str(log_path), show_route=True)
                    result = await asyncio.wait_for(fly_async(opts, fences=fs), 100)
                    await asyncio.sleep(0.3)
                mission = list(v.missions.lists[0])
    finally:
        gcs.close()
    assert result.exit_code == EXIT_OK, result.reason

    # 1. STATUSTEXT from the companion (compid 191), at most 50 characters, prefixed
    ours = [(sev, text) for sysid, compid, sev, text in gcs.texts if compid == mav2.MAV_COMP_ID_ONBOARD_COMPUTER]
    texts = [t for _s, t in ours]
    assert all(t.startswith("Beeline: ") and len(t) <= 50 for t in texts), texts
    assert any("takeoff" in t for t in texts), texts
    assert any("leg 1/1 start" in t for t in texts) and any("leg 1/1 reached" in t for t in texts), texts
    assert any("landing" in t for t in texts), texts
    assert any("end OK" in t for t in texts), texts
    assert any("route shown" in t for t in texts), texts
    phases = [sev for sev, t in ours if any(w in t for w in ("takeoff", "leg ", "landing", "end OK"))]
    assert phases and all(sev == mav2.MAV_SEVERITY_INFO for sev in phases), ours

    # 2. the route is the vehicle's mission (ArduPilot: item 0 is home), clear of the inflated zones
    vf = LocalFrame(*home)
    wps = [it for it in mission if it.seq > 0]
    assert len(wps) >= 2
    route = vf.to_local(np.array([it.lat_deg for it in wps]), np.array([it.lon_deg for it in wps]))
    goal_local = vf.to_local(glat, glon)[0]
    assert np.hypot(*(route[-1] - goal_local)) < 0.1
    zones = shapely.union_all([z.to_shapely().buffer(MARGIN_M - 0.05) for z in fs.with_frame(vf).exclusions])
    line = shapely.LineString(np.vstack([[0.0, 0.0], route]))
    assert not line.intersects(zones)

    # 3. the .tlog beside the log: pymavlink reads it, every setpoint is in it, no AUTO ever
    tlog = tmp_path / "flight.tlog"
    conn = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    setpoints = 0
    modes = set()
    statustexts = 0
    try:
        while (m := conn.recv_match()) is not None:
            t = m.get_type()
            if t.startswith("SET_POSITION_TARGET_") and m.get_srcComponent() == mav2.MAV_COMP_ID_ONBOARD_COMPUTER:
                setpoints += 1
            elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
                modes.add(m.custom_mode)
            elif t == "STATUSTEXT" and m.get_srcComponent() == mav2.MAV_COMP_ID_ONBOARD_COMPUTER:
                statustexts += 1
    finally:
        conn.close()
    assert setpoints == result.setpoints_sent > 0
    assert statustexts == len(ours)
    assert 4 in modes  # GUIDED
    assert 3 not in modes  # ArduCopter AUTO: the route is for display only

    # 4. beeline plot reads the .tlog (and still the JSON log)
    assert plot_command(str(tlog), str(tmp_path / "t.png")) == 0
    assert (tmp_path / "t.png").stat().st_size > 0
    assert plot_command(str(log_path), str(tmp_path / "j.png")) == 0


def test_beeline_demo_writes_a_tlog_beside_its_log(map1, tmp_path):
    from pymavlink import mavutil

    from companion.app.demo import demo as demo_command

    log_path = tmp_path / "demo.jsonl"
    assert demo_command(map=str(map1), dialect="ardupilot", speedup=10, out=str(tmp_path / "d.png"), log=str(log_path),
                        quiet=True) == EXIT_OK
    from companion.flight.flightlog import read_log

    sent = next(r for r in read_log(log_path) if r["kind"] == "end")["setpoints_sent"]
    conn = mavutil.mavlink_connection(str(tmp_path / "demo.tlog"))
    try:
        n = 0
        types = ["SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"]
        while conn.recv_match(type=types) is not None:
            n += 1
    finally:
        conn.close()
    assert n == sent > 0


async def test_gcs_is_told_of_a_refusal_before_takeoff(map1):
    """A flight refused once the link is up, before the mission starts (here: fences from a vehicle
    that holds none) still tells the ground station: "Beeline: stop: …" and "end FAILED …" (issue 23)."""
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from companion.flight.errors import EXIT_FENCES
    from sim import MockVehicle, VehicleConfig

    fs, anchor, start, goal, _scenario = place_map(map1)
    lat, lon = anchor.to_geodetic(start[None])
    glat, glon = anchor.to_geodetic(goal[None])
    mcfg = MissionConfig(planner=PlannerConfig(profile="guided", sensing="known", margin_m=MARGIN_M),
                         time_scale=SPEEDUP, failsafe=FailsafeConfig())
    gcs = GcsClient()
    try:
        cfg = VehicleConfig(dialect="ardupilot", sysid=1, home=(float(lat[0]), float(lon[0]), anchor.alt_m, 0.0),
                            speedup=SPEEDUP, out=None, listen=("127.0.0.1", 0), fences_path=None)
        async with MockVehicle(cfg) as v:
            async with Relay(v.listen_address[:2], ("127.0.0.1", gcs.port)) as relay:
                opts = FlyOptions(connect=f"udpout:127.0.0.1:{relay.port}", goal=(float(glat[0]), float(glon[0])),
                                  mission_cfg=mcfg, fences_from_vehicle=True)
                result = await asyncio.wait_for(fly_async(opts), 60)
                await asyncio.sleep(0.5)
    finally:
        gcs.close()
    assert result.exit_code == EXIT_FENCES, result.reason
    texts = [t for _sys, compid, _sev, t in gcs.texts if compid == mav2.MAV_COMP_ID_ONBOARD_COMPUTER]
    assert any(t.startswith("Beeline: stop: ") for t in texts), texts
    assert any(t.startswith("Beeline: end FAILED 0/1 legs") for t in texts), texts
