"""The benchmark suite: size, families, solvability, determinism, optimal lengths (checked
against an independent shapely grid search on a sample), the runner's oracle and tables, and
every profile's segment safety on a sample of the trap family."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from companion.suite.generator import COUNTS, MARGIN_M, TRAP_KINDS, generate_suite
from companion.suite.optimal import grid_length, optimal_path
from companion.suite.runner import run_map, segment_safety, suite_config, summarise


@pytest.fixture(scope="module")
def suite():
    return generate_suite(0)


def test_suite_size_families_and_kinds(suite):
    assert len(suite) >= 200 and len(suite) == sum(COUNTS.values())
    assert {m.family for m in suite} == set(COUNTS)
    assert {m.kind for m in suite if m.family == "traps"} == set(TRAP_KINDS)
    assert len({m.name for m in suite}) == len(suite)


def test_suite_is_seeded(suite):
    again = generate_suite(0, counts={"traps": 5, "mazes": 2})
    mine = [m for m in suite if m.family in ("traps", "mazes")]
    assert np.array_equal(again[0].rects, mine[0].rects)
    assert generate_suite(1, counts={"sparse": 1})[0].optimal_m != suite[0].optimal_m


def test_every_map_is_solvable_and_its_optimal_path_is_clear(suite):
    for m in suite:
        obs = m.obstacles()
        assert obs.point_violations(np.vstack([m.start, m.goal])).sum() == 0
        length, path = optimal_path(obs, m.start, m.goal, m.bounds)
        assert np.isfinite(length) and length == pytest.approx(m.optimal_m)
        assert np.array_equal(path[-1], m.goal)
        assert segment_safety(path, m.rects, m.margin_m) == (0, 0), m.name
        assert length >= np.hypot(*(m.start - m.goal)) - 1e-9


@pytest.mark.parametrize("pick", ["cup", "mazes", "dense"])
def test_optimal_length_agrees_with_a_shapely_grid_search(suite, pick):
    m = next(x for x in suite if x.kind == pick)
    g = grid_length(m.rects, m.margin_m, m.start, m.goal, m.bounds, cell_m=0.5)
    # the grid path is a real path (shapely-clear edges): never shorter than the optimum but
    # for the optimum's octagon corners; 16-connected moves overshoot by at most ~2-3 %
    assert m.optimal_m <= g * 1.002
    assert g <= m.optimal_m * 1.035


def test_runner_oracle_counts_crossings_and_breaches():
    rects = np.array([[40.0, 40.0, 60.0, 60.0]])
    through = np.array([[30.0, 50.0], [70.0, 50.0]])
    grazing = np.array([[30.0, 60.5], [70.0, 60.5]])
    assert segment_safety(through, rects, 1.0) == (1, 1)
    assert segment_safety(grazing, rects, 1.0) == (0, 1)
    assert segment_safety(grazing, rects, 0.4) == (0, 0)


@pytest.mark.parametrize("profile", ["safe", "memory", "guided"])
def test_every_profile_keeps_every_segment_clear_on_trap_samples(suite, profile):
    sample = [next(m for m in suite if m.kind == k) for k in TRAP_KINDS]
    cfg = suite_config(profile, "region")
    from dataclasses import replace

    cfg = replace(cfg, max_steps=80)
    results = [run_map(m, cfg) for m in sample]
    assert sum(r.violations + r.breaches for r in results) == 0
    if profile == "guided":
        assert all(r.success for r in results)
    s = summarise(results)
    assert s["maps"] == len(sample) and s["violations"] == 0


def test_bench_suite_command_prints_a_table(monkeypatch):
    import companion.suite.bench as sb
    from companion.cli import app

    monkeypatch.setenv("COLUMNS", "250")
    monkeypatch.setattr(sb, "quick_maps", lambda maps: [m for m in maps if m.kind in ("sparse",)][:2])
    r = CliRunner().invoke(app, ["bench", "suite", "--quick", "--profile", "guided", "--sensing", "known"])
    assert r.exit_code == 0, r.output
    assert "guided" in r.output and "overall" in r.output and "100.0 %" in r.output
    bad = CliRunner().invoke(app, ["bench", "suite", "--profile", "nope"])
    assert bad.exit_code == 2


def test_suite_margin_is_flight_like():
    assert 1.0 <= MARGIN_M <= 2.0
