"""`beeline demo` with the mock vehicle's faults: every option is checked before anything flies
(exit 2, one line on stderr, nothing written), a fault is shown handled, and a breach is never 0.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.app import demo as demo_mod
from companion.app.demo import demo as demo_command
from companion.exits import EXIT_BAD_INPUT, EXIT_BREACH, EXIT_FAILED, EXIT_LINK, EXIT_OK
from companion.flight.demo import DemoFaults, DemoResult, parse_faults
from companion.flight.mission import MissionResult


@pytest.fixture
def no_flight(monkeypatch):
    """Any attempt to start the vehicle fails the test: bad input must be refused before it."""
    async def boom(*a, **k):
        raise AssertionError("run_demo was called: the option was not checked before the flight")

    monkeypatch.setattr(demo_mod, "run_demo", boom)


def _small_map(tmp_path):
    p = tmp_path / "small.json"
    p.write_text(json.dumps({"frame": "local_ned", "origin": [-33.86, -70.65, 550.0], "bounds": [0, 0, 60, 60],
                             "start": [5, 5], "goal": [50, 45], "obstacles": [[20, 15, 30, 35]]}))
    return p


@pytest.mark.parametrize("opts,names", [
    ({"out": "/nonexistent-dir/x.png"}, "--out"),
    ({"log": "/nonexistent-dir/f.jsonl"}, "--log"),
    ({"speedup": "0"}, "--speedup"),
    ({"speedup": "1e9"}, "--speedup"),
    ({"speedup": "fast"}, "--speedup"),
    ({"dialect": "inav"}, "--dialect"),
    ({"map": "/nonexistent-dir/m.json"}, "--map"),
    ({"seed": "-1"}, "--seed"),
    ({"alt": "-5"}, "--alt"),
    ({"loss": "1.5"}, "--loss"),
    ({"loss": "nan"}, "--loss"),
    ({"latency": "-3"}, "--latency"),
    ({"outage": "5"}, "--outage"),
    ({"outage": "5,0"}, "--outage"),
    ({"outage": "-1,2"}, "--outage"),
    ({"gps_glitch": "inf"}, "--gps-glitch"),
])
def test_bad_demo_options_exit_2_before_the_flight(opts, names, no_flight, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    kw = {"map": str(_small_map(tmp_path)), "out": str(tmp_path / "ok.png"), **opts}
    assert demo_command(**kw) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error:") and names in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.json"]  # nothing written


@pytest.mark.parametrize("content", [b"\x00\x01\xff\xfe binary", b'{"frame": "local_ned", "obstacles": [[0, 0'])
def test_a_bad_map_exits_2_before_the_flight(content, no_flight, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_bytes(content)
    assert demo_command(map=str(bad), out=str(tmp_path / "x.png")) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.json" in err and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_the_cli_takes_the_fault_options(tmp_path):
    """Through the real command line (typer): a bad value is one line and exit 2."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "companion.cli", "demo", "--loss", "2", "--out", str(tmp_path / "x.png")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == EXIT_BAD_INPUT
    assert r.stderr.strip().count("\n") == 0 and "--loss" in r.stderr
    assert not (tmp_path / "x.png").exists()


def test_parse_faults_maps_to_the_vehicle_config():
    f = parse_faults("0.2", "150", "12.5,3", "20")
    assert f == DemoFaults(0.2, 150.0, (12.5, 3.0), 20.0)
    assert f.vehicle_overrides() == {"loss": 0.2, "latency_ms": 150.0, "outage": (12.5, 3.0), "gps_glitch_at_s": 20.0}
    assert parse_faults().vehicle_overrides() == {}
    from sim import VehicleConfig

    VehicleConfig(**f.vehicle_overrides())  # the vehicle accepts what the demo accepts


@pytest.mark.parametrize("flight_code,reached,breaches,expected", [
    (EXIT_OK, True, 0, EXIT_OK),
    (EXIT_OK, True, 2, EXIT_BREACH),     # the companion believed it succeeded; the vehicle counted a breach
    (EXIT_OK, False, 0, EXIT_FAILED),
    (EXIT_LINK, False, 1, EXIT_LINK),
])
def test_the_demo_exit_code_is_never_0_with_a_breach(flight_code, reached, breaches, expected):
    res = DemoResult(MissionResult(reached=reached, exit_code=flight_code), breaches, np.zeros((0, 2)), None, (0, 0, 0))
    assert res.exit_code == expected
    assert (res.exit_code == EXIT_OK) == (reached and breaches == 0 and flight_code == EXIT_OK)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_demo_with_an_outage_shows_the_companion_handling_it(tmp_path, capsys):
    """A 4 s outage (longer than the 3 s link-loss time) mid-flight: the summary lists the
    companion's link_lost / link_back events; the exit code is the flight's, 0 only without breach."""
    # the outage at t = 45 s (vehicle time) comes after wait_ready even on a busy host with a lossy
    # link (its nine stream requests, a lost one retried, cost seconds of vehicle time at speedup
    # 10), and the route is long enough (about 60 s of flight) that it falls in the flight
    p = tmp_path / "long.json"
    p.write_text(json.dumps({"frame": "local_ned", "origin": [-33.86, -70.65, 550.0], "bounds": [0, 0, 240, 240],
                             "start": [5, 5], "goal": [225, 215], "obstacles": [[60, 50, 90, 110]]}))
    code = demo_command(map=str(p), dialect="ardupilot", speedup="10", out=str(tmp_path / "t.png"),
                        quiet=True, outage="45,4", loss="0.05", latency="10")
    out = capsys.readouterr().out
    assert "what the companion did:" in out
    assert "link_lost" in out and "link_back" in out
    assert "outage 4 s at t = 45 s" in out
    line = next(ln for ln in out.splitlines() if "fence breaches (vehicle)" in ln)
    breaches = int(line.split("│")[2])
    assert code != EXIT_OK or breaches == 0
