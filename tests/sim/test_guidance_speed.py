"""The mock's speed limit under MAV_CMD_DO_CHANGE_SPEED, per dialect and mode (sim/autopilot/)."""

from __future__ import annotations

import pytest

from sim import MockVehicle, VehicleConfig


@pytest.mark.parametrize("dialect,mode,limited", [("ardupilot", "GUIDED", True), ("px4", "OFFBOARD", False),
                                                  ("px4", "AUTO.MISSION", True)])
async def test_do_change_speed_limits_guided_but_not_px4_offboard(dialect, mode, limited):
    async with MockVehicle(VehicleConfig(dialect=dialect, listen=("127.0.0.1", 0))) as v:
        ap = v.autopilot
        ap.set_speed_override(2.0)
        ap.set_mode(mode, reason="test")
        vmax = ap.current_limits().max_speed_h_mps
        # PX4 OFFBOARD is bounded by MPC_XY_VEL_MAX alone (PX4's default 12 m/s)
        assert vmax == (2.0 if limited else (12.0 if dialect == "px4" else 5.0))
