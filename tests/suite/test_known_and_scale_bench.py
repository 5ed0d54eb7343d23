"""`beeline bench known` / `bench scale` (issue 14): they run, report what they measure, refuse
options of other benchmarks. Numbers are reported, never asserted as timings."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from companion.cli import app
from companion.suite import known_bench, scale_bench


def test_known_bench_plans_each_method_and_writes_json(tmp_path):
    out = tmp_path / "known.json"
    assert known_bench.run_known_bench(2, 0, str(out)) == 0
    doc = json.loads(out.read_text())
    assert set(doc["summary"]) == set(known_bench.METHODS)
    route = doc["summary"]["route"]
    assert route["arrived"] == route["maps"] == route["clear"] == 2
    assert route["ratio_max"] <= 1.005


def test_scale_measure_small_map():
    row = scale_bench.measure(20, 0, dense=True, flight=True)
    assert row["success"] and row["crossings"] == 0
    assert row["ratio_optimum"] <= 1.005 and "dense_ms" in row and row["step_p50_ms"] > 0
    assert abs(scale_bench.side_for(20) - 100.0) < 1e-9 and abs(scale_bench.side_for(10_000) - 5000.0) < 1e-6


def test_fitted_exponent():
    z = np.array([10, 100, 1000])
    assert abs(scale_bench.fitted_exponent(z, 3.0 * z ** 1.5) - 1.5) < 1e-9
    assert np.isnan(scale_bench.fitted_exponent([10], [1.0]))


def test_bench_known_and_scale_refuse_other_options():
    r = CliRunner().invoke(app, ["bench", "scale", "--maps", "3"])
    assert r.exit_code == 2 and "--maps" in r.output
    r = CliRunner().invoke(app, ["bench", "known", "--vehicles", "3"])
    assert r.exit_code == 2 and "--vehicles" in r.output
    r = CliRunner().invoke(app, ["bench", "known", "--maps", "0"])
    assert r.exit_code == 2 and "--maps" in r.output
