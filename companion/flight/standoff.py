"""The standoff: how much farther than ``--margin`` a flight keeps from every zone, for what the
autopilot's own position hold and estimate add to the companion's tracking budget.

The claim a flight makes is truth clearance ≥ margin − tracking budget (0.5 m). That holds when
the vehicle strays from its target by at most the budget. PX4 (main, SIH, flown in December 2026)
strays more: its hover wanders up to 0.62 m from the target and its EKF position drifts 0.17–0.45
m from the truth, so at 3 m/s and step by step it came 0.89–1.22 m from map #1's obstacle 6 corner
with a 2 m margin. The PX4 flight therefore plans around zones inflated by margin + 0.6 m (1.1 m
seen − 0.5 m budget); ArduCopter strayed 0.01–0.12 m and needs none. The summary reports the
margin and the standoff; clearances are always measured to the raw zones.
"""

from __future__ import annotations

from typing import Final

#: Extra metres beyond the margin for a PX4 autopilot (its observed stray less the tracking budget).
PX4_STANDOFF_M: Final = 0.6
#: ... for ArduPilot (its observed stray is within the tracking budget).
ARDUPILOT_STANDOFF_M: Final = 0.0
#: ``--standoff`` range, metres.
MAX_STANDOFF_M: Final = 10.0


def standoff_for(is_px4: bool, requested_m: float | None) -> float:
    """The standoff (m) a flight keeps: ``requested_m`` (``--standoff``) when given, else the
    dialect's."""
    if requested_m is not None:
        return float(requested_m)
    return PX4_STANDOFF_M if is_px4 else ARDUPILOT_STANDOFF_M
