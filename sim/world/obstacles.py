"""Unmapped physical obstacles: what the vehicle can fly into although no fence file holds it.

Geometry is in the vehicle's local frame (x = north_m, y = east_m from home), as shapely polygons
(obstacles are prisms of unlimited height: the ground is flat and the sensor horizontal). Sources:

- `VehicleConfig.unmapped`: each shape a rectangle (xmin, ymin, xmax, ymax) or a tuple of (x, y)
  polygon vertices, in metres relative to home;
- `VehicleConfig.obstacles_path` (`--obstacles FILE`): a GeoJSON FeatureCollection of Polygon
  features (and Points with `radius_m`) in lon/lat, read by sim/world/fences.py's reader (the exclusion
  role is implied; an `inclusion` feature is refused), or a local scenario JSON whose `unmapped`
  key lists rectangles / polygons in the scenario frame (through its `origin` when it has one,
  else relative to home).

`ObstacleField` holds them with the edges as one (K, 4) array for the vectorised ray caster
(`cast`: every ray against every nearby edge at once, numpy) and answers point containment for the
collision truth (sim/world/collisions.py). Deliberately independent of `companion`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from .fences import FenceError, Origin, from_geojson

_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class Obstacle:
    """One unmapped obstacle: a name and a valid polygon (local NED metres relative to home)."""

    name: str
    polygon: Polygon


def _num(v: object, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise FenceError(f"{what}: not a finite number ({v!r})")
    return float(v)


def _polygon(points: Sequence[tuple[float, float]], what: str) -> Polygon:
    if len(points) > 1 and tuple(points[0]) == tuple(points[-1]):
        points = points[:-1]
    if len(points) < 3:
        raise FenceError(f"{what}: a polygon needs at least 3 vertices")
    poly = Polygon(points)
    if not poly.is_valid or poly.area <= 0:
        raise FenceError(f"{what}: polygon is self-intersecting or degenerate")
    return poly


def shape_from_entry(entry: Any, what: str, conv: Any = None) -> Polygon:
    """One shape: [xmin, ymin, xmax, ymax], {"polygon": [[x, y], ...]} or [[x, y], ...] (x north, y east).
    `conv(n, e) -> (n, e)` maps the entry's frame to the vehicle's (identity when None)."""
    c = conv or (lambda n, e: (n, e))
    if isinstance(entry, dict):
        if "polygon" not in entry:
            raise FenceError(f"{what}: expected a rectangle, a polygon or {{'polygon': [...]}}")
        entry = entry["polygon"]
    if not isinstance(entry, (list, tuple)) or not entry:
        raise FenceError(f"{what}: expected a rectangle [xmin, ymin, xmax, ymax] or a list of [x, y]")
    if all(not isinstance(x, (list, tuple)) for x in entry):
        if len(entry) != 4:
            raise FenceError(f"{what}: a rectangle is [xmin, ymin, xmax, ymax], got {len(entry)} numbers")
        xmin, ymin, xmax, ymax = (_num(x, what) for x in entry)
        if not (xmax > xmin and ymax > ymin):
            raise FenceError(f"{what}: degenerate rectangle {list(entry)}")
        pts = [c(xmin, ymin), c(xmax, ymin), c(xmax, ymax), c(xmin, ymax)]
        return _polygon(pts, what)
    pts = []
    for p in entry:
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise FenceError(f"{what}: a vertex is [x, y], got {p!r}")
        pts.append(c(_num(p[0], what), _num(p[1], what)))
    return _polygon(pts, what)


def normalised_shape(entry: Any) -> tuple:
    """A hashable form of one shape entry: (xmin, ymin, xmax, ymax) or ((x, y), ...) as floats."""
    if isinstance(entry, dict):
        entry = entry.get("polygon", ())
    if all(not isinstance(x, (list, tuple)) for x in entry):
        return tuple(float(x) for x in entry)
    return tuple((float(p[0]), float(p[1])) for p in entry)


def obstacles_from_shapes(shapes: Iterable[Any], prefix: str = "unmapped") -> list[Obstacle]:
    """`VehicleConfig.unmapped` entries as obstacles (FenceError names the bad entry)."""
    return [Obstacle(f"{prefix} {i}", shape_from_entry(s, f"{prefix}[{i}]")) for i, s in enumerate(shapes)]


def load_obstacle_file(path: str | Path, origin: Origin) -> list[Obstacle]:
    """The unmapped obstacles of a GeoJSON FeatureCollection or a scenario JSON's `unmapped`. Raises FenceError."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as exc:
        raise FenceError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise FenceError(f"{path}: not a text file (not UTF-8)") from None
    except json.JSONDecodeError as exc:
        raise FenceError(f"{path}: malformed JSON ({exc.msg} at line {exc.lineno})") from None
    try:
        if not isinstance(data, dict):
            raise FenceError("expected a JSON object")
        if data.get("type") == "FeatureCollection":
            out = []
            for i, z in enumerate(from_geojson(data, origin)):
                if z.inclusion:
                    raise FenceError(f"feature {z.name!r}: an unmapped obstacle cannot be an inclusion zone")
                out.append(Obstacle(z.name or f"feature {i}", z.shape))
            return out
        if "unmapped" in data:
            return _from_scenario(data, origin)
        raise FenceError("expected a GeoJSON FeatureCollection or a scenario JSON with an 'unmapped' key")
    except FenceError as exc:
        msg = str(exc)
        raise FenceError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FenceError(f"{path}: invalid obstacle data ({exc})") from None


def _from_scenario(data: dict, origin: Origin) -> list[Obstacle]:
    entries = data["unmapped"]
    if not isinstance(entries, list):
        raise FenceError("'unmapped' must be a list of rectangles / polygons")
    conv = None
    if data.get("origin") is not None:
        lat, lon, alt = (list(data["origin"]) + [origin.alt_m])[:3]
        src = Origin(_num(lat, "origin lat"), _num(lon, "origin lon"), _num(alt, "origin alt"))
        if src != origin:
            conv = lambda n, e: origin.to_ne(*src.to_latlon(n, e))  # noqa: E731
    return [Obstacle(f"unmapped {i}", shape_from_entry(s, f"unmapped[{i}]", conv)) for i, s in enumerate(entries)]


def _edges(poly: Polygon) -> np.ndarray:
    rings = [poly.exterior, *poly.interiors]
    out = []
    for r in rings:
        c = np.asarray(r.coords, dtype=float)
        out.append(np.hstack([c[:-1], c[1:]]))
    return np.vstack(out)


class ObstacleField:
    """The vehicle's unmapped obstacles: containment and a vectorised ray caster over their edges."""

    def __init__(self, obstacles: Iterable[Obstacle] = ()):
        self.obstacles = tuple(obstacles)
        self._polys = np.array([o.polygon for o in self.obstacles], dtype=object)
        self._bounds = (np.array([o.polygon.bounds for o in self.obstacles], dtype=float)
                        if self.obstacles else np.zeros((0, 4)))
        self.edges = (np.vstack([_edges(o.polygon) for o in self.obstacles]) if self.obstacles
                      else np.zeros((0, 4)))
        e = self.edges
        self._edge_lo = np.minimum(e[:, 0:2], e[:, 2:4])
        self._edge_hi = np.maximum(e[:, 0:2], e[:, 2:4])

    def __len__(self) -> int:
        return len(self.obstacles)

    @property
    def edge_count(self) -> int:
        return int(self.edges.shape[0])

    def containing(self, north_m: float, east_m: float) -> list[int]:
        """Indices of the obstacles that contain the point (the boundary counts as inside)."""
        if not self.obstacles:
            return []
        b = self._bounds
        cand = np.flatnonzero((b[:, 0] <= north_m) & (north_m <= b[:, 2]) & (b[:, 1] <= east_m) & (east_m <= b[:, 3]))
        if cand.size == 0:
            return []
        hit = shapely.intersects_xy(self._polys[cand], north_m, east_m)
        return [int(i) for i in cand[np.asarray(hit, dtype=bool)]]

    def edges_near(self, north_m: float, east_m: float, range_m: float) -> np.ndarray:
        """The edges whose bounding box meets the square of half-side `range_m` around the point."""
        p = np.array([north_m, east_m])
        keep = np.all(self._edge_lo <= p + range_m, axis=1) & np.all(self._edge_hi >= p - range_m, axis=1)
        return self.edges[keep]

    def cast(self, north_m: float, east_m: float, bearings_rad: np.ndarray, range_m: float) -> np.ndarray:
        """Distance (m) along each bearing (rad, clockwise from north) to the first obstacle edge, inf
        when none lies within `range_m`. Rays (R,) against edges (K,) as one (R, K) broadcast."""
        th = np.asarray(bearings_rad, dtype=float).reshape(-1)
        out = np.full(th.shape, np.inf)
        e = self.edges_near(north_m, east_m, range_m)
        if e.shape[0] == 0 or th.size == 0:
            return out
        dx, dy = np.cos(th)[:, None], np.sin(th)[:, None]          # ray directions (R, 1)
        ax, ay = e[:, 0] - north_m, e[:, 1] - east_m                  # edge start relative to the origin (K,)
        ex, ey = e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]                 # edge vectors (K,)
        den = dx * ey - dy * ex                                       # cross(d, e) (R, K)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = (ax * ey - ay * ex) / den                             # along the ray
            s = (ax * dy - ay * dx) / den                             # along the edge
        ok = (np.abs(den) > _EPS) & (t >= 0.0) & (s >= -_EPS) & (s <= 1.0 + _EPS)
        t = np.where(ok, t, np.inf)
        best = t.min(axis=1)
        return np.where(best <= range_m, best, np.inf)


def field_for(unmapped: Iterable[Any], path: str | Path | None, origin: Origin) -> ObstacleField:
    """The vehicle's obstacles: `VehicleConfig.unmapped` then the `obstacles_path` file's (FenceError)."""
    obstacles = obstacles_from_shapes(unmapped)
    if path is not None:
        obstacles += load_obstacle_file(path, origin)
    return ObstacleField(obstacles)
