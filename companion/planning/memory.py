"""What an agent remembers along one path: the obstacles it has sensed and the regions it has
visited (the paper's conclusion 2).

- :class:`KnownObstacles` — with ``sensing="region"`` (the paper) an obstacle becomes known the
  first time its inflated shape intersects the sensing square, and stays known; with
  ``sensing="known"`` every fence is known from the start (geofences uploaded before flight).
  Knowledge is kept by obstacle key (``fence:<i>`` or a dynamic obstacle's id), so it survives
  a change of the world (companion/world/); a replaced obstacle stays known with its new shape.
- :class:`VisitMemory` — the `memory` profile's goal term: f1 plus a penalty for every
  remembered region a candidate lies in (node counting over the visited sensing squares), so
  a visited local minimum (a cup floor) rises each time the agent comes back, until leaving it
  is cheaper than staying.
"""

from __future__ import annotations

import numpy as np

from companion.geo.obstacles import ObstacleSet
from companion.world.obstacle import is_moving_id

Bounds = tuple[float, float, float, float]


class KnownObstacles:
    """The obstacles known so far, remembered by key (a fence index or a dynamic obstacle's id)
    so the knowledge survives changes of the world. :meth:`rebase` follows the world to a new
    version, :meth:`sense` learns what the region shows; both return True when the known set
    changed (then the goal term is updated)."""

    def __init__(self, sensing: str) -> None:
        self.sensing = sensing
        self.obstacles = ObstacleSet()
        self.mask = np.zeros(0, dtype=bool)
        self._static = np.zeros(0, dtype=bool)
        self._keys: tuple[str, ...] = ()
        self._digests: tuple[str, ...] = ()
        self._area = ""
        self._learned: set[str] = set()
        self._set: ObstacleSet | None = None

    def _signature(self) -> frozenset[tuple[str, str]]:
        known = {(k, d) for k, d, m in zip(self._keys, self._digests, self.mask) if m}
        if self.sensing == "known" and self.obstacles.has_inclusion:
            known.add(("area", self._area))  # the operating area is known in advance too
        return frozenset(known)

    def rebase(self, obstacles: ObstacleSet, keys: tuple[str, ...], digests: tuple[str, ...], area: str = "") -> bool:
        """Follow the world to ``obstacles`` (keys and content digests aligned with its
        exclusion zones, ``area`` a digest of its inclusion zones): keys learned before stay
        known (``sensing="known"``: everything is). With region sensing the area only joins the
        known set with the next sensed obstacle (as it always did)."""
        before = self._signature()
        self.obstacles = obstacles
        self._keys, self._digests, self._area = keys, digests, area
        if self.sensing == "known":
            self._learned = set(keys)
        # moving obstacles (other vehicles, traffic) constrain a step but never the route to the goal
        self._static = np.array([not is_moving_id(k) for k in keys], dtype=bool)
        self.mask = np.array([k in self._learned for k in keys], dtype=bool) & self._static
        self._set = None
        return self._signature() != before

    def sense(self, box: np.ndarray) -> bool:
        """Learn the obstacles whose inflated shape meets the region ``box``."""
        if self.sensing == "known":
            return False
        new = self.obstacles.visible_mask(box) & ~self.mask & self._static
        if not new.any():
            return False
        self.mask |= new
        self._learned.update(self._keys[i] for i in np.flatnonzero(new))
        self._set = None
        return True

    @property
    def count(self) -> int:
        return int(self.mask.sum())

    @property
    def set(self) -> ObstacleSet:
        """The known obstacles as an ObstacleSet (the world's own when all are known)."""
        if self._set is None:
            self._set = self.obstacles if self.mask.all() else self.obstacles.subset(self.mask)
        return self._set


class VisitMemory:
    """The visited regions of the `memory` profile: the centres (K, 2) of the sensing squares
    the agent has planned in. Its goal term is f1 plus a revisit penalty,
    h(x) = |x − x_G| + ``weight_m``·(how many remembered squares contain x), so a local
    minimum the agent keeps coming back to fills up until leaving it is cheaper."""

    is_f1 = False
    reports_route = False

    def __init__(self, goal: np.ndarray, region_m: float, weight_m: float | None = None) -> None:
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self.half = 0.5 * float(region_m)
        self.weight = float(region_m) if weight_m is None else float(weight_m)
        self.centres = np.zeros((0, 2))

    @classmethod
    def for_leg(cls, goal: np.ndarray, region_m: float, bounds: Bounds | None = None) -> "VisitMemory":
        return cls(goal, region_m)

    def visits(self, x: np.ndarray) -> np.ndarray:
        """(N,) how many remembered squares contain each point (N, 2)."""
        if not len(self.centres):
            return np.zeros(len(x))
        c = self.centres
        inside = (np.abs(x[:, None, 0] - c[None, :, 0]) <= self.half) & (np.abs(x[:, None, 1] - c[None, :, 1]) <= self.half)
        return inside.sum(axis=1).astype(float)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        h = np.hypot(x[:, 0] - self.goal[0], x[:, 1] - self.goal[1])
        if len(self.centres):
            h = h + self.weight * self.visits(x)
        return h

    def visit(self, centre: np.ndarray) -> None:
        self.centres = np.vstack([self.centres, np.asarray(centre, dtype=float).reshape(1, 2)])

    def exact(self, x: np.ndarray) -> np.ndarray:
        return self(x)

    def update(self, known: ObstacleSet) -> None:
        return None  # remembers places, not obstacles

    def prepare(self, box: np.ndarray, local: ObstacleSet | None = None, region_m: float | None = None) -> None:
        return None
