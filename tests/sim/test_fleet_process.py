"""The mock fleet in a child process (sim/fleet/fleet_process.py): it starts, answers on one endpoint per
vehicle, hands the truth back when stopped, and dies with a parent killed outright."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sim import VehicleConfig
from sim.world.fences import Origin
from sim.fleet.fleet_process import FleetProcess
from tests.processes import alive

pytestmark = pytest.mark.timeout(90)
ROOT = Path(__file__).resolve().parents[2]
LAT0, LON0 = 47.3977, 8.5456


def _configs(n: int, spacing_m: float = 12.0) -> list[VehicleConfig]:
    o = Origin(LAT0, LON0, 488.0)
    out = []
    for i in range(n):
        lat, lon = o.to_latlon(0.0, spacing_m * i)
        out.append(VehicleConfig(sysid=i + 1, home=(lat, lon, 488.0, 0.0), out=None, listen=("127.0.0.1", 0), speedup=5.0))
    return out


async def test_a_fleet_process_serves_each_vehicle_and_returns_the_truth():
    async with FleetProcess(_configs(3)) as fp:
        assert len(fp.addresses) == 3 and len({p for _h, p in fp.addresses}) == 3
        assert all(h == "127.0.0.1" and p > 0 for h, p in fp.addresses)
        await asyncio.sleep(0.3)
        pid = fp._proc.pid
    t = fp.truth
    assert t is not None and t.min_separation_m == pytest.approx(12.0, abs=0.5)
    assert set(t.breaches) == {1, 2, 3} and not any(t.breaches.values())
    assert set(t.tracks) == {1, 2, 3} and all(len(v) for v in t.tracks.values())
    assert not alive(pid)


def test_the_fleet_process_dies_with_a_parent_killed_outright():
    script = textwrap.dedent("""
        import asyncio, sys
        sys.path.insert(0, %r)
        from tests.sim.test_fleet_process import _configs
        from sim.fleet.fleet_process import FleetProcess

        async def main():
            async with FleetProcess(_configs(2)) as fp:
                print(fp._proc.pid, flush=True)
                await asyncio.sleep(600)

        asyncio.run(main())
    """ % str(ROOT))
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        line = parent.stdout.readline()  # type: ignore[union-attr]
        child = int(line.strip())
        assert alive(child)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        parent.stdout.close()  # type: ignore[union-attr]
    deadline = time.monotonic() + 15
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.1)
    still = alive(child)
    if still:
        os.kill(child, signal.SIGKILL)
    assert not still, "the mock fleet outlived its parent"
