"""Fence truth (breach counting, FENCE_STATUS, FENCE_ACTION), signing, garbage input, several peers."""

from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest
from pymavlink import mavutil

from sim import free_udp_port

MAV = mavutil.mavlink
KEY = bytes(range(32))


def _scenario(tmp_path, obstacles, bounds=None):
    p = tmp_path / "scenario.json"
    p.write_text(json.dumps({"frame": "local_ned", "bounds": bounds, "start": [0, 0], "goal": [40, 0],
                             "obstacles": obstacles}), encoding="utf-8")
    return str(p)


def _fly_north(v, c, north_m, alt=5.0):
    assert c.wait_heartbeat() is not None
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == 0
    v.wait_until_blocking(lambda s: s.rel_alt_m > alt - 0.3, 30)
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, north_m, 0, -alt,
                                               0, 0, 0, 0, 0, 0, 0, 0)


@pytest.mark.timeout(60)
def test_flight_through_exclusion_zone_is_counted(threaded_vehicle, client_factory, tmp_path):
    log = tmp_path / "truth.jsonl"
    # the fence enabled to report only (FENCE_ACTION 0): ArduPilot sends FENCE_STATUS only while enabled
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0, fences_path=_scenario(tmp_path, [[10, -5, 20, 5]]),
                         log_path=str(log), params={"FENCE_ENABLE": 1, "FENCE_ACTION": 0})
    c = client_factory(v.listen_address[1])
    _fly_north(v, c, 30.0)
    v.wait_until_blocking(lambda s: s.north_m > 29.5, 30)
    assert v.breach_count == 1 and v.state.breach_count == 1 and not v.state.in_breach
    c.drain()
    fs = c.recv("FENCE_STATUS", cond=lambda m: m.breach_count == 1)
    assert fs is not None and fs.breach_status == 0 and fs.breach_type == MAV.FENCE_BREACH_BOUNDARY
    assert fs.breach_time > 0
    # fly back through it: a second entry counts again
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, 15, 0, -5,
                                               0, 0, 0, 0, 0, 0, 0, 0)
    s = v.wait_until_blocking(lambda s: s.in_breach, 20)
    assert s.breach_count == 2
    fs = c.recv("FENCE_STATUS", cond=lambda m: m.breach_status == 1)
    assert fs is not None and fs.breach_count == 2
    # the fence is downloadable as mission items, too
    down = c.download(MAV.MAV_MISSION_TYPE_FENCE)
    assert [d.command for d in down] == [5002] * 4
    v.set_faults()  # no-op, API smoke
    from sim.log import read_log
    time.sleep(0.3)
    events = [r for r in read_log(log) if r.get("event") == "breach"]
    assert len(events) == 2 and events[0]["kind"] == "exclusion"


@pytest.mark.timeout(60)
def test_fence_action_brake_when_enabled(threaded_vehicle, client_factory, tmp_path):
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0, fences_path=_scenario(tmp_path, [[10, -5, 20, 5]]),
                         params={"FENCE_ENABLE": 1, "FENCE_ACTION": 4})
    c = client_factory(v.listen_address[1])
    _fly_north(v, c, 30.0)
    texts = []
    end = time.monotonic() + 30
    while time.monotonic() < end:  # keep reading (no backlog) until the heartbeat shows BRAKE
        m = c.recv(["HEARTBEAT", "STATUSTEXT"], 1.0)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        elif m.get_srcComponent() == 1 and m.custom_mode == 17:
            break
    assert "Fence Breached" in texts
    s = v.wait_until_blocking(lambda s: s.mode == "BRAKE", 5)
    assert s.breach_count == 1
    s = v.wait_until_blocking(lambda s: abs(s.vn) < 0.01, 20)
    assert s.north_m < 20.0  # braked inside the zone instead of flying to 30 m


@pytest.mark.timeout(60)
def test_px4_inclusion_exit_counted_and_uploaded_fence_replaces_geometry(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=8.0, params={"GF_ACTION": 3})
    c = client_factory(v.listen_address[1])
    lat0, lon0 = v.origin.lat_deg, v.origin.lon_deg
    items = [dict(command=5003, param1=15.0, x=int(lat0 * 1e7), y=int(lon0 * 1e7))]
    assert c.upload(items, MAV.MAV_MISSION_TYPE_FENCE) == 0
    assert len(v.fence.zones) == 1 and v.fence.zones[0].inclusion
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 7) == 0
    v.wait_until_blocking(lambda s: s.mode == "AUTO.LOITER" and s.rel_alt_m > 2.0, 20)
    lat, lon = v.origin.to_latlon(30.0, 0.0)
    r = c.command(MAV.MAV_CMD_DO_REPOSITION, -1, 1, 0, float("nan"), lat, lon, v.origin.alt_m + 3.0)  # PX4: AMSL
    assert r == 0, v.state
    s = v.wait_until_blocking(lambda s: s.breach_count == 1, 20)
    s = v.wait_until_blocking(lambda s: s.mode == "AUTO.RTL", 5)
    v.wait_until_blocking(lambda s: s.landed and not s.armed, 60)
    assert v.breach_count == 1


@pytest.mark.timeout(60)
def test_signing_required(threaded_vehicle, tmp_path):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0, signing_key=KEY, require_signing=True)
    port = v.listen_address[1]
    unsigned = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    signed = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254, source_component=190)
    try:
        signed.setup_signing(KEY, sign_outgoing=True)
        for conn in (unsigned, signed):
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        hb = signed.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb._signed  # outgoing frames are signed with the key
        for _ in range(3):
            unsigned.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
        assert unsigned.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5) is None
        assert v.state.mode == "STABILIZE" and v.counters["rx_unsigned_rejected"] >= 3
        ack = None
        for _ in range(6):  # drain first: this socket was not read for a while and may have overflowed
            while signed.recv_match(blocking=False) is not None:
                pass
            signed.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
            ack = signed.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if ack is not None:
                break
        assert ack is not None and ack.result == 0 and ack.target_system == 254, (ack, v.counters, v.state.mode)
        v.wait_until_blocking(lambda s: s.mode == "GUIDED", 5)
        # a frame signed with the wrong key is rejected too
        wrong = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=253)
        wrong.setup_signing(bytes(32), sign_outgoing=True)
        wrong.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0)
        time.sleep(0.5)
        assert v.state.mode == "GUIDED"
        wrong.close()
    finally:
        unsigned.close()
        signed.close()


@pytest.mark.timeout(60)
def test_garbage_bytes_never_crash_and_are_counted(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=2.0)
    port = v.listen_address[1]
    rng = np.random.default_rng(1)
    good = mavutil.mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    frame = good.command_long_encode(1, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(good)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        end = time.monotonic() + 2.5
        n = 0
        while time.monotonic() < end:
            kind = n % 5
            if kind == 0:
                data = rng.bytes(int(rng.integers(1, 300)))
            elif kind == 1:
                data = frame[: int(rng.integers(1, len(frame) - 1))]           # truncated
            elif kind == 2:
                b = bytearray(frame); b[-1] ^= 0xFF; data = bytes(b)           # bad CRC
            elif kind == 3:
                b = bytearray(frame); b[7:10] = (60001).to_bytes(3, "little"); data = bytes(b)  # unknown id
            else:
                data = b"\xfd" + rng.bytes(int(rng.integers(0, 40)))
            s.sendto(data, ("127.0.0.1", port))
            n += 1
            if n % 50 == 0:
                time.sleep(0.005)
    c = client_factory(port)
    assert c.command(MAV.MAV_CMD_REQUEST_MESSAGE, 148) == 0  # still answering
    k = v.counters
    assert k["rx_garbage_bytes"] > 0 and k["rx_bad_crc"] > 0 and k["rx_unknown"] > 0 and k["rx_truncated"] > 0
    assert k["rx_handler_errors"] == 0 and k.get("sim_errors", 0) == 0
    assert v.state.time_s > 4.0


@pytest.mark.timeout(60)
def test_several_peers_each_get_answers_and_silent_peer_does_not_stall(threaded_vehicle, client_factory):
    out_port = free_udp_port()
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", out_port))
    sink.settimeout(3.0)
    try:
        v = threaded_vehicle(dialect="ardupilot", speedup=4.0, out=("127.0.0.1", out_port))
        gcs = client_factory(v.listen_address[1], source_system=255)
        comp = client_factory(v.listen_address[1], source_system=42, source_component=191)
        assert gcs.command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_HOME_POSITION) == 0
        assert comp.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
        assert gcs.recv("HOME_POSITION") is not None and comp.recv("HEARTBEAT") is not None
        data, addr = sink.recvfrom(4096)  # the --out target gets telemetry without ever talking
        assert addr[1] == v.listen_address[1] and data[0] in (0xFD, 0xFE)
        assert len(v.peers) == 2
        # a peer that vanishes (its socket closes) does not stall the vehicle
        gcs.close()
        t0 = v.state.time_s
        v.wait_until_blocking(lambda s: s.time_s > t0 + 4, 5)
        assert comp.command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    finally:
        sink.close()


@pytest.mark.timeout(30)
def test_pymavlink_udpin_on_the_out_port_like_sitl(threaded_vehicle):
    port = free_udp_port()
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        v = threaded_vehicle(dialect="ardupilot", speedup=2.0, out=("127.0.0.1", port), listen=None)
        assert m.wait_heartbeat(timeout=5) is not None  # the vehicle talks first, like SITL
        m.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        assert ack is not None and ack.result == 0 and v.state.mode == "GUIDED"
    finally:
        m.close()


def test_no_fence_status_while_the_fence_is_disabled(threaded_vehicle, client_factory, tmp_path):
    """GCS_MAVLINK::send_fence_status returns while the fence is disabled (FENCE_ENABLE 0, the
    default): a client asking for FENCE_STATUS hears none until the fence is enabled."""
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0, fences_path=_scenario(tmp_path, [[10, -5, 20, 5]]))
    c = client_factory(v.listen_address[1])
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_FENCE_STATUS, 2e5) == 0
    assert c.recv("FENCE_STATUS", 1.5) is None
    assert c.command(MAV.MAV_CMD_DO_FENCE_ENABLE, 1) == 0
    assert c.recv("FENCE_STATUS", 3.0) is not None
