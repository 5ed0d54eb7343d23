"""Bad input through the `beeline` entry point (issue 9 item 5, SPEC §8): exit 2, ONE line on
stderr naming the option or file and the limit, nothing written, no directory created, and for
`beeline fly` checked before anything connects (a UDP socket standing in for the vehicle must
receive nothing). Also: limits on sizes and files, `fly --log` never destroying a file, and an
ExceptionGroup out of a TaskGroup reported as its one error."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from companion.app.cli import main
from companion.errors import ConfigError

pytestmark = pytest.mark.timeout(120)

ROOT = Path(__file__).resolve().parents[1]
MAP1 = str(ROOT / "geofences" / "map1.json")
MAP1_GEOJSON = str(ROOT / "geofences" / "map1.geojson")


def run_main(args: list[str], capsys) -> tuple[int, list[str], str]:
    """``beeline ARGS`` in this process: (exit code, non-empty stderr lines, stdout)."""
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    code = info.value.code if isinstance(info.value.code, int) else (0 if info.value.code is None else 1)
    return code, [ln for ln in err.splitlines() if ln.strip()], out


def assert_one_line(code: int, lines: list[str], *needles: str) -> None:
    assert code == 2, (code, lines)
    assert len(lines) == 1, lines
    for n in needles:
        assert n in lines[0], (n, lines[0])


def listing(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    """An empty current directory: after a refused command it must still be empty."""
    d = tmp_path / "cwd"
    d.mkdir()
    monkeypatch.chdir(d)
    return d


# ---------------------------------------------------------------------------- plan
@pytest.mark.parametrize("args, needles", [
    (["--seed", "-1"], ["--seed", ">= 0"]),
    (["--bees", "99999999999"], ["--bees", "10000"]),
    (["--iters", "10001"], ["--iters", "10000"]),
    (["--max-steps", "100001"], ["--max-steps", "100000"]),
    (["--out", "missing/dir/m.plan"], ["--out", "missing/dir", "does not exist"]),
    (["--plot", "missing/dir/p.png"], ["--plot", "missing/dir", "does not exist"]),
    (["--out", "."], ["--out"]),
    (["--alt", "1e9"], ["--alt", "(0, 1000]"]),  # was written into the mission (issue 28)
    (["--alt", "-5"], ["--alt", "(0, 1000]"]),
    (["--bees", "abc"], ["--bees"]),          # click's own error: one line too, not a box
    (["--no-such-option"], ["--no-such-option"]),
])
def test_plan_bad_input(workdir, capsys, args, needles):
    code, lines, out = run_main(["plan", MAP1, *args], capsys)
    assert_one_line(code, lines, *needles)
    assert listing(workdir) == set(), "nothing written, no directory created"
    assert out == ""


def test_plan_refuses_more_zones_than_the_planner_takes_with_the_number(workdir, capsys):
    from companion.planning.config import MAX_OBSTACLES

    n = MAX_OBSTACLES + 1
    obstacles = [[10 + (i % 100) * 0.5, 10 + (i // 100) * 0.5, 10.2 + (i % 100) * 0.5, 10.2 + (i // 100) * 0.5]
                 for i in range(n)]
    p = workdir.parent / "many.json"
    p.write_text(json.dumps({"frame": "local_ned", "bounds": [0, 0, 100, 100], "start": [1, 1], "goal": [99, 99],
                             "obstacles": obstacles}))
    code, lines, _ = run_main(["plan", str(p), "--out", "m.plan"], capsys)
    assert_one_line(code, lines, str(p), f"{n} zones", str(MAX_OBSTACLES))
    assert listing(workdir) == set()


def test_a_scenario_reaching_beyond_the_local_frame_is_refused_with_its_bounds(workdir, capsys):
    """Bounds 1e12 m wide ended in numpy's "array is too big" traceback (issue 28): now one line
    naming the file and 'bounds', nothing written."""
    p = workdir.parent / "huge.json"
    p.write_text(json.dumps({"frame": "local_ned", "bounds": [0, 0, 1e12, 1e12], "start": [15, 15], "goal": [60, 60],
                             "obstacles": [[30, 30, 40, 40]]}))
    code, lines, _ = run_main(["plan", str(p), "--out", "m.plan"], capsys)
    assert_one_line(code, lines, str(p), "bounds", "1000 km")
    assert listing(workdir) == set()


def test_a_fence_file_with_more_zones_than_the_loading_limit_is_refused(workdir, capsys, monkeypatch):
    from companion.geo.formats import _common

    monkeypatch.setattr(_common, "MAX_ZONES", 10)  # the same check as at 100 000, without the big file
    for path in (MAP1, MAP1_GEOJSON):  # scenario (20 rectangles) and GeoJSON (21 zones)
        code, lines, _ = run_main(["fences", "show", path], capsys)
        assert_one_line(code, lines, path, "zones", "at most 10")


def test_an_oversized_file_is_refused_before_it_is_parsed(workdir, capsys, monkeypatch):
    from companion.geo.formats import _common

    monkeypatch.setattr(_common, "MAX_FILE_BYTES", 1000)
    code, lines, _ = run_main(["plan", MAP1_GEOJSON], capsys)
    assert_one_line(code, lines, MAP1_GEOJSON, "larger than the limit")


def test_the_shipped_and_real_files_are_within_the_limits():
    from companion.geo.formats import _common, load_fences
    from companion.planning.config import MAX_OBSTACLES

    files = [p for d in (ROOT / "geofences", ROOT / "tests" / "data", Path("/work/shared/real_files"))
             if d.is_dir() for p in d.rglob("*") if p.is_file()]
    assert files
    for p in files:
        assert p.stat().st_size <= _common.MAX_FILE_BYTES
    for p in (ROOT / "geofences").glob("*.json"):
        assert len(load_fences(p).zones) <= MAX_OBSTACLES


# ---------------------------------------------------------------------------- fences
def test_fences_convert_into_a_missing_directory(workdir, capsys):
    code, lines, _ = run_main(["fences", "convert", MAP1, "missing/dir/x.geojson"], capsys)
    assert_one_line(code, lines, "missing/dir/x.geojson", "does not exist")
    assert listing(workdir) == set()


def test_fences_show_plot_into_a_missing_directory(workdir, capsys):
    code, lines, _ = run_main(["fences", "show", MAP1, "--plot", "missing/p.png"], capsys)
    assert_one_line(code, lines, "--plot", "does not exist")
    assert listing(workdir) == set()


# ---------------------------------------------------------------------------- fly
@pytest.fixture
def vehicle_port():
    """A UDP socket where a vehicle would be: anything the companion sends would land here."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    yield s
    s.close()


def _received(s: socket.socket) -> bool:
    try:
        s.recvfrom(4096)
        return True
    except BlockingIOError:
        return False


FLY_CASES = [
    (["--upload-fences", "--fence-storage", "4"], ["--fence-storage", "5..65535 bytes"]),
    (["--standoff", "-0.5"], ["--standoff", "[0, 10] m"]),
    (["--standoff", "nan"], ["--standoff"]),
    (["--log", "missing/dir/f.jsonl"], ["--log", "does not exist"]),
    (["--fences", "missing.json"], ["--fences", "missing.json", "no such file"]),
    (["--mission", "missing"], ["--mission", "missing", "no such file"]),
    (["--goal", "95,500"], ["--goal", "LAT,LON"]),
    (["--ready-timeout", "-1"], ["--ready-timeout", "(0, 3600]"]),
    (["--rate", "1"], ["--rate", "Hz"]),
    (["--rate", "1e9"], ["--rate", "50"]),
    (["--alt", "0"], ["--alt", "m"]),
    (["--alt", "nan"], ["--alt", "finite"]),
    (["--acceptance", "0"], ["--acceptance"]),
    (["--margin", "-1"], ["--margin"]),
    (["--link-loss-timeout", "0"], ["--link-loss-timeout"]),
    (["--time-scale", "0"], ["--time-scale"]),
    (["--time-scale", "inf"], ["--time-scale"]),
    (["--sysid", "0"], ["--sysid", "255"]),
    (["--stuck-retries", "-1"], ["--stuck-retries"]),
    (["--seed", "-1"], ["--seed"]),
    (["--bees", "99999999999"], ["--bees", "10000"]),
    (["--goal-ne", "3.4e38,0"], ["--goal-ne", "km"]),
]


@pytest.mark.parametrize("args, needles", FLY_CASES)
def test_fly_bad_input_is_refused_before_connecting(workdir, capsys, vehicle_port, args, needles):
    port = vehicle_port.getsockname()[1]
    goal = [] if any(a in args for a in ("--goal", "--mission", "--goal-ne")) else ["--goal-ne", "10,0"]
    code, lines, out = run_main(["fly", "--connect", f"udpout:127.0.0.1:{port}", "--ready-timeout", "1", *goal, *args]
                                if "--ready-timeout" not in args else
                                ["fly", "--connect", f"udpout:127.0.0.1:{port}", *goal, *args], capsys)
    assert_one_line(code, lines, *needles)
    assert not _received(vehicle_port), "the companion talked to the vehicle before refusing its input"
    assert listing(workdir) == set()


def test_fly_never_destroys_an_existing_log(workdir, capsys, vehicle_port):
    port = vehicle_port.getsockname()[1]
    log = workdir / "flight.jsonl"
    log.write_text('{"kind": "start", "precious": true}\n')
    code, lines, _ = run_main(["fly", "--connect", f"udpout:127.0.0.1:{port}", "--goal-ne", "10,0", "--log", str(log),
                               "--ready-timeout", "1"], capsys)
    assert_one_line(code, lines, "--log", "exists", "--overwrite-log")
    assert log.read_text() == '{"kind": "start", "precious": true}\n'
    assert not _received(vehicle_port)
    assert listing(workdir) == {"flight.jsonl"}


def test_fly_overwrite_log_replaces_it_when_asked(workdir, capsys, vehicle_port):
    port = vehicle_port.getsockname()[1]
    log = workdir / "flight.jsonl"
    log.write_text('{"kind": "start", "precious": true}\n')
    code, _, _ = run_main(["fly", "--connect", f"udpout:127.0.0.1:{port}", "--goal-ne", "10,0", "--log", str(log),
                           "--overwrite-log", "--ready-timeout", "0.5", "--quiet"], capsys)
    from companion.exits import EXIT_LINK

    assert code == EXIT_LINK  # no vehicle answered: the flight ran (and its log was replaced)
    text = log.read_text()
    assert "precious" not in text and '"kind": "end"' in text


# ---------------------------------------------------------------------------- experiment
@pytest.mark.parametrize("args, needles", [
    (["--seed", "-1"], ["--seed"]),
    (["--workers", "100000"], ["--workers", "256"]),
    (["--runs", "1000000000"], ["--runs", "100000"]),
])
def test_experiment_bad_input(workdir, capsys, args, needles):
    code, lines, _ = run_main(["experiment", "table1", "--quick", "--executor", "inline", "--out", "res", *args], capsys)
    assert_one_line(code, lines, *needles)
    assert listing(workdir) == set()


# ---------------------------------------------------------------------------- exception groups
def test_first_error_unwraps_nested_groups():
    import asyncio

    from companion.flight.errors import LinkLost
    from companion.unwrap import first_error

    inner = LinkLost("the link is gone")
    group = ExceptionGroup("outer", [ExceptionGroup("inner", [RuntimeError("bug"), inner])])
    assert first_error(group) is inner  # a BeelineError wins over an unknown leaf
    assert isinstance(first_error(BaseExceptionGroup("g", [asyncio.CancelledError(), KeyboardInterrupt()])), KeyboardInterrupt)
    bug = TypeError("x")
    assert first_error(BaseExceptionGroup("g", [asyncio.CancelledError(), bug])) is bug
    plain = ValueError("v")
    assert first_error(plain) is plain


def test_an_exception_group_from_a_command_is_one_line_with_the_errors_exit_code(capsys, monkeypatch):
    from companion.app import fly
    from companion.exits import EXIT_LINK
    from companion.flight.errors import LinkLost

    def boom(*_, **__):
        raise ExceptionGroup("unhandled errors in a TaskGroup", [LinkLost("the vehicle's heartbeat stopped")])

    monkeypatch.setattr(fly, "run_flight", boom)  # after the options are checked: what escapes the command
    code, lines, _ = run_main(["fly", "--connect", "udpout:127.0.0.1:9", "--goal-ne", "1,1"], capsys)
    assert code == EXIT_LINK and lines == ["error: the vehicle's heartbeat stopped"]

    def config(*_, **__):
        raise ExceptionGroup("g", [ConfigError("--alt must be in (0, 1000] m")])

    monkeypatch.setattr(fly, "run_flight", config)
    code, lines, _ = run_main(["fly", "--connect", "udpout:127.0.0.1:9", "--goal-ne", "1,1"], capsys)
    assert code == 2 and lines == ["error: --alt must be in (0, 1000] m"]


def test_fly_command_unwraps_a_group_raised_inside_the_flight(capsys, monkeypatch):
    from companion.app.fly import fly
    from companion.exits import EXIT_PILOT
    from companion.flight import commands
    from companion.flight.errors import ModeChangedByPilot

    async def flight(opts, **_):
        raise ExceptionGroup("unhandled errors in a TaskGroup", [ModeChangedByPilot("LOITER", "GUIDED")])

    monkeypatch.setattr(commands, "fly_async", flight)
    code = fly(connect="udpout:127.0.0.1:9", goal_ne="1,1", quiet=True)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == EXIT_PILOT and len(lines) == 1 and "left GUIDED" in lines[0]


# ---------------------------------------------------------------------------- the real entry point
def test_the_installed_entry_point_gives_one_line_too(tmp_path):
    r = subprocess.run([sys.executable, "-m", "companion.app.cli", "plan", MAP1, "--seed", "-1"], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path, env={**os.environ, "COLUMNS": "40"})
    assert r.returncode == 2 and r.stderr.strip().splitlines() == ["error: --seed must be an integer >= 0, got -1"]
    assert r.stdout == "" and list(tmp_path.iterdir()) == []
