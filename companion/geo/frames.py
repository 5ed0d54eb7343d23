"""WGS84 <-> local NED conversion on a tangent plane at an origin (pymap3d does the maths).

The local frame is MAVLink's LOCAL_NED: x north, y east, z down, metres from the origin.
Planning is 2-D, so arrays of positions are (N, 2) ``[north_m, east_m]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from companion.errors import ConfigError


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """A local NED tangent plane anchored at ``(lat_deg, lon_deg, alt_m)`` (WGS84, alt AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ConfigError(f"origin {name} must be finite, got {v!r}")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ConfigError(f"origin latitude {self.lat_deg} outside [-90, 90]")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ConfigError(f"origin longitude {self.lon_deg} outside [-180, 180]")

    def to_local(self, lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: float | np.ndarray | None = None) -> np.ndarray:
        """Geodetic degrees (K,) -> local (K, 2) ``[north_m, east_m]``."""
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        alt = self.alt_m if alt_m is None else alt_m
        n, e, _ = pymap3d.geodetic2ned(lat, lon, alt, self.lat_deg, self.lon_deg, self.alt_m)
        return np.stack([np.asarray(n, dtype=float).reshape(lat.shape), np.asarray(e, dtype=float).reshape(lat.shape)], axis=-1)

    def to_geodetic(self, ne: np.ndarray, down_m: float | np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Local (K, 2) ``[north_m, east_m]`` -> (lat_deg (K,), lon_deg (K,)).

        With ``down_m`` None the points are taken at the origin's altitude, the exact inverse of
        :meth:`to_local` (the tangent plane itself rises above the ellipsoid, ~1 m at 45 km, so
        two fixed-point steps on the down component find the surface point)."""
        ne = np.asarray(ne, dtype=float)
        n, e = ne[..., 0], ne[..., 1]
        o = (self.lat_deg, self.lon_deg, self.alt_m)
        if down_m is not None:
            lat, lon, _ = pymap3d.ned2geodetic(n, e, down_m, *o)
            return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
        lat, lon, _ = pymap3d.ned2geodetic(n, e, 0.0, *o)
        for _ in range(2):
            _, _, down = pymap3d.geodetic2ned(lat, lon, self.alt_m, *o)
            lat, lon, _ = pymap3d.ned2geodetic(n, e, down, *o)
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)

    def reproject(self, ne: np.ndarray, other: "LocalFrame") -> np.ndarray:
        """Points (K, 2) in this frame -> the same places in ``other``'s frame."""
        if other == self:
            return np.asarray(ne, dtype=float).copy()
        lat, lon = self.to_geodetic(ne)
        return other.to_local(lat, lon)
