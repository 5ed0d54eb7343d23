"""``beeline plot LOG [--out PNG]``: draw a flight log (JSON lines or .tlog), or the mock fleet's
truth log (first line ``{"event": "fleet_start", ...}``: companion/plot_fleet.py)."""

from __future__ import annotations

from companion.app import options as o
from companion.exits import EXIT_BAD_INPUT, EXIT_OK


def plot(log: o.PlotLog, out: o.PlotOut = None) -> int:
    """Draw a flight log (JSON lines or .tlog): the flown track and the setpoints over the fences."""
    from companion.app.output import error
    from companion.errors import BeelineError
    from companion.plot_fleet import is_fleet_log

    if is_fleet_log(log):
        from companion.plot_fleet import plot_fleet_log

        try:
            path = plot_fleet_log(log, out)
        except (OSError, ValueError, KeyError, TypeError, BeelineError) as exc:
            return error(f"{log}: {exc}", EXIT_BAD_INPUT)
        print(f"wrote {path}")
        return EXIT_OK
    from companion.flight.flightlog import plot_log

    try:
        path = plot_log(log, out)
    except (OSError, ValueError, KeyError) as exc:
        return error(f"{log}: {exc}", EXIT_BAD_INPUT)
    print(f"wrote {path}")
    return EXIT_OK
