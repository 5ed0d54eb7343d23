"""``beeline demo``: the mock vehicle and the companion on loopback, one map flown end to end.

The map is placed on the Earth (companion/flight/demo.py), the mock vehicle (``sim``) is
started with its home at the map's start and told the same zones (it counts breaches — the
truth), the companion flies to the goal with the flight planner, lands, and the demo prints a
summary and what the companion did about the injected faults, and writes a PNG of the
vehicle's true track over the fences. Exit 0 only if the goal was reached with no breach; 2 on
bad input (every option is checked before the vehicle starts).

A map's ``unmapped`` obstacles (physical, in no fence file) go to the mock vehicle only — it
senses them (OBSTACLE_DISTANCE, DISTANCE_SENSOR) and counts a collision when its true position
enters one — and ``--sensing sensors`` is then the default: the companion flies what it finds.
A collision is EXIT_BREACH with COLLISION in the reason.

:func:`run_demo` is the flight without the command (the soak and the loopback tests use it).
"""

from __future__ import annotations

import asyncio
import contextlib
import sys
from typing import TYPE_CHECKING

from companion import defaults
from companion.app import options as o
from companion.exits import EXIT_BAD_INPUT, EXIT_INTERRUPTED

if TYPE_CHECKING:
    from collections.abc import AsyncIterator, Awaitable, Callable
    from pathlib import Path

    from companion.flight.demo import DemoResult
    from companion.flight.mission import MissionConfig
    from sim import MockVehicle, VehicleConfig
    from sim.physics.wind import WindConfig

THEN_CHOICES = ("land", "rtl", "hold")


def demo(
    map: o.DemoMap = defaults.DEMO_MAP,
    dialect: o.Dialect = defaults.DEMO_DIALECT,
    speedup: o.DemoSpeedup = f"{defaults.SPEEDUP:g}",
    out: o.DemoOut = None,
    log: o.DemoLog = None,
    quiet: o.Quiet = False,
    seed: o.DemoSeed = f"{defaults.SEED}",
    alt: o.DemoAlt = f"{defaults.ALT_M:g}",
    loss: o.Loss = None,
    latency: o.Latency = None,
    outage: o.Outage = None,
    gps_glitch: o.GpsGlitch = None,
    then: o.DemoThen = defaults.THEN,
    sensing: o.DemoSensing = None,
    rate: o.DemoRate = None,
    speed: o.DemoSpeed = None,
    step_by_step: o.StepByStep = False,
    wind: o.Wind = None,
) -> int:
    """Start the mock vehicle and the companion on loopback, fly a map, land, print a summary and what the
    companion did about the injected faults. A map's 'unmapped' obstacles are the vehicle's alone: it senses
    them, and the companion (--sensing sensors, the default then) flies what it finds.

    Exit 0 only if the goal was reached with no fence breach and no collision counted by the vehicle; 2 on bad
    input."""
    from pathlib import Path

    from companion.app.configs import flight_planner_config, flight_sensing, mission_config
    from companion.app.paths import shipped
    from companion.app.summary import print_summary
    from companion.errors import BeelineError
    from companion.flight.demo import DemoFaults, describe_events, parse_faults

    map = shipped(map)
    if out is None:
        out = f"beeline-demo-{Path(map).stem}-{dialect}.png"
    try:
        sp, sd, alt_m = validate_demo(map, dialect, speedup, out, log, seed, alt)
        if then not in THEN_CHOICES:
            raise BeelineError(f"--then must be land, rtl or hold, got {then!r}")
        faults = parse_faults(loss, latency, outage, gps_glitch)
        wind_cfg = parse_wind(wind)
        if sensing is None:
            sensing = "sensors" if map_unmapped_count(map) else defaults.FLIGHT_SENSING
        planner_sensing, sensing_fields = flight_sensing(sensing)
        from companion.fleet.scenario import is_fleet_map

        fleet = is_fleet_map(map)
        if fleet and sensing == "sensors":
            raise BeelineError(f"--map {map}: a fleet map flies its known zones only (--sensing sensors is for one vehicle)")
        if fleet and rate is not None:
            raise BeelineError(f"--rate applies to a one-vehicle map; {map} is a fleet (its streams run at {defaults.RATE_HZ:g} Hz)")
        from companion.flight.demo import parse_finite
        from companion.flight.fly_input import RATE_RANGE_HZ, check_range

        rate_hz = defaults.RATE_HZ if rate is None else check_range(parse_finite(rate, "--rate"), "--rate", *RATE_RANGE_HZ, unit="Hz")
        if fleet and (speed is not None or step_by_step):
            raise BeelineError(f"--speed and --step-by-step apply to a one-vehicle map; {map} is a fleet (it flies step by step)")
        speed_mps = None if speed is None else parse_finite(speed, "--speed")
        from companion.flight.fly_input import check_speed

        check_speed(speed_mps, sensing, step_by_step)
    except BeelineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not quiet and faults != DemoFaults():
        print(f"mock vehicle faults: {faults.describe()}")
    if not quiet and wind_cfg is not None:
        print(f"mock vehicle wind: {wind_cfg.describe()}")
    overrides = faults.vehicle_overrides() | ({} if wind_cfg is None else {"wind": wind_cfg})
    if fleet:
        from companion.app.demo_fleet import demo_fleet

        return demo_fleet(map, dialect, sp, out, log, sd, alt_m, then, faults, quiet, wind=wind_cfg)
    try:
        mcfg = mission_config(alt_m=alt_m, seed=sd, status=not quiet, time_scale=sp, then=then, rate_hz=rate_hz,
                              planner=flight_planner_config(sensing=planner_sensing), speed_mps=speed_mps,
                              step_by_step=step_by_step, **sensing_fields)
        res = asyncio.run(run_demo(map, dialect, sp, out, log, status=not quiet, seed=sd, alt_m=alt_m,
                                   mission_cfg=mcfg, vehicle_overrides=overrides))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except (BeelineError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT)
    if res.flight.error is not None or res.collisions:
        print(f"error: {res.reason}", file=sys.stderr)
    events = describe_events(res.flight.events)
    if events:
        print("what the companion did:")
        for line in events:
            print(f"  - {line}")
    extra: dict = {"faults": faults.describe(), "fence breaches (vehicle)": res.breaches}
    if res.collisions:
        extra["verdict"] = "COLLISION"
    extra.update(demo_sensing_rows(res, sensing))
    print_summary(res.flight, {**extra, "picture": str(res.png)})
    return res.exit_code


def map_unmapped_count(map_path: str) -> int:
    """How many ``unmapped`` obstacles the map holds (validated; FenceFileError names the key)."""
    from companion.flight.demo import place_map, unmapped_local

    return len(unmapped_local(map_path, place_map(map_path)[4]))


def demo_sensing_rows(res: DemoResult, sensing: str) -> dict:
    """The summary's rows about the world: zones known in advance, obstacles the sensors found
    (the companion's count, from how many readings), collisions the vehicle counted."""
    rows: dict = {"sensing": sensing, "zones known": res.zones_known}
    if sensing == "sensors" or res.unmapped:
        rows["unmapped obstacles (vehicle)"] = res.unmapped
        rows["obstacles discovered"] = res.flight.obstacles_discovered
        rows["collisions (vehicle)"] = res.collisions
    return rows


def parse_wind(text: str | None) -> WindConfig | None:
    """``--wind SPEED,FROM_DEG[,GUST]`` for the mock vehicle; BeelineError names the option."""
    from companion.errors import BeelineError
    from sim.physics.wind import WindConfig

    if text is None:
        return None
    try:
        return WindConfig.parse(text)
    except ValueError as exc:
        msg = str(exc)
        raise BeelineError(msg if msg.startswith("--wind") else f"--wind: {msg}") from None


def _seed(text: str | int) -> int:
    from companion.errors import BeelineError

    try:
        v = int(str(text).strip())
    except ValueError:
        raise BeelineError(f"--seed must be an integer >= 0, got {text!r}") from None
    if v < 0 or v >= 2**63:
        raise BeelineError(f"--seed must be an integer in 0..2^63-1, got {text!r}")
    return v


def validate_demo(map: str, dialect: str, speedup: str | float, out: str | None, log: str | None,
                  seed: str | int, alt: str | float) -> tuple[float, int, float]:
    """Every demo option checked before anything starts (SPEC §8: exit 2, one line); returns the
    parsed (speedup, seed, alt_m). Nothing is written and no directory is created."""
    from pathlib import Path

    from companion.errors import BeelineError
    from companion.flight.demo import SPEEDUP_RANGE, parse_finite, place_map

    if dialect not in ("ardupilot", "px4"):
        raise BeelineError(f"--dialect must be ardupilot or px4, got {dialect!r}")
    sp = parse_finite(speedup, "--speedup")
    if not SPEEDUP_RANGE[0] <= sp <= SPEEDUP_RANGE[1]:
        raise BeelineError(f"--speedup must be {SPEEDUP_RANGE[0]:g}..{SPEEDUP_RANGE[1]:g}, got {speedup!r}")
    a = parse_finite(alt, "--alt")
    if not 0.0 < a <= 1000.0:
        raise BeelineError(f"--alt must be in (0, 1000] m, got {alt!r}")
    sd = _seed(seed)
    from companion.fileio import check_output_path
    from companion.flight.flightlog import check_log_path

    if out is not None:
        check_output_path(out, "--out")
    if log is not None:
        check_log_path(log)  # its directory must exist, and an existing log is never replaced
        from companion.flight.tlog import tlog_path_for

        check_log_path(tlog_path_for(log), option="--log's telemetry log")  # FILE.tlog is written beside it
    if not Path(map).is_file():
        raise BeelineError(f"--map {map}: no such file")
    try:
        from companion.planning.offline import check_zone_limit

        check_zone_limit(place_map(map)[0], map)
    except BeelineError as exc:
        msg = str(exc) if str(map) in str(exc) else f"--map {map}: {exc}"
        raise BeelineError(msg.splitlines()[0] if msg else f"--map {map}: not a map") from None
    except (ValueError, OSError, KeyError, TypeError) as exc:  # e.g. a binary or truncated file
        raise BeelineError(f"--map {map}: not a readable map ({type(exc).__name__}: {exc})") from None
    map_unmapped_count(map)  # a bad 'unmapped' shape: FenceFileError naming the file and unmapped[i]
    return sp, sd, a


@contextlib.asynccontextmanager
async def vehicle_in_thread(cfg: VehicleConfig) -> AsyncIterator[tuple[MockVehicle, Callable]]:
    """A :class:`sim.MockVehicle` on its own event loop in its own thread; yields
    ``(vehicle, run_there)`` where ``run_there(coro)`` runs a coroutine on the vehicle's loop
    (fault injection) and returns an awaitable for its result.

    The mock vehicle is "the other computer": its physics catch-up after a stalled scheduler
    (1.2 s of simulated time at speedup 10 after a 120 ms stall) would otherwise run as one long
    callback on the companion's loop and hold up the setpoint stream it is judging. In its own
    thread it only contends for the GIL, which Python hands over every switch interval (5 ms).
    """
    import concurrent.futures
    import threading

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
async def vehicle_in_loop(cfg: VehicleConfig) -> AsyncIterator[tuple[MockVehicle, Callable]]:
    """The mock vehicle on the caller's own event loop (``run_there`` runs coroutines right there)."""
    from sim import MockVehicle

    async with MockVehicle(cfg) as v:
        yield v, (lambda coro: coro)


async def run_demo(map_path: str | Path = defaults.DEMO_MAP, dialect: str = defaults.DEMO_DIALECT,
                   speedup: float = defaults.SPEEDUP, out: str | Path | None = None, log_path: str | Path | None = None,
                   status: bool = False, seed: int = defaults.SEED, alt_m: float = defaults.ALT_M,
                   mission_cfg: MissionConfig | None = None, vehicle_overrides: dict | None = None,
                   fences_from_vehicle: bool = False, fly_overrides: dict | None = None,
                   during: Callable[[MockVehicle], Awaitable[object]] | None = None,
                   vehicle_thread: bool = False) -> DemoResult:
    """Fly ``map_path`` against an in-process mock vehicle.

    ``vehicle_overrides`` / ``fly_overrides`` replace fields of the VehicleConfig / FlyOptions
    (fault injection, signing keys, missions); ``during(vehicle)`` is an optional coroutine run
    beside the flight on the vehicle's own loop (tests use it to inject faults mid-flight) and
    cancelled when it ends. The vehicle runs on the companion's loop, or with ``vehicle_thread``
    on its own loop in a thread (:func:`vehicle_in_thread`). Not the default: the vehicle still
    sees its own scheduling stalls as setpoint gaps (see docs/benchmarks.md, "Loopback flight").
    """
    import tempfile
    from dataclasses import replace
    from pathlib import Path

    import numpy as np

    from companion.app.configs import flight_sensing, mission_config
    from companion.flight.commands import FlyOptions, fly_async
    from companion.flight.demo import DemoResult, place_map, unmapped_for_vehicle, unmapped_local, vehicle_fence_file
    from companion.flight.flightlog import plot_track, read_log, zones_json
    from companion.geo.frames import LocalFrame
    from companion.plot_sensed import sensed_overlay
    from sim import VehicleConfig

    fs, anchor, start, goal, scenario = place_map(map_path)
    unmapped = unmapped_local(map_path, scenario)
    lat, lon = anchor.to_geodetic(start[None])
    home = (float(lat[0]), float(lon[0]), anchor.alt_m)
    glat, glon = anchor.to_geodetic(goal[None])
    if mission_cfg is None:
        mission_cfg = mission_config(alt_m=alt_m, seed=seed, status=status, time_scale=speedup,
                                     **(flight_sensing("sensors")[1] if unmapped else {}))
    vehicle_unmapped = unmapped_for_vehicle(unmapped, anchor, home)
    with tempfile.TemporaryDirectory(prefix="beeline-demo-") as tmpd:
        tmp = Path(tmpd)
        vfences = vehicle_fence_file(tmp, fs, anchor, scenario)
        # the unmapped obstacles are the vehicle's alone (physical: it senses them, the companion is not told)
        world = {"unmapped": vehicle_unmapped} if vehicle_unmapped else {}
        # overrides replace the defaults (a test may move the vehicle's home or take its fences away)
        cfg = VehicleConfig(**{"dialect": dialect, "sysid": 1, "home": (home[0], home[1], home[2], 0.0),
                               "speedup": speedup, "out": None, "listen": ("127.0.0.1", 0),
                               "fences_path": str(vfences), **world, **(vehicle_overrides or {})})
        # the picture draws what the sensors found: the flight log has it (one in the temp dir if none asked for)
        sensing_log = log_path if log_path is not None else (tmp / "flight.jsonl" if unmapped and out else None)
        async with (vehicle_in_thread if vehicle_thread else vehicle_in_loop)(cfg) as (v, run_there):
            host, port = v.listen_address[:2]
            opts = FlyOptions(connect=f"udpout:{host}:{port}", goal=(float(glat[0]), float(glon[0])),
                              mission_cfg=mission_cfg, log_path=None if sensing_log is None else str(sensing_log),
                              fences_from_vehicle=fences_from_vehicle, allow_no_fences=bool(unmapped))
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
            breaches, collisions = int(v.breach_count), int(v.collision_count)
            track_ned = np.array([(n, e, d) for (_t, n, e, d) in v.track], dtype=float).reshape(-1, 3)
            track = track_ned[:, :2]
        records = read_log(sensing_log) if (out is not None and unmapped and sensing_log is not None
                                            and Path(sensing_log).is_file()) else []
    png = None
    if out is not None:
        # The vehicle's frame is its home; draw the zones there.
        vf = LocalFrame(*home)
        zfs = fs.with_frame(vf)
        assert zfs.goal_ne is not None  # place_map refuses a map without a goal
        png = plot_track(zones_json(zfs), track, out, margin_m=mission_cfg.margin_m,
                         targets_ne=np.asarray(result.targets_ne).reshape(-1, 2), legs_ne=zfs.goal_ne[None],
                         start_ne=zfs.start_ne,
                         overlay=sensed_overlay(records, truth=vehicle_unmapped) if unmapped else None,
                         title=f"beeline demo — {Path(map_path).name}, {dialect}: "
                               f"{'reached' if result.reached else 'NOT reached'}, {breaches} breaches"
                               + (f", {collisions} collisions" if unmapped else ""))
    return DemoResult(result, breaches, track, png, home, track_ned, collisions=collisions,
                      zones_known=len(fs.zones), unmapped=len(unmapped))


async def _beside(run_there: Callable, during: Callable[[MockVehicle], Awaitable[object]], v: MockVehicle) -> None:
    """Run ``during(v)`` on the vehicle's loop; cancelling this cancels it there too."""
    fut = asyncio.ensure_future(run_there(during(v)))  # a coroutine on our own loop, a future from the thread's
    try:
        await fut
    except asyncio.CancelledError:
        fut.cancel()
        raise
