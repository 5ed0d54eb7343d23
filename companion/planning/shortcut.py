"""Shortcutting an offline path: drop the waypoints whose removal keeps every straight segment
clear of the inflated obstacles (greedy: from each kept point, jump to the farthest later
point it sees). Used by `beeline plan` so mission files have few waypoints.

Over more than :data:`INDEXED_MIN_ZONES` zones the segments are tested by the spatial index
(planning/visibility_index.py ``ZoneIndex``: the same exact tests, only against the zones near
each segment) — the whole-set test costs segments × zones (15 s for a 63-point route over 10 000
rectangles). Below, the path is exactly what it always was."""

from __future__ import annotations

import numpy as np

from companion.geo.obstacles import ObstacleSet

INDEXED_MIN_ZONES = 1000


def shortcut(path: np.ndarray, obstacles: ObstacleSet) -> np.ndarray:
    """A path (K', 2) with K' <= K through a subset of ``path`` (K, 2)'s points, same ends.

    Every new segment passes :meth:`ObstacleSet.segments_clear`; where no later point is
    visible the original next point is kept, so the result is never less safe than the input."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) <= 2:
        return path.copy()
    clear = obstacles.segments_clear
    if obstacles.count > INDEXED_MIN_ZONES:
        from companion.planning.zone_index import ZoneIndex

        clear = ZoneIndex(obstacles).clear
    keep = [0]
    i = 0
    last = len(path) - 1
    while i < last:
        later = path[i + 1:]
        ok = clear(path[i], later)
        seen = np.flatnonzero(ok)
        j = i + 1 + int(seen[-1]) if len(seen) else i + 1
        keep.append(j)
        i = j
    return path[keep].copy()
