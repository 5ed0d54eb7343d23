"""The flight summary table printed by ``beeline fly`` and ``beeline demo`` (rich)."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from typing import TextIO

    from companion.flight.mission import MissionResult


def print_summary(result: MissionResult, extra: dict | None = None, file: TextIO | None = None) -> None:
    """``result.summary()`` (and ``extra`` rows) as a two-column table titled "Beeline flight"."""
    from rich.console import Console
    from rich.table import Table

    console = Console(file=file or sys.stdout)
    t = Table(title="Beeline flight", show_header=False)
    for k, v in {**result.summary(), **(extra or {})}.items():
        t.add_row(k, "—" if v is None else str(v))
    console.print(t)
