"""The README's pair for a fleet, as processes: `beeline sim --vehicles 2` and `beeline fly --fleet`
over loopback UDP (docs/fleet.md). Two vehicles swap homes head-on; both arrive, exit 0; the
mock fleet's own truth (its stop line) says the separation held."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.processes import read_lines

pytestmark = [pytest.mark.timeout(240), pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


def test_sim_vehicles_and_fly_fleet_swap_two_homes_head_on(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    sim = subprocess.Popen([sys.executable, "-m", "companion.app.cli", "sim", "--vehicles", "2", "--fleet-spacing", "40",
                            "--speedup", "10", "--listen", "udp:127.0.0.1:0", "--out", "none"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        lines = read_lines(sim, 2, timeout_s=30.0)
        assert len(lines) == 2 and all(ln.startswith("SIM LISTEN") for ln in lines), lines
        ports = [int(ln.split()[3]) for ln in lines]
        fleet = tmp_path / "fleet.json"
        fleet.write_text(json.dumps({"separation_m": 5, "vehicles": [
            {"name": "west", "connect": f"udpout:127.0.0.1:{ports[0]}", "goal_ne": [0, 40]},
            {"name": "east", "connect": f"udpout:127.0.0.1:{ports[1]}", "goal_ne": [0, -40]}]}))
        fly = subprocess.run([sys.executable, "-m", "companion.app.cli", "fly", "--fleet", str(fleet), "--allow-no-fences",
                              "--time-scale", "10", "--log", str(tmp_path / "f.jsonl")],
                             capture_output=True, text=True, env=env, cwd=ROOT, timeout=200)
        assert fly.returncode == 0, (fly.stdout[-2000:], fly.stderr[-2000:])
        assert "fleet minimum separation" in fly.stdout and "held" in fly.stdout
        assert (tmp_path / "f.west.jsonl").is_file() and (tmp_path / "f.east.jsonl").is_file()
    finally:
        sim.send_signal(signal.SIGINT)
        try:
            _out, err = sim.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            sim.kill()
            _out, err = sim.communicate()
    assert sim.returncode == 0, err
    m = re.search(r"min separation ([0-9.]+) m", err)
    assert m is not None, err
    assert float(m.group(1)) >= 5.0, err
