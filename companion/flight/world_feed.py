"""What a flight's plan loop asks of an outside source of moving obstacles (a fleet's other
vehicles, ADS-B traffic): the protocol :class:`~companion.flight.plan_loop.PlanLoop` calls, so
the flight layer knows nothing of who implements it (companion/fleet/feed.py does).

The loop calls :meth:`WorldFeed.refresh` right before every planning step and again right
before a target is streamed, with no ``await`` between that re-check and :meth:`commit`: in one
event loop, every member's check-and-publish is atomic, so two members never stream targets
that were each checked only against the other's old one.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from companion.geo.obstacles import ObstacleSet
from companion.world import World


class WorldFeed(Protocol):
    def start_leg(self, goal_ne: np.ndarray, fences: ObstacleSet, bounds: Any) -> None:
        """A leg to ``goal_ne`` (2,) begins (``fences``: the inflated fence layer)."""

    def refresh(self, world: World, now_s: float) -> bool:
        """Bring the feed's obstacles in ``world`` up to date; True when it changed."""

    def give_way(self, world: World, current_ne: np.ndarray) -> np.ndarray | None:
        """A target to move to, out of a moving obstacle that holds the vehicle (checked by the
        loop like every target), or None."""

    @property
    def inside(self) -> tuple[str, ...]:
        """The moving obstacles that hold the vehicle now."""

    def admits(self, current_ne: np.ndarray, target_ne: np.ndarray) -> bool:
        """Whether ``target_ne`` may be streamed from ``current_ne``, given every target the
        vehicle may still be flying to (checked right before streaming, like the step)."""

    def commit(self, current_ne: np.ndarray, target_ne: np.ndarray) -> None:
        """``target_ne`` has just been streamed."""

    def waiting(self, current_ne: np.ndarray, now_s: float) -> str | None:
        """Why the vehicle waits for others (the stuck rule is paused), or None."""

    def ended(self) -> None:
        """The flight is over."""
