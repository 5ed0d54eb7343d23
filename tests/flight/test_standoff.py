"""The standoff (companion/flight/standoff.py): PX4's position hold strays more than the tracking
budget, so its flights plan around zones inflated by margin + 0.6 m; ArduPilot's by the margin."""

from __future__ import annotations

import pytest

from companion.flight.mission import MissionConfig
from companion.flight.standoff import ARDUPILOT_STANDOFF_M, PX4_STANDOFF_M, standoff_for
from companion.planning.config import PlannerConfig


def test_the_dialect_decides_unless_asked():
    assert standoff_for(True, None) == PX4_STANDOFF_M == 0.6
    assert standoff_for(False, None) == ARDUPILOT_STANDOFF_M == 0.0
    assert standoff_for(True, 0.0) == 0.0 and standoff_for(False, 1.5) == 1.5


def test_the_planner_margin_grows_once_and_the_asked_margin_is_kept():
    cfg = MissionConfig(planner=PlannerConfig(margin_m=2.0))
    px4 = cfg.with_standoff(0.6)
    assert px4.margin_m == pytest.approx(2.6) and px4.user_margin_m == pytest.approx(2.0)
    assert px4.applied_standoff_m == 0.6
    assert px4.with_standoff(0.6).margin_m == pytest.approx(2.6)  # applied once
    assert cfg.margin_m == 2.0 and cfg.user_margin_m == 2.0


@pytest.mark.parametrize("bad", [-0.1, 10.5, float("nan")])
def test_a_bad_standoff_is_refused(bad):
    with pytest.raises(ValueError, match="standoff"):
        MissionConfig(standoff_m=bad)
