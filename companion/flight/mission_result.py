"""What a mission did: :class:`MissionResult` — outcome, exit code, track, timing and the summary line's fields."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from companion.flight.errors import EXIT_FAILED, EXIT_OK, FlightError


#: Above this altitude over home (m), armed, a vehicle has left the ground (GPS/baro noise stays below).
LEFT_GROUND_M = 1.0


@dataclass(slots=True)
class MissionResult:
    """What happened. ``track_ne`` (K, 2) is the measured track; times in seconds."""

    reached: bool = False
    legs_reached: int = 0
    legs: int = 0
    reason: str = ""
    exit_code: int = EXIT_FAILED
    error: FlightError | None = None
    path_length_m: float = 0.0
    flight_time_s: float = 0.0
    setpoints_sent: int = 0
    setpoint_rate_hz: float = 0.0
    cycles: int = 0
    plan_times_s: list[float] = field(default_factory=list)
    track_ne: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    targets_ne: list[list[float]] = field(default_factory=list)
    #: Continuous flight planned its route afresh from the vehicle's position: (how many of
    #: ``targets_ne`` came before, that position) — the route flown drops what was planned beyond it.
    route_restarts: list[tuple[int, list[float]]] = field(default_factory=list)
    origin_source: str | None = None
    dialect: str = ""
    events: list[dict] = field(default_factory=list)
    link_counters: dict = field(default_factory=dict)
    time_scale: float = 1.0
    max_stream_gap_s: float = 0.0
    #: The margin asked for and the standoff kept beyond it (companion/flight/standoff.py), m.
    margin_m: float = float("nan")
    #: With sensing: the measured track's least clearance to the final sensed rectangles (m; nan
    #: without any). ``min_clearance_m`` is to the zones known in advance (and the area's border).
    min_sensed_clearance_m: float = float("nan")
    standoff_m: float = 0.0
    #: the legs (takeoff done → last goal reached), vehicle s, and the mean ground speed over them
    #: (measured track length / that time), m/s; NaN when the legs did not end at the goal
    takeoff_to_arrival_s: float = float("nan")
    mean_speed_mps: float = float("nan")
    #: the measured track's least clearance to the raw zones and the area's border, m (NaN: none)
    min_clearance_m: float = float("nan")
    #: the largest horizontal error the vehicle stated for its position during the flight (m; PX4
    #: ESTIMATOR_STATUS pos_horiz_accuracy, ArduPilot GPS_RAW_INT h_acc), and the least of
    #: (clearance − stated error) over the track: the truth is at least that far, if the vehicle's
    #: figure is honest. NaN: the vehicle stated none.
    clearance_error_m: float = float("nan")
    min_clearance_bound_m: float = float("nan")
    #: the cruise speed flown (m/s) and where it came from (continuous flight; NaN / "": step by step)
    speed_mps: float = float("nan")
    speed_source: str = ""
    #: p50 / p99 of the wall time between two streamed setpoints, ms (the stream's jitter)
    setpoint_interval_ms: tuple[float, float] = (float("nan"), float("nan"))
    #: The longest a streamed target waited for the vehicle's report of it (vehicle s; None: the
    #: vehicle never reported a target), and the holds that kept the target because it was late.
    target_latency_s: float | None = None
    holds_kept_target: int = 0
    planner_mode: str = ""
    #: Zone breaches: what the vehicle reported (FENCE_STATUS, STATUSTEXT) and the measured track showed.
    breaches: int = 0
    breach_detail: dict = field(default_factory=dict)
    #: Whether the flight went home under the companion's control (``then="rtl"``).
    returned_home: bool = False
    #: Proximity sensing (MissionConfig.sensors): whether it was on, the obstacles it found at the
    #: end (groups of touching fused rectangles), the reading messages received, and the time of
    #: each fusion (readings -> grid -> world) before a planning step, seconds.
    sensing: bool = False
    obstacles_discovered: int = 0
    sensor_readings: int = 0
    fuse_times_s: list[float] = field(default_factory=list)
    #: Whether the vehicle was ever armed and more than LEFT_GROUND_M above home this flight: a flight
    #: that never left the ground has no flight time, path, speed or clearance to report.
    left_ground: bool = False
    #: Horizontal distance (m) of the landed vehicle's measured position from where it was told to
    #: land (the last goal, or home after ``then="rtl"``); None when it did not land.
    touchdown_offset_m: float | None = None

    @property
    def verdict(self) -> str:
        """OK only when every leg was reached with no breach; never OK after a breach."""
        if self.breaches:
            return "BREACH"
        return "OK" if self.exit_code == EXIT_OK else "FAILED"

    def plan_ms(self, q: float) -> float:
        return float(np.percentile(self.plan_times_s, q) * 1e3) if self.plan_times_s else float("nan")

    def fuse_plan_ms(self, q: float) -> float:
        """Percentile ``q`` of fusion + planning step per cycle (ms; nan without sensing)."""
        n = min(len(self.fuse_times_s), len(self.plan_times_s))
        if not n:
            return float("nan")
        return float(np.percentile(np.add(self.fuse_times_s[-n:], self.plan_times_s[-n:]), q) * 1e3)

    def summary(self) -> dict:
        """The summary's fields; a flight that never left the ground reports None (shown "—") for its
        flight time, path, speeds and clearance, and says so in ``flight``."""
        flown = self._flown_summary()
        if not self.left_ground:
            flown = {k: None for k in flown}
        return {**self._summary_head(), **({"flight": "never left the ground"} if not self.left_ground else {}),
                **flown, **self._summary_tail()}

    def _flown_summary(self) -> dict:
        return {
            "path_length_m": round(self.path_length_m, 1), "flight_time_s": round(self.flight_time_s, 1),
            **({"flight_time_vehicle_s": round(self.flight_time_s * self.time_scale, 1)} if self.time_scale != 1.0 else {}),
            "takeoff_to_arrival_s": round(self.takeoff_to_arrival_s, 1), "mean_speed_mps": round(self.mean_speed_mps, 2),
            "min_clearance_m": round(self.min_clearance_m, 2),
            **({"min_sensed_clearance_m": round(self.min_sensed_clearance_m, 2)}
               if np.isfinite(self.min_sensed_clearance_m) else {}),
            **({"margin_m": round(self.margin_m, 2), "standoff_m": round(self.standoff_m, 2)}
               if np.isfinite(self.margin_m) else {}),
            **({"clearance_error_m": round(self.clearance_error_m, 2),
                "min_clearance_bound_m": round(self.min_clearance_bound_m, 2)} if np.isfinite(self.clearance_error_m) else {}),
            **({"touchdown_offset_m": round(self.touchdown_offset_m, 2)} if self.touchdown_offset_m is not None else {}),
        }

    def _summary_head(self) -> dict:
        return {"verdict": self.verdict, "reached": self.reached, "breaches": self.breaches,
                "legs": f"{self.legs_reached}/{self.legs}", "reason": self.reason}

    def _summary_tail(self) -> dict:
        sensed = ({"sensed": f"{self.obstacles_discovered} obstacles from {self.sensor_readings} readings",
                   "fuse_plan_p99_ms": round(self.fuse_plan_ms(99), 2)} if self.sensing else {})
        return {
            "setpoints_sent": self.setpoints_sent, "setpoint_rate_hz": round(self.setpoint_rate_hz, 1),
            **({"time_scale": self.time_scale, "setpoint_rate_vehicle_hz": round(self.setpoint_rate_hz / self.time_scale, 1)}
               if self.time_scale != 1.0 else {}),
            **({"cruise_speed_mps": round(self.speed_mps, 2), "cruise_speed_source": self.speed_source}
               if self.speed_source else {"cruise": "step by step"}),
            "setpoint_interval_p50_ms": round(self.setpoint_interval_ms[0], 1),
            "setpoint_interval_p99_ms": round(self.setpoint_interval_ms[1], 1),
            "max_setpoint_gap_ms": round(self.max_stream_gap_s * 1e3, 1), "planning_cycles": self.cycles, "plan_p50_ms": round(self.plan_ms(50), 2), "plan_p99_ms": round(self.plan_ms(99), 2),
            **({"target_latency_s": round(self.target_latency_s, 2)} if self.target_latency_s is not None else {}),
            **({"holds_kept_target": self.holds_kept_target} if self.holds_kept_target else {}),
            "planner": self.planner_mode, "origin": self.origin_source, "dialect": self.dialect, **sensed,
        }

