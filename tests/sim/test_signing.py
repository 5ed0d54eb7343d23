"""Signing that an attacker cannot turn off (issue 9): forged far-future frames, future timestamps,
replays after a restart, the persisted state file."""

from __future__ import annotations

import json
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim import MockVehicle, VehicleConfig
from sim.cli import main
from sim.link.signing import SigningGuard, SigningStateError, TICKS_PER_S, now_ticks

M = mavlink
KEY = bytes(range(32))
WRONG_KEY = bytes(32)


def _codec(key: bytes | None, timestamp: int | None = None, src: tuple[int, int] = (255, 190)) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = now_ticks() if timestamp is None else timestamp
    return mav


def _set_mode_frame(mav: mavlink.MAVLink, mode: int) -> bytes:
    return mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, mode, 0, 0, 0, 0, 0).pack(mav)


def _receiver(key: bytes) -> mavlink.MAVLink:
    rx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx.robust_parsing = True
    SigningGuard(key).install(rx)
    return rx


def test_guard_verifies_the_signature_before_touching_stream_state():
    rx = _receiver(KEY)
    forged = _codec(WRONG_KEY, timestamp=2**48 - 100)
    msgs = rx.parse_buffer(_set_mode_frame(forged, 4)) or []
    assert all(isinstance(m, mavlink.MAVLink_bad_data) for m in msgs)  # rejected...
    genuine = _codec(KEY)
    msgs = rx.parse_buffer(_set_mode_frame(genuine, 4)) or []
    assert [m.get_type() for m in msgs] == ["COMMAND_LONG"] and msgs[0]._signed  # ...and harmless


def test_pymavlink_alone_is_poisoned_by_the_forged_frame():
    """Documents the defect the guard fixes (if pymavlink fixes it, this test tells us)."""
    rx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx.robust_parsing = True
    rx.signing.secret_key = KEY
    rx.signing.timestamp = now_ticks()
    rx.signing.allow_unsigned_callback = lambda _m, _i: False
    rx.parse_buffer(_set_mode_frame(_codec(WRONG_KEY, timestamp=2**48 - 100), 4))
    msgs = rx.parse_buffer(_set_mode_frame(_codec(KEY), 4)) or []
    assert not [m for m in msgs if m.get_type() == "COMMAND_LONG"]


def test_validly_signed_far_future_frame_is_rejected_and_does_not_advance_the_stream():
    guard = SigningGuard(KEY)
    rx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rx.robust_parsing = True
    guard.install(rx)
    ahead = _codec(KEY, timestamp=now_ticks() + 120 * TICKS_PER_S)  # 2 min ahead (bound: 60 s)
    assert not [m for m in rx.parse_buffer(_set_mode_frame(ahead, 4)) or [] if m.get_type() == "COMMAND_LONG"]
    assert guard.counts["future"] == 1 and not guard.streams
    ok = rx.parse_buffer(_set_mode_frame(_codec(KEY), 4)) or []
    assert [m.get_type() for m in ok] == ["COMMAND_LONG"]
    # a replay of an accepted frame is old
    frame = _set_mode_frame(_codec(KEY), 5)
    assert [m.get_type() for m in rx.parse_buffer(frame) or []] == ["COMMAND_LONG"]
    assert not [m for m in rx.parse_buffer(frame) or [] if m.get_type() == "COMMAND_LONG"]
    assert guard.counts["replay"] == 1


def _ack(sock: socket.socket, command: int, timeout_s: float) -> object | None:
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data, _ = sock.recvfrom(65535)
        except (socket.timeout, BlockingIOError):
            continue
        for m in rx.parse_buffer(data) or []:
            if m.get_type() == "COMMAND_ACK" and m.command == command:
                return m
    return None


def _send_until_ack(sock: socket.socket, port: int, frames, command: int) -> object | None:
    for frame in frames:
        sock.sendto(frame, ("127.0.0.1", port))
        ack = _ack(sock, command, 0.5)
        if ack is not None:
            return ack
    return None


@pytest.mark.timeout(60)
def test_forged_far_future_frame_does_not_lock_out_the_genuine_stream(threaded_vehicle):
    v = threaded_vehicle(dialect="ardupilot", speedup=2.0, signing_key=KEY, require_signing=True)
    port = v.listen_address[1]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        forged = _codec(WRONG_KEY, timestamp=2**48 - 100)
        for _ in range(3):
            s.sendto(_set_mode_frame(forged, 5), ("127.0.0.1", port))
        genuine = _codec(KEY)
        ack = _send_until_ack(s, port, (_set_mode_frame(genuine, 4) for _ in range(8)), M.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == 0, v.counters
    v.wait_until_blocking(lambda st: st.mode == "GUIDED", 5)
    assert v.signing is not None and v.signing.counts["bad_signature"] >= 3


@pytest.mark.timeout(60)
def test_replay_after_restart_is_rejected_with_a_state_file(tmp_path):
    state = tmp_path / "signing.json"
    cfg = dict(dialect="ardupilot", speedup=2.0, listen=("127.0.0.1", 0), signing_key=KEY, require_signing=True,
               signing_state_path=str(state))
    genuine = _codec(KEY)
    recorded = _set_mode_frame(genuine, 4)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        with MockVehicle(VehicleConfig(**cfg)).run_in_thread() as v:
            port = v.listen_address[1]
            ack = _send_until_ack(s, port, [recorded] + [_set_mode_frame(genuine, 4) for _ in range(6)],
                                  M.MAV_CMD_DO_SET_MODE)
            assert ack is not None and ack.result == 0
            sent_before = v.link.mav.signing.timestamp
        saved = json.loads(state.read_text())
        assert saved["version"] == 1 and KEY.hex() not in state.read_text()  # the key itself is never stored
        with MockVehicle(VehicleConfig(**cfg)).run_in_thread() as v2:
            port = v2.listen_address[1]
            s.sendto(recorded, ("127.0.0.1", port))  # the attacker replays a frame recorded before the restart
            deadline = time.monotonic() + 5
            while v2.signing.counts["replay"] == 0 and time.monotonic() < deadline:
                time.sleep(0.02)
            assert v2.signing.counts["replay"] == 1 and v2.state.mode == "STABILIZE"
            # the genuine sender carries on
            ack = _send_until_ack(s, port, (_set_mode_frame(genuine, 4) for _ in range(8)), M.MAV_CMD_DO_SET_MODE)
            assert ack is not None and ack.result == 0
            assert v2.link.mav.signing.timestamp > sent_before  # its own timestamps keep increasing too


def test_corrupt_state_file_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "state.json"
    bad.write_bytes(b"\x00\xffnot json")
    with pytest.raises(SigningStateError):
        SigningGuard(KEY, bad)
    bad.write_text(json.dumps({"version": 1, "keys": {"x": {"timestamp": "soon"}}}))
    SigningGuard(KEY, bad)  # another key's entry is not ours to judge
    fp = __import__("sim.link.signing", fromlist=["key_fingerprint"]).key_fingerprint(KEY)
    bad.write_text(json.dumps({"version": 1, "keys": {fp: {"timestamp": "soon"}}}))
    with pytest.raises(SigningStateError):
        SigningGuard(KEY, bad)
    assert main(["--signing-key", KEY.hex(), "--signing-state", str(bad), "--out", "none",
                 "--listen", "udp:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(bad) in err


def test_signing_state_needs_a_key(capsys):
    assert main(["--signing-state", "/tmp/x.json", "--out", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--signing-state" in err
