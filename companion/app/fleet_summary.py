"""The fleet's summary (``beeline fly --fleet``, ``beeline demo`` of a fleet map): one row per
vehicle — reached, path, breaches, give-way moves, longest wait — and the fleet's least
separation (rich)."""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from typing import TextIO

    from companion.fleet.runner import FleetResult


def fleet_rows(res: FleetResult, truth: dict | None = None) -> list[dict]:
    """One dict per vehicle (what the table shows); ``truth``: per sysid, the vehicle's own
    counts (``breaches``, ``collisions``) that override the companion's."""
    rows = []
    for m in res.members:
        r = m.result
        t = (truth or {}).get(m.spec.sysid, {})
        rows.append({"vehicle": m.spec.name, "sysid": m.spec.sysid, "priority": m.spec.priority,
                     "reached": bool(r.reached), "exit": r.exit_code, "path_m": round(float(r.path_length_m), 1),
                     "breaches": int(t.get("breaches", r.breaches)),
                     "give_ways": sum(1 for e in r.events if e.get("event") == "give_way"),
                     "longest_wait_s": round(m.longest_wait_s, 1), "reason": r.reason})
    return rows


def print_fleet_summary(res: FleetResult, min_separation_m: float, truth: dict | None = None, title: str = "Beeline fleet",
                        file: TextIO | None = None) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(file=file or sys.stdout)
    t = Table(title=title)
    for col in ("vehicle", "id", "reached", "path m", "breaches", "gave way", "waited s"):
        t.add_column(col, no_wrap=True)
    t.add_column("result")
    for row in fleet_rows(res, truth):
        t.add_row(row["vehicle"], str(row["sysid"]), "yes" if row["reached"] else "NO", f"{row['path_m']:.1f}",
                  str(row["breaches"]), str(row["give_ways"]), f"{row['longest_wait_s']:.1f}", row["reason"])
    console.print(t)
    sep = "n/a (fewer than two vehicles flew)" if not math.isfinite(min_separation_m) else f"{min_separation_m:.2f} m"
    held = "held" if not (min_separation_m < res.separation_m) else "LOST"
    console.print(f"fleet minimum separation: {sep} (required {res.separation_m:g} m: {held})")
