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
import math
import sys
import tempfile
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from companion.errors import BeelineError
from companion.flight.commands import FlyOptions, fly_async, planner_config, print_summary
from companion.flight.errors import EXIT_BAD_INPUT, EXIT_BREACH, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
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
        """The flight's exit code; a breach the vehicle counted turns a "success" into EXIT_BREACH,
        a flight that ended 0 without reaching the goal into EXIT_FAILED (never 0 unless :attr:`ok`)."""
        if self.ok:
            return EXIT_OK
        if self.flight.exit_code != EXIT_OK:
            return self.flight.exit_code
        return EXIT_BREACH if self.breaches > 0 else EXIT_FAILED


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


#: Public name: the soak and the fuzzer give ``python -m sim`` the same fence file as the demo.
vehicle_fence_file = _vehicle_fence_file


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
        # overrides replace the defaults (a test may move the vehicle's home or take its fences away)
        cfg = VehicleConfig(**{"dialect": dialect, "sysid": 1, "home": (home[0], home[1], home[2], 0.0),
                               "speedup": speedup, "out": None, "listen": ("127.0.0.1", 0),
                               "fences_path": str(vfences), **(vehicle_overrides or {})})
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


#: ``--speedup`` accepted by the demo: the mock vehicle runs up to 1000, but above 100 the
#: companion's wall-clock budget (PX4's 1 s offboard-loss timer = 10 ms) is below a scheduler tick.
SPEEDUP_RANGE = (0.1, 100.0)
#: ``--latency`` at most this (ms, each way): beyond it no command round trip fits a retry budget.
MAX_LATENCY_MS = 10_000.0


@dataclass(frozen=True, slots=True)
class DemoFaults:
    """The mock vehicle's fault options as ``beeline demo`` takes them (times in simulated s)."""

    loss: float = 0.0
    latency_ms: float = 0.0
    outage: tuple[float, float] | None = None   # (start_s, duration_s)
    gps_glitch_at_s: float | None = None

    def vehicle_overrides(self) -> dict:
        """The matching :class:`sim.VehicleConfig` fields (only those that are set)."""
        out: dict = {}
        if self.loss:
            out["loss"] = self.loss
        if self.latency_ms:
            out["latency_ms"] = self.latency_ms
        if self.outage is not None:
            out["outage"] = self.outage
        if self.gps_glitch_at_s is not None:
            out["gps_glitch_at_s"] = self.gps_glitch_at_s
        return out

    def describe(self) -> str:
        parts = []
        if self.loss:
            parts.append(f"loss {self.loss:.0%}")
        if self.latency_ms:
            parts.append(f"latency {self.latency_ms:g} ms")
        if self.outage is not None:
            parts.append(f"outage {self.outage[1]:g} s at t = {self.outage[0]:g} s")
        if self.gps_glitch_at_s is not None:
            parts.append(f"GPS glitch at t = {self.gps_glitch_at_s:g} s")
        return ", ".join(parts) or "none"


def _finite(text: str | float, what: str) -> float:
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise BeelineError(f"{what}: not a number: {text!r}") from None
    if not math.isfinite(x):
        raise BeelineError(f"{what}: must be finite, got {text!r}")
    return x


def parse_faults(loss: str | float | None = None, latency: str | float | None = None, outage: str | None = None,
                 gps_glitch: str | float | None = None) -> DemoFaults:
    """Validate the demo's fault options; BeelineError names the option."""
    lo = 0.0 if loss is None else _finite(loss, "--loss")
    if not 0.0 <= lo <= 1.0:
        raise BeelineError(f"--loss must be a probability in 0..1, got {loss!r}")
    lat = 0.0 if latency is None else _finite(latency, "--latency")
    if not 0.0 <= lat <= MAX_LATENCY_MS:
        raise BeelineError(f"--latency must be 0..{MAX_LATENCY_MS:g} ms, got {latency!r}")
    out = None
    if outage is not None:
        parts = str(outage).replace(":", ",").split(",")
        if len(parts) != 2:
            raise BeelineError(f"--outage: expected START,DURATION (simulated seconds), got {outage!r}")
        start, dur = (_finite(p.strip(), "--outage") for p in parts)
        if start < 0 or dur <= 0:
            raise BeelineError(f"--outage needs START >= 0 and DURATION > 0 s, got {outage!r}")
        out = (start, dur)
    glitch = None
    if gps_glitch is not None:
        glitch = _finite(gps_glitch, "--gps-glitch")
        if glitch < 0:
            raise BeelineError(f"--gps-glitch must be a time >= 0 s, got {gps_glitch!r}")
    return DemoFaults(lo, lat, out, glitch)


def _seed(text: str | int) -> int:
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
    if dialect not in ("ardupilot", "px4"):
        raise BeelineError(f"--dialect must be ardupilot or px4, got {dialect!r}")
    sp = _finite(speedup, "--speedup")
    if not SPEEDUP_RANGE[0] <= sp <= SPEEDUP_RANGE[1]:
        raise BeelineError(f"--speedup must be {SPEEDUP_RANGE[0]:g}..{SPEEDUP_RANGE[1]:g}, got {speedup!r}")
    a = _finite(alt, "--alt")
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
    return sp, sd, a


def describe_events(events: list[dict], limit: int = 30) -> list[str]:
    """One line per companion event (link lost/back, holds, re-engages, errors ...), for the summary."""
    lines = []
    for ev in events:
        name = ev.get("event", "?")
        rest = ", ".join(f"{k}={_short(v)}" for k, v in ev.items() if k != "event")
        lines.append(f"{name}" + (f" ({rest})" if rest else ""))
    if len(lines) > limit:
        lines = lines[:limit - 1] + [f"... {len(lines) - limit + 1} more"]
    return lines


def _short(v) -> str:
    if hasattr(v, "tolist"):  # numpy arrays and scalars
        v = v.tolist()
    if isinstance(v, float):
        return f"{v:.2f}"
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, (int, float)) for x in v):
        return "[" + ", ".join(f"{x:.1f}" if isinstance(x, float) else str(x) for x in v) + "]"
    text = str(v)
    return text if len(text) <= 80 else text[:77] + "..."


def demo_command(map: str = "geofences/map1.json", dialect: str = "ardupilot", speedup: str | float = 10.0,
                 out: str | None = None, log: str | None = None, quiet: bool = False, seed: str | int = 0,
                 alt: str | float = 10.0, loss: str | float | None = None, latency: str | float | None = None,
                 outage: str | None = None, gps_glitch: str | float | None = None, then: str = "land") -> int:
    """``beeline demo [--map FILE] [--dialect ardupilot|px4] [--speedup X] [--out PNG] [--log JSONL]
    [--loss P] [--latency MS] [--outage START,DUR] [--gps-glitch T] [--then land|rtl|hold]``.

    Every option is validated before the vehicle starts (exit 2, one line on stderr). The exit
    code is the flight's; never 0 when the vehicle counted a breach."""
    if out is None:
        out = f"beeline-demo-{Path(map).stem}-{dialect}.png"
    try:
        speedup, seed, alt = validate_demo(map, dialect, speedup, out, log, seed, alt)
        if then not in ("land", "rtl", "hold"):
            raise BeelineError(f"--then must be land, rtl or hold, got {then!r}")
        faults = parse_faults(loss, latency, outage, gps_glitch)
    except BeelineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not quiet and faults != DemoFaults():
        print(f"mock vehicle faults: {faults.describe()}")
    try:
        mcfg = MissionConfig(alt_m=alt, planner=planner_config(), seed=seed, status=not quiet,
                             failsafe=FailsafeConfig(), time_scale=speedup, then=then)  # type: ignore[arg-type]
        res = asyncio.run(run_demo(map, dialect, speedup, out, log, status=not quiet, seed=seed, alt_m=alt,
                                   mission_cfg=mcfg, vehicle_overrides=faults.vehicle_overrides()))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except (BeelineError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT)
    if res.flight.error is not None:
        print(f"error: {res.flight.reason}", file=sys.stderr)
    events = describe_events(res.flight.events)
    if events:
        print("what the companion did:")
        for line in events:
            print(f"  - {line}")
    print_summary(res.flight, {"faults": faults.describe(), "fence breaches (vehicle)": res.breaches,
                               "picture": str(res.png)})
    return res.exit_code
