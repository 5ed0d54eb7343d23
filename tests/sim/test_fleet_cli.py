"""`python -m sim --vehicles N` and `--traffic FILE` (sim/fleet/fleet_cli.py): start lines, clean stop, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

from sim import SimProcess
from sim.cli import build_parser, config_from_args, main
from sim.world.fences import Origin
from sim.fleet.fleet_cli import fleet_configs
from sim.log import read_log
from tests.processes import read_lines

MAV = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[2]
LAT0, LON0 = 47.3977, 8.5456


def _traffic_file(tmp_path: Path, obj: object | None = None) -> str:
    p = tmp_path / "traffic.json"
    p.write_text(json.dumps(obj if obj is not None else {"aircraft": [
        {"icao": "C0FFEE", "callsign": "D-EABC", "track": [[0, LAT0 + 0.001, LON0, 700], [1e4, LAT0 + 0.001, LON0, 700]]}]}),
        encoding="utf-8")
    return str(p)


@pytest.mark.timeout(60)
def _ask_for_adsb(m, sysid: int) -> None:
    """ArduPilot forwards ADS-B only when asked (SRn_ADSB defaults to 0): the default rate, please."""
    mav = mavutil.mavlink
    m.mav.command_long_send(sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mav.MAVLINK_MSG_ID_ADSB_VEHICLE, 0,
                            0, 0, 0, 0, 0)


def test_three_vehicles_print_one_line_each_and_stop_cleanly_on_sigint(tmp_path):
    log = tmp_path / "fleet.jsonl"
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "sim", "--vehicles", "3", "--listen", "udp:127.0.0.1:0",
                             "--out", "none", "--speedup", "5", "--log", str(log), "--traffic", _traffic_file(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        lines = read_lines(proc, 3)
        assert len(lines) == 3 and all(line.startswith("SIM LISTEN 127.0.0.1 ") for line in lines), lines
        parsed = [line.split() for line in lines]
        assert [int(p[4]) for p in parsed] == [1, 2, 3] and len({int(p[3]) for p in parsed}) == 3
        port3 = int(parsed[2][3])
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port3}", source_system=255)
        try:
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            assert hb is not None and hb.get_srcSystem() == 3
            _ask_for_adsb(m, 3)
            adsb = m.recv_match(type="ADSB_VEHICLE", blocking=True, timeout=5)
            assert adsb is not None and adsb.ICAO_address == 0xC0FFEE and adsb.callsign == "D-EABC  "
        finally:
            m.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=5)
    assert proc.returncode == 0, err
    assert out == ""
    err_lines = [line for line in err.splitlines() if line.strip()]
    assert len(err_lines) == 1 and err_lines[0].startswith("sim fleet: min separation 10.00 m (1-2"), err
    assert "breaches {1: 0, 2: 0, 3: 0}" in err_lines[0]
    recs = read_log(log)
    assert recs[0]["event"] == "fleet_start" and [v["sysid"] for v in recs[0]["vehicles"]] == [1, 2, 3]
    assert recs[-1]["event"] == "fleet_stop" and recs[-1]["min_separation_m"] == pytest.approx(10.0, abs=0.01)
    assert all(d is not None and d > 100 for d in recs[-1]["min_traffic_m"].values())


@pytest.mark.timeout(60)
def test_one_vehicle_keeps_todays_start_line_and_publishes_traffic(tmp_path):
    with SimProcess(["--listen", "udp:127.0.0.1:0", "--out", "none", "--traffic", _traffic_file(tmp_path)]) as p:
        host, port = p.listen_address  # "SIM LISTEN HOST PORT", exactly two fields after the prefix
        m = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255)
        try:
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            assert m.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
            _ask_for_adsb(m, 1)
            adsb = m.recv_match(type="ADSB_VEHICLE", blocking=True, timeout=5)
            assert adsb is not None and adsb.ICAO_address == 0xC0FFEE and adsb.get_srcSystem() == 1
        finally:
            m.close()
    assert p.returncode == 0


def test_fleet_configs_shift_instances_sysids_and_homes():
    ns = build_parser().parse_args(["--vehicles", "3", "--sysid", "5", "-I", "1", "--listen", "udp:127.0.0.1:5760",
                                    "--fleet-spacing", "25", "--seed", "7"])
    cfgs = fleet_configs(ns, config_from_args(ns), None)
    assert [c.sysid for c in cfgs] == [5, 6, 7] and [c.seed for c in cfgs] == [7, 8, 9]
    assert [c.listen for c in cfgs] == [("127.0.0.1", 5770), ("127.0.0.1", 5780), ("127.0.0.1", 5790)]
    assert [c.out_targets for c in cfgs] == [(("127.0.0.1", 14560),), (("127.0.0.1", 14570),), (("127.0.0.1", 14580),)]
    o = Origin(*cfgs[0].home[:3])
    for i, c in enumerate(cfgs):
        n, e = o.to_ne(c.home[0], c.home[1])
        assert (n, e) == (pytest.approx(0.0, abs=1e-6), pytest.approx(25.0 * i, abs=1e-6))
        assert c.log_path is None and c.home[2] == cfgs[0].home[2]
    shared = build_parser().parse_args(["--vehicles", "2", "--out", "udp:127.0.0.1:14600"])
    assert {c.out_targets for c in fleet_configs(shared, config_from_args(shared), None)} == {(("127.0.0.1", 14600),)}
    single = build_parser().parse_args(["--log", "x.jsonl"])
    assert fleet_configs(single, config_from_args(single), None) == [config_from_args(single)]


@pytest.mark.parametrize("argv, names", [
    (["--vehicles", "0"], "--vehicles"),
    (["--vehicles", "65"], "--vehicles"),
    (["--vehicles", "two"], "--vehicles"),
    (["--vehicles", "3", "--sysid", "254"], "--vehicles 3 with --sysid 254"),
    (["--vehicles", "2", "-I", "253", "--listen", "udp:127.0.0.1:63000"], "--vehicles 2 with -I 253: port 65540"),
    (["--vehicles", "2", "--signing-key", "00" * 32, "--signing-state", "/tmp/state.json"], "--signing-state"),
    (["--separation", "0"], "--separation"),
    (["--fleet-spacing", "-1"], "--fleet-spacing"),
    (["--traffic", "/nonexistent/traffic.json"], "--traffic: /nonexistent/traffic.json: cannot read"),
])
def test_bad_fleet_options_exit_2_with_one_line_and_nothing_bound(argv, names, capsys):
    assert main(["--out", "none", *argv]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""  # no SIM LISTEN: nothing was bound
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and names in lines[0], cap.err


@pytest.mark.parametrize("obj, key", [
    ({"aircraft": [{"icao": "A1", "track": [[0, 47, 8, 500]]}]}, "aircraft[0].track"),
    ({"aircraft": [{"icao": "A1", "track": [[0, 47, 8, 500], [1, 47, 8, 500]]},
                   {"icao": "ZZ", "track": [[0, 47, 8, 500], [1, 47, 8, 500]]}]}, "aircraft[1].icao"),
    ({"planes": []}, "aircraft: missing"),
])
def test_bad_traffic_file_exit_2_naming_option_file_and_key(tmp_path, obj, key, capsys):
    path = _traffic_file(tmp_path, obj)
    assert main(["--out", "none", "--vehicles", "2", "--traffic", path]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert cap.out == "" and len(lines) == 1
    assert f"--traffic: {path}: {key}" in lines[0], lines[0]


def test_help_documents_the_fleet_options(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for opt in ("--vehicles", "--fleet-spacing", "--separation", "--traffic", "SIM LISTEN HOST PORT SYSID"):
        assert opt in text, opt
