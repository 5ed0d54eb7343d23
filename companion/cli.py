"""The ``beeline`` command line (typer): plan, fences, fly, demo, sim, plot, experiment, bench.

Only wiring lives here. Heavy modules are imported inside the commands that need them
(matplotlib only to draw, pymavlink only to fly), so ``beeline --help`` and ``beeline plan``
start quickly. Bad input exits 2 with a one-line message on stderr (SPEC §8).
"""

from __future__ import annotations

import sys
from typing import Optional

import typer

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Fly a drone around no-fly zones with the region-limited cABC planner (Sinkevych et al., ACPS 2024).",
)
fences_app = typer.Typer(no_args_is_help=True, help="Inspect and convert fence files.")
app.add_typer(fences_app, name="fences")

EXIT_BAD_INPUT = 2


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
    profile: str = typer.Option("paper", help="paper (points checked, eq. 6), safe (segments checked too), memory (safe + revisit penalty over remembered regions) or guided (safe + cost-to-go over the known obstacles)."),
    sensing: str = typer.Option("region", help="region: obstacles become known when they enter the sensing square (the paper); known: every fence known in advance."),
    shortcut: Optional[bool] = typer.Option(None, "--shortcut/--no-shortcut", help="Remove needless turns from the finished path, keeping every segment clear of the inflated zones. Default: on for every profile but paper."),
    region: float = typer.Option(10.0, help="Side of the square sensing region R_k, metres."),
    bees: int = typer.Option(40, help="N, candidate positions per step."),
    iters: int = typer.Option(8, help="I, cABC iterations per step (0 = best random candidate)."),
    max_steps: int = typer.Option(200, help="M, steps before giving up."),
    margin: float = typer.Option(0.0, help="Safety margin inflating every zone, metres."),
    distance: str = typer.Option("ray", help="f2 distance: ray (the paper's four rays) or exact."),
    seed: int = typer.Option(0, help="Seed of the numpy Generator."),
    out: Optional[str] = typer.Option(None, help="Write the path as a mission: FILE.plan, FILE.waypoints or FILE.geojson."),
    alt: float = typer.Option(10.0, help="Mission altitude above home for --out, metres."),
    plot: Optional[str] = typer.Option(None, help="Draw obstacles, margins, sensing squares and the path to FILE.png."),
    format: str = typer.Option("text", "--format", help="text or json (one JSON object on stdout)."),
) -> None:
    """Plan a whole path offline with the region-limited cABC agent.

    Exit 0 when the goal was reached, 1 when the agent gave up, 2 on bad input."""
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
    from companion.geo.describe import describe_fences
    from companion.geo.formats import load_fences

    try:
        fs = load_fences(_shipped(file))
    except BeelineError as exc:
        _fail(str(exc))
    print(describe_fences(fs))
    if plot:
        from companion.plotting import plot_scenario

        plot_scenario(fs, plot, margin_m=margin)
        print(f"wrote {plot}")


@fences_app.command("convert")
def fences_convert(
    src: str = typer.Argument(..., help="Input fence file."),
    dst: str = typer.Argument(..., help="Output: .geojson, .plan, .waypoints, .poly or .json (scenario)."),
) -> None:
    """Convert a fence file to another format (geographic formats need an origin)."""
    from companion.errors import BeelineError
    from companion.geo.formats import load_fences, save_fences

    try:
        save_fences(load_fences(_shipped(src)), dst)
    except BeelineError as exc:
        _fail(str(exc))
    print(f"wrote {dst}")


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
    log: Optional[str] = typer.Option(None, help="Flight log, JSON lines."),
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
) -> None:
    """Fly a vehicle around its no-fly zones, streaming cABC setpoints (ArduPilot GUIDED / PX4 OFFBOARD)."""
    options = dict(locals())
    from companion.flight.commands import fly_command

    raise typer.Exit(fly_command(**options))


@app.command()
def demo(
    map: str = typer.Option("geofences/map1.json", help="Scenario to fly."),
    dialect: str = typer.Option("ardupilot", help="Mock vehicle dialect: ardupilot or px4."),
    speedup: float = typer.Option(10.0, help="Simulated time runs this many times faster."),
    out: Optional[str] = typer.Option(None, help="Picture of the flown track (default beeline-demo-MAP-DIALECT.png)."),
    log: Optional[str] = typer.Option(None, help="Flight log, JSON lines."),
    quiet: bool = typer.Option(False, help="No live status line."),
    seed: int = typer.Option(0, help="Planner seed."),
    alt: float = typer.Option(10.0, help="Flight altitude, metres."),
) -> None:
    """Start the mock vehicle and the companion on loopback, fly a map, land, print a summary.

    Exit 0 only if the goal was reached with no fence breach counted by the vehicle."""
    from companion.flight.commands import demo_command

    raise typer.Exit(demo_command(map=_shipped(map), dialect=dialect, speedup=speedup, out=out, log=log, quiet=quiet, seed=seed, alt=alt))


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": []})
def sim(ctx: typer.Context) -> None:
    """The SITL-style mock vehicle (same as `python -m sim`; `beeline sim --help` lists its options)."""
    from sim.cli import main as sim_main

    raise typer.Exit(sim_main(list(ctx.args), prog="beeline sim"))


@app.command()
def plot(
    log: str = typer.Argument(..., help="Flight log written by `beeline fly --log` or `beeline demo --log`."),
    out: Optional[str] = typer.Option(None, help="PNG to write (default: LOG with .png)."),
) -> None:
    """Draw a flight log: the flown track over the fences."""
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
    what: str = typer.Argument("all", help="all, step, path, experiments or suite."),
    quick: bool = typer.Option(False, help="Fewer repetitions (suite: 22 maps instead of 210)."),
    profile: Optional[str] = typer.Option(None, help="suite: only this profile (paper, safe, memory, guided; default all)."),
    sensing: Optional[str] = typer.Option(None, help="suite: only this sensing mode (region or known; default both)."),
) -> None:
    """Measure the planner: one step by N and obstacle count, whole paths, evaluations/s, experiment rows,
    the benchmark suite (success, safety, path ratio to the optimum, plan time per family)."""
    from companion.bench import run_bench
    from companion.errors import BeelineError

    if what != "suite" and (profile is not None or sensing is not None):
        _fail("--profile and --sensing apply to `beeline bench suite` only")
    try:
        code = run_bench(what, quick=quick, profile=profile, sensing=sensing)
    except BeelineError as exc:
        _fail(str(exc))
    raise typer.Exit(code)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
