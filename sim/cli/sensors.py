"""The mock vehicle's obstacle and proximity-sensor options (`python -m sim`, `beeline sim`).

--obstacles FILE (unmapped physical obstacles: GeoJSON polygons in lon/lat, or a scenario JSON's
"unmapped"), --sensor-range M, --sensor-sectors N, --sensor-noise M, --sensor-dropout P,
--sensor-rate HZ, --sensor-outage START:DURATION, --no-sensors. Bad values: argparse type errors
(one line, exit 2, via sim/cli.py); a bad --obstacles file is checked before anything starts.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Callable

from ..config import MAX_RANGE_M
from ..world.fences import FenceError, Origin
from ..world.obstacles import load_obstacle_file

MAX_OBSTACLE_FILE_BYTES = 64 * 1024 * 1024


def _number(lo: float, hi: float, lo_open: bool = False) -> Callable[[str], float]:
    def parse(value: str) -> float:
        try:
            x = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
        if not (math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi):
            raise argparse.ArgumentTypeError(f"expected a number in {'(' if lo_open else '['}{lo:g}, {hi:g}], "
                                             f"got {value!r}")
        return x
    return parse


def _sectors(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {value!r}") from None
    if not 4 <= n <= 72:
        raise argparse.ArgumentTypeError(f"must be 4..72 (OBSTACLE_DISTANCE holds 72), got {n}")
    return n


def _window(value: str) -> tuple[float, float]:
    try:
        start, dur = (float(x) for x in value.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:DURATION (seconds), got {value!r}") from None
    if not (math.isfinite(start) and start >= 0 and math.isfinite(dur) and dur > 0):
        raise argparse.ArgumentTypeError(f"needs START >= 0 and DURATION > 0, got {value!r}")
    return (start, dur)


def add_sensor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--obstacles", metavar="FILE",
                   help="unmapped physical obstacles (in no fence file): GeoJSON FeatureCollection of Polygon "
                        "features (lon/lat), or a scenario JSON with 'unmapped' (+ 'origin'); flying into one is "
                        "a collision in the truth log")
    p.add_argument("--sensor-range", type=_number(0.0, MAX_RANGE_M, lo_open=True), default=12.0, metavar="M",
                   help="proximity sensor range in metres (default 12)")
    p.add_argument("--sensor-sectors", type=_sectors, default=72, metavar="N",
                   help="sectors of the 360° scan, 4..72 (default 72: 5° each)")
    p.add_argument("--sensor-noise", type=_number(0.0, 10.0), default=0.02, metavar="M",
                   help="1-sigma range noise in metres, seeded by --seed (default 0.02)")
    p.add_argument("--sensor-dropout", type=_number(0.0, 1.0), default=0.0, metavar="P",
                   help="probability that a scan (OBSTACLE_DISTANCE and its DISTANCE_SENSORs) is lost")
    p.add_argument("--sensor-rate", type=_number(0.0, 1000.0, lo_open=True), default=10.0, metavar="HZ",
                   help="scans per simulated second (default 10)")
    p.add_argument("--sensor-outage", type=_window, metavar="START:DURATION",
                   help="no sensor messages at all from START for DURATION simulated seconds")
    p.add_argument("--no-sensors", action="store_true",
                   help="publish no OBSTACLE_DISTANCE / DISTANCE_SENSOR (collisions are still counted)")


def sensor_kwargs(ns: argparse.Namespace) -> dict[str, Any]:
    """The VehicleConfig fields of the sensor options."""
    return dict(obstacles_path=ns.obstacles, sensor_range_m=ns.sensor_range, sensor_sectors=ns.sensor_sectors,
                sensor_noise_m=ns.sensor_noise, sensor_dropout=ns.sensor_dropout, sensor_rate_hz=ns.sensor_rate,
                sensor_outage=ns.sensor_outage, sensors=not ns.no_sensors)


def check_obstacles(ns: argparse.Namespace) -> None:
    """Read the --obstacles file now: one-line ValueError naming the option, nothing started."""
    if ns.obstacles is None:
        return
    path = Path(ns.obstacles)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ValueError(f"--obstacles {ns.obstacles}: cannot read ({exc.strerror})") from None
    if size > MAX_OBSTACLE_FILE_BYTES:
        raise ValueError(f"--obstacles {ns.obstacles}: larger than {MAX_OBSTACLE_FILE_BYTES // (1024 * 1024)} MiB")
    lat, lon, alt, _ = ns.home
    try:
        load_obstacle_file(path, Origin(lat, lon, alt))
    except FenceError as exc:
        raise ValueError(f"--obstacles: {exc}") from None
    except (ValueError, TypeError, KeyError, IndexError, RecursionError, MemoryError) as exc:
        raise ValueError(f"--obstacles {ns.obstacles}: invalid obstacle file ({type(exc).__name__})") from None
