"""How far an autopilot's own local frame puts a point from where WGS-84 puts it.

The companion converts fences and goals to the vehicle's local NED with WGS-84 (pymap3d, the
tangent plane at the origin); the autopilot measures the same local NED its own way:

- ArduPilot's EKF (``Location::get_distance_NE``): latitude and longitude differences times
  LATLON_TO_M — a sphere of the equatorial radius, 6 378 137 m — and cos of the mean latitude;
- PX4 (``lib/geo`` ``MapProjection``): an azimuthal-equidistant projection on a 6 371 000 m sphere.

Near the origin each is a scale per axis away from the WGS-84 plane: the autopilot's metres per
WGS-84 metre are a/M north and a/N east (ArduPilot), R/M and R/N (PX4), with M and N the WGS-84
meridian and prime-vertical radii at the latitude. At 47.4° N that is ×1.0013 / ×0.9982
(ArduPilot) and ×1.0001 / ×0.9971 (PX4): 0.2–0.3 m at 100 m from the origin, 2–3 m at 1 km
(measured on ArduCopter and PX4 SITL: docs/benchmarks.md, "Real autopilots"). A flight keeps this
much more from every zone (companion/flight/standoff.py).
"""

from __future__ import annotations

import math
from typing import Final, Literal

import numpy as np

Model = Literal["ardupilot", "px4"]

WGS84_A_M: Final = 6_378_137.0
WGS84_F: Final = 1 / 298.257223563
#: What the per-axis scales leave out within 2 km of the origin (ArduPilot's mean latitude, the
#: projections' curvature), as a fraction of the distance (tested) ...
SECOND_ORDER: Final = 1e-4
#: ... and the tangent plane's departure from the parallels: a point d east on it lies
#: d² tan(lat) / 2R south of the origin's latitude, which ArduPilot counts as north metres.
POLAR_RADIUS_M: Final = 6_356_752.0
#: ArduPilot's LATLON_TO_M sphere (the equatorial radius) and PX4's CONSTANTS_RADIUS_OF_EARTH.
SPHERE_M: Final[dict[str, float]] = {"ardupilot": WGS84_A_M, "px4": 6_371_000.0}


def axis_scales(lat_deg: float, model: Model) -> tuple[float, float]:
    """The autopilot's local metres per WGS-84 metre, (north, east), near an origin at ``lat_deg``."""
    e2 = WGS84_F * (2 - WGS84_F)
    s2 = math.sin(math.radians(lat_deg)) ** 2
    meridian = WGS84_A_M * (1 - e2) / (1 - e2 * s2) ** 1.5
    prime_vertical = WGS84_A_M / math.sqrt(1 - e2 * s2)
    r = SPHERE_M[model]
    return r / meridian, r / prime_vertical


def frame_mismatch_m(points_ne: np.ndarray, lat_deg: float, model: Model) -> float:
    """The largest distance (m) between where WGS-84 and the autopilot put any of ``points_ne``
    (K, 2), local metres from an origin at ``lat_deg``; 0 for no points."""
    p = np.asarray(points_ne, dtype=float).reshape(-1, 2)
    if not len(p):
        return 0.0
    sn, se = axis_scales(lat_deg, model)
    first = np.hypot(p[:, 0] * (sn - 1.0), p[:, 1] * (se - 1.0))
    return float(np.max(first + second_order_m(np.hypot(p[:, 0], p[:, 1]), lat_deg)))


def second_order_m(dist_m: np.ndarray | float, lat_deg: float) -> np.ndarray | float:
    """A bound (m) on what :func:`axis_scales` leaves out at ``dist_m`` from an origin at ``lat_deg``."""
    d = np.asarray(dist_m, dtype=float)
    return SECOND_ORDER * d + d ** 2 * (1.0 + abs(math.tan(math.radians(lat_deg)))) / (2 * POLAR_RADIUS_M)
