"""A fleet flown by one companion against the mock fleet (each vehicle its own UDP endpoint, in a
process of its own) over loopback (issue 13). The truth — every pair's least distance, breaches,
the closest approach to traffic — is the mock vehicles', never the companion's own belief."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString

from companion.app.demo_fleet import run_fleet_demo
from companion.exits import EXIT_OK
from companion.fleet.config import FleetConfig

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow]

GEO = Path(__file__).resolve().parents[2] / "geofences"
SPEEDUP = 10.0


def events(res, name: str) -> dict[str, list[dict]]:
    return {m.spec.name: [e for e in m.result.events if e["event"] == name] for m in res.fleet.members}


def assert_ok(res):
    assert res.exit_code == EXIT_OK, (res.reason, [(m.spec.name, m.result.reason) for m in res.fleet.members])
    assert all(m.result.reached for m in res.fleet.members)
    assert not any(res.breaches.values())
    assert res.min_separation_m >= res.separation_m


async def test_two_vehicles_head_on_through_one_gap_both_arrive_keep_apart_and_same_seed_same_flight(tmp_path):
    """Head-on through the one gap, twice with the same seed. Each time: both arrive, separation
    held, the northbound (priority 1) never waits for the southbound, which stands aside, and the
    two are never in the gap together. Same seed, same flight: the loopback runs on the wall clock,
    so a flight is not bit-reproducible — where (and on which side) the one giving way waits
    depends on when it saw the other — but the same vehicle gives way and the one with the right
    of way flies the same path (within 5 m)."""
    runs = [await run_fleet_demo(GEO / "fleet_gap2.json", speedup=SPEEDUP, seed=3,
                                 out=tmp_path / f"f{k}.png", log_path=tmp_path / f"t{k}.jsonl") for k in range(2)]
    for res in runs:
        assert_ok(res)
        waits = {m.spec.name: m.longest_wait_s for m in res.fleet.members}
        assert waits["southbound"] > waits["northbound"]
        tr = {res.names[k]: v for k, v in res.tracks.items()}
        origin_north = 10.0  # the truth frame is the first vehicle's home, (10, 30) of the scenario
        in_gap = lambda t: (t[:, 1] + origin_north >= 46) & (t[:, 1] + origin_north <= 54)  # noqa: E731
        nb, sb = tr["northbound"], tr["southbound"]
        both = np.intersect1d(np.round(nb[in_gap(nb), 0], 1), np.round(sb[in_gap(sb), 0], 1))
        assert len(both) == 0
    a, b = ({r.names[k]: LineString(v[:, 1:3]) for k, v in r.tracks.items()} for r in runs)
    assert a["northbound"].hausdorff_distance(b["northbound"]) < 5.0
    assert (tmp_path / "f0.png").stat().st_size > 0 and (tmp_path / "t0.northbound.jsonl").is_file()


async def test_four_vehicles_swapping_corners_cross_in_the_middle_without_loss_of_separation():
    res = await run_fleet_demo(GEO / "fleet_square4.json", speedup=SPEEDUP)
    assert_ok(res)
    # the paths really cross: every pair of tracks intersects in the open square
    lines = [LineString(t[:, 1:3]) for t in res.tracks.values()]
    assert sum(a.intersects(b) for i, a in enumerate(lines) for b in lines[i + 1:]) >= 4


async def test_a_vehicle_whose_link_drops_holds_while_the_others_go_on():
    # the southbound's link is down (both ways) for 12 s of vehicle time from t = 25 s
    res = await run_fleet_demo(GEO / "fleet_gap2.json", speedup=SPEEDUP, per_vehicle={2: {"outage": (25.0, 12.0)}})
    by = {m.spec.name: m for m in res.fleet.members}
    assert by["northbound"].result.reached and by["northbound"].result.exit_code == EXIT_OK
    lost = events(res, "link_lost")
    assert lost["southbound"] and not lost["northbound"]
    assert not any(res.breaches.values())
    assert res.min_separation_m >= res.separation_m
    # the link came back and the flight resumed (--on-link-loss resume, the default)
    assert by["southbound"].result.reached, by["southbound"].result.reason


async def test_adsb_traffic_crossing_the_route_makes_the_vehicle_give_way():
    res = await run_fleet_demo(GEO / "traffic_crossing.json", speedup=SPEEDUP)
    assert_ok(res)
    near = res.min_traffic_m[1]
    cfg = FleetConfig()
    assert near >= cfg.traffic_radius_m - 2.0, near
    waited = events(res, "waiting")["solo"]
    assert any("traffic:A1B2C3" in e["near"] for e in waited)


async def test_without_its_traffic_exclusion_the_same_vehicle_flies_into_the_aircraft(tmp_path):
    """The negative of the test above: the vehicle's route really meets the aircraft — the bound the
    test above holds (radius − 2 m) is broken without the rule. The encounter must not hang on the
    vehicle's timing (it follows the loopback's wall clock, issue 26: a busy CI box flew the route
    late and passed behind the 10 m/s aircraft), so here the same aircraft crosses at 0.1 m/s: it
    sits beside the route (5–10 m east of it) whenever the vehicle passes."""
    scenario = json.loads((GEO / "traffic_crossing.json").read_text())
    scenario["traffic"][0]["track"] = [[0, 40, 60], [200, 40, 40]]
    slow = tmp_path / "traffic_crossing_slow.json"
    slow.write_text(json.dumps(scenario))
    res = await run_fleet_demo(slow, speedup=SPEEDUP, fleet_cfg=FleetConfig(traffic_radius_m=0.1, traffic_lookahead_s=0.0))
    assert res.min_traffic_m[1] < FleetConfig().traffic_radius_m - 2.0
