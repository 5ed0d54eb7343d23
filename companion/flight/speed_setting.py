"""The flight's cruise speed: read the vehicle's own speed and acceleration parameters, ask for
``--speed`` with MAV_CMD_DO_CHANGE_SPEED, and settle on the :class:`~companion.flight.cruise.Pace`.

ArduCopter: WPNAV_SPEED and WPNAV_ACCEL (cm/s, cm/s²) are its GUIDED limits; DO_CHANGE_SPEED
(param1 1 = ground speed, param2 m/s) changes the guided speed until the mode is entered again.
PX4: MPC_XY_VEL_MAX and MPC_ACC_HOR (m/s, m/s²) bound OFFBOARD; DO_CHANGE_SPEED is a mission
(navigator) setting there. The companion therefore does not rely on it: the carrot's lead
(companion/flight/cruise.py) sets the pace on both, and the command only lifts ArduPilot's own
limit when ``--speed`` is above WPNAV_SPEED. A speed above the vehicle's limit that the vehicle
does not accept is flown at the limit, and the summary says so.
"""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.cruise import CruiseConfig, Pace
from companion.flight.errors import CommandRejected, CommandTimeout
from companion.mavlink.errors import LinkTimeout

log = logging.getLogger("companion.flight.mission")

#: (speed param, its scale to m/s, acceleration param, its scale to m/s²) per dialect
PARAMS = {"ardupilot": ("WPNAV_SPEED", 0.01, "WPNAV_ACCEL", 0.01),
          "px4": ("MPC_XY_VEL_MAX", 1.0, "MPC_ACC_HOR", 1.0)}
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
    sp_name, sp_scale, acc_name, acc_scale = PARAMS[dialect]
    timeout = max(1.0 / time_scale, 0.5)
    raw_speed = await read_param(vehicle, sp_name, timeout)
    raw_accel = await read_param(vehicle, acc_name, timeout)
    limit = raw_speed * sp_scale if raw_speed is not None and raw_speed > 0 else DEFAULT_SPEED_MPS
    accel = cfg.accel_mps2 or (raw_accel * acc_scale if raw_accel is not None and raw_accel > 0 else DEFAULT_ACCEL_MPS2)
    source = f"{sp_name} {limit:g} m/s" if raw_speed is not None else f"no {sp_name} answer: {DEFAULT_SPEED_MPS:g} m/s assumed"
    if cfg.speed_mps is None:
        return Pace(limit, limit, accel, source)
    speed = cfg.speed_mps
    try:
        await vehicle.command(mav2.MAV_CMD_DO_CHANGE_SPEED, 1.0, speed, -1.0, 0.0)
        accepted = True
    except (CommandRejected, CommandTimeout) as exc:
        log.warning("DO_CHANGE_SPEED %.1f m/s: %s", speed, exc)
        accepted = False
    if speed > limit and not (accepted and dialect == "ardupilot"):
        log.warning("--speed %.1f m/s is above the vehicle's %s: flying at %.1f m/s", speed, source, limit)
        return Pace(limit, limit, accel, f"--speed {speed:g} m/s capped by {source}")
    if speed > limit:
        limit = speed  # ArduPilot's guided speed was raised by the command
    return Pace(speed, limit, accel, f"--speed {speed:g} m/s (DO_CHANGE_SPEED {'accepted' if accepted else 'refused'}; {source})")
