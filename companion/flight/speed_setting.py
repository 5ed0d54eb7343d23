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
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.cruise import CruiseConfig, Pace
from companion.flight.errors import CommandRejected, CommandTimeout
from companion.mavlink.errors import LinkTimeout

log = logging.getLogger("companion.flight.mission")

@dataclass(frozen=True, slots=True)
class SpeedParams:
    """One dialect's speed parameters: the cruise setting, the limit (None: the cruise setting is
    the limit too), the acceleration, and the scale of their units to m/s (m/s²)."""

    cruise: str
    limit: str | None
    accel: str
    scale: float


PARAMS = {"ardupilot": SpeedParams("WPNAV_SPEED", None, "WPNAV_ACCEL", 0.01),
          "px4": SpeedParams("MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "MPC_ACC_HOR", 1.0)}
DEFAULT_SPEED_MPS = 5.0
DEFAULT_ACCEL_MPS2 = 2.5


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

    async def read(name: str) -> float | None:
        raw = await read_param(vehicle, name, timeout)
        return raw * p.scale if raw is not None and raw > 0 else None

    cruise_read = await read(p.cruise)
    limit_read = await read(p.limit) if p.limit is not None else cruise_read
    accel_read = await read(p.accel)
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
    if cfg.speed_mps is None:
        return Pace(cruise, limit, accel, source)
    speed = cfg.speed_mps
    try:
        await vehicle.command(mav2.MAV_CMD_DO_CHANGE_SPEED, 1.0, speed, -1.0, 0.0)
        accepted = True
    except (CommandRejected, CommandTimeout) as exc:
        log.warning("DO_CHANGE_SPEED %.1f m/s: %s", speed, exc)
        accepted = False
    if speed > limit and not (accepted and dialect == "ardupilot"):
        log.warning("--speed %.1f m/s is above the vehicle's %s: flying at %.1f m/s", speed, source, limit)
        return Pace(limit, limit, accel, f"--speed {speed:g} m/s capped by {limit_name} {limit:g} m/s ({source})")
    if speed > limit:
        limit = speed  # ArduPilot's guided speed was raised by the command
    return Pace(speed, limit, accel, f"--speed {speed:g} m/s (DO_CHANGE_SPEED {'accepted' if accepted else 'refused'}; {source})")
