"""Fly a fleet: every member's flight (:func:`~companion.flight.commands.fly_async`) in one
asyncio program, one task per member started and awaited in one TaskGroup, sharing one
:class:`~companion.fleet.board.FleetBoard` and one planner worker pool.

A member's failure — its link lost for good, a refused command, a bug — ends that member's
flight with its own exit code and is contained there: the other members go on, and see the
failed one where it was last measured (companion/fleet/separation.py). The fleet's exit code is
0 only when every member reached its goal with no breach and the measured separation held.
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass, field
from typing import Callable

from companion.errors import BeelineError
from companion.exits import EXIT_BREACH, EXIT_FAILED, EXIT_OK
from companion.fleet.board import FleetBoard
from companion.fleet.config import FleetConfig
from companion.fleet.feed import MemberFeed
from companion.flight.commands import FlyOptions, fly_async
from companion.flight.mission import MissionResult
from companion.flight.planner_worker import PlannerPool
from companion.flight.vehicle import Vehicle
from companion.geo.fences import FenceSet

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MemberSpec:
    """One vehicle of the fleet: its name, its fleet id (its sysid: the right-of-way tie-break),
    its priority (higher goes first) and how to fly it."""

    name: str
    sysid: int
    opts: FlyOptions
    priority: int = 0


@dataclass(slots=True)
class MemberOutcome:
    spec: MemberSpec
    result: MissionResult
    longest_wait_s: float = 0.0


@dataclass(slots=True)
class FleetResult:
    """Every member's result, and the least distance between two airborne members that the
    companion measured (m; the vehicles' truth may be smaller)."""

    members: list[MemberOutcome] = field(default_factory=list)
    separation_m: float = 0.0
    min_separation_m: float = math.inf
    min_pair: tuple[int, int] | None = None

    @property
    def separation_held(self) -> bool:
        return not (self.min_separation_m < self.separation_m)

    @property
    def exit_code(self) -> int:
        """:func:`fleet_exit_code` of the members and the separation the companion measured."""
        return fleet_exit_code(self.members, self.separation_held)


def fleet_exit_code(members: list[MemberOutcome], separation_held: bool, breached: bool = False) -> int:
    """The one rule of a fleet's exit: 0 only when every member arrived (exit 0), nothing
    ``breached`` and the separation held; a loss of separation is EXIT_BREACH, as a zone breach
    is; else the first member's non-zero code. The companion passes what it measured; the demo
    passes the vehicles' truth as well."""
    codes = [m.result.exit_code for m in members]
    if breached or not separation_held or any(c == EXIT_BREACH for c in codes):
        return EXIT_BREACH
    for m in members:
        if m.result.exit_code != EXIT_OK or not m.result.reached:
            return m.result.exit_code if m.result.exit_code != EXIT_OK else EXIT_FAILED
    return EXIT_OK if members else EXIT_FAILED


async def fly_fleet_async(specs: list[MemberSpec], cfg: FleetConfig, fences: FenceSet | None = None,
                          on_ready: Callable[[MemberSpec, Vehicle], None] | None = None,
                          pool_workers: int | None = None) -> FleetResult:
    """Fly every member of ``specs`` at once (see the module docstring). ``fences``: the zones
    every member plans around (each in its own frame), else each member's own source.
    ``pool_workers``: planner processes shared by the fleet (default: min(members, CPUs))."""
    import os

    if not specs:
        raise BeelineError("a fleet needs at least one vehicle")
    ids = [s.sysid for s in specs]
    if len(set(ids)) != len(ids):
        raise BeelineError(f"fleet: vehicle ids must differ, got {ids}")
    board = FleetBoard()
    feeds = []
    for s in specs:
        member = board.join(s.sysid, s.name, s.priority)
        mc = s.opts.mission_cfg
        feeds.append(MemberFeed(board, member, cfg, margin_m=mc.margin_m, near_m=mc.margin_m + mc.planner.region_m))
    workers = pool_workers if pool_workers is not None else max(1, min(len(specs), os.cpu_count() or 1))
    pool = PlannerPool(workers) if any(s.opts.mission_cfg.planner_process for s in specs) else None

    specs = [_with_retries(s, cfg.stuck_retries) for s in specs]

    async def one(spec: MemberSpec, feed: MemberFeed) -> MemberOutcome:
        def ready(v: Vehicle) -> None:
            feed.attach(v)
            if on_ready is not None:
                on_ready(spec, v)

        try:
            res = await fly_async(spec.opts, fences=fences, on_ready=ready, feed=feed, pool=pool)
        except (BeelineError, OSError, ValueError) as exc:
            res = MissionResult(reason=f"{spec.name}: {exc}", exit_code=getattr(exc, "exit_code", EXIT_FAILED))
        except Exception as exc:  # noqa: BLE001 — one member's failure must not stop the others
            log.exception("fleet member %s failed", spec.name)
            res = MissionResult(reason=f"{spec.name}: {type(exc).__name__}: {exc}", exit_code=EXIT_FAILED)
        finally:
            feed.close()
        return MemberOutcome(spec, res, feed.longest_wait)

    try:
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(one(s, f), name=f"fleet-{s.name}") for s, f in zip(specs, feeds)]
    finally:
        if pool is not None:
            pool.close()
    out = FleetResult([t.result() for t in tasks], separation_m=cfg.separation_m,
                      min_separation_m=board.min_separation_m, min_pair=board.min_pair)
    return out


def _with_retries(spec: MemberSpec, retries: int) -> MemberSpec:
    """``spec`` with at least ``retries`` stuck retries: among others a vehicle is often stuck
    only until they have moved on."""
    from dataclasses import replace

    mc = spec.opts.mission_cfg
    if mc.failsafe.stuck_retries >= retries:
        return spec
    mc = replace(mc, failsafe=replace(mc.failsafe, stuck_retries=retries))
    return replace(spec, opts=replace(spec.opts, mission_cfg=mc))
