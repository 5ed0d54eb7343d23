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
from typing import Any

import numpy as np

from companion.flight.cruise import LEAD_FRACTIONS, TRACKING_LAG_S, Pace, lead_for, pick_lead, straight_on
from companion.flight.failsafes import StuckDetector
from companion.flight.flightlog import FlightLog
from companion.flight.mission_config import MissionConfig
from companion.flight.mission_result import MissionResult
from companion.flight.route_ahead import RouteAhead
from companion.geo.obstacles import ObstacleSet
from companion.planning.planner import Step

ARRIVED = "arrived"
#: Vehicle seconds between two fresh routes from the measured position when no carrot is clear;
#: sooner than that the step-by-step loop decides (it holds, retries, or says stuck).
REROUTE_AFTER_S = 2.0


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

    @property
    def obstacles(self) -> ObstacleSet:
        raise NotImplementedError  # PlanLoop.obstacles

    async def _sync_world(self) -> None:
        raise NotImplementedError  # PlanLoop._sync_world

    def step_is_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        raise NotImplementedError  # PlanLoop.step_is_clear

    def _admitted(self, current: np.ndarray, target: np.ndarray) -> bool:
        raise NotImplementedError  # PlanLoop._admitted

    def _stream(self, current: np.ndarray, target: np.ndarray, alt_m: float) -> None:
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
    full = lead_for(pace.speed_mps, pace.accel_mps2, cc.position_gain) + (1.0 if pace.speed_mps >= pace.limit_mps else 0.0)
    leads = np.maximum(full * np.asarray(LEAD_FRACTIONS), cc.min_lead_m)
    plan_ahead_m = full + pace.speed_mps * 1.0 + pl.cfg.planner.region_m
    budget = cfg.planner.tracking_budget_m
    lag = cc.tracking_lag_s if cc.tracking_lag_s is not None else TRACKING_LAG_S["px4" if v.dialect.is_px4 else "ardupilot"]
    route = RouteAhead(v.position_ne())
    rerouted_s = -math.inf
    near = _Near(full + cfg.margin_m + budget + 3.0)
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
        route.project(p)
        carrots = route.points_at(route.s + leads)
        vel = np.asarray(v.state.velocity_ned[:2], dtype=float)
        local = near.of(pl.obstacles, p)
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
            pl.flog.write("event", event="cruise_no_carrot", pos_ne=p, s_m=route.s)
            now = v.vehicle_time_s()
            if now - rerouted_s < REROUTE_AFTER_S:
                return "no clear carrot"
            # the vehicle went wide of the route (a lag, a gust): plan afresh from where it is,
            # still flying towards the carrot streamed last (checked when it was streamed)
            route, rerouted_s = RouteAhead(p), now
            continue
        target = carrots[k]
        if not np.array_equal(target, v.setpoint_ne):
            pl._stream(p, target, alt_m)
            pl.flog.write("carrot", pos_ne=p, target_ne=target, lead_m=round(float(tick_leads[k]), 3),
                          s_m=round(route.s, 3), straight_on=straight and k == 0)
        if route.blocked and route.ahead_m() <= cfg.acceptance_m:
            return "route blocked"
        reason = pl.stuck.stuck_reason()
        if reason is not None:
            return f"stuck: {reason}"
        await asyncio.sleep(period)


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
