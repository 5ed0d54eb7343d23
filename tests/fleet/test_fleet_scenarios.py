"""Random fleet scenarios on the suite maps (companion/suite/fleet_scenarios.py)."""

from __future__ import annotations

import itertools
import json
from collections import Counter

import numpy as np
import pytest

from companion.fleet.scenario import load_fleet
from companion.geo.formats import load_fences
from companion.geo.obstacles import ObstacleSet
from companion.planning.visibility import shortest_length
from companion.suite.fleet_scenarios import random_fleet_scenarios


@pytest.fixture(scope="module")
def scenarios() -> list[dict]:
    return random_fleet_scenarios()


def test_same_seed_same_list_and_a_smaller_count_is_a_prefix(scenarios):
    assert json.dumps(random_fleet_scenarios(50, seed=0)) == json.dumps(scenarios)
    assert json.dumps(random_fleet_scenarios(7)) == json.dumps(scenarios[:7])
    other = random_fleet_scenarios(5, seed=1)
    assert json.dumps(other) != json.dumps(scenarios[:5])


def test_counts(scenarios):
    assert len(scenarios) == 50 and random_fleet_scenarios(0) == []
    assert len({s["suite_map"] for s in scenarios}) == 50  # 50 different maps
    sizes = Counter(len(s["vehicles"]) for s in scenarios)
    assert set(sizes) <= set(range(3, 9)) and len(sizes) >= 4
    assert len({s["suite_map"].split("-")[0] for s in scenarios}) == 5  # every family
    with pytest.raises(ValueError):
        random_fleet_scenarios(-1)


def test_every_scenario_meets_the_rules(scenarios, tmp_path):
    for k, s in enumerate(scenarios):
        p = tmp_path / f"s{k}.json"
        p.write_text(json.dumps(s), encoding="utf-8")
        fs, fleet = load_fences(p), load_fleet(p)  # a valid file
        assert fleet.separation_m == 5.0 and fs.frame is not None
        starts = np.array([v.start_ne for v in fleet.vehicles])
        goals = np.array([v.goal_ne for v in fleet.vehicles])
        assert np.array_equal(fs.start_ne, starts[0]) and np.array_equal(fs.goal_ne, goals[0])
        pts = np.vstack([starts, goals])
        x0, y0, x1, y1 = fs.bounds
        assert (pts[:, 0] >= x0 + 3).all() and (pts[:, 0] <= x1 - 3).all()
        assert (pts[:, 1] >= y0 + 3).all() and (pts[:, 1] <= y1 - 3).all()
        assert ObstacleSet.from_fences(fs).distances(pts).min() >= 4.0, s["name"]
        for group in (starts, goals):
            assert min(np.hypot(*(a - b)) for a, b in itertools.combinations(group, 2)) >= 15.0, s["name"]
        assert (np.hypot(*(goals - starts).T) >= 30.0).all(), s["name"]
        obs = ObstacleSet.from_fences(fs, margin_m=2)
        assert all(np.isfinite(shortest_length(obs, a, b, fs.bounds)) for a, b in zip(starts, goals)), s["name"]
