"""Which exclusion zones a planned path crosses: the experiments' "runs crossing a wall" count.

The ``paper`` profile checks candidate points only (eq. 6), not the segment from the current
position, so with a 10 m region it can place its next point beyond a wall thinner than its
reach (5 m along an axis): its path then *steps over* the wall. This module counts that, by
shapely on the fence set's own zones (the oracle, independent of the planner's
``ObstacleSet``):

* a segment **crosses** a zone when it meets the zone's interior (DE-9IM ``T********``): a
  segment that only runs along a face or touches a corner does not cross; a zero-length
  segment (the agent did not move) crosses when its point lies strictly inside;
* a segment **breaches** a zone inflated by ``margin_m`` when it crosses it or passes nearer
  than ``margin_m`` to it (the exact inflated check: distance to the raw zone less than the
  margin; with margin 0 breaching is crossing).

:class:`CrossingTally` gathers the runs of an experiment (each a ``RunResult``: ``row``,
``run``, ``success``, ``path``) as they finish, in any order, and answers per row.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely

from companion.geo.fences import FenceSet

#: Distances below the margin by less than this (metres) are float noise, not a breach.
DISTANCE_TOL_M = 1e-6


@dataclass(frozen=True, eq=False)
class ZoneCrossings:
    """The exclusion zones of a fence set as shapely geometries ``zones`` (Z,), their indices
    in ``FenceSet.zones`` (``zone_index``, (Z,)), and the margin (metres) of the inflated check."""

    zones: np.ndarray
    zone_index: tuple[int, ...]
    margin_m: float = 0.0

    def __post_init__(self) -> None:
        if not np.isfinite(self.margin_m) or self.margin_m < 0:
            raise ValueError(f"margin_m must be finite and >= 0, got {self.margin_m}")

    @classmethod
    def from_fences(cls, fences: FenceSet, margin_m: float = 0.0) -> "ZoneCrossings":
        idx = tuple(i for i, z in enumerate(fences.zones) if z.role == "exclusion")
        geoms = np.array([fences.zones[i].to_shapely() for i in idx], dtype=object)
        shapely.prepare(geoms)
        return cls(geoms, idx, float(margin_m))

    def _segments(self, path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        a, b = p[:-1], p[1:]
        still = np.all(a == b, axis=1)
        return a, b, still

    def crossed(self, path: np.ndarray) -> np.ndarray:
        """(Z,) bool: the zones whose interior a segment of ``path`` (K, 2) north/east metres enters."""
        out = np.zeros(len(self.zones), dtype=bool)
        if len(self.zones) == 0:
            return out
        a, b, still = self._segments(path)
        if (~still).any():
            lines = shapely.linestrings(np.stack([a[~still], b[~still]], axis=1))
            out |= shapely.relate_pattern(lines[:, None], self.zones[None, :], "T********").any(axis=0)
        if still.any():
            pts = shapely.points(a[still])
            out |= shapely.contains_properly(self.zones[None, :], pts[:, None]).any(axis=0)
        return out

    def breached(self, path: np.ndarray) -> np.ndarray:
        """(Z,) bool: the zones, inflated by ``margin_m``, that a segment of ``path`` (K, 2) enters."""
        out = self.crossed(path)
        if self.margin_m == 0 or len(self.zones) == 0:
            return out
        a, b, still = self._segments(path)
        if len(a) == 0:
            return out
        segs = np.empty(len(a), dtype=object)
        segs[~still] = shapely.linestrings(np.stack([a[~still], b[~still]], axis=1))
        segs[still] = shapely.points(a[still])
        near = shapely.distance(segs[:, None], self.zones[None, :]) < self.margin_m - DISTANCE_TOL_M
        return out | near.any(axis=0)


@dataclass
class _RowTally:
    crossed: set[int] = field(default_factory=set)
    crossed_arrived: set[int] = field(default_factory=set)
    breached: set[int] = field(default_factory=set)
    by_zone: dict[int, set[int]] = field(default_factory=dict)


class CrossingTally:
    """Runs of an experiment that cross (or breach) a zone, per row. ``add`` each finished run
    (any order, from the one thread that gathers results); a run added twice counts once."""

    def __init__(self, check: ZoneCrossings, rows: int) -> None:
        self.check = check
        self._rows = [_RowTally() for _ in range(rows)]

    def add(self, result) -> None:
        """Record one run: ``result.row``, ``result.run``, ``result.success``, ``result.path`` (K, 2)."""
        t = self._rows[result.row]
        crossed = self.check.crossed(result.path)
        if crossed.any():
            t.crossed.add(result.run)
            if result.success:
                t.crossed_arrived.add(result.run)
            for j in np.flatnonzero(crossed):
                t.by_zone.setdefault(self.check.zone_index[j], set()).add(result.run)
        if crossed.any() or (self.check.margin_m > 0 and self.check.breached(result.path).any()):
            t.breached.add(result.run)

    def runs_crossing(self, row: int) -> int:
        """Runs of ``row`` whose path crosses a raw zone's interior."""
        return len(self._rows[row].crossed)

    def arrived_crossing(self, row: int) -> int:
        """Runs of ``row`` that reached the goal and whose path crosses a raw zone."""
        return len(self._rows[row].crossed_arrived)

    def runs_breaching(self, row: int) -> int:
        """Runs of ``row`` whose path enters a zone inflated by the margin (= crossing at margin 0)."""
        return len(self._rows[row].breached)

    def by_zone(self) -> dict[int, int]:
        """Zone index (in ``FenceSet.zones``) -> runs (over all rows) whose path crosses it."""
        out: dict[int, int] = {}
        for t in self._rows:
            for z, runs in t.by_zone.items():
                out[z] = out.get(z, 0) + len(runs)
        return dict(sorted(out.items()))
