"""Flights in wind against the mock over UDP (issue 24): 8 m/s from the east is flown on both
dialects without a fallback or a breach, the strong wind told; 12 m/s overpowers ArduCopter at
its 30° limit and the flight comes down at once (exit 12): a guided descent at the vehicle's own
descent limit to 3 m, holding the point where the wind won, then LAND — keeping every zone and the
area."""

from __future__ import annotations

import numpy as np
import pytest

from companion.app.demo import run_demo
from companion.exits import EXIT_OK, EXIT_WIND
from sim.physics.wind import WindConfig
from tests.integration.test_flights import mission_cfg, speedup

pytestmark = [pytest.mark.timeout(180), pytest.mark.slow]


def _events(res, name: str) -> list[dict]:
    return [e for e in res.flight.events if e.get("event") == name]


# the mock ArduCopter at its 30° limit past map #1's zone at (66-74, 50-55) entered it in about 1
# flight of 10 until the lean governor also slowed a vehicle blown across its route (32 of 32 clear since)
@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
async def test_a_strong_wind_is_flown_and_told(dialect, map1):
    res = await run_demo(map1, dialect, speedup(dialect), mission_cfg=mission_cfg(dialect),
                         vehicle_overrides={"wind": WindConfig(8.0, 90.0)})
    assert res.flight.exit_code == EXIT_OK and res.flight.reached, res.flight.reason
    assert res.breaches == 0 and res.collisions == 0
    assert _events(res, "wind_strong") and not _events(res, "wind_beyond_limit")
    assert not _events(res, "cruise_paused")


@pytest.mark.parametrize("dialect, limit_deg", [("ardupilot", 30.0), ("px4", 45.0)])
async def test_a_wind_beyond_the_tilt_limit_lands_the_vehicle_before_it_is_blown_away(map1, dialect, limit_deg):
    res = await run_demo(map1, dialect, speedup(dialect), mission_cfg=mission_cfg(dialect),
                         vehicle_overrides={"wind": WindConfig(12.0, 90.0)})
    assert res.flight.exit_code == EXIT_WIND and not res.flight.reached
    assert "wind beyond the vehicle's limit" in res.flight.reason
    assert res.breaches == 0 and res.collisions == 0
    (verdict,) = _events(res, "wind_beyond_limit")
    assert verdict["tilt_deg"] >= 0.9 * limit_deg and verdict["limit_deg"] == pytest.approx(limit_deg)
    assert res.flight.left_ground
    (descent,) = _events(res, "wind_descent")  # LAND alone: 0.5 m/s below 10 m, twice the drift
    assert descent["from_alt_m"] > 8.0 and descent["to_alt_m"] == pytest.approx(3.0)
    modes = [e["mode"] for e in _events(res, "autopilot_mode")]
    assert modes[-1].endswith("LAND") and res.track_ned[-1, 2] > -0.3  # landed
    # back over the point where the wind won before LAND (which lands where it is switched): PX4
    # touched down about 4.5 m downwind of it without (8.5-9 m from the start)
    assert float(np.hypot(*(res.track_ned[-1, :2] - np.asarray(descent["at_ne"])))) < 2.0
