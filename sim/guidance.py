"""Guidance: what the autopilot flies towards in each mode — the controller command for one
physics step (hold, land, RTL phases, GUIDED/OFFBOARD targets, AUTO missions) and the limits.

Local NED metres relative to home, m/s; the command is shaped by sim/autopilot/flight_profiles.py.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .physics import point_mass as dyn
from . import modes
from .autopilot.dialects import GUIDED, HOLD, LAND, MISSION, RTL, TAKEOFF
from .autopilot.missions import MAV_MISSION_TYPE_MISSION, MissionItem

if TYPE_CHECKING:
    from .vehicle import MockVehicle

M = mavlink


def current_limits(v: MockVehicle) -> dyn.Limits:
    p = v.params
    if v.dialect.is_px4:
        vmax = p.get("MPC_XY_VEL_MAX", 5.0)
        climb, descent = p.get("MPC_Z_VEL_MAX_UP", 2.5), p.get("MPC_Z_VEL_MAX_DN", 1.5)
        accel = p.get("MPC_ACC_HOR", 2.5)
        land = p.get("MPC_LAND_SPEED", 1.5)
    else:
        vmax = p.get("WPNAV_SPEED", 500.0) / 100.0
        climb, descent = p.get("WPNAV_SPEED_UP", 250.0) / 100.0, p.get("WPNAV_SPEED_DN", 150.0) / 100.0
        accel = p.get("WPNAV_ACCEL", 250.0) / 100.0
        land = p.get("LAND_SPEED", 150.0) / 100.0
    if v._speed_override_mps is not None and not (v.dialect.is_px4 and v.dialect.behaviour(v._mode) == GUIDED):
        # ArduCopter takes DO_CHANGE_SPEED in GUIDED and AUTO; PX4's navigator and flight tasks
        # take it (and ACK it) for missions, while OFFBOARD setpoints go straight to the position
        # controller, bounded by MPC_XY_VEL_MAX alone
        vmax = v._speed_override_mps
    fix = lambda v, d: v if (math.isfinite(v) and v > 0) else d  # noqa: E731
    lim = (fix(vmax, 5.0), fix(accel, 2.5), fix(climb, 2.5), fix(descent, 1.5), fix(land, 1.5))
    if v._limits_key != lim:
        v._limits_key = lim
        v._limits = dyn.Limits(max_speed_h_mps=lim[0], max_accel_h_mps2=lim[1], max_climb_mps=lim[2],
                               max_descent_mps=lim[3], land_speed_mps=lim[4])
    return v._limits


def controller(v: MockVehicle, t: float) -> dyn.Command:
    pm = v._pm
    if not v._armed:
        return dyn.Idle()
    beh = v.dialect.behaviour(v._mode)
    if v._takeoff_alt_m is not None and beh in (GUIDED, TAKEOFF, MISSION):
        if beh != GUIDED or v._target is None or v._target.kind == "takeoff":
            hn, he, _ = v._hold_point
            return dyn.GoTo(hn, he, -v._takeoff_alt_m)
    if beh == HOLD:
        hn, he, hd = v._hold_point
        return dyn.GoTo(hn, he, hd)
    if beh == LAND:
        hn, he, _ = v._hold_point
        return dyn.Land(hn, he)
    if beh == TAKEOFF:  # PX4 AUTO.TAKEOFF without a pending altitude: hold
        hn, he, hd = v._hold_point
        return dyn.GoTo(hn, he, hd)
    if beh == RTL:
        return rtl_command(v)
    if beh == MISSION:
        return mission_command(v, t)
    # GUIDED / OFFBOARD
    if not v.dialect.is_px4 and pm.on_ground and not v._ap_flying:
        return dyn.GoTo(pm.north_m, pm.east_m, 0.0)  # ArduPilot needs NAV_TAKEOFF first
    tg = v._target
    if tg is None or tg.kind == "takeoff":
        hn, he, hd = v._hold_point
        return dyn.GoTo(hn, he, hd)
    yaw = tg.yaw if tg.yaw is not None else auto_yaw(v)
    if tg.kind == "vel":
        if not v.dialect.is_px4 and t - tg.t_s > v.params.get("GUID_TIMEOUT", 3.0):
            return dyn.Velocity(0.0, 0.0, 0.0, yaw)
        return dyn.Velocity(tg.vn, tg.ve, tg.vd, yaw)
    # The position controller acts on the EKF's estimate, not the truth: during a GPS glitch the
    # estimate is off by the glitch, and the vehicle flies so that the *estimate* reaches the target.
    dn, de = v.faults.gps_offset_ne_m(t)
    return dyn.GoTo(tg.n - dn, tg.e - de, tg.d, yaw)


def auto_yaw(v: MockVehicle) -> float | None:
    """The heading a guided/offboard target that ignores yaw gets (None = keep the current one).

    ArduCopter (WP_YAW_BEHAVIOR 1..3, default 2): the nose follows the direction of travel once the
    horizontal speed exceeds 5 % of the speed limit (AC_PosControl's yaw from the velocity target),
    turning at most Limits.yaw_rate_max_rps; 0 = never change yaw. PX4 OFFBOARD keeps its heading
    when the setpoint's yaw is ignored (NaN)."""
    if v.dialect.is_px4 or int(v.params.get("WP_YAW_BEHAVIOR", 2.0)) == 0:
        return None
    pm = v._pm
    if math.hypot(pm.vn_mps, pm.ve_mps) < 0.05 * current_limits(v).max_speed_h_mps:
        return None
    return math.atan2(pm.ve_mps, pm.vn_mps)


def rtl_command(v: MockVehicle) -> dyn.Command:
    pm = v._pm
    alt = v._rtl_alt_m
    if v._rtl_phase == 0:  # climb
        if -pm.down_m >= alt - 0.3 or pm.on_ground and not v._armed:
            v._rtl_phase = 1
        else:
            return dyn.GoTo(v._hold_point[0], v._hold_point[1], -alt)
    if v._rtl_phase == 1:  # return at altitude
        if math.hypot(pm.north_m, pm.east_m) < 0.5:
            v._rtl_phase = 3
        else:
            return dyn.GoTo(0.0, 0.0, -alt)
    return dyn.Land(0.0, 0.0)


def mission_items(v: MockVehicle) -> list[MissionItem]:
    return v.missions.lists[MAV_MISSION_TYPE_MISSION]


def item_target(v: MockVehicle, it: MissionItem) -> tuple[float, float, float]:
    pm = v._pm
    if it.frame in (1, 7, 8, 9):
        return (it.x / 1e4, it.y / 1e4, it.z)
    lat, lon = it.lat_deg, it.lon_deg
    if it.x == 0 and it.y == 0:
        n, e = pm.north_m, pm.east_m
    else:
        n, e = v.origin.to_ne(lat, lon)
    if it.frame in (0, 5):
        alt_rel = it.z - v.origin.alt_m
    else:
        alt_rel = it.z
    return (n, e, -alt_rel)


def mission_command(v: MockVehicle, t: float) -> dyn.Command:
    items = mission_items(v)
    pm = v._pm
    while v._mission_idx < len(items):
        it = items[v._mission_idx]
        if not v.dialect.is_px4 and v._mission_idx == 0 and it.command == M.MAV_CMD_NAV_WAYPOINT:
            advance_mission(v, quiet=True)  # ArduPilot: item 0 is home
            continue
        if it.command == M.MAV_CMD_NAV_TAKEOFF:
            alt = it.z if it.frame not in (0, 5) else it.z - v.origin.alt_m
            if -pm.down_m >= alt - 0.5:
                advance_mission(v)
                continue
            return dyn.GoTo(v._hold_point[0], v._hold_point[1], -alt)
        if it.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_SPLINE_WAYPOINT):
            n, e, d = item_target(v, it)
            if math.dist((n, e, d), (pm.north_m, pm.east_m, pm.down_m)) < 1.0:
                hold_s = it.param1 if it.command == M.MAV_CMD_NAV_LOITER_TIME else max(0.0, it.param1)
                if v._mission_wait_until_s is None:
                    v._mission_wait_until_s = t + (hold_s if math.isfinite(hold_s) else 0.0)
                if t >= v._mission_wait_until_s:
                    v._mission_wait_until_s = None
                    advance_mission(v)
                    continue
            return dyn.GoTo(n, e, d)
        if it.command == M.MAV_CMD_NAV_LOITER_UNLIM:
            n, e, d = item_target(v, it)
            return dyn.GoTo(n, e, d)
        if it.command == M.MAV_CMD_NAV_LAND:
            if it.x == 0 and it.y == 0:
                n, e = v._hold_point[0], v._hold_point[1]
            else:
                n, e, _ = item_target(v, it)
            if math.hypot(n - pm.north_m, e - pm.east_m) > 1.0 and not pm.on_ground:
                return dyn.GoTo(n, e, pm.down_m)
            modes.set_mode(v, v.dialect.land_mode, reason="mission land")
            v._hold_point = (n, e, pm.down_m)
            return dyn.Land(n, e)
        if it.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            modes.set_mode(v, v.dialect.rtl_mode, reason="mission RTL")
            return rtl_command(v)
        if it.command == M.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0:
            v._speed_override_mps = it.param2
        advance_mission(v, quiet=True)  # DO_* and unknown commands: skip
    # end of mission: hold where we are
    return dyn.GoTo(*v._hold_point)


def advance_mission(v: MockVehicle, quiet: bool = False) -> None:
    if not quiet:
        v._send_msg(v._mav.mission_item_reached_encode(v._mission_idx))
    v._mission_idx += 1
    modes.capture_hold(v)
    v._send_msg(v._mav.mission_current_encode(v._mission_idx, len(mission_items(v))))


