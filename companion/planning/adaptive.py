"""Adaptive weights (the paper's conclusion 4): rules that set (w1, w2, w3) per step from the
situation instead of one global triple. Available to every profile (``PlannerConfig.adaptive``).

Rules, applied to the configured weights (w1, w2, w3):
- open space (no obstacle within half the region): w2 has nothing to push, w3 doubled —
  straight, smooth legs;
- near an obstacle (clearance below a quarter of the region): w3 = 0 — turning round a corner
  is not penalised — and w2 halved, so the pushback does not hold the agent off the corner;
- no progress (the goal term at the agent has not improved by a tenth of the region over the
  last ``STALL_STEPS`` steps): w1 shrinks by half per stalled step (down to a fifth) and
  w2 grows likewise, so obstacle pushback and exploration take over from goal attraction.
"""

from __future__ import annotations

import math

STALL_STEPS = 4


def stalled_steps(history: list[float], region_m: float) -> int:
    """How many of the latest steps made no progress: the goal term at the agent (history,
    oldest first) has not improved by region/10 on the best of the STALL_STEPS before."""
    k = 0
    tol = 0.1 * region_m
    for i in range(len(history) - 1, STALL_STEPS - 1, -1):
        if min(history[i - STALL_STEPS:i]) - history[i] < tol:
            k += 1
        else:
            break
    return k


def adapt(weights: tuple[float, float, float], clearance_m: float, stalled: int, region_m: float) -> tuple[float, float, float]:
    """The step's weights from the configured ones, the agent's clearance to the nearest
    visible obstacle (metres, ``inf`` if none) and the number of stalled steps."""
    w1, w2, w3 = weights
    if not math.isfinite(clearance_m) or clearance_m > 0.5 * region_m:
        w3 *= 2.0
    elif clearance_m < 0.25 * region_m:
        w2 *= 0.5
        w3 = 0.0
    if stalled > 0:
        f = max(0.5 ** stalled, 0.2)
        w1 *= f
        w2 /= f
    return (w1, w2, w3)
