"""The companion's plan loop: one region-limited cABC step per planning cycle from the vehicle's
*measured* position, re-checked, then streamed (the leg, its holds and the "stuck" retries).

:class:`PlanLoop` flies one leg (:meth:`PlanLoop._fly_leg`): it replans when the vehicle is within
``acceptance_m`` of the target or the target goes stale (``stale_s``); every planned step is re-checked
with the planner's own rule (:meth:`PlanLoop.step_is_clear`) before it is streamed; a position that
cannot be trusted is held (in the guided mode) until it can, and "stuck" holds and optionally retries.
It only *requests* who commands the vehicle from :class:`~companion.flight.control.Control`.

Sensing (``cfg.sensors``, companion/sensing/): right before every planning step the readings that
arrived are fused into :attr:`PlanLoop.world` (then ``_sync_world`` ships the delta), and again
right before the step is re-checked, so a target is never streamed into space a fresh reading
shows occupied; while the vehicle flies to a target, new readings that block it stop it there.
No reading for ``stale_s``: hold (like an untrusted position) and say why; resume when they come
back, :class:`~companion.flight.errors.SensorsLost` (exit 11) after ``give_up_s``.

Moving obstacles (``feed``, a :class:`~companion.flight.world_feed.WorldFeed`: a fleet's other
vehicles, ADS-B traffic): refreshed into the world before every step and again right before the
re-check, and published with no ``await`` between the re-check and the stream; a vehicle held
inside one moves just out of it (a *give-way* target, checked like any other) or holds; while
another's obstacle is near, the vehicle is waiting, not stuck; while it flies to a target, a
moving obstacle that comes to block the way stops it there.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Callable, Sequence

import numpy as np

from companion.flight.breach import BreachWatch
from companion.flight.cruise import Pace
from companion.flight.cruise_loop import ARRIVED, Cruising
from companion.flight.errors import FlightError, PlanningStuck, PositionUntrusted, SensorsLost
from companion.flight.failsafes import StuckDetector, TakeoverWatch
from companion.flight.flightlog import FlightLog
from companion.flight.gcs import INFO, WARNING, GcsReporter
from companion.flight.mission_config import MissionConfig, leg_altitudes
from companion.flight.mission_result import MissionResult
from companion.flight.planner_worker import PlannerPool, PlannerWorker
from companion.flight.vehicle import Vehicle
from companion.flight.world_feed import WorldFeed
from companion.geo.fences import FenceSet
from companion.geo.obstacles import ObstacleSet
from companion.planning.planner import check_scenario
from companion.sensing.pose import PoseHistory
from companion.sensing.sensed_world import SensorFeed
from companion.world import World, WorldDelta, is_moving_id

log = logging.getLogger("companion.flight.mission")  # the mission's log records keep their name


class PlanLoop(Cruising):
    """The plan loop of :class:`~companion.flight.mission.MissionRunner` (its base): the state it
    shares with the runner (built here), the checks, and the flight of one leg with its holds."""

    def __init__(self, vehicle: Vehicle, fences: FenceSet, legs_ne: np.ndarray, cfg: MissionConfig,
                 flightlog: FlightLog | None = None, on_takeoff: Callable[[], None] | None = None,
                 leg_alts_m: Sequence[float | None] | None = None, gcs: GcsReporter | None = None,
                 feed: WorldFeed | None = None, pool: PlannerPool | None = None) -> None:
        self.vehicle = vehicle
        self.fences = fences
        self.legs = np.asarray(legs_ne, dtype=float).reshape(-1, 2)
        self.cfg = cfg
        self.leg_alts_m = leg_altitudes(len(self.legs), leg_alts_m, cfg.alt_m)
        self.flog = flightlog or FlightLog(None)
        #: what the flight knows: the fences inflated by the margin, plus (later issues) what is
        #: sensed or reported in flight; stamps and expiries on the vehicle's clock (s)
        self.world = World.from_fences(fences, margin_m=cfg.margin_m)
        self.breach = BreachWatch(ObstacleSet.from_fences(fences, margin_m=0.0), vehicle.target)
        self.bounds = fences.bounds
        if feed is not None and self.bounds is not None:
            # among other vehicles a vehicle is pushed to the edges of the area, which the vehicle
            # may hold as its inclusion fence: plan the area inset by the margin, like a fence
            self.bounds = _inset(self.bounds, cfg.margin_m)
        self.planner = PlannerWorker(self.world.obstacles, cfg.planner, self.bounds, cfg.seed, use_process=cfg.planner_process,
                                     pool=pool)
        self.result = MissionResult(legs=len(self.legs), dialect=vehicle.dialect.name, origin_source=vehicle.origin_source,
                                    time_scale=cfg.time_scale)
        self.stuck = StuckDetector(cfg.failsafe, clock=lambda: time.monotonic() * cfg.time_scale)
        vehicle.time_scale = cfg.time_scale
        self.watch = TakeoverWatch(vehicle, cfg.failsafe)
        self._track: list[tuple[float, float]] = []
        #: the vehicle's stated horizontal accuracy (m) at each track sample (nan: none stated)
        self._track_acc: list[float] = []
        self._leg = 0
        self._fuse_s = 0.0
        self._last_plan_s = float("nan")
        self._t_start: float | None = None
        #: (vehicle s, track length) when the legs started and when the last goal was reached
        self._cruise_from: tuple[float, int] | None = None
        self._cruise_to: tuple[float, int] | None = None
        self._on_takeoff = on_takeoff
        #: STATUSTEXT to the ground station on each phase, leg and hold (companion/flight/gcs.py).
        self.gcs = gcs if gcs is not None else GcsReporter(getattr(vehicle, "link", None), legs=len(self.legs))
        #: The proximity sensors' feed into :attr:`world` (None: no sensing, the flight as before).
        self.sensing: SensorFeed | None = None
        #: Moving obstacles from outside the flight (a fleet's other vehicles, traffic); None: none.
        self.feed = feed
        self._waiting: str | None = None
        self._giving_way = False
        #: the pace of continuous flight (set after takeoff, companion/flight/speed_setting.py);
        #: None: step by step
        self.pace: Pace | None = None
        if cfg.sensors is not None:
            self.sensing = SensorFeed(cfg.sensors, PoseHistory(cfg.sensors.pose_gap_s), self.flog,
                                      start_s=vehicle.vehicle_time_s())
            vehicle.attach_sensors(self.sensing.pose, self.sensing.on_message, cfg.sensors.components)
            self.result.sensing = True

    async def _request_feed_streams(self) -> None:
        """Ask for ADS-B (the crewed traffic the feed flies around): ArduPilot forwards
        ADSB_VEHICLE only when asked (SRn_ADSB defaults to 0); a vehicle with no receiver may
        refuse, which is no fault (logged)."""
        from pymavlink.dialects.v20 import ardupilotmega as mav2

        await self.vehicle.set_message_interval(mav2.MAVLINK_MSG_ID_ADSB_VEHICLE, 5e5, optional=True)

    async def _request_sensor_streams(self) -> None:
        """Ask for ATTITUDE and the proximity readings at the setpoint rate: ArduPilot sends its
        proximity sectors as DISTANCE_SENSOR in its EXTRA3 group, often slower than the stale
        limit, and has no OBSTACLE_DISTANCE stream (it answers DENIED, "No ap_message for mavlink
        id (330)": not asked); PX4 streams both. A vehicle that refuses keeps its own rates
        (logged); the stale rule still holds the flight."""
        from pymavlink.dialects.v20 import ardupilotmega as mav2

        us = 1e6 / max(self.cfg.rate_hz, 10.0)
        ids = [mav2.MAVLINK_MSG_ID_ATTITUDE, mav2.MAVLINK_MSG_ID_DISTANCE_SENSOR]
        if self.vehicle.dialect.is_px4:
            ids.append(mav2.MAVLINK_MSG_ID_OBSTACLE_DISTANCE)
        for msg_id in ids:
            await self.vehicle.set_message_interval(msg_id, us)

    @property
    def obstacles(self) -> ObstacleSet:
        """The inflated obstacles of the world's current version: what every check and every
        streamed target is judged against (the planner worker plans on the same version)."""
        return self.world.obstacles

    async def _fuse(self) -> bool:
        """Fuse the readings that arrived into :attr:`world` (nothing without sensing); True when
        the world changed. Readings taken while the position is not trusted are dropped: they
        would be placed from a wrong pose. The grid work runs in a worker thread (numpy releases
        the interpreter), so the setpoint stream and the telemetry keep their rate while a large
        batch is fused; the readings are placed, and the world updated, here on the loop."""
        if self.sensing is None:
            return False
        v = self.vehicle
        t0 = time.perf_counter()
        now = v.vehicle_time_s()
        if v.trust.reason(now) is not None:
            self.sensing.discard_pending()
            return False
        batch = self.sensing.take(now)
        if batch is not None:
            await asyncio.to_thread(self.sensing.apply, batch)
        changed = self.sensing.sync(self.world, now)
        self._fuse_s += time.perf_counter() - t0
        return changed

    async def _sync_world(self) -> None:
        """Drop what has expired and send the planner worker the world's changes since its version
        (nothing when the world did not change) — before every planning step."""
        self.world.expire(self.vehicle.vehicle_time_s())
        delta = await self.planner.update(self.world)
        if delta is not None and not _only_moving(delta):
            # the world changed (an obstacle found or gone): the route and its length did too, so
            # progress along it is measured afresh — as the planner does with its goal term
            self.stuck.route_changed()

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

    def _refresh_feed(self) -> bool:
        """Bring the moving obstacles into the world as they are now (True: it changed)."""
        if self.feed is None:
            return False
        return self.feed.refresh(self.world, self.vehicle.vehicle_time_s())

    def _stream(self, current: np.ndarray, target: np.ndarray, alt_m: float, vel_ne: np.ndarray | None = None) -> None:
        """Stream ``target`` (with its velocity ``vel_ne``, continuous flight) and publish it to the
        feed at once (no ``await`` since the re-check)."""
        if vel_ne is None:
            self.vehicle.set_setpoint(target, alt_m)
        else:
            self.vehicle.set_setpoint(target, alt_m, vel_ne)
        if self.feed is not None:
            self.feed.commit(current, target)

    def _admitted(self, current: np.ndarray, target: np.ndarray) -> bool:
        """Whether ``target`` may be streamed beyond its step from ``current``: while targets sent
        are not yet reported by the vehicle (a late link, companion/flight/target_ledger.py), it
        may receive this one anywhere on its way through them, so the step from each of them must
        be clear too; and the feed's word (the others of a fleet; True without a feed)."""
        v = self.vehicle
        pending = v.targets.pending(v.vehicle_time_s())
        if len(pending) > 1:
            b = np.broadcast_to(np.asarray(target, dtype=float).reshape(1, 2), pending.shape)
            if not self.obstacles.steps_valid(pending, b).all():
                return False
        return self.feed is None or self.feed.admits(current, target)

    def _hold_for_feed(self, current: np.ndarray) -> None:
        """Hold where the vehicle is (guided) — or keep the target, when setpoints are late and the
        hold would be a move the feed refuses (Vehicle.hold_here) — and say so to the feed."""
        v = self.vehicle
        if v.commanding:
            v.hold_here()
            if self.feed is not None and v.setpoint_ne is not None:
                self.feed.commit(current, v.setpoint_ne)

    async def _give_way(self, cur: np.ndarray, alt_m: float, period: float) -> bool:
        """Inside a moving obstacle: fly the feed's give-way target (if its step is clear), else
        hold; True when the planning step is to be skipped."""
        feed = self.feed
        if feed is None or not feed.inside:
            self._giving_way = False
            return False
        self.stuck.reset()
        target = feed.give_way(self.world, cur)
        clear = target is not None and self.step_is_clear(cur, target) and self._admitted(cur, target)
        if not self._giving_way:
            self._event("give_way", inside=list(feed.inside), target_ne=None if not clear else target)
            self._giving_way = True
        self.flog.write("cycle", leg=self._leg, pos_ne=cur, target_ne=target if clear else None, give_way=list(feed.inside),
                        mode=self.vehicle.state.mode)
        if not clear or not self.vehicle.commanding:
            self._hold_for_feed(cur)
            await asyncio.sleep(period)
            return True
        assert target is not None
        self._stream(cur, target, alt_m)
        self.result.targets_ne.append([float(x) for x in target])
        await self._wait_arrival(target)
        return True

    def _observe_waiting(self, cur: np.ndarray) -> None:
        """While another's obstacle is near, waiting is not being stuck (up to the feed's limit)."""
        why = None if self.feed is None else self.feed.waiting(cur, self.vehicle.vehicle_time_s())
        if why is not None:
            self.stuck.reset()
            if self._waiting is None:
                self._event("waiting", near=why)
        elif self._waiting is not None:
            self._event("waiting_over")
        self._waiting = why

    def step_is_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """The last line of defence before a target is streamed: the planner's own rule
        (:meth:`ObstacleSet.steps_valid` — a clear segment, or a valid escape from the margin)."""
        return bool(self.obstacles.steps_valid(np.asarray(a, dtype=float), np.asarray(b, dtype=float)[None])[0])

    def _event(self, name: str, **fields) -> None:
        rec = {"event": name, **fields}
        self.result.events.append(rec)
        self.flog.write("event", **rec)
        self.gcs.on_event(name, fields)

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
        cruising = self.pace is not None  # off for one step-by-step cycle after each return
        if self.feed is not None:
            self.feed.start_leg(goal, self.world.fences, self.bounds)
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
            lost = None if self.sensing is None else self.sensing.stale_reason(v.vehicle_time_s())
            if lost is not None:
                await self._wait_sensors(lost)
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
                if v.commanding and self.step_is_clear(cur, goal) and self._admitted(cur, goal):
                    self._stream(cur, goal, alt_m)
                self.stuck.observe(d)
                stuck = self.stuck.stuck_reason()
                if stuck is not None:
                    retries_left = await self._stuck(stuck, retries_left, alt_m)
                await asyncio.sleep(period)
                continue
            if self.feed is not None:
                self._refresh_feed()
                if await self._give_way(cur, alt_m, period):
                    previous = None
                    continue
            if cruising and self.pace is not None:
                why = await self._cruise(goal, alt_m, self.pace)
                if why != ARRIVED:
                    self._event("cruise_paused", reason=why)
                    cruising = False
                reason = self.stuck.stuck_reason()
                if reason is not None:
                    retries_left = await self._stuck(reason, retries_left, alt_m)
                    previous = None
                continue
            cruising = self.pace is not None
            self._fuse_s = 0.0
            await self._fuse()
            await self._sync_world()
            step = await self.planner.step(goal, cur, previous)
            await self._fuse()  # what arrived during the step: the re-check below sees it
            self._refresh_feed()  # where the others are now: no await from here to the stream
            if self.sensing is not None:
                self.result.fuse_times_s.append(self._fuse_s)
            ok = self._judge_step(cur, goal, step, admit=True)
            if ok and v.commanding:
                self._stream(cur, step.next_ne, alt_m)
                self.result.targets_ne.append([float(x) for x in step.next_ne])
                previous = cur
                await self._wait_arrival(step.next_ne)
            self._observe_waiting(cur)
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
                await self._give_up_hold()
                raise PositionUntrusted(f"{why}, for more than {v.trust.cfg.recover_s:g} s: the companion gave up "
                                        f"and told the vehicle to hold ({v.dialect.hold_mode})")

    async def _give_up_hold(self) -> None:
        """Before giving up a wait: tell the vehicle to hold in its hold mode (no sticks needed),
        as our own mode change; a failed hold is logged — the give-up is what gets reported."""
        self.watch.own_mode_change()
        try:
            async with asyncio.timeout(15):
                await self.vehicle.hold()
        except Exception as exc:
            log.warning("hold failed: %s", exc)

    async def _wait_sensors(self, why: str) -> None:
        """Hold (in the guided mode, where the vehicle is) until sensor readings arrive again;
        :class:`SensorsLost` after ``give_up_s`` (the vehicle told to hold in its hold mode)."""
        v, cfg = self.vehicle, self.cfg
        assert self.sensing is not None and cfg.sensors is not None
        self._event("sensors_lost", reason=why)
        log.warning("sensors lost (%s): holding", why)
        self.gcs.say(WARNING, "sensors lost: no readings, hold")
        if v.commanding:
            v.hold_here()
        t0 = v.vehicle_time_s()
        while True:
            await asyncio.sleep(0.5 / (cfg.rate_hz * cfg.time_scale))
            now = v.vehicle_time_s()
            if self.sensing.stale_reason(now) is None:
                self._event("sensors_back", after_s=round(now - t0, 2))
                self.gcs.say(INFO, "sensors back, resume")
                if v.commanding:
                    v.hold_here()
                return
            if now - t0 > cfg.sensors.give_up_s:
                await self._give_up_hold()
                raise SensorsLost(f"sensors lost: {why}; held {cfg.sensors.give_up_s:g} s without readings, the "
                                  f"companion gave up and told the vehicle to hold ({v.dialect.hold_mode})")

    async def _wait_arrival(self, target: np.ndarray) -> None:
        v, cfg = self.vehicle, self.cfg
        t0 = time.monotonic()
        while v.commanding:
            await asyncio.sleep(0.5 / (cfg.rate_hz * cfg.time_scale))
            if v.setpoint_ne is None or not np.array_equal(v.setpoint_ne, target):
                return  # a failsafe replaced the target (hold here after an outage)
            if v.trust.reason(v.vehicle_time_s()) is not None:
                return  # the planning loop holds
            if self.sensing is not None:
                if self.sensing.stale_reason(v.vehicle_time_s()) is not None:
                    return  # the planning loop holds
                if await self._fuse() and not self.step_is_clear(v.position_ne(), target):
                    # a fresh reading shows the way to the target occupied: stop here, replan
                    self.flog.write("event", event="sensed_blocked", target_ne=target)
                    v.hold_here()
                    return
            if self._refresh_feed() and not (self.step_is_clear(v.position_ne(), target)
                                             and self._admitted(v.position_ne(), target)):
                # another vehicle or an aircraft now blocks the way to the target: stop here, replan
                pos = v.position_ne()
                self.flog.write("event", event="moving_blocked", target_ne=target, pos_ne=pos)
                self._hold_for_feed(pos)
                return
            if float(np.hypot(*(target - v.position_ne()))) <= cfg.acceptance_m:
                return
            if time.monotonic() - t0 > cfg.stale_s / cfg.time_scale:
                self.flog.write("event", event="stale_target", target_ne=target)
                return

    async def _stuck(self, reason: str, retries_left: int, alt_m: float) -> int:
        v = self.vehicle
        self.watch.own_mode_change()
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
        v.control.take("retry after stuck")
        if v.dialect.is_px4:
            await asyncio.sleep(1.1 / self.cfg.time_scale)
        async with asyncio.timeout(15):
            await v.set_mode(v.dialect.guided_mode)
        self.watch.expect_guided()
        self.stuck.reset()
        self._event("retry")
        return retries_left - 1



def _only_moving(delta: WorldDelta) -> bool:
    """The delta only moved the moving obstacles (others, traffic): the route to the goal over
    what stays put is the same, so progress is not measured afresh."""
    return delta.fences is None and all(is_moving_id(o.id) for o in delta.added) and all(is_moving_id(k) for k in delta.removed)


def _inset(bounds, margin_m: float):
    """``bounds`` [xmin, ymin, xmax, ymax] shrunk by ``margin_m`` on every side (never inverted)."""
    x0, y0, x1, y1 = (float(b) for b in bounds)
    m = min(float(margin_m), 0.25 * (x1 - x0), 0.25 * (y1 - y0))
    return (x0 + m, y0 + m, x1 - m, y1 - m)
