"""The autopilots' horizontal position controllers, as their sources compute them.

Each class turns a horizontal target (a position, optionally with a velocity feed-forward) and
the vehicle's estimated position and velocity into the horizontal acceleration the autopilot
asks of the airframe (NE, m/s²). Both are fixed-step and pure of I/O; the airframe
(:mod:`sim.physics.airframe`) turns that acceleration into tilt and motion.

- :class:`ArduCopterPositionControl` follows ArduCopter 4.7's GUIDED position path:
  ``ModeGuided`` hands the target to ``AC_PosControl::input_pos_vel_accel_NE`` (GUID_OPTIONS bit 6
  clear), whose jerk-limited kinematic shaper (``shape_pos_vel_accel_xy``: WPNAV_SPEED,
  WPNAV_ACCEL, PSC_JERK_XY) moves a *desired* position, velocity and acceleration towards the
  target; ``update_NE_controller`` then closes the loop: sqrt-controller position P
  (PSC_POSXY_P), velocity PID (PSC_VELXY_P/I/D, filters FLTE/FLTD, IMAX), and the lean-angle
  limit (ANGLE_MAX) with ``limit_accel_xy``'s cross-track priority. A position + velocity target
  is advanced by its velocity every loop, as ArduCopter advances ``guided_pos_target``.
- :class:`PX4PositionControl` follows PX4's ``PositionControl`` in OFFBOARD: the trajectory
  setpoint reaches it unsmoothed (MulticopterPositionControl), ``vel_sp = MPC_XY_P·(pos_sp − pos)
  + vel_ff`` constrained to MPC_XY_VEL_MAX with the position part first (``constrainXY``), then
  the velocity PID (MPC_XY_VEL_P/I/D_ACC) and the tilt limit (MPC_TILTMAX_AIR).

The constants are read from the autopilot's parameters (:meth:`from_params`), so a vehicle
with other limits moves as that vehicle would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from .shaper import KinematicShaper, limit, sqrt_controller_2d

GRAVITY_MPS2 = 9.80665
#: PX4's AUTO.LOITER / AUTO.LAND hold the point a smoothed stop ends at, reached this much later
#: than a stop from the switch would: fitted to PX4 SIH (loiter from 9.7 m/s held 21.8 m on)
PX4_NAVIGATOR_REACTION_S = 0.15


class ParamReader(Protocol):
    """What the controllers read parameters from: a dict, or the mock's parameter store."""

    def get(self, name: str, default: float, /) -> float: ...


def param_or(params: ParamReader, name: str, default: float) -> float:
    """``params[name]``, or ``default`` when it is missing or not a finite number."""
    value = float(params.get(name, math.nan))
    return value if math.isfinite(value) else default


@dataclass(frozen=True, slots=True)
class HorizontalTarget:
    """A horizontal position target (NE m) with an optional velocity feed-forward (NE m/s).

    ``speed_mps`` overrides the autopilot's horizontal speed limit (a changed speed, a mission
    item's speed). A new target is a new object: the controllers tell targets apart by identity."""

    north_m: float
    east_m: float
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    speed_mps: float | None = None
    velocity_only: bool = False   # a velocity target: no position to hold (ArduCopter input_vel_accel)
    t_set_s: float = -1.0         # when the autopilot received it (< 0: compare by value)
    accel_mps2: float | None = None   # a mode's own acceleration limit (ArduCopter BRAKE 7.5 m/s²)
    smooth: bool = False          # PX4 AUTO modes: the navigator's target through the jerk-limited smoother
    reinit: bool = False          # the controller starts afresh from the vehicle's state (a mode's init)

    def is_new_after(self, other: HorizontalTarget | None) -> bool:
        """Whether this target replaces ``other`` (a new setpoint, not the same one re-read)."""
        if other is None:
            return True
        if self.t_set_s >= 0.0 or other.t_set_s >= 0.0:
            return self.t_set_s != other.t_set_s or self.velocity_only != other.velocity_only
        if self.velocity_only and other.velocity_only:  # a velocity: its position is only where it is
            return (self.vn_mps, self.ve_mps, self.accel_mps2, self.reinit) != \
                (other.vn_mps, other.ve_mps, other.accel_mps2, other.reinit)
        return self != other


def limit_accel_xy(vn: float, ve: float, an: float, ae: float, accel_max: float) -> tuple[float, float, bool]:
    """AP_Math ``limit_accel_xy``: limit to ``accel_max`` keeping the cross-track part first."""
    if an * an + ae * ae <= accel_max * accel_max:
        return an, ae, False
    speed = math.hypot(vn, ve)
    if speed <= 0.0:
        n, e = limit(an, ae, accel_max)
        return n, e, True
    un, ue = vn / speed, ve / speed
    along = un * an + ue * ae
    cn, ce = an - un * along, ae - ue * along
    cross = math.hypot(cn, ce)
    if cross > accel_max:
        cn, ce = cn * accel_max / cross, ce * accel_max / cross
        along = 0.0
    else:
        lim = math.sqrt(max(0.0, accel_max * accel_max - cross * cross))
        along = max(-lim, min(lim, along))
    return cn + un * along, ce + ue * along, True


def _lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    if cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


@dataclass(frozen=True, slots=True)
class ArduCopterGains:
    """The AC_PosControl / WPNav constants of the NE axis (SI units)."""

    speed_mps: float = 10.0          # WPNAV_SPEED
    accel_mps2: float = 2.5          # WPNAV_ACCEL
    jerk_mps3: float = 5.0           # PSC_JERK_XY
    pos_p: float = 1.0               # PSC_POSXY_P
    vel_p: float = 2.0               # PSC_VELXY_P
    vel_i: float = 1.0               # PSC_VELXY_I
    vel_d: float = 0.25              # PSC_VELXY_D
    vel_imax_mps2: float = 10.0      # PSC_VELXY_IMAX (cm/s²)
    filt_e_hz: float = 5.0           # PSC_VELXY_FLTE
    filt_d_hz: float = 5.0           # PSC_VELXY_FLTD
    angle_max_rad: float = math.radians(30.0)   # ANGLE_MAX (PSC_ANGLE_MAX when set)
    guid_timeout_s: float = 3.0      # GUID_TIMEOUT

    @classmethod
    def from_params(cls, params: ParamReader) -> ArduCopterGains:
        """The gains from ArduCopter's parameters (cm and cdeg where ArduCopter uses them)."""
        d = cls()

        def get(name: str, default: float, scale: float = 1.0) -> float:
            return param_or(params, name, default) * scale

        angle = get("ANGLE_MAX", math.degrees(d.angle_max_rad) * 100.0) / 100.0
        psc_angle = get("PSC_ANGLE_MAX", 0.0)
        if psc_angle > 0.0:
            angle = min(angle, psc_angle)
        return cls(speed_mps=max(0.2, get("WPNAV_SPEED", d.speed_mps * 100.0, 0.01)),
                   accel_mps2=max(0.5, get("WPNAV_ACCEL", d.accel_mps2 * 100.0, 0.01)),
                   jerk_mps3=max(0.5, get("PSC_JERK_XY", d.jerk_mps3)),
                   pos_p=get("PSC_POSXY_P", d.pos_p), vel_p=get("PSC_VELXY_P", d.vel_p),
                   vel_i=get("PSC_VELXY_I", d.vel_i), vel_d=get("PSC_VELXY_D", d.vel_d),
                   vel_imax_mps2=get("PSC_VELXY_IMAX", d.vel_imax_mps2 * 100.0, 0.01),
                   filt_e_hz=get("PSC_VELXY_FLTE", d.filt_e_hz), filt_d_hz=get("PSC_VELXY_FLTD", d.filt_d_hz),
                   angle_max_rad=math.radians(max(10.0, min(80.0, angle))),
                   guid_timeout_s=get("GUID_TIMEOUT", d.guid_timeout_s))


class ArduCopterPositionControl:
    """AC_PosControl's NE axis fed by GUIDED position (+ velocity) targets. Owns its state."""

    def __init__(self, gains: ArduCopterGains):
        self.gains = gains
        self.shaper = KinematicShaper()
        self._in = self._ie = 0.0          # velocity integrator (m/s²)
        self._en = self._ee = 0.0          # filtered velocity error
        self._dn = self._de = 0.0          # filtered derivative
        self._limited = False
        self._limit_n = self._limit_e = 0.0
        self._active = False

    def reset(self, pn: float, pe: float, vn: float, ve: float, trim_n: float = 0.0, trim_e: float = 0.0) -> None:
        """``init_NE_controller``: the desired state starts at the vehicle's; the integrator holds
        ``trim`` (m/s²: what holds the vehicle against the air when it starts already flying)."""
        self.shaper.reset(pn, pe, vn, ve)
        self._in, self._ie = trim_n, trim_e
        self._limit_n = self._limit_e = 0.0
        self._en = self._ee = 0.0
        self._dn = self._de = 0.0
        self._active = True

    def update(self, target: HorizontalTarget, pn: float, pe: float, vn: float, ve: float,
               dt: float, target_age_s: float = 0.0) -> tuple[float, float, bool]:
        """One loop: the acceleration asked of the airframe (NE m/s²) and whether it is limited."""
        g = self.gains
        if not self._active:
            self.reset(pn, pe, vn, ve)
        if target.reinit and target.is_new_after(self.shaper.target):
            self.reset(pn, pe, vn, ve, self._in, self._ie)  # a mode's init_NE_controller
        speed = g.speed_mps if target.speed_mps is None else max(0.2, min(50.0, target.speed_mps))
        accel = g.accel_mps2 if target.accel_mps2 is None else max(0.2, target.accel_mps2)
        sh = self.shaper
        sh.step(target, speed, accel, g.jerk_mps3, dt, (self._limit_n, self._limit_e),
                (sh.pn - pn, sh.pe - pe), (self._en, self._ee),
                drop_velocity=target_age_s > g.guid_timeout_s)  # ModeGuided: a stale pos-vel target stops
        # update_NE_controller: position P (sqrt controller) → velocity PID → lean-angle limit
        cvn, cve = sqrt_controller_2d(sh.pn - pn, sh.pe - pe, g.pos_p, accel, dt)
        vsn, vse = cvn + sh.vn, cve + sh.ve
        a_e = _lowpass_alpha(g.filt_e_hz, dt)
        en_new, ee_new = vsn - vn, vse - ve
        en_prev, ee_prev = self._en, self._ee
        self._en += (en_new - self._en) * a_e
        self._ee += (ee_new - self._ee) * a_e
        a_d = _lowpass_alpha(g.filt_d_hz, dt)
        self._dn += ((self._en - en_prev) / dt - self._dn) * a_d
        self._de += ((self._ee - ee_prev) / dt - self._de) * a_d
        if not self._limited or (self._en * self._in + self._ee * self._ie) < 0.0:
            self._in += self._en * g.vel_i * dt
            self._ie += self._ee * g.vel_i * dt
            self._in, self._ie = limit(self._in, self._ie, g.vel_imax_mps2)
        an = g.vel_p * self._en + self._in + g.vel_d * self._dn + sh.an
        ae = g.vel_p * self._ee + self._ie + g.vel_d * self._de + sh.ae
        accel_max = GRAVITY_MPS2 * math.tan(g.angle_max_rad)
        self._limit_n, self._limit_e = an, ae  # _limit_vector: the unbounded demand while limited
        an, ae, self._limited = limit_accel_xy(sh.vn, sh.ve, an, ae, accel_max)
        if not self._limited:
            self._limit_n = self._limit_e = 0.0
        return an, ae, self._limited


@dataclass(frozen=True, slots=True)
class PX4Gains:
    """PositionControl's horizontal constants, and the AUTO modes' smoothing limits (SI units)."""

    vel_max_mps: float = 12.0        # MPC_XY_VEL_MAX
    pos_p: float = 0.95              # MPC_XY_P
    vel_p: float = 1.8               # MPC_XY_VEL_P_ACC
    vel_i: float = 0.4               # MPC_XY_VEL_I_ACC
    vel_d: float = 0.2               # MPC_XY_VEL_D_ACC
    tilt_max_rad: float = math.radians(45.0)    # MPC_TILTMAX_AIR
    cruise_mps: float = 5.0          # MPC_XY_CRUISE (AUTO)
    accel_mps2: float = 3.0          # MPC_ACC_HOR (AUTO)
    jerk_mps3: float = 4.0           # MPC_JERK_AUTO

    @classmethod
    def from_params(cls, params: ParamReader) -> PX4Gains:
        """The gains from PX4's parameters."""
        d = cls()

        def get(name: str, default: float) -> float:
            return param_or(params, name, default)

        return cls(vel_max_mps=max(0.2, get("MPC_XY_VEL_MAX", d.vel_max_mps)), pos_p=get("MPC_XY_P", d.pos_p),
                   vel_p=get("MPC_XY_VEL_P_ACC", d.vel_p), vel_i=get("MPC_XY_VEL_I_ACC", d.vel_i),
                   vel_d=get("MPC_XY_VEL_D_ACC", d.vel_d),
                   tilt_max_rad=math.radians(max(10.0, min(89.0, get("MPC_TILTMAX_AIR", 45.0)))),
                   cruise_mps=max(0.2, get("MPC_XY_CRUISE", d.cruise_mps)),
                   accel_mps2=max(0.2, get("MPC_ACC_HOR", d.accel_mps2)),
                   jerk_mps3=max(0.2, get("MPC_JERK_AUTO", d.jerk_mps3)))


class PX4PositionControl:
    """PX4 ``PositionControl`` (horizontal): OFFBOARD setpoints as they come, AUTO modes' targets
    through the jerk-limited smoother (position, velocity and acceleration feed-forward). Owns its state."""

    def __init__(self, gains: PX4Gains):
        self.gains = gains
        self.shaper = KinematicShaper()
        self._smoothing = False
        self._in = self._ie = 0.0
        self._prev_vn: float | None = None
        self._prev_ve = 0.0
        self._dvn = self._dve = 0.0

    def reset(self, pn: float, pe: float, vn: float, ve: float, trim_n: float = 0.0, trim_e: float = 0.0) -> None:
        """A fresh start: the integrator at ``trim`` (m/s²), the velocity derivative from now on."""
        self._in, self._ie = trim_n, trim_e
        self._prev_vn, self._prev_ve = vn, ve
        self._dvn = self._dve = 0.0
        self._smoothing = False

    def update(self, target: HorizontalTarget, pn: float, pe: float, vn: float, ve: float,
               dt: float, target_age_s: float = 0.0) -> tuple[float, float, bool]:
        """One loop: the acceleration asked of the airframe (NE m/s²) and whether it is limited."""
        g = self.gains
        acc_ff_n = acc_ff_e = 0.0
        if target.smooth:
            if not self._smoothing:
                self.shaper.reset(pn, pe, vn, ve)
                self._smoothing = True
            speed = min(g.vel_max_mps, g.cruise_mps if target.speed_mps is None else target.speed_mps)
            sh = self.shaper
            sh.step(target, speed, g.accel_mps2, g.jerk_mps3, dt)
            spn, spe, ffn, ffe, vmax = sh.pn, sh.pe, sh.vn, sh.ve, g.vel_max_mps
            acc_ff_n, acc_ff_e = sh.an, sh.ae
            velocity_only = False
        else:
            self._smoothing = False
            spn, spe, ffn, ffe = target.north_m, target.east_m, target.vn_mps, target.ve_mps
            vmax = g.vel_max_mps if target.speed_mps is None else max(0.2, min(g.vel_max_mps, target.speed_mps))
            velocity_only = target.velocity_only
        if velocity_only:
            vsn, vse = limit(ffn, ffe, vmax)
        else:
            ppn, ppe = (spn - pn) * g.pos_p, (spe - pe) * g.pos_p
            vsn, vse = _constrain_xy(ppn, ppe, ffn, ffe, vmax)
        if self._prev_vn is None:
            self._prev_vn, self._prev_ve = vn, ve
        # vel_dot: PX4 differentiates the (filtered) velocity estimate
        a_d = _lowpass_alpha(5.0, dt)
        self._dvn += ((vn - self._prev_vn) / dt - self._dvn) * a_d
        self._dve += ((ve - self._prev_ve) / dt - self._dve) * a_d
        self._prev_vn, self._prev_ve = vn, ve
        en, ee = vsn - vn, vse - ve
        raw_n = en * g.vel_p + self._in - self._dvn * g.vel_d + acc_ff_n
        raw_e = ee * g.vel_p + self._ie - self._dve * g.vel_d + acc_ff_e
        accel_max = GRAVITY_MPS2 * math.tan(g.tilt_max_rad)
        an, ae = limit(raw_n, raw_e, accel_max)
        limited = (an, ae) != (raw_n, raw_e)
        if limited:  # PX4's tracking anti-reset windup (arw gain 2 / P)
            arw = 2.0 / g.vel_p if g.vel_p > 0 else 0.0
            en, ee = en - arw * (raw_n - an), ee - arw * (raw_e - ae)
        self._in += en * g.vel_i * dt
        self._ie += ee * g.vel_i * dt
        return an, ae, limited


def _constrain_xy(pn: float, pe: float, fn: float, fe: float, vmax: float) -> tuple[float, float]:
    """PX4 ``ControlMath::constrainXY``: v0 + v1 limited to ``vmax``, v0 (the position part) first."""
    sn, se = pn + fn, pe + fe
    if math.hypot(sn, se) <= vmax:
        return sn, se
    p = math.hypot(pn, pe)
    if p >= vmax:
        return pn * vmax / p, pe * vmax / p
    f = math.hypot(fn, fe)
    if f <= 1e-9:
        return pn, pe
    if p <= 1e-9:
        return fn * vmax / f, fe * vmax / f
    # the largest s in [0, 1] with |v0 + s v1| = vmax
    a = f * f
    b = 2.0 * (pn * fn + pe * fe)
    c = p * p - vmax * vmax
    s = (-b + math.sqrt(max(0.0, b * b - 4.0 * a * c))) / (2.0 * a)
    return pn + s * fn, pe + s * fe
