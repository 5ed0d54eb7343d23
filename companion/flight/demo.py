"""``beeline demo``: the mock vehicle and the companion on loopback, one map flown end to end.

The map (a local scenario JSON, or any fence file) is placed on the Earth at its own origin,
or at :data:`DEFAULT_ANCHOR` when it has none; the mock vehicle's home is put at the
scenario's *start* point, so the flight starts where the planner expects. The vehicle is told
the same zones (it counts breaches — the truth), the companion flies to the goal with the
planner, lands, and the demo prints a summary and writes a PNG of the vehicle's true track
over the fences. Exit code 0 only if the goal was reached with no breach.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import json
import logging
import sys
import tempfile
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from companion.errors import BeelineError
from companion.flight.commands import FlyOptions, fly_async, planner_config, print_summary
from companion.flight.errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from companion.flight.failsafes import FailsafeConfig
from companion.flight.flightlog import plot_track, zones_json
from companion.flight.mission import MissionConfig, MissionResult
from companion.geo.fences import FenceSet
from companion.geo.frames import LocalFrame

log = logging.getLogger(__name__)

#: Where a map without an origin is placed: PX4 SITL's default home (Zurich, 488 m AMSL).
DEFAULT_ANCHOR = LocalFrame(47.397742, 8.545594, 488.0)


@dataclass(slots=True)
class DemoResult:
    flight: MissionResult
    breaches: int
    track_ne: np.ndarray
    png: Path | None
    home: tuple[float, float, float]
    #: (K, 3) the vehicle's true track, north, east, down (m) from its home.
    track_ned: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def ok(self) -> bool:
        return self.flight.reached and self.breaches == 0

    @property
    def exit_code(self) -> int:
        if self.ok:
            return EXIT_OK
        return self.flight.exit_code if self.flight.exit_code not in (EXIT_OK,) else EXIT_FAILED


@contextlib.asynccontextmanager
async def vehicle_in_thread(cfg):
    """A :class:`sim.MockVehicle` on its own event loop in its own thread; yields
    ``(vehicle, run_there)`` where ``run_there(coro)`` runs a coroutine on the vehicle's loop
    (fault injection) and returns an awaitable for its result.

    The mock vehicle is "the other computer": its physics catch-up after a stalled scheduler
    (1.2 s of simulated time at speedup 10 after a 120 ms stall) would otherwise run as one long
    callback on the companion's loop and hold up the setpoint stream it is judging. In its own
    thread it only contends for the GIL, which Python hands over every switch interval (5 ms).
    """
    from sim import MockVehicle

    started: concurrent.futures.Future = concurrent.futures.Future()
    stop: dict = {}

    async def main() -> None:
        try:
            async with MockVehicle(cfg) as v:
                loop = asyncio.get_running_loop()
                stopped = asyncio.Event()
                stop["set"] = lambda: loop.call_soon_threadsafe(stopped.set)
                started.set_result((v, loop))
                await stopped.wait()
        except BaseException as exc:
            if not started.done():
                started.set_exception(exc)
            raise

    errors: list[BaseException] = []

    def target() -> None:
        try:
            asyncio.run(main())
        except BaseException as exc:  # noqa: BLE001 — handed to the owner below
            errors.append(exc)

    th = threading.Thread(target=target, name="mock-vehicle", daemon=True)
    th.start()
    try:
        v, vloop = await asyncio.wrap_future(started)

        def run_there(coro):
            return asyncio.wrap_future(asyncio.run_coroutine_threadsafe(coro, vloop))

        yield v, run_there
    finally:
        if "set" in stop:
            stop["set"]()
        await asyncio.to_thread(th.join, 30.0)
    if errors and not isinstance(errors[0], (KeyboardInterrupt, SystemExit)):
        raise errors[0]


@contextlib.asynccontextmanager
async def vehicle_in_loop(cfg):
    """The mock vehicle on the caller's own event loop (``run_there`` runs coroutines right there)."""
    from sim import MockVehicle

    async with MockVehicle(cfg) as v:
        yield v, (lambda coro: coro)


def place_map(path: str | Path) -> tuple[FenceSet, LocalFrame, np.ndarray, np.ndarray, dict | None]:
    """(anchored fence set, anchor frame, start (2,), goal (2,), scenario JSON or None)."""
    from companion.geo.formats import load_fences

    fs = load_fences(path, None)
    anchor = fs.frame or DEFAULT_ANCHOR
    fs = fs.with_frame(anchor) if fs.frame is None else fs
    if fs.goal_ne is None:
        raise BeelineError(f"{path}: the map has no goal point (a demo needs 'goal')")
    start = fs.start_ne if fs.start_ne is not None else np.zeros(2)
    scenario = None
    try:
        obj = json.loads(Path(path).read_text(encoding="utf-8"))
        if isinstance(obj, dict) and "obstacles" in obj:
            scenario = obj
    except (ValueError, OSError):
        pass
    return fs, anchor, np.asarray(start, float), np.asarray(fs.goal_ne, float), scenario


def _vehicle_fence_file(tmp: Path, fs: FenceSet, anchor: LocalFrame, scenario: dict | None) -> Path:
    """A fence file for the mock vehicle, anchored geographically, in a format it reads."""
    if scenario is not None:
        s = dict(scenario)
        s["origin"] = [anchor.lat_deg, anchor.lon_deg, anchor.alt_m]
        p = tmp / "vehicle_fences.json"
        p.write_text(json.dumps(s), encoding="utf-8")
        return p
    from companion.geo.formats import save_fences

    p = tmp / "vehicle_fences.geojson"
    save_fences(fs, p)
    return p


async def run_demo(map_path: str | Path = "geofences/map1.json", dialect: str = "ardupilot", speedup: float = 10.0,
                   out: str | Path | None = None, log_path: str | Path | None = None, status: bool = False,
                   seed: int = 0, alt_m: float = 10.0, mission_cfg: MissionConfig | None = None,
                   vehicle_overrides: dict | None = None, fences_from_vehicle: bool = False,
                   fly_overrides: dict | None = None, during=None, vehicle_thread: bool = False) -> DemoResult:
    """Fly ``map_path`` against an in-process mock vehicle.

    ``vehicle_overrides`` / ``fly_overrides`` replace fields of the VehicleConfig / FlyOptions
    (fault injection, signing keys, missions); ``during(vehicle)`` is an optional coroutine run
    beside the flight on the vehicle's own loop (tests use it to inject faults mid-flight) and
    cancelled when it ends. The vehicle runs on the companion's loop, or with ``vehicle_thread``
    on its own loop in a thread (:func:`vehicle_in_thread`). Not the default: the vehicle still
    sees its own scheduling stalls as setpoint gaps (see docs/benchmarks.md, "Loopback flight").
    """
    from sim import VehicleConfig

    fs, anchor, start, goal, scenario = place_map(map_path)
    lat, lon = anchor.to_geodetic(start[None])
    home = (float(lat[0]), float(lon[0]), anchor.alt_m)
    glat, glon = anchor.to_geodetic(goal[None])
    if mission_cfg is None:
        mission_cfg = MissionConfig(alt_m=alt_m, planner=planner_config(), seed=seed, status=status,
                                    failsafe=FailsafeConfig(), time_scale=speedup)
    with tempfile.TemporaryDirectory(prefix="beeline-demo-") as tmpd:
        tmp = Path(tmpd)
        vfences = _vehicle_fence_file(tmp, fs, anchor, scenario)
        cfg = VehicleConfig(dialect=dialect, sysid=1, home=(home[0], home[1], home[2], 0.0), speedup=speedup,
                            out=None, listen=("127.0.0.1", 0), fences_path=str(vfences),
                            **(vehicle_overrides or {}))
        async with (vehicle_in_thread if vehicle_thread else vehicle_in_loop)(cfg) as (v, run_there):
            host, port = v.listen_address[:2]
            opts = FlyOptions(connect=f"udpout:{host}:{port}", goal=(float(glat[0]), float(glon[0])),
                              mission_cfg=mission_cfg, log_path=None if log_path is None else str(log_path),
                              fences_from_vehicle=fences_from_vehicle)
            if fly_overrides:
                opts = replace(opts, **fly_overrides)
                if "goal_ne" in fly_overrides or "mission_from_vehicle" in fly_overrides or "mission" in fly_overrides:
                    opts = replace(opts, goal=None)
            preloaded = None if (opts.fences_from_vehicle or opts.fences) else fs
            async with asyncio.TaskGroup() as tg:
                side = tg.create_task(_beside(run_there, during, v), name="demo-during") if during is not None else None
                try:
                    result = await fly_async(opts, fences=preloaded)
                finally:
                    if side is not None:
                        side.cancel()
            await asyncio.sleep(0.2)
            breaches = int(v.breach_count)
            track_ned = np.array([(n, e, d) for (_t, n, e, d) in v.track], dtype=float).reshape(-1, 3)
            track = track_ned[:, :2]
    png = None
    if out is not None:
        # The vehicle's frame is its home; draw the zones there.
        vf = LocalFrame(*home)
        zfs = fs.with_frame(vf)
        png = plot_track(zones_json(zfs), track, out, margin_m=mission_cfg.margin_m,
                         targets_ne=np.asarray(result.targets_ne).reshape(-1, 2), legs_ne=zfs.goal_ne[None],
                         start_ne=zfs.start_ne,
                         title=f"beeline demo — {Path(map_path).name}, {dialect}: "
                               f"{'reached' if result.reached else 'NOT reached'}, {breaches} breaches")
    return DemoResult(result, breaches, track, png, home, track_ned)


async def _beside(run_there, during, v) -> None:
    """Run ``during(v)`` on the vehicle's loop; cancelling this cancels it there too."""
    fut = run_there(during(v))
    try:
        await fut
    except asyncio.CancelledError:
        fut.cancel()
        raise


def demo_command(map: str = "geofences/map1.json", dialect: str = "ardupilot", speedup: float = 10.0,
                 out: str | None = None, log: str | None = None, quiet: bool = False, seed: int = 0,
                 alt: float = 10.0) -> int:
    """``beeline demo [--map FILE] [--dialect ardupilot|px4] [--speedup X] [--out PNG] [--log JSONL]``."""
    if dialect not in ("ardupilot", "px4"):
        print(f"error: --dialect must be ardupilot or px4, got {dialect!r}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if out is None:
        out = f"beeline-demo-{Path(map).stem}-{dialect}.png"
    try:
        res = asyncio.run(run_demo(map, dialect, speedup, out, log, status=not quiet, seed=seed, alt_m=alt))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except (BeelineError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT)
    if res.flight.error is not None:
        print(f"error: {res.flight.reason}", file=sys.stderr)
    print_summary(res.flight, {"fence breaches (vehicle)": res.breaches, "picture": str(res.png)})
    return res.exit_code
