"""Mock-vehicle hardening (issue 9): peers only from valid MAVLink and capped, PARAM_SET ranges,
absurd targets refused, bounded truth track, one-line CLI errors, a seeded UDP fuzz."""

from __future__ import annotations

import math
import socket
import struct
import time

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim import SimProcess
from sim.cli import main
from sim.log import read_log
from sim.link.peers import MAX_PEERS, PeerTable

MAV = mavutil.mavlink
KEY = bytes(range(32))
NAN, INF = float("nan"), float("inf")


def _heartbeat_frame(src: int = 200) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=src, srcComponent=190)
    return mav.heartbeat_encode(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)


def _sockets(n: int) -> list[socket.socket]:
    out = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        out.append(s)
    return out


def _received(s: socket.socket) -> int:
    n = 0
    while True:
        try:
            s.recvfrom(65535)
            n += 1
        except (BlockingIOError, OSError):
            return n


def _wait(pred, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


# --- peers -------------------------------------------------------------------------------------
def test_peer_table_caps_and_expires():
    t = PeerTable(max_peers=2, timeout_s=10.0)
    assert t.heard(("a", 1), 0.0) and t.heard(("b", 1), 0.0) and not t.heard(("c", 1), 0.0)
    assert t.refused == 1 and list(t) == [("a", 1), ("b", 1)]
    assert t.heard(("a", 1), 9.0)  # a known peer is always refreshed
    assert t.expire(10.5) == [("b", 1)] and t.heard(("c", 1), 10.5)


@pytest.mark.timeout(60)
def test_junk_senders_never_become_peers_and_valid_ones_are_capped(threaded_vehicle):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0)
    port = v.listen_address[1]
    rng = np.random.default_rng(9)
    junk = _sockets(300)
    valid = _sockets(20)
    try:
        for i, s in enumerate(junk):  # one datagram each: random bytes, or a MAVLink 2 frame with a bad CRC
            data = bytearray(_heartbeat_frame()) if rng.random() < 0.5 else bytearray(rng.bytes(20))
            if data[0] == 0xFD:
                data[-1] ^= 0x5A
            s.sendto(bytes(data), ("127.0.0.1", port))
            if i % 20 == 19:
                time.sleep(0.01)  # pace: do not overflow the vehicle's socket buffer
        assert _wait(lambda: v.counters["rx_datagrams"] >= 300)
        assert v.peers == []
        for s in valid:
            s.sendto(_heartbeat_frame(), ("127.0.0.1", port))
        assert _wait(lambda: v.counters["rx_datagrams"] >= 320)
        assert len(v.peers) == MAX_PEERS
        answered: set[int] = set()

        def poll() -> bool:
            answered.update(i for i, s in enumerate(valid) if _received(s) > 0)
            return len(answered) >= MAX_PEERS
        assert _wait(poll, 10.0)
        time.sleep(0.3)
        poll()
        assert len(answered) == MAX_PEERS  # the capped peers get telemetry, the others do not
        assert sum(_received(s) for s in junk) == 0  # and nothing goes to the junk senders
    finally:
        for s in junk + valid:
            s.close()


@pytest.mark.timeout(60)
def test_with_require_signing_rejected_frames_never_make_a_peer(threaded_vehicle):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0, signing_key=KEY, require_signing=True)
    port = v.listen_address[1]
    unsigned, forged, signed, hb = _sockets(4)
    try:
        plain = mavlink.MAVLink(None, srcSystem=201, srcComponent=190)
        unsigned.sendto(plain.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(plain), ("127.0.0.1", port))
        bad = mavlink.MAVLink(None, srcSystem=202, srcComponent=190)
        bad.signing.secret_key, bad.signing.sign_outgoing = bytes(32), True
        bad.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        forged.sendto(bad.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(bad), ("127.0.0.1", port))
        mav = mavlink.MAVLink(None, srcSystem=203, srcComponent=190)
        mav.signing.secret_key, mav.signing.sign_outgoing = KEY, True
        mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        signed.sendto(mav.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", port))
        assert _wait(lambda: len(v.peers) == 1)
        assert v.peers == [signed.getsockname()] and v.counters["rx_unsigned_rejected"] == 2
        # a heartbeat is accepted unsigned (as the autopilots do), so its sender is answered, signed
        hb.sendto(_heartbeat_frame(), ("127.0.0.1", port))
        assert _wait(lambda: len(v.peers) == 2)
    finally:
        for s in (unsigned, forged, signed, hb):
            s.close()


# --- parameters --------------------------------------------------------------------------------
@pytest.mark.timeout(60)
def test_param_set_out_of_range_or_non_finite_is_refused_with_the_current_value(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=2.0)
    c = client_factory(v.listen_address[1])
    for value in (-1e38, NAN, INF, 10.0, 600.0):
        c.drain()
        c.m.mav.param_set_send(1, 1, b"WPNAV_ACCEL", value, MAV.MAV_PARAM_TYPE_REAL32)
        pv = c.recv("PARAM_VALUE", cond=lambda m: m.param_id == "WPNAV_ACCEL")
        assert pv is not None and pv.param_value == 250.0, value
    assert v.params.get("WPNAV_ACCEL") == 250.0 and v.counters["params_refused"] == 5
    c.m.mav.param_set_send(1, 1, b"WPNAV_ACCEL", 400.0, MAV.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", cond=lambda m: m.param_id == "WPNAV_ACCEL" and m.param_value == 400.0)
    assert pv is not None and v.params.get("WPNAV_ACCEL") == 400.0
    c.m.mav.param_set_send(1, 1, b"FENCE_ENABLE", 300.0, MAV.MAV_PARAM_TYPE_INT8)  # does not fit an INT8
    pv = c.recv("PARAM_VALUE", cond=lambda m: m.param_id == "FENCE_ENABLE")
    assert pv is not None and pv.param_value == 0.0


@pytest.mark.timeout(60)
def test_px4_com_of_loss_t_range(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=2.0)
    c = client_factory(v.listen_address[1])
    c.m.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 61.0, MAV.MAV_PARAM_TYPE_REAL32)
    assert c.recv("STATUSTEXT", cond=lambda m: "COM_OF_LOSS_T" in m.text) is not None
    assert v.params.get("COM_OF_LOSS_T") == 1.0
    c.m.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 5.0, MAV.MAV_PARAM_TYPE_REAL32)
    assert c.recv("PARAM_VALUE", cond=lambda m: m.param_id == "COM_OF_LOSS_T" and m.param_value == 5.0)
    wire = struct.unpack("<f", struct.pack("<i", 99))[0]  # bytewise INT32 99: outside GF_ACTION 0..5
    c.m.mav.param_set_send(1, 1, b"GF_ACTION", wire, MAV.MAV_PARAM_TYPE_INT32)
    assert c.recv("PARAM_VALUE", cond=lambda m: m.param_id == "GF_ACTION") is not None
    assert v.params.get("GF_ACTION") == 2


# --- targets -----------------------------------------------------------------------------------
@pytest.mark.timeout(60)
def test_absurd_targets_are_refused_never_flown_towards(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0)
    c = client_factory(v.listen_address[1])
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == 0
    v.wait_until_blocking(lambda s: s.rel_alt_m > 4.7, 30)
    c.drain()  # a GCS reads continuously: a full socket buffer (the climb unread) would drop the text
    for x, y, z in ((3.4e38, 0.0, -5.0), (200_000.0, 0.0, -5.0), (0.0, 0.0, -1e6), (NAN, 0.0, -5.0)):
        c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, x, y, z,
                                                   0, 0, 0, 0, 0, 0, 0, 0)
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0,
                                               1e9, 0, 0, 0, 0, 0, 0, 0)  # velocity 1e9 m/s
    c.m.mav.set_position_target_global_int_send(0, 1, 1, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 3576,
                                                2_000_000_000, 0, 5.0, 0, 0, 0, 0, 0, 0, 0, 0)  # lat 200 deg
    text = c.recv("STATUSTEXT", cond=lambda m: m.text.startswith("Target refused"))
    assert text is not None
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1e30) == MAV.MAV_RESULT_FAILED
    assert c.command(MAV.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 3.4e38, 8.0, 5.0) == MAV.MAV_RESULT_DENIED
    assert _wait(lambda: v.counters["targets_implausible"] >= 8)
    c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, 3.4e38, 0, -5,
                                               0, 0, 0, 0, 0, 0, 0, 0)
    assert c.recv("STATUSTEXT", 1.0, cond=lambda m: m.text.startswith("Target refused")) is None  # once only
    t0 = v.state.time_s
    v.wait_until_blocking(lambda s: s.time_s > t0 + 3.0, 10)
    s = v.state
    assert math.hypot(s.north_m, s.east_m) < 0.5 and abs(s.rel_alt_m - 5.0) < 0.5 and s.mode == "GUIDED"


@pytest.mark.timeout(60)
def test_truth_track_is_a_ring_buffer_and_the_log_keeps_everything(threaded_vehicle, tmp_path):
    log = tmp_path / "truth.jsonl"
    v = threaded_vehicle(dialect="ardupilot", speedup=20.0, track_max_samples=25, log_path=str(log))
    v.wait_until_blocking(lambda s: s.time_s > 6.0, 20)
    track = v.track
    assert len(track) == 25 and track[-1][0] > 5.0
    time.sleep(0.2)
    states = [r for r in read_log(log) if "event" not in r]
    assert len(states) >= 55 and states[0]["t_s"] < 0.2


# --- command line ------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, names", [
    (["-I", "-5000"], "--instance"),
    (["-I", "100000"], "--instance"),
    (["--home"], "--home"),
    (["--sysid", "0"], "--sysid"),
    (["--nonsense"], "--nonsense"),
    (["--listen", "udp:127.0.0.1:65530", "-I", "5"], "--listen"),
    (["--log", "/missing/dir/x.jsonl"], "--log"),
])
def test_cli_bad_input_is_one_line_exit_2(argv, names, capsys):
    assert main(argv + ["--out", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and names in err, err


@pytest.mark.parametrize("content", [b"\x00\xff\xfe\x89PNG binary", b"{\"type\": \"FeatureCollection\", \"features\": 3}",
                                     b"[" * 100000])
def test_cli_bad_fence_file_is_one_line_exit_2(content, tmp_path, capsys):
    f = tmp_path / "binary.json"
    f.write_bytes(content)
    assert main(["--fences", str(f), "--out", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(f) in err and "Traceback" not in err, err


@pytest.mark.timeout(60)
def test_cli_accepts_a_southern_western_home():
    with SimProcess(["--home", "-33.9,-151.2,10", "--listen", "udp:127.0.0.1:0", "--out", "none",
                     "--speedup", "2"]) as p:
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{p.listen_address[1]}", source_system=255)
        try:
            home = None
            for _ in range(20):
                m.mav.command_long_send(1, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0, MAV.MAVLINK_MSG_ID_HOME_POSITION,
                                        0, 0, 0, 0, 0, 0)
                home = m.recv_match(type="HOME_POSITION", blocking=True, timeout=0.5)
                if home is not None:
                    break
            assert home is not None and abs(home.latitude / 1e7 + 33.9) < 1e-6
            assert abs(home.longitude / 1e7 + 151.2) < 1e-6
        finally:
            m.close()


# --- fuzz --------------------------------------------------------------------------------------
def _hostile_frames(rng: np.random.Generator) -> list[bytes]:
    """Valid frames of every handled message with NaN/inf/huge fields."""
    mav = mavlink.MAVLink(None, srcSystem=77, srcComponent=190)
    bad = [NAN, INF, -INF, 3.4e38, -3.4e38, 0.0]
    f = lambda: float(rng.choice(bad))  # noqa: E731
    i32 = lambda: int(rng.choice([2**31 - 1, -2**31, 0]))  # noqa: E731
    msgs = [
        mav.heartbeat_encode(int(rng.integers(0, 40)), int(rng.integers(0, 20)), 255, 2**32 - 1, 255),
        mav.ping_encode(2**64 - 1, 2**32 - 1, 0, 0),
        mav.timesync_encode(0, -2**63),
        mav.request_data_stream_encode(1, 1, int(rng.integers(0, 256)), 65535, 1),
        mav.request_data_stream_encode(1, 1, 0, 0, 1),
        mav.param_request_list_encode(1, 1),
        mav.param_request_read_encode(1, 1, b"\xff" * 16, -1),
        mav.param_request_read_encode(1, 1, b"", 32767),
        mav.param_set_encode(1, 1, b"WPNAV_SPEED", f(), 9),
        mav.param_set_encode(1, 1, b"FENCE_ENABLE", f(), 2),
        mav.param_set_encode(1, 1, b"\xfe\xff" * 8, f(), 6),
        mav.set_mode_encode(1, 1, 2**32 - 1),
        mav.set_position_target_local_ned_encode(0, 1, 1, int(rng.integers(0, 30)), int(rng.integers(0, 65536)),
                                                 f(), f(), f(), f(), f(), f(), f(), f(), f(), f(), f()),
        mav.set_position_target_global_int_encode(0, 1, 1, int(rng.integers(0, 30)), int(rng.integers(0, 65536)),
                                                  i32(), i32(), f(), f(), f(), f(), f(), f(), f(), f(), f()),
        mav.command_long_encode(1, 1, int(rng.choice([22, 16, 21, 20, 176, 192, 178, 207, 511, 510, 512, 400, 300,
                                                      int(rng.integers(0, 65536))])), 0,
                                f(), f(), f(), f(), f(), f(), f()),
        mav.command_int_encode(1, 1, int(rng.integers(0, 30)), int(rng.choice([192, 22, 176, 511, 300])), 0, 0,
                               f(), f(), f(), f(), i32(), i32(), f()),
        mav.mission_count_encode(1, 1, 65535, int(rng.integers(0, 256))),
        mav.mission_item_int_encode(1, 1, int(rng.integers(0, 65536)), 0, int(rng.integers(0, 65536)), 0, 0,
                                    f(), f(), f(), f(), i32(), i32(), f(), int(rng.integers(0, 256))),
        mav.mission_item_encode(1, 1, 0, 0, 16, 0, 0, f(), f(), f(), f(), f(), f(), f(), 1),
        mav.mission_request_list_encode(1, 1, int(rng.integers(0, 256))),
        mav.mission_request_int_encode(1, 1, 65535, int(rng.integers(0, 256))),
        mav.mission_clear_all_encode(1, 1, 255),
        mav.mission_ack_encode(1, 1, 255, 255),
    ]
    return [m.pack(mav) for m in msgs]


@pytest.mark.timeout(120)
def test_seeded_udp_fuzz_never_crashes_the_vehicle_and_peers_stay_capped(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0, signing_key=KEY)
    port = v.listen_address[1]
    c = client_factory(port)  # the real GCS, heard before the flood: keeps its peer slot
    rng = np.random.default_rng(20240609)
    senders = _sockets(24)
    forged = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    forged.signing.secret_key, forged.signing.sign_outgoing = bytes(32), True
    forged.signing.timestamp = 2**48 - 5000
    sent = 0
    try:
        with c.heartbeating():
            for i in range(3000):
                kind = i % 6
                if kind == 0:
                    data = rng.bytes(int(rng.integers(1, 300)))
                elif kind in (1, 2):
                    frames = _hostile_frames(rng)
                    data = frames[int(rng.integers(0, len(frames)))]
                    if kind == 2:  # truncated or corrupted copy
                        b = bytearray(data)
                        if rng.random() < 0.5:
                            b = b[: int(rng.integers(1, len(b)))]
                        else:
                            b[int(rng.integers(0, len(b)))] ^= int(rng.integers(1, 256))
                        data = bytes(b)
                elif kind == 3:  # forged signature, far-future timestamp, naming the GCS's stream
                    data = forged.command_long_encode(1, 1, 176, 0, 1, 5, 0, 0, 0, 0, 0).pack(forged)
                elif kind == 4:  # several frames glued together, some garbage between
                    frames = _hostile_frames(rng)
                    data = b"".join(frames[int(j)] + rng.bytes(int(rng.integers(0, 5)))
                                    for j in rng.integers(0, len(frames), 4))
                else:
                    data = b"\xfd" + rng.bytes(int(rng.integers(0, 60)))
                senders[i % len(senders)].sendto(data, ("127.0.0.1", port))
                sent += 1
                if i % 100 == 99:
                    # paced by the receiver, not by the clock: a slow host must not overflow the
                    # socket buffer (the kernel drops what the vehicle has not read yet)
                    _wait(lambda: v.counters["rx_datagrams"] >= sent * 0.95, 10)
                    for s in senders:
                        _received(s)
            assert _wait(lambda: v.counters["rx_datagrams"] >= sent * 0.9, 10), sorted(v.counters.items())
            assert c.wait_heartbeat() is not None
            assert c.command(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    finally:
        for s in senders:
            s.close()
    k = v.counters
    assert k["rx_handler_errors"] == 0 and k.get("sim_errors", 0) == 0, k
    assert len(v.peers) <= MAX_PEERS and c.m.port.getsockname()[1] in [p for _h, p in v.peers]
    assert v.state.time_s > 1.0 and math.isfinite(v.state.north_m) and math.isfinite(v.state.down_m)
    assert v.signing is not None and v.signing.counts["good"] == 0 and v.signing.counts["bad_signature"] >= 400
