"""One member's link to the fleet: the :class:`~companion.flight.world_feed.WorldFeed` its plan
loop calls. It puts the other members (companion/fleet/separation.py) and the ADS-B traffic its
vehicle reports (companion/fleet/traffic.py) into the member's world before every step and every
re-check, publishes each target the moment it is streamed, and says when the member must stand
aside (a give-way target) or is waiting for others (the stuck rule is paused, up to
``give_way_timeout_s``)."""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from companion.fleet.board import FleetBoard, Member, Sample
from companion.fleet.config import FleetConfig
from companion.fleet.separation import Moving, admits, containing, give_way_target, member_obstacles, own_hull
from companion.fleet.traffic import TrafficWatch
from companion.geo.obstacles import ObstacleSet
from companion.planning.visibility import GoalGraph
from companion.planning.visibility_index import SparseGoalRoutes, goal_routes
from companion.world import Obstacle, World

if TYPE_CHECKING:
    from companion.flight.vehicle import Vehicle

log = logging.getLogger(__name__)


class MemberFeed:
    """See the module docstring. ``margin_m`` is the flight's margin (a give-way target clears
    the shape by it and a metre); ``near_m``: another's obstacle this close means waiting, not
    being stuck."""

    def __init__(self, board: FleetBoard, member: Member, cfg: FleetConfig, margin_m: float, near_m: float) -> None:
        self.board, self.member, self.cfg = board, member, cfg
        self.margin_m, self.near_m = margin_m, near_m
        self.traffic = TrafficWatch(cfg)
        self.vehicle: Vehicle | None = None
        self._graph: GoalGraph | SparseGoalRoutes | None = None
        self._goal: np.ndarray | None = None
        self._bounds: np.ndarray | None = None
        self._in_world: dict[str, str] = {}  # id -> shape digest of what this feed put in the world
        self._moving: list[Moving] = []
        self._built: dict = {}  # the others' shapes as last built (separation.member_obstacles' cache)
        self._inside: list[Moving] = []
        self._waiting_since: float | None = None
        self._remove: Callable[[], None] | None = None
        #: the longest wait for others (vehicle s)
        self.longest_wait_s = 0.0
        #: targets (and holds) not streamed because the vehicle's hull with them touched another's shape
        self.refused = 0

    # ---- wiring ------------------------------------------------------------------------------
    def attach(self, vehicle: Vehicle) -> None:
        """The member's vehicle is ready (its frame known): join the fleet frame, read its
        telemetry for the others, take its ADS-B reports."""
        assert vehicle.frame is not None
        self.vehicle = vehicle
        self.board.place(self.member, vehicle.frame)
        self.member.sample = self._sample
        off = self.member.offset
        self.member.pending = lambda: vehicle.targets.pending(vehicle.vehicle_time_s()) + off
        vehicle.hold_guard = self._hold_allowed
        self.member.lost_after_s = max(3.0, 5.0 / max(vehicle.time_scale, 1e-9))
        target = vehicle.target

        def on_message(m: Any) -> None:
            if m.get_type() == "ADSB_VEHICLE" and (target is None or m.get_srcSystem() == target[0]):
                self.traffic.on_message(m, vehicle.vehicle_time_s())

        self._remove = vehicle.link.add_listener(on_message)

    def close(self) -> None:
        self.member.ended = True
        if self.vehicle is not None:
            self.vehicle.hold_guard = None
        if self._remove is not None:
            self._remove()
            self._remove = None

    def _sample(self) -> Sample | None:
        v = self.vehicle
        if v is None:
            return None
        try:
            pos = v.position_ne()
        except Exception:  # noqa: BLE001 — no position yet
            return None
        vel = np.asarray(v.state.velocity_ned[:2], dtype=float)
        age = v.position_age_s() * v.time_scale
        return Sample(np.asarray(pos, dtype=float) + self.member.offset, vel, age, bool(v.state.armed and not v.is_landed()))

    # ---- the plan loop's calls ---------------------------------------------------------------
    def start_leg(self, goal_ne: np.ndarray, fences: ObstacleSet, bounds: Any) -> None:
        """A new leg to ``goal_ne``: the route ahead that the lower-ranked members keep clear
        follows the shortest route over the (inflated) fences."""
        self._goal = np.asarray(goal_ne, dtype=float).reshape(2)
        self._bounds = None if bounds is None else np.asarray(bounds, dtype=float).reshape(4)
        try:
            self._graph = goal_routes(fences, self._goal, bounds)  # sparse over many zones
        except Exception as exc:  # noqa: BLE001 — the way then runs straight at the goal
            log.warning("fleet: no route graph for the leg (%s): the way ahead is the straight line", exc)
            self._graph = None

    def refresh(self, world: World, now_s: float) -> bool:
        """Put the others and the traffic into ``world`` as they are now (only what changed);
        True when the world changed."""
        v = self.vehicle
        if v is None or v.frame is None:
            return False
        try:
            cur = np.asarray(v.position_ne(), dtype=float)
        except Exception:  # noqa: BLE001
            return False
        alt = None if v.state.global_position is None else float(v.state.global_position[2])
        moving = member_obstacles(self.member, self.board.others(self.member.sysid), self.cfg, self._built,
                                  self.cfg.shape_slack_m)
        moving += self.traffic.obstacles(v.frame, now_s, alt)
        self._moving = moving
        self._inside = containing(moving, cur)
        inside_ids = {m.id for m in self._inside}
        changed = False
        want = {m.id: m for m in moving if m.id not in inside_ids}
        for oid in [k for k in self._in_world if k not in want]:
            world.remove(oid)
            del self._in_world[oid]
            changed = True
        for oid, m in want.items():
            if self._in_world.get(oid) != m.shape.digest:
                source = "traffic" if m.kind == "traffic" else "fleet"
                world.upsert(Obstacle(oid, m.shape, source, stamp_s=now_s))  # type: ignore[arg-type]
                self._in_world[oid] = m.shape.digest
                changed = True
        self.board.observe()
        return changed

    def give_way(self, world: World, current_ne: np.ndarray) -> np.ndarray | None:
        """A target just outside the others' shapes that hold the vehicle (None: none do, or no
        clear step leaves them — then the vehicle holds)."""
        if not self._inside:
            return None
        return give_way_target(np.asarray(current_ne, dtype=float), self._inside, world.obstacles, self.margin_m + 1.0,
                               bounds=self._bounds, bounds_margin_m=self.margin_m)

    def admits(self, current_ne: np.ndarray, target_ne: np.ndarray) -> bool:
        """Whether ``target_ne`` may be streamed: the region the vehicle may cover — from its
        position through every target it may still be flying to, then to this one — touches none
        of the others' shapes (those that hold the vehicle now excepted: it is leaving them)."""
        v = self.vehicle
        if v is None or not self._moving:
            return True
        pts = [np.asarray(current_ne, dtype=float).reshape(1, 2), v.targets.pending(v.vehicle_time_s()),
               np.asarray(target_ne, dtype=float).reshape(1, 2)]
        inside = {m.id for m in self._inside}
        hit = admits(own_hull(np.vstack(pts)), [m for m in self._moving if m.id not in inside])
        if hit:
            self.refused += 1
        return not hit

    def _hold_allowed(self, here_ne: np.ndarray) -> bool:
        """A hold at the measured position is a move when targets are pending (the vehicle is
        elsewhere by now): it is admitted like any target; else the vehicle keeps its target."""
        v = self.vehicle
        if v is None or v.targets.unconfirmed(v.vehicle_time_s()) == 0:
            return True
        return self.admits(here_ne, here_ne)

    @property
    def inside(self) -> tuple[str, ...]:
        """The ids of the shapes that hold the vehicle now (from the last refresh)."""
        return tuple(m.id for m in self._inside)

    def commit(self, current_ne: np.ndarray, target_ne: np.ndarray) -> None:
        """``target_ne`` was just streamed: publish it and the route ahead from it."""
        off = self.member.offset
        t = np.asarray(target_ne, dtype=float).reshape(2)
        path = None
        if self._graph is not None:
            try:
                path = self._graph.path_to_goal(t)[1:]
            except Exception:  # noqa: BLE001
                path = None
        if path is None or not len(path):
            path = None if self._goal is None else self._goal[None]
        self.member.target = t + off
        self.member.route = None if path is None else np.asarray(path, dtype=float).reshape(-1, 2) + off

    def waiting(self, current_ne: np.ndarray, now_s: float) -> str | None:
        """Why the vehicle is waiting for others (another's shape within ``near_m``, or inside
        one), or None — also once it has waited ``give_way_timeout_s``: then the stuck rule decides."""
        p = np.asarray(current_ne, dtype=float)
        from shapely.geometry import Point

        pt = Point(p)
        near = [m for m in self._moving if m.geom.distance(pt) <= self.near_m]
        if not near:
            self._waiting_since = None
            return None
        if self._waiting_since is None:
            self._waiting_since = now_s
        waited = now_s - self._waiting_since
        self.longest_wait_s = max(self.longest_wait_s, waited)
        if waited > self.cfg.give_way_timeout_s:
            return None
        return ", ".join(sorted({m.id for m in near}))

    def ended(self) -> None:
        """The flight ended (landed, held or failed): the others see it where it is."""
        self.member.ended = True
        self.member.target = None if self.member.last is None else self.member.last.pos.copy()

    @property
    def longest_wait(self) -> float:
        return self.longest_wait_s if math.isfinite(self.longest_wait_s) else 0.0
