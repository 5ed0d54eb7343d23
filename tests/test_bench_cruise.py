"""`beeline bench cruise`'s measurement of one flight: the time against the time-optimal time of
the route it planned (a bound no flight beats), in wind and calm."""

from __future__ import annotations

import pytest

from companion.bench_cruise import ROOT, WIND, _fly

pytestmark = [pytest.mark.timeout(180), pytest.mark.slow]


@pytest.mark.parametrize("wind", [None, WIND])
def test_a_flight_is_measured_against_the_lower_bound_of_its_route(wind):
    row = _fly(ROOT / "geofences" / "map2.json", "ardupilot", 5.0, "pos+vel", 20.0, 10.0, wind=wind)
    assert row["exit"] == 0 and row["breaches"] == 0
    assert row["wind"] == ("calm" if wind is None else "8 m/s from 90°")
    assert row["bound_s"] > 0 and row["ratio"] >= 1.0  # nothing flies the route faster than its bound
    assert row["route_m"] > 0 and row["path_m"] > 0 and row["min_clear_m"] >= 1.5


def test_a_route_planned_afresh_drops_what_was_planned_beyond_the_vehicle():
    """The route measured is the one flown: a re-plan from the vehicle's position cuts the route
    planned before at its point nearest the vehicle (no dropped plan, no way back)."""
    from types import SimpleNamespace

    import numpy as np

    from companion.bench_cruise import route_of

    f = SimpleNamespace(track_ne=np.array([[0.0, 0.0]]),
                        targets_ne=[[10.0, 0.0], [20.0, 0.0], [30.0, 0.0], [12.0, 5.0], [20.0, 10.0]],
                        route_restarts=[(3, [12.0, 1.0])])   # at (12, 1) it planned afresh
    r = route_of(f)
    assert r.tolist() == [[0.0, 0.0], [10.0, 0.0], [12.0, 0.0], [12.0, 5.0], [20.0, 10.0]]
    f.route_restarts = []
    assert len(route_of(f)) == 6  # without a restart: every planned step
