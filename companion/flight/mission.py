"""The companion loop: fences → local obstacles → one region-limited cABC step per planning cycle
from the vehicle's *measured* position → the next setpoint, streamed by its own task.

One concept per module: :mod:`~companion.flight.mission_config` (how to fly),
:mod:`~companion.flight.plan_loop` (the plan loop over one leg, its holds and retries),
:mod:`~companion.flight.mission_result` (what happened, the summary); this module runs the flight
(takeoff, legs, ``then``), turns errors and Ctrl-C into results, and owns the side tasks. Who
commands the vehicle is decided by the vehicle's :class:`~companion.flight.control.Control` alone.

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
from dataclasses import replace
from typing import cast

import numpy as np

from companion.errors import ScenarioError
from companion.flight.errors import (EXIT_BAD_INPUT, EXIT_BREACH, EXIT_INTERRUPTED, EXIT_OK, FlightError, LinkLost,
                                     ModeChangedByPilot, PositionUntrusted, WindBeyondLimit)
from companion.flight.failsafes import guard
from companion.flight.flightlog import zones_json
from companion.flight.mission_config import FLIGHT_TRACKING_BUDGET_M, MissionConfig, Then, leg_altitudes
from companion.flight.mission_result import LEFT_GROUND_M, MissionResult
from companion.flight.plan_loop import PlanLoop
from companion.flight.speed_setting import set_pace
from companion.flight.vehicle import SettleRule
from companion.flight.wind_guard import land_in_wind, wind_guard
from companion.geo.frames import LocalFrame
from companion.planning.planner import check_scenario, path_length

__all__ = ["FLIGHT_TRACKING_BUDGET_M", "MissionConfig", "MissionResult", "MissionRunner", "Then", "leg_altitudes"]

#: Settled over the landing point: this close (m). PX4 SIH hovering in OFFBOARD wandered up to
#: 0.62 m from its held target, and LAND descends from where it stops: 0.3 m + the wander stays
#: within the 1 m a user expects of "land at the goal".
SETTLE_RADIUS_M = 0.3

log = logging.getLogger(__name__)


class MissionRunner(PlanLoop):
    """Flies ``legs_ne`` (W, 2) around ``fences`` (already in the vehicle's frame).

    ``leg_alts_m`` (W,) optional: each leg's altitude above home (m); a missing, non-finite or
    non-positive entry means ``cfg.alt_m``. The runner owns its planner worker
    (``self.planner``): started before takeoff, closed when :meth:`run` returns or raises.
    """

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
        frame = cast(LocalFrame, v.frame)  # set by wait_ready, before any mission
        self.flog.write(
            "start", dialect=v.dialect.name, origin=[frame.lat_deg, frame.lon_deg, frame.alt_m],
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
        # every mode the autopilot shows, and its failsafe reports — also those re-requested after an
        # outage that hid the HEARTBEATs (a 1 s PX4 RTL inside it): the log keeps the mode history
        v.on_mode_note = lambda note: self._event("autopilot_mode", **note)
        try:
            # Spawning takes ~0.5 s of the other core: start it now, it comes up during takeoff.
            self.planner.start()
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    tg.create_task(v.stream_setpoints(self.cfg.rate_hz * self.cfg.time_scale), name="setpoint-streamer"),
                    tg.create_task(guard(v, self.watch, self.cfg.failsafe, on_event=self._event, time_scale=self.cfg.time_scale),
                                   name="failsafe-guard"),
                    tg.create_task(self._record(), name="track-recorder"),
                    tg.create_task(wind_guard(v, self._event, self.cfg.time_scale),
                                   name="wind-guard"),
                ]
                if self.cfg.status:
                    tasks.append(tg.create_task(self._status(), name="status-line"))
                try:
                    await self._fly()
                finally:
                    for t in tasks:
                        t.cancel()
        except BaseExceptionGroup as eg:
            found = _first_flight_error(eg)
            if found is None:
                raise
            await self._hold_after_error(found)
            self._fail(found)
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
        if isinstance(err, WindBeyondLimit):
            await self._land_in_wind()
            return
        if isinstance(err, (ModeChangedByPilot, LinkLost)) or not v.dialect.is_px4:
            return
        if not (v.commanding and v.state.armed and v.state.mode == v.dialect.guided_mode and not v.is_landed()):
            return
        self.watch.own_mode_change()
        try:
            async with asyncio.timeout(10):
                await v.hold()
        except Exception as exc:  # the flight's error is reported, not the failed hold
            log.warning("hold after %s failed: %s", type(err).__name__, exc)

    async def _land_in_wind(self) -> None:
        """A wind beyond the vehicle's limit: down where it is, fast (wind_guard.land_in_wind), and
        wait for the touchdown."""
        v = self.vehicle
        if not (v.state.armed and not v.is_landed()):
            return
        self.watch.own_mode_change()  # our own LAND is not a takeover
        try:
            async with asyncio.timeout(max(120.0 / self.cfg.time_scale, 10.0)):
                await land_in_wind(v, self._event, self.cfg.rate_hz * self.cfg.time_scale, self.cfg.time_scale)
        except Exception as exc:  # the flight's error is reported, not the failed landing
            log.warning("landing in wind failed: %s", exc)

    def _fail(self, err: FlightError) -> None:
        v = self.vehicle
        v.control.release(f"flight failed: {type(err).__name__}")
        self.result.error = err
        self.result.reason = str(err)
        self.result.exit_code = err.exit_code
        self._event("error", type=type(err).__name__, message=str(err))
        log.error("%s", err)

    async def _hold_on_interrupt(self) -> None:
        v = self.vehicle
        self.watch.own_mode_change()  # our own hold is not a takeover
        v.control.release("interrupted")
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
        if self.feed is not None:
            self.feed.ended()
        r.track_ne = np.asarray(self._track, dtype=float).reshape(-1, 2)
        r.path_length_m = path_length(r.track_ne)
        self._cruise_stats(r)
        r.flight_time_s = 0.0 if self._t_start is None else time.monotonic() - self._t_start
        st = v.stream_stats()
        r.setpoints_sent, r.setpoint_rate_hz = st.sent, st.rate_hz
        r.max_stream_gap_s = v.max_stream_gap_s
        r.margin_m, r.standoff_m = self.cfg.user_margin_m, self.cfg.applied_standoff_m or 0.0
        if v.stream_intervals_s:
            q50, q99 = np.percentile(np.asarray(v.stream_intervals_s), [50, 99]) * 1e3
            r.setpoint_interval_ms = (float(q50), float(q99))
        r.target_latency_s = v.targets.max_latency_s if v.targets.reports else None
        r.holds_kept_target = v.holds_kept_target
        r.link_counters = v.link.counters.as_dict()
        r.planner_mode = self.planner.mode
        r.breaches = self.breach.count
        r.breach_detail = self.breach.summary()
        if self.sensing is not None:
            v.detach_sensors()
            r.obstacles_discovered, r.sensor_readings = self.sensing.discovered, self.sensing.readings
        if r.breaches:
            # Judged by the vehicle's truth: never success after a breach (Ctrl-C keeps its 130).
            r.reason = (f"{r.reason}; " if r.reason else "") + (
                f"ZONE BREACH: {r.breaches} breach(es) (vehicle FENCE_STATUS {self.breach.fence_status_count}, "
                f"vehicle reports {self.breach.statustext_count}, measured track {self.breach.track_count})"
                + (f': the vehicle said "{self.breach.texts[0]}"' if self.breach.texts else ""))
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
        if self.sensing is not None:
            await self._request_sensor_streams()
        if self.feed is not None:
            await self._request_feed_streams()
        self._event("takeoff", alt_m=alt0)
        await v.takeoff(alt0, cfg.takeoff_timeout_s)
        self.watch.expect_guided()
        if self._on_takeoff:
            self._on_takeoff()
        await self.planner.wait_ready()
        self._event("planner", mode=self.planner.mode, pid=self.planner.pid, fallback=self.planner.fallback_reason,
                    warm_up_s=round(self.planner.warm_up_s, 3))
        if cfg.cruise.continuous and self.feed is None and self.sensing is None:
            self.pace = await set_pace(v, cfg.cruise, cfg.time_scale)
            self.result.speed_mps, self.result.speed_source = self.pace.speed_mps, self.pace.source
            self._event("pace", speed_mps=self.pace.speed_mps, limit_mps=self.pace.limit_mps,
                        accel_mps2=self.pace.accel_mps2, source=self.pace.source,
                        lat_accel_mps2=self.pace.lat_accel_mps2, commit_s=self.pace.commit_s)
        self._cruise_from = (v.vehicle_time_s(), len(self._track))  # the legs start: takeoff → arrival
        for i, goal in enumerate(self.legs):
            self._leg = i
            self._event("leg", index=i, goal_ne=goal, alt_m=self.leg_alts_m[i])
            await self._fly_leg(goal, self.leg_alts_m[i])
            self.result.legs_reached = i + 1
            self._event("leg_reached", index=i, goal_ne=goal)
        self.result.reached = True
        self._cruise_to = (v.vehicle_time_s(), len(self._track))
        self.result.reason = "goal reached" if len(self.legs) == 1 else f"all {len(self.legs)} waypoints reached"
        self.result.exit_code = EXIT_OK
        self._event("then", action=cfg.then)
        land_at = self.legs[-1] if len(self.legs) else None
        if cfg.then == "rtl":
            land_at = await self._return_home()
        if cfg.then in ("land", "rtl"):
            # hold the goal (home) until the vehicle has stopped over it, then LAND: it lands where it stops
            offset = await v.settle_at(np.asarray(land_at, dtype=float), SettleRule(radius_m=min(cfg.acceptance_m, SETTLE_RADIUS_M)))
            self._event("settled", offset_m=round(offset, 2))
            self.watch.own_mode_change()
            await v.land(cfg.land_timeout_s)
            self.result.touchdown_offset_m = float(np.hypot(*(v.position_ne() - np.asarray(land_at, dtype=float))))
            self._event("touchdown", offset_m=round(self.result.touchdown_offset_m, 2))
        else:
            self.watch.own_mode_change()
            await v.hold()

    def _cruise_stats(self, r: MissionResult) -> None:
        """From the measured track: the legs' time (vehicle s) and mean ground speed, takeoff done
        to the last goal reached, and the track's least clearance to the raw zones (the area's
        border included; metres, negative inside)."""
        fences = self.world.fences
        if len(r.track_ne) and self.sensing is not None and self.world.dynamic:
            # the final sensed rectangles: conservative (they cover more than the obstacle, and one
            # fused after the vehicle passed may cover its track), so apart from the zones' figure
            r.min_sensed_clearance_m = float(np.min(replace(self.obstacles, margin_m=0.0).clearance(r.track_ne)))
        if len(r.track_ne) and fences.count + int(fences.has_inclusion):
            raw = replace(fences, margin_m=0.0)
            clear = raw.clearance(r.track_ne)
            r.min_clearance_m = float(np.min(clear))
            # the figure is the estimate's: the truth may be nearer by the error the vehicle states
            acc = np.asarray(self._track_acc[:len(clear)], dtype=float)
            if len(acc) == len(clear) and np.isfinite(acc).any():
                acc = np.where(np.isfinite(acc), acc, np.nanmax(acc))
                r.clearance_error_m = float(np.max(acc))
                r.min_clearance_bound_m = float(np.min(clear - acc))
        a, b = self._cruise_from, self._cruise_to
        if a is not None and b is not None and b[0] > a[0]:
            r.takeoff_to_arrival_s = b[0] - a[0]
            r.mean_speed_mps = path_length(r.track_ne[max(a[1] - 1, 0):b[1]]) / r.takeoff_to_arrival_s

    async def _return_home(self) -> np.ndarray:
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
        return home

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
            if v.state.armed and not self.result.left_ground and v.altitude_m() > LEFT_GROUND_M:
                self.result.left_ground = True
            if trusted and v.state.armed and self.breach.on_position(p):
                self._event("track_breach", pos_ne=p)
            if not self._track or math.hypot(p[0] - self._track[-1][0], p[1] - self._track[-1][1]) > 0.05:
                self._track.append((float(p[0]), float(p[1])))
                acc = v.state.pos_accuracy_m
                self._track_acc.append(math.nan if acc is None else float(acc))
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
