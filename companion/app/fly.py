"""``beeline fly``: check every option before anything connects, build the flight's configs from
them (companion/app/configs.py), fly with :func:`companion.flight.commands.fly_async`, print the
summary and return the exit code (0 = every leg reached; with ``--dry-run``, 0 = a safe route
exists: nothing is armed).

Bad input: exit 2 and one line naming the option (companion/flight/fly_input.py has the ranges).
``--log FILE`` never replaces an existing FILE unless ``--overwrite-log``.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from companion import defaults
from companion.app import options as o
from companion.exits import EXIT_BAD_INPUT, EXIT_INTERRUPTED

if TYPE_CHECKING:
    from typing import TextIO

    from companion.flight.commands import DryRunResult, FlyOptions
    from companion.flight.mission import MissionResult

INTERRUPTED = "interrupted: the vehicle was told to hold"


def parse_pair(text: str | None, what: str) -> tuple[float, float] | None:
    """"a,b" → (a, b); raises BeelineError naming the option."""
    import math

    from companion.errors import BeelineError

    if text is None:
        return None
    parts = str(text).replace(" ", "").split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise BeelineError(f"{what}: expected two numbers 'A,B', got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise BeelineError(f"{what}: numbers must be finite, got {text!r}")
    return a, b


def fly(
    connect: o.FlyConnect = None,
    fences: o.FlyFences = None,
    fences_from_vehicle: o.FencesFromVehicle = False,
    goal: o.FlyGoal = None,
    goal_ne: o.GoalNe = None,
    mission: o.Mission = None,
    mission_from_vehicle: o.MissionFromVehicle = False,
    alt: o.FlyAlt = defaults.ALT_M,
    then: o.FlyThen = defaults.THEN,
    profile: o.FlyProfile = defaults.PROFILE,
    sensing: o.FlySensing = defaults.FLIGHT_SENSING,
    region: o.FlyRegion = defaults.REGION_M,
    bees: o.FlyBees = defaults.BEES,
    iters: o.FlyIters = defaults.ITERS,
    max_steps: o.FlyMaxSteps = defaults.MAX_STEPS,
    weights: o.FlyWeights = defaults.WEIGHTS_TEXT,
    distance: o.FlyDistance = defaults.DISTANCE,
    margin: o.FlyMargin = defaults.FLIGHT_MARGIN_M,
    seed: o.FlySeed = defaults.SEED,
    log: o.FlyLog = None,
    overwrite_log: o.OverwriteLog = False,
    signing_key: o.SigningKey = None,
    quiet: o.Quiet = False,
    rate: o.Rate = defaults.RATE_HZ,
    speed: o.FlySpeed = None,
    step_by_step: o.StepByStep = False,
    acceptance: o.Acceptance = defaults.ACCEPTANCE_M,
    standoff: o.Standoff = None,
    on_link_loss: o.OnLinkLoss = defaults.ON_LINK_LOSS,
    link_loss_timeout: o.LinkLossTimeout = defaults.LINK_LOSS_TIMEOUT_S,
    setpoint_frame: o.SetpointFrame = defaults.SETPOINT_FRAME,
    sysid: o.Sysid = None,
    upload_fences: o.UploadFences = False,
    fence_storage: o.FenceStorage = None,
    stuck_retries: o.StuckRetries = defaults.STUCK_RETRIES,
    ready_timeout: o.FlyReadyTimeout = defaults.READY_TIMEOUT_S,
    time_scale: o.TimeScale = defaults.TIME_SCALE,
    allow_no_fences: o.AllowNoFences = False,
    target_system: o.TargetSystem = None,
    target_component: o.TargetComponent = None,
    signing_state: o.SigningState = None,
    show_route: o.ShowRoute = False,
    tlog: o.Tlog = None,
    dry_run: o.DryRun = False,
    plot: o.DryRunPlot = None,
    fleet: o.Fleet = None,
    separation: o.Separation = defaults.SEPARATION_M,
) -> int:
    """Fly a vehicle around its no-fly zones, streaming cABC setpoints (ArduPilot GUIDED / PX4 OFFBOARD)."""
    import os

    from companion.app.configs import flight_planner_config, flight_sensing, mission_config
    from companion.errors import BeelineError
    from companion.fileio import check_output_path
    from companion.flight import fly_input
    from companion.flight.commands import FlyOptions
    from companion.flight.flightlog import check_log_path
    from companion.flight.tlog import tlog_path_for
    from companion.mavlink.link import signing_key_from_text

    fleet_file = None
    try:
        given = [x for x in (goal, goal_ne, mission) if x is not None] + ([1] if mission_from_vehicle else [])
        if fleet is not None:
            from companion.fleet.fleet_file import load_fleet_file

            if connect is not None or given:
                raise BeelineError("--fleet FILE gives every vehicle its connect and goal: not with --connect, --goal, "
                                   "--goal-ne, --mission or --mission-from-vehicle")
            for name, bad in (("--speed", speed is not None), ("--step-by-step", step_by_step), ("--dry-run", dry_run), ("--show-route", show_route), ("--tlog", tlog is not None),
                              ("--signing-state", signing_state is not None), ("--target-system", target_system is not None)):
                if bad:
                    raise BeelineError(f"{name} is for one vehicle: not with --fleet")
            fly_input.check_range(separation, "--separation", 0.5, 1000.0, unit="m")
            fleet_file = load_fleet_file(fleet)
            connect = fleet_file.vehicles[0].connect
        elif connect is None:
            raise BeelineError("give --connect URL (the vehicle's MAVLink link), or --fleet FILE for several vehicles")
        if len(given) > 1:
            raise BeelineError("give only one of --goal, --goal-ne, --mission, --mission-from-vehicle")
        if fences is not None and fences_from_vehicle:
            raise BeelineError("give --fences FILE or --fences-from-vehicle, not both")
        if setpoint_frame not in ("auto", "local", "global"):
            raise BeelineError(f"--setpoint-frame must be auto, local or global, got {setpoint_frame!r}")
        fly_input.check_connect(connect)
        fly_input.check_numbers(alt=alt, rate=rate, acceptance=acceptance, margin=margin,
                                link_loss_timeout=link_loss_timeout, ready_timeout=ready_timeout,
                                time_scale=time_scale, stuck_retries=stuck_retries, sysid=sysid, seed=seed)
        fly_input.check_speed(speed, sensing, step_by_step)
        if standoff is not None:
            fly_input.check_range(standoff, "--standoff", 0.0, 10.0, lo_inclusive=True, unit="m")
        fly_input.check_fence_storage(fence_storage)
        goal_ll, goal_local = parse_pair(goal, "--goal"), parse_pair(goal_ne, "--goal-ne")
        fly_input.check_goal_latlon(goal_ll)
        fly_input.check_goal_ne(goal_local)
        if log is not None:
            check_log_path(log, overwrite=overwrite_log)
        if show_route and mission_from_vehicle:
            raise BeelineError("--show-route replaces the vehicle's mission: not with --mission-from-vehicle")
        tlog_file = tlog if tlog is not None else (None if log is None else str(tlog_path_for(log)))
        if tlog_file is not None:
            if log is not None and os.path.abspath(tlog_file) == os.path.abspath(log):
                raise BeelineError(f"--tlog {tlog_file}: the same file as --log")
            check_log_path(tlog_file, overwrite=overwrite_log, option="--tlog")
        planner_sensing, sensing_fields = flight_sensing(sensing)
        planner = flight_planner_config(profile=profile, bees=bees, iters=iters, max_steps=max_steps, region_m=region,
                                        weights=weights, distance=distance, margin_m=margin, sensing=planner_sensing)
        opts = FlyOptions(
            connect=connect, fences=fences, fences_from_vehicle=fences_from_vehicle, goal=goal_ll, goal_ne=goal_local,
            mission=mission, mission_from_vehicle=mission_from_vehicle, log_path=log,
            mission_cfg=mission_config(alt_m=alt, rate_hz=rate, acceptance_m=acceptance, then=then, planner=planner,
                                       seed=seed, link_loss_s=link_loss_timeout, on_link_loss=on_link_loss,
                                       stuck_retries=stuck_retries, status=not quiet, time_scale=time_scale,
                                       speed_mps=speed, step_by_step=step_by_step, standoff_m=standoff,
                                       **sensing_fields),
            signing_key=None if signing_key is None else signing_key_from_text(signing_key),
            setpoint_frame=setpoint_frame, sysid=sysid, upload_fences=upload_fences, fence_storage_b=fence_storage,
            ready_timeout_s=ready_timeout,
            allow_no_fences=allow_no_fences, target_system=target_system, target_component=target_component,
            signing_state=signing_state, tlog_path=tlog_file, show_route=show_route, dry_run=dry_run,
        )
        for name, v in (("--target-system", target_system), ("--target-component", target_component)):
            if v is not None and not 1 <= v <= 255:
                raise BeelineError(f"{name} must be 1..255, got {v}")
        if signing_state is not None:
            if signing_key is None:
                raise BeelineError("--signing-state needs --signing-key")
            check_output_path(signing_state, "--signing-state")
        if plot is not None:
            if not dry_run:
                raise BeelineError("--plot applies to --dry-run only (`beeline plot LOG` draws a flight)")
            if not plot.lower().endswith(".png"):
                raise BeelineError(f"--plot {plot}: use a .png file")
            check_output_path(plot, "--plot")
        fly_input.check_files(fences, mission)  # last: reading a file is the slowest check
        for path in (log, tlog_file):
            if path is not None and overwrite_log and os.path.lexists(path):
                os.unlink(path)  # asked for: the flight log opens (exclusively) right after this
    except (BeelineError, ValueError, OSError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if fleet_file is not None:
        from companion.app.fly_fleet import run_fleet

        return run_fleet(opts, fleet_file, separation)
    return run_flight(opts, plot)


def run_flight(opts: FlyOptions, plot: str | None = None) -> int:
    """Fly ``opts`` (checked), print what happened and return the exit code; Ctrl-C tells the
    vehicle to hold and returns 130 after the summary of what was flown."""
    from companion.app.summary import print_summary
    from companion.errors import BeelineError
    from companion.flight.commands import DryRunResult
    from companion.unwrap import first_error

    running: dict = {}
    try:
        code, result = _run(opts, running)
    except BaseExceptionGroup as group:  # a TaskGroup's failure: report its one error, not the group
        err = first_error(group)
        if isinstance(err, KeyboardInterrupt):
            print(INTERRUPTED, file=sys.stderr)
            return EXIT_INTERRUPTED
        if not isinstance(err, (BeelineError, ValueError)):
            raise err from group
        print(f"error: {' '.join(str(err).split())}", file=sys.stderr)
        return getattr(err, "exit_code", EXIT_BAD_INPUT)
    if isinstance(result, DryRunResult):
        print_dry_run(result, plot)
        if code:
            print(f"error: {result.reason}", file=sys.stderr)
        return code
    if result is not None:
        if result.error is not None and code != EXIT_INTERRUPTED:
            print(f"error: {result.reason}", file=sys.stderr)
        print_summary(result)
    return code


def _run(opts: FlyOptions, running: dict) -> tuple[int, MissionResult | None]:
    import asyncio

    from companion.errors import BeelineError
    from companion.flight.commands import fly_async
    from companion.mavlink.errors import LinkError

    try:
        result = asyncio.run(fly_async(opts, running=running))
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        runner = running.get("runner")
        return EXIT_INTERRUPTED, (runner.result if runner is not None else None)
    except (LinkError, BeelineError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = getattr(exc, "exit_code", EXIT_BAD_INPUT)
        return code, None
    return result.exit_code, result


def print_dry_run(result: DryRunResult, plot: str | None = None, file: TextIO | None = None) -> None:
    """``fly --dry-run``'s output: one line per route point (N, E metres and LAT, LON) and the
    verdict; with ``plot`` the route over the fences (margins drawn) to a PNG."""
    import numpy as np

    out = file or sys.stdout
    frame = result.frame
    route = np.asarray(result.route_ne, dtype=float).reshape(-1, 2)
    print(f"{result.reason} (from the vehicle's position through {result.legs} leg(s); nothing armed)", file=out)
    if len(route) and frame is not None:
        lat, lon = frame.to_geodetic(route)  # type: ignore[attr-defined]
    else:
        lat = lon = [float("nan")] * len(route)
    for i, (p, la, lo) in enumerate(zip(route, lat, lon)):
        print(f"  {i:3d}  N {p[0]:8.2f}  E {p[1]:8.2f}   {float(la):.7f}, {float(lo):.7f}", file=out)
    if plot and result.fences is not None:
        from companion.plotting import plot_scenario

        plot_scenario(result.fences, plot, margin_m=result.margin_m, path=route,
                      title=f"beeline fly --dry-run: {result.reason}")
        print(f"wrote {plot}", file=out)
