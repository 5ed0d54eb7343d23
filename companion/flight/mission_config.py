"""How to fly a mission: :class:`MissionConfig` (altitudes, rates, acceptance, ``then``) and the per-leg altitudes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Sequence

from companion import defaults
from companion.flight.cruise import CruiseConfig
from companion.flight.failsafes import FailsafeConfig
from companion.planning.config import PlannerConfig
from companion.sensing.config import SensorConfig

Then = Literal["land", "rtl", "hold"]
FLIGHT_TRACKING_BUDGET_M = defaults.FLIGHT_TRACKING_BUDGET_M


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """How to fly. Times are vehicle seconds (see ``time_scale``); ``alt_m`` is above home.

    ``then``: ``land``; ``rtl`` — fly the planner's route back to home around the zones under the
    companion's control, then land (the autopilot's own RTL flies a straight line through them);
    ``hold`` — hold without RC sticks (ArduCopter BRAKE, PX4 AUTO.LOITER).
    """

    alt_m: float = defaults.ALT_M
    rate_hz: float = defaults.RATE_HZ
    acceptance_m: float = defaults.ACCEPTANCE_M
    #: A waypoint counts as reached within ``acceptance_m`` horizontally and this vertically.
    alt_acceptance_m: float = 1.0
    stale_s: float = 5.0
    then: Then = defaults.THEN
    planner: PlannerConfig = field(default_factory=lambda: PlannerConfig(profile=defaults.PROFILE, sensing=defaults.FLIGHT_SENSING,
                                                                         margin_m=defaults.FLIGHT_MARGIN_M,
                                                                         tracking_budget_m=FLIGHT_TRACKING_BUDGET_M))
    seed: int = defaults.SEED
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    status: bool = False
    takeoff_timeout_s: float = 60.0
    land_timeout_s: float = 120.0
    #: Vehicle seconds per wall second (the mock vehicle's --speedup; 1 for a real vehicle). The
    #: rate, stale/stuck/link-loss times are in vehicle time and divided by it on the wall clock,
    #: so PX4's 1 s offboard-loss timer and a 3 s outage mean the same at any speedup.
    time_scale: float = defaults.TIME_SCALE
    #: Run the planning steps in a worker process (True) or a worker thread (False: for
    #: environments without processes; the numpy step then shares the GIL with the stream).
    planner_process: bool = True
    #: The proximity sensors (companion/sensing/): readings fused into the world before every
    #: planning step, a hold when the stream stops. None: no sensing (the flight as before).
    sensors: SensorConfig | None = None
    #: The pace of the flight (companion/flight/cruise.py): continuous flight at ``speed_mps``
    #: (None: the vehicle's own) or, with ``continuous=False``, a stop at every planning step.
    #: Continuous flight applies without sensors and without a fleet (those plan step by step).
    cruise: CruiseConfig = field(default_factory=CruiseConfig)
    #: Metres farther than the margin the planner keeps from every zone for the autopilot's own
    #: position hold (companion/flight/standoff.py): None = the autopilot's (PX4 0.6, ArduPilot 0).
    standoff_m: float | None = None
    #: The standoff applied to ``planner.margin_m`` (:meth:`with_standoff`); None until then.
    applied_standoff_m: float | None = None

    def with_standoff(self, standoff_m: float) -> MissionConfig:
        """This config with ``standoff_m`` added to the planner's margin (once: a config that has
        one keeps it)."""
        if self.applied_standoff_m is not None:
            return self
        from dataclasses import replace

        return replace(self, planner=replace(self.planner, margin_m=self.planner.margin_m + standoff_m),
                       applied_standoff_m=float(standoff_m))

    @property
    def user_margin_m(self) -> float:
        """The margin asked for (``--margin``), without the standoff."""
        return self.planner.margin_m - (self.applied_standoff_m or 0.0)

    @property
    def margin_m(self) -> float:
        """The safety margin around every zone: the planner's, so obstacles and planner agree."""
        return self.planner.margin_m

    def __post_init__(self) -> None:
        from companion.flight.standoff import MAX_STANDOFF_M

        if self.standoff_m is not None and not (math.isfinite(self.standoff_m) and 0 <= self.standoff_m <= MAX_STANDOFF_M):
            raise ValueError(f"standoff must be 0..{MAX_STANDOFF_M:g} m, got {self.standoff_m!r}")
        if not (math.isfinite(self.alt_m) and self.alt_m > 0):
            raise ValueError(f"altitude must be > 0 m, got {self.alt_m!r}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 2.0):
            raise ValueError(f"setpoint rate must be > 2 Hz (PX4 leaves OFFBOARD below it), got {self.rate_hz!r}")
        if not (math.isfinite(self.acceptance_m) and self.acceptance_m > 0):
            raise ValueError(f"acceptance radius must be > 0 m, got {self.acceptance_m!r}")
        if not (math.isfinite(self.alt_acceptance_m) and self.alt_acceptance_m > 0):
            raise ValueError(f"altitude acceptance must be > 0 m, got {self.alt_acceptance_m!r}")
        if not (math.isfinite(self.time_scale) and self.time_scale > 0):
            raise ValueError(f"time scale must be > 0, got {self.time_scale!r}")
        if self.sensors is not None and not isinstance(self.sensors, SensorConfig):
            raise ValueError(f"sensors must be a SensorConfig or None, got {type(self.sensors).__name__}")
        if self.then not in ("land", "rtl", "hold"):
            raise ValueError(f"--then must be land, rtl or hold, got {self.then!r}")


def leg_altitudes(n_legs: int, alts_m: Sequence[float | None] | None, default_m: float) -> tuple[float, ...]:
    """(n_legs,) altitude above home per leg: ``alts_m[i]`` when it is a finite number > 0, else
    ``default_m`` (a file's 0 or missing altitude means "not given"; a copter leg at 0 m is not a
    flight). ``alts_m`` must be empty/None or have one entry per leg."""
    if not alts_m:
        return (float(default_m),) * n_legs
    if len(alts_m) != n_legs:
        raise ValueError(f"{len(alts_m)} altitudes for {n_legs} legs: give one per waypoint or none")
    return tuple(float(a) if a is not None and math.isfinite(a) and a > 0 else float(default_m) for a in alts_m)

