"""The wind guard: one task of the flight that watches for a wind the vehicle cannot fly against.

Every ``poll_s`` of vehicle time it hands the vehicle's lean (ATTITUDE), velocity, position and
the target it is streaming to :class:`~companion.flight.wind_watch.WindWatch`. A strong wind is
told once (the flight log and the ground station: "Beeline: strong wind: leaning 22° of its
30° limit"). A wind the vehicle loses ground to at its tilt limit ends the flight: the guard
raises :class:`~companion.flight.errors.WindBeyondLimit` and the flight lands the vehicle where
it is — on the autopilots' LAND it descends, and near the ground the wind is weaker (SITL's
SIM_WIND_T profile scales it by √(alt / SIM_WIND_T_ALT)) — before the drift takes it into a zone
or out of the operating area. The tilt limit is the vehicle's own (ANGLE_MAX, MPC_TILTMAX_AIR).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.errors import WindBeyondLimit
from companion.flight.speed_setting import read_param
from companion.flight.wind_watch import WindWatch, WindWatchConfig

log = logging.getLogger("companion.flight.mission")

#: ATTITUDE at 10 Hz: the lean the watch needs (vehicle time).
ATTITUDE_INTERVAL_US = 100_000.0
#: The tilt parameter (name, scale to degrees, default degrees) of each dialect.
TILT_PARAMS = {"ardupilot": ("ANGLE_MAX", 0.01, 30.0), "px4": ("MPC_TILTMAX_AIR", 1.0, 45.0)}


async def read_tilt_limit_rad(vehicle, timeout_s: float) -> float:
    """The vehicle's tilt limit (rad), its documented default when it does not answer."""
    name, scale, default = TILT_PARAMS["px4" if vehicle.dialect.is_px4 else "ardupilot"]
    value = await read_param(vehicle, name, timeout_s)
    deg = value * scale if value is not None and 3.0 <= value * scale <= 85.0 else default
    return math.radians(deg)


async def wind_guard(vehicle, on_event: Callable[..., None], own_mode_change: Callable[[], None],
                     time_scale: float = 1.0, poll_s: float = 0.1) -> None:
    """The task: reads the tilt limit; when the wind wins, switches the vehicle to LAND (while the
    flight's setpoint stream still runs, so PX4 leaves OFFBOARD for LAND, not for its offboard-loss
    failsafe) and raises :class:`WindBeyondLimit`; runs until cancelled."""
    limit = await read_tilt_limit_rad(vehicle, max(1.0 / time_scale, 0.5))
    # the lean comes in ATTITUDE, which ArduCopter streams on a link only at its SRn_EXTRA1 rate
    # (SITL's companion port sent none): ask for it at 10 Hz; a vehicle that refuses is logged
    await vehicle.set_message_interval(mav2.MAVLINK_MSG_ID_ATTITUDE, ATTITUDE_INTERVAL_US)
    watch = WindWatch(WindWatchConfig(tilt_limit_rad=limit))
    period = poll_s / time_scale
    while True:
        await asyncio.sleep(period)
        s = vehicle.state
        if s.tilt_rad is None or s.local_ned is None and s.global_position is None or not vehicle.commanding:
            watch.update(vehicle.vehicle_time_s(), 0.0, np.zeros(2), np.zeros(2), None)
            continue
        target = vehicle.control.target_ne
        vn, ve, _ = s.velocity_ned
        verdict = watch.update(vehicle.vehicle_time_s(), s.tilt_rad, np.array([vn, ve]), vehicle.position_ne(),
                               None if target is None else np.asarray(target, dtype=float), s.tilt_ne_rad)
        if verdict is None:
            continue
        fields = dict(tilt_deg=round(verdict.tilt_deg, 1), limit_deg=round(verdict.limit_deg, 1),
                      drift_mps=round(verdict.drift_mps, 2), drift_towards_deg=round(verdict.drift_towards_deg))
        if verdict.kind == "strong":
            log.warning("%s", verdict.describe())
            on_event("wind_strong", **fields)
            continue
        on_event("wind_beyond_limit", **fields)
        log.error("%s: landing where it is", verdict.describe())
        own_mode_change()  # our own LAND is not a takeover
        try:
            async with asyncio.timeout(max(10.0 / time_scale, 2.0)):
                await vehicle.leave_guided(vehicle.dialect.land_mode)
        except Exception as exc:  # the landing is retried by the flight's error path
            log.warning("LAND in wind: %s", exc)
        raise WindBeyondLimit(f"{verdict.describe()}: landing where it is")
