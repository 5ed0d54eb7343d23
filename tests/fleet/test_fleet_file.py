"""The fleet file of `beeline fly --fleet`: what it holds, and one line naming the key when bad."""

from __future__ import annotations

import json

import pytest

from companion.app.cli import main
from companion.errors import BeelineError
from companion.fleet.fleet_file import load_fleet_file


def write(tmp_path, obj, name="fleet.json"):
    p = tmp_path / name
    p.write_text(json.dumps(obj) if not isinstance(obj, str) else obj)
    return str(p)


def test_a_fleet_file_reads_each_vehicle(tmp_path):
    (tmp_path / "c.plan").write_text("{}")
    f = load_fleet_file(write(tmp_path, {"separation_m": 7, "vehicles": [
        {"name": "alpha", "connect": "udpout:127.0.0.1:14550", "goal": [47.4, 8.5], "priority": 2},
        {"connect": "udpout:127.0.0.1:14560", "goal_ne": [60, 0]},
        {"name": "c", "connect": "udpout:127.0.0.1:14570", "mission": "c.plan", "target_system": 3}]}))
    assert f.separation_m == 7.0
    assert [v.name for v in f.vehicles] == ["alpha", "v2", "c"]
    assert f.vehicles[0].goal == (47.4, 8.5) and f.vehicles[0].priority == 2
    assert f.vehicles[1].goal_ne == (60.0, 0.0)
    assert f.vehicles[2].mission == str(tmp_path / "c.plan") and f.vehicles[2].target_system == 3


@pytest.mark.parametrize("obj, words", [
    ({"vehicles": []}, "non-empty 'vehicles'"),
    ({"vehicles": [{"goal_ne": [1, 1]}]}, "vehicles[0].connect"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9"}]}, "exactly one of goal"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9", "goal_ne": [1, 1], "goal": [1, 1]}]}, "exactly one of goal"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9", "goal": [91, 1]}]}, "vehicles[0].goal"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9", "goal_ne": [1, "x"]}]}, "vehicles[0].goal_ne"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9", "mission": "nope.plan"}]}, "vehicles[0].mission"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9", "goal_ne": [1, 1], "speed": 3}]}, "vehicles[0].speed"),
    ({"vehicles": [{"connect": "bogus://x", "goal_ne": [1, 1]}]}, "vehicles[0].connect"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9", "goal_ne": [1, 1], "priority": 1.5}]}, "vehicles[0].priority"),
    ({"separation_m": -1, "vehicles": [{"connect": "udpout:127.0.0.1:9", "goal_ne": [1, 1]}]}, "separation_m"),
    ({"vehicles": [{"name": "a", "connect": "udpout:127.0.0.1:9", "goal_ne": [1, 1]},
                   {"name": "a", "connect": "udpout:127.0.0.1:8", "goal_ne": [1, 1]}]}, "named 'a'"),
    ({"vehicles": [{"connect": "udpout:127.0.0.1:9", "goal_ne": [1, 1]},
                   {"connect": "udpout:127.0.0.1:9", "goal_ne": [2, 1]}]}, "share one connect"),
    ("[1, 2", "not a readable JSON"),
])
def test_a_bad_fleet_file_names_the_key(tmp_path, obj, words):
    path = write(tmp_path, obj)
    with pytest.raises(BeelineError) as e:
        load_fleet_file(path)
    assert words in str(e.value) and path in str(e.value)


def run(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return e.value.code, err


def test_fly_fleet_bad_input_is_one_line_before_anything_connects(tmp_path, capsys):
    good = write(tmp_path, {"vehicles": [{"connect": "udpout:127.0.0.1:9", "goal_ne": [1, 1]}]})
    for argv, words in (
        (["fly", "--fleet", good, "--connect", "udpout:127.0.0.1:9"], "not with --connect"),
        (["fly", "--fleet", good, "--goal-ne", "1,1"], "not with --connect, --goal"),
        (["fly", "--fleet", good, "--dry-run"], "--dry-run is for one vehicle"),
        (["fly", "--fleet", good, "--separation", "0"], "--separation"),
        (["fly", "--fleet", str(tmp_path / "none.json")], "no such file"),
        (["fly", "--goal-ne", "1,1"], "give --connect URL"),
    ):
        code, err = run(argv, capsys)
        assert code == 2 and len(err) == 1 and words in err[0], (argv, err)
