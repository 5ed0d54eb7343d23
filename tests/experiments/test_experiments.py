"""The experiments package through its public functions: executors agree, files parse back,
figures are written, the inverse search picks the best grid point, Ctrl-C leaves no half file."""

from __future__ import annotations

import math
import os
import signal
import sys

import numpy as np
import pytest

from companion.experiments import inverse as inv
from companion.experiments import report
from companion.app.experiment import experiment as experiment_command
from companion.experiments.executors import DASK_INSTALL_HINT, ExecutorError, make_executor
from companion.experiments.runner import Scenario, objective, paper_config, run_rows
from companion.experiments.tables import EXPERIMENT_NAMES, MAPS, TABLES

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def map1() -> Scenario:
    return Scenario.load(MAPS["map1"])


def _numbers(stats):
    return [(s.target, s.avg_path_m, s.std_path_m, s.best.run, s.best.path.tobytes()) for s in stats]


def test_paper_tables_have_the_papers_rows_and_run_counts():
    assert EXPERIMENT_NAMES == ("table1", "table2", "table3", "table4", "table5", "table6", "table7", "inverse")
    assert [len(TABLES[f"table{i}"].rows) for i in range(1, 8)] == [3, 7, 7, 9, 9, 6, 6]
    assert all(TABLES[f"table{i}"].runs == 20 for i in range(1, 6))
    assert TABLES["table6"].runs == TABLES["table7"].runs == 30
    assert [r.iters for r in TABLES["table7"].rows] == [0, 1, 2, 3, 5, 8]
    assert all(r.iters == 8 for i in range(1, 6) for r in TABLES[f"table{i}"].rows)


def test_small_experiment_is_identical_inline_on_the_pool_and_on_dask(map1):
    pytest.importorskip("dask.distributed")
    configs = [paper_config(r.weights, r.iters) for r in TABLES["table1"].rows[1:3]]
    results = {}
    for kind in ("inline", "process", "dask"):
        with make_executor(kind, workers=2) as ex:
            results[kind] = _numbers(run_rows(map1, configs, 3, ex, seed=7))
    assert results["inline"] == results["process"] == results["dask"]
    assert [r[0] for r in results["inline"]] != [] and all(0 <= r[0] <= 3 for r in results["inline"])


def test_other_seed_gives_other_runs(map1):
    configs = [paper_config((1.0, 0.2, 0.03), 2)]
    with make_executor("inline") as ex:
        a = run_rows(map1, configs, 2, ex, seed=1)[0]
        b = run_rows(map1, configs, 2, ex, seed=2)[0]
    assert a.best.path.tobytes() != b.best.path.tobytes()


def test_table_files_parse_back_and_figures_are_written(tmp_path):
    assert experiment_command("table1", None, None, "inline", out=str(tmp_path), quick=True) == 0
    header, rows = report.read_csv(tmp_path / "table1.csv")
    md_header, md_rows = report.read_markdown(tmp_path / "table1.md")
    assert header == md_header
    assert header[:7] == ["w1", "w2", "target", "avgP", "stdP", "avgT", "stdT"]
    assert len(rows) == len(md_rows) == 2
    paper = TABLES["table1"].rows
    for row, md_row, p in zip(rows, md_rows, paper):
        assert (row[0], row[1]) == (p.weights[0], p.weights[1])
        assert row[header.index("paper avgP")] == p.paper.avg_path_m
        assert 0 <= row[2] <= 3 and row[2] == md_row[2]
        if row[2] > 0:  # Markdown is rounded: same number to its printed precision
            assert md_row[3] == pytest.approx(row[3], rel=0.01)
            assert row[3] >= 63.6  # never shorter than the straight line
        else:
            assert math.isnan(row[3]) and math.isnan(md_row[3])
    assert (tmp_path / "table1_paths.png").read_bytes()[:8] == PNG
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_inverse_on_a_tiny_grid_returns_the_best_grid_point(map1):
    grid = inv.WeightGrid((0.9, 1.05), (0.0, 0.3), (0.03,))
    with make_executor("inline") as ex:
        res = inv.grid_search(map1, grid, 2, ex, seed=3)
    obj = [e.objective for e in res.evaluated]
    assert [e.weights for e in res.evaluated] == grid.points()
    assert res.best.weights == grid.points()[int(np.argmin(obj))]
    assert res.best.objective == min(obj)
    assert res.runs == 4 * 2
    assert res.runs_to_reach(res.best.objective) <= res.runs
    assert inv.grid_values(res, grid).shape == (2, 2, 1)


def test_objective_of_a_row_that_never_arrived_is_infinite():
    assert objective(0, math.nan) == math.inf
    assert objective(4, 100.0) == 20.0


def test_inverse_command_writes_tables_and_heat_map(tmp_path):
    assert experiment_command("inverse", str(MAPS["map1"]), 2, "inline", out=str(tmp_path), quick=True) == 0
    header, rows = report.read_csv(tmp_path / "inverse.csv")
    assert [r[1] for r in rows] == ["grid", "cabc", "paper"]
    g_header, g_rows = report.read_csv(tmp_path / "inverse_map1_grid.csv")
    best = min(g_rows, key=lambda r: r[g_header.index("objective")])
    assert rows[0][2:6] == best[:4]  # ω* and its objective are the grid's minimum
    for name in ("inverse_map1_heatmap.png", "inverse_map1_path.png"):
        assert (tmp_path / name).read_bytes()[:8] == PNG


@pytest.mark.parametrize("kind", ["inline", "process"])
def test_ctrl_c_mid_run_exits_130_and_writes_nothing(tmp_path, kind, monkeypatch):
    """A real SIGINT to this process once the first batch of runs is back, while the others are
    still pending (compiled runs are too quick for a timer to land mid-experiment)."""
    from companion.experiments import executors

    cls = executors.InlineExecutor if kind == "inline" else executors.ProcessExecutor
    real = cls.imap_unordered

    def first_then_sigint(self, fn, shared, items):
        for i, res in enumerate(real(self, fn, shared, items)):
            yield res
            if i == 0:
                os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(cls, "imap_unordered", first_then_sigint)
    out = tmp_path / "res"
    rc = experiment_command("table4", None, 20, kind, workers=2, out=str(out))
    assert rc == 130
    assert not out.exists() or os.listdir(out) == []


def test_ctrl_c_while_writing_leaves_every_file_whole(tmp_path, monkeypatch):
    for name in ("table1.md", "table1.csv"):
        (tmp_path / name).write_text("old\n")
    real_replace = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:  # the figure went in; interrupted before the Markdown table lands
            raise KeyboardInterrupt
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    assert experiment_command("table1", None, 2, "inline", out=str(tmp_path), quick=True) == 130
    assert (tmp_path / "table1.md").read_text() == "old\n"
    assert (tmp_path / "table1.csv").read_text() == "old\n"
    assert (tmp_path / "table1_paths.png").read_bytes()[:8] == PNG
    assert sorted(os.listdir(tmp_path)) == ["table1.csv", "table1.md", "table1_paths.png"]


def test_dask_missing_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ExecutorError, match=DASK_INSTALL_HINT.replace("[", r"\[").replace("]", r"\]").replace(".", r"\.")):
        make_executor("dask")
    assert experiment_command("table1", None, 1, "dask", quick=True) == 2


@pytest.mark.parametrize("args", [
    dict(name="table9"), dict(name="table1", runs=0), dict(name="table1", map="/no/such/map.json"),
    dict(name="table1", executor="threads"), dict(name="table1", executor="process", scheduler="tcp://x:1"),
])
def test_bad_input_exits_2(args):
    kw = dict(name="table1", map=None, runs=None, executor="inline")
    kw.update(args)
    assert experiment_command(kw.pop("name"), kw.pop("map"), kw.pop("runs"), **kw) == 2


def test_bench_rows_cover_every_executor():
    from companion.experiments.commands import bench_experiments

    rows = bench_experiments(quick=True)
    names = " ".join(k for k, _ in rows)
    assert "evaluations/s" in names and "1 process" in names and "process pool" in names
    assert all(isinstance(v, str) and v for _, v in rows)


def test_batches_cover_every_job_once_in_order():
    from companion.experiments.runner import BATCH_RUNS, batches, make_jobs

    jobs = make_jobs([paper_config((1.0, 0.0, 0.0), 1)] * 3, 45, seed=0)
    for workers in (1, 2, 7, 500):
        b = batches(jobs, workers)
        assert [j for batch in b for j in batch] == jobs
        assert max(len(x) for x in b) <= BATCH_RUNS
