"""Point-mass multicopter dynamics: one pure fixed-step function, no I/O, no clock.

State is NED metres / metres per second relative to the EKF origin; the ground is the plane
down = 0 (flat terrain at the origin's altitude). A command says what the controller is doing:
hold/go to a position, track a velocity, land, or idle (motors off).

Horizontally, `step(..., motion=...)` hands the target to the autopilot's own position
controller flying the airframe in wind (sim/physics/, fitted to recorded SITL traces); without a
motion model the horizontal axis is the ideal, overshoot-free braking profile below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .horizontal import HorizontalMotion
from .position_control import HorizontalTarget

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True, slots=True)
class Limits:
    """Controller limits (SI units)."""

    max_speed_h_mps: float = 5.0
    max_accel_h_mps2: float = 2.5
    max_climb_mps: float = 2.5
    max_descent_mps: float = 1.5
    max_accel_v_mps2: float = 2.5
    land_speed_mps: float = 1.5
    yaw_rate_max_rps: float = math.radians(90.0)

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"Limits.{name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True, slots=True)
class PointMass:
    """True kinematic state. north/east/down in metres from the origin, velocities in m/s, yaw in rad."""

    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    vd_mps: float = 0.0
    yaw_rad: float = 0.0
    on_ground: bool = True


@dataclass(frozen=True, slots=True)
class Idle:
    """Motors off (disarmed): on the ground it stays, in the air it falls."""


@dataclass(frozen=True, slots=True)
class GoTo:
    """Fly to / hold a position (NED m). speed_h_mps overrides the horizontal limit if given;
    vn/ve_ff_mps is a setpoint's velocity feed-forward, t_set_s when the setpoint arrived (< 0:
    a hold point, not a setpoint), age_s how long ago (s: ArduCopter stops advancing a position +
    velocity target once it is older than GUID_TIMEOUT)."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float | None = None
    speed_h_mps: float | None = None
    vn_ff_mps: float = 0.0
    ve_ff_mps: float = 0.0
    t_set_s: float = -1.0
    age_s: float = 0.0
    smooth: bool = False   # PX4 AUTO modes: the navigator's target, jerk-limited (sim/physics/shaper.py)


@dataclass(frozen=True, slots=True)
class Velocity:
    """Track a NED velocity (m/s), clipped to the limits."""

    vn_mps: float
    ve_mps: float
    vd_mps: float
    yaw_rad: float | None = None
    accel_mps2: float | None = None   # a mode's own deceleration (ArduCopter BRAKE)
    reinit: bool = False              # the mode starts its controller afresh (init_NE_controller)


@dataclass(frozen=True, slots=True)
class Land:
    """Hold the horizontal position (NED m) and descend at the land speed (or speed_mps) until touchdown."""

    north_m: float
    east_m: float
    speed_mps: float | None = None
    smooth: bool = False


Command = Idle | GoTo | Velocity | Land

_PROFILE_FRACTION = 0.5   # braking uses half the acceleration limit: no overshoot with a P gain
_KP_POS_PER_S = 1.0       # proportional gain near the target (1/s)


def _approach_speed(dist_m: float, accel_mps2: float, vmax_mps: float) -> float:
    """Speed towards a target `dist_m` away that lets the vehicle stop on it without overshoot."""
    if dist_m <= 0.0:
        return 0.0
    return min(vmax_mps, math.sqrt(2.0 * _PROFILE_FRACTION * accel_mps2 * dist_m), _KP_POS_PER_S * dist_m)


def _toward(v: float, v_des: float, dv_max: float) -> float:
    return v + max(-dv_max, min(dv_max, v_des - v))


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def step(s: PointMass, cmd: Command, limits: Limits, dt_s: float,
         motion: HorizontalMotion | None = None) -> PointMass:
    """Advance the state by one fixed step of `dt_s` simulated seconds under command `cmd`.

    With ``motion`` the horizontal axis is the autopilot's position controller and airframe
    (sim/physics); without it, the ideal braking profile.
    """
    yaw_target: float | None = None
    if isinstance(cmd, Idle):
        if motion is not None:
            motion.ground()
        if s.on_ground:
            return PointMass(s.north_m, s.east_m, 0.0, 0.0, 0.0, 0.0, s.yaw_rad, True)
        vd = s.vd_mps + GRAVITY_MPS2 * dt_s
        return _integrate(s, s.vn_mps, s.ve_mps, vd, s.yaw_rad, dt_s)

    vmax_h = limits.max_speed_h_mps
    if isinstance(cmd, GoTo):
        if cmd.speed_h_mps is not None and cmd.speed_h_mps > 0:
            vmax_h = min(cmd.speed_h_mps, 50.0)
        dn, de = cmd.north_m - s.north_m, cmd.east_m - s.east_m
        dist_h = math.hypot(dn, de)
        sp = _approach_speed(dist_h, limits.max_accel_h_mps2, vmax_h)
        vn_des, ve_des = (sp * dn / dist_h, sp * de / dist_h) if dist_h > 1e-9 else (0.0, 0.0)
        dd = cmd.down_m - s.down_m
        if dd < 0:
            vd_des = -_approach_speed(-dd, limits.max_accel_v_mps2, limits.max_climb_mps)
        else:
            vd_des = _approach_speed(dd, limits.max_accel_v_mps2, limits.max_descent_mps)
        yaw_target = cmd.yaw_rad
    elif isinstance(cmd, Velocity):
        vn_des, ve_des = cmd.vn_mps, cmd.ve_mps
        sp = math.hypot(vn_des, ve_des)
        if sp > vmax_h:
            vn_des, ve_des = vn_des * vmax_h / sp, ve_des * vmax_h / sp
        vd_des = max(-limits.max_climb_mps, min(limits.max_descent_mps, cmd.vd_mps))
        yaw_target = cmd.yaw_rad
    elif isinstance(cmd, Land):
        dn, de = cmd.north_m - s.north_m, cmd.east_m - s.east_m
        dist_h = math.hypot(dn, de)
        sp = _approach_speed(dist_h, limits.max_accel_h_mps2, vmax_h)
        vn_des, ve_des = (sp * dn / dist_h, sp * de / dist_h) if dist_h > 1e-9 else (0.0, 0.0)
        if cmd.speed_mps is not None and math.isfinite(cmd.speed_mps) and cmd.speed_mps > 0:
            vd_des = cmd.speed_mps  # an explicit descent rate (land profile, pilot stick) is the caller's choice
        else:
            vd_des = min(limits.land_speed_mps, limits.max_descent_mps)
    else:  # pragma: no cover - the Command union is closed
        raise TypeError(f"unknown command {cmd!r}")

    if s.on_ground and vd_des >= 0.0:
        # Sitting on the ground, not asked to climb: no horizontal sliding.
        if motion is not None:
            motion.ground()
        return PointMass(s.north_m, s.east_m, 0.0, 0.0, 0.0, 0.0, s.yaw_rad, True)

    yaw = s.yaw_rad
    if yaw_target is not None and math.isfinite(yaw_target):
        err = _wrap_pi(yaw_target - yaw)
        dyaw = limits.yaw_rate_max_rps * dt_s
        yaw = _wrap_pi(yaw + max(-dyaw, min(dyaw, err)))
    vd = _toward(s.vd_mps, vd_des, limits.max_accel_v_mps2 * dt_s)
    if motion is not None:
        if isinstance(cmd, Velocity):
            target = HorizontalTarget(s.north_m, s.east_m, vn_des, ve_des, vmax_h, velocity_only=True,
                                      accel_mps2=cmd.accel_mps2, reinit=cmd.reinit)
        elif isinstance(cmd, GoTo):
            target = HorizontalTarget(cmd.north_m, cmd.east_m, cmd.vn_ff_mps, cmd.ve_ff_mps,
                                      cmd.speed_h_mps if cmd.smooth else vmax_h, t_set_s=cmd.t_set_s,
                                      smooth=cmd.smooth)
        else:  # Land: hold the point while descending
            target = HorizontalTarget(cmd.north_m, cmd.east_m, speed_mps=None if cmd.smooth else vmax_h,
                                      smooth=cmd.smooth)
        if motion.wind is not None:
            motion.wind.at_altitude(-s.down_m)
        age = cmd.age_s if isinstance(cmd, GoTo) else 0.0
        n, e, vn, ve = motion.step(target, s.north_m, s.east_m, s.vn_mps, s.ve_mps, target_age_s=age)
        d = s.down_m + vd * dt_s
        if d >= 0.0:
            motion.ground()
            return PointMass(n, e, 0.0, 0.0, 0.0, 0.0, yaw, True)
        return PointMass(n, e, d, vn, ve, vd, yaw, False)

    # Horizontal acceleration limit applies to the change of the velocity vector.
    dvn, dve = vn_des - s.vn_mps, ve_des - s.ve_mps
    dv = math.hypot(dvn, dve)
    dv_max = limits.max_accel_h_mps2 * dt_s
    if dv > dv_max:
        dvn, dve = dvn * dv_max / dv, dve * dv_max / dv
    vn, ve = s.vn_mps + dvn, s.ve_mps + dve
    return _integrate(s, vn, ve, vd, yaw, dt_s)


def _integrate(s: PointMass, vn: float, ve: float, vd: float, yaw: float, dt_s: float) -> PointMass:
    n = s.north_m + vn * dt_s
    e = s.east_m + ve * dt_s
    d = s.down_m + vd * dt_s
    if d >= 0.0:  # touchdown (or still on the ground)
        return PointMass(n, e, 0.0, 0.0, 0.0, 0.0, yaw, True)
    return PointMass(n, e, d, vn, ve, vd, yaw, False)
