"""`beeline bench soak`: the draws are seeded and independent, the child-process harness classifies
crashes and hangs, and a 2-flight smoke run produces a report whose counts add up.

These tests check the tool, not the flights: the outcomes of the faulty flights are what the
soak reports (docs/benchmarks.md), never asserted here; no timings are asserted either.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.flight import errors as flight_errors
from companion.stress.scenarios import DrawConfig, FlightDraw, draws, write_map
from companion.stress.soak import SoakConfig, exit_code_names, run_flight, run_soak


def test_draws_are_seeded_and_independent_of_the_flight_count():
    a = draws(5, seed=7)
    assert a == draws(5, seed=7)
    assert draws(8, seed=7)[:5] == a           # flight k depends on (seed, k) only
    assert draws(5, seed=8) != a
    for d in a:
        assert FlightDraw.from_json(json.loads(json.dumps(d.to_json()))) == d


def test_draws_cover_the_fault_ranges_and_every_hemisphere():
    ds = draws(400, seed=3)
    assert {d.dialect for d in ds} == {"ardupilot", "px4"}
    assert {d.signing for d in ds} == {True, False}
    assert all(0.0 <= d.loss <= 0.30 and 0.0 <= d.latency_ms <= 200.0 for d in ds)
    outages = [d.outage for d in ds if d.outage is not None]
    assert outages and all(1.0 <= dur <= 5.0 and start >= 0 for start, dur in outages)
    assert any(d.gps_glitch_at_s is not None for d in ds) and any(d.gps_glitch_at_s is None for d in ds)
    maps = {d.map for d in ds}
    assert {"geofences/map1.json", "geofences/map2.json"} <= maps
    origins = np.array([d.origin[:2] for d in ds if d.origin is not None])
    assert np.all(np.abs(origins[:, 0]) <= 60.0) and np.all(np.abs(origins[:, 1]) <= 180.0)
    quadrants = {(lat >= 0, lon >= 0) for lat, lon in origins}
    assert len(quadrants) == 4                   # north/south × east/west


def test_random_maps_are_scenarios_on_their_origin(tmp_path):
    d = next(d for d in draws(50, seed=1, cfg=DrawConfig(small_maps=True)) if d.origin is not None)
    p = write_map(d, tmp_path)
    obj = json.loads(p.read_text())
    assert obj["origin"] == list(d.origin)
    assert obj["frame"] == "local_ned" and obj["obstacles"] and len(obj["start"]) == 2
    from companion.flight.demo import place_map

    fs, anchor, start, goal, _ = place_map(p)
    assert anchor.lat_deg == pytest.approx(d.origin[0]) and anchor.lon_deg == pytest.approx(d.origin[1])


def test_exit_codes_come_from_the_flight_layer():
    names = exit_code_names()
    assert names[flight_errors.EXIT_OK] == "EXIT_OK"
    assert names[flight_errors.EXIT_BREACH] == "EXIT_BREACH"
    assert 70 not in names                         # the child's crash code is not a flight outcome


def test_a_child_that_hangs_is_killed_and_counted(tmp_path):
    d = draws(1, seed=0, cfg=DrawConfig(small_maps=True))[0]
    rec = run_flight(d, seed=0, speedup=10.0, timeout_s=0.3, workdir=tmp_path)  # far too short to fly
    assert rec.outcome == "hang" and rec.exit_code is None and not rec.arrived


def test_a_child_without_a_result_is_a_crash(tmp_path):
    d = draws(1, seed=0, cfg=DrawConfig(small_maps=True))[0]
    bad = FlightDraw(**{**d.to_json(), "dialect": "no-such-dialect"})  # the child raises before it flies
    rec = run_flight(bad, seed=0, speedup=10.0, timeout_s=60.0, workdir=tmp_path)
    assert rec.outcome == "crash"
    assert rec.reason and "Traceback" not in rec.reason


@pytest.mark.timeout(120)
def test_soak_smoke_counts_add_up(tmp_path):
    cfg = SoakConfig(flights=2, seed=5, jobs=2, speedup=20.0, timeout_s=60.0, draw=DrawConfig(small_maps=True))
    seen = []
    rep = run_soak(cfg, on_flight=lambda r, done, total: seen.append((r.index, done, total)))
    assert [r.index for r in rep.records] == [0, 1]
    assert sorted(done for _, done, _ in seen) == [1, 2] and {t for *_, t in seen} == {2}
    s = rep.summary()
    assert s["flights"] == 2
    assert s["ok"] + s["failed"] + s["crashes"] + s["hangs"] == 2
    a_clean, n_clean = map(int, s["arrivals_without_glitch"].split("/"))
    a_glitch, n_glitch = map(int, s["arrivals_with_glitch"].split("/"))
    assert n_clean + n_glitch == 2 and a_clean + a_glitch == s["arrivals"] <= 2
    assert s["breaches_not_reported"] <= s["flights_with_breach"] <= 2
    assert sum(n for _, n in rep.causes()) == 2 - s["ok"]
    names = exit_code_names()
    for r in rep.records:
        assert r.outcome in ("ok", "failed", "crash", "hang")
        if r.outcome in ("ok", "failed"):
            assert r.exit_code in names and r.breaches is not None
        assert r.unreported_breach == (r.exit_code == flight_errors.EXIT_OK and bool(r.breaches))
    obj = json.loads(json.dumps(rep.to_json()))
    assert len(obj["flights"]) == 2 and obj["summary"]["flights"] == 2
    assert {"seed", "draw", "exit_code", "reason", "breaches", "arrived", "wall_s"} <= set(obj["flights"][0])
