"""The README's commands run as written (issue 15, item 2).

Every command of the README's ```bash blocks is extracted and either run here — offline ones
(plan, fences show, --help, --version), the demo, and the `beeline sim` + `beeline fly` pair on
loopback with only the port adapted — or skipped for a stated reason (installs, the test suite
itself, the long experiments). A README command this file does not know fails the test, so the
README and this test change together.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CLI = [sys.executable, "-m", "companion.app.cli"]

#: Commands not run here, and why.
SKIPPED = {
    "pip install": "installs packages",
    "python3 -m pytest": "the test suite itself",
    "beeline experiment": "minutes on all cores (tests/experiments runs the quick versions)",
    "beeline bench": "minutes (tests/stress and tests/suite run the quick versions)",
}
#: Exit codes other than 0 that the README states for a command.
EXPECTED = {
    "beeline plan geofences/map1.json --profile paper --plot map1.png": 1,   # seed 0 gives up (README)
    "beeline plan geofences/map2.json --profile safe": 1,                    # the cup trap (README)
    "beeline plan geofences/map1.json --profile paper --weights 0.9,0.1,0.1 --out cut.plan": 1,  # refused (README)
}
OFFLINE = ("beeline plan ", "beeline fences show ", "beeline fences convert ", "beeline --help", "beeline --version")


def readme_commands() -> list[str]:
    """The shell commands of the README's ```bash blocks: one per line or per `&&` part, comments dropped."""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    out = []
    for block in blocks:
        for line in block.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if not line or line.startswith("#"):
                continue
            out.extend(part.strip() for part in line.split("&&") if part.strip())
    return out


COMMANDS = readme_commands()


def kind(cmd: str) -> str:
    if any(cmd.startswith(p) for p in SKIPPED):
        return "skip"
    if cmd.startswith(OFFLINE) or cmd in ("beeline --help", "beeline --version"):
        return "offline"
    if cmd == "beeline demo" or cmd.startswith("beeline demo --map geofences/"):
        return "demo"
    if cmd.startswith("beeline sim"):
        return "sim"
    if cmd.startswith("beeline fly "):
        return "fly"
    return "unknown"


def run(cmd: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    args = cmd.split()
    assert args[0] == "beeline"
    return subprocess.run(CLI + args[1:], cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A scratch directory holding a copy of geofences/, where the README's relative paths resolve."""
    d = tmp_path_factory.mktemp("readme")
    shutil.copytree(ROOT / "geofences", d / "geofences")
    return d


def test_every_readme_command_is_known():
    assert COMMANDS, "no ```bash block found in README.md"
    unknown = [c for c in COMMANDS if kind(c) == "unknown"]
    assert unknown == [], f"README commands this test does not run or skip: {unknown}"
    assert [c for c in COMMANDS if kind(c) == "sim"], "the README should show the mock vehicle"
    assert [c for c in COMMANDS if kind(c) == "fly"], "the README should show a flight"


@pytest.mark.parametrize("cmd", [c for c in COMMANDS if kind(c) == "offline"])
def test_offline_command_runs_as_written(cmd, workdir):
    r = run(cmd, workdir, timeout=240)
    assert r.returncode == EXPECTED.get(cmd, 0), f"{cmd}: exit {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert "Traceback" not in r.stderr
    for token in cmd.split():
        if token.endswith((".png", ".plan")) and not token.startswith("geofences/") and r.returncode == 0:
            assert (workdir / token).exists(), f"{cmd}: {token} not written"


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.parametrize("cmd", [c for c in COMMANDS if kind(c) == "demo"])
def test_demo_runs_as_written(cmd, workdir):
    r = run(cmd, workdir, timeout=280)
    assert r.returncode == 0, f"{cmd}: exit {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"


def _free_port() -> int:
    from sim.process import free_udp_port

    return free_udp_port()


class Sim:
    """`beeline sim ARGS --out udp:127.0.0.1:PORT` as a subprocess; stopped with SIGTERM."""

    def __init__(self, args: list[str], port: int, cwd: Path) -> None:
        self.proc = subprocess.Popen(CLI + args + ["--out", f"udp:127.0.0.1:{port}"], cwd=cwd, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        line = self.proc.stdout.readline()  # "SIM LISTEN HOST PORT" once bound, or EOF on an error
        if not line.startswith("SIM LISTEN"):
            self.stop()
            raise AssertionError(f"sim did not start: {line!r} {self.proc.stderr.read()[-2000:]}")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(timeout=20)
        finally:
            for f in (self.proc.stdout, self.proc.stderr):
                if f is not None:
                    f.close()


def adapt_port(cmd: str, port: int) -> str:
    """The README's fly command with only the port (and the loopback host) changed."""
    out = re.sub(r"udpin:0\.0\.0\.0:14550\b", f"udpin:127.0.0.1:{port}", cmd)
    assert out != cmd, f"{cmd}: no udpin:0.0.0.0:14550 to adapt"
    return out


README_PAIR_SPEEDUP = 5


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_sim_and_fly_pair_runs_as_written(workdir):
    """The README's `beeline sim` and the `beeline fly` commands after it, as written but for the port and
    the clock: the vehicle at --speedup 5 and the companion at --time-scale 5 (the same flight in vehicle
    time; at 1x this one test took 63 s of the CI's 15 minutes)."""
    sims = [c for c in COMMANDS if kind(c) == "sim"]
    flies = [c for c in COMMANDS if kind(c) == "fly"]
    assert len(sims) == 1
    port = _free_port()
    sim = Sim(sims[0].split()[1:] + ["--speedup", str(README_PAIR_SPEEDUP)], port, workdir)
    try:
        for cmd in flies:
            r = run(adapt_port(cmd, port) + f" --time-scale {README_PAIR_SPEEDUP}", workdir, timeout=280)
            assert r.returncode == 0, f"{cmd}: exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-2000:]}"
            if "--dry-run" in cmd:
                assert "route planned" in r.stdout
            else:
                assert "goal reached" in r.stdout
            for token in cmd.split():
                if token.endswith(".png"):
                    assert (workdir / token).exists()
    finally:
        assert sim.stop() == 0


@pytest.mark.timeout(120)
def test_vehicle_outside_the_map_is_one_line_exit_2(workdir):
    """A vehicle whose home is not in the fence file's map: one line on stderr, exit 2, nothing flown."""
    port = _free_port()
    sim = Sim(["sim", "--home", "47.3900,8.5300,488", "--speedup", "10"], port, workdir)
    try:
        r = run(f"beeline fly --connect udpin:127.0.0.1:{port} --fences geofences/map1.geojson "
                "--goal 47.398240,8.546395 --time-scale 10 --quiet", workdir, timeout=100)
    finally:
        sim.stop()
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "outside" in lines[0], r.stderr
    assert "wrong fence file, or wrong home?" in lines[0]


@pytest.mark.parametrize("name", ["map1.json", "map1.geojson", "map2.json", "map2.geojson"])
def test_sim_home_defaults_to_the_files_start(name):
    """`beeline sim --fences FILE` without --home: home is the file's start (as `fly --fences FILE` expects)."""
    import numpy as np

    import companion
    from sim.cli import build_parser, config_from_args

    cfg = config_from_args(build_parser().parse_args(["--out", "none", "--fences", str(ROOT / "geofences" / name)]))
    fs = companion.load_fences(ROOT / "geofences" / name)
    lat, lon = fs.frame.to_geodetic(fs.start_ne[None])
    assert np.allclose(cfg.home[:2], (lat[0], lon[0]), atol=1e-7)
    explicit = config_from_args(build_parser().parse_args(["--out", "none", "--fences", str(ROOT / "geofences" / name),
                                                           "--home", "47.1,8.2,400"]))
    assert explicit.home == (47.1, 8.2, 400.0, 0.0)  # --home wins


def test_sim_home_without_a_start_stays_the_default():
    from sim.cli import build_parser, config_from_args
    from sim.vehicle import DEFAULT_HOME

    assert config_from_args(build_parser().parse_args(["--out", "none"])).home == DEFAULT_HOME
