"""`beeline plan` and `beeline fences` through the command line: outputs, files, bad input (SPEC §8)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from companion.cli import app
from companion.geo.formats import load_fences, load_mission

ROOT = Path(__file__).resolve().parents[1]
MAP1 = str(ROOT / "geofences" / "map1.json")
runner = CliRunner()


def beeline(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], capture_output=True, text=True, timeout=120, cwd=ROOT)


def test_json_output_is_exactly_one_object():
    r = beeline("plan", MAP1, "--format", "json", "--seed", "2")
    obj = json.loads(r.stdout)  # the whole of stdout is one JSON document
    assert set(obj) == {"success", "steps", "length", "time_s", "path"}
    assert obj["success"] is True and r.returncode == 0
    assert obj["path"][0] == [15.0, 15.0] and obj["path"][-1] == [60.0, 60.0]
    assert obj["length"] > 63.6 and obj["steps"] == len(obj["path"]) - 1


def test_plan_writes_mission_files_that_load_back(tmp_path):
    for ext in (".plan", ".waypoints", ".geojson"):
        out = tmp_path / f"m{ext}"
        png = tmp_path / "m.png"
        r = runner.invoke(app, ["plan", MAP1, "--seed", "2", "--out", str(out), "--plot", str(png), "--profile", "safe",
                                   "--no-shortcut"])
        assert r.exit_code == 0, r.output
        assert png.stat().st_size > 10_000
        mission = load_mission(out)
        assert len(mission.waypoints_ne) >= 3
        assert abs(mission.waypoints_ne[-1][0] - 60.0) < 0.01 and abs(mission.waypoints_ne[-1][1] - 60.0) < 0.01
    plan = json.loads((tmp_path / "m.plan").read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1 and plan["mission"]["version"] == 2
    assert any(i["command"] == 16 for i in plan["mission"]["items"])
    src = load_fences(MAP1)
    assert len(plan["geoFence"]["polygons"]) == len(src.zones)
    assert sum(not p["inclusion"] for p in plan["geoFence"]["polygons"]) == len(src.exclusions)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["plan", "nope.json"], "nope.json"),
        (["plan", MAP1, "--start", "40,40"], "inside obstacle"),
        (["plan", MAP1, "--goal", "150,50"], "outside the map bounds"),
        (["plan", MAP1, "--weights", "1,2"], "--weights"),
        (["plan", MAP1, "--weights", "1,nan,0"], "weights"),
        (["plan", MAP1, "--bees", "1"], "bees"),
        (["plan", MAP1, "--region", "-3"], "region"),
        (["plan", MAP1, "--profile", "fast"], "profile"),
        (["plan", MAP1, "--start", "a,b"], "--start"),
        (["plan", MAP1, "--out", "x.docx"], "--out"),
        (["plan", MAP1, "--format", "xml"], "--format"),
    ],
)
def test_bad_input_exit_2_one_line_nothing_written(tmp_path, args, needle):
    out = tmp_path / "never.plan"
    png = tmp_path / "never.png"
    extra = [] if "--out" in args else ["--out", str(out)]
    r = runner.invoke(app, args + extra + ["--plot", str(png)] if args[0] == "plan" and "--format" not in args else args)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not out.exists() and not png.exists()


def test_bad_files_exit_2(tmp_path):
    bad = tmp_path / "broken.json"
    bad.write_text('{"frame": "local_ned", "bounds": [0, 0, 10, 10], "obstacles": [[1, 1, 0, 5]]')
    r = runner.invoke(app, ["plan", str(bad)])
    assert r.exit_code == 2 and "broken.json" in r.stderr
    selfx = tmp_path / "bow.geojson"
    selfx.write_text(json.dumps({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": {
        "type": "Polygon", "coordinates": [[[8.54, 47.39], [8.55, 47.40], [8.55, 47.39], [8.54, 47.40], [8.54, 47.39]]]}}]}))
    r = runner.invoke(app, ["fences", "show", str(selfx)])
    assert r.exit_code == 2 and "self-intersect" in r.stderr.lower()


def test_failed_plan_exit_1_and_no_mission(tmp_path):
    out = tmp_path / "m.plan"
    r = runner.invoke(app, ["plan", str(ROOT / "geofences" / "map2.json"), "--weights", "1,0,0", "--max-steps", "30", "--out", str(out)])
    assert r.exit_code == 1
    assert not out.exists()


def test_fences_show_lists_zones(tmp_path):
    png = tmp_path / "f.png"
    r = runner.invoke(app, ["fences", "show", str(ROOT / "geofences" / "example.plan"), "--plot", str(png)])
    assert r.exit_code == 0, r.output
    assert "circle" in r.stdout and "inclusion" in r.stdout and png.exists()


def test_help_lists_every_command():
    r = runner.invoke(app, ["--help"])
    for cmd in ("plan", "fences", "fly", "demo", "sim", "plot", "experiment", "bench"):
        assert cmd in r.stdout


def test_beeline_sim_help_documents_the_mock_vehicle():
    r = beeline("sim", "--help")
    assert r.returncode == 0
    assert r.stdout.startswith("usage: beeline sim")
    for opt in ("--dialect", "--out", "--listen", "--speedup", "--fences", "--loss", "--outage", "--require-signing"):
        assert opt in r.stdout
