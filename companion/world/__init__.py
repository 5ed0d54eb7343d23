"""The world model (issue 11): fences plus dynamic obstacles, versioned, shipped as deltas."""

from companion.world.delta import WorldDelta
from companion.world.obstacle import MOVING_ID_PREFIXES, SOURCES, Obstacle, Source, is_moving_id
from companion.world.shape import Shape
from companion.world.world import World

__all__ = ["MOVING_ID_PREFIXES", "SOURCES", "Obstacle", "Shape", "Source", "World", "WorldDelta", "is_moving_id"]
