"""Collision truth: the TRUE position entering an unmapped obstacle, counted like a fence breach.

Edge-triggered per obstacle (sim/world/fences.py's FenceMonitor counts breaches the same way): an entry
counts once, staying inside counts nothing more, leaving and re-entering counts again. The vehicle
is a point and the obstacles are prisms of unlimited height, so a collision is counted on the
ground too (a home inside an obstacle is a collision at boot). The vehicle flies on — the count
is the truth a test or `beeline demo` reads (`MockVehicle.collision_count`, the truth log's
`{"event": "collision", ...}` records).
"""

from __future__ import annotations

from dataclasses import dataclass

from .obstacles import ObstacleField


@dataclass(frozen=True, slots=True)
class Collision:
    """One entry of the true position into an obstacle."""

    time_s: float
    north_m: float
    east_m: float
    obstacle: str


class CollisionMonitor:
    """Edge-triggered collision counting against the true position."""

    def __init__(self, field: ObstacleField):
        self.field = field
        self.collision_count = 0
        self.last_collision_time_s: float | None = None
        self._inside: set[int] = set()

    @property
    def in_collision(self) -> bool:
        return bool(self._inside)

    def update(self, t_s: float, north_m: float, east_m: float) -> list[Collision]:
        """Check the true position; returns the new collisions (one per obstacle entered)."""
        if not len(self.field):
            return []
        inside = set(self.field.containing(north_m, east_m))
        events = [Collision(t_s, north_m, east_m, self.field.obstacles[i].name) for i in sorted(inside - self._inside)]
        self._inside = inside
        if events:
            self.collision_count += len(events)
            self.last_collision_time_s = t_s
        return events
