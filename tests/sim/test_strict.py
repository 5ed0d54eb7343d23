"""Strict mode (sim/strict.py): an error in the mock's own code fails the run loudly; hostile
(malformed) input never does; `python -m sim` stays lenient unless BEELINE_SIM_STRICT=1."""

from __future__ import annotations

import socket
import threading
import time
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim import MockVehicle, SimulationError, VehicleConfig, free_udp_port
from sim.autopilot import commands, messages as handlers
from sim.autopilot.base import Autopilot
from sim.cli import build_parser, config_from_args, main

M = mavlink


class _Boom(Exception):
    """The deliberate bug."""


def _boom(*_args: Any) -> Any:
    raise _Boom("deliberately broken")


def _gcs() -> mavlink.MAVLink:
    return mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def _ping(mav: mavlink.MAVLink, seq: int = 1) -> bytes:
    return mav.ping_encode(123, seq, 0, 0).pack(mav)


def _socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


def _answers(s: socket.socket, port: int, frame: bytes, msg_type: str, timeout_s: float = 5.0) -> Any:
    """Send `frame` until a message of `msg_type` comes back (None on timeout)."""
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        s.sendto(frame, ("127.0.0.1", port))
        try:
            data, _ = s.recvfrom(65535)
        except OSError:
            continue
        for msg in rx.parse_buffer(data) or []:
            if msg.get_type() == msg_type:
                return msg
    return None


def _wait(pred: Any, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return bool(pred())


def test_strict_is_the_library_default_and_must_be_a_bool():
    assert VehicleConfig().strict is True
    with pytest.raises(ValueError, match="strict"):
        VehicleConfig(strict=1)  # type: ignore[arg-type]


def test_a_broken_handler_fails_the_run_loudly(monkeypatch):
    monkeypatch.setitem(handlers.HANDLERS, "PING", _boom)
    runner = MockVehicle(VehicleConfig(listen=("127.0.0.1", 0))).run_in_thread()
    v = runner.__enter__()
    s = _socket()
    try:
        s.sendto(_ping(_gcs()), v.listen_address)
        with pytest.raises(SimulationError, match="PING") as info:
            v.wait_until_blocking(lambda st: False, timeout_s=10.0)
        assert isinstance(info.value.__cause__, _Boom)
        assert v.failed and v.counters["rx_handler_errors"] == 1
    finally:
        s.close()
        with pytest.raises(SimulationError):
            runner.__exit__(None, None, None)  # the teardown fails too


async def test_a_broken_physics_step_fails_the_run_loudly(monkeypatch):
    monkeypatch.setattr(Autopilot, "controller", _boom)
    with pytest.raises(SimulationError, match="simulation step failed"):  # raised again by __aexit__
        async with MockVehicle(VehicleConfig(listen=("127.0.0.1", 0), speedup=10.0)) as v:
            with pytest.raises(SimulationError) as info:
                await v.wait_until(lambda st: False, timeout_s=10.0)
            assert isinstance(info.value.__cause__, _Boom) and v.counters["sim_errors"] == 1
            t = v.state.time_s
            await v.wait_failed()
        assert v.state.time_s == t  # stopped: no more steps


def test_a_broken_command_is_acked_failed_and_fails_the_run(monkeypatch):
    monkeypatch.setitem(commands.COMMANDS, M.MAV_CMD_DO_SET_HOME, _boom)
    runner = MockVehicle(VehicleConfig(listen=("127.0.0.1", 0))).run_in_thread()
    v = runner.__enter__()
    s = _socket()
    try:
        mav = _gcs()
        frame = mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_HOME, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
        ack = _answers(s, v.listen_address[1], frame, "COMMAND_ACK")
        assert ack is not None and ack.command == M.MAV_CMD_DO_SET_HOME and ack.result == M.MAV_RESULT_FAILED
        assert _wait(lambda: v.failed)
    finally:
        s.close()
        with pytest.raises(SimulationError, match=f"command {M.MAV_CMD_DO_SET_HOME} failed"):
            runner.__exit__(None, None, None)


def test_malformed_packets_never_fail_a_strict_vehicle(threaded_vehicle):
    v = threaded_vehicle()
    port = v.listen_address[1]
    mav = _gcs()
    good = mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    s = _socket()
    try:
        for data in (b"\x00" * 40, b"\xfd" * 300, good[:7], bytes(bad_crc), b"\xfe\x05" + bytes(20), good + b"junk"):
            s.sendto(data, ("127.0.0.1", port))
        assert _wait(lambda: v.counters["rx_datagrams"] >= 6)
        assert _answers(s, port, _ping(mav), "PING") is not None  # still answering
    finally:
        s.close()
    k = v.counters
    assert not v.failed and k["rx_handler_errors"] == 0 and k.get("sim_errors", 0) == 0
    assert k["rx_bad_crc"] >= 1 and k["rx_truncated"] + k["rx_garbage_bytes"] > 0


def test_a_lenient_vehicle_logs_the_error_and_carries_on(monkeypatch, threaded_vehicle):
    monkeypatch.setitem(handlers.HANDLERS, "TIMESYNC", _boom)
    v = threaded_vehicle(strict=False)
    port = v.listen_address[1]
    mav = _gcs()
    s = _socket()
    try:
        s.sendto(mav.timesync_encode(0, 5).pack(mav), ("127.0.0.1", port))
        assert _wait(lambda: v.counters["rx_handler_errors"] == 1)
        assert _answers(s, port, _ping(mav), "PING") is not None
        v.wait_until_blocking(lambda st: st.time_s > 0.5, timeout_s=10.0)  # no SimulationError
    finally:
        s.close()
    assert not v.failed


def test_the_command_line_is_lenient_unless_the_environment_says_strict(monkeypatch):
    monkeypatch.delenv("BEELINE_SIM_STRICT", raising=False)
    assert config_from_args(build_parser().parse_args(["--out", "none"])).strict is False
    monkeypatch.setenv("BEELINE_SIM_STRICT", "1")
    assert config_from_args(build_parser().parse_args(["--out", "none"])).strict is True


@pytest.mark.timeout(60)
def test_strict_command_line_exits_1_with_one_line(monkeypatch, capsys):
    monkeypatch.setenv("BEELINE_SIM_STRICT", "1")
    monkeypatch.setitem(handlers.HANDLERS, "PING", _boom)
    port = free_udp_port()
    stop = threading.Event()

    def poke() -> None:
        mav = _gcs()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop.wait(0.05):
                s.sendto(_ping(mav), ("127.0.0.1", port))

    t = threading.Thread(target=poke, daemon=True)
    t.start()
    try:
        rc = main(["--listen", f"udp:127.0.0.1:{port}", "--out", "none"])
    finally:
        stop.set()
        t.join(2.0)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and err and "error handling PING" in err[-1] and err[-1].startswith("python -m sim: error:")
