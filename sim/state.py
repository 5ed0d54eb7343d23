"""Vehicle state records: the true-state snapshot `VehicleState` (what tests and the truth log
read) and the guided/offboard `Target` (local NED, metres and m/s, relative to home)."""

from __future__ import annotations

from dataclasses import dataclass

# MAV_LANDED_STATE values
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4


@dataclass(frozen=True, slots=True)
class VehicleState:
    """A snapshot of the true state (local NED relative to the EKF origin = home)."""

    time_s: float
    north_m: float
    east_m: float
    down_m: float
    vn: float
    ve: float
    vd: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    rel_alt_m: float
    yaw_deg: float
    armed: bool
    mode: str
    landed: bool
    landed_state: int
    breach_count: int
    in_breach: bool
    collision_count: int = 0    # entries into unmapped obstacles (sim/world/collisions.py)
    in_collision: bool = False


@dataclass(frozen=True, slots=True)
class Target:
    """Guided/offboard target in local NED. kind: 'pos' | 'vel' | 'takeoff'."""

    kind: str
    n: float = 0.0
    e: float = 0.0
    d: float = 0.0
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    yaw: float | None = None
    t_s: float = 0.0
    type_mask: int = 0
