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

GRAVITY_MPS2 = 9.80665
CORNER_ACCELERATION_RATIO = 1.0 / math.sqrt(2.0)  # AP_Math/control.h


class ParamReader(Protocol):
    """What the controllers read parameters from: a dict, or the mock's parameter store."""

    def get(self, name: str, default: float, /) -> float: ...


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

    def is_new_after(self, other: HorizontalTarget | None) -> bool:
        """Whether this target replaces ``other`` (a new setpoint, not the same one re-read)."""
        if other is None:
            return True
        if self.t_set_s >= 0.0 or other.t_set_s >= 0.0:
            return self.t_set_s != other.t_set_s or self.velocity_only != other.velocity_only
        return self != other


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """AP_Math ``sqrt_controller``: linear near zero, square root beyond ``lim / p²``."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error)
    else:
        linear_dist = second_ord_lim / (p * p)
        if error > linear_dist:
            rate = math.sqrt(2.0 * second_ord_lim * (error - linear_dist / 2.0))
        elif error < -linear_dist:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - linear_dist / 2.0))
        else:
            rate = error * p
    if dt > 0.0:
        cap = abs(error) / dt
        rate = max(-cap, min(cap, rate))
    return rate


def _sqrt_controller_2d(en: float, ee: float, p: float, lim: float, dt: float) -> tuple[float, float]:
    length = math.hypot(en, ee)
    if length <= 0.0:
        return 0.0, 0.0
    k = sqrt_controller(length, p, lim, dt) / length
    return en * k, ee * k


def _limit(n: float, e: float, length: float) -> tuple[float, float]:
    m = math.hypot(n, e)
    if m > length > 0.0 or (length <= 0.0 and m > 0.0):
        k = length / m if length > 0.0 else 0.0
        return n * k, e * k
    return n, e


def limit_accel_xy(vn: float, ve: float, an: float, ae: float, accel_max: float) -> tuple[float, float, bool]:
    """AP_Math ``limit_accel_xy``: limit to ``accel_max`` keeping the cross-track part first."""
    if an * an + ae * ae <= accel_max * accel_max:
        return an, ae, False
    speed = math.hypot(vn, ve)
    if speed <= 0.0:
        n, e = _limit(an, ae, accel_max)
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
            value = float(params.get(name, math.nan))
            return (value if math.isfinite(value) else default) * scale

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
        self._target: HorizontalTarget | None = None
        self._tn = self._te = 0.0          # the input target, advanced by its velocity
        self._tvn = self._tve = 0.0
        self._pn = self._pe = 0.0          # desired position / velocity / acceleration (shaper)
        self._vn = self._ve = 0.0
        self._an = self._ae = 0.0
        self._in = self._ie = 0.0          # velocity integrator (m/s²)
        self._en = self._ee = 0.0          # filtered velocity error
        self._dn = self._de = 0.0          # filtered derivative
        self._limited = False
        self._limit_n = self._limit_e = 0.0
        self._active = False

    @property
    def desired_ne(self) -> tuple[float, float]:
        """The shaper's desired position now (NE m)."""
        return self._pn, self._pe

    def reset(self, pn: float, pe: float, vn: float, ve: float, trim_n: float = 0.0, trim_e: float = 0.0) -> None:
        """``init_NE_controller``: the desired state starts at the vehicle's; the integrator holds
        ``trim`` (m/s²: what holds the vehicle against the air when it starts already flying)."""
        self._pn, self._pe, self._vn, self._ve = pn, pe, vn, ve
        self._an = self._ae = 0.0
        self._in, self._ie = trim_n, trim_e
        self._limit_n = self._limit_e = 0.0
        self._en = self._ee = 0.0
        self._dn = self._de = 0.0
        self._target = None
        self._active = True

    def update(self, target: HorizontalTarget, pn: float, pe: float, vn: float, ve: float,
               dt: float, target_age_s: float = 0.0) -> tuple[float, float, bool]:
        """One loop: the acceleration asked of the airframe (NE m/s²) and whether it is limited."""
        g = self.gains
        if not self._active:
            self.reset(pn, pe, vn, ve)
        if target.is_new_after(self._target):
            self._tn, self._te = target.north_m, target.east_m
            self._tvn, self._tve = target.vn_mps, target.ve_mps
        elif target.t_set_s < 0.0 and not target.velocity_only:
            self._tn, self._te = target.north_m, target.east_m  # a hold point re-read each loop
        self._target = target
        if target_age_s > g.guid_timeout_s:  # ModeGuided: a stale pos-vel target loses its velocity
            self._tvn = self._tve = 0.0
        speed = g.speed_mps if target.speed_mps is None else max(0.2, min(50.0, target.speed_mps))
        # update_pos_vel_accel_xy of the desired state (predicted on by its own vel / accel): while
        # the output is limited it does not run further from the vehicle than it already is
        dpn = self._vn * dt + 0.5 * self._an * dt * dt
        dpe = self._ve * dt + 0.5 * self._ae * dt * dt
        ln, le = self._limit_n, self._limit_e
        if (ln or le) and dpn * ln + dpe * le > 0.0 and (self._pn - pn) * ln + (self._pe - pe) * le > 0.0:
            dpn = dpe = 0.0
        self._pn += dpn
        self._pe += dpe
        dvn, dve = self._an * dt, self._ae * dt
        if (ln or le) and dvn * ln + dve * le > 0.0 and self._en * ln + self._ee * le > 0.0:
            dvn = dve = 0.0
        self._vn += dvn
        self._ve += dve
        # shape_pos_vel_accel_xy(target pos, target vel, accel 0, desired ..., limit_total=False)
        if target.velocity_only:  # input_vel_accel_NE: the velocity shaped, no position target
            vtn, vte = _limit(self._tvn, self._tve, speed)
            self._shape_vel_accel(vtn, vte, g.accel_mps2, g.jerk_mps3, dt)
        else:
            kpv = 0.5 * g.jerk_mps3 / g.accel_mps2
            vtn, vte = _sqrt_controller_2d(self._tn - self._pn, self._te - self._pe, kpv, 0.5 * g.accel_mps2, dt)
            vtn, vte = _limit(vtn, vte, speed)
            vtn, vte = vtn + self._tvn, vte + self._tve
            self._shape_vel_accel(vtn, vte, g.accel_mps2, g.jerk_mps3, dt)
            # the target itself moves on with its velocity (guided_pos_target)
            self._tn += self._tvn * dt
            self._te += self._tve * dt
        # update_NE_controller: position P (sqrt controller) → velocity PID → lean-angle limit
        cvn, cve = _sqrt_controller_2d(self._pn - pn, self._pe - pe, g.pos_p, g.accel_mps2, dt)
        vsn, vse = cvn + self._vn, cve + self._ve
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
            self._in, self._ie = _limit(self._in, self._ie, g.vel_imax_mps2)
        an = g.vel_p * self._en + self._in + g.vel_d * self._dn + self._an
        ae = g.vel_p * self._ee + self._ie + g.vel_d * self._de + self._ae
        accel_max = GRAVITY_MPS2 * math.tan(g.angle_max_rad)
        self._limit_n, self._limit_e = an, ae  # _limit_vector: the unbounded demand while limited
        an, ae, self._limited = limit_accel_xy(self._vn, self._ve, an, ae, accel_max)
        if not self._limited:
            self._limit_n = self._limit_e = 0.0
        return an, ae, self._limited

    def _shape_vel_accel(self, vin: float, vie: float, accel_max: float, jerk_max: float, dt: float) -> None:
        """AP_Math ``shape_vel_accel_xy`` on the desired velocity / acceleration (accel input 0)."""
        kpa = jerk_max / accel_max
        atn, ate = _sqrt_controller_2d(vin - self._vn, vie - self._ve, kpa, jerk_max, dt)
        speed_in = math.hypot(vin, vie)
        if speed_in <= 0.0:
            atn, ate = _limit(atn, ate, accel_max)
        else:
            un, ue = vin / speed_in, vie / speed_in
            along = un * atn + ue * ate
            cn, ce = atn - un * along, ate - ue * along
            if along * along <= cn * cn + ce * ce:
                atn, ate = _limit(atn, ate, accel_max)
            else:
                cn, ce = _limit(cn, ce, CORNER_ACCELERATION_RATIO * accel_max)
                lim = math.sqrt(max(0.0, accel_max * accel_max - (cn * cn + ce * ce)))
                along = max(-lim, min(lim, along))
                atn, ate = cn + un * along, ce + ue * along
        # shape_accel_xy: jerk limit on the change
        dn, de = _limit(atn - self._an, ate - self._ae, jerk_max * dt)
        self._an += dn
        self._ae += de


@dataclass(frozen=True, slots=True)
class PX4Gains:
    """PositionControl's horizontal constants (SI units)."""

    vel_max_mps: float = 12.0        # MPC_XY_VEL_MAX
    pos_p: float = 0.95              # MPC_XY_P
    vel_p: float = 1.8               # MPC_XY_VEL_P_ACC
    vel_i: float = 0.4               # MPC_XY_VEL_I_ACC
    vel_d: float = 0.2               # MPC_XY_VEL_D_ACC
    tilt_max_rad: float = math.radians(45.0)    # MPC_TILTMAX_AIR

    @classmethod
    def from_params(cls, params: ParamReader) -> PX4Gains:
        """The gains from PX4's parameters."""
        d = cls()

        def get(name: str, default: float) -> float:
            value = float(params.get(name, math.nan))
            return value if math.isfinite(value) else default

        return cls(vel_max_mps=max(0.2, get("MPC_XY_VEL_MAX", d.vel_max_mps)), pos_p=get("MPC_XY_P", d.pos_p),
                   vel_p=get("MPC_XY_VEL_P_ACC", d.vel_p), vel_i=get("MPC_XY_VEL_I_ACC", d.vel_i),
                   vel_d=get("MPC_XY_VEL_D_ACC", d.vel_d),
                   tilt_max_rad=math.radians(max(10.0, min(89.0, get("MPC_TILTMAX_AIR", 45.0)))))


class PX4PositionControl:
    """PX4 ``PositionControl`` (horizontal) fed by OFFBOARD trajectory setpoints. Owns its state."""

    def __init__(self, gains: PX4Gains):
        self.gains = gains
        self._in = self._ie = 0.0
        self._prev_vn: float | None = None
        self._prev_ve = 0.0
        self._dvn = self._dve = 0.0

    def reset(self, pn: float, pe: float, vn: float, ve: float, trim_n: float = 0.0, trim_e: float = 0.0) -> None:
        """A fresh start: the integrator at ``trim`` (m/s²), the velocity derivative from now on."""
        self._in, self._ie = trim_n, trim_e
        self._prev_vn, self._prev_ve = vn, ve
        self._dvn = self._dve = 0.0

    def update(self, target: HorizontalTarget, pn: float, pe: float, vn: float, ve: float,
               dt: float, target_age_s: float = 0.0) -> tuple[float, float, bool]:
        """One loop: the acceleration asked of the airframe (NE m/s²) and whether it is limited."""
        g = self.gains
        vmax = g.vel_max_mps if target.speed_mps is None else max(0.2, min(g.vel_max_mps, target.speed_mps))
        if target.velocity_only:
            vsn, vse = _limit(target.vn_mps, target.ve_mps, vmax)
        else:
            ppn, ppe = (target.north_m - pn) * g.pos_p, (target.east_m - pe) * g.pos_p
            vsn, vse = _constrain_xy(ppn, ppe, target.vn_mps, target.ve_mps, vmax)
        if self._prev_vn is None:
            self._prev_vn, self._prev_ve = vn, ve
        # vel_dot: PX4 differentiates the (filtered) velocity estimate
        a_d = _lowpass_alpha(5.0, dt)
        self._dvn += ((vn - self._prev_vn) / dt - self._dvn) * a_d
        self._dve += ((ve - self._prev_ve) / dt - self._dve) * a_d
        self._prev_vn, self._prev_ve = vn, ve
        en, ee = vsn - vn, vse - ve
        an = en * g.vel_p + self._in - self._dvn * g.vel_d
        ae = ee * g.vel_p + self._ie - self._dve * g.vel_d
        accel_max = GRAVITY_MPS2 * math.tan(g.tilt_max_rad)
        limited = an * an + ae * ae > accel_max * accel_max
        if limited:
            an, ae = _limit(an, ae, accel_max)
        # PX4's horizontal anti-windup: the integral only takes the part of the error the
        # saturated output leaves (arw gain 2 / P)
        arw = 2.0 / g.vel_p if g.vel_p > 0 else 0.0
        un = en - arw * ((en * g.vel_p + self._in - self._dvn * g.vel_d) - an) if limited else en
        ue = ee - arw * ((ee * g.vel_p + self._ie - self._dve * g.vel_d) - ae) if limited else ee
        self._in += un * g.vel_i * dt
        self._ie += ue * g.vel_i * dt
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
