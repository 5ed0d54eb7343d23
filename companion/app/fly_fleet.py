"""``beeline fly --fleet FILE``: every vehicle of a fleet file flown at once by one companion
(companion/fleet/runner.py), with the command line's fences, altitude, planner and rates for
all; per-vehicle logs (``--log F`` → ``F`` with the vehicle's name before the suffix), each
vehicle's planner seed ``--seed`` + its index; the fleet summary; the fleet's exit code."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from companion.exits import EXIT_BAD_INPUT, EXIT_INTERRUPTED

if TYPE_CHECKING:
    from companion.fleet.fleet_file import FleetFile
    from companion.fleet.runner import MemberSpec
    from companion.flight.commands import FlyOptions


def member_log(log: str | None, name: str) -> str | None:
    """``--log flight.jsonl`` → ``flight.<name>.jsonl`` for the vehicle ``name``."""
    if log is None:
        return None
    p = Path(log)
    return str(p.with_name(f"{p.stem}.{name}{p.suffix or '.jsonl'}"))


def member_specs(base: FlyOptions, fleet: FleetFile) -> list[MemberSpec]:
    """One flight per fleet-file entry: ``base`` with the entry's link, goal and seed."""
    from companion.fleet.runner import MemberSpec

    specs = []
    for i, e in enumerate(fleet.vehicles):
        mc = replace(base.mission_cfg, seed=base.mission_cfg.seed + i, status=False)
        opts = replace(base, connect=e.connect, goal=e.goal, goal_ne=e.goal_ne, mission=e.mission,
                       mission_from_vehicle=False, target_system=e.target_system, mission_cfg=mc,
                       log_path=member_log(base.log_path, e.name), tlog_path=None)
        specs.append(MemberSpec(e.name, i + 1, opts, e.priority))
    return specs


def run_fleet(base: FlyOptions, fleet: FleetFile, separation_m: float) -> int:
    import asyncio

    from companion.app.fleet_summary import print_fleet_summary
    from companion.errors import BeelineError
    from companion.fleet.config import FleetConfig
    from companion.fleet.runner import fly_fleet_async
    from companion.flight.flightlog import check_log_path

    try:
        specs = member_specs(base, fleet)
        for s in specs:
            if s.opts.log_path is not None:
                check_log_path(s.opts.log_path, option="--log")
        cfg = FleetConfig(separation_m=fleet.separation_m or separation_m)
    except (BeelineError, ValueError, OSError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        res = asyncio.run(fly_fleet_async(specs, cfg))
    except KeyboardInterrupt:
        print("interrupted: every vehicle was told to hold", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (BeelineError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT)
    for m in res.members:
        if m.result.exit_code != 0:
            print(f"error: {m.spec.name}: {m.result.reason}", file=sys.stderr)
    print_fleet_summary(res, res.min_separation_m)
    return res.exit_code
