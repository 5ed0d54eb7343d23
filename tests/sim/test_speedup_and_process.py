"""Speedup invariance of the trajectory, `python -m sim` as a subprocess, the CLI, and sim's import hygiene."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from sim import SimProcess, free_udp_port
from sim.cli import build_parser, main

MAV = mavutil.mavlink
SIM_DIR = Path(__file__).resolve().parents[2] / "sim"


def _mission(lat0, lon0, north_m_deg):
    return [
        dict(command=22, frame=3, x=0, y=0, z=5.0),
        dict(command=16, frame=3, x=int(round((lat0 + north_m_deg) * 1e7)), y=int(round(lon0 * 1e7)), z=5.0),
        dict(command=21, frame=3, x=0, y=0, z=0.0),
    ]


def _fly_auto(threaded_vehicle, client_factory, speedup):
    v = threaded_vehicle(dialect="px4", speedup=speedup)
    c = client_factory(v.listen_address[1])
    lat0, lon0 = v.origin.lat_deg, v.origin.lon_deg
    assert c.upload(_mission(lat0, lon0, 0.00009), MAV.MAV_MISSION_TYPE_MISSION) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    t0 = time.monotonic()
    assert c.command(MAV.MAV_CMD_MISSION_START, 0, 0) == 0
    v.wait_until_blocking(lambda s: s.landed and not s.armed and s.time_s > 1.0, 120)
    wall = time.monotonic() - t0
    tr = np.array(v.track)
    i = int(np.nonzero(tr[:, 3] < -0.5)[0][0])  # align on the moment the climb passes 0.5 m
    (t_a, d_a), (t_b, d_b) = tr[i - 1, [0, 3]], tr[i, [0, 3]]
    t_cross = t_a + (-0.5 - d_a) / (d_b - d_a) * (t_b - t_a)
    landed = int(np.nonzero(tr[:, 3] < -1e-6)[0][-1]) + 1
    return tr[: landed + 1] - np.array([t_cross, 0, 0, 0]), wall


@pytest.mark.timeout(120)
def test_speedup_20_flies_the_same_trajectory_as_speedup_1(threaded_vehicle, client_factory, capsys):
    slow, wall_slow = _fly_auto(threaded_vehicle, client_factory, 1.0)
    fast, wall_fast = _fly_auto(threaded_vehicle, client_factory, 20.0)
    assert slow[-1, 1] > 8.5  # flew ~10 m north then landed
    t = np.arange(0.0, min(slow[-1, 0], fast[-1, 0]), 0.05)
    for k in (1, 2, 3):
        a, b = np.interp(t, slow[:, 0], slow[:, k]), np.interp(t, fast[:, 0], fast[:, k])
        assert np.max(np.abs(a - b)) < 0.5, (k, np.max(np.abs(a - b)))
    assert abs(slow[-1, 0] - fast[-1, 0]) < 0.5
    with capsys.disabled():
        print(f"\n[speedup] sim flight {slow[-1, 0]:.1f} s: wall {wall_slow:.2f} s at x1, {wall_fast:.2f} s at x20 "
              f"(ratio {wall_slow / wall_fast:.1f})")


@pytest.mark.timeout(60)
def test_sim_process_start_line_sigint_and_log(tmp_path):
    log = tmp_path / "truth.jsonl"
    out_port = free_udp_port()
    with SimProcess(["--dialect", "px4", "--listen", "udp:127.0.0.1:0", "--out", f"udp:127.0.0.1:{out_port}",
                     "--speedup", "5", "--log", str(log), "--param", "MIS_TAKEOFF_ALT=4"]) as p:
        host, port = p.listen_address
        assert host == "127.0.0.1" and port > 0
        m = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255)
        try:
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            assert hb is not None and hb.autopilot == MAV.MAV_AUTOPILOT_PX4
            m.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
            pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
            assert pv is not None and pv.param_value == 4.0
        finally:
            m.close()
        time.sleep(0.5)
    assert p.returncode == 0
    recs = [json.loads(line) for line in log.read_text().splitlines()]
    assert recs[0]["event"] == "start" and recs[-1]["event"] == "stop"
    states = [r for r in recs if "event" not in r]
    assert len(states) > 10 and {"t_s", "north_m", "east_m", "down_m", "armed", "mode"} <= set(states[0])


def test_cli_help_documents_every_option(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for opt in ("--dialect", "--out", "--listen", "--instance", "--sysid", "--home", "--speedup", "--fences",
                "--log", "--loss", "--latency", "--outage", "--reject-arm", "--gps-glitch", "--signing-key",
                "--require-signing", "--param", "-v"):
        assert opt in text, opt


@pytest.mark.parametrize("argv", [["--dialect", "inav"], ["--loss", "2"], ["--home", "1,2"], ["--outage", "x"],
                                  ["--signing-key", "abcd"], ["--require-signing"], ["--param", "X"],
                                  ["--fences", "/nonexistent/fence.geojson", "--out", "none"]])
def test_cli_bad_options_exit_2(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.strip()


def test_cli_instance_offsets_ports():
    from sim.cli import config_from_args
    cfg = config_from_args(build_parser().parse_args(["--dialect", "px4", "-I", "2", "--listen", "udp:127.0.0.1:18570"]))
    assert cfg.out_targets == (("127.0.0.1", 14560),) and cfg.listen == ("127.0.0.1", 18590)
    cfg = config_from_args(build_parser().parse_args(["--out", "none"]))
    assert cfg.out_targets == ()


def test_python_m_sim_help_runs():
    r = subprocess.run([sys.executable, "-m", "sim", "--help"], capture_output=True, text=True, timeout=30,
                       cwd=SIM_DIR.parent)
    assert r.returncode == 0 and "--signing-key" in r.stdout


def test_sim_never_imports_companion():
    bad = []
    for path in sorted(SIM_DIR.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            bad += [f"{path.name}: {n}" for n in names if n == "companion" or n.startswith("companion.")]
    assert not bad, bad
    # and at run time: importing sim loads nothing from companion
    r = subprocess.run([sys.executable, "-c", "import sys, sim, sim.cli, sim.vehicle; "
                        "print(any(m == 'companion' or m.startswith('companion.') for m in sys.modules))"],
                       capture_output=True, text=True, timeout=30, cwd=SIM_DIR.parent)
    assert r.stdout.strip() == "False", r.stderr
