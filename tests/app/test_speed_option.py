"""``--speed M/S`` and ``--step-by-step`` of demo and fly (issue 16): a bad value is one line naming
the option (exit 2) before anything starts or connects, nothing written; a good one reaches the
flight's CruiseConfig."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.app.demo_cli import capture_demo_missions, run_cli

ROOT = Path(__file__).resolve().parents[2]



@pytest.mark.parametrize("args, needle", [
    (["--speed", "0.1"], "--speed"), (["--speed", "31"], "--speed"), (["--speed", "abc"], "--speed"),
    (["--speed", "nan"], "--speed"), (["--speed", "3", "--step-by-step"], "--step-by-step"),
    (["--speed", "3", "--map", str(ROOT / "geofences" / "unmapped_wall_cup.json")], "--sensing sensors"),
    (["--speed", "3", "--map", str(ROOT / "geofences" / "fleet_square4.json")], "fleet"),
])
def test_demo_refuses_a_bad_speed_in_one_line(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, lines = run_cli(["demo", *args], capsys)
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [["--speed", "0"], ["--speed", "1e9"], ["--speed", "x"],
                                  ["--speed", "2", "--sensing", "sensors"]])
def test_fly_refuses_a_bad_speed_before_connecting(args, capsys, tmp_path, monkeypatch):
    import socket

    monkeypatch.chdir(tmp_path)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        code, lines = run_cli(["fly", "--connect", f"udpout:127.0.0.1:{s.getsockname()[1]}", "--goal-ne", "10,0", *args],
                           capsys)
        assert code == 2 and len(lines) == 1 and "--speed" in lines[0], lines
        with pytest.raises(BlockingIOError):
            s.recvfrom(4096)  # nothing was sent to the "vehicle"
    assert list(tmp_path.iterdir()) == []


def test_speed_and_step_by_step_reach_the_flight(capsys, tmp_path, monkeypatch):
    seen = capture_demo_missions(monkeypatch)
    monkeypatch.chdir(tmp_path)
    for args, speed, continuous in ((["--speed", "3.5"], 3.5, True), ([], None, True), (["--step-by-step"], None, False)):
        code, _ = run_cli(["demo", "--quiet", *args], capsys)
        assert code == 130
        assert seen[-1].cruise.speed_mps == speed and seen[-1].cruise.continuous is continuous
