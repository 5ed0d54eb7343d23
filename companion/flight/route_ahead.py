"""The route ahead of a continuous flight: the planner's steps, planned one after another from the
end of the previous one while the vehicle flies, as a polyline with arc length.

Points are planning-frame metres (north, east). The vehicle's progress ``s`` (m along the
polyline) only moves forward: :meth:`RouteAhead.project` searches the segments from the current
one on, so a route that folds back near itself never snaps the vehicle back to an earlier pass.
"""

from __future__ import annotations

import numpy as np


class RouteAhead:
    """A polyline that grows at its end (:meth:`append`) and is flown from its start."""

    def __init__(self, start_ne: np.ndarray) -> None:
        self._pts: list[np.ndarray] = [np.asarray(start_ne, dtype=float).reshape(2).copy()]
        self._cum: list[float] = [0.0]
        self._seg = 0           # the segment the vehicle was last projected on
        self.s = 0.0            # the vehicle's progress (m), never decreasing
        #: the last point is the leg's goal: nothing more to plan
        self.reaches_goal = False
        #: the planner found no clear step from the last point: the vehicle stops there
        self.blocked = False

    @property
    def end(self) -> np.ndarray:
        return self._pts[-1]

    @property
    def before_end(self) -> np.ndarray | None:
        """The point before the end (the planner's ``previous``), None for a route of one point."""
        return self._pts[-2] if len(self._pts) > 1 else None

    @property
    def length_m(self) -> float:
        return self._cum[-1]

    @property
    def points(self) -> np.ndarray:
        return np.vstack(self._pts)

    def ahead_m(self) -> float:
        """Route left in front of the vehicle (m)."""
        return self._cum[-1] - self.s

    def append(self, p_ne: np.ndarray) -> None:
        p = np.asarray(p_ne, dtype=float).reshape(2).copy()
        self._cum.append(self._cum[-1] + float(np.hypot(*(p - self._pts[-1]))))
        self._pts.append(p)

    def project(self, p_ne: np.ndarray, window_m: float = 15.0) -> float:
        """Move the progress to the nearest point of the route to ``p_ne`` among the segments from
        the current one to ``window_m`` beyond the progress; returns the new progress (m)."""
        p = np.asarray(p_ne, dtype=float).reshape(2)
        best_d, best_s, best_i = np.inf, self.s, self._seg
        i = self._seg
        while i < len(self._pts) - 1 and self._cum[i] <= self.s + window_m:
            a, b = self._pts[i], self._pts[i + 1]
            ab = b - a
            L2 = float(ab @ ab)
            t = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / L2))
            d = float(np.hypot(*(a + t * ab - p)))
            s = self._cum[i] + t * (self._cum[i + 1] - self._cum[i])
            if d < best_d - 1e-9 and s >= self.s:
                best_d, best_s, best_i = d, s, i
            i += 1
        self.s, self._seg = max(self.s, best_s), best_i
        return self.s

    def off_route_m(self, p_ne: np.ndarray) -> float:
        """How far (m) ``p_ne`` is from the route's point at the progress ``s`` (on the segment the
        vehicle was last projected on: no search, no copy of the route)."""
        p = np.asarray(p_ne, dtype=float).reshape(2)
        if len(self._pts) == 1:
            return float(np.hypot(*(self._pts[0] - p)))
        i = self._seg
        a, b = self._pts[i], self._pts[i + 1]
        length = self._cum[i + 1] - self._cum[i]
        t = 0.0 if length <= 0.0 else min(1.0, max(0.0, (self.s - self._cum[i]) / length))
        return float(np.hypot(*(a + t * (b - a) - p)))

    def points_at(self, s_m: np.ndarray) -> np.ndarray:
        """(K, 2) points at the arc lengths ``s_m`` (K,), clamped to the route."""
        cum = np.asarray(self._cum)
        pts = self.points
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, cum[-1])
        if len(pts) == 1:
            return np.repeat(pts, len(s), axis=0)
        return np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
