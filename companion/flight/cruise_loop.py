"""The continuous flight of one leg: plan ahead while flying, stream a carrot along the route.

:func:`cruise` keeps a :class:`~companion.flight.route_ahead.RouteAhead` planned
``plan_ahead_m`` beyond the vehicle: each cABC step is planned from the *end of the route* (the
predicted position at hand-over, not where the vehicle is now) and checked from there with the
planner's own rule. Every setpoint tick it projects the *measured* position on the route and
streams the carrot chosen by :func:`~companion.flight.cruise.pick_lead`, whose straight segment
from the measured position is clear of the inflated zones (and, while the vehicle has not yet
reported the targets before it, from each of them too: ``PlanLoop._admitted``). So targets are
handed over before the vehicle brakes, and only the last one — the goal, or the end of a route
the planner cannot extend — is one it stops at.

When no carrot is clear (the vehicle went wide of the route), the route is planned afresh from
the measured position, at most once per :data:`REROUTE_AFTER_S`. It returns (a reason) instead
of flying on whenever the step-by-step loop must decide: arrival, no clear carrot again that
soon, a route the planner cannot extend, a stuck reason, an untrusted or stale
position, or the companion no longer commanding. The caller (``PlanLoop._fly_leg``) then goes
on from the measured position as before.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from typing import Any

import numpy as np

from companion.flight.cruise import LEAD_FRACTIONS, TRACKING_LAG_S, Pace, lead_for, pick_lead, straight_on
from companion.flight.failsafes import StuckDetector
from companion.flight.flightlog import FlightLog
from companion.flight.mission_config import MissionConfig
from companion.flight.mission_result import MissionResult
from companion.flight.route_ahead import RouteAhead
from companion.flight.trajectory import GRAVITY_MPS2, Limits, Trajectory, plan
from companion.geo.obstacles import ObstacleSet
from companion.planning.planner import Step

ARRIVED = "arrived"
#: Vehicle seconds between two fresh routes from the measured position when no carrot is clear;
#: sooner than that the step-by-step loop decides (it holds, retries, or says stuck).
REROUTE_AFTER_S = 2.0
#: The share of the vehicle's acceleration limits the trajectory plans with: the rest is the
#: position loop's, to correct a tracking error without saturating.
HEADROOM = 0.85
#: Where on the trajectory a position + velocity target is tried, as fractions of the way from the
#: vehicle's projection to the look-ahead point (farthest first).
TARGET_FRACTIONS = (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)
#: The room the commanded point has ahead of the vehicle's projection: metres, plus seconds of speed.
MIN_LEAD_ROOM_M = 0.5
LEAD_ROOM_S = 0.3


class Cruising:
    """Mixin of :class:`~companion.flight.plan_loop.PlanLoop`: the continuous flight of a leg."""

    # what the plan loop provides (declared for the type checker)
    vehicle: Any
    cfg: MissionConfig
    flog: FlightLog
    stuck: StuckDetector
    result: MissionResult
    planner: Any
    _leg: int
    _last_plan_s: float
    #: The wind's share of the lean at the last hover (m/s², companion/flight/cruise_loop.py
    #: wind_load_mps2): the trajectory plans within what the tilt limit leaves.
    wind_accel_mps2: float = 0.0

    @property
    def obstacles(self) -> ObstacleSet:
        raise NotImplementedError  # PlanLoop.obstacles

    async def _sync_world(self) -> None:
        raise NotImplementedError  # PlanLoop._sync_world

    def step_is_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        raise NotImplementedError  # PlanLoop.step_is_clear

    def _admitted(self, current: np.ndarray, target: np.ndarray) -> bool:
        raise NotImplementedError  # PlanLoop._admitted

    def _stream(self, current: np.ndarray, target: np.ndarray, alt_m: float, vel_ne: np.ndarray | None = None) -> None:
        raise NotImplementedError  # PlanLoop._stream

    def _judge_step(self, start: np.ndarray, goal: np.ndarray, step: Step, admit: bool = False, **log: Any) -> bool:
        """Book one planned step from ``start`` (2,) — plan time, cycle, the stuck detector's
        progress, a ``cycle`` log record with ``log``'s extra fields — and say whether it may be
        flown: feasible, a move, the planner's rule from ``start`` (and, with ``admit``,
        ``_admitted``). Shared by the step-by-step cycle and the route planned ahead."""
        # progress along the planner's own route measure when it has one (guided), else the
        # straight line: leaving a cup moves away from the goal but closer along the route
        progress = step.cost_to_go_m if math.isfinite(step.cost_to_go_m) else float(np.hypot(*(goal - start)))
        self.stuck.observe(progress)
        self.result.plan_times_s.append(step.time_s)
        self.result.cycles += 1
        self._last_plan_s = step.time_s
        ok = (step.feasible and not np.array_equal(step.next_ne, start) and self.step_is_clear(start, step.next_ne)
              and (not admit or self._admitted(start, step.next_ne)))
        self.flog.write("cycle", leg=self._leg, pos_ne=start, target_ne=step.next_ne if ok else None, goal_ne=goal,
                        plan_ms=step.time_s * 1e3, feasible=bool(step.feasible), clear=ok, reason=step.reason,
                        mode=self.vehicle.state.mode, **log)
        if ok:
            self.stuck.feasible(progress)
        else:
            self.stuck.infeasible_step()
        return ok

    async def _cruise(self, goal: np.ndarray, alt_m: float, pace: Pace) -> str:
        """Fly towards ``goal`` (2,) at ``alt_m`` continuously; returns why it stopped
        (:data:`ARRIVED` when within ``acceptance_m`` of the goal horizontally)."""
        return await cruise(self, goal, alt_m, pace)


async def cruise(pl: Cruising, goal: np.ndarray, alt_m: float, pace: Pace) -> str:
    """:meth:`Cruising._cruise` of ``pl``."""
    v, cfg = pl.vehicle, pl.cfg
    cc = cfg.cruise
    period = 1.0 / (cfg.rate_hz * cfg.time_scale)
    # at the vehicle's own limit a metre more saturates it (its controller caps the speed); below
    # it the lead itself is the pace (PX4 OFFBOARD does not take DO_CHANGE_SPEED)
    extra = 1.0 if pace.speed_mps >= pace.limit_mps else 0.0
    full = lead_for(pace.speed_mps, pace.accel_mps2, cc.position_gain) + extra
    wind = wind_load_mps2(v)
    pl.wind_accel_mps2 = wind if wind > 0.0 else pl.wind_accel_mps2  # the last hover's, when moving now
    limits = trajectory_limits(pace, cc.feed_forward, pl.wind_accel_mps2)
    stop_m = pace.speed_mps ** 2 / (2.0 * limits.accel_mps2)
    plan_ahead_m = max(full, stop_m) + pace.speed_mps * 1.0 + pl.cfg.planner.region_m
    budget = cfg.planner.tracking_budget_m
    lag = cc.tracking_lag_s if cc.tracking_lag_s is not None else TRACKING_LAG_S["px4" if v.dialect.is_px4 else "ardupilot"]
    route = RouteAhead(v.position_ne())
    course = _Course(route, limits, v.vehicle_time_s(), position_gain=cc.position_gain)
    governor = LeanGovernor(pace.tilt_limit_rad, math.atan(pl.wind_accel_mps2 / GRAVITY_MPS2))
    rerouted_s = -math.inf
    near = _Near(max(full, float(limits.commit_m(pace.speed_mps))) + cfg.margin_m + budget + 3.0)
    while True:
        if not v.commanding:
            return "not commanding"
        if v.position_age_s() > max(1.0 / cfg.time_scale, 0.2):
            return "position stale"
        if v.trust.reason(v.vehicle_time_s()) is not None:
            return "position untrusted"
        p = v.position_ne()
        if float(np.hypot(*(goal - p))) <= cfg.acceptance_m:
            return ARRIVED
        if not (route.reaches_goal or route.blocked) and route.ahead_m() < plan_ahead_m:
            await _extend(pl, route, goal)
            p = v.position_ne()
            course.stale = True
        route.project(p)
        vel = np.asarray(v.state.velocity_ned[:2], dtype=float)
        if governor.windy:  # the governor acts only in a wind: nothing to compute for it in calm air
            governor.observe(pl, course, limits, v.state.tilt_rad, float(np.hypot(*vel)), v.vehicle_time_s(),
                             course.planned_speed_at_vehicle(), route.off_route_m(p))
        local = near.of(pl.obstacles, p)
        course.update(pl, local, budget, v.vehicle_time_s(), vel)
        pick: tuple[np.ndarray, np.ndarray | None, dict] | None
        if cc.feed_forward:
            pick = _pos_vel_target(pl, course, p, local, budget, cc.lookahead_s)
        else:
            pick = _carrot(pl, course, p, vel, local, budget, lag, pace, extra)
        if pick is None:
            pl.flog.write("event", event="cruise_no_carrot", pos_ne=p, s_m=route.s)
            now = v.vehicle_time_s()
            clear_of_margin = float(pl.obstacles.clearance(p[None])[0]) >= pl.obstacles.margin_m
            if not clear_of_margin and now - rerouted_s < REROUTE_AFTER_S:
                return "no clear carrot"  # inside the margin: the step-by-step loop's escape rule
            # the vehicle went wide of the route (a lag, a gust): plan afresh from where it is,
            # still flying towards the target streamed last (checked when it was streamed)
            route, course, rerouted_s = *_afresh(pl, p, governor.limits(limits), now, float(np.hypot(*vel))), now
            await asyncio.sleep(period)
            continue
        target, tvel, log = pick
        if not np.array_equal(target, v.setpoint_ne):
            pl._stream(p, target, alt_m, tvel)
            pl.flog.write("carrot", pos_ne=p, target_ne=target, s_m=round(route.s, 3),
                          **({"vel_ne": tvel} if tvel is not None else {}), **log)
        if route.blocked and route.ahead_m() <= cfg.acceptance_m:
            if float(pl.obstacles.clearance(p[None])[0]) < pl.obstacles.margin_m:
                return "route blocked"
            # the planner found no step from the route's end: at rest there, plan from here
            if float(np.hypot(*vel)) < 0.5:
                route, course = _afresh(pl, p, governor.limits(limits), v.vehicle_time_s())
        reason = pl.stuck.stuck_reason()
        if reason is not None:
            return f"stuck: {reason}"
        await asyncio.sleep(period)


def _afresh(pl: Cruising, p: np.ndarray, limits: Limits, now_s: float, v_start_mps: float = 0.0
            ) -> tuple[RouteAhead, _Course]:
    """A route planned afresh from the vehicle's position ``p`` and its course; the result
    records the restart (the route flown drops what was planned beyond it: bench_cruise.route_of)."""
    pl.result.route_restarts.append((len(pl.result.targets_ne), [float(x) for x in p]))
    route = RouteAhead(p)
    return route, _Course(route, limits, now_s, v_start_mps, pl.cfg.cruise.position_gain)


def trajectory_limits(pace: Pace, feed_forward: bool, wind_accel_mps2: float = 0.0) -> Limits:
    """What the trajectory asks of the vehicle: the cruise speed, :data:`HEADROOM` of its
    acceleration and lateral acceleration (the rest is the position loop's to correct with), and
    the commitment of a velocity target (none for position-only carrots).

    In wind the vehicle spends part of its lean holding against the air: ``wind_accel_mps2``
    (g·tan of the lean it hovers at) comes off what its tilt limit allows, so the trajectory
    brakes and turns within what is left (8 m/s took 22° of ArduCopter's 30°: 1.7 of 5.7 m/s²
    remained)."""
    lat = pace.lat_accel_mps2 if pace.lat_accel_mps2 is not None else pace.accel_mps2
    accel = pace.accel_mps2
    if wind_accel_mps2 > 0.0 and pace.tilt_limit_rad is not None:
        left = GRAVITY_MPS2 * math.tan(pace.tilt_limit_rad) - wind_accel_mps2
        floor = 0.2 * accel  # never planned as if it could not move: the wind guard decides that
        accel, lat = max(floor, min(accel, left)), max(0.2 * lat, min(lat, left))
    return Limits(pace.speed_mps, accel * HEADROOM, lat * HEADROOM, pace.commit_s if feed_forward else 0.0,
                  pace.stop_lag_s if feed_forward else 0.0)


def wind_load_mps2(vehicle) -> float:
    """g·tan(lean) while the vehicle hovers (below 0.5 m/s): the acceleration its wind takes; 0 when
    it is moving or its lean is not known (the lean then includes its own acceleration)."""
    tilt = vehicle.state.tilt_rad
    vn, ve, _ = vehicle.state.velocity_ned
    if tilt is None or math.hypot(vn, ve) > 0.5:
        return 0.0
    return GRAVITY_MPS2 * math.tan(min(tilt, 1.4))


class LeanGovernor:
    """The speed the trajectory may ask while the wind takes the vehicle's lean: at 85 % of its tilt
    limit and slower than asked, the trajectory's speed comes down to the vehicle's ground speed
    (+0.5 m/s): a saturated position loop has nothing left to hold the route with (8 m/s from the
    east saturated ArduCopter's 30° at 3 m/s into it, and it went on straight into a zone). Once
    the lean is back below half-way between the hover's (the wind alone) and the limit, the speed
    comes back 0.5 m/s per second. Owns its state.

    "Asked" is the speed the trajectory plans where the vehicle is, not the cruise speed: a vehicle
    accelerating on its profile, or cruising fast in calm air, leans at its limit too (PX4 SIH at
    10 m/s: 45° of 45°, its drag; ArduCopter 29–30° of 30°) and is not behind — governed on the
    cruise speed, calm 10 m/s flights on both SITLs were slowed 3–14 times and peaked at 7 m/s.
    A saturated vehicle can also keep its speed along the route and lose it across: into a wind
    its airspeed, so its drag, grows with its ground speed (8 m/s from the east, flying east-north-east
    at 2.8 m/s on the mock ArduCopter: 6 m off the route into a zone at its planned speed). Off the
    route by more than ``OFF_ROUTE_M`` at the lean limit, the speed comes down 0.5 m/s below the
    ground speed, once a second, to free lean for the way back.

    All of it only in a wind: the hover before the cruise leaned at least ``WINDY_HOVER`` of the
    limit (8 m/s took ArduCopter 22° of 30°). In calm air the trajectory is planned within the
    autopilot's own limits and a vehicle at its lean limit is accelerating, braking or turning as
    hard as it may: PX4 SITL at 10 m/s, behind its profile by 0.5 m/s as it sped up and 1–2.4 m
    wide in corners, was governed down to 4.5 m/s and took 11 s to get the speed back (map #2:
    19.8–20.2 s, against 15.2 s)."""

    OFF_ROUTE_M = 1.0
    WINDY_HOVER = 1.0 / 3.0

    DOWN = 0.85

    def __init__(self, tilt_limit_rad: float | None, hover_tilt_rad: float = 0.0) -> None:
        self.tilt_limit_rad = tilt_limit_rad
        self.up_rad = None if tilt_limit_rad is None else max(0.7 * tilt_limit_rad,
                                                              0.5 * (hover_tilt_rad + tilt_limit_rad))
        self.windy = tilt_limit_rad is not None and hover_tilt_rad >= self.WINDY_HOVER * tilt_limit_rad
        self.speed_mps: float | None = None   # the governed speed (None: the cruise speed)
        self._changed_s = -math.inf

    def limits(self, limits: Limits) -> Limits:
        if self.speed_mps is None or self.speed_mps >= limits.speed_mps:
            return limits
        return replace(limits, speed_mps=self.speed_mps)

    def observe(self, pl: Cruising, course: _Course, limits: Limits, tilt_rad: float | None, ground_mps: float,
                now_s: float, planned_mps: float | None = None, off_route_m: float = 0.0) -> None:
        """One sample: the lean (rad), the ground speed (m/s), ``planned_mps`` the trajectory's
        speed at the vehicle's projection (None: not planned yet — the governed or cruise speed)
        and ``off_route_m`` the vehicle's distance from that projection."""
        lim = self.tilt_limit_rad
        if lim is None or tilt_rad is None or not self.windy or now_s - self._changed_s < 1.0:
            return
        current = self.speed_mps if self.speed_mps is not None else limits.speed_mps
        asked = current if planned_mps is None else min(current, planned_mps)
        saturated = tilt_rad >= self.DOWN * lim
        if saturated and off_route_m > self.OFF_ROUTE_M and current > 1.0:
            self.speed_mps, why = max(1.0, min(current, ground_mps) - 0.5), "off route"
        elif saturated and asked > ground_mps + 0.5:
            self.speed_mps, why = max(1.0, ground_mps + 0.5), "behind"
        elif self.up_rad is not None and tilt_rad < self.up_rad and self.speed_mps is not None:
            self.speed_mps, why = (None if current + 0.5 >= limits.speed_mps else current + 0.5), "lean back"
        else:
            return
        self._changed_s = now_s
        course.retune(self.limits(limits))
        pl.flog.write("event", event="wind_pace", speed_mps=round(self.speed_mps or limits.speed_mps, 2),
                      tilt_deg=round(math.degrees(tilt_rad), 1), why=why, ground_mps=round(ground_mps, 2),
                      off_route_m=round(off_route_m, 2))


class _Course:
    """The trajectory over the route ahead and the commanded point on it (``s_cmd``, m of route):
    the point advances along the trajectory on the vehicle's clock, never more than the vehicle's
    projection's :func:`_lead_room` ahead of it, so a lagging vehicle (wind, a slow autopilot) is
    waited for, not left behind by a target running away. Rebuilt from the
    commanded point, at its planned speed (the velocity streamed stays continuous), whenever the
    route grows."""

    def __init__(self, route: RouteAhead, limits: Limits, now_s: float, v_start_mps: float = 0.0,
                 position_gain: float = 1.0) -> None:
        self.route, self.limits = route, limits
        self.position_gain = position_gain   # the autopilot's position P (1/s): speed per metre of lead
        self.s_cmd = route.s
        self.t_s = now_s
        self.v_start = min(v_start_mps, limits.speed_mps)
        self.traj: Trajectory | None = None
        self.stale = True

    def planned_speed_at_vehicle(self) -> float | None:
        """The trajectory's speed (m/s) at the vehicle's projection on the route; None before one is planned."""
        return None if self.traj is None else float(self.traj.speed_at(self.route.s))

    def retune(self, limits: Limits) -> None:
        """Fly the rest under ``limits`` (rebuilt at the next update, from the speed flown now)."""
        self.limits = limits
        self.stale = True

    def update(self, pl: Cruising, obstacles: ObstacleSet, budget_m: float, now_s: float, vel_ne: np.ndarray) -> None:
        r = self.route
        if self.stale or self.traj is None:
            # from the vehicle's projection (targets may be needed between it and the commanded
            # point), at the old profile's speed there: the same profile but for what was added
            s0 = min(r.s, self.s_cmd)
            v0 = min(self.traj.speed_at(s0) if self.traj is not None else self.v_start, self.limits.speed_mps)
            self.traj = plan(r.points, self.limits, s0, v0, obstacles, budget_m, lag_at_end=r.reaches_goal)
            self.stale = False
            pl.flog.write("trajectory", s_m=round(s0, 3), v_start_mps=round(v0, 3),
                          planned_s=round(self.traj.duration_s, 3), end_s_m=round(self.traj.end_s, 3),
                          reaches_goal=r.reaches_goal)
        dt = max(now_s - self.t_s, 0.0)
        self.t_s = now_s
        s = self.traj.advance(self.s_cmd, dt)
        # never pushed up to the vehicle: a target streamed just ahead of a vehicle that had caught
        # up would add the position loop's P·error to the velocity fed forward, and it would run
        v_here = self.traj.speed_at(r.s)
        # where the feed-forward is cut the lead makes up the speed — never more than the speed
        # planned where the commanded point is: braking (a corner, the route's end) it shrinks
        v_lead = min(v_here, self.traj.speed_at(self.s_cmd))
        make_up = max(0.0, v_lead - self.traj.ff_at(self.s_cmd))
        self.s_cmd = min(s, r.s + _lead_room(v_here) + make_up / self.position_gain, self.traj.end_s)
        self.s_cmd = max(self.s_cmd, self.traj.s_m[0])


def _lead_room(v_mps: float) -> float:
    """How far (m) the commanded point may run ahead of the vehicle's projection on the route:
    :data:`LEAD_ROOM_S` of the planned speed plus :data:`MIN_LEAD_ROOM_M` — and, where the
    feed-forward is cut below the planned speed (its commitment near a zone), the lead whose
    P·error makes up the difference (_Course.update). Any more and the position loop's P·error
    adds to the velocity fed forward: the vehicle would fly faster than planned to catch up."""
    return MIN_LEAD_ROOM_M + v_mps * LEAD_ROOM_S


def _pos_vel_target(pl: Cruising, course: _Course, p: np.ndarray, obstacles: ObstacleSet, budget_m: float,
                    lookahead_s: float) -> tuple[np.ndarray, np.ndarray, dict] | None:
    """The trajectory's state ``lookahead_s`` after the commanded point — or nearer, down to the
    vehicle's projection on the route — whose segment from ``p`` passes the last line of defence,
    its velocity cut where its commitment would not keep ``margin − budget_m``; None when none does."""
    traj = course.traj
    assert traj is not None
    s_far = traj.advance(course.s_cmd, lookahead_s)
    s_veh = min(max(course.route.s, float(traj.s_m[0])), s_far)
    for f in TARGET_FRACTIONS:
        s = s_veh + f * (s_far - s_veh)
        target, tvel = traj.state_at(s)
        if not (pl.step_is_clear(p, target) and pl._admitted(p, target)):
            continue
        speed = float(np.hypot(*tvel))
        ff = min(traj.ff_at(s), speed)
        if speed > 1e-6:
            reach = float(course.limits.commit_m(speed, ff))
            end = target + tvel * (reach / speed)
            if float(obstacles.segment_clearance(target, end[None])[0]) < obstacles.margin_m - budget_m:
                ff = 0.0  # (the profile keeps this from happening: a safety net)
            tvel = tvel * (ff / speed)
        return target, tvel, {"v_mps": round(speed, 3), "ff_mps": round(ff, 3), "s_cmd_m": round(s, 3)}
    return None


def _carrot(pl: Cruising, course: _Course, p: np.ndarray, vel: np.ndarray, local: ObstacleSet, budget: float,
            lag: float, pace: Pace, extra: float) -> tuple[np.ndarray, None, dict] | None:
    """A position-only carrot on the route, :func:`lead_for` the trajectory's speed ahead of the
    vehicle's projection (so it slows before a corner), chosen by :func:`pick_lead` and
    :func:`straight_on` and passed by the last line of defence; None when none does."""
    route, traj = course.route, course.traj
    assert traj is not None
    v_plan = max(traj.speed_at(route.s), traj.speed_at(course.s_cmd), 0.3)
    full = lead_for(v_plan, pace.accel_mps2, pl.cfg.cruise.position_gain) + (extra if v_plan >= pace.speed_mps - 1e-6 else 0.0)
    leads = np.maximum(full * np.asarray(LEAD_FRACTIONS), pl.cfg.cruise.min_lead_m)
    carrots = route.points_at(route.s + leads)
    k = pick_lead(p, vel, carrots, local, budget, lag)
    tick_leads, straight = leads, False
    if k is not None and k > 0 and route.s + leads[0] < route.length_m:  # the route goes on: a corner
        ahead = straight_on(p, vel, carrots[k], float(leads[0]), local, budget, lag)
        if ahead is not None:  # first in this tick's list, the route's carrots after it
            carrots, tick_leads, k, straight = np.vstack([ahead, carrots]), np.concatenate([leads[:1], leads]), 0, True
    # the last line of defence, on the whole world: the segment, and from every pending target
    while k is not None and not (pl.step_is_clear(p, carrots[k]) and pl._admitted(p, carrots[k])):
        k = k + 1 if k + 1 < len(carrots) else None
    if k is None:
        return None
    return carrots[k], None, {"lead_m": round(float(tick_leads[k]), 3), "straight_on": straight and k == 0}


async def _extend(pl: Cruising, route: RouteAhead, goal: np.ndarray) -> None:
    """Plan one cABC step from the route's end and append it if the planner's rule holds."""
    start = route.end.copy()
    await pl._sync_world()
    step = await pl.planner.step(goal, start, route.before_end)
    if not pl._judge_step(start, goal, step, ahead=True, measured_ne=pl.vehicle.position_ne()):
        route.blocked = True
        return
    route.append(step.next_ne)
    pl.result.targets_ne.append([float(x) for x in step.next_ne])
    if step.reached_goal or np.array_equal(step.next_ne, goal):
        route.reaches_goal = True


class _Near:
    """The obstacles near the vehicle, for choosing the carrot: those whose inflated shape meets
    the square of half-side ``reach_m`` around the position last used, taken again once the
    vehicle has moved a quarter of it or the world has changed (every carrot is inside it)."""

    def __init__(self, reach_m: float) -> None:
        self.reach_m = reach_m
        self._at: np.ndarray | None = None
        self._of: ObstacleSet | None = None
        self._set: ObstacleSet | None = None

    def of(self, obstacles: ObstacleSet, p: np.ndarray) -> ObstacleSet:
        if (self._set is None or self._of is not obstacles or self._at is None
                or float(np.max(np.abs(p - self._at))) > 0.25 * self.reach_m):
            r = 1.25 * self.reach_m
            self._at, self._of = p.copy(), obstacles
            self._set = obstacles.visible((p[0] - r, p[1] - r, p[0] + r, p[1] + r))
        return self._set
