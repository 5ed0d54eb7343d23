"""COMMAND_LONG / COMMAND_INT: a registry from MAV_CMD id to its handler.

`COMMANDS` maps a command id to `fn(autopilot, args, follow_up) -> MAV_RESULT`; adding a command
is registering one function, which asks the autopilot through its public methods. `follow_up`
collects messages to send after the ACK (requested messages, MESSAGE_INTERVAL). Unknown ids are
answered UNSUPPORTED (sim/autopilot/messages.py sends the ACK). Positions of COMMAND_LONG are float
degrees, of COMMAND_INT degE7; altitudes in the command's frame (PX4's COMMAND_LONG: AMSL).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

if TYPE_CHECKING:
    from .base import Autopilot

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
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


CommandHandler = Callable[["Autopilot", CommandArgs, FollowUps], int]


def _arm_disarm(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    force = abs(a.p2 - FORCE_MAGIC) < 0.5
    if a.p1 >= 0.5:
        return ap.arm(force)
    return ap.disarm("command", force=force)


def _takeoff(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    return ap.takeoff_command(a.z, a.frame)


def _land(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    return ap.land_command()


def _return_to_launch(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    ap.set_mode(ap.dialect.rtl_mode, reason="NAV_RETURN_TO_LAUNCH")
    return ACCEPTED


def _loiter_unlim(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    ap.set_mode(ap.dialect.hold_mode, reason="NAV_LOITER_UNLIM")
    return ACCEPTED


def _do_set_mode(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    return ap.request_mode(ap.dialect.mode_from_do_set_mode(a.p2, a.p3))


def _mission_start(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    return ap.start_mission(int(a.p1) if math.isfinite(a.p1) and a.p1 > 0 else 0)


def _reposition(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    return ap.reposition_command(a.p1, a.p2, a.p4, a.x, a.y, a.z, a.is_int, a.frame)


def _change_speed(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    if math.isfinite(a.p2) and a.p2 > 0:
        ap.set_speed_override(float(a.p2))
    elif math.isfinite(a.p2) and a.p2 == -2:
        ap.set_speed_override(None)
    return ACCEPTED


def _fence_enable(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    return ap.fence_enable_command(a.p1 >= 0.5)


def _message_id(p1: float) -> int:
    return int(p1) if math.isfinite(p1) else -1


def _set_message_interval(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    return ap.set_message_interval(_message_id(a.p1), a.p2, follow_up)


def _get_message_interval(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    mid = _message_id(a.p1)
    if not ap.host.knows(mid):
        return DENIED
    us = ap.streams.interval_us(mid)
    follow_up.append(lambda: ap.host.send(ap.host.mav.message_interval_encode(mid, us)))
    return ACCEPTED


def _request_message(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
    mid = _message_id(a.p1)
    if not ap.host.can_send(mid):
        return DENIED
    follow_up.append(lambda: ap.host.send_message_id(mid))
    return ACCEPTED


def _sender_of(mid: int) -> CommandHandler:
    """A command answered ACCEPTED, then message `mid` (AUTOPILOT_VERSION, HOME_POSITION)."""
    def handler(ap: Autopilot, a: CommandArgs, follow_up: FollowUps) -> int:
        follow_up.append(lambda: ap.host.send_message_id(mid))
        return ACCEPTED
    return handler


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
