"""How a fleet keeps apart: :class:`FleetConfig` (distances in metres, times in vehicle seconds)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion import defaults
from companion.errors import ConfigError


@dataclass(frozen=True, slots=True)
class FleetConfig:
    """The separation rules every member of a fleet plans with (companion/fleet/separation.py).

    ``separation_m`` is the least horizontal distance between two vehicles; another vehicle is
    an obstacle of radius ``separation_m`` plus its stopping distance at ``accel_mps2`` around
    the segment from its measured position to its current target. A vehicle of lower rank
    (priority, then sysid) also keeps a higher one's *way* clear — the right of way: its route
    ahead for as far as it flies in ``way_time_s`` at its measured speed, at least ``way_min_m``
    and at most ``route_ahead_m`` (a vehicle that waits for others itself blocks little). ADS-B traffic is a ``traffic_radius_m`` obstacle stretched ``traffic_lookahead_s``
    along its velocity; aircraft more than ``traffic_vertical_m`` above or below are ignored."""

    separation_m: float = defaults.SEPARATION_M
    accel_mps2: float = defaults.FLEET_ACCEL_MPS2
    route_ahead_m: float = defaults.ROUTE_AHEAD_M
    way_min_m: float = defaults.WAY_MIN_M
    way_time_s: float = defaults.WAY_TIME_S
    traffic_radius_m: float = defaults.TRAFFIC_RADIUS_M
    traffic_lookahead_s: float = defaults.TRAFFIC_LOOKAHEAD_S
    traffic_vertical_m: float = defaults.TRAFFIC_VERTICAL_M
    traffic_timeout_s: float = defaults.TRAFFIC_TIMEOUT_S
    give_way_timeout_s: float = defaults.GIVE_WAY_TIMEOUT_S
    #: another vehicle's shapes are grown by this much and rebuilt only when it moved farther (m)
    shape_slack_m: float = defaults.FLEET_SHAPE_SLACK_M
    #: a member stuck among the others holds, waits and tries again at least this many times
    stuck_retries: int = defaults.FLEET_STUCK_RETRIES

    def __post_init__(self) -> None:
        for name in ("separation_m", "accel_mps2", "traffic_radius_m", "traffic_timeout_s", "give_way_timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a number > 0, got {v!r}")
        self.check_retries()
        for name in ("route_ahead_m", "way_min_m", "way_time_s", "traffic_lookahead_s", "traffic_vertical_m",
                     "shape_slack_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a number >= 0, got {v!r}")

    def check_retries(self) -> None:
        if isinstance(self.stuck_retries, bool) or not isinstance(self.stuck_retries, int) or not 0 <= self.stuck_retries <= 10:
            raise ConfigError(f"stuck_retries must be an integer 0..10, got {self.stuck_retries!r}")

    def way_m(self, speed_mps: float) -> float:
        """How much of a route ahead a vehicle at ``speed_mps`` claims (see the class docstring)."""
        return min(self.route_ahead_m, max(self.way_min_m, float(speed_mps) * self.way_time_s))

    def stopping_m(self, speed_mps: float) -> float:
        """Distance to brake from ``speed_mps`` at :attr:`accel_mps2` (v² / 2a)."""
        return float(speed_mps) ** 2 / (2.0 * self.accel_mps2)
