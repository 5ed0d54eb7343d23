"""The guided function Φ = w1·f1 + w2·f2 + w3·f3 of the paper (eqs. 1–4), as pure vectorised
functions of a candidate population (N, 2), plus the constraint count of eq. 6."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from companion.geo.obstacles import ESCAPE_GAIN_M, ObstacleSet

_TINY = 1e-9


def f1_goal_distance(x: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Eq. 1: Euclidean distance from each candidate (N, 2) to the goal (2,) -> (N,)."""
    return np.hypot(x[:, 0] - goal[0], x[:, 1] - goal[1])


def f2_pushback(d: np.ndarray) -> np.ndarray:
    """Eq. 2: Σ_j 1/d_j over the visible obstacles, from distances (N, O) -> (N,).

    Obstacles no ray reaches inside the region (d = inf) contribute 0; a distance of 0 (a point
    on or inside the obstacle) is clamped to 1e-9 so infeasible candidates stay finite."""
    if d.shape[1] == 0:
        return np.zeros(d.shape[0])
    return np.sum(1.0 / np.maximum(d, _TINY), axis=1)


def f3_turn_angle(x: np.ndarray, current: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """Eq. 3: angle (rad) between the new step x − x_k and the last step x_k − x_{k−1}; 0 on the
    first step (π/2 for a candidate exactly on x_k, where the angle is undefined)."""
    if previous is None:
        return np.zeros(len(x))
    u = current - previous
    nu = float(np.hypot(u[0], u[1]))
    if nu == 0.0:
        return np.zeros(len(x))
    v = x - current
    nv = np.hypot(v[:, 0], v[:, 1])
    c = (v @ (u / nu)) / np.maximum(nv, 1e-12)  # a candidate on x_k gets c = 0
    return np.arccos(np.clip(c, -1.0, 1.0, out=c))


@dataclass(frozen=True, eq=False)
class StepProblem:
    """One region's optimisation problem (eqs. 5–6): the agent at ``current`` with the last
    position ``previous`` sees ``obstacles`` (already limited to the region) inside ``box``."""

    current: np.ndarray
    previous: np.ndarray | None
    goal: np.ndarray
    box: np.ndarray
    obstacles: ObstacleSet
    weights: tuple[float, float, float]
    distance: str = "ray"
    check_segments: bool = False
    goal_term: Callable[[np.ndarray], np.ndarray] | None = None
    segment_clear: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    step_weight: float = 0.0
    end_obstacles: ObstacleSet | None = None
    escape: bool = False
    escape_gain_m: float = ESCAPE_GAIN_M

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidates (N, 2) -> (Φ (N,), violations (N,) int). Pure: no state, no randomness.

        ``goal_term`` (N, 2) -> (N,) replaces f1 (the `memory`/`guided` profiles), evaluated on
        the feasible candidates only (infeasible ones get f1: Deb's rules never compare their Φ),
        plus ``step_weight``·|x − x_k|; ``segment_clear(current, x)`` -> (N,) bool replaces the
        segment check (a faster exact test; a blocked segment counts one violation more).
        ``end_obstacles`` (the zones inflated by margin + tracking budget, limited to the region):
        a candidate end point must also keep that clearance where the free space allows it (one
        violation more otherwise); Φ and the segments stay against ``obstacles``. ``escape``: the current position is inside the margin, segments
        are judged by :meth:`ObstacleSet.steps_valid` (the escape rule) with ``escape_gain_m``
        (``inf``: the end must leave the margin)."""
        if self.goal_term is not None or self.segment_clear is not None:
            return self._evaluate_extended(x)
        w1, w2, w3 = self.weights
        phi = w1 * f1_goal_distance(x, self.goal)
        obs = self.obstacles
        need_d = w2 != 0.0 and obs.count > 0
        d, viol = obs.point_query(x, self.box, self.distance if need_d else None)
        if need_d:
            phi += w2 * f2_pushback(d)
        if w3 != 0.0:
            phi += w3 * f3_turn_angle(x, self.current, self.previous)
        if self.check_segments:
            viol = self._escape_violations(x, viol) if self.escape else obs.segment_violations(self.current, x)
        if self.end_obstacles is not None:
            viol = viol + self._budget_violations(x)
        return phi, viol

    def _escape_violations(self, x: np.ndarray, point_viol: np.ndarray) -> np.ndarray:
        """Violations from inside the margin: 0 for a valid escape step, else one more than the
        end point's."""
        ok = self.obstacles.steps_valid(self.current, x, self.escape_gain_m)
        return np.where(ok, 0, point_viol + 1).astype(np.intp)

    def _budget_violations(self, x: np.ndarray) -> np.ndarray:
        """(N,) 1 where a candidate end point misses the tracking budget where it could keep it
        (:meth:`ObstacleSet.clear_by` on the zones inflated by margin + budget)."""
        e = self.end_obstacles
        budget = e.margin_m - self.obstacles.margin_m
        return (~e.clear_by(x, e.margin_m, budget)).astype(np.intp)

    def _evaluate_extended(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w1, w2, w3 = self.weights
        obs = self.obstacles
        need_d = w2 != 0.0 and obs.count > 0
        d, viol = obs.point_query(x, self.box, self.distance if need_d else None)
        if self.check_segments:
            if self.escape:
                viol = self._escape_violations(x, viol)
            elif self.segment_clear is not None:
                viol = viol + ~self.segment_clear(self.current, x)
            else:
                viol = obs.segment_violations(self.current, x)
        if self.end_obstacles is not None:
            viol = viol + self._budget_violations(x)
        if self.goal_term is None:
            phi = w1 * f1_goal_distance(x, self.goal)
        else:
            g = f1_goal_distance(x, self.goal)
            ok = viol == 0
            if ok.any():
                g[ok] = self.goal_term(x[ok])
            if self.step_weight:
                g += self.step_weight * np.hypot(x[:, 0] - self.current[0], x[:, 1] - self.current[1])
            phi = w1 * g
        if need_d:
            phi += w2 * f2_pushback(d)
        if w3 != 0.0:
            phi += w3 * f3_turn_angle(x, self.current, self.previous)
        return phi, viol
