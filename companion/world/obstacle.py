"""One obstacle of the world model: an id, a raw shape, where it came from, when it was seen
and when it stops being believed."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from companion.errors import ConfigError
from companion.world.shape import Shape

#: Where an obstacle comes from: the fences uploaded before flight, a sensor on board (lidar),
#: ADS-B traffic, or another vehicle of the fleet.
Source = Literal["fence", "sensor", "traffic", "fleet"]
SOURCES: tuple[str, ...] = ("fence", "sensor", "traffic", "fleet")
#: Ids of obstacles that move (another vehicle of the fleet, ADS-B traffic): constraints of the
#: next step, never part of the route to the goal (companion/planning/memory.py).
MOVING_ID_PREFIXES: tuple[str, ...] = ("fleet:", "traffic:")


def is_moving_id(obstacle_id: str) -> bool:
    """True for the id of a moving obstacle (see :data:`MOVING_ID_PREFIXES`)."""
    return obstacle_id.startswith(MOVING_ID_PREFIXES)


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A dynamic exclusion obstacle. ``stamp_s`` is when it was observed and ``expires_s`` when
    it is dropped (seconds on the caller's clock, ``inf``: never); an obstacle sent again under
    the same ``id`` replaces the old one (a track that moved)."""

    id: str
    shape: Shape
    source: Source = "sensor"
    stamp_s: float = 0.0
    expires_s: float = math.inf

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id or self.id.startswith("fence:"):
            raise ConfigError(f"obstacle id must be a non-empty string not starting with 'fence:', got {self.id!r}")
        if self.source not in SOURCES:
            raise ConfigError(f"obstacle source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        if not (math.isfinite(self.stamp_s) and not math.isnan(self.expires_s) and self.expires_s >= self.stamp_s):
            raise ConfigError(f"obstacle {self.id!r}: need a finite stamp and expiry >= stamp, got {self.stamp_s!r}, {self.expires_s!r}")

    def expired(self, now_s: float) -> bool:
        """True once ``now_s`` has reached the expiry."""
        return now_s >= self.expires_s

    @property
    def digest(self) -> str:
        """Content hash of the shape: a replaced obstacle with another shape has another digest."""
        return self.shape.digest
