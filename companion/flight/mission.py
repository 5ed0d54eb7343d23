"""The companion loop: fences → local obstacles → one region-limited cABC step per planning cycle
from the vehicle's *measured* position → the next setpoint, streamed by its own task.

:class:`MissionRunner` owns one ``asyncio.TaskGroup`` with the setpoint streamer (default
10 Hz, re-sends the last target), the failsafe guard, the track recorder and the optional rich
status line; the planning cycles run in the owner itself, each step in the runner's planner
worker process (:class:`~companion.flight.planner_worker.PlannerWorker`: started before takeoff,
stopped in the runner's cleanup; ``planner_process=False`` runs it in a thread instead), so the
numpy work never holds the event loop's GIL and the stream keeps its rate. A cycle replans when
the vehicle is within ``acceptance_m`` of the target or the target goes stale (``stale_s``).
Legs (a goal, or a waypoint mission) are flown in order, each at its own altitude when
``leg_alts_m`` gives one, else at ``alt_m``; then ``then`` = land | rtl | hold.

Defence in depth: every planned step is re-checked with the planner's own rule
(``ObstacleSet.steps_valid`` from the *measured* position: the segment clear of the inflated
zones, or — when tracking error has put the vehicle inside a margin — an escape that only gains
clearance and never touches a raw zone) before it is streamed; a failing step is never sent.
Targets keep ``tracking_budget_m`` (0.5 m in flight) more than the margin where the free space
allows, so the vehicle's tracking error stays out of the margin. (The link reader and heartbeat sender are owned by the link's own TaskGroup, see
:func:`companion.mavlink.link.open_link`.)
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

import numpy as np

from companion.errors import ScenarioError
from companion.flight.breach import BreachWatch
from companion.flight.errors import (EXIT_BAD_INPUT, EXIT_BREACH, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, FlightError,
                                     LinkLost, ModeChangedByPilot, PlanningStuck, PositionUntrusted)
from companion.flight.failsafes import FailsafeConfig, StuckDetector, TakeoverWatch, guard
from companion.flight.flightlog import FlightLog, zones_json
from companion.flight.gcs import GcsReporter
from companion.flight.planner_worker import PlannerWorker
from companion.flight.vehicle import Vehicle
from companion.geo.fences import FenceSet
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig
from companion.planning.planner import check_scenario, path_length

log = logging.getLogger(__name__)

Then = Literal["land", "rtl", "hold"]
#: Room kept for the vehicle's tracking error beyond the margin (real PX4 SITL strayed 0.2–1 m).
FLIGHT_TRACKING_BUDGET_M = 0.5


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """How to fly. Times are vehicle seconds (see ``time_scale``); ``alt_m`` is above home.

    ``then``: ``land``; ``rtl`` — fly the planner's route back to home around the zones under the
    companion's control, then land (the autopilot's own RTL flies a straight line through them);
    ``hold`` — hold without RC sticks (ArduCopter BRAKE, PX4 AUTO.LOITER).
    """

    alt_m: float = 10.0
    rate_hz: float = 10.0
    acceptance_m: float = 1.0
    #: A waypoint counts as reached within ``acceptance_m`` horizontally and this vertically.
    alt_acceptance_m: float = 1.0
    stale_s: float = 5.0
    then: Then = "land"
    planner: PlannerConfig = field(default_factory=lambda: PlannerConfig(profile="guided", sensing="known", margin_m=2.0,
                                                                         tracking_budget_m=FLIGHT_TRACKING_BUDGET_M))
    seed: int = 0
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    status: bool = False
    takeoff_timeout_s: float = 60.0
    land_timeout_s: float = 120.0
    #: Vehicle seconds per wall second (the mock vehicle's --speedup; 1 for a real vehicle). The
    #: rate, stale/stuck/link-loss times are in vehicle time and divided by it on the wall clock,
    #: so PX4's 1 s offboard-loss timer and a 3 s outage mean the same at any speedup.
    time_scale: float = 1.0
    #: Run the planning steps in a worker process (True) or a worker thread (False: for
    #: environments without processes; the numpy step then shares the GIL with the stream).
    planner_process: bool = True

    @property
    def margin_m(self) -> float:
        """The safety margin around every zone: the planner's, so obstacles and planner agree."""
        return self.planner.margin_m

    def __post_init__(self) -> None:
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
    origin_source: str | None = None
    dialect: str = ""
    events: list[dict] = field(default_factory=list)
    link_counters: dict = field(default_factory=dict)
    time_scale: float = 1.0
    max_stream_gap_s: float = 0.0
    planner_mode: str = ""
    #: Zone breaches: what the vehicle reported (FENCE_STATUS, STATUSTEXT) and the measured track showed.
    breaches: int = 0
    breach_detail: dict = field(default_factory=dict)
    #: Whether the flight went home under the companion's control (``then="rtl"``).
    returned_home: bool = False

    @property
    def verdict(self) -> str:
        """OK only when every leg was reached with no breach; never OK after a breach."""
        if self.breaches:
            return "BREACH"
        return "OK" if self.exit_code == EXIT_OK else "FAILED"

    def plan_ms(self, q: float) -> float:
        return float(np.percentile(self.plan_times_s, q) * 1e3) if self.plan_times_s else float("nan")

    def summary(self) -> dict:
        return {
            "verdict": self.verdict, "reached": self.reached, "breaches": self.breaches,
            "legs": f"{self.legs_reached}/{self.legs}", "reason": self.reason,
            "path_length_m": round(self.path_length_m, 1), "flight_time_s": round(self.flight_time_s, 1),
            "setpoints_sent": self.setpoints_sent, "setpoint_rate_hz": round(self.setpoint_rate_hz, 1),
            **({"time_scale": self.time_scale, "flight_time_vehicle_s": round(self.flight_time_s * self.time_scale, 1),
                "setpoint_rate_vehicle_hz": round(self.setpoint_rate_hz / self.time_scale, 1)}
               if self.time_scale != 1.0 else {}),
            "max_setpoint_gap_ms": round(self.max_stream_gap_s * 1e3, 1), "planning_cycles": self.cycles, "plan_p50_ms": round(self.plan_ms(50), 2), "plan_p99_ms": round(self.plan_ms(99), 2),
            "planner": self.planner_mode, "origin": self.origin_source, "dialect": self.dialect,
        }


class MissionRunner:
    """Flies ``legs_ne`` (W, 2) around ``fences`` (already in the vehicle's frame).

    ``leg_alts_m`` (W,) optional: each leg's altitude above home (m); a missing, non-finite or
    non-positive entry means ``cfg.alt_m``. The runner owns its planner worker
    (``self.planner``): started before takeoff, closed when :meth:`run` returns or raises.
    """

    def __init__(self, vehicle: Vehicle, fences: FenceSet, legs_ne: np.ndarray, cfg: MissionConfig,
                 flightlog: FlightLog | None = None, on_takeoff: Callable[[], None] | None = None,
                 leg_alts_m: Sequence[float | None] | None = None, gcs: GcsReporter | None = None) -> None:
        self.vehicle = vehicle
        self.fences = fences
        self.legs = np.asarray(legs_ne, dtype=float).reshape(-1, 2)
        self.cfg = cfg
        self.leg_alts_m = leg_altitudes(len(self.legs), leg_alts_m, cfg.alt_m)
        self.flog = flightlog or FlightLog(None)
        self.obstacles = ObstacleSet.from_fences(fences, margin_m=cfg.margin_m)
        self.breach = BreachWatch(ObstacleSet.from_fences(fences, margin_m=0.0), vehicle.target)
        self.bounds = fences.bounds
        self.planner = PlannerWorker(self.obstacles, cfg.planner, self.bounds, cfg.seed, use_process=cfg.planner_process)
        self.result = MissionResult(legs=len(self.legs), dialect=vehicle.dialect.name, origin_source=vehicle.origin_source,
                                    time_scale=cfg.time_scale)
        self.stuck = StuckDetector(cfg.failsafe, clock=lambda: time.monotonic() * cfg.time_scale)
        vehicle.time_scale = cfg.time_scale
        self.watch = TakeoverWatch(vehicle, cfg.failsafe)
        self._track: list[tuple[float, float]] = []
        self._leg = 0
        self._last_plan_s = float("nan")
        self._t_start: float | None = None
        self._on_takeoff = on_takeoff
        #: STATUSTEXT to the ground station on each phase, leg and hold (companion/flight/gcs.py).
        self.gcs = gcs if gcs is not None else GcsReporter(getattr(vehicle, "link", None), legs=len(self.legs))

    # ---------------------------------------------------------------- checks
    def check(self, start_ne: np.ndarray) -> None:
        """ScenarioError if the start is inside a raw zone or any leg end is inside an inflated zone,
        or either is outside the area. A start inside a margin (a vehicle parked near a zone, or
        drifted there) is fine: its first step escapes."""
        raw = self.breach.raw
        prev = start_ne
        for i, leg in enumerate(self.legs):
            check_scenario(self.obstacles, leg, leg, self.bounds)
            check_scenario(raw if i == 0 else self.obstacles, prev, prev, self.bounds)
            prev = leg

    def step_is_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """The last line of defence before a target is streamed: the planner's own rule
        (:meth:`ObstacleSet.steps_valid` — a clear segment, or a valid escape from the margin)."""
        return bool(self.obstacles.steps_valid(np.asarray(a, dtype=float), np.asarray(b, dtype=float)[None])[0])

    def _event(self, name: str, **fields) -> None:
        rec = {"event": name, **fields}
        self.result.events.append(rec)
        self.flog.write("event", **rec)
        self.gcs.on_event(name, fields)

    # ---------------------------------------------------------------- run
    async def run(self) -> MissionResult:
        v = self.vehicle
        why = v.trust.reason(v.vehicle_time_s())
        if why is not None:  # never judge (or leave) the start from a glitching estimate
            try:
                await self._wait_trusted_on_ground(why)
            except PositionUntrusted as err:
                self._fail(err)
                self._finish()
                return self.result
        start = v.position_ne()
        self.flog.write(
            "start", dialect=v.dialect.name, origin=[v.frame.lat_deg, v.frame.lon_deg, v.frame.alt_m],
            origin_source=v.origin_source, setpoint_frame=v.setpoint_frame, zones=zones_json(self.fences),
            margin_m=self.cfg.margin_m, legs_ne=self.legs, start_ne=start, alt_m=self.cfg.alt_m,
            leg_alts_m=list(self.leg_alts_m), rate_hz=self.cfg.rate_hz, planner=str(self.cfg.planner),
        )
        try:
            self.check(start)
        except ScenarioError as err:
            # The vehicle is not where the fence file expects (wrong file, or wrong home): nothing flies.
            self.result.reason = (f"{err}: the vehicle is at ({start[0]:.1f}, {start[1]:.1f}) m from its origin — "
                                  "wrong fence file, or wrong home?")
            self.result.exit_code = EXIT_BAD_INPUT
            self.result.error = err  # type: ignore[assignment]
            self._event("error", type="ScenarioError", message=self.result.reason)
            self._finish()
            return self.result
        self._warn_autopilot_rtl(start)
        removers = [v.link.add_listener(self.watch.on_message), v.link.add_listener(self.breach.on_message),
                    v.link.add_text_listener(self.breach.on_text)]
        try:
            # Spawning takes ~0.5 s of the other core: start it now, it comes up during takeoff.
            self.planner.start()
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    tg.create_task(v.stream_setpoints(self.cfg.rate_hz * self.cfg.time_scale), name="setpoint-streamer"),
                    tg.create_task(guard(v, self.watch, self.cfg.failsafe, on_event=self._event, time_scale=self.cfg.time_scale),
                                   name="failsafe-guard"),
                    tg.create_task(self._record(), name="track-recorder"),
                ]
                if self.cfg.status:
                    tasks.append(tg.create_task(self._status(), name="status-line"))
                try:
                    await self._fly()
                finally:
                    for t in tasks:
                        t.cancel()
        except BaseExceptionGroup as eg:
            err = _first_flight_error(eg)
            if err is None:
                raise
            await self._hold_after_error(err)
            self._fail(err)
        except FlightError as err:
            await self._hold_after_error(err)
            self._fail(err)
        except asyncio.CancelledError:
            await self._hold_on_interrupt()
            raise
        finally:
            self.planner.close()
            for remove in removers:
                remove()
            self._finish()
        return self.result

    def _warn_autopilot_rtl(self, start: np.ndarray) -> None:
        """The autopilot's own RTL (used only when the companion can no longer command: a lost link)
        flies a straight line home: say at start-up from which leg ends it would cross a zone."""
        home = self._home_ne(start)
        ends = np.vstack([start[None], self.legs])
        clear = self.obstacles.segments_clear(ends, np.repeat(home[None], len(ends), axis=0))
        bad = [i for i, ok in enumerate(clear) if not ok]
        if bad:
            where = ", ".join("the start" if i == 0 else f"waypoint {i}" for i in bad)
            msg = (f"the autopilot's own RTL flies straight home and would cross a zone from {where}: it is used only "
                   "if the companion loses the link (PX4: consider COM_OBL_RC_ACT = 5, Hold)")
            log.warning("%s", msg)
            self._event("autopilot_rtl_unsafe", from_points=bad, message=msg)

    def _home_ne(self, fallback: np.ndarray) -> np.ndarray:
        """Home in the planning frame (HOME_POSITION), or ``fallback`` when unknown."""
        v = self.vehicle
        if v.state.home is None or v.frame is None:
            return np.asarray(fallback, dtype=float)
        return v.frame.to_local(np.array([v.state.home[0]]), np.array([v.state.home[1]]))[0]

    async def _hold_after_error(self, err: FlightError) -> None:
        """A flight that ends in an error while the companion still commands PX4 in OFFBOARD must not
        simply stop the stream: PX4's offboard-loss failsafe would fly AUTO.RTL straight home through
        the zones. Hold (AUTO.LOITER) first. (ArduPilot holds its last position target in GUIDED; a
        takeover or a lost link leaves nothing to command.)"""
        v = self.vehicle
        if isinstance(err, (ModeChangedByPilot, LinkLost)) or not v.dialect.is_px4:
            return
        if not (v.commanding and v.state.armed and v.state.mode == v.dialect.guided_mode and not v.is_landed()):
            return
        self.watch.armed = False
        try:
            async with asyncio.timeout(10):
                await v.hold()
        except Exception as exc:  # the flight's error is reported, not the failed hold
            log.warning("hold after %s failed: %s", type(err).__name__, exc)

    def _fail(self, err: FlightError) -> None:
        v = self.vehicle
        v.commanding = False
        self.result.error = err
        self.result.reason = str(err)
        self.result.exit_code = err.exit_code
        self._event("error", type=type(err).__name__, message=str(err))
        log.error("%s", err)

    async def _hold_on_interrupt(self) -> None:
        v = self.vehicle
        self.watch.armed = False  # our own hold is not a takeover
        v.commanding = False
        self.result.reason = "interrupted (Ctrl-C): the vehicle was told to hold"
        self.result.exit_code = 130
        if v.state.armed and not v.is_landed():
            try:
                async with asyncio.timeout(5):
                    await v.hold()
            except Exception as exc:
                log.warning("hold on Ctrl-C failed: %s", exc)
        self._event("interrupted")

    def _finish(self) -> None:
        r = self.result
        v = self.vehicle
        r.track_ne = np.asarray(self._track, dtype=float).reshape(-1, 2)
        r.path_length_m = path_length(r.track_ne)
        r.flight_time_s = 0.0 if self._t_start is None else time.monotonic() - self._t_start
        st = v.stream_stats()
        r.setpoints_sent, r.setpoint_rate_hz = st.sent, st.rate_hz
        r.max_stream_gap_s = v.max_stream_gap_s
        r.link_counters = v.link.counters.as_dict()
        r.planner_mode = self.planner.mode
        r.breaches = self.breach.count
        r.breach_detail = self.breach.summary()
        if r.breaches:
            # Judged by the vehicle's truth: never success after a breach (Ctrl-C keeps its 130).
            r.reason = (f"{r.reason}; " if r.reason else "") + (
                f"ZONE BREACH: {r.breaches} breach(es) (vehicle FENCE_STATUS {self.breach.fence_status_count}, "
                f"STATUSTEXT {self.breach.statustext_count}, measured track {self.breach.track_count})")
            if r.exit_code != EXIT_INTERRUPTED:
                r.exit_code = EXIT_BREACH
            self._event("breach", **self.breach.summary(), texts=self.breach.texts[:5])
        self.flog.write("end", **r.summary(), exit_code=r.exit_code, link=r.link_counters)
        self.gcs.on_end(r.verdict, r.legs_reached, r.legs, r.reason)

    async def _fly(self) -> None:
        v, cfg = self.vehicle, self.cfg
        self._t_start = time.monotonic()
        self._start_ne = v.position_ne()
        alt0 = self.leg_alts_m[0] if len(self.legs) else cfg.alt_m
        self._event("takeoff", alt_m=alt0)
        await v.takeoff(alt0, cfg.takeoff_timeout_s)
        self.watch.armed = True
        if self._on_takeoff:
            self._on_takeoff()
        await self.planner.wait_ready()
        self._event("planner", mode=self.planner.mode, pid=self.planner.pid, fallback=self.planner.fallback_reason)
        for i, goal in enumerate(self.legs):
            self._leg = i
            self._event("leg", index=i, goal_ne=goal, alt_m=self.leg_alts_m[i])
            await self._fly_leg(goal, self.leg_alts_m[i])
            self.result.legs_reached = i + 1
            self._event("leg_reached", index=i, goal_ne=goal)
        self.result.reached = True
        self.result.reason = "goal reached" if len(self.legs) == 1 else f"all {len(self.legs)} waypoints reached"
        self.result.exit_code = EXIT_OK
        self._event("then", action=cfg.then)
        if cfg.then == "rtl":
            await self._return_home()
        self.watch.armed = False
        if cfg.then in ("land", "rtl"):
            await v.land(cfg.land_timeout_s)
        else:
            await v.hold()

    async def _return_home(self) -> None:
        """Fly the planner's route back to home around the zones (not the autopilot's straight RTL)."""
        home = self._home_ne(self._start_ne)
        try:
            check_scenario(self.obstacles, self.legs[-1] if len(self.legs) else self._start_ne, home, self.bounds)
        except ScenarioError:
            home = self._start_ne  # home itself is inside a margin: go back to where we took off
        self._leg = len(self.legs)
        self._event("return_home", goal_ne=home)
        try:
            await self._fly_leg(home, self.leg_alts_m[-1] if len(self.legs) else self.cfg.alt_m)
        except FlightError as err:
            err.args = (f"goal reached; the return home failed: {err}",)
            raise
        self.result.returned_home = True
        self._event("home_reached", goal_ne=home)
        self.result.reason += "; returned home around the zones"

    async def _until_commanding(self) -> None:
        while not self.vehicle.commanding:
            await asyncio.sleep(0.05)

    async def _fly_leg(self, goal: np.ndarray, alt_m: float) -> None:
        """Fly to ``goal`` (2,) at ``alt_m`` above home; returns within ``acceptance_m`` of it
        horizontally and ``alt_acceptance_m`` vertically."""
        v, cfg = self.vehicle, self.cfg
        previous: np.ndarray | None = None
        retries_left = cfg.failsafe.stuck_retries
        self.stuck.reset()
        period = 1.0 / (cfg.rate_hz * cfg.time_scale)
        while True:
            await self._until_commanding()
            if v.position_age_s() > max(1.0 / cfg.time_scale, 0.2):
                await asyncio.sleep(period)
                continue
            why = v.trust.reason(v.vehicle_time_s())
            if why is not None:
                await self._wait_trusted(why)
                previous = None
                self.stuck.reset()
                continue
            cur = v.position_ne()
            d = float(np.hypot(*(goal - cur)))
            if d <= cfg.acceptance_m:
                if abs(v.altitude_m() - alt_m) <= cfg.alt_acceptance_m:
                    return
                # over the waypoint but not yet at its altitude: hold it there (if that short
                # segment is clear, as every target must be) until the climb or descent ends
                if v.commanding and self.step_is_clear(cur, goal):
                    v.set_setpoint(goal, alt_m)
                self.stuck.observe(d)
                if self.stuck.stuck_reason() is not None:
                    retries_left = await self._stuck(self.stuck.stuck_reason(), retries_left, alt_m)
                await asyncio.sleep(period)
                continue
            step = await self.planner.step(goal, cur, previous)
            # progress along the planner's own route measure when it has one (guided), else
            # the straight line: leaving a cup moves away from the goal but closer along the route
            progress = step.cost_to_go_m if math.isfinite(step.cost_to_go_m) else d
            self.stuck.observe(progress)
            self.result.plan_times_s.append(step.time_s)
            self.result.cycles += 1
            self._last_plan_s = step.time_s
            ok = step.feasible and not np.array_equal(step.next_ne, cur) and self.step_is_clear(cur, step.next_ne)
            self.flog.write("cycle", leg=self._leg, pos_ne=cur, target_ne=step.next_ne if ok else None, goal_ne=goal,
                            plan_ms=step.time_s * 1e3, feasible=bool(step.feasible), clear=ok, reason=step.reason,
                            mode=v.state.mode)
            if not ok:
                self.stuck.infeasible_step()
            else:
                self.stuck.feasible(progress)
                if v.commanding:
                    v.set_setpoint(step.next_ne, alt_m)
                    self.result.targets_ne.append([float(x) for x in step.next_ne])
                    previous = cur
                    await self._wait_arrival(step.next_ne)
            reason = self.stuck.stuck_reason()
            if reason is not None:
                retries_left = await self._stuck(reason, retries_left, alt_m)
                previous = None
            elif not ok:
                await asyncio.sleep(period)

    async def _wait_trusted_on_ground(self, why: str) -> None:
        """Before takeoff: wait (``TrustConfig.recover_s``) for a position fit to plan from."""
        v = self.vehicle
        self._event("position_untrusted", reason=why, phase="before takeoff")
        log.warning("position not trusted before takeoff (%s): waiting", why)
        t0 = v.vehicle_time_s()
        while v.trust.reason(v.vehicle_time_s()) is not None:
            if v.vehicle_time_s() - t0 > v.trust.cfg.recover_s:
                raise PositionUntrusted(f"{why}, for more than {v.trust.cfg.recover_s:g} s before takeoff: not flying")
            await asyncio.sleep(0.5 / (self.cfg.rate_hz * self.cfg.time_scale))
        self._event("position_trusted", after_s=round(v.vehicle_time_s() - t0, 2))

    async def _wait_trusted(self, why: str) -> None:
        """Hold (in the guided mode, at the vehicle's own estimate — so it does not move) until the
        position is trustworthy again; :class:`PositionUntrusted` after ``recover_s``."""
        v, cfg = self.vehicle, self.cfg
        self._event("position_untrusted", reason=why)
        log.warning("position not trusted (%s): holding", why)
        v.hold_here()
        jumps = v.trust.jumps
        t0 = v.vehicle_time_s()
        while True:
            await asyncio.sleep(0.5 / (cfg.rate_hz * cfg.time_scale))
            if v.trust.jumps != jumps:  # the estimate moved again: hold where it says we are now
                jumps = v.trust.jumps
                if v.commanding:
                    v.hold_here()
            if v.trust.reason(v.vehicle_time_s()) is None:
                self._event("position_trusted", after_s=round(v.vehicle_time_s() - t0, 2))
                if v.commanding:
                    v.hold_here()
                return
            if v.vehicle_time_s() - t0 > v.trust.cfg.recover_s:
                self.watch.armed = False
                try:
                    async with asyncio.timeout(15):
                        await v.hold()
                except Exception as exc:  # the give-up is reported, not the failed hold
                    log.warning("hold failed: %s", exc)
                raise PositionUntrusted(f"{why}, for more than {v.trust.cfg.recover_s:g} s: the companion gave up "
                                        f"and told the vehicle to hold ({v.dialect.hold_mode})")

    async def _wait_arrival(self, target: np.ndarray) -> None:
        v, cfg = self.vehicle, self.cfg
        t0 = time.monotonic()
        while v.commanding:
            await asyncio.sleep(0.5 / (cfg.rate_hz * cfg.time_scale))
            if v.setpoint_ne is None or not np.array_equal(v.setpoint_ne, target):
                return  # a failsafe replaced the target (hold here after an outage)
            if v.trust.reason(v.vehicle_time_s()) is not None:
                return  # the planning loop holds
            if float(np.hypot(*(target - v.position_ne()))) <= cfg.acceptance_m:
                return
            if time.monotonic() - t0 > cfg.stale_s / cfg.time_scale:
                self.flog.write("event", event="stale_target", target_ne=target)
                return

    async def _stuck(self, reason: str, retries_left: int, alt_m: float) -> int:
        v = self.vehicle
        self.watch.armed = False
        self._event("stuck", reason=reason, retries_left=retries_left)
        log.warning("stuck: %s — holding", reason)
        try:
            async with asyncio.timeout(15):
                await v.hold()
        except FlightError as exc:
            log.warning("hold refused: %s — holding in %s at the current position", exc, v.dialect.guided_mode)
            v.hold_here()
        if retries_left <= 0:
            raise PlanningStuck(f"{reason}; the vehicle is holding ({v.dialect.hold_mode})")
        await asyncio.sleep(self.cfg.failsafe.retry_wait_s / self.cfg.time_scale)
        v.set_setpoint(v.position_ne(), alt_m)
        v.commanding = True
        if v.dialect.is_px4:
            await asyncio.sleep(1.1 / self.cfg.time_scale)
        async with asyncio.timeout(15):
            await v.set_mode(v.dialect.guided_mode)
        self.watch.armed = True
        self.stuck.reset()
        self._event("retry")
        return retries_left - 1

    # ---------------------------------------------------------------- side tasks
    async def _record(self) -> None:
        v = self.vehicle
        while True:
            await asyncio.sleep(0.1 / self.cfg.time_scale)
            try:
                p = v.position_ne()
            except FlightError:
                continue
            trusted = v.trust.reason(v.vehicle_time_s()) is None
            if trusted and v.state.armed and self.breach.on_position(p):
                self._event("track_breach", pos_ne=p)
            if not self._track or math.hypot(p[0] - self._track[-1][0], p[1] - self._track[-1][1]) > 0.05:
                self._track.append((float(p[0]), float(p[1])))
                self.flog.write("pos", pos_ne=p, alt_m=v.altitude_m(), mode=v.state.mode, trusted=trusted)

    def status_text(self) -> str:
        v = self.vehicle
        try:
            p = v.position_ne()
        except FlightError:
            p = np.array([math.nan, math.nan])
        goal = self.legs[min(self._leg, len(self.legs) - 1)] if len(self.legs) else p
        st = v.stream_stats()
        recent = st.rate_hz
        return (
            f"{v.dialect.name} {v.state.mode or '?':>11} {'ARMED' if v.state.armed else 'disarmed'} | "
            f"N {p[0]:7.1f} E {p[1]:7.1f} alt {v.altitude_m():5.1f} m | leg {self._leg + 1}/{len(self.legs)} "
            f"to goal {float(np.hypot(*(goal - p))):6.1f} m | setpoints {recent:4.1f} Hz "
            f"{'streaming' if v.commanding else 'paused'} | plan {self._last_plan_s * 1e3:5.1f} ms"
        )

    async def _status(self) -> None:
        from rich.console import Console
        from rich.live import Live

        console = Console(stderr=True)
        with Live(self.status_text(), console=console, refresh_per_second=4, transient=False) as live:
            while True:
                await asyncio.sleep(0.25)
                live.update(self.status_text())


def _first_flight_error(eg: BaseExceptionGroup) -> FlightError | None:
    for e in eg.exceptions:
        if isinstance(e, FlightError):
            return e
        if isinstance(e, BaseExceptionGroup):
            found = _first_flight_error(e)
            if found is not None:
                return found
    return None
