"""Run many independent planner runs and reduce them to the paper's row statistics.

One run is :func:`~companion.planning.planner.plan_path` with the ``paper`` profile, margin 0,
on one scenario, with a :class:`numpy.random.Generator` seeded by
``SeedSequence(seed, spawn_key=key)`` — exactly the child ``SeedSequence(seed).spawn(...)``
would give at that index. ``key`` is ``(row, run)`` for the tables, or ``(run,)`` with common
random numbers (the inverse problem: every weight vector sees the same K seeds). Results are
gathered into a (row, run) grid before any statistic is taken, so numbers do not depend on the
executor or the order in which runs finish.

Row statistics (§V): ``target`` = successful runs; avgP/stdP and avgT/stdT over the
successful runs (population standard deviation: the paper prints stdP = 0.0 for a row with
target = 1); times are the planner's wall time per run, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence, cast

import numpy as np

from companion.errors import ScenarioError
from companion.geo.fences import FenceSet
from companion.geo.formats import load_fences
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig
from companion.planning.planner import plan_path
from companion.planning.reachability import reachable

Bounds = tuple[float, float, float, float]

#: Most runs in one executor task (:func:`batches`): ~0.5 s of compiled `paper` runs on map #2.
BATCH_RUNS = 16


@dataclass(frozen=True, eq=False)
class Scenario:
    """A research map: its fence set, obstacles (margin 0), start and goal (2,) north/east
    metres, bounds (xmin, ymin, xmax, ymax)."""

    name: str
    fences: FenceSet
    obstacles: ObstacleSet
    start_ne: np.ndarray
    goal_ne: np.ndarray
    bounds: Bounds | None

    @classmethod
    def load(cls, path: str | Path, margin_m: float = 0.0) -> "Scenario":
        """Read a scenario file (start and goal required); raises FenceFileError / ScenarioError."""
        fs = load_fences(str(path))
        if fs.start_ne is None or fs.goal_ne is None:
            raise ScenarioError(f"{path}: an experiment map needs a start and a goal")
        obstacles = ObstacleSet.from_fences(fs, margin_m=margin_m)
        return cls(Path(path).stem, fs, obstacles, fs.start_ne, fs.goal_ne, fs.bounds)

    def straight_m(self) -> float:
        """Length of the straight start–goal segment, metres."""
        return float(np.hypot(*(self.goal_ne - self.start_ne)))


@dataclass(frozen=True, slots=True)
class Job:
    """One planner run: grid position (row, run), the configuration and its seed."""

    row: int
    run: int
    config: PlannerConfig
    seed: int
    key: tuple[int, ...]


@dataclass(frozen=True, eq=False)
class RunResult:
    """Outcome of one run; ``path`` (K, 2) north/east metres."""

    row: int
    run: int
    success: bool
    length_m: float
    time_s: float
    steps: int
    path: np.ndarray = field(repr=False)

    def gap_m(self, goal_ne: np.ndarray) -> float:
        """Distance from where the run ended to the goal, metres (0 on success)."""
        return float(np.hypot(*(self.path[-1] - goal_ne)))


def run_job(scenario: Scenario, job: Job) -> RunResult:
    """Execute one run (top-level so process pools and Dask can pickle it)."""
    rng = np.random.default_rng(np.random.SeedSequence(job.seed, spawn_key=job.key))
    res = plan_path(scenario.obstacles, scenario.start_ne, scenario.goal_ne, job.config, rng,
                    bounds=scenario.bounds, check_reachable=False)
    return RunResult(job.row, job.run, bool(res.success), float(res.length_m), float(res.time_s),
                     int(res.steps), np.asarray(res.path, dtype=float))


def run_batch(scenario: Scenario, jobs: Sequence[Job]) -> list[RunResult]:
    """Execute several runs in one task (one pickled scenario, one round trip): each run of the
    `paper` profile is a single compiled call (planning/compiled_path.py), so a task of one run
    would spend most of its time being sent. Results are the runs' own: batching changes no
    number."""
    return [run_job(scenario, job) for job in jobs]


def batches(jobs: Sequence[Job], workers: int, most: int = BATCH_RUNS) -> list[tuple[Job, ...]]:
    """``jobs`` in consecutive batches: about four per worker (so a slow batch does not idle the
    others), at most ``most`` runs each (so Ctrl-C and progress stay prompt)."""
    size = max(1, min(int(most), math.ceil(len(jobs) / (4 * max(1, int(workers))))))
    return [tuple(jobs[i:i + size]) for i in range(0, len(jobs), size)]


def objective(target: int, avg_path_m: float) -> float:
    """Eq. 11: avgP / (1 + target); +inf when no run reached the goal (avgP undefined)."""
    return math.inf if target == 0 else avg_path_m / (1.0 + target)


@dataclass(frozen=True, eq=False)
class RowStats:
    """The paper's columns for one row plus what the figures and the inverse problem need.

    avgP/stdP/avgT/stdT are over successful runs (NaN when there are none);
    ``mean_fail_gap_m`` is how far from the goal the failed runs ended, metres (NaN: none failed)."""

    config: PlannerConfig
    runs: int
    target: int
    avg_path_m: float
    std_path_m: float
    avg_time_s: float
    std_time_s: float
    mean_fail_gap_m: float
    best: RunResult = field(repr=False)

    @property
    def objective(self) -> float:
        return objective(self.target, self.avg_path_m)


def _mean_std(x: np.ndarray) -> tuple[float, float]:
    if len(x) == 0:
        return math.nan, math.nan
    return float(np.mean(x)), float(np.std(x))


def row_stats(config: PlannerConfig, results: Sequence[RunResult], goal_ne: np.ndarray) -> RowStats:
    """Reduce one row's runs (in run order) to :class:`RowStats`. The best run is the shortest
    successful one, else the one that ended nearest the goal (ties: the lowest run index)."""
    ok = np.array([r.success for r in results], dtype=bool)
    length = np.array([r.length_m for r in results])
    t = np.array([r.time_s for r in results])
    avg_p, std_p = _mean_std(length[ok])
    avg_t, std_t = _mean_std(t[ok])
    if ok.any():
        best = results[int(np.flatnonzero(ok)[np.argmin(length[ok])])]
    else:
        best = results[int(np.argmin([r.gap_m(goal_ne) for r in results]))]
    gaps = [r.gap_m(goal_ne) for r in results if not r.success]
    fail_gap = float(np.mean(gaps)) if gaps else math.nan
    return RowStats(config, len(results), int(ok.sum()), avg_p, std_p, avg_t, std_t, fail_gap, best)


def make_jobs(configs: Sequence[PlannerConfig], runs: int, seed: int, common_random_numbers: bool = False) -> list[Job]:
    """The (row, run) jobs of an experiment, row-major."""
    return [
        Job(i, k, cfg, int(seed), (k,) if common_random_numbers else (i, k))
        for i, cfg in enumerate(configs)
        for k in range(runs)
    ]


def run_rows(
    scenario: Scenario,
    configs: Sequence[PlannerConfig],
    runs: int,
    executor,
    seed: int = 0,
    on_result: Callable[[RunResult], None] | None = None,
    common_random_numbers: bool = False,
) -> list[RowStats]:
    """Run ``runs`` independent runs of every configuration on ``executor`` (see
    :mod:`companion.experiments.executors`) and return one :class:`RowStats` per configuration.

    ``on_result`` is called in the caller's thread as each run finishes (progress bars)."""
    if runs < 1:
        raise ValueError("runs must be >= 1")
    jobs = make_jobs(configs, runs, seed, common_random_numbers)
    grid: list[list[RunResult | None]] = [[None] * runs for _ in configs]
    for batch in executor.imap_unordered(run_batch, scenario, batches(jobs, getattr(executor, "workers", 1))):
        for res in batch:
            grid[res.row][res.run] = res
            if on_result is not None:
                on_result(res)
    # every (row, run) job has returned by now: no cell is None
    return [row_stats(cfg, cast("list[RunResult]", row), scenario.goal_ne) for cfg, row in zip(configs, grid)]


def check_reachable(scenario: Scenario) -> None:
    """Raise ScenarioError when no free path joins start and goal (checked once per experiment,
    so the runs themselves skip the check)."""
    if not reachable(scenario.obstacles, scenario.start_ne, scenario.goal_ne, scenario.bounds):
        raise ScenarioError(f"{scenario.name}: goal unreachable: no free path connects start and goal")


def paper_config(weights: Iterable[float], iters: int, max_steps: int = 200) -> PlannerConfig:
    """The configuration of one paper run: ``paper`` profile, margin 0, ray distances, M steps."""
    # PlannerConfig refuses anything but three weights itself (ConfigError): the cast only narrows the type
    return PlannerConfig(iters=int(iters), max_steps=int(max_steps),
                         weights=cast("tuple[float, float, float]", tuple(float(w) for w in weights)),
                         distance="ray", margin_m=0.0, profile="paper")
