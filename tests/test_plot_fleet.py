"""Pictures of a fleet (companion/plot_fleet.py) and `beeline plot` of the mock fleet's truth log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from companion.app.plot import plot as plot_command
from companion.errors import ConfigError
from companion.fleet.scenario import load_fleet
from companion.flight.flightlog import zones_json
from companion.geo.formats import load_fences
from companion.geo.frames import LocalFrame
from companion.plot_fleet import _marks, fleet_log_tracks, is_fleet_log, plot_fleet

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = LocalFrame(47.3977, 8.5456, 488.0)


def _line(a, b, t1: float, k: int = 30) -> np.ndarray:
    s = np.linspace(0, 1, k)[:, None]
    p = np.asarray(a, float) + s * (np.asarray(b, float) - np.asarray(a, float))
    return np.column_stack([s[:, 0] * t1, p])


def test_plot_fleet_draws_tracks_zones_markers_and_traffic(tmp_path):
    p = ROOT / "geofences" / "fleet_map1_6.json"
    fs, fleet = load_fences(p), load_fleet(p)
    tracks = [(v.name, _line(v.start_ne, v.goal_ne, 40.0)) for v in fleet.vehicles]
    traffic = [("DLH4AB", np.array([[0, -20, 50], [20, 120, 50]]))]
    out = plot_fleet(tracks, tmp_path / "f.png", zones=zones_json(fs), margin_m=2.0,
                     starts=[v.start_ne for v in fleet.vehicles], goals=[v.goal_ne for v in fleet.vehicles],
                     title="six", traffic=traffic, mark_every_s=5.0)
    assert out == tmp_path / "f.png" and out.stat().st_size > 10_000
    assert [q.name for q in tmp_path.iterdir()] == ["f.png"]  # no temporary file left


def test_plot_fleet_takes_traffic_tracks_of_a_scenario(tmp_path):
    s = tmp_path / "s.json"
    s.write_text(json.dumps({"bounds": [0, 0, 50, 50], "vehicles": [{"start": [5, 5], "goal": [40, 40]}],
                             "traffic": [{"icao": "ABCDEF", "alt_m": 100, "track": [[0, 0, 0], [9, 50, 50]]}]}))
    fleet = load_fleet(s)
    out = plot_fleet([("v1", [[0, 5, 5], [10, 40, 40]])], tmp_path / "t.png", traffic=fleet.traffic, goals=[None])
    assert out.stat().st_size > 0


def test_plot_fleet_refuses_bad_input(tmp_path):
    with pytest.raises(ValueError, match="at least one vehicle"):
        plot_fleet([], tmp_path / "x.png")
    with pytest.raises(ValueError, match="mark_every_s"):
        plot_fleet([("a", [[0, 0, 0]])], tmp_path / "x.png", mark_every_s=0)
    with pytest.raises(ValueError, match="'a'.*shape"):
        plot_fleet([("a", [[0, 0]])], tmp_path / "x.png")
    with pytest.raises(ValueError, match="starts: 2 points for 1 tracks"):
        plot_fleet([("a", [[0, 0, 0]])], tmp_path / "x.png", starts=[[0, 0], [1, 1]])
    with pytest.raises(ConfigError, match="does not exist"):
        plot_fleet([("a", [[0, 0, 0]])], tmp_path / "missing" / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_time_marks_fall_every_step_along_the_track():
    t, pos = _marks(np.array([[1.0, 0, 0], [11.0, 10, 0]]), 5.0)
    assert np.allclose(t, [5, 10]) and np.allclose(pos, [[4, 0], [9, 0]])


def _fake_log(path: Path) -> None:
    homes = [ORIGIN.to_geodetic(np.array([[10.0, 30.0]])), ORIGIN.to_geodetic(np.array([[90.0, 30.0]]))]
    recs = [{"event": "fleet_start", "separation_m": 5, "origin": [ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m],
             "vehicles": [{"sysid": k + 1, "dialect": "ardupilot",
                           "home": [float(np.ravel(h[0])[0]), float(np.ravel(h[1])[0]), 488.0],
                           "listen": ["127.0.0.1", 14550 + k]} for k, h in enumerate(homes)]}]
    for k in range(21):
        t = 2.0 * k
        a, b = 10 + 4 * k, 90 - 4 * k
        recs.append({"event": "fleet_sample", "t_s": t, "pos": [[1, a, 30 + (k == 10) * 3, 10], [2, b, 30, 10]],
                     "min_sep_m": abs(a - b) if k != 10 else 3.0})
    recs.append({"event": "fleet_stop", "min_separation_m": 3.0, "samples": 21})
    path.write_text("".join(json.dumps(r) + "\n" for r in recs), encoding="utf-8")


def test_beeline_plot_draws_a_fleet_truth_log(tmp_path, capsys):
    log = tmp_path / "fleet.jsonl"
    _fake_log(log)
    assert is_fleet_log(log)
    d = fleet_log_tracks(log)
    assert [n for n, _ in d["tracks"]] == ["sysid 1", "sysid 2"] and d["tracks"][0][1].shape == (21, 3)
    assert np.allclose(d["homes"][1], [90, 30], atol=1e-3) and d["min_sep_m"] == 3.0
    assert plot_command(str(log), None) == 0
    assert (tmp_path / "fleet.png").stat().st_size > 0
    assert "wrote" in capsys.readouterr().out
    assert plot_command(str(log), str(tmp_path / "nowhere" / "x.png")) == 2
    assert "does not exist" in capsys.readouterr().err


def test_a_fleet_log_without_samples_or_broken_is_exit_2(tmp_path, capsys):
    log = tmp_path / "empty.jsonl"
    log.write_text(json.dumps({"event": "fleet_start", "vehicles": []}) + "\n")
    assert plot_command(str(log)) == 2
    assert "no fleet_sample" in capsys.readouterr().err
    log.write_text(json.dumps({"event": "fleet_start", "vehicles": []}) + "\n{broken\n")
    assert plot_command(str(log)) == 2
    assert "line 2" in capsys.readouterr().err
    assert not (tmp_path / "empty.png").exists()


def test_a_flight_log_is_not_a_fleet_log(tmp_path):
    p = tmp_path / "f.jsonl"
    p.write_text(json.dumps({"kind": "start", "zones": []}) + "\n")
    assert not is_fleet_log(p) and not is_fleet_log(tmp_path / "missing.jsonl")
