"""One flight, as a library: :class:`FlyOptions` and :func:`fly_async`, the async core of
``beeline fly`` (the command, its options and its output are companion/app/fly.py): open the link, wait for the vehicle, choose
the local origin (EKF origin from GPS_GLOBAL_ORIGIN, else HOME_POSITION — logged), get the
fences (file or the vehicle's fence download) and the legs (a goal, a mission file or the
vehicle's mission), and fly them with :class:`MissionRunner`. With a log it also writes the
MAVLink ``.tlog`` of all traffic beside it (:mod:`companion.flight.tlog`); ``show_route`` uploads
the planned route as the vehicle's mission for the ground station to draw (never flown in AUTO,
:mod:`companion.flight.gcs`).
"""

from __future__ import annotations

import contextlib
import logging
import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion import defaults
from companion.errors import BeelineError
from companion.flight import transfer
from companion.flight.errors import FenceError, FlightError
from companion.flight.flightlog import FlightLog
from companion.flight.gcs import GcsReporter
from companion.flight.mission import MissionConfig, MissionResult, MissionRunner
from companion.flight.planner_worker import PlannerPool
from companion.flight.standoff import standoff_for
from companion.flight.vehicle import Vehicle
from companion.flight.world_feed import WorldFeed
from companion.geo.autopilot_frames import Model, frame_mismatch_m
from companion.geo.fences import FenceSet
from companion.geo.frames import LocalFrame
from companion.mavlink.errors import LinkError
from companion.mavlink.link import LinkConfig, open_link

log = logging.getLogger(__name__)
#: A frame mismatch (m) worth a line in the log: half the tracking budget.
FRAME_MISMATCH_WARN_M = 0.25

#: The shortest wait for a COMMAND_ACK, wall seconds, whatever the time scale (issue 9).
COMMAND_TIMEOUT_MIN_S = 0.5

#: Mission commands flown as waypoints when a mission is downloaded from the vehicle.
NAV_WAYPOINT_COMMANDS = frozenset({mav2.MAV_CMD_NAV_WAYPOINT, mav2.MAV_CMD_NAV_SPLINE_WAYPOINT,
                                   mav2.MAV_CMD_NAV_LOITER_UNLIM, mav2.MAV_CMD_NAV_LOITER_TIME,
                                   mav2.MAV_CMD_NAV_LOITER_TURNS})


@dataclass(frozen=True)
class FlyOptions:
    """One flight: the vehicle, the fences, the legs and how to fly them — what ``beeline fly``
    (companion/app/fly.py) and ``companion.fly`` build from their options (see ``docs/usage.md``)."""

    connect: str
    fences: str | None = None
    fences_from_vehicle: bool = False
    goal: tuple[float, float] | None = None          # lat, lon (deg)
    goal_ne: tuple[float, float] | None = None       # north, east (m) in the vehicle's local frame
    mission: str | None = None
    mission_from_vehicle: bool = False
    mission_cfg: MissionConfig = field(default_factory=MissionConfig)
    log_path: str | None = None
    signing_key: bytes | None = None
    setpoint_frame: str = defaults.SETPOINT_FRAME
    sysid: int | None = None
    ready_timeout_s: float = defaults.READY_TIMEOUT_S
    upload_fences: bool = False
    #: ArduPilot's fence storage (bytes) to fit a refused upload into; None = SITL copter's 560.
    fence_storage_b: int | None = None
    #: Fly even when the fence source holds no zone at all (a vehicle with an empty fence).
    allow_no_fences: bool = False
    #: The autopilot to fly (sysid, compid); None = the first autopilot heard, then only that one.
    target_system: int | None = None
    target_component: int | None = None
    #: Where the signing timestamps are kept across restarts (replay protection); None = not kept.
    signing_state: str | None = None
    #: The MAVLink telemetry log (all frames both ways); None = beside ``log_path`` (FILE.tlog), or
    #: none without a log.
    tlog_path: str | None = None
    #: Upload the planned route as the vehicle's MISSION for display (the GCS draws it; never AUTO).
    show_route: bool = False
    #: ``--dry-run``: connect, get the fences and the legs, plan the whole route offline from the
    #: vehicle's position (:func:`dry_run_plan`), return; never arm, upload or stream a setpoint.
    dry_run: bool = False


#: MAV_FRAMEs whose z is metres above home, and those whose z is metres above mean sea level.
_REL_ALT_FRAMES = frozenset({mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
_AMSL_FRAMES = frozenset({mav2.MAV_FRAME_GLOBAL, mav2.MAV_FRAME_GLOBAL_INT})

#: Legs to fly: waypoints (W, 2) in the vehicle's local frame and their altitudes above home
#: (W entries, None = not given → ``--alt``), or () when the source has no altitudes.
Legs = tuple[np.ndarray, tuple[float | None, ...]]


def _frame(vehicle: Vehicle) -> LocalFrame:
    """The vehicle's local frame (its EKF origin or home), known once ``wait_ready`` returned."""
    frame = vehicle.frame
    assert frame is not None, "the vehicle's origin is known after wait_ready"
    return frame


def _item_alt_m(it: transfer.MissionItem, vehicle: Vehicle) -> float | None:
    """A mission item's altitude above home (m), or None when its frame has no usable one
    (terrain-relative frames: the companion has no terrain data)."""
    if it.frame in _REL_ALT_FRAMES:
        return float(it.alt_m)
    if it.frame in _AMSL_FRAMES and vehicle.state.home is not None:
        return float(it.alt_m) - vehicle.state.home[2]
    return None


def _legs_from_items(items: list[transfer.MissionItem], vehicle: Vehicle) -> Legs:
    pts, alts = [], []
    for it in items:
        if vehicle.dialect.name == "ardupilot" and it.seq == 0:
            continue  # ArduPilot keeps home as mission item 0
        if it.command in NAV_WAYPOINT_COMMANDS and (it.lat_e7 or it.lon_e7):
            pts.append((it.lat_e7 / 1e7, it.lon_e7 / 1e7))
            alts.append(_item_alt_m(it, vehicle))
    if not pts:
        raise BeelineError("the vehicle's mission has no waypoints (NAV_WAYPOINT items with a position)")
    lat, lon = np.array(pts).T
    return _frame(vehicle).to_local(lat, lon), tuple(alts)


async def _fences(opts: FlyOptions, vehicle: Vehicle, preloaded: FenceSet | None) -> FenceSet:
    from companion.geo.formats import fences_from_items, load_fences

    frame = _frame(vehicle)
    if preloaded is not None:
        fences = preloaded.with_frame(frame)
    elif opts.fences_from_vehicle:
        items = await vehicle.download(transfer.FENCE)
        fences = fences_from_items(
            [it.to_fence_item() for it in items], frame)
        log.info("fences downloaded from the vehicle: %d items, %d zones", len(items), len(fences.zones))
        if not fences.zones and not opts.allow_no_fences:
            raise FenceError("the vehicle holds no fence zones (0 items downloaded): refusing to fly with no no-fly "
                             "zones; upload them first, give --fences FILE, or pass --allow-no-fences")
    elif opts.fences is not None:
        fences = load_fences(opts.fences, frame)
        if fences.frame is not None and fences.frame != frame:
            fences = fences.with_frame(frame)
    else:
        fences = FenceSet(frame=frame, source="none")
    return fences


async def _upload_fences(opts: FlyOptions, vehicle: Vehicle, fences: FenceSet, legs: np.ndarray,
                         flog: FlightLog) -> FenceSet:
    """``--upload-fences``: give the vehicle the zones as its own fence (a backstop), fitted into its
    capacity around the route when it refuses the full set; returns the zones to plan around (the
    uploaded outlines, which may be larger than the raw zones, plus any zone left out)."""
    if not (opts.upload_fences and not opts.fences_from_vehicle and fences.zones):
        return fences
    route = np.vstack([vehicle.position_ne()[None], np.asarray(legs, dtype=float).reshape(-1, 2)])
    assert vehicle.target is not None  # set by wait_ready
    up = await transfer.upload_fences(vehicle.link, vehicle.target, fences, route, autopilot=vehicle.dialect.name,
                                      storage_b=opts.fence_storage_b, statustext=vehicle.latest_statustext)
    (log.warning if up.report is not None else log.info)("fences: %s", up.summary)
    flog.write("event", event="fences_uploaded", summary=up.summary, zones_on_vehicle=len(up.fences.zones),
               zones=len(fences.zones))
    return up.planner_fences


async def _legs(opts: FlyOptions, vehicle: Vehicle, fences: FenceSet) -> Legs:
    """The legs and their altitudes: a goal (flown at ``--alt``), a mission file's waypoints with
    its ``altitudes_m`` (relative to home), or the vehicle's mission items with theirs."""
    from companion.geo.formats import load_mission

    frame = _frame(vehicle)
    if opts.goal_ne is not None:
        return np.array([opts.goal_ne], dtype=float), ()
    if opts.goal is not None:
        return frame.to_local(np.array([opts.goal[0]]), np.array([opts.goal[1]])), ()
    if opts.mission is not None:
        m = load_mission(opts.mission, frame)
        if m.frame is not None and m.frame != frame:
            m = m.with_frame(frame)
        alts = tuple(m.altitudes_m) if len(m.altitudes_m) == len(m.waypoints_ne) else ()
        return m.waypoints_ne, alts
    if opts.mission_from_vehicle:
        return _legs_from_items(await vehicle.download(transfer.MISSION), vehicle)
    if fences.goal_ne is not None:
        return fences.goal_ne[None], ()
    raise BeelineError("no goal: give --goal LAT,LON, --goal-ne N,E, --mission FILE or --mission-from-vehicle")


async def fly_async(opts: FlyOptions, fences: FenceSet | None = None, on_ready: Callable[[Vehicle], None] | None = None,
                    running: dict | None = None, feed: WorldFeed | None = None,
                    pool: PlannerPool | None = None) -> MissionResult:
    """Fly once; returns the result (``exit_code`` inside). Bad input raises BeelineError.

    ``running``: a dict that receives ``"runner"`` (the :class:`MissionRunner`) once the flight starts,
    so a caller interrupted by Ctrl-C can still print the summary. ``feed``: moving obstacles from
    outside the flight (companion/flight/world_feed.py; a fleet's member feed); ``pool``: planner
    processes shared with other flights (a fleet)."""
    scale = opts.mission_cfg.time_scale
    link_cfg = LinkConfig(url=opts.connect, signing_key=opts.signing_key, source_system=opts.sysid,
                          target_system=opts.target_system, target_component=opts.target_component,
                          signing_state_path=opts.signing_state,
                          heartbeat_hz=min(1.0 * scale, 20.0))
    from companion.flight.flightlog import check_log_path
    from companion.flight.tlog import Tlog, tlog_path_for

    tpath = opts.tlog_path or (None if opts.log_path is None else str(tlog_path_for(opts.log_path)))
    # both names checked first: when either cannot be created, nothing is written
    for path, option in ((opts.log_path, "--log"), (tpath, "--tlog")):
        if path is not None:
            check_log_path(path, option=option)
    with (Tlog(tpath) if tpath is not None else contextlib.nullcontext()) as tlog, FlightLog(opts.log_path) as flog:
        def ended(err: FlightError, link=None, legs: int = 1) -> MissionResult:
            """The flight refused before it started; a vehicle already heard on ``link`` is told
            (its GCS sees "Beeline: stop: …" and "end FAILED …", as for a refusal in flight)."""
            r = MissionResult(reason=str(err), exit_code=err.exit_code, error=err)
            flog.write("end", **r.summary(), exit_code=err.exit_code)
            if link is not None:
                gcs = GcsReporter(link, legs)
                gcs.on_event("error", {"type": type(err).__name__, "message": str(err)})
                gcs.on_end(r.verdict, 0, legs, r.reason)
            return r

        async with open_link(link_cfg) as link:
            if tlog is not None:
                link.add_frame_tap(tlog.tap)
            # 1 s per attempt in vehicle time, but never below 0.5 s of wall time: the network's
            # latency does not speed up with the mock (a 150 ms link needs 300 ms for an ACK).
            # 9 attempts: at 30 % loss each way a command still gets through 99.8 % of the time.
            vehicle = Vehicle(link, setpoint_frame=opts.setpoint_frame,  # type: ignore[arg-type]
                              command_timeout_s=max(1.0 / scale, COMMAND_TIMEOUT_MIN_S), command_retries=8)
            try:
                try:
                    await vehicle.wait_ready(opts.ready_timeout_s, rate_hz=max(opts.mission_cfg.rate_hz, 10.0))
                except FlightError as err:
                    return ended(err, link if vehicle.state.heartbeats else None)
                frame = _frame(vehicle)
                flog.write("event", event="origin", source=vehicle.origin_source,
                           origin=[frame.lat_deg, frame.lon_deg, frame.alt_m],
                           home=vehicle.state.home, ekf_origin=vehicle.state.ekf_origin,
                           setpoint_frame=vehicle.setpoint_frame)
                try:
                    fs = await _fences(opts, vehicle, fences)
                    legs, alts = await _legs(opts, vehicle, fs)
                    opts = _with_standoff(opts, vehicle, fs, legs, flog)
                    if opts.dry_run:  # plan only: nothing is armed, uploaded or streamed
                        r = dry_run_plan(opts, vehicle, fs, legs, flog)
                        if on_ready:
                            on_ready(vehicle)
                        return r
                    fs = await _upload_fences(opts, vehicle, fs, legs, flog)
                except FlightError as err:
                    res = ended(err, link)
                    res.origin_source, res.dialect = vehicle.origin_source, vehicle.dialect.name
                    return res
                if on_ready:
                    on_ready(vehicle)
                runner = MissionRunner(vehicle, fs, legs, opts.mission_cfg, flog, leg_alts_m=alts, feed=feed, pool=pool)
                if running is not None:
                    running["runner"] = runner
                if opts.show_route:
                    await _show_route(runner, flog)
                return await runner.run()
            finally:
                vehicle.close()


def _with_standoff(opts: FlyOptions, vehicle: Vehicle, fs: FenceSet, legs: np.ndarray, flog: FlightLog) -> FlyOptions:
    """The flight's standoff beyond the margin (companion/flight/standoff.py): the autopilot's
    position hold (``--standoff``, else its dialect's) plus how far its own local frame puts the
    farthest zone, leg or the vehicle from where WGS-84 does (companion/geo/autopilot_frames.py)."""
    model: Model = "px4" if vehicle.dialect.is_px4 else "ardupilot"
    x0, y0, x1, y1 = fs.extent()
    pts = np.vstack([np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]]), np.asarray(legs, dtype=float).reshape(-1, 2),
                     np.asarray(vehicle.position_ne(), dtype=float).reshape(1, 2)])
    frame_m = math.ceil(frame_mismatch_m(pts, _frame(vehicle).lat_deg, model) * 100) / 100  # up to the cm
    hold_m = standoff_for(vehicle.dialect.is_px4, opts.mission_cfg.standoff_m)
    if frame_m > FRAME_MISMATCH_WARN_M:  # info: a bad-input refusal that may follow stays one line
        log.info("the autopilot's local frame and WGS-84 differ by up to %.2f m this far from its origin: "
                 "the flight keeps that much more from every zone", frame_m)
    flog.write("event", event="standoff", margin_m=opts.mission_cfg.user_margin_m, standoff_m=hold_m + frame_m,
               position_hold_m=hold_m, frame_mismatch_m=frame_m, dialect=vehicle.dialect.name)
    return replace(opts, mission_cfg=opts.mission_cfg.with_standoff(hold_m + frame_m))


@dataclass(slots=True)
class DryRunResult(MissionResult):
    """What ``fly --dry-run`` planned: ``route_ne`` (K, 2) from the vehicle's position through every
    leg (local frame of the vehicle), ``fences`` in that frame, the ``plan`` (PlanResult)."""

    route_ne: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    fences: FenceSet | None = None
    plan: object = None
    frame: object = None
    margin_m: float = 0.0


def dry_run_plan(opts: FlyOptions, vehicle: Vehicle, fs: FenceSet, legs: np.ndarray, flog: FlightLog) -> DryRunResult:
    """Plan the whole route offline from the vehicle's measured position through ``legs`` with the
    flight's planner config (its margin, profile, sensing and seed), shortcut, and checked like
    every exported path: exit 0 when it arrives with no segment crossing an inflated zone or
    leaving the area, 1 otherwise; a start or leg inside a zone / outside the area raises
    ScenarioError (exit 2, one line), as the flight would."""
    from companion.errors import ScenarioError
    from companion.geo.obstacles import ObstacleSet
    from companion.planning.offline import path_crossings, plan_legs
    from companion.planning.planner import check_scenario

    cfg = opts.mission_cfg
    start = np.asarray(vehicle.position_ne(), dtype=float).reshape(2)
    legs = np.asarray(legs, dtype=float).reshape(-1, 2)
    obstacles = ObstacleSet.from_fences(fs, margin_m=cfg.margin_m)
    raw = ObstacleSet.from_fences(fs, margin_m=0.0)
    # the flight's own checks (MissionRunner.check): the vehicle against the raw zones, legs against the inflated
    try:
        check_scenario(raw, start, start, fs.bounds)
    except ScenarioError as exc:
        raise ScenarioError(f"{exc}: the vehicle is at ({start[0]:.1f}, {start[1]:.1f}) m from its origin "
                            "— wrong fence file, or wrong home?") from None
    for i, leg in enumerate(legs):
        try:
            check_scenario(obstacles, leg, leg, fs.bounds)
        except ScenarioError as exc:
            raise ScenarioError(f"leg {i + 1} of {len(legs)}: {str(exc).replace('start ', 'waypoint ', 1)}") from None
    stops = np.vstack([start[None], legs])
    plan = plan_legs(obstacles, stops, cfg.planner, np.random.default_rng(cfg.seed), fs.bounds, shortcut=True)
    crossings = path_crossings(fs, obstacles, plan.path)
    ok = plan.success and not crossings
    reason = (f"dry run: route planned, {len(plan.path) - 1} segments, {plan.length_m:.1f} m" if ok else
              f"dry run: no safe route: {crossings[0].describe() if crossings else plan.reason}")
    flog.write("event", event="dry_run", ok=ok, route_ne=np.round(plan.path, 3).tolist(), length_m=plan.length_m,
               reason=reason)
    return DryRunResult(reached=False, legs=len(legs), legs_reached=0, reason=reason, exit_code=0 if ok else 1,
                        path_length_m=float(plan.length_m), dialect=vehicle.dialect.name,
                        origin_source=vehicle.origin_source, time_scale=cfg.time_scale, planner_mode="dry run",
                        route_ne=plan.path, fences=fs, plan=plan, frame=vehicle.frame, margin_m=cfg.margin_m)


async def _show_route(runner: MissionRunner, flog: FlightLog) -> None:
    """``--show-route``: upload the planned route as the vehicle's MISSION (display only: the
    companion never switches to AUTO). A route that cannot be planned or uploaded is a warning:
    the flight does not depend on it."""
    from companion.flight.gcs import INFO, WARNING, upload_route

    v = runner.vehicle
    try:
        items = await upload_route(v, runner.obstacles, runner.legs, runner.leg_alts_m, runner.bounds)
    except (ValueError, BeelineError, LinkError) as exc:
        log.warning("--show-route: the route was not uploaded: %s", exc)
        flog.write("event", event="route_not_shown", reason=str(exc))
        runner.gcs.say(WARNING, "route not shown")
        return
    n = sum(1 for it in items if it.seq > 0 or v.dialect.name != "ardupilot")
    log.info("--show-route: the planned route (%d waypoints) is the vehicle's mission, for display only", n)
    flog.write("event", event="route_shown", waypoints=n,
               route_latlon=[[it.lat_e7 / 1e7, it.lon_e7 / 1e7] for it in items])
    runner.gcs.say(INFO, f"route shown: {n} waypoints (display only)")
