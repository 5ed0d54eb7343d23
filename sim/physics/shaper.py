"""The jerk-limited kinematic shaper: a desired position, velocity and acceleration moved towards
a target under speed, acceleration and jerk limits.

It is ArduPilot's (AP_Math/control.cpp: ``sqrt_controller``, ``shape_pos_vel_accel_xy``,
``shape_vel_accel_xy``, ``shape_accel_xy``, ``update_pos_vel_accel_xy``), which AC_PosControl runs
on every GUIDED target; PX4's AUTO modes smooth the navigator's target the same way in spirit
(MPC_XY_CRUISE, MPC_ACC_HOR, MPC_JERK_AUTO), so the mock uses one shaper for both. NE metres,
m/s, m/s², m/s³; fixed step.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .position_control import HorizontalTarget

CORNER_ACCELERATION_RATIO = 1.0 / math.sqrt(2.0)  # AP_Math/control.h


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


def sqrt_controller_2d(en: float, ee: float, p: float, lim: float, dt: float) -> tuple[float, float]:
    """``sqrt_controller`` on a vector's length, keeping its direction."""
    length = math.hypot(en, ee)
    if length <= 0.0:
        return 0.0, 0.0
    k = sqrt_controller(length, p, lim, dt) / length
    return en * k, ee * k


def limit(n: float, e: float, length: float) -> tuple[float, float]:
    """The vector (n, e) shortened to at most ``length`` (≥ 0)."""
    m = math.hypot(n, e)
    if m > length:
        k = length / m if length > 0.0 else 0.0
        return n * k, e * k
    return n, e


class KinematicShaper:
    """The desired state and the input target it is shaped towards. Owns its state."""

    def __init__(self) -> None:
        self.pn = self.pe = 0.0      # desired position / velocity / acceleration
        self.vn = self.ve = 0.0
        self.an = self.ae = 0.0
        self.target: HorizontalTarget | None = None
        self._tn = self._te = 0.0    # the input target, advanced by its own velocity
        self._tvn = self._tve = 0.0

    def reset(self, pn: float, pe: float, vn: float, ve: float) -> None:
        """Start from the vehicle's state (``init_NE_controller``)."""
        self.pn, self.pe, self.vn, self.ve = pn, pe, vn, ve
        self.an = self.ae = 0.0
        self.target = None

    def step(self, target: HorizontalTarget, speed: float, accel: float, jerk: float, dt: float,
             limit_vec: tuple[float, float] = (0.0, 0.0), pos_error: tuple[float, float] = (0.0, 0.0),
             vel_error: tuple[float, float] = (0.0, 0.0), drop_velocity: bool = False) -> None:
        """One loop: take ``target`` (a new one replaces the advanced copy), predict the desired
        state on, and shape it towards the target. While the controller's output is limited along
        ``limit_vec`` the desired state does not run further ahead (``update_pos_vel_accel_xy``)."""
        if target.is_new_after(self.target):
            self._tn, self._te = target.north_m, target.east_m
            self._tvn, self._tve = target.vn_mps, target.ve_mps
        elif target.t_set_s < 0.0 and not target.velocity_only:
            self._tn, self._te = target.north_m, target.east_m  # a hold point re-read each loop
        self.target = target
        if drop_velocity:
            self._tvn = self._tve = 0.0
        dpn = self.vn * dt + 0.5 * self.an * dt * dt
        dpe = self.ve * dt + 0.5 * self.ae * dt * dt
        ln, le = limit_vec
        if (ln or le) and dpn * ln + dpe * le > 0.0 and pos_error[0] * ln + pos_error[1] * le > 0.0:
            dpn = dpe = 0.0
        self.pn += dpn
        self.pe += dpe
        dvn, dve = self.an * dt, self.ae * dt
        if (ln or le) and dvn * ln + dve * le > 0.0 and vel_error[0] * ln + vel_error[1] * le > 0.0:
            dvn = dve = 0.0
        self.vn += dvn
        self.ve += dve
        if target.velocity_only:  # input_vel_accel: the velocity shaped, no position target
            vtn, vte = limit(self._tvn, self._tve, speed)
        else:  # shape_pos_vel_accel_xy(target pos, target vel, accel 0, ..., limit_total=False)
            kpv = 0.5 * jerk / accel
            vtn, vte = sqrt_controller_2d(self._tn - self.pn, self._te - self.pe, kpv, 0.5 * accel, dt)
            vtn, vte = limit(vtn, vte, speed)
            vtn, vte = vtn + self._tvn, vte + self._tve
            self._tn += self._tvn * dt  # the target moves on with its velocity (guided_pos_target)
            self._te += self._tve * dt
        self._shape_vel_accel(vtn, vte, accel, jerk, dt)

    def _shape_vel_accel(self, vin: float, vie: float, accel_max: float, jerk_max: float, dt: float) -> None:
        """``shape_vel_accel_xy`` (accel input 0, limit_total False) then ``shape_accel_xy``."""
        kpa = jerk_max / accel_max
        atn, ate = sqrt_controller_2d(vin - self.vn, vie - self.ve, kpa, jerk_max, dt)
        speed_in = math.hypot(vin, vie)
        if speed_in <= 0.0:
            atn, ate = limit(atn, ate, accel_max)
        else:
            un, ue = vin / speed_in, vie / speed_in
            along = un * atn + ue * ate
            cn, ce = atn - un * along, ate - ue * along
            if along * along <= cn * cn + ce * ce:
                atn, ate = limit(atn, ate, accel_max)
            else:
                cn, ce = limit(cn, ce, CORNER_ACCELERATION_RATIO * accel_max)
                lim = math.sqrt(max(0.0, accel_max * accel_max - (cn * cn + ce * ce)))
                along = max(-lim, min(lim, along))
                atn, ate = cn + un * along, ce + ue * along
        dn, de = limit(atn - self.an, ate - self.ae, jerk_max * dt)
        self.an += dn
        self.ae += de


def stopping_distance(speed_mps: float, accel_mps2: float, jerk_mps3: float) -> float:
    """How far a jerk- and acceleration-limited stop from ``speed_mps`` runs on (m): v²/2a + v·a/2j,
    or 2·v·√(v/j)/2 when the deceleration never reaches ``accel_mps2``."""
    if speed_mps <= 0.0:
        return 0.0
    t_j = accel_mps2 / jerk_mps3
    if speed_mps <= accel_mps2 * t_j:
        return speed_mps * math.sqrt(speed_mps / jerk_mps3)
    return speed_mps * speed_mps / (2.0 * accel_mps2) + speed_mps * t_j / 2.0


def stopping_point(n: float, e: float, vn: float, ve: float, accel_mps2: float, jerk_mps3: float,
                   reaction_s: float = 0.0) -> tuple[float, float]:
    """Where a jerk-limited stop from (n, e) at (vn, ve) ends, after ``reaction_s`` at speed (NE m)."""
    sp = math.hypot(vn, ve)
    if sp <= 0.0:
        return n, e
    d = stopping_distance(sp, accel_mps2, jerk_mps3) + sp * reaction_s
    return n + vn / sp * d, e + ve / sp * d


def braking_point(n: float, e: float, vn: float, ve: float, accel_mps2: float) -> tuple[float, float]:
    """Where braking at ``accel_mps2`` from (n, e) at (vn, ve) ends, v²/2a on (NE m)."""
    k = math.hypot(vn, ve) / (2.0 * accel_mps2)
    return n + vn * k, e + ve * k
