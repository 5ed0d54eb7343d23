"""SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT: frames, type masks and plausibility of setpoints.

A setpoint becomes the guided (ArduPilot GUIDED) or offboard (PX4) `Target` in local NED metres
relative to home; implausible ones are refused and counted (sim/link/hardening.py), never flown.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import failsafes, telemetry
from .autopilot.dialects import GUIDED
from .link.hardening import latlon_problem, position_problem, velocity_problem
from .state import Target

if TYPE_CHECKING:
    from .vehicle import MockVehicle

log = logging.getLogger(__name__)

M = mavlink


def on_setpoint_local(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    v.counters["setpoints"] += 1
    pm = v._pm
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
    yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
    c, s = math.cos(pm.yaw_rad), math.sin(pm.yaw_rad)
    if frame == M.MAV_FRAME_LOCAL_NED:
        pass
    elif frame == M.MAV_FRAME_LOCAL_OFFSET_NED and not v.dialect.is_px4:
        x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
    elif frame == M.MAV_FRAME_BODY_NED:
        vx, vy = c * vx - s * vy, s * vx + c * vy
        if v.dialect.is_px4:
            x, y = c * x - s * y, s * x + c * y
            x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
    elif frame == M.MAV_FRAME_BODY_OFFSET_NED and not v.dialect.is_px4:
        x, y = c * x - s * y, s * x + c * y
        x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
        vx, vy = c * vx - s * vy, s * vx + c * vy
        if yaw is not None:
            yaw = pm.yaw_rad + yaw
    else:
        v.counters["setpoints_rejected"] += 1
        return
    apply_setpoint(v, mask, x, y, z, vx, vy, vz, yaw)


def on_setpoint_global(v: MockVehicle, msg: Any, src: tuple[int, int]) -> None:
    v.counters["setpoints"] += 1
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
    if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
        alt_rel = msg.alt - v.origin.alt_m
    elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                   M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
        alt_rel = msg.alt  # flat terrain at home altitude
    else:
        v.counters["setpoints_rejected"] += 1
        return
    lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
    if mask & 7 == 0:
        why = latlon_problem(lat, lon)
        if why is not None:
            refuse_target(v, why)
            return
        n, e = v.origin.to_ne(lat, lon)
    else:
        n = e = 0.0
    apply_setpoint(v, mask, n, e, -alt_rel, msg.vx, msg.vy, msg.vz, yaw)


def apply_setpoint(v: MockVehicle, mask: int, x: float, y: float, z: float, vx: float, vy: float, vz: float,
                   yaw: float | None) -> None:
    use_pos = mask & 0b111 == 0
    use_vel = mask & 0b111000 == 0
    if not (use_pos or use_vel):
        v.counters["setpoints_rejected"] += 1
        return
    why = position_problem(x, y, z) if use_pos else velocity_problem(vx, vy, vz)
    if why is not None:
        refuse_target(v, why)
        return
    if yaw is not None and not math.isfinite(yaw):
        yaw = None
    t = v._sim_time_s
    if use_pos:
        tg = Target("pos", x, y, z, vx, vy, vz, yaw, t, mask)
    else:
        tg = Target("vel", 0.0, 0.0, 0.0, vx, vy, vz, yaw, t, mask)
    if v.dialect.is_px4:
        v._last_setpoint_s = t
        v._offboard_sp = tg
        if v._mode == "OFFBOARD":
            v._target = tg
        return
    # ArduPilot: only in GUIDED; destinations inside the fence are silently rejected
    if v.dialect.behaviour(v._mode) != GUIDED:
        v.counters["setpoints_rejected"] += 1
        return
    if use_pos and failsafes.fence_action_enabled(v) and v.fence.violates(x, y):
        v.counters["setpoints_rejected"] += 1
        return
    v._last_setpoint_s = t
    if v._takeoff_alt_m is not None and use_pos:
        v._takeoff_alt_m = None  # a new target replaces the takeoff
    v._target = tg


def refuse_target(v: MockVehicle, why: str) -> None:
    """Count (and report once) a target that is never flown towards (sim/link/hardening.py)."""
    v.counters["setpoints_rejected"] += 1
    v.counters["targets_implausible"] += 1
    log.info("target refused: %s", why)
    if not v._absurd_target_reported:
        v._absurd_target_reported = True
        telemetry.statustext(v, f"Target refused: {why}"[:50], M.MAV_SEVERITY_WARNING)


