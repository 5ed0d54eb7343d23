"""Incoming messages: a registry from MAVLink message type to its handler, and the routing.

`HANDLERS` maps a message type name to `fn(vehicle, msg, (sysid, compid))`; adding a message is
registering one handler. Messages addressed to another system or component are counted and
dropped; MISSION_* go to the mission/fence/rally server (sim/autopilot/missions.py). Setpoints live in
sim/setpoints.py, commands in sim/commands.py.
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import commands, modes, setpoints, simloop, telemetry

if TYPE_CHECKING:
    from .vehicle import MockVehicle

log = logging.getLogger(__name__)

M = mavlink

Handler = Callable[["MockVehicle", Any, tuple[int, int]], None]


def handle(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    """Route one parsed message (not addressed elsewhere) to its handler; MISSION_* to the mission server."""
    t = msg.get_type()
    target_sys = getattr(msg, "target_system", None)
    target_comp = getattr(msg, "target_component", None)
    if t != "HEARTBEAT" and ((target_sys is not None and target_sys not in (0, v.config.sysid)) or
                             (target_comp is not None and target_comp not in (0, v.config.compid))):
        v.counters["rx_not_for_us"] += 1
        return
    handler = HANDLERS.get(t)
    if handler is not None:
        handler(v, msg, src)
    elif t.startswith("MISSION_"):
        v.missions.handle(msg, src, time.monotonic())


def on_heartbeat(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    if v.dialect.is_px4:
        is_gcs = msg.type in (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER) or msg.autopilot == M.MAV_AUTOPILOT_INVALID
    else:
        is_gcs = src[0] == int(v.params.get("SYSID_MYGCS", 255))
    if is_gcs:
        v._gcs_last_hb_s = v._sim_time_s
        if v._gcs_failsafe:
            v._gcs_failsafe = False
            telemetry.statustext(v, "GCS Failsafe Cleared" if not v.dialect.is_px4 else "GCS connection regained",
                                 M.MAV_SEVERITY_INFO)


def on_ping(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    if msg.target_system == 0 and msg.target_component == 0:
        v._send_msg(v._mav.ping_encode(msg.time_usec, msg.seq, src[0], src[1]))


def on_timesync(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    if msg.tc1 == 0:
        v._send_msg(v._mav.timesync_encode(int(v._sim_time_s * 1e9), msg.ts1))


def on_request_data_stream(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    """ArduPilot-style stream groups (MAV_DATA_STREAM_*); rate in Hz, start_stop 0 stops the group."""
    v._streams.request_data_stream(int(msg.req_stream_id), msg.req_message_rate, msg.start_stop, v._sim_time_s)


def send_param(v: MockVehicle, p: Any) -> None:
    name = p.name.encode("ascii")
    v._send_msg(v._mav.param_value_encode(name, v.params.encode_value(p), p.type, len(v.params),
                                          v.params.index_of(p.name)))


def on_param_request_list(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    for name in v.params.names():
        send_param(v, v.params.by_name(name))


def on_param_request_read(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    if msg.param_index >= 0:
        p = v.params.by_index(msg.param_index)
    else:
        name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else msg.param_id
        p = v.params.by_name(name.rstrip("\x00"))
    if p is not None:
        send_param(v, p)


def on_param_set(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else msg.param_id
    name = name.rstrip("\x00")
    p = v.params.by_name(name)
    if p is None:
        log.debug("PARAM_SET of unknown parameter %s ignored", name)
        return
    value = v.params.decode_set(p, float(msg.param_value), int(msg.param_type))
    why = v.params.check(p, value)
    if why is not None:  # refused: answer with the unchanged value, as ArduPilot/PX4 do
        v.counters["params_refused"] += 1
        log.warning("PARAM_SET %s = %r refused: %s", name, value, why)
        if name not in v._param_refusals_reported:  # once per parameter: no STATUSTEXT flood
            v._param_refusals_reported.add(name)
            telemetry.statustext(v, f"{name}: value {why}"[:50], M.MAV_SEVERITY_WARNING)
        send_param(v, p)
        return
    v.params.set(name, value)
    if name in ("FENCE_ENABLE",) and v._log is not None:
        v._log.write({"event": "param", "t_s": v._sim_time_s, "name": name, "value": p.value})
    send_param(v, p)


def on_set_mode(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    mode = v.dialect.decode_custom_mode(msg.custom_mode)
    result = modes.request_mode(v, mode)
    v._snapshot = simloop.make_snapshot(v)
    if not v.dialect.is_px4:  # ArduPilot ACKs SET_MODE with command = message id 11
        v._send_msg(v._mav.command_ack_encode(M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, src[0], src[1]))

def on_request_event(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    """PX4: send the requested events again (or RESPONSE_EVENT_ERROR); ArduPilot ignores it."""
    if not v.dialect.is_px4:
        return
    for out in v._px4_extras.answer_request(msg.raw_payload, src):
        v._send_msg(out)


HANDLERS: dict[str, Handler] = {
    "UNKNOWN_412": on_request_event,
    "HEARTBEAT": on_heartbeat,
    "PING": on_ping,
    "TIMESYNC": on_timesync,
    "REQUEST_DATA_STREAM": on_request_data_stream,
    "PARAM_REQUEST_LIST": on_param_request_list,
    "PARAM_REQUEST_READ": on_param_request_read,
    "PARAM_SET": on_param_set,
    "SET_MODE": on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": setpoints.on_setpoint_local,
    "SET_POSITION_TARGET_GLOBAL_INT": setpoints.on_setpoint_global,
    "COMMAND_LONG": commands.on_command_long,
    "COMMAND_INT": commands.on_command_int,
}
