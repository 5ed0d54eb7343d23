"""Incoming messages: a registry from MAVLink message type to its handler (ArduPilot's GCS_MAVLINK).

`HANDLERS` maps a message type name to `fn(handler, msg, (sysid, compid))`; adding a message is
registering one entry. Messages addressed to another system or component are counted and
dropped; MISSION_* go to the mission/fence/rally server (sim/autopilot/missions.py). The handler
owns the parameter protocol's state and asks its autopilot for the rest (modes, setpoints,
commands: sim/autopilot/commands.py).
"""

from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any, Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .commands import COMMANDS, CommandArgs, FollowUps
from .setpoints import global_setpoint, local_setpoint

if TYPE_CHECKING:
    from .base import Autopilot

log = logging.getLogger(__name__)

M = mavlink
Handler = Callable[["MessageHandler", Any, tuple[int, int]], None]


class MessageHandler:
    """Routes the messages of one autopilot."""

    def __init__(self, ap: Autopilot):
        self._ap = ap
        self._host = ap.host
        self._params = ap.params
        self._param_refusals_reported: set[str] = set()

    def handle(self, msg: Any, src: tuple[int, int]) -> None:
        """Route one parsed message (not addressed elsewhere) to its handler; MISSION_* to the mission server."""
        t = msg.get_type()
        cfg = self._host.config
        target_sys = getattr(msg, "target_system", None)
        target_comp = getattr(msg, "target_component", None)
        if t != "HEARTBEAT" and ((target_sys is not None and target_sys not in (0, cfg.sysid)) or
                                 (target_comp is not None and target_comp not in (0, cfg.compid))):
            self._host.counters["rx_not_for_us"] += 1
            return
        handler = HANDLERS.get(t)
        if handler is not None:
            handler(self, msg, src)
        elif t.startswith("MISSION_"):
            self._ap.missions.handle(msg, src, time.monotonic())

    def on_heartbeat(self, msg: Any, src: tuple[int, int]) -> None:
        self._ap.on_heartbeat(msg, src)

    def on_request_event(self, msg: Any, src: tuple[int, int]) -> None:
        self._ap.on_request_event(msg, src)

    def on_ping(self, msg: Any, src: tuple[int, int]) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            self._host.send(self._host.mav.ping_encode(msg.time_usec, msg.seq, src[0], src[1]))

    def on_timesync(self, msg: Any, src: tuple[int, int]) -> None:
        if msg.tc1 == 0:
            self._host.send(self._host.mav.timesync_encode(int(self._host.time_s * 1e9), msg.ts1))

    def on_request_data_stream(self, msg: Any, src: tuple[int, int]) -> None:
        """ArduPilot-style stream groups (MAV_DATA_STREAM_*); rate in Hz, start_stop 0 stops the group."""
        self._ap.streams.request_data_stream(int(msg.req_stream_id), msg.req_message_rate, msg.start_stop,
                                             self._host.time_s)

    # --- parameters ------------------------------------------------------------------------------
    def send_param(self, p: Any) -> None:
        params = self._params
        self._host.send(self._host.mav.param_value_encode(p.name.encode("ascii"), params.encode_value(p), p.type,
                                                          len(params), params.index_of(p.name)))

    def on_param_request_list(self, msg: Any, src: tuple[int, int]) -> None:
        for name in self._params.names():
            self.send_param(self._params.by_name(name))

    def on_param_request_read(self, msg: Any, src: tuple[int, int]) -> None:
        if msg.param_index >= 0:
            p = self._params.by_index(msg.param_index)
        else:
            name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else msg.param_id
            p = self._params.by_name(name.rstrip("\x00"))
        if p is not None:
            self.send_param(p)

    def on_param_set(self, msg: Any, src: tuple[int, int]) -> None:
        name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else msg.param_id
        name = name.rstrip("\x00")
        p = self._params.by_name(name)
        if p is None:
            log.debug("PARAM_SET of unknown parameter %s ignored", name)
            return
        value = self._params.decode_set(p, float(msg.param_value), int(msg.param_type))
        why = self._params.check(p, value)
        if why is not None:  # refused: answer with the unchanged value, as ArduPilot/PX4 do
            self._host.counters["params_refused"] += 1
            log.warning("PARAM_SET %s = %r refused: %s", name, value, why)
            if name not in self._param_refusals_reported:  # once per parameter: no STATUSTEXT flood
                self._param_refusals_reported.add(name)
                self._ap.report(f"{name}: value {why}"[:50], M.MAV_SEVERITY_WARNING)
            self.send_param(p)
            return
        self._params.set(name, value)
        if name == "FENCE_ENABLE":
            self._host.log_event({"event": "param", "t_s": self._host.time_s, "name": name, "value": p.value})
        self.send_param(p)

    # --- modes, setpoints, commands --------------------------------------------------------------
    def on_set_mode(self, msg: Any, src: tuple[int, int]) -> None:
        ap = self._ap
        result = ap.request_mode(ap.dialect.decode_custom_mode(msg.custom_mode))
        self._host.state_changed()
        ap.ack_set_mode(result, src)

    def on_setpoint_local(self, msg: Any, src: tuple[int, int]) -> None:
        self._host.counters["setpoints"] += 1
        sp = local_setpoint(msg, self._host.body, self._ap.LOCAL_FRAMES)
        if sp is None:
            self._host.counters["setpoints_rejected"] += 1
            return
        self._ap.apply_setpoint(int(msg.type_mask), *sp)

    def on_setpoint_global(self, msg: Any, src: tuple[int, int]) -> None:
        self._host.counters["setpoints"] += 1
        sp = global_setpoint(msg, self._ap.origin)
        if sp is None:
            self._host.counters["setpoints_rejected"] += 1
        elif isinstance(sp, str):
            self._ap.refuse_target(sp)
        else:
            self._ap.apply_setpoint(int(msg.type_mask), *sp)

    def on_command_long(self, msg: Any, src: tuple[int, int]) -> None:
        # COMMAND_LONG positions: PX4 reads param7 as AMSL, ArduPilot maps COMMAND_LONG to GLOBAL_RELATIVE_ALT
        self.command(src, msg.command, CommandArgs(msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                                   msg.param6, msg.param7, False, self._ap.COMMAND_LONG_FRAME))

    def on_command_int(self, msg: Any, src: tuple[int, int]) -> None:
        self.command(src, msg.command, CommandArgs(msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x),
                                                   float(msg.y), msg.z, True, int(msg.frame)))

    def command(self, src: tuple[int, int], command: int, args: CommandArgs) -> None:
        """Run one command and ACK it to its sender, then send the follow-ups."""
        self._host.counters["commands"] += 1
        follow_up: FollowUps = []
        handler = COMMANDS.get(command)
        try:
            result = M.MAV_RESULT_UNSUPPORTED if handler is None else handler(self._ap, args, follow_up)
        except Exception as exc:  # a bug of the mock: FAILED, and the run fails in strict mode
            self._host.record_error(f"command {command} failed", exc)
            result = M.MAV_RESULT_FAILED
        self._host.state_changed()  # state read after the ACK reflects the command
        self._host.send(self._host.mav.command_ack_encode(command, result, 0, 0, src[0], src[1]))
        for fn in follow_up:
            fn()


def _method(name: str) -> Handler:
    return lambda h, msg, src: getattr(h, name)(msg, src)


#: Message type -> handler. "UNKNOWN_412" is PX4's REQUEST_EVENT (not in ardupilotmega).
HANDLERS: dict[str, Handler] = {name: _method(meth) for name, meth in {
    "UNKNOWN_412": "on_request_event",
    "HEARTBEAT": "on_heartbeat",
    "PING": "on_ping",
    "TIMESYNC": "on_timesync",
    "REQUEST_DATA_STREAM": "on_request_data_stream",
    "PARAM_REQUEST_LIST": "on_param_request_list",
    "PARAM_REQUEST_READ": "on_param_request_read",
    "PARAM_SET": "on_param_set",
    "SET_MODE": "on_set_mode",
    "SET_POSITION_TARGET_LOCAL_NED": "on_setpoint_local",
    "SET_POSITION_TARGET_GLOBAL_INT": "on_setpoint_global",
    "COMMAND_LONG": "on_command_long",
    "COMMAND_INT": "on_command_int",
}.items()}
