"""Plausibility limits for targets the mock vehicle is told to fly to (issue 9).

A real autopilot refuses a guided target it cannot reach (ArduPilot's GUIDED rejects positions
it cannot convert, PX4 ignores invalid setpoints); the mock refuses non-finite values and targets
no multicopter mission needs: farther than MAX_TARGET_DISTANCE_M (100 km) from the EKF origin,
higher than MAX_TARGET_ALT_M (10 km) above it or deeper than MAX_TARGET_DEPTH_M (1 km) below it,
or faster than MAX_TARGET_SPEED_MPS (100 m/s). Pure functions; the vehicle counts the refusals.
"""

from __future__ import annotations

import math

MAX_TARGET_DISTANCE_M = 100_000.0
MAX_TARGET_ALT_M = 10_000.0
MAX_TARGET_DEPTH_M = 1_000.0
MAX_TARGET_SPEED_MPS = 100.0


def position_problem(north_m: float, east_m: float, down_m: float) -> str | None:
    """Why a local NED position target (origin = home) is refused, None if it is plausible."""
    if not all(math.isfinite(v) for v in (north_m, east_m, down_m)):
        return "non-finite position target"
    if math.hypot(north_m, east_m) > MAX_TARGET_DISTANCE_M:
        return f"target more than {MAX_TARGET_DISTANCE_M / 1000:.0f} km from home"
    if -down_m > MAX_TARGET_ALT_M or down_m > MAX_TARGET_DEPTH_M:
        return "target altitude out of range"
    return None


def velocity_problem(vn: float, ve: float, vd: float) -> str | None:
    """Why a velocity target is refused, None if it is plausible."""
    if not all(math.isfinite(v) for v in (vn, ve, vd)):
        return "non-finite velocity target"
    if math.sqrt(vn * vn + ve * ve + vd * vd) > MAX_TARGET_SPEED_MPS:
        return f"velocity target above {MAX_TARGET_SPEED_MPS:.0f} m/s"
    return None


def latlon_problem(lat_deg: float, lon_deg: float) -> str | None:
    """Why a geodetic target is refused before it is converted, None if it is plausible."""
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        return "non-finite latitude/longitude"
    if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
        return "latitude/longitude out of range"
    return None
