"""Continuous flight (issue 16) against the mock vehicle over UDP on 127.0.0.1: the next step is
planned ahead while the vehicle flies, the target is handed over before it brakes, and every
target streamed keeps its straight segment from the measured position out of the inflated zones."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import shapely

from companion.app.demo import run_demo
from companion.flight.cruise import CruiseConfig
from companion.flight.errors import EXIT_OK
from companion.flight.mission import FLIGHT_TRACKING_BUDGET_M
from tests.integration.test_flights import MARGIN_M, inflated_zones, mission_cfg, raw_distance_m, speedup

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]

REPO_MAPS = ("map1.json", "map2.json")


def _records(path, kind: str) -> list[dict]:
    return [r for r in map(json.loads, path.read_text().splitlines()) if r.get("kind") == kind]


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_continuous_flight_hands_targets_over_and_keeps_every_segment_clear(dialect, tmp_path):
    from tests.integration.conftest import REPO

    map2 = REPO / "geofences" / "map2.json"
    log = tmp_path / "f.jsonl"
    res = await run_demo(map2, dialect, speedup(dialect), log_path=log, mission_cfg=mission_cfg(dialect))
    assert res.flight.exit_code == EXIT_OK and res.flight.reached, res.flight.reason
    assert res.breaches == 0
    sm = res.flight.summary()
    assert sm["cruise_speed_mps"] == pytest.approx(5.0)  # the mock's own WPNAV_SPEED / MPC_XY_CRUISE
    carrots, cycles = _records(log, "carrot"), _records(log, "cycle")
    ahead = [c for c in cycles if c.get("ahead")]
    assert ahead, "no step was planned ahead of the vehicle"
    # each planned step is planned from the end of the route (a predicted position), not from
    # where the vehicle is: most are planned while it is still metres away from that point
    far = [c for c in ahead if np.hypot(*np.subtract(c["pos_ne"], c["measured_ne"])) > 2.0]
    assert len(far) >= len(ahead) // 2
    # targets are handed over: many streamed targets per planned step, not one target to stop at
    assert len(carrots) > 3 * len(ahead)
    # every target streamed: its straight segment from the measured position misses the inflated
    # zones (shapely oracle; rounded buffers are inside the true inflation, so a tiny tolerance)
    zones = inflated_zones(map2, res.home)
    union = shapely.union_all(zones)
    for c in carrots:
        seg = shapely.LineString([c["pos_ne"], c["target_ne"]])
        inside_margin = union.covers(shapely.Point(c["pos_ne"]))
        if not inside_margin:  # (inside it, the planner's escape rule applies: tested in tests/flight)
            assert union.intersection(seg).length < 1e-3, c
    # the vehicle's true track stays within the tracking budget of the margin
    assert raw_distance_m(res.track_ne, map2, res.home) >= MARGIN_M - FLIGHT_TRACKING_BUDGET_M


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_a_trajectory_flight_clear_of_the_margin_never_falls_back_to_step_by_step(dialect, tmp_path):
    """Issue 24: the route ahead flown as a timed trajectory, position + velocity targets on the
    wire; a vehicle that stays clear of the margin is replanned from where it is, never handed to
    the step-by-step loop."""
    from tests.integration.conftest import MAP1

    log = tmp_path / "f.jsonl"
    res = await run_demo(MAP1, dialect, speedup(dialect), log_path=log, mission_cfg=mission_cfg(dialect))
    assert res.flight.exit_code == EXIT_OK and res.flight.reached and res.breaches == 0, res.flight.reason
    assert not [e for e in res.flight.events if e.get("event") == "cruise_paused"]
    carrots = _records(log, "carrot")
    assert carrots and all("vel_ne" in c for c in carrots)
    assert max(np.hypot(*c["vel_ne"]) for c in carrots) <= res.flight.summary()["cruise_speed_mps"] + 1e-3  # (the log rounds)
    trajectories = _records(log, "trajectory")
    assert trajectories and all(t["planned_s"] >= 0 for t in trajectories)


async def test_speed_sets_the_pace_and_is_never_exceeded(tmp_path):
    from tests.integration.conftest import MAP1

    cfg = replace(mission_cfg("ardupilot"), cruise=CruiseConfig(speed_mps=2.5))
    res = await run_demo(MAP1, "ardupilot", speedup("ardupilot"), mission_cfg=cfg)
    assert res.flight.exit_code == EXIT_OK and res.breaches == 0
    sm = res.flight.summary()
    assert sm["cruise_speed_mps"] == 2.5 and "DO_CHANGE_SPEED accepted" in sm["cruise_speed_source"]
    # the legs are flown no faster than the speed asked for (the mock's own limit is 5 m/s)
    assert 0 < sm["mean_speed_mps"] <= 2.5 * 1.02


async def test_step_by_step_is_still_there_for_comparison(tmp_path):
    from tests.integration.conftest import MAP1

    log = tmp_path / "f.jsonl"
    cfg = replace(mission_cfg("ardupilot"), cruise=CruiseConfig(continuous=False))
    res = await run_demo(MAP1, "ardupilot", speedup("ardupilot"), log_path=log, mission_cfg=cfg)
    assert res.flight.exit_code == EXIT_OK and res.breaches == 0
    assert res.flight.summary()["cruise"] == "step by step"
    assert not _records(log, "carrot") and not any(c.get("ahead") for c in _records(log, "cycle"))
