"""SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT and DO_REPOSITION: frames and plausibility of targets.

Pure: a setpoint message and the body's state in, local NED metres relative to home out (None for
an unsupported frame, a string for an implausible target, sim/link/hardening.py). Which local frames
a dialect accepts is its autopilot's `LOCAL_FRAMES`; the autopilot decides what the target does.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..link.hardening import latlon_problem, position_problem, velocity_problem
from ..physics.point_mass import PointMass
from ..state import Target
from ..world.fences import Origin

M = mavlink
Setpoint = tuple[float, float, float, float, float, float, float | None]  # x, y, z, vx, vy, vz, yaw

#: The frames, and whether a body frame's position is an offset from here (PX4's BODY_NED is).
LOCAL_NED = M.MAV_FRAME_LOCAL_NED
LOCAL_OFFSET_NED = M.MAV_FRAME_LOCAL_OFFSET_NED
BODY_NED = M.MAV_FRAME_BODY_NED
BODY_OFFSET_NED = M.MAV_FRAME_BODY_OFFSET_NED
BODY_NED_POSITION = -M.MAV_FRAME_BODY_NED  # BODY_NED with the position rotated and offset too (PX4)


def local_setpoint(msg: Any, pm: PointMass, frames: frozenset[int]) -> Setpoint | None:
    """A SET_POSITION_TARGET_LOCAL_NED in local NED, None if its frame is not in `frames`."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
    yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
    c, s = math.cos(pm.yaw_rad), math.sin(pm.yaw_rad)
    if frame == LOCAL_NED:
        pass
    elif frame == LOCAL_OFFSET_NED and frame in frames:
        x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
    elif frame == BODY_NED:
        vx, vy = c * vx - s * vy, s * vx + c * vy
        if BODY_NED_POSITION in frames:
            x, y = c * x - s * y, s * x + c * y
            x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
    elif frame == BODY_OFFSET_NED and frame in frames:
        x, y = c * x - s * y, s * x + c * y
        x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
        vx, vy = c * vx - s * vy, s * vx + c * vy
        if yaw is not None:
            yaw = pm.yaw_rad + yaw
    else:
        return None
    return (x, y, z, vx, vy, vz, yaw)


def global_setpoint(msg: Any, origin: Origin) -> Setpoint | str | None:
    """A SET_POSITION_TARGET_GLOBAL_INT in local NED (None: unsupported frame; str: implausible)."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
    if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
        alt_rel = msg.alt - origin.alt_m
    elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                   M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
        alt_rel = msg.alt  # flat terrain at home altitude
    else:
        return None
    lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
    if mask & 7 == 0:
        why = latlon_problem(lat, lon)
        if why is not None:
            return why
        n, e = origin.to_ne(lat, lon)
    else:
        n = e = 0.0
    return (n, e, -alt_rel, msg.vx, msg.vy, msg.vz, yaw)


def reposition_target(pm: PointMass, origin: Origin, speed: float, x: float, y: float, z: float,
                      is_int: bool, frame: int) -> tuple[float, float, float] | str:
    """DO_REPOSITION's destination in local NED (here where a coordinate is NaN/0), or why it is refused."""
    lat = (x / 1e7 if is_int else x)
    lon = (y / 1e7 if is_int else y)
    if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0 and lon == 0):
        why = latlon_problem(lat, lon)
        if why is not None:
            return why
        n, e = origin.to_ne(lat, lon)
    else:
        n, e = pm.north_m, pm.east_m
    if math.isfinite(z):
        rel = z - origin.alt_m if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else z
        d = -rel
    else:
        d = pm.down_m
    why = position_problem(n, e, d) or (velocity_problem(speed, 0.0, 0.0) if math.isfinite(speed) else None)
    if why is not None:
        return why
    return (n, e, d)


def setpoint_target(mask: int, x: float, y: float, z: float, vx: float, vy: float, vz: float,
                    yaw: float | None, t_s: float) -> Target | str | None:
    """The Target a setpoint's type mask selects (None: neither position nor velocity; str: implausible)."""
    use_pos = mask & 0b111 == 0
    use_vel = mask & 0b111000 == 0
    if not (use_pos or use_vel):
        return None
    why = position_problem(x, y, z) if use_pos else velocity_problem(vx, vy, vz)
    if why is not None:
        return why
    if yaw is not None and not math.isfinite(yaw):
        yaw = None
    if use_pos:
        return Target("pos", x, y, z, vx, vy, vz, yaw, t_s, mask)
    return Target("vel", 0.0, 0.0, 0.0, vx, vy, vz, yaw, t_s, mask)
