"""The fleet keys of the scenario JSON (issue 13): vehicles, separation_m, traffic — read by
companion/fleet/scenario.py, validated by every ``load_fences`` of a scenario — and the three
shipped fleet maps."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from companion.errors import FenceFileError
from companion.fleet.scenario import FleetScenario, is_fleet_map, load_fleet, read_fleet
from companion.geo.formats import load_fences
from companion.geo.obstacles import ObstacleSet
from companion.planning.visibility import shortest_length

ROOT = Path(__file__).resolve().parents[2]
BASE = {"frame": "local_ned", "bounds": [0, 0, 100, 100], "obstacles": [[40, 40, 50, 50]],
        "zones": [{"kind": "circle", "centre": [80, 20], "radius_m": 5}]}
TWO = [{"start": [5, 5], "goal": [90, 90]}, {"start": [90, 90], "goal": [5, 5], "priority": 3, "name": "b"}]


def write(tmp_path: Path, **over) -> Path:
    p = tmp_path / "m.json"
    p.write_text(json.dumps({**BASE, **over}), encoding="utf-8")
    return p


def test_vehicles_defaults_and_traffic_are_read(tmp_path):
    track = [[0, -50, 10], [30, 150, 10]]
    p = write(tmp_path, vehicles=TWO, separation_m=5,
              traffic=[{"icao": "a1b2c3", "callsign": "DLH4AB", "alt_m": 150, "track": track},
                       {"icao": 42, "alt_m": 90.5, "track": [[1, 0, 0], [2, 1, 1], [3, 2, 2]]}])
    f = load_fleet(p)
    assert isinstance(f, FleetScenario) and f.separation_m == 5.0
    a, b = f.vehicles
    assert (a.name, a.priority, a.sysid) == ("v1", 0, 1) and (b.name, b.priority, b.sysid) == ("b", 3, 2)
    assert np.array_equal(a.start_ne, [5, 5]) and np.array_equal(b.goal_ne, [5, 5])
    assert not a.start_ne.flags.writeable
    t0, t1 = f.traffic
    assert (t0.icao, t0.callsign, t0.alt_m) == (0xA1B2C3, "DLH4AB", 150.0) and t0.track.shape == (2, 3)
    assert (t1.icao, t1.callsign) == (42, "") and np.array_equal(t1.track[:, 0], [1, 2, 3])
    assert len(load_fences(p).zones) == 2  # the fleet keys never become zones
    assert is_fleet_map(p)


def test_a_scenario_without_vehicles_has_no_fleet(tmp_path):
    p = write(tmp_path, separation_m=4)
    assert read_fleet(str(p), json.loads(p.read_text())) is None
    assert not is_fleet_map(p) and not is_fleet_map(tmp_path / "missing.json")
    assert not is_fleet_map(ROOT / "geofences" / "map1.json")
    with pytest.raises(FenceFileError, match="not a fleet scenario"):
        load_fleet(p)
    f = read_fleet("x.json", {**BASE, "vehicles": TWO[:1]})
    assert f is not None and f.traffic == () and f.separation_m is None


def _v(**kw):
    return [{"start": [5, 5], "goal": [90, 90], **kw}]


@pytest.mark.parametrize("over, feature, reason", [
    ({"vehicles": []}, "vehicles", "1..64"),
    ({"vehicles": _v() * 65}, "vehicles", "1..64"),
    ({"vehicles": [3]}, "vehicles[0]", "must be an object"),
    ({"vehicles": [{"goal": [9, 9]}]}, "vehicles[0].start", "missing 'start'"),
    ({"vehicles": [{"start": [9, 9]}]}, "vehicles[0].goal", "missing 'goal'"),
    ({"vehicles": _v(start=[5, 105])}, "vehicles[0].start", "outside the bounds"),
    ({"vehicles": _v(goal=[45, 45])}, "vehicles[0].goal", "inside obstacles[0]"),
    ({"vehicles": _v(goal=[40, 45])}, "vehicles[0].goal", "inside obstacles[0]"),  # on the edge
    ({"vehicles": _v(goal=[81, 21])}, "vehicles[0].goal", "inside zones[0]"),
    ({"vehicles": _v(start=[5, "x"])}, "vehicles[0].start", "east must be a number"),
    ({"vehicles": _v(start=[5])}, "vehicles[0].start", "expected [north, east]"),
    ({"vehicles": _v(priority=1.5)}, "vehicles[0].priority", "must be an integer"),
    ({"vehicles": _v(priority=True)}, "vehicles[0].priority", "must be an integer"),
    ({"vehicles": _v(name="")}, "vehicles[0].name", "non-empty"),
    ({"vehicles": TWO + [{"start": [30, 5], "goal": [9, 9], "name": "b"}]}, "vehicles[2].name", "vehicles[1]'s"),
    ({"vehicles": [TWO[1], {"start": [5, 5], "goal": [9, 9], "name": "v3"}, {"start": [9, 9], "goal": [5, 5]}]},
     "vehicles[2].name", "'v3' is also vehicles[1]'s"),  # a default name counts too
    ({"vehicles": TWO + [{"start": [5.5, 5.5], "goal": [30, 30]}]}, "vehicles[2].start", "at least 1 m apart"),
    ({"vehicles": TWO, "separation_m": 0}, "separation_m", "> 0"),
    ({"vehicles": TWO, "separation_m": "5"}, "separation_m", "must be a number"),
    ({"separation_m": -1}, "separation_m", "> 0"),  # checked even without vehicles
    ({"vehicles": TWO, "traffic": {}}, "traffic", "must be a list"),
    ({"vehicles": TWO, "traffic": [{"icao": "XYZ", "alt_m": 1, "track": [[0, 0, 0], [1, 1, 1]]}]},
     "traffic[0].icao", "24-bit ICAO"),
    ({"vehicles": TWO, "traffic": [{"icao": 0x1000000, "alt_m": 1, "track": [[0, 0, 0], [1, 1, 1]]}]},
     "traffic[0].icao", "24-bit ICAO"),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "alt_m": 1, "track": [[0, 0, 0], [1, 1, 1]]},
                                   {"icao": "000001", "alt_m": 1, "track": [[0, 0, 0], [1, 1, 1]]}]},
     "traffic[1].icao", "also traffic[0]'s"),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "callsign": "TOOLONG99", "alt_m": 1, "track": [[0, 0, 0], [1, 1, 1]]}]},
     "traffic[0].callsign", "at most 8"),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "track": [[0, 0, 0], [1, 1, 1]]}]}, "traffic[0].alt_m", "missing"),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "alt_m": 1, "track": [[0, 0, 0]]}]}, "traffic[0].track", "2.."),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "alt_m": 1, "track": [[0, 0, 0], [0, 1, 1]]}]},
     "traffic[0].track[1]", "increase strictly"),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "alt_m": 1, "track": [[-1, 0, 0], [1, 1, 1]]}]},
     "traffic[0].track[0]", "before the start"),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "alt_m": 1, "track": [[0, 0], [1, 1, 1]]}]},
     "traffic[0].track[0]", "expected [t_s, north, east]"),
    ({"vehicles": TWO, "traffic": [{"icao": 1, "alt_m": 1, "track": [[0, 0, 0], [1, 1, float("nan")]]}]},
     "traffic[0].track[1]", "finite"),
])
def test_a_bad_fleet_key_names_the_file_and_the_key(tmp_path, over, feature, reason):
    p = write(tmp_path, **over)
    for load in (load_fences, load_fleet):  # load_scenario calls the reader: every load refuses it
        with pytest.raises(FenceFileError) as ei:
            load(p)
        msg = str(ei.value)
        assert str(p) in msg and f": {feature}:" in msg and reason in msg, msg
        assert "\n" not in msg


def test_a_bad_obstacle_is_load_scenarios_error_first(tmp_path):
    p = write(tmp_path, obstacles=[[40, 40, 30, 50]], vehicles=TWO)
    with pytest.raises(FenceFileError, match=r"obstacles\[0\]: xmin 40 must be < xmax 30"):
        load_fences(p)


# ---- the shipped fleet maps ------------------------------------------------------------------
def _shipped(name: str):
    p = ROOT / "geofences" / name
    fs, fleet = load_fences(p), load_fleet(p)
    obj = json.loads(p.read_text(encoding="utf-8"))
    assert obj["separation_m"] == 5 and fleet.separation_m == 5.0
    assert np.array_equal(fs.start_ne, fleet.vehicles[0].start_ne) and np.array_equal(fs.goal_ne, fleet.vehicles[0].goal_ne)
    assert fs.frame is not None and fs.bounds is not None
    return fs, fleet


def _reachable(fs, fleet) -> list[float]:
    obs = ObstacleSet.from_fences(fs, margin_m=2)
    return [shortest_length(obs, v.start_ne, v.goal_ne, fs.bounds) for v in fleet.vehicles]


def test_fleet_square4_swaps_opposite_corners_across_the_middle():
    fs, fleet = _shipped("fleet_square4.json")
    assert fs.zones == () and fs.bounds == (0, 0, 80, 80) and len(fleet.vehicles) == 4
    corners = np.array([[0, 0], [0, 80], [80, 80], [80, 0]], dtype=float)
    for v in fleet.vehicles:
        d = np.hypot(*(corners - v.start_ne).T)
        k = int(d.argmin())
        assert 15 <= d[k] <= 18  # ~12 m in along each axis
        assert np.allclose(v.goal_ne, 80 - v.start_ne)  # the opposite corner
        mid = 0.5 * (v.start_ne + v.goal_ne)
        assert np.allclose(mid, [40, 40])  # every straight path crosses the middle
    assert np.allclose(_reachable(fs, fleet), 56 * np.sqrt(2))


def test_fleet_gap2_is_head_on_through_one_gap():
    fs, fleet = _shipped("fleet_gap2.json")
    assert fs.bounds == (0, 0, 100, 60)
    assert sorted(z.bbox() for z in fs.zones) == [(48, 0, 52, 25), (48, 35, 52, 60)]
    a, b = fleet.vehicles
    assert np.array_equal(a.start_ne, [10, 30]) and np.array_equal(a.goal_ne, [90, 30])
    assert np.array_equal(b.start_ne, a.goal_ne) and np.array_equal(b.goal_ne, a.start_ne)
    assert np.allclose(_reachable(fs, fleet), 80.0)  # straight through the gap
    obs = ObstacleSet.from_fences(fs, margin_m=2)
    across = np.column_stack([np.full(61, 50.0), np.linspace(0, 60, 61)])
    free = ~obs.point_hits(across).any(axis=1)
    assert set(np.flatnonzero(free)) == set(range(27, 34))  # one gap, 6 m free with the margin


def test_fleet_map1_6_crosses_map1():
    fs, fleet = _shipped("fleet_map1_6.json")
    m1 = load_fences(ROOT / "geofences" / "map1.json")
    assert fs.bounds == m1.bounds and fs.frame == m1.frame
    assert [z.bbox() for z in fs.zones] == [z.bbox() for z in m1.zones]
    assert len(fleet.vehicles) == 6
    west = [v for v in fleet.vehicles if v.start_ne[1] < 50]
    assert len(west) == 3 and all(v.goal_ne[1] > 50 for v in west)
    assert all(v.goal_ne[1] < 50 for v in fleet.vehicles if v.start_ne[1] > 50)
    pts = np.array([p for v in fleet.vehicles for p in (v.start_ne, v.goal_ne)])
    assert ObstacleSet.from_fences(fs).distances(pts).min() >= 4.0
    assert min(np.hypot(*(a - b)) for a, b in itertools.combinations(pts, 2)) >= 15.0
    lengths = _reachable(fs, fleet)
    assert all(np.isfinite(lengths))


def test_traffic_clock_is_read_and_checked(tmp_path):
    track = [{"icao": 7, "alt_m": 10, "track": [[0, 0, 0], [5, 10, 10]]}]
    assert load_fleet(write(tmp_path, vehicles=TWO, traffic=track)).traffic_clock == "boot"
    assert load_fleet(write(tmp_path, vehicles=TWO, traffic=track, traffic_clock="takeoff")).traffic_clock == "takeoff"
    with pytest.raises(FenceFileError, match="traffic_clock"):
        load_fleet(write(tmp_path, vehicles=TWO, traffic=track, traffic_clock="dawn"))
