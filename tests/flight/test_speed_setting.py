"""The pace of a flight against the mock vehicle on loopback: its speed params read back, and
MAV_CMD_DO_CHANGE_SPEED for --speed (companion/flight/speed_setting.py)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.flight.cruise import CruiseConfig
from companion.flight.speed_setting import AP_STOP_LAG_S, set_pace

HOME = (47.3977, 8.5456, 488.0, 0.0)


async def _pace(dialect: str, cfg: CruiseConfig, params: dict | None = None):
    from companion.flight.vehicle import Vehicle
    from companion.mavlink.link import LinkConfig, open_link
    from sim import MockVehicle, VehicleConfig

    vc = VehicleConfig(dialect=dialect, home=HOME, speedup=10.0, listen=("127.0.0.1", 0), params=params or {})
    async with MockVehicle(vc) as v:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{v.listen_address[1]}")) as link:
            veh = Vehicle(link)
            try:
                await veh.wait_ready(10)
                pace = await set_pace(veh, cfg, time_scale=10.0)
            finally:
                veh.close()
        return pace, v.autopilot.speed_override_mps


@pytest.mark.parametrize("dialect,params,limit,accel", [
    ("ardupilot", {"WPNAV_SPEED": 320.0, "WPNAV_ACCEL": 150.0}, 3.2, 1.5),   # cm/s, cm/s²
    ("px4", {"MPC_XY_VEL_MAX": 7.0, "MPC_XY_CRUISE": 7.0, "MPC_ACC_HOR": 3.0}, 7.0, 3.0),
])
async def test_the_default_pace_is_the_vehicles_own_speed_read_back(dialect, params, limit, accel):
    pace, override = await _pace(dialect, CruiseConfig(), params)
    assert pace.speed_mps == pytest.approx(limit) and pace.limit_mps == pytest.approx(limit)
    assert pace.accel_mps2 == pytest.approx(accel)
    assert override is None  # nothing asked of the vehicle


async def test_px4_cruises_at_mpc_xy_cruise_not_at_its_limit():
    """PX4's defaults: MPC_XY_CRUISE 5 m/s is the cruise, MPC_XY_VEL_MAX 12 m/s the limit (a SITL
    flight took 12 m/s as the cruise); a cruise setting above the limit is capped."""
    pace, _ = await _pace("px4", CruiseConfig())
    assert pace.speed_mps == pytest.approx(5.0) and pace.limit_mps == pytest.approx(12.0)
    assert "MPC_XY_CRUISE 5 m/s" in pace.source and "MPC_XY_VEL_MAX 12 m/s" in pace.source
    pace, _ = await _pace("px4", CruiseConfig(), {"MPC_XY_CRUISE": 9.0, "MPC_XY_VEL_MAX": 6.0})
    assert pace.speed_mps == pytest.approx(6.0) and "capped" in pace.source


async def test_speed_is_asked_for_with_do_change_speed():
    pace, override = await _pace("ardupilot", CruiseConfig(speed_mps=3.0))
    assert pace.speed_mps == 3.0 and override == 3.0
    assert "DO_CHANGE_SPEED accepted" in pace.source


async def test_a_speed_above_the_vehicles_limit_on_px4_is_flown_at_the_limit():
    pace, _ = await _pace("px4", CruiseConfig(speed_mps=15.0))
    assert pace.speed_mps == pytest.approx(12.0)
    assert "capped by MPC_XY_VEL_MAX" in pace.source
    assert np.isfinite(pace.accel_mps2)


async def test_px4_offboard_ignores_do_change_speed_and_the_pace_still_holds(tmp_path):
    """PX4 ACKs DO_CHANGE_SPEED (navigator) but OFFBOARD is bounded by MPC_XY_VEL_MAX alone, as on
    the real autopilot: the companion's own pace (the carrot's lead) keeps the speed asked for."""
    from dataclasses import replace

    from companion.app.demo import run_demo
    from tests.integration.test_flights import mission_cfg, speedup
    from tests.integration.conftest import MAP1

    cfg = replace(mission_cfg("px4"), cruise=CruiseConfig(speed_mps=2.5))
    res = await run_demo(MAP1, "px4", speedup("px4"), mission_cfg=cfg)
    sm = res.flight.summary()
    assert res.flight.exit_code == 0 and res.breaches == 0
    assert sm["cruise_speed_mps"] == 2.5
    assert 0 < sm["mean_speed_mps"] <= 2.5 * 1.02


@pytest.mark.parametrize("dialect,params,commit_s", [
    ("ardupilot", {"GUID_TIMEOUT": 2.0}, 2.0),     # how long ArduCopter moves a pos+vel target on
    ("px4", {"MPC_XY_P": 0.5}, 2.0),               # PX4 settles v / MPC_XY_P past its last target
])
async def test_the_pace_reads_what_a_velocity_target_commits_the_vehicle_to(dialect, params, commit_s):
    pace, _ = await _pace(dialect, CruiseConfig(), params)
    assert pace.commit_s == pytest.approx(commit_s)
    # ArduCopter's stop is jerk-limited and BRAKE restarts it after a link back: it begins late
    assert pace.stop_lag_s == (AP_STOP_LAG_S if dialect == "ardupilot" else 0.0)
    # a turn asks no more than the acceleration the position controller shapes with
    assert pace.lat_accel_mps2 is not None and 0 < pace.lat_accel_mps2 <= pace.accel_mps2
