"""The guided function Φ = w1·f1 + w2·f2 + w3·f3 of the paper (eqs. 1–4), as pure vectorised
functions of a candidate population (N, 2), plus the constraint count of eq. 6."""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from companion.geo.obstacles import ESCAPE_GAIN_M, ObstacleSet
from companion.planning.goal_term import GoalTerm, f1_goal_distance
from companion.planning.validity import ValidityChecker

__all__ = ["StepProblem", "f1_goal_distance", "f2_pushback", "f3_turn_angle"]

_TINY = 1e-9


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
    # the dot product written out: ``v @ u`` goes through BLAS, whose kernels fuse
    # multiply-adds by row count and CPU, so Φ (and the pinned paths) differed by machine
    c = (v[:, 0] * (u[0] / nu) + v[:, 1] * (u[1] / nu)) / np.maximum(nv, 1e-12)  # on x_k: c = 0
    return np.arccos(np.clip(c, -1.0, 1.0, out=c))


@dataclass(frozen=True, eq=False)
class StepProblem:
    """One region's optimisation problem (eqs. 5–6): the agent at ``current`` with the last
    position ``previous`` sees ``obstacles`` (already limited to the region) inside ``box``.

    ``checker`` judges the steps (planning/validity.py; None: candidate points only, eq. 6);
    ``goal_term`` replaces f1 (None: f1) on the feasible candidates only (infeasible ones keep
    f1: Deb's rules never compare their Φ), plus ``step_weight``·|x − x_k|. ``end_obstacles``
    (the zones inflated by margin + tracking budget, limited to the region): a candidate end
    point must also keep that clearance where the free space allows it (one violation more
    otherwise); Φ and the segments stay against ``obstacles``. ``escape_gain_m`` is the escape
    rule's gain when the checker escapes (``inf``: the end must leave the margin)."""

    current: np.ndarray
    previous: np.ndarray | None
    goal: np.ndarray
    box: np.ndarray
    obstacles: ObstacleSet
    weights: tuple[float, float, float]
    distance: str = "ray"
    checker: ValidityChecker | None = None
    goal_term: GoalTerm | None = None
    step_weight: float = 0.0
    end_obstacles: ObstacleSet | None = None
    escape_gain_m: float = ESCAPE_GAIN_M

    @property
    def escape(self) -> bool:
        """The current position is inside the margin: steps are judged by the escape rule."""
        return self.checker is not None and self.checker.escape

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidates (N, 2) -> (Φ (N,), violations (N,) int). Pure: no state, no randomness."""
        w1, w2, w3 = self.weights
        obs = self.obstacles
        need_d = w2 != 0.0 and obs.count > 0
        d, viol = obs.point_query(x, self.box, self.distance if need_d else None)
        if self.checker is not None:
            viol = self.checker.violations(self.current, x, viol, self.escape_gain_m)
        if self.end_obstacles is not None:
            viol = viol + self._budget_violations(self.end_obstacles, x)
        g = f1_goal_distance(x, self.goal)
        term = self.goal_term
        if term is not None and not term.is_f1:
            ok = viol == 0
            if ok.any():
                g[ok] = term(x[ok])
        if self.step_weight:
            g += self.step_weight * np.hypot(x[:, 0] - self.current[0], x[:, 1] - self.current[1])
        phi = w1 * g
        if d is not None:
            phi += w2 * f2_pushback(d)
        if w3 != 0.0:
            phi += w3 * f3_turn_angle(x, self.current, self.previous)
        return phi, viol

    def _budget_violations(self, e: ObstacleSet, x: np.ndarray) -> np.ndarray:
        """(N,) 1 where a candidate end point misses the tracking budget where it could keep it
        (:meth:`ObstacleSet.clear_by` on the zones ``e`` inflated by margin + budget)."""
        budget = e.margin_m - self.obstacles.margin_m
        return (~e.clear_by(x, e.margin_m, budget)).astype(np.intp)
