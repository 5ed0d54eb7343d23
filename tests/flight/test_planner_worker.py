"""The planner worker: process and thread modes give the same steps for the same seed, the worker
process is gone after ``close`` (also after a cancelled step), ignores SIGINT, and a worker that
cannot start or dies falls back to a thread. Per-leg altitudes (``leg_altitudes``)."""

from __future__ import annotations

import asyncio
import json
import multiprocessing
import os
import signal

import numpy as np
import pytest

from companion.flight import planner_worker
from companion.flight.mission import MissionConfig, leg_altitudes
from companion.flight.planner_worker import PlannerWorker
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig
from companion.world import Obstacle, Shape, World

pytestmark = pytest.mark.timeout(60)

GOAL = np.array([90.0, 90.0])
BOUNDS = (0.0, 0.0, 100.0, 100.0)


@pytest.fixture(scope="module")
def obs(tmp_path_factory) -> ObstacleSet:
    from companion.geo.formats import load_fences

    p = tmp_path_factory.mktemp("map") / "map.json"
    p.write_text(json.dumps({"frame": "local_ned", "bounds": list(BOUNDS), "start": [5, 5], "goal": list(GOAL),
                             "obstacles": [[20, 10, 40, 60], [50, 40, 70, 95]]}), encoding="utf-8")
    return ObstacleSet.from_fences(load_fences(p), margin_m=2.0)


CFG = PlannerConfig(profile="safe", margin_m=2.0)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead, only not reaped yet
        with open(f"/proc/{pid}/status") as f:
            return not any(line.startswith("State:") and "Z" in line.split()[1] for line in f)
    except OSError:
        return True


async def _walk(worker: PlannerWorker, n: int = 8) -> list:
    """Follow the planner's own steps from the start: n (next_ne, phi, feasible) tuples."""
    cur, prev, out = np.array([5.0, 5.0]), None, []
    for _ in range(n):
        s = await worker.step(GOAL, cur, prev)
        out.append((s.next_ne.copy(), s.phi, s.feasible))
        if s.feasible:
            prev, cur = cur, s.next_ne
    return out


async def test_process_and_thread_give_the_same_steps_for_the_same_seed(obs):
    async with asyncio.timeout(50):
        async with PlannerWorker(obs, CFG, BOUNDS, seed=7, use_process=True) as pw:
            await pw.wait_ready()
            assert pw.mode == "process" and pw.pid is not None and pw.pid != os.getpid()
            a = await _walk(pw)
        async with PlannerWorker(obs, CFG, BOUNDS, seed=7, use_process=False) as tw:
            assert tw.mode == "thread" and tw.pid is None
            b = await _walk(tw)
        async with PlannerWorker(obs, CFG, BOUNDS, seed=8, use_process=False) as other:
            c = await _walk(other)
    for (na, pa, fa), (nb, pb, fb) in zip(a, b):
        np.testing.assert_array_equal(na, nb)
        assert fa == fb and (pa == pb or (np.isnan(pa) and np.isnan(pb)))
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a, c))  # the seed matters


async def test_goal_change_between_legs_in_one_worker(obs):
    async with asyncio.timeout(50):
        async with PlannerWorker(obs, CFG, BOUNDS, seed=0) as w:
            s1 = await w.step(np.array([8.0, 8.0]), np.array([5.0, 5.0]), None)
            s2 = await w.step(np.array([5.0, 8.0]), np.array([5.0, 5.0]), None)
    assert s1.reached_goal and np.allclose(s1.next_ne, [8.0, 8.0])
    assert s2.reached_goal and np.allclose(s2.next_ne, [5.0, 8.0])


async def test_close_leaves_no_process_even_after_a_cancelled_step(obs):
    async with asyncio.timeout(50):
        w = PlannerWorker(obs, CFG, BOUNDS, seed=0)
        w.start()
        await w.wait_ready()
        pid = w.pid
        assert pid is not None and _alive(pid)
        task = asyncio.create_task(w.step(GOAL, np.array([5.0, 5.0]), None))
        await asyncio.sleep(0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        w.close()
        w.close()  # idempotent
    assert not _alive(pid)
    assert not [p for p in multiprocessing.active_children() if p.pid == pid]


async def test_the_worker_ignores_sigint_the_parent_owns_it(obs):
    async with asyncio.timeout(50):
        async with PlannerWorker(obs, CFG, BOUNDS, seed=0) as w:
            await w.wait_ready()
            os.kill(w.pid, signal.SIGINT)  # what a terminal Ctrl-C does to the whole process group
            await asyncio.sleep(0.3)
            s = await w.step(GOAL, np.array([5.0, 5.0]), None)
            assert w.mode == "process" and s.feasible
        pid = w.pid
    assert not _alive(pid)


async def test_a_worker_that_dies_falls_back_to_a_thread(obs):
    async with asyncio.timeout(50):
        async with PlannerWorker(obs, CFG, BOUNDS, seed=0) as w:
            await w.wait_ready()
            os.kill(w.pid, signal.SIGKILL)
            s = None
            for _ in range(3):  # the pool may notice the death on this call or the next
                s = await w.step(GOAL, np.array([5.0, 5.0]), None)
            assert w.mode == "thread" and "died" in (w.fallback_reason or "")
            assert s is not None and s.feasible


async def test_a_worker_that_cannot_start_falls_back_to_a_thread(obs, monkeypatch):
    def no_processes(method):
        raise OSError("process creation is not allowed here")

    monkeypatch.setattr(planner_worker.multiprocessing, "get_context", no_processes)
    async with asyncio.timeout(30):
        async with PlannerWorker(obs, CFG, BOUNDS, seed=0) as w:
            s = await w.step(GOAL, np.array([5.0, 5.0]), None)
    assert w.mode == "thread" and "not allowed" in (w.fallback_reason or "")
    assert s.feasible


@pytest.mark.parametrize("use_process", [True, False])
async def test_a_dynamic_obstacle_sent_as_a_delta_is_avoided_and_an_unchanged_world_sends_nothing(use_process):
    fences = ObstacleSet.from_rects([[20, 10, 40, 60]], margin_m=0.5)
    cfg = PlannerConfig(profile="safe", margin_m=0.5)
    cur, goal = np.array([5.0, 5.0]), np.array([5.0, 9.5])
    world = World.of(fences)
    async with asyncio.timeout(50):
        async with PlannerWorker(fences, cfg, BOUNDS, seed=0, use_process=use_process) as w:
            assert await w.update(world) is None and w.world_version == 0  # nothing changed: nothing sent
            assert (await w.step(goal, cur, None)).reached_goal  # the straight line is free
            world.upsert(Obstacle("lidar-1", Shape.rect(4.5, 7.0, 5.5, 7.5), source="sensor", stamp_s=1.0))
            delta = await w.update(world)
            assert delta is not None and [o.id for o in delta.added] == ["lidar-1"] and w.world_version == world.version
            assert await w.update(world) is None  # sent once
            s = await w.step(goal, cur, None)
            assert s.feasible and not s.reached_goal
            assert world.obstacles.segments_clear(cur, s.next_ne[None])[0]
            assert w.mode == ("process" if use_process else "thread")
            world.remove("lidar-1")
            await w.update(world)
            assert (await w.step(goal, cur, None)).reached_goal  # removed: free again


def test_mission_config_defaults_to_a_process():
    assert MissionConfig().planner_process is True
    with pytest.raises(ValueError):
        MissionConfig(alt_acceptance_m=0)


def test_leg_altitudes_use_the_waypoint_or_the_default():
    assert leg_altitudes(3, None, 10.0) == (10.0, 10.0, 10.0)
    assert leg_altitudes(3, (), 10.0) == (10.0, 10.0, 10.0)
    assert leg_altitudes(3, (15.0, None, 25.0), 10.0) == (15.0, 10.0, 25.0)
    assert leg_altitudes(3, (0.0, float("nan"), -3.0), 12.0) == (12.0, 12.0, 12.0)  # "not given"
    with pytest.raises(ValueError):
        leg_altitudes(3, (10.0, 20.0), 10.0)


async def test_flights_sharing_a_planner_pool_step_as_with_a_process_of_their_own(obs):
    """A fleet's PlannerPool (1 process, 3 flights placed on it, interleaved steps and a world
    delta for one of them) gives every flight the same steps as a worker of its own."""
    from companion.flight.planner_worker import PlannerPool

    wall = Obstacle("fleet:9:capsule", Shape.circle(50.0, 20.0, 6.0), "fleet")
    solo = []
    for seed in (1, 2, 3):
        async with PlannerWorker(obs, CFG, BOUNDS, seed, use_process=False) as w:
            if seed == 2:
                world = World.of(obs)
                world.upsert(wall)
                await w.update(world)
            solo.append(await _walk(w, 5))
    pool = PlannerPool(1)
    try:
        workers = [PlannerWorker(obs, CFG, BOUNDS, seed, pool=pool) for seed in (1, 2, 3)]
        for w in workers:
            w.start()
        world = World.of(obs)
        world.upsert(wall)
        await workers[1].update(world)
        shared = await asyncio.gather(*(_walk(w, 5) for w in workers))
        pids = {w.pid for w in workers}
        assert len(pids) == 1 and None not in pids and os.getpid() not in pids
        for w in workers:
            w.close()
    finally:
        pool.close()
    for a, b in zip(solo, shared):
        assert len(a) == len(b)
        for (pa, fa, ka), (pb, fb, kb) in zip(a, b):
            assert np.array_equal(pa, pb) and fa == fb and ka == kb
    assert not _alive(next(iter(pids)))
