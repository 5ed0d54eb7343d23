"""COMMAND_LONG / COMMAND_INT: a registry from MAV_CMD id to its handler, and the COMMAND_ACK.

`COMMANDS` maps a command id to `fn(vehicle, args, follow_up) -> MAV_RESULT`; adding a command
is registering one function. `follow_up` collects messages to send after the ACK (requested
messages, MESSAGE_INTERVAL). Unknown ids are answered UNSUPPORTED. Positions of COMMAND_LONG are
float degrees, of COMMAND_INT degE7; altitudes in the command's frame (PX4's COMMAND_LONG: AMSL).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import guidance, modes, setpoints, simloop, telemetry
from .link.hardening import latlon_problem, position_problem, velocity_problem
from .state import Target
from .link.streams import ON_REQUEST_ONLY

if TYPE_CHECKING:
    from .vehicle import MockVehicle

log = logging.getLogger(__name__)

M = mavlink
MAV_RESULT_ACCEPTED = M.MAV_RESULT_ACCEPTED
MAV_RESULT_DENIED = M.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = M.MAV_RESULT_FAILED
FORCE_MAGIC = 21196  # param2 of COMPONENT_ARM_DISARM that forces arming / disarming

FollowUps = list[Callable[[], None]]


@dataclass(frozen=True, slots=True)
class CommandArgs:
    """The seven parameters of a command; x/y are degE7 when is_int, frame the altitude frame."""

    p1: float
    p2: float
    p3: float
    p4: float
    x: float
    y: float
    z: float
    is_int: bool
    frame: int


CommandHandler = Callable[["MockVehicle", CommandArgs, FollowUps], int]


def on_command_long(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    # COMMAND_LONG positions: PX4 reads param7 as AMSL, ArduPilot maps COMMAND_LONG to GLOBAL_RELATIVE_ALT
    frame = M.MAV_FRAME_GLOBAL if v.dialect.is_px4 else M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    command(v, src, msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
            msg.param5, msg.param6, msg.param7, is_int=False, frame=frame)


def on_command_int(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    command(v, src, msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
            float(msg.x), float(msg.y), msg.z, is_int=True, frame=int(msg.frame))


def command(v: MockVehicle, src: tuple[int, int], command: int, p1: float, p2: float, p3: float, p4: float,
            x: float, y: float, z: float, is_int: bool, frame: int) -> None:
    """Run one command and ACK it to its sender, then send the follow-ups."""
    v.counters["commands"] += 1
    follow_up: list[Callable[[], None]] = []
    handler = COMMANDS.get(command)
    try:
        result = (MAV_RESULT_UNSUPPORTED if handler is None
                  else handler(v, CommandArgs(p1, p2, p3, p4, x, y, z, is_int, frame), follow_up))
    except Exception as exc:  # a bug of the mock: FAILED, and the run fails in strict mode
        v._errors.record(f"command {command} failed", exc)
        result = MAV_RESULT_FAILED
    v._snapshot = simloop.make_snapshot(v)  # state read after the ACK reflects the command
    v._send_msg(v._mav.command_ack_encode(command, result, 0, 0, src[0], src[1]))
    for fn in follow_up:
        fn()


def _arm_disarm(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    force = abs(a.p2 - FORCE_MAGIC) < 0.5
    if a.p1 >= 0.5:
        return modes.arm(v, force)
    return modes.disarm(v, "command", force=force)


def _takeoff(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    return cmd_takeoff(v, a.z, a.frame)


def _land(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    if not v._armed:
        return MAV_RESULT_DENIED if v.dialect.is_px4 else MAV_RESULT_FAILED
    modes.set_mode(v, v.dialect.land_mode, reason="NAV_LAND")
    return MAV_RESULT_ACCEPTED


def _return_to_launch(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    modes.set_mode(v, v.dialect.rtl_mode, reason="NAV_RETURN_TO_LAUNCH")
    return MAV_RESULT_ACCEPTED


def _loiter_unlim(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    modes.set_mode(v, v.dialect.hold_mode, reason="NAV_LOITER_UNLIM")
    return MAV_RESULT_ACCEPTED


def _do_set_mode(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    return modes.request_mode(v, v.dialect.mode_from_do_set_mode(a.p2, a.p3))


def _mission_start(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    if not guidance.mission_items(v):
        return MAV_RESULT_DENIED
    v._mission_idx = int(a.p1) if math.isfinite(a.p1) and a.p1 > 0 else 0
    modes.set_mode(v, v.dialect.mission_mode, reason="MISSION_START")
    return MAV_RESULT_ACCEPTED


def _reposition(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    return cmd_reposition(v, a.p1, a.p2, a.p4, a.x, a.y, a.z, a.is_int, a.frame)


def _change_speed(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    if math.isfinite(a.p2) and a.p2 > 0:
        v._speed_override_mps = float(a.p2)
    elif math.isfinite(a.p2) and a.p2 == -2:
        v._speed_override_mps = None
    return MAV_RESULT_ACCEPTED


def _fence_enable(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    if v.dialect.is_px4:
        return MAV_RESULT_UNSUPPORTED
    v.params.set("FENCE_ENABLE", 1 if a.p1 >= 0.5 else 0)
    return MAV_RESULT_ACCEPTED


def _message_id(p1: float) -> int:
    return int(p1) if math.isfinite(p1) else -1


def _set_message_interval(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    mid = _message_id(a.p1)
    if mid not in telemetry.GENERATORS or mid in ON_REQUEST_ONLY or mid in v._unsupported_ids:
        if not v.dialect.is_px4 and mid not in ON_REQUEST_ONLY:  # GCS_MAVLINK::set_message_interval
            follow_up.append(lambda: telemetry.statustext(v, f"No ap_message for mavlink id ({mid})",
                                                          mavlink.MAV_SEVERITY_INFO))
        return MAV_RESULT_DENIED
    v._streams.set_interval_us(mid, a.p2, v._sim_time_s)
    return MAV_RESULT_ACCEPTED


def _get_message_interval(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    mid = _message_id(a.p1)
    if mid not in telemetry.GENERATORS:
        return MAV_RESULT_DENIED
    us = v._streams.interval_us(mid)
    follow_up.append(lambda: v._send_msg(v._mav.message_interval_encode(mid, us)))
    return MAV_RESULT_ACCEPTED


def _request_message(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
    mid = _message_id(a.p1)
    if mid not in telemetry.GENERATORS or mid in v._unsupported_ids:
        return MAV_RESULT_DENIED
    follow_up.append(lambda: telemetry.send_message_id(v, mid))
    return MAV_RESULT_ACCEPTED


def _sender_of(mid: int) -> CommandHandler:
    """A command answered ACCEPTED, then message `mid` (AUTOPILOT_VERSION, HOME_POSITION)."""
    def handler(v: MockVehicle, a: CommandArgs, follow_up: FollowUps) -> int:
        follow_up.append(lambda: telemetry.send_message_id(v, mid))
        return MAV_RESULT_ACCEPTED
    return handler


def cmd_takeoff(v: MockVehicle, p7: float, frame: int) -> int:
    px4 = v.dialect.is_px4
    pm = v._pm
    if px4:
        if math.isfinite(p7):
            alt = p7 - v.origin.alt_m if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else p7
        else:
            alt = v.params.get("MIS_TAKEOFF_ALT", 2.5)
        # PX4 accepts NAV_TAKEOFF while disarmed: the user's intended mode becomes AUTO.TAKEOFF
        # (Commander.cpp, VEHICLE_CMD_NAV_TAKEOFF) and the vehicle climbs once armed.
        if alt <= 0:
            return MAV_RESULT_DENIED
        if position_problem(0.0, 0.0, -alt) is not None:
            setpoints.refuse_target(v, "takeoff altitude out of range")
            return MAV_RESULT_DENIED
        if v._mode != "AUTO.TAKEOFF":
            modes.set_mode(v, "AUTO.TAKEOFF", reason="NAV_TAKEOFF")
        modes.capture_hold(v)
        v._takeoff_alt_m = max(alt, -pm.down_m)
        return MAV_RESULT_ACCEPTED
    # ArduPilot: param7 is the altitude above home; must be GUIDED and armed, and not already flying
    alt = p7 if math.isfinite(p7) else 0.0
    if v._mode != "GUIDED" or not v._armed:
        return MAV_RESULT_FAILED
    if position_problem(0.0, 0.0, -alt) is not None:
        setpoints.refuse_target(v, "takeoff altitude out of range")
        return MAV_RESULT_FAILED
    if v._takeoff_alt_m is not None:
        v._takeoff_alt_m = max(alt, 0.5)
        return MAV_RESULT_ACCEPTED
    if not pm.on_ground:
        return MAV_RESULT_FAILED
    modes.capture_hold(v)
    v._takeoff_alt_m = max(alt, 0.5)
    v._ap_flying = True
    v._target = Target("takeoff", t_s=v._sim_time_s)
    return MAV_RESULT_ACCEPTED


def cmd_reposition(v: MockVehicle, speed: float, flags: float, yaw_deg: float, x: float, y: float, z: float,
                   is_int: bool, frame: int) -> int:
    pm = v._pm
    if not v._armed or pm.on_ground:
        return MAV_RESULT_DENIED if v.dialect.is_px4 else MAV_RESULT_FAILED
    lat = (x / 1e7 if is_int else x)
    lon = (y / 1e7 if is_int else y)
    if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0 and lon == 0):
        why = latlon_problem(lat, lon)
        if why is not None:
            setpoints.refuse_target(v, why)
            return MAV_RESULT_DENIED
        n, e = v.origin.to_ne(lat, lon)
    else:
        n, e = pm.north_m, pm.east_m
    if math.isfinite(z):
        rel = z - v.origin.alt_m if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else z
        d = -rel
    else:
        d = pm.down_m
    why = position_problem(n, e, d) or (velocity_problem(speed, 0.0, 0.0) if math.isfinite(speed) else None)
    if why is not None:
        setpoints.refuse_target(v, why)
        return MAV_RESULT_DENIED
    if math.isfinite(speed) and speed > 0:
        v._speed_override_mps = float(speed)
    yaw = math.radians(yaw_deg) if math.isfinite(yaw_deg) else None
    if v.dialect.is_px4:
        modes.set_mode(v, "AUTO.LOITER", reason="DO_REPOSITION")
        v._hold_point = (n, e, d)
        return MAV_RESULT_ACCEPTED
    if v._mode != "GUIDED":
        if int(flags) & 1 if math.isfinite(flags) else False:
            modes.set_mode(v, "GUIDED", reason="DO_REPOSITION")
        else:
            return MAV_RESULT_DENIED
    v._ap_flying = True
    v._target = Target("pos", n, e, d, yaw=yaw, t_s=v._sim_time_s)
    return MAV_RESULT_ACCEPTED

COMMANDS: dict[int, CommandHandler] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _return_to_launch,
    M.MAV_CMD_NAV_LOITER_UNLIM: _loiter_unlim,
    M.MAV_CMD_DO_SET_MODE: _do_set_mode,
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_DO_FENCE_ENABLE: _fence_enable,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _sender_of(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
    M.MAV_CMD_GET_HOME_POSITION: _sender_of(M.MAVLINK_MSG_ID_HOME_POSITION),
}
