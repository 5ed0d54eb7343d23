"""What an agent remembers along one path: the obstacles it has sensed and the regions it has
visited (the paper's conclusion 2).

- :class:`KnownObstacles` — with ``sensing="region"`` (the paper) an obstacle becomes known the
  first time its inflated shape intersects the sensing square, and stays known; with
  ``sensing="known"`` every fence is known from the start (geofences uploaded before flight).
- :class:`VisitMemory` — the `memory` profile's goal term: f1 plus a penalty for every
  remembered region a candidate lies in (node counting over the visited sensing squares), so
  a visited local minimum (a cup floor) rises each time the agent comes back, until leaving it
  is cheaper than staying.
"""

from __future__ import annotations

import numpy as np

from companion.geo.obstacles import ObstacleSet, _Polygons


def visible_mask(obs: ObstacleSet, box: np.ndarray) -> np.ndarray:
    """(O,) bool over ``obs``'s exclusion zones (rectangles, polygons, circles): those
    :meth:`ObstacleSet.visible` keeps for the region ``box``."""
    box = np.asarray(box, dtype=float)
    m = obs.margin_m

    def within(sq):
        return sq < m * m if m > 0 else sq <= 0.0

    r = obs.rects
    dx = np.maximum(np.maximum(r[:, 0] - box[2], box[0] - r[:, 2]), 0.0)
    dy = np.maximum(np.maximum(r[:, 1] - box[3], box[1] - r[:, 3]), 0.0)
    keep_r = within(dx * dx + dy * dy)
    keep_p = np.zeros(obs.polys.count, dtype=bool)
    if obs.polys.count:
        pb = obs.polys.bbox
        bdx = np.maximum(np.maximum(pb[:, 0] - box[2], box[0] - pb[:, 2]), 0.0)
        bdy = np.maximum(np.maximum(pb[:, 1] - box[3], box[1] - pb[:, 3]), 0.0)
        keep_p = within(bdx * bdx + bdy * bdy)
    c = obs.circles
    cx = np.clip(c[:, 0], box[0], box[2])
    cy = np.clip(c[:, 1], box[1], box[3])
    dc = np.hypot(c[:, 0] - cx, c[:, 1] - cy) - c[:, 2]
    keep_c = (dc < m) if m > 0 else (dc <= 0.0)
    return np.concatenate([keep_r, keep_p, keep_c])


def subset(obs: ObstacleSet, keep: np.ndarray) -> ObstacleSet:
    """The exclusion zones selected by ``keep`` (O,), with every inclusion zone."""
    nr, npoly = len(obs.rects), obs.polys.count
    kr, kp, kc = keep[:nr], keep[nr:nr + npoly], keep[nr + npoly:]
    polys = obs.polys if kp.all() else (_Polygons() if not kp.any() else obs.polys.subset(kp))
    return ObstacleSet(rects=obs.rects[kr], polys=polys, circles=obs.circles[kc], margin_m=obs.margin_m,
                       incl_polys=obs.incl_polys, incl_circles=obs.incl_circles)


class KnownObstacles:
    """The obstacles known so far; :meth:`sense` returns True when the set grew."""

    def __init__(self, obstacles: ObstacleSet, sensing: str) -> None:
        self.obstacles = obstacles
        self.sensing = sensing
        self.mask = np.ones(obstacles.count, dtype=bool) if sensing == "known" else np.zeros(obstacles.count, dtype=bool)
        self._set: ObstacleSet | None = obstacles if sensing == "known" else None

    def sense(self, box: np.ndarray) -> bool:
        if self.sensing == "known":
            return False
        new = visible_mask(self.obstacles, box) & ~self.mask
        if not new.any():
            return False
        self.mask |= new
        self._set = None
        return True

    @property
    def count(self) -> int:
        return int(self.mask.sum())

    @property
    def set(self) -> ObstacleSet:
        if self._set is None:
            self._set = subset(self.obstacles, self.mask)
        return self._set


class VisitMemory:
    """The visited regions of the `memory` profile: the centres (K, 2) of the sensing squares
    the agent has planned in. Its goal term is f1 plus a revisit penalty,
    h(x) = |x − x_G| + ``weight_m``·(how many remembered squares contain x), so a local
    minimum the agent keeps coming back to fills up until leaving it is cheaper."""

    def __init__(self, goal: np.ndarray, region_m: float, weight_m: float | None = None) -> None:
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self.half = 0.5 * float(region_m)
        self.weight = float(region_m) if weight_m is None else float(weight_m)
        self.centres = np.zeros((0, 2))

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
