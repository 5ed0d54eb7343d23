"""The ``beeline`` command line (typer): plan, fences, fly, demo, sim, plot, experiment, bench.

Only wiring lives here. Heavy modules are imported inside the commands that need them
(matplotlib only to draw, pymavlink only to fly), so ``beeline --help`` and ``beeline plan``
start quickly. Bad input exits 2 with a one-line message on stderr (SPEC §8).
"""

from __future__ import annotations

import sys
from typing import Optional

import typer

# rich_markup_mode=None: click's plain help, which wraps every option's text to the terminal
# (COLUMNS) instead of rich's option table, which cuts long option names with "…" at 80 columns.
app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Fly a drone around no-fly zones with the region-limited cABC planner (Sinkevych et al., ACPS 2024).",
)
fences_app = typer.Typer(no_args_is_help=True, rich_markup_mode=None, help="Inspect, convert, upload and download fence files.")
app.add_typer(fences_app, name="fences")

EXIT_BAD_INPUT = 2


def _version_callback(value: bool) -> None:
    if value:
        from companion import __version__

        print(f"beeline {__version__}")
        raise typer.Exit(0)


@app.callback()
def _app_options(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                 help="Print the version (the installed package's) and exit."),
) -> None:
    """Fly a drone around no-fly zones with the region-limited cABC planner (Sinkevych et al., ACPS 2024)."""


def _shipped(path: str) -> str:
    """A relative path that does not exist here but ships with Beeline (geofences/...) resolves
    against the project, so `beeline demo` works from any directory."""
    from pathlib import Path

    p = Path(path)
    if p.exists() or p.is_absolute():
        return path
    cand = Path(__file__).resolve().parents[1] / p
    return str(cand) if cand.exists() else path


def _fail(msg: str, code: int = EXIT_BAD_INPUT) -> None:
    print(f"error: {msg}", file=sys.stderr)
    raise typer.Exit(code)


# ------------------------------------------------------------------------------ plan
@app.command()
def plan(
    fences: str = typer.Argument(..., help="Fence/scenario file: scenario .json, .geojson, .plan, QGC WPL, legacy fence, .poly."),
    start: Optional[str] = typer.Option(None, help="Start: X,Y metres (local frame) or LAT,LON (geographic files). Prefix ne: or ll: to force. Default: the file's start."),
    goal: Optional[str] = typer.Option(None, help="Goal, same forms as --start. Default: the file's goal."),
    weights: str = typer.Option("1.0,0.2,0.03", help="w1,w2,w3 of Φ = w1·f1 + w2·f2 + w3·f3 (eq. 4)."),
    profile: str = typer.Option("guided", help="guided (the default: safe + cost-to-go over the known obstacles), memory (safe + revisit penalty over remembered regions), safe (segments checked too) or paper (points checked only, eq. 6: the paper's method, for the reproduction). Whatever the profile, a path crossing a zone is never written to --out."),
    sensing: str = typer.Option("region", help="region: obstacles become known when they enter the sensing square (the paper); known: every fence known in advance."),
    shortcut: Optional[bool] = typer.Option(None, "--shortcut/--no-shortcut", help="Remove needless turns from the finished path, keeping every segment clear of the inflated zones. Default: on for every profile but paper."),
    region: float = typer.Option(10.0, help="Side of the square sensing region R_k, metres."),
    bees: int = typer.Option(40, help="N, candidate positions per step."),
    iters: int = typer.Option(8, help="I, cABC iterations per step (0 = best random candidate)."),
    max_steps: int = typer.Option(200, help="M, steps before giving up."),
    margin: float = typer.Option(0.0, help="Safety margin inflating every zone, metres."),
    distance: str = typer.Option("ray", help="f2 distance: ray (the paper's four rays) or exact."),
    seed: int = typer.Option(0, help="Seed of the numpy Generator."),
    out: Optional[str] = typer.Option(None, help="Write the path as a mission: FILE.plan, FILE.waypoints (its fences go to FILE.fence.waypoints) or FILE.geojson, with the zones and the operating area as the inclusion fence. Never written when a segment crosses a zone (exit 1)."),
    alt: Optional[float] = typer.Option(None, help="Mission altitude above home for --out, metres. Default: the input mission's own altitudes, else 10."),
    plot: Optional[str] = typer.Option(None, help="Draw obstacles, margins, sensing squares and the path to FILE.png."),
    format: str = typer.Option("text", "--format", help="text or json (one JSON object on stdout)."),
) -> None:
    """Plan a whole path offline with the region-limited cABC agent.

    Exit 0 when the goal was reached by a path clear of every zone, 1 when the agent gave up or
    a segment crosses a zone (nothing written), 2 on bad input."""
    from companion.planning.offline import PlanRequest, run_plan

    if format not in ("text", "json"):
        _fail(f"--format must be text or json, got {format!r}")
    try:
        req = PlanRequest(
            fences=_shipped(fences), start=start, goal=goal, weights=weights, profile=profile, region=region, bees=bees,
            iters=iters, max_steps=max_steps, margin=margin, distance=distance, seed=seed, out=out, alt=alt, plot=plot,
            sensing=sensing, shortcut=shortcut,
        )
        code = run_plan(req, fmt=format)
    except Exception as exc:  # noqa: BLE001 - user errors are typed; anything else is reported too
        from companion.errors import BeelineError

        if isinstance(exc, BeelineError):
            _fail(str(exc))
        raise
    raise typer.Exit(code)


# ------------------------------------------------------------------------------ fences
@fences_app.command("show")
def fences_show(
    file: str = typer.Argument(..., help="Fence, scenario or mission file."),
    plot: Optional[str] = typer.Option(None, help="Draw the zones to FILE.png."),
    margin: float = typer.Option(0.0, help="Margin drawn around exclusion zones, metres."),
) -> None:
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
        fs = load_fences(_shipped(file))
    except BeelineError as exc:
        _fail(str(exc))
    print(describe_fences(fs))
    if plot:
        from companion.plotting import plot_scenario

        plot_scenario(fs, plot, margin_m=margin)
        print(f"wrote {plot}")


def _origin_option(text: Optional[str]):
    """``--origin LAT,LON[,ALT]`` as a LocalFrame (None when not given); bad input exits 2."""
    import math

    from companion.geo.frames import LocalFrame

    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
        _fail(f"--origin: expected LAT,LON or LAT,LON,ALT (degrees, metres), got {text!r}")
    if not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180):
        _fail(f"--origin: {text!r} is not a valid LAT,LON")
    return LocalFrame(vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0)


def _is_local_scenario(path: str) -> bool:
    from companion.geo.formats import scenario as _scenario
    from companion.geo.formats._common import load_json, read_text

    text = read_text(path)
    if not text.lstrip().startswith("{"):
        return False
    return _scenario.looks_like_scenario(load_json(path, text, "JSON"))


@fences_app.command("convert")
def fences_convert(
    src: str = typer.Argument(..., help="Input fence, scenario or mission file."),
    dst: str = typer.Argument(..., help="Output: .geojson, .plan, .waypoints (a mission beside it goes to DST.mission.waypoints), .poly or .json (scenario)."),
    origin: Optional[str] = typer.Option(None, help="LAT,LON[,ALT]: place a local scenario on the Earth (replaces its own 'origin'); for a geographic file, the local frame's origin (the planned home written)."),
) -> None:
    """Convert a fence file to another format, keeping mission waypoints and their altitudes
    where the format can hold them; prints one line per kind of thing it drops."""
    from dataclasses import replace

    from companion.errors import BeelineError
    from companion.fileio import check_output_path
    from companion.geo.formats import load_fences, load_mission
    from companion.geo.formats.convert import convert, siblings, write

    frame = _origin_option(origin)
    try:
        for p in [dst, *siblings(dst)]:  # before reading: nothing is loaded for a path that cannot be written
            check_output_path(p, "output")
        path = _shipped(src)

        def load(origin):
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
        conv = convert(fs, dst)
        written = write(conv)
    except BeelineError as exc:
        _fail(str(exc))
    for line in conv.dropped + [f"note: {n}" for n in conv.notes]:
        print(line, file=sys.stderr)
    for w in written:
        print(f"wrote {w}")


@fences_app.command("upload")
def fences_upload(
    file: str = typer.Argument(..., help="Fence file to upload (any format `beeline fences show` reads)."),
    connect: str = typer.Option(..., help="MAVLink connection: udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,57600."),
    ready_timeout: float = typer.Option(20.0, help="Seconds to wait for the vehicle (heartbeat, position, home)."),
    signing_key: Optional[str] = typer.Option(None, help="MAVLink 2 signing key: 64 hex digits or a passphrase."),
) -> None:
    """Upload a fence file as the vehicle's geofence (fitted to its capacity when it has less room)."""
    from companion.flight.fence_cli import fences_upload_command

    raise typer.Exit(fences_upload_command(_shipped(file), connect, ready_timeout, signing_key))


@fences_app.command("download")
def fences_download(
    file: str = typer.Argument(..., help="File to write: .geojson, .plan, .waypoints, .poly or .json."),
    connect: str = typer.Option(..., help="MAVLink connection: udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,57600."),
    ready_timeout: float = typer.Option(20.0, help="Seconds to wait for the vehicle (heartbeat, position, home)."),
    signing_key: Optional[str] = typer.Option(None, help="MAVLink 2 signing key: 64 hex digits or a passphrase."),
) -> None:
    """Download the vehicle's geofence and write it to FILE (the vehicle's origin anchors it)."""
    from companion.flight.fence_cli import fences_download_command

    raise typer.Exit(fences_download_command(file, connect, ready_timeout, signing_key))


# ------------------------------------------------------------------------------ flight
@app.command()
def fly(
    connect: str = typer.Option(..., help="MAVLink connection: udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,57600."),
    fences: Optional[str] = typer.Option(None, help="Fence file (see `beeline fences show`)."),
    fences_from_vehicle: bool = typer.Option(False, help="Download the fences from the vehicle (mission protocol)."),
    goal: Optional[str] = typer.Option(None, help="Goal LAT,LON (degrees)."),
    goal_ne: Optional[str] = typer.Option(None, help="Goal N,E metres in the vehicle's local frame."),
    mission: Optional[str] = typer.Option(None, help="Waypoint mission file (.plan, .waypoints, GeoJSON)."),
    mission_from_vehicle: bool = typer.Option(False, help="Fly the vehicle's own mission, leg by leg."),
    alt: float = typer.Option(10.0, help="Flight altitude above home, metres."),
    then: str = typer.Option("land", help="At the end: land, rtl or hold."),
    profile: str = typer.Option("guided", help="Planner profile: guided (route-aware, the default), memory, safe or paper."),
    sensing: str = typer.Option("known", help="known: every fence is known before the flight; region: only those in the sensing square."),
    region: float = typer.Option(10.0, help="Sensing region side, metres."),
    bees: int = typer.Option(40, help="N."),
    iters: int = typer.Option(8, help="I."),
    max_steps: int = typer.Option(200, help="M per leg."),
    weights: str = typer.Option("1.0,0.2,0.03", help="w1,w2,w3."),
    distance: str = typer.Option("ray", help="ray or exact."),
    margin: float = typer.Option(2.0, help="Safety margin around every zone, metres."),
    seed: int = typer.Option(0, help="Planner seed."),
    log: Optional[str] = typer.Option(None, help="Flight log, JSON lines. An existing FILE is never replaced (exit 2) unless --overwrite-log."),
    overwrite_log: bool = typer.Option(False, help="Replace an existing --log FILE."),
    signing_key: Optional[str] = typer.Option(None, help="MAVLink 2 signing key: 64 hex digits or a passphrase."),
    quiet: bool = typer.Option(False, help="No live status line."),
    rate: float = typer.Option(10.0, help="Setpoint stream rate, Hz."),
    acceptance: float = typer.Option(1.0, help="Acceptance radius for a setpoint, metres."),
    on_link_loss: str = typer.Option("resume", help="When the vehicle's heartbeat returns after a loss: resume or abort."),
    link_loss_timeout: float = typer.Option(3.0, help="Seconds without a vehicle heartbeat before the link counts as lost."),
    setpoint_frame: str = typer.Option("auto", help="auto, local (SET_POSITION_TARGET_LOCAL_NED) or global (_GLOBAL_INT)."),
    sysid: Optional[int] = typer.Option(None, help="Our MAVLink system id (default: the vehicle's)."),
    upload_fences: bool = typer.Option(False, help="Upload the --fences file to the vehicle before flying."),
    stuck_retries: int = typer.Option(0, help="After a hold for no progress, try again this many times."),
    ready_timeout: float = typer.Option(20.0, help="Seconds to wait for the vehicle (heartbeat, position, home) before giving up."),
    time_scale: float = typer.Option(1.0, help="Vehicle seconds per wall second: the mock vehicle's --speedup (1 for a real vehicle)."),
    allow_no_fences: bool = typer.Option(False, help="Fly even when the fence source (e.g. --fences-from-vehicle) holds no zone."),
    target_system: Optional[int] = typer.Option(None, help="Fly only the autopilot with this MAVLink system id (default: the first heard, then only it)."),
    target_component: Optional[int] = typer.Option(None, help="... and this component id (default: the first autopilot component heard)."),
    signing_state: Optional[str] = typer.Option(None, help="File keeping the MAVLink 2 signing timestamps across restarts (replay protection); needs --signing-key."),
    show_route: bool = typer.Option(False, help="Upload the planned route as the vehicle's mission, for the ground station to draw (never flown in AUTO)."),
    tlog: Optional[str] = typer.Option(None, help="MAVLink telemetry log of all traffic (default with --log: beside it, FILE.tlog)."),
    dry_run: bool = typer.Option(False, help="Connect, get the fences and the goal or mission, plan the whole route from the vehicle's position, print it; never arm. Exit 0 if a safe route exists."),
    plot: Optional[str] = typer.Option(None, help="With --dry-run: draw the planned route over the fences to FILE.png."),
) -> None:
    """Fly a vehicle around its no-fly zones, streaming cABC setpoints (ArduPilot GUIDED / PX4 OFFBOARD)."""
    options = dict(locals())
    from companion.flight.commands import fly_command

    raise typer.Exit(fly_command(**options))


@app.command()
def demo(
    map: str = typer.Option("geofences/map1.json", help="Scenario to fly."),
    dialect: str = typer.Option("ardupilot", help="Mock vehicle dialect: ardupilot or px4."),
    # numbers are taken as text and parsed by the demo, so a bad value is one line, not click's box
    speedup: str = typer.Option("10", metavar="X", help="Simulated time runs this many times faster (0.1..100)."),
    out: Optional[str] = typer.Option(None, help="Picture of the flown track (default beeline-demo-MAP-DIALECT.png)."),
    log: Optional[str] = typer.Option(None, help="Flight log, JSON lines."),
    quiet: bool = typer.Option(False, help="No live status line."),
    seed: str = typer.Option("0", metavar="N", help="Planner seed (integer >= 0)."),
    alt: str = typer.Option("10", metavar="M", help="Flight altitude, metres."),
    loss: Optional[str] = typer.Option(None, metavar="P", help="Mock vehicle: drop each datagram (both ways) with probability P (0..1)."),
    latency: Optional[str] = typer.Option(None, metavar="MS", help="Mock vehicle: delay each datagram (both ways) by MS milliseconds."),
    outage: Optional[str] = typer.Option(None, metavar="START,DUR", help="Mock vehicle: link outage from START for DUR simulated seconds."),
    gps_glitch: Optional[str] = typer.Option(None, metavar="T", help="Mock vehicle: GPS glitch at simulated time T seconds."),
    then: str = typer.Option("land", help="At the goal: land, rtl (fly home around the zones, then land) or hold."),
) -> None:
    """Start the mock vehicle and the companion on loopback, fly a map, land, print a summary and what the
    companion did about the injected faults.

    Exit 0 only if the goal was reached with no fence breach counted by the vehicle; 2 on bad input."""
    from companion.flight.commands import demo_command

    raise typer.Exit(demo_command(map=_shipped(map), dialect=dialect, speedup=speedup, out=out, log=log, quiet=quiet,
                                  seed=seed, alt=alt, loss=loss, latency=latency, outage=outage, gps_glitch=gps_glitch,
                                  then=then))


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": []})
def sim(ctx: typer.Context) -> None:
    """The SITL-style mock vehicle (same as `python -m sim`; `beeline sim --help` lists its options)."""
    from sim.cli import main as sim_main

    raise typer.Exit(sim_main(list(ctx.args), prog="beeline sim"))


@app.command()
def plot(
    log: str = typer.Argument(..., help="Flight log written by `beeline fly --log` or `beeline demo --log`: the JSON lines or the MAVLink .tlog."),
    out: Optional[str] = typer.Option(None, help="PNG to write (default: LOG with .png; FILE.tlog.png for a .tlog)."),
) -> None:
    """Draw a flight log (JSON lines or .tlog): the flown track and the setpoints over the fences."""
    from companion.flight.commands import plot_command

    raise typer.Exit(plot_command(log, out))


# ------------------------------------------------------------------------------ research
@app.command()
def experiment(
    name: str = typer.Argument(..., help="table1 … table7 or inverse."),
    map: Optional[str] = typer.Option(None, help="Scenario (default: the paper's map for that table)."),
    runs: Optional[int] = typer.Option(None, help="Runs per row (default: the paper's 20, or K = 30)."),
    executor: str = typer.Option("process", help="inline, process (all cores) or dask."),
    scheduler: Optional[str] = typer.Option(None, help="Dask scheduler address tcp://HOST:PORT (default: a LocalCluster)."),
    workers: Optional[int] = typer.Option(None, help="Workers for the process pool or the LocalCluster."),
    seed: int = typer.Option(0, help="Root seed (SeedSequence)."),
    out: str = typer.Option("results", help="Output folder for Markdown, CSV and figures."),
    quick: bool = typer.Option(False, help="A small version (few runs) for a smoke test."),
) -> None:
    """Re-run one of the paper's experiments and print it beside the paper's numbers."""
    from companion.experiments.commands import experiment_command

    raise typer.Exit(experiment_command(name, map, runs, executor, scheduler, workers, seed, out, quick))


@app.command()
def bench(
    what: str = typer.Argument("all", help="all, step, path, experiments, suite, soak or fuzz."),
    quick: bool = typer.Option(False, help="Fewer repetitions (suite: 22 maps instead of 210)."),
    profile: Optional[str] = typer.Option(None, help="suite: only this profile (paper, safe, memory, guided; default all)."),
    sensing: Optional[str] = typer.Option(None, help="suite: only this sensing mode (region or known; default both)."),
    flights: Optional[str] = typer.Option(None, metavar="N", help="soak: randomized faulty loopback flights (default 10)."),
    packets: Optional[str] = typer.Option(None, metavar="N", help="fuzz: hostile datagrams per side (default 10000)."),
    seed: Optional[str] = typer.Option(None, metavar="S", help="soak/fuzz: root seed of the numpy SeedSequence (default 0)."),
    jobs: Optional[str] = typer.Option(None, metavar="J", help="soak: flights flown at once, one process each (default 1)."),
    target: Optional[str] = typer.Option(None, help="fuzz: sim (the mock vehicle), fly (a flying companion) or both (default)."),
    json_out: Optional[str] = typer.Option(None, "--json", metavar="FILE", help="soak/fuzz: write the full record here."),
    speedup: Optional[str] = typer.Option(None, metavar="X", help="soak/fuzz: the mock vehicle's speedup, 1..50 (default 10)."),
    timeout: Optional[str] = typer.Option(None, metavar="S", help="soak: hard wall-clock limit per flight, seconds (default 180)."),
    small_maps: bool = typer.Option(False, "--small-maps", help="soak: only small random maps (the CI smoke test)."),
    rate: Optional[str] = typer.Option(None, metavar="PPS", help="fuzz: at most this many datagrams per second (default 2000)."),
    ports: Optional[str] = typer.Option(None, metavar="K", help="fuzz: source ports the datagrams come from (default 32)."),
    max_time: Optional[str] = typer.Option(None, metavar="S", help="fuzz: wall-clock bound of the whole run, seconds (default 900)."),
) -> None:
    """Measure the planner: one step by N and obstacle count, whole paths, evaluations/s, experiment rows,
    the benchmark suite (success, safety, path ratio to the optimum, plan time per family). `soak` flies N
    randomized faulty loopback flights; `fuzz` sends hostile traffic at the mock vehicle and a flying companion.

    soak/fuzz exit 0 when nothing crashed, hung, hid a breach or changed target; 1 otherwise; 2 on bad input."""
    from companion.errors import BeelineError

    stress = {"--flights": flights, "--packets": packets, "--seed": seed, "--jobs": jobs, "--target": target,
              "--json": json_out, "--speedup": speedup, "--timeout": timeout, "--rate": rate, "--ports": ports,
              "--max-time": max_time, "--small-maps": small_maps or None}
    own = {"soak": ("--flights", "--seed", "--jobs", "--json", "--speedup", "--timeout", "--small-maps"),
           "fuzz": ("--packets", "--seed", "--target", "--json", "--speedup", "--rate", "--ports", "--max-time")}
    if what != "suite" and (profile is not None or sensing is not None):
        _fail("--profile and --sensing apply to `beeline bench suite` only")
    for opt, value in stress.items():
        if value is not None and opt not in own.get(what, ()):
            _fail(f"{opt} does not apply to `beeline bench {what}`")
    try:
        if what == "soak":
            from companion.bench import run_soak_bench

            code = run_soak_bench(_bench_int(flights, 10, "--flights", 1, 100_000), _bench_int(seed, 0, "--seed", 0, 2**63 - 1),
                                  _bench_int(jobs, 1, "--jobs", 1, 64), json_out, _bench_num(speedup, 10.0, "--speedup", 1, 50),
                                  _bench_num(timeout, 180.0, "--timeout", 1, 3600), small_maps=small_maps)
        elif what == "fuzz":
            from companion.bench import run_fuzz_bench

            if target is not None and target not in ("sim", "fly", "both"):
                _fail(f"--target must be sim, fly or both, got {target!r}")
            code = run_fuzz_bench(_bench_int(packets, 10_000, "--packets", 1, 10_000_000), _bench_int(seed, 0, "--seed", 0, 2**63 - 1),
                                  target or "both", json_out, _bench_num(rate, 2000.0, "--rate", 10, 100_000),
                                  _bench_int(ports, 32, "--ports", 1, 1024), _bench_num(speedup, 10.0, "--speedup", 1, 50),
                                  _bench_num(max_time, 900.0, "--max-time", 1, 86_400))
        else:
            from companion.bench import run_bench

            code = run_bench(what, quick=quick, profile=profile, sensing=sensing)
    except (BeelineError, ValueError) as exc:
        _fail(str(exc))
    raise typer.Exit(code)


def _bench_int(text: str | None, default: int, what: str, lo: int, hi: int) -> int:
    if text is None:
        return default
    try:
        v = int(str(text).strip())
    except ValueError:
        _fail(f"{what} must be an integer, got {text!r}")
    if not lo <= v <= hi:
        _fail(f"{what} must be {lo}..{hi}, got {v}")
    return v


def _bench_num(text: str | None, default: float, what: str, lo: float, hi: float) -> float:
    import math

    if text is None:
        return default
    try:
        v = float(str(text).strip())
    except ValueError:
        _fail(f"{what} must be a number, got {text!r}")
    if not (math.isfinite(v) and lo <= v <= hi):
        _fail(f"{what} must be {lo:g}..{hi:g}, got {text!r}")
    return v


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def main(argv: list[str] | None = None) -> None:
    """The ``beeline`` entry point: the typer app, with every way out made SPEC §8-shaped — a
    usage error (unknown option, a value of the wrong type) is one ``error:`` line and exit 2,
    not click's box; a BeelineError that escapes a command (also from inside an asyncio
    TaskGroup's ExceptionGroup) is its one-line message and its exit code."""
    try:  # typer >= 0.20 carries its own copy of click
        from typer._click import exceptions as cx
    except ImportError:  # pragma: no cover - older typer on the real click
        from click import exceptions as cx

    from companion.errors import BeelineError
    from companion.unwrap import first_error

    no_args_help = getattr(cx, "NoArgsIsHelpError", ())
    try:
        code = app(args=argv, standalone_mode=False)
    except no_args_help as exc:  # `beeline` / `beeline fences` alone: the help
        exc.show()
        code = exc.exit_code
    except cx.UsageError as exc:
        cmd = exc.ctx.command_path if exc.ctx is not None else "beeline"
        print(f"error: {_one_line(exc.format_message())} (see `{cmd} --help`)", file=sys.stderr)
        code = EXIT_BAD_INPUT
    except typer.Abort:
        code = 130
    except BaseException as exc:  # noqa: BLE001 - reduced to its one error below, or re-raised
        err = first_error(exc)
        if isinstance(err, KeyboardInterrupt):
            print("interrupted", file=sys.stderr)
            code = 130
        elif isinstance(err, BeelineError):
            print(f"error: {_one_line(str(err))}", file=sys.stderr)
            code = getattr(err, "exit_code", EXIT_BAD_INPUT)
        elif isinstance(exc, (SystemExit, typer.Exit)):
            raise
        elif err is not exc:
            raise err from exc
        else:
            raise
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
