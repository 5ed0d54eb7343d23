"""A fence file to and from a vehicle's geofence (the MAVLink mission protocol,
MAV_MISSION_TYPE_FENCE): what ``beeline fences upload`` / ``download`` (companion/app/fences.py) run.

The vehicle's local origin (EKF origin, else home: :meth:`Vehicle.wait_ready`) anchors both
ways: a local scenario without an ``origin`` is placed there on upload, and the downloaded
zones are written in that frame. Upload fits the zones into the vehicle's capacity when it
refuses them for size (:func:`companion.flight.transfer.upload_fences`). The file is read
(upload) or the output path checked (download) before any connection is made: bad input raises
a BeelineError (the command's exit 2, one line) with nothing sent or written.
"""

from __future__ import annotations

import numpy as np

from companion import defaults
from companion.errors import BeelineError
from companion.flight import transfer
from companion.flight.errors import FenceError
from companion.flight.vehicle import Vehicle
from companion.mavlink.link import LinkConfig, open_link, signing_key_from_text

#: The formats a downloaded fence is written in.
FENCE_SUFFIXES = (".geojson", ".plan", ".waypoints", ".txt", ".poly", ".json")


def _link_config(connect: str, signing_key: str | None) -> LinkConfig:
    return LinkConfig(url=connect, signing_key=None if signing_key is None else signing_key_from_text(signing_key))


async def upload_fence_file(path: str, connect: str, ready_timeout_s: float = defaults.READY_TIMEOUT_S,
                            signing_key: str | None = None, storage_b: int | None = None) -> transfer.FenceUpload:
    """Upload the zones of ``path`` as the vehicle's fence; returns what the vehicle now holds.
    ``storage_b``: ArduPilot's fence storage in bytes (None: SITL copter's 560)."""
    from companion.geo.formats import load_fences

    probe = load_fences(path)  # a bad file is reported before anything is sent
    if not probe.zones:
        raise BeelineError(f"{path}: no fence zones to upload")
    failed: BeelineError | None = None
    async with open_link(_link_config(connect, signing_key)) as link:
        vehicle = Vehicle(link)
        try:
            await vehicle.wait_ready(ready_timeout_s)
            frame, target = vehicle.frame, vehicle.target
            assert frame is not None and target is not None  # both known once wait_ready returned
            fs = load_fences(path, frame)
            if fs.frame is not None and fs.frame != frame:
                fs = fs.with_frame(frame)
            pts = [vehicle.position_ne()[None]] + [np.asarray(p).reshape(1, 2) for p in (fs.start_ne, fs.goal_ne)
                                                   if p is not None]
            route = np.vstack(pts + [fs.waypoints_ne])
            up = await transfer.upload_fences(link, target, fs, route, autopilot=vehicle.dialect.name,
                                              storage_b=storage_b, statustext=vehicle.latest_statustext)
        except BeelineError as exc:  # raised here, it would leave the link's task group as an ExceptionGroup
            failed = exc
        finally:
            vehicle.close()
    if failed is not None:
        raise failed
    return up


async def download_fence_file(path: str, connect: str, ready_timeout_s: float = defaults.READY_TIMEOUT_S,
                              signing_key: str | None = None):
    """Download the vehicle's fence and write it to ``path``; returns (items, FenceSet)."""
    from companion.fileio import check_output_path
    from companion.geo.formats import fences_from_items, save_fences

    if not path.lower().endswith(FENCE_SUFFIXES):
        raise BeelineError(f"{path}: use a " + ", ".join(FENCE_SUFFIXES) + " file")
    check_output_path(path, "FILE")
    failed: BeelineError | None = None
    async with open_link(_link_config(connect, signing_key)) as link:
        vehicle = Vehicle(link)
        try:
            await vehicle.wait_ready(ready_timeout_s)
            assert vehicle.frame is not None  # known once wait_ready returned
            items = await vehicle.download(transfer.FENCE)
            fs = fences_from_items([it.to_fence_item() for it in items], vehicle.frame)
        except BeelineError as exc:
            failed = exc
        finally:
            vehicle.close()
    if failed is not None:
        raise failed
    if not fs.zones:
        raise FenceError(f"the vehicle holds no fence zones ({len(items)} items downloaded); {path} not written")
    save_fences(fs, path)
    return items, fs
