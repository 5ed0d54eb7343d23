"""The paper's experiments run and reported: :func:`run_table` (Tables 1–7, on the paper's map
unless another is given) and :func:`run_inverse` (eq. 11 on both maps, or on one). Progress goes
to the given console as a rich bar (runs done, runs/s, ETA); the table goes to stdout beside the
paper's values; Markdown, CSV and PNG files go under ``Setup.out``, each replaced atomically, so
none is ever half-written. The command (``beeline experiment``: options, exit codes, Ctrl-C) is
companion/app/experiment.py.
"""

from __future__ import annotations

import logging
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

from companion.experiments import inverse as inv
from companion.experiments import report
from companion.experiments.crossings import CrossingTally, ZoneCrossings
from companion.experiments.runner import RowStats, Scenario, check_reachable, paper_config, run_rows
from companion.experiments.tables import MAPS, PAPER_OMEGA_STAR, Experiment

log = logging.getLogger(__name__)

QUICK_RUNS = 3
#: Most runs per row (every run is one queued task: a limit on the memory of the queue).
MAX_RUNS = 100_000
QUICK_ROWS = 2
#: The inverse problem's settings (§VI): K runs per weight vector, I inner iterations.
INVERSE_RUNS = 30
INVERSE_ITERS = 3
#: Our cABC over the weights, and the fresh-seed re-measurement of each ω*.
CABC_BEES, CABC_CYCLES = 6, 5
VALIDATION_RUNS = 100
#: "As good as" within 1 %: avgP's own noise over K = 30 runs is of that order (stdP/√K ≈ 0.2 %–2 %).
NEAR_REL_TOL = 0.01

#: The paper's §VI results: ω*, target, avgP, stdP (K = 30).
PAPER_INVERSE = {"map1": (PAPER_OMEGA_STAR["map1"], 30, 108.0, 28.0), "map2": (PAPER_OMEGA_STAR["map2"], 22, 147.0, 53.0)}

STAT_COLUMNS = ("target", "avgP", "stdP", "avgT", "stdT")


class _RunProgress:
    """A rich progress bar over planner runs: runs done / total, runs/s, elapsed, ETA."""

    def __init__(self, console, description: str, total: int) -> None:
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)
        from rich.text import Text

        class RateColumn(ProgressColumn):
            def render(self, task):
                return Text("  -- runs/s" if task.speed is None else f"{task.speed:6.1f} runs/s")

        self._progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                  TextColumn("runs"), RateColumn(), TimeElapsedColumn(), TextColumn("ETA"),
                                  TimeRemainingColumn(), console=console)
        self._task = self._progress.add_task(description, total=total)
        self.submitted = 0
        self.total = total

    def __enter__(self):
        self._progress.start()
        return self

    def __exit__(self, *exc) -> None:
        self._progress.stop()

    def describe(self, text: str) -> None:
        self._progress.update(self._task, description=text)

    def advance(self, _result=None) -> None:
        self._progress.advance(self._task)

    def submitted_runs(self, n: int) -> None:
        """Grow the total when a search submits more runs than was estimated (scouts)."""
        self.submitted += n
        if self.submitted > self.total:
            self.total = self.submitted
            self._progress.update(self._task, total=self.total)


@dataclass(frozen=True)
class Setup:
    """Where and how an experiment runs: the executor's name and size, the root seed, the output folder."""

    executor: str
    workers: int
    seed: int
    out: Path
    quick: bool

    def machine(self) -> str:
        return f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}"


def _stat_cells(s: RowStats) -> tuple:
    return (s.target, s.avg_path_m, s.std_path_m, s.avg_time_s, s.std_time_s)


def _footer(setup: Setup, wall_s: float, runs: int, extra: str = "") -> str:
    return (f"Executor {setup.executor} ({setup.workers} worker{'s' if setup.workers != 1 else ''}) on "
            f"{setup.machine()}; seed {setup.seed}; {runs} runs in {wall_s:.1f} s wall time."
            + (f" {extra}" if extra else ""))


# ---------------------------------------------------------------------------- tables 1–7
def run_table(exp: Experiment, map_path: str | None, runs: int | None, executor, setup: Setup, console) -> list[Path]:
    rows = exp.rows[:QUICK_ROWS] if setup.quick else exp.rows
    k = runs or (QUICK_RUNS if setup.quick else exp.runs)
    scenario = Scenario.load(map_path or MAPS[exp.map_name])
    check_reachable(scenario)
    configs = [paper_config(r.weights, r.iters) for r in rows]
    crossings = CrossingTally(ZoneCrossings.from_fences(scenario.fences, configs[0].margin_m), len(configs))
    t0 = time.perf_counter()
    with _RunProgress(console, exp.name, len(configs) * k) as bar:
        def finished(result) -> None:
            bar.advance()
            crossings.add(result)

        stats = run_rows(scenario, configs, k, executor, setup.seed, finished)
    wall = time.perf_counter() - t0

    paper_cols = tuple(f"paper {c}" for c in STAT_COLUMNS)
    cells = []
    for i, (row, s) in enumerate(zip(rows, stats)):
        p = row.paper
        cells.append((*exp.row_label(row).values(), *_stat_cells(s),
                      p.target, p.avg_path_m, p.std_path_m, p.avg_time_s, p.std_time_s, s.mean_fail_gap_m,
                      crossings.runs_crossing(i), crossings.arrived_crossing(i)))
    cfg = configs[0]
    iters = sorted({c.iters for c in configs})
    settings = (f"{scenario.name}, {k} runs per row, M = {cfg.max_steps}, "
                f"I = {'varies' if len(iters) > 1 else iters[0]}, N = {cfg.bees} bees, region {cfg.region_m:g} m, "
                f"profile {cfg.profile}, ray distances, margin 0. avgP/stdP/avgT/stdT over successful runs; "
                f"times in seconds; fail gap = mean distance (m) from the goal at which the failed runs ended; "
                f"crossed = runs whose path has a segment entering a zone's interior (shapely; margin 0, so the "
                f"inflated zones are the raw ones), arrived crossed = those of them that reached the goal."
                + (f" {exp.note}." if exp.note else ""))
    table = report.Table(f"{exp.name}: {exp.title}",
                         (*exp.varies, *STAT_COLUMNS, *paper_cols, "fail gap", "crossed", "arrived crossed"),
                         tuple(cells), note=settings)
    report.print_table(table)
    stem = setup.out / exp.name
    fig = report.plot_paths(
        scenario,
        [(_row_title(exp, row, s), s.best.path, s.best.success) for row, s in zip(rows, stats)],
        stem.with_name(f"{exp.name}_paths.png"),
        title=f"{exp.name}: best path of each row ({scenario.name})",
    )
    md = (report.to_markdown(table) + f"\n{_footer(setup, wall, len(configs) * k)} {_crossed_zones(crossings)}\n\n"
          f"![best paths]({fig.name})\n")
    written = report.write_text_files({stem.with_suffix(".md"): md, stem.with_suffix(".csv"): report.to_csv(table)})
    console.print(f"{exp.name}: {len(configs) * k} runs in {wall:.1f} s; wrote {', '.join(str(p) for p in [*written, fig])}")
    return [*written, fig]


def _crossed_zones(tally: CrossingTally) -> str:
    """One sentence: how many runs (all rows) crossed each zone, zones as indices into the map's zones."""
    by_zone = tally.by_zone()
    if not by_zone:
        return "No run crossed a zone."
    return "Runs crossing each zone (index in the map's zones, all rows): " + ", ".join(
        f"zone {z}: {n}" for z, n in by_zone.items()) + "."


def _row_title(exp: Experiment, row, s: RowStats) -> str:
    label = ", ".join(f"{k}={v:g}" for k, v in exp.row_label(row).items())
    return f"{label}: {s.target}/{s.runs} reached" + (f", best {s.best.length_m:.1f} m" if s.best.success else "")


# ---------------------------------------------------------------------------- inverse (eq. 11)
def _fmt_w(w) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in w) + "]"


def run_inverse(map_path: str | None, runs: int | None, executor, setup: Setup, console) -> list[Path]:
    grid = inv.QUICK_GRID if setup.quick else inv.PAPER_GRID
    k = runs or (QUICK_RUNS if setup.quick else INVERSE_RUNS)
    bees, cycles = (2, 1) if setup.quick else (CABC_BEES, CABC_CYCLES)
    n_val = QUICK_RUNS if setup.quick else VALIDATION_RUNS
    paths = [Path(map_path)] if map_path else [MAPS["map1"], MAPS["map2"]]
    scenarios = [Scenario.load(p) for p in paths]
    for sc in scenarios:
        check_reachable(sc)
    per_map = len(grid.points()) * k + inv.cabc_runs(bees, cycles, k) + 2 * n_val
    written: list[Path] = []
    summary_rows = []
    md_parts = []
    t_all = time.perf_counter()
    with _RunProgress(console, "inverse", per_map * len(scenarios)) as bar:
        for sc in scenarios:
            t0 = time.perf_counter()
            bar.describe(f"inverse {sc.name}: grid")
            bar.submitted_runs(len(grid.points()) * k)
            g = inv.grid_search(sc, grid, k, executor, setup.seed, INVERSE_ITERS, bar.advance)
            bar.describe(f"inverse {sc.name}: cABC")
            lo, hi = grid.box()
            c = inv.cabc_search(sc, lo, hi, k, executor, setup.seed, INVERSE_ITERS, bees, cycles,
                                bar.advance, bar.submitted_runs)
            bar.describe(f"inverse {sc.name}: fresh seeds")
            bar.submitted_runs(2 * n_val)
            vals = [inv.validate(sc, r.best.weights, n_val, executor, setup.seed, INVERSE_ITERS, bar.advance) for r in (g, c)]
            wall = time.perf_counter() - t0
            rows, files, md = _inverse_outputs(sc, grid, g, c, vals, k, n_val, setup, wall)
            summary_rows += rows
            md_parts.append(md)
            written += files
    wall_all = time.perf_counter() - t_all

    cols = ("map", "method", "w1", "w2", "w3", "objective", "target", "avgP", "stdP", "runs", "runs to grid best",
            "runs to grid best +1%", "fresh target", "fresh avgP", "fresh stdP", "fresh runs")
    table = report.Table("inverse: ω* = argmin avgP/(1+target) (eq. 11)", cols, tuple(summary_rows),
                         note=(f"K = {k} runs per weight vector, I = {INVERSE_ITERS}, M = 200, common random numbers; "
                               f"objective +inf when no run reached the goal; 'runs to grid best' = planner runs a "
                               f"search spent before it first held a point as good as the grid's best (+1%: within "
                               f"1 %, about the noise of avgP); 'fresh' = ω* re-measured on {n_val} new seeds."))
    report.print_table(report.Table(table.title, ("map", "method", "ω*", "objective", "target", "avgP", "stdP", "runs",
                                                  "runs to grid best", "… +1%", "fresh target", "fresh avgP"),
                                    tuple((r[0], r[1], "—" if math.isnan(r[2]) else _fmt_w(r[2:5]), *r[5:14]) for r in summary_rows),
                                    note=table.note))
    md = (report.to_markdown(table) + f"\n{_footer(setup, wall_all, bar.total)}\n\n" + "\n".join(md_parts))
    written += report.write_text_files({setup.out / "inverse.md": md, setup.out / "inverse.csv": report.to_csv(table)})
    console.print(f"inverse: {bar.total} runs in {wall_all:.1f} s; wrote {len(written)} files under {setup.out}")
    return written


def _inverse_outputs(sc: Scenario, grid: inv.WeightGrid, g: inv.SearchResult, c: inv.SearchResult,
                     vals: list[RowStats], k: int, n_val: int, setup: Setup, wall_s: float):
    name = sc.name
    target_obj = g.best.objective
    rows = []
    for r, v in zip((g, c), vals):
        b = r.best
        reach = r.runs_to_reach(target_obj)
        near = r.runs_to_reach(target_obj, NEAR_REL_TOL)
        w = b.weights if r.found else (math.nan,) * 3  # no ω*: every objective is +inf
        rows.append((name, r.method, *w, b.objective, *_stat_cells(b.stats)[:3], r.runs,
                     "—" if reach is None else reach, "—" if near is None else near,
                     v.target, v.avg_path_m, v.std_path_m, v.runs))
    if name in PAPER_INVERSE:
        w, t, p, sp = PAPER_INVERSE[name]
        rows.append((name, "paper", *w, p / (1 + t), t, p, sp, math.nan, "—", "—", math.nan, math.nan, math.nan, math.nan))

    point_cols = ("w1", "w2", "w3", "objective", *STAT_COLUMNS)
    grid_tab = report.Table(f"inverse {name}: grid", point_cols,
                            tuple((*e.weights, e.objective, *_stat_cells(e.stats)) for e in g.evaluated))
    cabc_tab = report.Table(f"inverse {name}: cABC evaluations in order", point_cols,
                            tuple((*e.weights, e.objective, *_stat_cells(e.stats)) for e in c.evaluated))
    out = setup.out
    best = g.best if not c.found or (g.found and g.best.objective <= c.best.objective) else c.best
    figs = [
        report.plot_heatmap(grid.w1, grid.w2, grid.w3, inv.grid_values(g, grid), out / f"inverse_{name}_heatmap.png",
                            best=g.best.weights if g.found else None,
                            title=f"{name}: avgP/(1+target), K = {k}, I = {INVERSE_ITERS} (grey: goal never reached)"),
        report.plot_paths(sc, [((f"ω* {_fmt_w(best.weights)} ({'grid' if best is g.best else 'cABC'}): "
                                 if g.found or c.found else f"no ω*; grid point {_fmt_w(best.weights)}: ")
                                + f"{best.stats.target}/{best.stats.runs} reached", best.stats.best.path,
                                best.stats.best.success)],
                          out / f"inverse_{name}_path.png",
                          title=f"{name}: best path at ω*" if g.found or c.found else f"{name}: no run reached the goal"),
    ]
    files = report.write_text_files({out / f"inverse_{name}_grid.csv": report.to_csv(grid_tab),
                                     out / f"inverse_{name}_cabc.csv": report.to_csv(cabc_tab)})
    verdict = (f"ω* (grid) = {_fmt_w(g.best.weights)}, objective {g.best.objective:.3g}; "
               f"ω* (cABC) = {_fmt_w(c.best.weights)}, objective {c.best.objective:.3g}."
               if g.found or c.found else
               "No weight vector reached the goal in any run: every objective is +inf and there is no ω* on this map.")
    reaches = [(c.runs_to_reach(target_obj, tol), g.runs_to_reach(target_obj, tol)) for tol in (1e-9, NEAR_REL_TOL)]
    md = (f"### inverse {name}\n\n{verdict} Grid: {g.runs} runs; cABC: {c.runs} runs"
          + "".join(f"; {what}: cABC after {rc if rc else 'never (in its budget)'}, the grid (in scan order) after {rg} runs"
                    for (rc, rg), what in zip(reaches, ("as good as the grid's best", "within 1 %")) if rg)
          + f". {name} took {wall_s:.1f} s.\n\n![heat map]({figs[0].name})\n![path]({figs[1].name})\n")
    return rows, [*files, *figs], md


def bench_experiments(quick: bool = False) -> list[tuple[str, str]]:
    """The experiment rows of ``beeline bench`` (see :mod:`companion.experiments.bench`)."""
    from companion.experiments.bench import bench_experiments as rows

    return rows(quick=quick)
