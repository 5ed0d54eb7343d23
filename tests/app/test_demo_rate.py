"""``beeline demo --rate HZ`` (issue 14): the setpoint stream's rate reaches the flight; a bad
value is one line naming --rate (exit 2) before anything starts, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.app.demo_cli import capture_demo_missions, run_cli

ROOT = Path(__file__).resolve().parents[2]



@pytest.mark.parametrize("rate", ["0", "2", "51", "abc", "nan", "-5"])
def test_a_bad_rate_is_one_line(rate, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, lines = run_cli(["demo", "--rate", rate], capsys)
    assert code == 2 and len(lines) == 1 and "--rate" in lines[0], lines
    assert list(tmp_path.iterdir()) == []


def test_a_fleet_map_refuses_rate(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, lines = run_cli(["demo", "--map", str(ROOT / "geofences" / "fleet_square4.json"), "--rate", "20"], capsys)
    assert code == 2 and len(lines) == 1 and "--rate" in lines[0], lines


def test_the_rate_reaches_the_mission(capsys, tmp_path, monkeypatch):
    seen = capture_demo_missions(monkeypatch)
    monkeypatch.chdir(tmp_path)
    for args, want in ((["--rate", "20"], 20.0), ([], 10.0)):
        code, _ = run_cli(["demo", "--quiet", *args], capsys)
        assert code == 130 and seen[-1].rate_hz == want
