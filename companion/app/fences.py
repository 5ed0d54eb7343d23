"""``beeline fences show|convert|upload|download``: inspect, convert, upload and download fence
files. Bad input exits 2 with one line on stderr, before anything is written or sent."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from companion import defaults
from companion.app import options as o
from companion.app.output import error
from companion.app.paths import shipped
from companion.exits import EXIT_BAD_INPUT, EXIT_OK

if TYPE_CHECKING:
    from companion.geo.frames import LocalFrame


def show(file: o.ShowFile, plot: o.ShowPlot = None, margin: o.ShowMargin = defaults.PLAN_MARGIN_M) -> int:
    """Print what was loaded from a fence file: frame, zones, points."""
    from companion.errors import BeelineError
    from companion.fileio import check_output_path
    from companion.geo.describe import describe_fences
    from companion.geo.formats import load_fences

    try:
        if plot is not None:
            if not plot.lower().endswith(".png"):
                raise BeelineError(f"--plot {plot}: use a .png file")
            check_output_path(plot, "--plot")
        fs = load_fences(shipped(file))
    except BeelineError as exc:
        return error(exc)
    print(describe_fences(fs))
    if plot:
        from companion.plotting import plot_scenario

        plot_scenario(fs, plot, margin_m=margin)
        print(f"wrote {plot}")
    return EXIT_OK


def parse_origin(text: str | None) -> LocalFrame | None:
    """``--origin LAT,LON[,ALT]`` as a LocalFrame (None when not given); ConfigError names the option."""
    import math

    from companion.errors import ConfigError
    from companion.geo.frames import LocalFrame

    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"--origin: expected LAT,LON or LAT,LON,ALT (degrees, metres), got {text!r}")
    if not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180):
        raise ConfigError(f"--origin: {text!r} is not a valid LAT,LON")
    return LocalFrame(vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0)


def _is_local_scenario(path: str) -> bool:
    from companion.geo.formats import scenario as _scenario
    from companion.geo.formats._common import load_json, read_text

    text = read_text(path)
    if not text.lstrip().startswith("{"):
        return False
    return _scenario.looks_like_scenario(load_json(path, text, "JSON"))


def convert(src: o.ConvertSrc, dst: o.ConvertDst, origin: o.Origin = None) -> int:
    """Convert a fence file to another format, keeping mission waypoints and their altitudes
    where the format can hold them; prints one line per kind of thing it drops."""
    from dataclasses import replace

    from companion.errors import BeelineError
    from companion.fileio import check_output_path
    from companion.geo.formats import load_fences, load_mission
    from companion.geo.formats.convert import convert as convert_fences
    from companion.geo.formats.convert import siblings, write

    try:
        frame = parse_origin(origin)
    except BeelineError as exc:
        return error(exc)
    try:
        for p in [dst, *siblings(dst)]:  # before reading: nothing is loaded for a path that cannot be written
            check_output_path(p, "output")
        path = shipped(src)

        def load(origin: LocalFrame | None):
            try:
                return load_fences(path, origin)
            except BeelineError as first:  # a mission-only file (a WPL mission) converts too
                try:
                    return load_mission(path, origin)
                except BeelineError:
                    raise first from None

        if frame is not None and _is_local_scenario(path):
            fs = replace(load(None), frame=frame)  # a local map is placed, not re-projected
        else:
            fs = load(frame)
        conv = convert_fences(fs, dst)
        written = write(conv)
    except BeelineError as exc:
        return error(exc)
    for line in conv.dropped + [f"note: {n}" for n in conv.notes]:
        print(line, file=sys.stderr)
    for w in written:
        print(f"wrote {w}")
    return EXIT_OK


def _vehicle_error(exc: Exception) -> int:
    """A BeelineError out of a vehicle transfer: one line, and its own exit code (link, fences ...)."""
    return error(exc, int(getattr(exc, "exit_code", EXIT_BAD_INPUT)))


def upload(file: o.UploadFile, connect: o.Connect, ready_timeout: o.FencesReadyTimeout = defaults.READY_TIMEOUT_S,
           signing_key: o.SigningKey = None, fence_storage: o.FenceStorage = None) -> int:
    """Upload a fence file as the vehicle's geofence (fitted to its capacity when it has less room)."""
    import asyncio

    from companion.errors import BeelineError
    from companion.flight.fence_cli import upload_fence_file
    from companion.flight.fly_input import check_fence_storage

    try:
        check_fence_storage(fence_storage)
        up = asyncio.run(upload_fence_file(shipped(file), connect, ready_timeout, signing_key, fence_storage))
    except BeelineError as exc:
        return _vehicle_error(exc)
    print(f"uploaded {len(up.fences.zones)} zone(s) to the vehicle: {up.summary}")
    return EXIT_OK


def download(file: o.DownloadFile, connect: o.Connect, ready_timeout: o.FencesReadyTimeout = defaults.READY_TIMEOUT_S,
             signing_key: o.SigningKey = None) -> int:
    """Download the vehicle's geofence and write it to FILE (the vehicle's origin anchors it)."""
    import asyncio

    from companion.errors import BeelineError
    from companion.flight.fence_cli import download_fence_file

    try:
        items, fs = asyncio.run(download_fence_file(file, connect, ready_timeout, signing_key))
    except BeelineError as exc:
        return _vehicle_error(exc)
    print(f"downloaded {len(items)} fence item(s), {len(fs.zones)} zone(s); wrote {file}")
    return EXIT_OK
