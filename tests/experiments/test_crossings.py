"""companion.experiments.crossings through its public interface: a path that steps over a thin
wall is counted, one that goes around it (or along its face) is not; the tally counts runs per
row; `beeline experiment` reports the count, and refuses a bad --map in one line."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from companion.app.experiment import experiment as experiment_command
from companion.experiments import report
from companion.experiments.crossings import CrossingTally, ZoneCrossings
from companion.geo.fences import FenceSet, rect_zone

ROOT = Path(__file__).resolve().parents[2]
THIN = ROOT / "geofences" / "map2_thin.json"

# a 3 m wall across north 56..59, east 36..64 (map2_thin's cup floor), and a box far away
WALL = FenceSet(zones=(rect_zone(56, 36, 59, 64, name="wall"), rect_zone(0, 0, 2, 2, name="box")), bounds=(0, 0, 100, 100))


@dataclass
class Run:
    row: int
    run: int
    success: bool
    path: np.ndarray


def test_a_step_over_a_thin_wall_crosses_it():
    check = ZoneCrossings.from_fences(WALL)
    over = np.array([[50.0, 50.0], [55.5, 50.0], [60.0, 50.0], [70.0, 50.0]])  # 55.5 -> 60 jumps the wall
    assert check.crossed(over).tolist() == [True, False]


def test_going_around_along_a_face_or_through_a_corner_does_not_cross():
    check = ZoneCrossings.from_fences(WALL)
    around = np.array([[50.0, 50.0], [55.0, 34.0], [60.0, 34.0], [70.0, 50.0]])
    along_face = np.array([[56.0, 30.0], [56.0, 70.0]])  # on the boundary only
    corner = np.array([[55.0, 37.0], [57.0, 35.0]])  # touches the corner (56, 36) only
    for path in (around, along_face, corner):
        assert not check.crossed(path).any(), path


def test_an_agent_standing_inside_crosses_and_one_on_the_face_does_not():
    check = ZoneCrossings.from_fences(WALL)
    assert check.crossed(np.array([[57.0, 50.0], [57.0, 50.0]])).tolist() == [True, False]
    assert not check.crossed(np.array([[56.0, 50.0], [56.0, 50.0]])).any()
    assert not check.crossed(np.array([[50.0, 50.0]])).any()  # one point: no segment


def test_the_inflated_check_needs_the_margin():
    near = np.array([[55.0, 30.0], [55.0, 70.0]])  # 1 m off the wall's face
    assert not ZoneCrossings.from_fences(WALL).breached(near).any()
    assert ZoneCrossings.from_fences(WALL, margin_m=2.0).breached(near).tolist() == [True, False]
    assert not ZoneCrossings.from_fences(WALL, margin_m=0.5).breached(near).any()
    with pytest.raises(ValueError):
        ZoneCrossings.from_fences(WALL, margin_m=-1.0)


def test_the_tally_counts_runs_per_row_once_each():
    over = np.array([[50.0, 50.0], [60.0, 50.0]])
    around = np.array([[50.0, 50.0], [55.0, 34.0], [60.0, 34.0]])
    tally = CrossingTally(ZoneCrossings.from_fences(WALL, margin_m=2.0), rows=2)
    for r in (Run(0, 1, True, over), Run(0, 0, False, around), Run(0, 1, True, over), Run(1, 0, False, over),
              Run(1, 1, False, np.array([[55.0, 30.0], [55.0, 70.0]]))):
        tally.add(r)
    assert [tally.runs_crossing(i) for i in range(2)] == [1, 1]
    assert [tally.arrived_crossing(i) for i in range(2)] == [1, 0]
    assert [tally.runs_breaching(i) for i in range(2)] == [2, 2]  # `around` passes 1.55 m from the wall (margin 2 m)
    assert tally.by_zone() == {0: 2}


def test_the_experiment_counts_the_runs_that_step_over_map2_thin(tmp_path):
    assert experiment_command("table3", str(THIN), 2, "inline", out=str(tmp_path), quick=True) == 0
    header, rows = report.read_csv(tmp_path / "table3.csv")
    assert header[-2:] == ["crossed", "arrived crossed"]
    crossed = [r[header.index("crossed")] for r in rows]
    arrived = [r[header.index("target")] for r in rows]
    assert all(0 <= c <= 2 for c in crossed) and sum(crossed) >= 1  # the points-only agent jumps the 3 m floor
    assert all(r[header.index("arrived crossed")] <= min(c, a) for r, c, a in zip(rows, crossed, arrived))
    assert "zone 0:" in (tmp_path / "table3.md").read_text()  # zone 0 is the cup's floor


@pytest.mark.parametrize("bad", ["/no/such/map.json", "{dir}"])
def test_a_bad_map_exits_2_with_one_line_naming_the_option_before_any_work(tmp_path, capsys, bad):
    bad = bad.format(dir=tmp_path)
    out = tmp_path / "out"
    assert experiment_command("table3", bad, None, "process", out=str(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--map" in err[0], err
    assert not out.exists() or not os.listdir(out)
