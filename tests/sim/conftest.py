"""Shared helpers for the mock-vehicle tests: a blocking pymavlink client with retries."""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")  # before mavutil is imported: speak MAVLink 2 from the first frame
from pymavlink import mavutil  # noqa: E402

from sim import MockVehicle, VehicleConfig  # noqa: E402

NAN = float("nan")


class Client:
    """A pymavlink (mavutil) GCS talking to a vehicle at `port` with udpout, sysid 255."""

    def __init__(self, port: int, host: str = "127.0.0.1", source_system: int = 255, source_component: int = 190,
                 streams: bool = True, **kwargs: Any):
        self.m = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=source_system,
                                            source_component=source_component, **kwargs)
        self.heartbeat()
        # mavutil sends MAVLink 1 until it hears MAVLink 2 (extensions such as mission_type would be lost)
        hb = self.wait_heartbeat(5.0)
        if streams and hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
            self.ask_for_streams(hb.get_srcSystem(), hb.get_srcComponent())

    def ask_for_streams(self, sysid: int, compid: int) -> None:
        """What a GCS does on connecting to ArduPilot, whose ports stream nothing until asked
        (SRn_* default 0): every group at 10 Hz, and the state and home messages no group holds."""
        mav = mavutil.mavlink
        self.m.mav.request_data_stream_send(sysid, compid, mav.MAV_DATA_STREAM_ALL, 10, 1)
        for mid, us in ((mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5e5), (mav.MAVLINK_MSG_ID_HOME_POSITION, 2e6)):
            self.m.mav.command_long_send(sysid, compid, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, us, 0, 0, 0, 0, 0)

    def heartbeat(self) -> None:
        self._last_hb = time.monotonic()
        self.m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def recv(self, type_: str | list[str], timeout_s: float = 3.0, cond: Any = None) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            if time.monotonic() - self._last_hb > 1.0:  # a GCS heartbeats at 1 Hz
                self.heartbeat()
            msg = self.m.recv_match(type=type_, blocking=True, timeout=min(left, 0.2))
            if msg is None:
                continue
            if cond is None or cond(msg):
                return msg

    def drain(self) -> None:
        while self.m.recv_match(blocking=False) is not None:
            pass

    def command(self, command: int, *params: float, retries: int = 8, timeout_s: float = 0.5) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.drain()
        for _ in range(retries):
            self.m.mav.command_long_send(1, 1, command, 0, *p)
            ack = self.recv("COMMAND_ACK", timeout_s, cond=lambda a: a.command == command)
            if ack is not None:
                return int(ack.result)
        return None

    def wait_heartbeat(self, timeout_s: float = 5.0, cond: Any = None) -> Any:
        return self.recv("HEARTBEAT", timeout_s, cond=lambda h: h.get_srcComponent() == 1 and (cond is None or cond(h)))

    # --- mission protocol (client side, with retries) ---------------------------------------
    def upload(self, items: list[dict[str, Any]], mission_type: int, timeout_s: float = 0.3,
               max_tries: int = 60, texts: list[str] | None = None) -> int | None:
        """Upload MISSION_ITEM_INT dicts; returns the MISSION_ACK type (None on give-up).
        ``texts`` collects the STATUSTEXTs that arrive before the ACK."""
        mav = self.m.mav
        send_count = lambda: mav.mission_count_send(1, 1, len(items), mission_type)  # noqa: E731
        last = send_count
        last()
        tries = 0
        while tries < max_tries:
            msg = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"] + (["STATUSTEXT"] if texts is not None else []),
                            timeout_s, cond=lambda x: x.get_type() == "STATUSTEXT" or x.mission_type == mission_type)
            if msg is not None and msg.get_type() == "STATUSTEXT":
                assert texts is not None
                texts.append(msg.text)
                continue
            if msg is None:
                tries += 1
                last()
                continue
            if msg.get_type() == "MISSION_ACK":
                return int(msg.type)
            it = items[msg.seq]

            def send_item(seq: int = msg.seq, it: dict[str, Any] = it) -> None:
                mav.mission_item_int_send(1, 1, seq, it.get("frame", 0), it["command"], int(seq == 0), 0,
                                          it.get("param1", 0.0), it.get("param2", 0.0), it.get("param3", 0.0),
                                          it.get("param4", 0.0), it["x"], it["y"], it.get("z", 0.0), mission_type)
            last = send_item
            last()
        return None

    def download(self, mission_type: int, timeout_s: float = 0.3, max_tries: int = 60) -> list[Any] | None:
        mav = self.m.mav
        count = None
        for _ in range(max_tries):
            mav.mission_request_list_send(1, 1, mission_type)
            msg = self.recv("MISSION_COUNT", timeout_s, cond=lambda x: x.mission_type == mission_type)
            if msg is not None:
                count = msg.count
                break
        if count is None:
            return None
        items = []
        for seq in range(count):
            for _ in range(max_tries):
                mav.mission_request_int_send(1, 1, seq, mission_type)
                msg = self.recv("MISSION_ITEM_INT", timeout_s,
                                cond=lambda x: x.mission_type == mission_type and x.seq == seq)
                if msg is not None:
                    items.append(msg)
                    break
            else:
                return None
        mav.mission_ack_send(1, 1, 0, mission_type)
        return items

    @contextlib.contextmanager
    def heartbeating(self, rate_hz: float = 5.0):
        """Send heartbeats from a background thread while the block runs (for blocking waits)."""
        stop = threading.Event()

        def run() -> None:
            while not stop.wait(1.0 / rate_hz):
                self.heartbeat()
        t = threading.Thread(target=run, daemon=True)
        t.start()
        try:
            yield
        finally:
            stop.set()
            t.join(2.0)

    def close(self) -> None:
        self.m.close()


@pytest.fixture(autouse=True)
def strict_sim_processes(monkeypatch):
    """`python -m sim` started by these tests (SimProcess, main()) is strict too (sim/strict.py)."""
    monkeypatch.setenv("BEELINE_SIM_STRICT", "1")


@pytest.fixture
def threaded_vehicle():
    """Factory: start a MockVehicle in a background thread; everything is stopped at teardown.

    Strict (VehicleConfig's default): an exception in the vehicle's own code stops it, and the
    teardown re-raises it (after stopping every vehicle), so a broken mock fails the test."""
    runners = []

    def start(**kwargs: Any) -> MockVehicle:
        kwargs.setdefault("listen", ("127.0.0.1", 0))
        runner = MockVehicle(VehicleConfig(**kwargs)).run_in_thread()
        v = runner.__enter__()
        runners.append(runner)
        return v

    yield start
    errors = []
    for r in reversed(runners):
        try:
            r.__exit__(None, None, None)
        except Exception as exc:  # noqa: BLE001  (stop the others first, then fail)
            errors.append(exc)
    if errors:
        raise errors[0]


@pytest.fixture
def client_factory():
    clients: list[Client] = []

    def make(port: int, **kwargs: Any) -> Client:
        c = Client(port, **kwargs)
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.close()


def finite(x: float) -> bool:
    return math.isfinite(x)
