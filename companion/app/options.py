"""Every option and argument of the ``beeline`` commands, declared once (typer ``Annotated``
aliases) and reused by the commands that share it; the defaults are companion/defaults.py's and
are given where the commands declare their parameters (``name: Alias = defaults.X``).

Options whose help differs between commands (``--margin`` offline inflates the zones for
planning, in flight it is the safety margin) are separate aliases, so each command's ``--help``
reads as it always has. Only typer and the standard library are imported: ``beeline --help``
stays fast.
"""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from companion import defaults

# ---------------------------------------------------------------- shared
Connect = Annotated[str, typer.Option(
    help="MAVLink connection: udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,57600.")]
FlyConnect = Annotated[Optional[str], typer.Option(
    help="MAVLink connection: udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,57600 "
         "(or --fleet FILE).")]
Fleet = Annotated[Optional[str], typer.Option(
    help="Fly several vehicles at once: a fleet file (JSON: each vehicle's connect and goal or mission; "
         "see docs/fleet.md). Replaces --connect and the goal options.")]
Separation = Annotated[float, typer.Option(
    help="Fleet: least horizontal distance between two vehicles, metres (a fleet file's separation_m wins).")]
SigningKey = Annotated[Optional[str], typer.Option(help="MAVLink 2 signing key: 64 hex digits or a passphrase.")]

# ---------------------------------------------------------------- plan
PlanFences = Annotated[str, typer.Argument(
    help="Fence/scenario file: scenario .json, .geojson, .plan, QGC WPL, legacy fence, .poly.")]
Start = Annotated[Optional[str], typer.Option(
    help="Start: X,Y metres (local frame) or LAT,LON (geographic files). Prefix ne: or ll: to force. "
         "Default: the file's start.")]
PlanGoal = Annotated[Optional[str], typer.Option(help="Goal, same forms as --start. Default: the file's goal.")]
PlanWeights = Annotated[str, typer.Option(help="w1,w2,w3 of Φ = w1·f1 + w2·f2 + w3·f3 (eq. 4).")]
PlanProfile = Annotated[str, typer.Option(
    help="guided (the default: safe + cost-to-go over the known obstacles), memory (safe + revisit penalty over "
         "remembered regions), safe (segments checked too) or paper (points checked only, eq. 6: the paper's method, "
         "for the reproduction). Whatever the profile, a path crossing a zone is never written to --out.")]
PlanSensing = Annotated[str, typer.Option(
    help="region: obstacles become known when they enter the sensing square (the paper); known: every fence known "
         "in advance.")]
Shortcut = Annotated[Optional[bool], typer.Option(
    "--shortcut/--no-shortcut",
    help="Remove needless turns from the finished path, keeping every segment clear of the inflated zones. Default: "
         "on for every profile but paper.")]
PlanRegion = Annotated[float, typer.Option(help="Side of the square sensing region R_k, metres.")]
PlanBees = Annotated[int, typer.Option(help="N, candidate positions per step.")]
PlanIters = Annotated[int, typer.Option(help="I, cABC iterations per step (0 = best random candidate).")]
PlanMaxSteps = Annotated[int, typer.Option(help="M, steps before giving up.")]
PlanMargin = Annotated[float, typer.Option(help="Safety margin inflating every zone, metres.")]
PlanDistance = Annotated[str, typer.Option(help="f2 distance: ray (the paper's four rays) or exact.")]
PlanSeed = Annotated[int, typer.Option(help="Seed of the numpy Generator.")]
PlanOut = Annotated[Optional[str], typer.Option(
    help="Write the path as a mission: FILE.plan, FILE.waypoints (its fences go to FILE.fence.waypoints) or "
         "FILE.geojson, with the zones and the operating area as the inclusion fence. Never written when a segment "
         "crosses a zone (exit 1).")]
PlanAlt = Annotated[Optional[float], typer.Option(
    help="Mission altitude above home for --out, metres. Default: the input mission's own altitudes, else "
         f"{defaults.MISSION_ALT_M:g}.")]
PlanPlot = Annotated[Optional[str], typer.Option(help="Draw obstacles, margins, sensing squares and the path to FILE.png.")]
Format = Annotated[str, typer.Option("--format", help="text or json (one JSON object on stdout).")]

# ---------------------------------------------------------------- fences
ShowFile = Annotated[str, typer.Argument(help="Fence, scenario or mission file.")]
ShowPlot = Annotated[Optional[str], typer.Option(help="Draw the zones to FILE.png.")]
ShowMargin = Annotated[float, typer.Option(help="Margin drawn around exclusion zones, metres.")]
ConvertSrc = Annotated[str, typer.Argument(help="Input fence, scenario or mission file.")]
ConvertDst = Annotated[str, typer.Argument(
    help="Output: .geojson, .plan, .waypoints (a mission beside it goes to DST.mission.waypoints), .poly or .json "
         "(scenario).")]
Origin = Annotated[Optional[str], typer.Option(
    help="LAT,LON[,ALT]: place a local scenario on the Earth (replaces its own 'origin'); for a geographic file, the "
         "local frame's origin (the planned home written).")]
UploadFile = Annotated[str, typer.Argument(help="Fence file to upload (any format `beeline fences show` reads).")]
DownloadFile = Annotated[str, typer.Argument(help="File to write: .geojson, .plan, .waypoints, .poly or .json.")]
FencesReadyTimeout = Annotated[float, typer.Option(help="Seconds to wait for the vehicle (heartbeat, position, home).")]

# ---------------------------------------------------------------- fly
FlyFences = Annotated[Optional[str], typer.Option(help="Fence file (see `beeline fences show`).")]
FencesFromVehicle = Annotated[bool, typer.Option(help="Download the fences from the vehicle (mission protocol).")]
FlyGoal = Annotated[Optional[str], typer.Option(help="Goal LAT,LON (degrees).")]
GoalNe = Annotated[Optional[str], typer.Option(help="Goal N,E metres in the vehicle's local frame.")]
Mission = Annotated[Optional[str], typer.Option(help="Waypoint mission file (.plan, .waypoints, GeoJSON).")]
MissionFromVehicle = Annotated[bool, typer.Option(help="Fly the vehicle's own mission, leg by leg.")]
FlyAlt = Annotated[float, typer.Option(help="Flight altitude above home, metres.")]
FlyThen = Annotated[str, typer.Option(help="At the end: land, rtl or hold.")]
FlyProfile = Annotated[str, typer.Option(
    help="Planner profile: guided (route-aware, the default), memory, safe or paper.")]
FlySensing = Annotated[str, typer.Option(
    help="known: every fence is known before the flight; region: only those in the sensing square; sensors: the "
         "fences known in advance plus what the vehicle's proximity sensors find (OBSTACLE_DISTANCE, "
         "DISTANCE_SENSOR; docs/usage.md, \"Sensors\").")]
FlyRegion = Annotated[float, typer.Option(help="Sensing region side, metres.")]
FlyBees = Annotated[int, typer.Option(help="N.")]
FlyIters = Annotated[int, typer.Option(help="I.")]
FlyMaxSteps = Annotated[int, typer.Option(help="M per leg.")]
FlyWeights = Annotated[str, typer.Option(help="w1,w2,w3.")]
FlyDistance = Annotated[str, typer.Option(help="ray or exact.")]
FlyMargin = Annotated[float, typer.Option(help="Safety margin around every zone, metres.")]
FlySeed = Annotated[int, typer.Option(help="Planner seed.")]
FlyLog = Annotated[Optional[str], typer.Option(
    help="Flight log, JSON lines. An existing FILE is never replaced (exit 2) unless --overwrite-log.")]
OverwriteLog = Annotated[bool, typer.Option(help="Replace an existing --log FILE.")]
Quiet = Annotated[bool, typer.Option(help="No live status line.")]
Rate = Annotated[float, typer.Option(help="Setpoint stream rate, Hz.")]
FlySpeed = Annotated[Optional[float], typer.Option(
    "--speed", metavar="M/S", help="Cruise speed, m/s (0.5..30; default: the vehicle's cruise setting WPNAV_SPEED / MPC_XY_CRUISE, capped by its limit). "
    "Slower near zones and in turns.")]
StepByStep = Annotated[bool, typer.Option(
    help="Stop at every planning step (the flight before continuous flight; for comparison).")]
Acceptance = Annotated[float, typer.Option(help="Acceptance radius for a setpoint, metres.")]
Standoff = Annotated[Optional[float], typer.Option(
    "--standoff", metavar="M", help="Keep this many metres more than --margin from every zone, for the autopilot's own "
    "position hold (0..10; default: PX4 0.6, ArduPilot 0; docs/usage.md).")]
OnLinkLoss = Annotated[str, typer.Option(help="When the vehicle's heartbeat returns after a loss: resume or abort.")]
LinkLossTimeout = Annotated[float, typer.Option(
    help="Seconds without a vehicle heartbeat before the link counts as lost.")]
SetpointFrame = Annotated[str, typer.Option(help="auto, local (SET_POSITION_TARGET_LOCAL_NED) or global (_GLOBAL_INT).")]
Sysid = Annotated[Optional[int], typer.Option(help="Our MAVLink system id (default: the vehicle's).")]
UploadFences = Annotated[bool, typer.Option(help="Upload the --fences file to the vehicle before flying.")]
FenceStorage = Annotated[Optional[int], typer.Option(
    metavar="BYTES", help="ArduPilot's fence storage when not SITL copter's 560 B (it then holds BYTES / 8 items): "
    "a refused fence is fitted into 4 B + 2 B per polygon + 8 B per vertex + 13 B per circle. PX4 counts items only.")]
StuckRetries = Annotated[int, typer.Option(help="After a hold for no progress, try again this many times.")]
FlyReadyTimeout = Annotated[float, typer.Option(
    help="Seconds to wait for the vehicle (heartbeat, position, home) before giving up.")]
TimeScale = Annotated[float, typer.Option(
    help="Vehicle seconds per wall second: the mock vehicle's --speedup (1 for a real vehicle).")]
AllowNoFences = Annotated[bool, typer.Option(
    help="Fly even when the fence source (e.g. --fences-from-vehicle) holds no zone.")]
TargetSystem = Annotated[Optional[int], typer.Option(
    help="Fly only the autopilot with this MAVLink system id (default: the first heard, then only it).")]
TargetComponent = Annotated[Optional[int], typer.Option(
    help="... and this component id (default: the first autopilot component heard).")]
SigningState = Annotated[Optional[str], typer.Option(
    help="File keeping the MAVLink 2 signing timestamps across restarts (replay protection); needs --signing-key.")]
ShowRoute = Annotated[bool, typer.Option(
    help="Upload the planned route as the vehicle's mission, for the ground station to draw (never flown in AUTO).")]
Tlog = Annotated[Optional[str], typer.Option(
    help="MAVLink telemetry log of all traffic (default with --log: beside it, FILE.tlog).")]
DryRun = Annotated[bool, typer.Option(
    help="Connect, get the fences and the goal or mission, plan the whole route from the vehicle's position, print "
         "it; never arm. Exit 0 if a safe route exists.")]
DryRunPlot = Annotated[Optional[str], typer.Option(help="With --dry-run: draw the planned route over the fences to FILE.png.")]

# ---------------------------------------------------------------- demo (numbers as text: a bad value is one line)
DemoMap = Annotated[str, typer.Option(help="Scenario to fly.")]
Dialect = Annotated[str, typer.Option(help="Mock vehicle dialect: ardupilot or px4.")]
DemoSpeedup = Annotated[str, typer.Option(metavar="X", help="Simulated time runs this many times faster (0.1..100).")]
DemoOut = Annotated[Optional[str], typer.Option(
    help="Picture of the flown track (default beeline-demo-MAP-DIALECT.png).")]
DemoLog = Annotated[Optional[str], typer.Option(help="Flight log, JSON lines.")]
DemoSeed = Annotated[str, typer.Option(metavar="N", help="Planner seed (integer >= 0).")]
DemoRate = Annotated[Optional[str], typer.Option(
    metavar="HZ", help="Setpoint stream rate, Hz (2..50; default 10; one-vehicle maps).")]
DemoSpeed = Annotated[Optional[str], typer.Option(
    "--speed", metavar="M/S", help="Cruise speed, m/s (0.5..30; default: the mock's own 5 m/s; one-vehicle maps).")]
DemoAlt = Annotated[str, typer.Option(metavar="M", help="Flight altitude, metres.")]
Loss = Annotated[Optional[str], typer.Option(
    metavar="P", help="Mock vehicle: drop each datagram (both ways) with probability P (0..1).")]
Latency = Annotated[Optional[str], typer.Option(
    metavar="MS", help="Mock vehicle: delay each datagram (both ways) by MS milliseconds.")]
Outage = Annotated[Optional[str], typer.Option(
    metavar="START,DUR", help="Mock vehicle: link outage from START for DUR simulated seconds.")]
GpsGlitch = Annotated[Optional[str], typer.Option(metavar="T", help="Mock vehicle: GPS glitch at simulated time T seconds.")]
Wind = Annotated[Optional[str], typer.Option(
    metavar="SPEED,FROM_DEG[,GUST]",
    help="Mock vehicle: wind of SPEED m/s from FROM_DEG degrees true, gusts GUST m/s (1 sigma); e.g. 8,90.")]
DemoSensing = Annotated[Optional[str], typer.Option(
    help="known, region or sensors (see `beeline fly --help`). Default: sensors when the map has 'unmapped' "
         "obstacles (the mock vehicle senses them), else known.")]
DemoThen = Annotated[str, typer.Option(help="At the goal: land, rtl (fly home around the zones, then land) or hold.")]

# ---------------------------------------------------------------- plot
PlotLog = Annotated[str, typer.Argument(
    help="Flight log written by `beeline fly --log` or `beeline demo --log`: the JSON lines or the MAVLink .tlog.")]
PlotOut = Annotated[Optional[str], typer.Option(
    help="PNG to write (default: LOG with .png; FILE.tlog.png for a .tlog).")]

# ---------------------------------------------------------------- experiment
ExperimentName = Annotated[str, typer.Argument(help="table1 … table7 or inverse.")]
ExperimentMap = Annotated[Optional[str], typer.Option(help="Scenario (default: the paper's map for that table).")]
Runs = Annotated[Optional[int], typer.Option(help="Runs per row (default: the paper's 20, or K = 30).")]
Executor = Annotated[str, typer.Option(help="inline, process (all cores) or dask.")]
Scheduler = Annotated[Optional[str], typer.Option(
    help="Dask scheduler address tcp://HOST:PORT (default: a LocalCluster).")]
Workers = Annotated[Optional[int], typer.Option(help="Workers for the process pool or the LocalCluster.")]
ExperimentSeed = Annotated[int, typer.Option(help="Root seed (SeedSequence).")]
ExperimentOut = Annotated[str, typer.Option(help="Output folder for Markdown, CSV and figures.")]
Quick = Annotated[bool, typer.Option(help="A small version (few runs) for a smoke test.")]

# ---------------------------------------------------------------- bench (numbers as text, checked by the command)
BenchWhat = Annotated[str, typer.Argument(
    help="all, step, path, experiments, suite, flight, sensed, soak, fuzz, fleet, fleet-scale, known, scale or cruise.")]
BenchQuick = Annotated[bool, typer.Option(help="Fewer repetitions (suite: 22 maps instead of 210).")]
BenchProfile = Annotated[Optional[str], typer.Option(
    help="suite: only this profile (paper, safe, memory, guided; default all).")]
BenchSensing = Annotated[Optional[str], typer.Option(
    help="suite: only this sensing mode (region or known; default both).")]
Flights = Annotated[Optional[str], typer.Option(
    metavar="N", help=f"soak: randomized faulty loopback flights (default {defaults.SOAK_FLIGHTS}).")]
Packets = Annotated[Optional[str], typer.Option(
    metavar="N", help=f"fuzz: hostile datagrams per side (default {defaults.FUZZ_PACKETS}).")]
BenchSeed = Annotated[Optional[str], typer.Option(
    metavar="S", help=f"soak/fuzz/sensed: root seed of the numpy SeedSequence (default {defaults.SEED}).")]
Jobs = Annotated[Optional[str], typer.Option(
    metavar="J", help=f"soak/sensed: flights flown at once, one process each (default {defaults.SOAK_JOBS}).")]
BenchVehicles = Annotated[Optional[str], typer.Option(
    metavar="N,N,...", help="bench fleet-scale: fleet sizes to fly (default 2,5,10,20).")]
Maps = Annotated[Optional[str], typer.Option(
    metavar="N", help="sensed: fly a sample of N of the 210 suite maps, spread over the families (default 21; 210 = all); "
         "known: plan N of them (default 41).")]
Target = Annotated[Optional[str], typer.Option(
    help=f"fuzz: sim (the mock vehicle), fly (a flying companion) or {defaults.FUZZ_TARGET} (default).")]
JsonOut = Annotated[Optional[str], typer.Option("--json", metavar="FILE",
                                                 help="soak/fuzz/sensed/fleet/known/scale/cruise: write the full record here.")]
BenchSpeedup = Annotated[Optional[str], typer.Option(
    metavar="X", help=f"soak/fuzz: the mock vehicle's speedup, 1..50 (default {defaults.SPEEDUP:g}; sensed: 5..50, "
                      "default 5).")]
Timeout = Annotated[Optional[str], typer.Option(
    metavar="S", help=f"soak: hard wall-clock limit per flight, seconds (default {defaults.SOAK_TIMEOUT_S:g}).")]
SmallMaps = Annotated[bool, typer.Option("--small-maps", help="soak: only small random maps (the CI smoke test).")]
BenchRate = Annotated[Optional[str], typer.Option(
    metavar="PPS", help=f"fuzz: at most this many datagrams per second (default {defaults.FUZZ_RATE_PPS:g}).")]
Ports = Annotated[Optional[str], typer.Option(
    metavar="K", help=f"fuzz: source ports the datagrams come from (default {defaults.FUZZ_PORTS}).")]
MaxTime = Annotated[Optional[str], typer.Option(
    metavar="S", help=f"fuzz: wall-clock bound of the whole run, seconds (default {defaults.FUZZ_MAX_TIME_S:g}).")]
