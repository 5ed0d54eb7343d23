"""Ctrl-C during a flight: `python -m companion.app.cli fly` as a subprocess against the mock vehicle
(in this process, on a free UDP port); SIGINT to its whole process group, as a terminal sends it.
Exit code 130, the vehicle is left holding without RC sticks (BRAKE / AUTO.LOITER) and not moving away, and nothing
of the companion (its planner worker included) is left running."""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import sys
from pathlib import Path

import pytest

from sim import MockVehicle, VehicleConfig
from tests.processes import alive

pytestmark = [pytest.mark.timeout(120), pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
HOLD = {"ardupilot": "BRAKE", "px4": "AUTO.LOITER"}


def _group_members(pgid: int) -> list[int]:
    """Live (non-zombie) processes whose process group is ``pgid``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
        state, pgrp = fields[0], int(fields[2])
        if pgrp == pgid and state != "Z":
            out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc to find left-over processes")
@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_ctrl_c_mid_flight_holds_and_exits_130(dialect, tmp_path):
    log = tmp_path / "fly.jsonl"
    cfg = VehicleConfig(dialect=dialect, speedup=10.0, listen=("127.0.0.1", 0))
    async with asyncio.timeout(100):
        async with MockVehicle(cfg) as v:
            port = v.listen_address[1]
            env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "companion.app.cli", "fly", "--connect", f"udpout:127.0.0.1:{port}",
                "--goal-ne", "300,0", "--alt", "10", "--time-scale", "10", "--quiet", "--log", str(log),
                cwd=str(tmp_path), env=env, start_new_session=True,
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            try:
                # in the air and on its way north
                await v.wait_until(lambda s: s.rel_alt_m > 8.0 and s.north_m > 10.0, 60.0)
                assert proc.returncode is None
                os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C on the terminal does
                out, err = await asyncio.wait_for(proc.communicate(), 30.0)
            finally:
                if proc.returncode is None:
                    os.killpg(proc.pid, signal.SIGKILL)
                    await proc.wait()
            assert proc.returncode == 130, err.decode(errors="replace")[-2000:]
            assert "interrupted" in err.decode(errors="replace")
            # the summary is printed, and the companion does not warn about its own hold as a takeover
            assert "Beeline flight" in out.decode(errors="replace") and "interrupted" in out.decode(errors="replace")
            assert "stopped commanding" not in err.decode(errors="replace")
            # the vehicle holds where it was: in the hold mode, slowing down, not flying away
            await asyncio.sleep(0.5)  # 5 s of vehicle time to brake
            s1 = v.state
            assert s1.armed and s1.mode == HOLD[dialect], s1.mode
            await asyncio.sleep(0.3)
            s2 = v.state
            assert s2.mode == HOLD[dialect]
            assert math.hypot(s2.vn, s2.ve) < 0.5
            assert math.hypot(s2.north_m - s1.north_m, s2.east_m - s1.east_m) < 1.0
            assert s2.north_m < 290.0  # it stopped well short of the goal it was flying to
    # nothing of the companion is left: its process group is empty, its planner worker is gone
    records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    workers = [r.get("pid") for r in records if r.get("event") == "planner"]
    assert workers and workers[0] is not None, "the flight log names the planner worker process"
    assert not alive(workers[0])
    assert any(r.get("event") == "interrupted" for r in records)
    for _ in range(20):
        if not _group_members(proc.pid):
            break
        await asyncio.sleep(0.1)
    assert _group_members(proc.pid) == []
