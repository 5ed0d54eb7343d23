"""Workers die with their parent (issue 9): a companion or an experiment killed outright (SIGKILL:
no ``finally``, no ``close``) must not leave its planner worker or pool workers running.

Each test starts a parent process running a tiny script that starts the worker(s) and prints
their pids, SIGKILLs the parent, and waits (bounded) until every worker is gone. Linux uses
PR_SET_PDEATHSIG; the parent-pid watchdog is tested on its own with PDEATHSIG turned off."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(90)

ROOT = Path(__file__).resolve().parents[2]

PLANNER_PARENT = """
import asyncio, sys
import numpy as np
import companion.flight.planner_worker as pw
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig

if sys.argv[1] == "watchdog-only":
    pw.pdeathsig_safe = lambda: False   # the portable fallback alone

async def main():
    obs = ObstacleSet.from_rects(np.array([[20.0, 10.0, 40.0, 60.0]]))
    w = pw.PlannerWorker(obs, PlannerConfig(profile="safe"), (0.0, 0.0, 100.0, 100.0), seed=0)
    w.start()
    await w.wait_ready()
    assert w.mode == "process", w.fallback_reason
    print(w.pid, flush=True)
    await asyncio.sleep(60)

asyncio.run(main())
"""

POOL_PARENT = """
import time
from companion.experiments.executors import ProcessExecutor

ex = ProcessExecutor(2)
print(" ".join(str(p) for p in ex.pids), flush=True)
time.sleep(60)
"""


def _alive(pid: int) -> bool:
    """True while ``pid`` runs; a zombie (dead, not reaped by its new parent yet) counts as gone."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _kill_parent_and_wait(script: str, *args: str) -> tuple[list[int], list[int]]:
    """Run ``script``, read the worker pids it prints, SIGKILL it; returns (workers, still alive
    after a bounded wait). Any survivor is killed here, by pid."""
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script), *args], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    workers: list[int] = []
    try:
        line = parent.stdout.readline()  # bounded by the test's timeout
        workers = [int(x) for x in line.split()]
        assert workers, f"the parent printed no worker pid: {line!r} {parent.stderr.read() if parent.poll() is not None else ''}"
        assert all(_alive(p) for p in workers) and os.getpid() not in workers
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 20.0  # the watchdog polls every 0.5 s; PDEATHSIG is at once
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.1)
        return workers, [p for p in workers if _alive(p)]
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=10)
        for p in workers:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
        parent.stdout.close()
        parent.stderr.close()


@pytest.mark.parametrize("mode", ["pdeathsig+watchdog", "watchdog-only"])
def test_the_planner_worker_dies_with_a_killed_companion(mode):
    workers, survivors = _kill_parent_and_wait(PLANNER_PARENT, mode)
    assert len(workers) == 1
    assert survivors == [], f"planner worker {survivors} outlived its SIGKILLed parent ({mode})"


def test_pool_workers_die_with_a_killed_experiment():
    workers, survivors = _kill_parent_and_wait(POOL_PARENT)
    assert len(workers) == 2
    assert survivors == [], f"pool workers {survivors} outlived their SIGKILLed parent"


def test_bind_to_parent_ends_a_process_whose_parent_is_already_gone():
    """Armed too late (the parent died while the worker started): the first check ends it."""
    code = ("import os, time\n"
            "from companion.procguard import bind_to_parent\n"
            "bind_to_parent(os.getppid() + 1_000_000, pdeathsig=False)\n"
            "time.sleep(30)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, timeout=30)
    assert r.returncode != 0  # ended (SIGTERM), not slept out


def test_pdeathsig_is_only_used_from_the_main_thread():
    import threading

    from companion.procguard import pdeathsig_safe

    seen = []
    t = threading.Thread(target=lambda: seen.append(pdeathsig_safe()))
    t.start()
    t.join(10)
    assert pdeathsig_safe() is True and seen == [False]
