"""The benchmark's yardstick (companion/experiments/reference.py, a plain Python loop) plans the
same runs as the experiments' compiled runs: same draws, same arithmetic, same paths."""

from __future__ import annotations

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.experiments.reference import reference_path
from companion.experiments.runner import Job, Scenario, paper_config, run_batch, run_job
from companion.experiments.tables import MAPS
from companion.planning.config import PlannerConfig


@pytest.mark.parametrize("map_name", ["map1", "map2"])
@pytest.mark.parametrize("weights", [(1.0, 0.2, 0.03), (0.9, 0.0, 0.1), (0.7, 0.3, 0.0)])
def test_reference_plans_the_experiments_runs(map_name, weights):
    sc = Scenario.load(MAPS[map_name])
    rects = [tuple(float(v) for v in r) for r in sc.obstacles.rects]
    cfg = paper_config(weights, 8, max_steps=40)
    for run in range(2):
        job = Job(0, run, cfg, 5, (0, run))
        want = run_job(sc, job)
        rng = np.random.default_rng(np.random.SeedSequence(5, spawn_key=(0, run)))
        path, success, steps = reference_path(rects, sc.bounds, sc.start_ne, sc.goal_ne, cfg, rng)
        assert np.array_equal(np.array(path), want.path)
        assert (success, steps) == (want.success, want.steps)


def test_reference_refuses_what_it_does_not_model():
    with pytest.raises(ConfigError, match="paper"):
        reference_path([], None, (0, 0), (1, 1), PlannerConfig(profile="safe"), np.random.default_rng(0))


def test_a_batch_is_its_runs():
    sc = Scenario.load(MAPS["map1"])
    cfg = paper_config((1.0, 0.2, 0.03), 2, max_steps=30)
    jobs = [Job(0, k, cfg, 3, (0, k)) for k in range(3)]
    batch = run_batch(sc, jobs)
    for job, res in zip(jobs, batch):
        one = run_job(sc, job)
        assert (res.row, res.run) == (job.row, job.run) and np.array_equal(res.path, one.path)
