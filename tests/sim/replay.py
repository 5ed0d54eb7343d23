"""A deterministic, sans-IO replay of a scripted ground station against the mock vehicle.

No wall clock and no socket: the vehicle is built as usual, its link is given a capturing
transport, inbound datagrams are fed to the link's receive path at scripted simulated times,
and the physics step and the periodic work are called directly, one PHYSICS_DT_S step at a
time. Every outbound message is recorded (type + fields, floats rounded to 1e-6) as one JSON
line, so a restructure of `sim/` can be checked message for message against a golden file
(tests/data/sim_replay/<dialect>.jsonl, regenerated with BEELINE_REGEN_GOLDEN=1).

The few places where this module touches the vehicle's inside are the `_Driver` methods.
"""

from __future__ import annotations

import json
import math
import struct
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim import MockVehicle, VehicleConfig

M = mavlink
GOLDEN_DIR = Path(__file__).resolve().parents[1] / "data" / "sim_replay"
GCS_ADDR = ("127.0.0.1", 14550)
DT_S = 0.02
WALL_EPOCH_S = 1_000.0          # the fake monotonic clock: WALL_EPOCH_S + simulated time
UNIX_EPOCH_S = 1_700_000_000.0  # the fake time.time(): UNIX_EPOCH_S + simulated time


# ----------------------------------------------------------------------------------------------
# the vehicle's side: the only code that knows how the mock is built inside

class CaptureTransport:
    """Stands in for the asyncio datagram transport: keeps every datagram sent."""

    def __init__(self) -> None:
        self.sent: list[tuple[bytes, tuple[str, int]]] = []

    def sendto(self, data: bytes, addr: tuple[str, int]) -> None:
        self.sent.append((bytes(data), addr))

    def is_closing(self) -> bool:
        return False

    def get_extra_info(self, name: str) -> Any:
        return ("127.0.0.1", 14555) if name == "sockname" else None

    def close(self) -> None:
        pass


class _Driver:
    """Steps one MockVehicle without its event loop."""

    def __init__(self, cfg: VehicleConfig):
        self.vehicle = MockVehicle(cfg)
        self.transport = CaptureTransport()
        self.vehicle.link.transport = self.transport  # type: ignore[assignment]

    def deliver(self, data: bytes, addr: tuple[str, int]) -> None:
        self.vehicle.link.on_datagram(data, addr)

    def step(self) -> None:
        self.vehicle.step_physics()

    def periodic(self) -> None:
        self.vehicle.periodic()


@contextmanager
def fake_clocks(now: Callable[[], float]) -> Iterator[None]:
    """time.monotonic() = WALL_EPOCH_S + now(), time.time() = UNIX_EPOCH_S + now() while inside."""
    mono, wall = time.monotonic, time.time
    time.monotonic = lambda: WALL_EPOCH_S + now()  # type: ignore[assignment]
    time.time = lambda: UNIX_EPOCH_S + now()  # type: ignore[assignment]
    try:
        yield
    finally:
        time.monotonic, time.time = mono, wall  # type: ignore[assignment]


# ----------------------------------------------------------------------------------------------
# recording

def _plain(x: Any) -> Any:
    if isinstance(x, float):
        if not math.isfinite(x):
            return repr(x)
        if x != 0 and abs(x) < 1e-30:  # PX4's bytewise integers in a float field: keep the bits
            return "f32:" + struct.pack("<f", x).hex()
        r = round(x, 6)
        return 0.0 if r == 0 else r
    if isinstance(x, (bytes, bytearray)):
        return bytes(x).hex()
    if isinstance(x, (list, tuple)):
        return [_plain(i) for i in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def record_of(msg: Any) -> dict[str, Any]:
    """Type (`msg`) and fields of one decoded message (unknown ids: their raw frame)."""
    if isinstance(msg, mavlink.MAVLink_unknown):
        return {"msg": msg.get_type(), "raw": bytes(msg.data).hex()}
    d = msg.to_dict()
    d.pop("mavpackettype", None)
    return {"msg": msg.get_type(), **_plain(d)}


# ----------------------------------------------------------------------------------------------
# the scripted ground station

def _pack(mav: Any, msg: Any) -> bytes:
    return bytes(msg.pack(mav))


def _int_as_float(i: int) -> float:
    """PX4's bytewise PARAM_SET encoding of an integer."""
    return struct.unpack("<f", struct.pack("<i", int(i)))[0]


@dataclass
class _Transfer:
    mission_type: int
    items: list[Any] = field(default_factory=list)   # upload: the items to send; download: received
    download: bool = False
    count: int = 0


class Gcs:
    """A ground station that sends scripted messages and answers the mission protocol."""

    def __init__(self, sysid: int = 255, compid: int = 190):
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.outbox: list[bytes] = []
        self.transfers: dict[int, _Transfer] = {}

    def send(self, msg: Any) -> None:
        self.outbox.append(_pack(self.mav, msg))

    def upload(self, mission_type: int, items: list[Any]) -> None:
        self.transfers[mission_type] = _Transfer(mission_type, items)
        self.send(self.mav.mission_count_encode(1, 1, len(items), mission_type))

    def download(self, mission_type: int) -> None:
        self.transfers[mission_type] = _Transfer(mission_type, download=True)
        self.send(self.mav.mission_request_list_encode(1, 1, mission_type))

    def react(self, msg: Any) -> None:
        """Answer the vehicle's side of the mission protocol."""
        t = msg.get_type()
        mt = int(getattr(msg, "mission_type", 0) or 0)
        tr = self.transfers.get(mt)
        if tr is None:
            return
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and not tr.download:
            if 0 <= msg.seq < len(tr.items):
                self.send(tr.items[msg.seq])
        elif t == "MISSION_ACK" and not tr.download:
            self.transfers.pop(mt, None)
        elif t == "MISSION_COUNT" and tr.download:
            tr.count = msg.count
            if tr.count == 0:
                self.send(self.mav.mission_ack_encode(1, 1, 0, mt))
                self.transfers.pop(mt, None)
            else:
                self.send(self.mav.mission_request_int_encode(1, 1, 0, mt))
        elif t == "MISSION_ITEM_INT" and tr.download:
            tr.items.append(msg)
            if len(tr.items) < tr.count:
                self.send(self.mav.mission_request_int_encode(1, 1, len(tr.items), mt))
            else:
                self.send(self.mav.mission_ack_encode(1, 1, 0, mt))
                self.transfers.pop(mt, None)

    # builders ---------------------------------------------------------------------------------
    def heartbeat(self) -> Any:
        return self.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    def command(self, cmd: int, *p: float) -> Any:
        ps = list(p) + [0.0] * (7 - len(p))
        return self.mav.command_long_encode(1, 1, cmd, 0, *ps)

    def command_int(self, cmd: int, frame: int, p1: float, p2: float, p3: float, p4: float,
                    x: int, y: int, z: float) -> Any:
        return self.mav.command_int_encode(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)

    def param_read(self, name: str) -> Any:
        return self.mav.param_request_read_encode(1, 1, name.encode(), -1)

    def param_set(self, name: str, value: float, ptype: int) -> Any:
        return self.mav.param_set_encode(1, 1, name.encode(), value, ptype)

    def set_mode(self, custom_mode: int) -> Any:
        return self.mav.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)

    def pos_local(self, n: float, e: float, d: float) -> Any:
        return self.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DF8,
                                                              n, e, d, 0, 0, 0, 0, 0, 0, 0, 0)

    def vel_local(self, vn: float, ve: float, vd: float) -> Any:
        return self.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DC7,
                                                              0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0)

    def pos_global(self, lat: float, lon: float, rel_alt: float) -> Any:
        return self.mav.set_position_target_global_int_encode(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                               0x0DF8, int(round(lat * 1e7)),
                                                               int(round(lon * 1e7)), rel_alt,
                                                               0, 0, 0, 0, 0, 0, 0, 0)

    def item(self, seq: int, cmd: int, lat: float, lon: float, alt: float, mission_type: int = 0,
             p1: float = 0.0, p2: float = 0.0, frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> Any:
        return self.mav.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, 0,
                                                int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
                                                mission_type)


# ----------------------------------------------------------------------------------------------
# the scenario

HOME = (47.3977, 8.5456, 488.0, 0.0)
UNMAPPED = ((25.0, 15.0, 30.0, 22.0),)        # a box east of the route: the proximity sensor sees it
FENCE_NE = ((40.0, -10.0), (40.0, 10.0), (50.0, 10.0), (50.0, -10.0))  # exclusion zone, north of home


def _latlon(n: float, e: float) -> tuple[float, float]:
    import pymap3d
    lat, lon, _ = pymap3d.ned2geodetic(n, e, 0.0, HOME[0], HOME[1], HOME[2])
    return float(lat), float(lon)


Event = tuple[float, Callable[[Gcs], None]]


def _fence_items(g: Gcs) -> list[Any]:
    return [g.item(i, 5002, *_latlon(n, e), 0.0, mission_type=1, p1=4.0, frame=M.MAV_FRAME_GLOBAL_INT)
            for i, (n, e) in enumerate(FENCE_NE)]


def _mission_items(g: Gcs, px4: bool) -> list[Any]:
    wps = [(M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 10.0, 0.0), (M.MAV_CMD_NAV_WAYPOINT, 20.0, 25.0, 12.0, 0.0),
           (M.MAV_CMD_NAV_LOITER_TIME, 0.0, 30.0, 12.0, 2.0), (M.MAV_CMD_DO_CHANGE_SPEED, 0.0, 0.0, 0.0, 0.0),
           (M.MAV_CMD_NAV_WAYPOINT, 5.0, 5.0, 10.0, 0.0)]
    if not px4:
        wps.insert(0, (M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0))  # ArduPilot: item 0 is home
    out = []
    for i, (cmd, n, e, alt, p1) in enumerate(wps):
        lat, lon = _latlon(n, e) if (n or e) else (0.0, 0.0)
        p2 = 3.0 if cmd == M.MAV_CMD_DO_CHANGE_SPEED else 0.0
        out.append(g.item(i, cmd, lat, lon, alt, p1=p1, p2=p2))
    return out


def _stream(start: float, stop: float, period: float, fn: Callable[[Gcs], None]) -> list[Event]:
    n = int(round((stop - start) / period))
    return [(round(start + k * period, 6), fn) for k in range(n)]


def ardupilot_script() -> tuple[list[Event], float]:
    C = M
    ev: list[Event] = _stream(0.0, 160.0, 1.0, lambda g: g.send(g.heartbeat()))
    ev += [
        (0.5, lambda g: g.send(g.param_read("WPNAV_SPEED"))),
        (0.6, lambda g: g.send(g.param_set("FENCE_ENABLE", 1, C.MAV_PARAM_TYPE_INT8))),
        (0.7, lambda g: g.send(g.param_set("FENCE_ACTION", 4, C.MAV_PARAM_TYPE_INT8))),
        (0.8, lambda g: g.send(g.param_set("WPNAV_SPEED", -5.0, C.MAV_PARAM_TYPE_REAL32))),
        (1.0, lambda g: g.upload(1, _fence_items(g))),
        (2.0, lambda g: g.upload(0, _mission_items(g, px4=False))),
        (3.0, lambda g: g.download(1)),
        (4.0, lambda g: g.send(g.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, C.MAVLINK_MSG_ID_ATTITUDE, 200000))),
        (4.1, lambda g: g.send(g.command(C.MAV_CMD_REQUEST_MESSAGE, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION))),
        (4.2, lambda g: g.send(g.mav.ping_encode(4200000, 1, 0, 0))),
        (4.3, lambda g: g.send(g.mav.timesync_encode(0, 123456))),
        (4.4, lambda g: g.send(g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1))),       # STABILIZE: refused
        (5.0, lambda g: g.send(g.set_mode(4))),                                     # GUIDED
        (6.0, lambda g: g.send(g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1))),
        (7.0, lambda g: g.send(g.command(C.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10.0))),
        (20.0, lambda g: g.send(g.pos_local(20.0, 0.0, -10.0))),
        (30.0, lambda g: g.send(g.pos_local(45.0, 0.0, -10.0))),                    # in the fence: ignored
    ]
    ev += _stream(31.0, 42.0, 0.1, lambda g: g.send(g.vel_local(3.0, 0.0, 0.0)))     # into the fence: BRAKE
    ev += [
        (45.0, lambda g: g.send(g.command(C.MAV_CMD_DO_SET_MODE, 1, 4))),           # GUIDED again
        (46.0, lambda g: g.send(g.command(C.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0))),
        (46.5, lambda g: g.send(g.pos_global(*_latlon(10.0, -20.0), 12.0))),
        (55.0, lambda g: g.send(g.command_int(C.MAV_CMD_DO_REPOSITION, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                              -1, 1, 0, math.nan, *(int(round(x * 1e7)) for x in _latlon(0.0, -5.0)),
                                              11.0))),
        (62.0, lambda g: g.send(g.command(C.MAV_CMD_MISSION_START, 0, 0))),
        (105.0, lambda g: g.send(g.command(C.MAV_CMD_NAV_RETURN_TO_LAUNCH))),
        (118.0, lambda g: g.send(g.command(C.MAV_CMD_NAV_LAND))),
        (150.0, lambda g: g.send(g.mav.param_request_list_encode(1, 1))),
    ]
    return ev, 155.0


def px4_script() -> tuple[list[Event], float]:
    C = M
    offboard = 6 << 16
    ev: list[Event] = _stream(0.0, 160.0, 1.0, lambda g: g.send(g.heartbeat()))
    ev += [
        (0.5, lambda g: g.send(g.param_read("MPC_XY_VEL_MAX"))),
        (0.6, lambda g: g.send(g.param_set("GF_ACTION", _int_as_float(2), C.MAV_PARAM_TYPE_INT32))),
        (0.7, lambda g: g.send(g.param_read("GF_ACTION"))),
        (1.0, lambda g: g.upload(1, _fence_items(g))),
        (2.0, lambda g: g.upload(0, _mission_items(g, px4=True))),
        (3.0, lambda g: g.download(1)),
        (4.0, lambda g: g.send(g.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, C.MAVLINK_MSG_ID_ATTITUDE, 200000))),
        (4.1, lambda g: g.send(g.command(C.MAV_CMD_REQUEST_MESSAGE, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION))),
        (4.2, lambda g: g.send(g.mav.ping_encode(4200000, 1, 0, 0))),
        (4.3, lambda g: g.send(g.mav.timesync_encode(0, 123456))),
        (4.5, lambda g: g.send(g.set_mode(offboard))),                               # no setpoints: refused
        (5.0, lambda g: g.send(g.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1))),
        (6.0, lambda g: g.send(g.command(C.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                                         HOME[2] + 10.0))),
    ]
    ev += _stream(15.0, 18.0, 0.1, lambda g: g.send(g.pos_local(0.0, 0.0, -10.0)))
    ev += [(16.0, lambda g: g.send(g.set_mode(offboard)))]
    ev += _stream(18.0, 25.0, 0.1, lambda g: g.send(g.pos_local(20.0, 0.0, -10.0)))
    ev += _stream(25.0, 38.0, 0.1, lambda g: g.send(g.vel_local(3.0, 0.0, 0.0)))      # into the fence: HOLD
    ev += _stream(38.0, 50.0, 0.1, lambda g: g.send(g.pos_local(20.0, 0.0, -10.0)))
    ev += [(39.0, lambda g: g.send(g.command(C.MAV_CMD_DO_SET_MODE, 1, 6, 0)))]     # OFFBOARD again
    # 50 .. 55: no setpoints -> offboard loss -> AUTO.RTL; resumed -> OFFBOARD
    ev += _stream(55.0, 62.0, 0.1, lambda g: g.send(g.pos_local(20.0, 10.0, -10.0)))
    ev += [
        (62.0, lambda g: g.send(g.command(C.MAV_CMD_MISSION_START, 0, 0))),
        (64.0, lambda g: g.send(g.command(C.MAV_CMD_DO_CHANGE_SPEED, 1, 4.0))),
        (100.0, lambda g: g.send(g.command(C.MAV_CMD_NAV_RETURN_TO_LAUNCH))),
        (115.0, lambda g: g.send(g.command(C.MAV_CMD_NAV_LAND))),
        (150.0, lambda g: g.send(g.mav.param_request_list_encode(1, 1))),
    ]
    return ev, 155.0


SCRIPTS = {"ardupilot": ardupilot_script, "px4": px4_script}


def config_for(dialect: str) -> VehicleConfig:
    return VehicleConfig(dialect=dialect, home=HOME, ideal=True, seed=7, unmapped=UNMAPPED,
                         sensor_rate_hz=2.0, listen=("127.0.0.1", 0))


def replay(dialect: str) -> list[str]:
    """Run the dialect's script; one JSON line per outbound message, in order."""
    events, end_s = SCRIPTS[dialect]()
    events.sort(key=lambda e: e[0])
    gcs = Gcs()
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    lines: list[str] = []
    clock = [0.0]
    with fake_clocks(lambda: clock[0]):
        drv = _Driver(config_for(dialect))
        seen = 0
        ei = 0
        steps = int(round(end_s / DT_S))
        for k in range(steps + 1):
            t = round(k * DT_S, 9)
            clock[0] = t
            while ei < len(events) and events[ei][0] <= t + 1e-9:
                events[ei][1](gcs)
                ei += 1
            for data in gcs.outbox:
                drv.deliver(data, GCS_ADDR)
            gcs.outbox.clear()
            if k < steps:
                drv.step()
            drv.periodic()
            sent = drv.transport.sent
            for di in range(seen, len(sent)):
                data, addr = sent[di]
                for msg in rx.parse_buffer(data) or []:
                    rec = {"t": t, "dg": di, **record_of(msg)}
                    lines.append(json.dumps(rec, sort_keys=True))
                    gcs.react(msg)
            seen = len(sent)
    return lines


def golden_path(dialect: str) -> Path:
    return GOLDEN_DIR / f"{dialect}.jsonl"
