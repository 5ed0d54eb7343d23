"""The flight's cruise speed: read the vehicle's own speed and acceleration parameters, ask for
``--speed`` with MAV_CMD_DO_CHANGE_SPEED, and settle on the :class:`~companion.flight.cruise.Pace`.

The cruise speed is the vehicle's own cruise setting, capped by its limit: ArduCopter's
WPNAV_SPEED (cm/s; both its cruise and its GUIDED limit) with WPNAV_ACCEL (cm/s²); PX4's
MPC_XY_CRUISE (5 m/s by default), capped by MPC_XY_VEL_MAX (12 m/s, the limit that bounds OFFBOARD),
with MPC_ACC_HOR (m/s²). On ArduCopter DO_CHANGE_SPEED (param1 1 = ground speed, param2 m/s)
changes the guided speed until the mode is entered again; on PX4 it is a mission (navigator)
setting. The companion therefore does not rely on it: the carrot's lead
(companion/flight/cruise.py) sets the pace on both, and the command only lifts ArduPilot's own
limit when ``--speed`` is above WPNAV_SPEED. A speed above the vehicle's limit that the vehicle
does not accept is flown at the limit, and the summary says so.

For the trajectory (companion/flight/trajectory.py) it reads the tilt limit (ANGLE_MAX cdeg,
MPC_TILTMAX_AIR deg: a turn's lateral acceleration is at most g·tan(tilt), and no more than the
horizontal acceleration the position controller shapes with) and what a position + velocity
target commits the vehicle to when the stream stops (GUID_TIMEOUT s; PX4 MPC_XY_P), all at once;
a parameter the vehicle does not answer takes its documented default.
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.cruise import CruiseConfig, Pace
from companion.flight.errors import CommandRejected, CommandTimeout
from companion.mavlink.errors import LinkTimeout

log = logging.getLogger("companion.flight.mission")

@dataclass(frozen=True, slots=True)
class SpeedParams:
    """One dialect's speed parameters: the cruise setting, the limit (None: the cruise setting is
    the limit too), the acceleration, and the scale of their units to m/s (m/s²); the tilt limit
    and its scale to degrees, and what bounds a velocity target's commitment (the trajectory,
    companion/flight/trajectory.py) with its documented default."""

    cruise: str
    limit: str | None
    accel: str
    scale: float
    tilt: str
    tilt_scale: float
    tilt_default_deg: float
    commit: str
    commit_default: float
    stop_lag_s: float = 0.0


#: ArduCopter: after GUID_TIMEOUT the target stops and the vehicle brakes from full speed, but not
#: at once: the acceleration ramps at PSC_JERK_XY (WPNAV_ACCEL / PSC_JERK_XY = 0.5 s at the
#: defaults), and a link back just after the timeout finds it still fast and BRAKE starts the stop
#: again (ModeBrake's jerk-limited exponential tail: 22 m from 10 m/s on SITL, the brake_mode
#: trace). Measured on the mock fitted to those traces, a 3 s outage at 4.9 m/s took the vehicle
#: 0.85 s of its speed further than v·GUID_TIMEOUT + v²/(2a); every stop adds 1 s of its speed.
AP_STOP_LAG_S = 1.0
PARAMS = {"ardupilot": SpeedParams("WPNAV_SPEED", None, "WPNAV_ACCEL", 0.01, "ANGLE_MAX", 0.01, 30.0,
                                   "GUID_TIMEOUT", 3.0, AP_STOP_LAG_S),
          # PX4: the commitment is 1 / MPC_XY_P (0.95 /s): offboard holds the last setpoint and its
          # feed-forward, so the vehicle settles v / P past it before COM_OF_LOSS_T's failsafe
          "px4": SpeedParams("MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "MPC_ACC_HOR", 1.0, "MPC_TILTMAX_AIR", 1.0, 45.0,
                             "MPC_XY_P", 0.95)}
DEFAULT_SPEED_MPS = 5.0
DEFAULT_ACCEL_MPS2 = 2.5
GRAVITY_MPS2 = 9.80665


async def read_param(vehicle, name: str, timeout_s: float = 1.0) -> float | None:
    """PARAM_REQUEST_READ ``name`` and its PARAM_VALUE (a REAL32 parameter); None without an answer."""
    assert vehicle.target is not None
    sysid, compid = vehicle.target
    for _ in range(2):
        vehicle.link.send(mav2.MAVLink_param_request_read_message(sysid, compid, name.encode(), -1))
        try:
            m = await vehicle.link.recv_match("PARAM_VALUE", lambda m: _param_id(m) == name, timeout_s=timeout_s)
        except LinkTimeout:
            continue
        return float(m.param_value)
    return None


def _param_id(m) -> str:
    pid = m.param_id
    if isinstance(pid, bytes):
        pid = pid.decode(errors="replace")
    return str(pid).rstrip("\x00")


async def set_pace(vehicle, cfg: CruiseConfig, time_scale: float = 1.0) -> Pace:
    """Read the vehicle's limits, ask for ``cfg.speed_mps`` (if given) and return the pace to fly."""
    dialect = "px4" if vehicle.dialect.is_px4 else "ardupilot"
    p = PARAMS[dialect]
    timeout = max(1.0 / time_scale, 0.5)

    names = [p.cruise, p.accel, p.tilt, p.commit] + ([p.limit] if p.limit is not None else [])
    async with asyncio.TaskGroup() as tg:  # all at once: a parameter not answered costs its timeout once
        reads = [tg.create_task(read_param(vehicle, n, timeout)) for n in names]
    got = dict(zip(names, (r.result() for r in reads)))
    scaled = {n: (x * (p.scale if n in (p.cruise, p.accel, p.limit) else 1.0) if x is not None and x > 0 else None)
              for n, x in got.items()}
    cruise_read = scaled[p.cruise]
    limit_read = scaled[p.limit] if p.limit is not None else cruise_read
    accel_read = scaled[p.accel]
    accel = cfg.accel_mps2 or (accel_read if accel_read is not None else DEFAULT_ACCEL_MPS2)
    limit_name = p.limit or p.cruise
    limit = limit_read if limit_read is not None else (cruise_read or DEFAULT_SPEED_MPS)
    cruise = min(cruise_read, limit) if cruise_read is not None else min(DEFAULT_SPEED_MPS, limit)
    if cruise_read is None:
        source = f"no {p.cruise} answer: {cruise:g} m/s assumed"
    elif p.limit is None:
        source = f"{p.cruise} {cruise:g} m/s"
    else:
        capped = " (capped)" if cruise_read > limit else ""
        source = f"{p.cruise} {cruise_read:g} m/s{capped}, limit {limit_name} {limit:g} m/s"
    tilt_read, commit_read = scaled[p.tilt], scaled[p.commit]
    tilt_deg = tilt_read * p.tilt_scale if tilt_read is not None else p.tilt_default_deg
    lat = min(accel, GRAVITY_MPS2 * math.tan(math.radians(min(tilt_deg, 80.0))))
    commit = commit_read if commit_read is not None else p.commit_default
    commit_s = 1.0 / commit if dialect == "px4" else commit
    tilt_rad = math.radians(min(tilt_deg, 80.0))
    if cfg.speed_mps is None:
        return Pace(cruise, limit, accel, source, lat, commit_s, tilt_rad, p.stop_lag_s)
    speed = cfg.speed_mps
    try:
        await vehicle.command(mav2.MAV_CMD_DO_CHANGE_SPEED, 1.0, speed, -1.0, 0.0)
        accepted = True
    except (CommandRejected, CommandTimeout) as exc:
        log.warning("DO_CHANGE_SPEED %.1f m/s: %s", speed, exc)
        accepted = False
    if speed > limit and not (accepted and dialect == "ardupilot"):
        log.warning("--speed %.1f m/s is above the vehicle's %s: flying at %.1f m/s", speed, source, limit)
        return Pace(limit, limit, accel, f"--speed {speed:g} m/s capped by {limit_name} {limit:g} m/s ({source})", lat,
                    commit_s, tilt_rad, p.stop_lag_s)
    if speed > limit:
        limit = speed  # ArduPilot's guided speed was raised by the command
    return Pace(speed, limit, accel, f"--speed {speed:g} m/s (DO_CHANGE_SPEED {'accepted' if accepted else 'refused'}; {source})",
                lat, commit_s, tilt_rad, p.stop_lag_s)
