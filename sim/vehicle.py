"""The mock vehicle: a thin composition of the systems it imitates, and its lifecycle.

`MockVehicle` owns a body (sim/physics/: point mass, tracking, battery), an autopilot (one class
per dialect, sim/autopilot/ardupilot.py and sim/autopilot/px4.py: modes, commands, setpoints,
params, missions, failsafes), a link (sim/link/: UDP, codecs, signing, peers, stream rates) and
the world (sim/world/: fences, unmapped obstacles, the proximity sensor, collisions, traffic).
Each fixed physics step the autopilot turns inputs and time into a physics command; telemetry
(sim/telemetry.py) reads a read-only view of the vehicle. The background task (`run`) steps the
physics to catch up with wall time x speedup; `step_physics` and `periodic` can also be called
directly (a sans-IO replay: tests/sim/replay.py).

Simulated time = wall time x speedup; physics runs in fixed simulated steps so a flight is the
same at any speedup. Every method runs on the vehicle's event-loop thread; the public setters
hop onto it with call_soon_threadsafe. Strict mode (sim/strict.py): an error of the vehicle's
own code fails the run (VehicleConfig.strict, default True; `python -m sim` runs lenient).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from collections import deque
from typing import Any, Callable

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import telemetry
from .autopilot.ardupilot import ArduCopter
from .autopilot.base import Autopilot
from .autopilot.dialects import Dialect, get_dialect
from .autopilot.flight_profiles import extra_defaults
from .autopilot.host import AutopilotStatus
from .autopilot.geofence import FenceStore
from .autopilot.missions import MAV_MISSION_TYPE_FENCE, MissionServer
from .autopilot.params import ParamStore
from .autopilot.px4 import PX4
from .config import DEFAULT_HOME, TRACK_MAX_SAMPLES, Address, VehicleConfig
from .faults import Faults
from .link.signing import SigningGuard
from .link.streams import SENSOR_IDS, TRAFFIC_IDS, StreamSchedule
from .link.transport import Link
from .log import TruthLog
from .physics.battery import Battery
from .physics.body import Body
from .physics.point_mass import PointMass
from .state import VehicleState
from .strict import ErrorTrap, SimulationError
from .thread_runner import ThreadRunner
from .world.collisions import CollisionMonitor
from .world.fences import FenceMonitor, Origin, load_fence_file
from .world.obstacles import field_for
from .world.proximity import ProximitySensor
from .world.traffic import TrafficTruth

__all__ = ["DEFAULT_HOME", "TRACK_MAX_SAMPLES", "MockVehicle", "SimulationError", "VehicleConfig", "VehicleState"]

log = logging.getLogger(__name__)

M = mavlink
PHYSICS_DT_S = 0.02
MAX_CATCHUP_S = 0.2  # simulated seconds stepped per tick at most (see run)
LOG_RATE_HZ = 10.0
TICK_WALL_S = 0.005
AUTOPILOTS: dict[str, type[Autopilot]] = {"ardupilot": ArduCopter, "px4": PX4}

COUNTERS = ("rx_datagrams", "rx_bytes", "rx_messages", "rx_bad_crc", "rx_garbage_bytes", "rx_truncated",
            "rx_bad_length", "rx_bad_other", "rx_unknown", "rx_unsigned_rejected", "rx_not_for_us",
            "rx_handler_errors", "tx_messages", "tx_datagrams", "tx_errors", "dropped_by_loss",
            "dropped_by_outage", "commands", "setpoints", "setpoints_rejected", "targets_implausible",
            "params_refused")


class MockVehicle:
    """A SITL-style multicopter. Use `async with MockVehicle(cfg) as v:` or `with ...run_in_thread() as v:`."""

    def __init__(self, config: VehicleConfig):
        self.config = config
        self.dialect: Dialect = get_dialect(config.dialect)
        ap_class = AUTOPILOTS[self.dialect.name]
        lat, lon, alt, hdg = config.home
        self.origin = Origin(lat, lon, alt)
        self.home_yaw_rad = math.radians(hdg)
        self.sysid = config.sysid
        self.traffic = config.traffic
        defaults = dict(ap_class.DEFAULT_PARAMS)
        defaults.update(extra_defaults(self.dialect.name))  # takeoff/land/stick profiles (sim/autopilot/flight_profiles.py)
        defaults[ap_class.SYSID_PARAM] = (config.sysid, defaults[ap_class.SYSID_PARAM][1])
        self.params = ParamStore(defaults, self.dialect.params_bytewise, config.params)
        self.faults = Faults(loss=config.loss, latency_ms=config.latency_ms, reject_arm=config.reject_arm,
                             gps_glitch_at_s=config.gps_glitch_at_s, rng=np.random.default_rng(config.seed))
        if config.outage is not None:
            self.faults.add_outage(*config.outage)
        self.counters: dict[str, int] = {k: 0 for k in COUNTERS}
        self._errors = ErrorTrap(config.strict, self.counters)
        self.link = Link(config, self.faults, self.counters, self._errors, sim_time=lambda: self._time_s,
                         on_message=lambda msg, src: self.autopilot.messages.handle(msg, src),
                         after_batch=self.state_changed)
        self._time_s = 0.0
        self._log: TruthLog | None = None

        # the world: fences, unmapped obstacles (collision truth, the proximity sensor), traffic truth
        self.fence = FenceMonitor()
        self.obstacles = field_for(config.unmapped, config.obstacles_path, self.origin)
        self.collisions = CollisionMonitor(self.obstacles)
        self.proximity = ProximitySensor(self.obstacles, config.sensor_range_m, config.sensor_sectors,
                                         config.sensor_noise_m, config.sensor_dropout, config.sensor_outage,
                                         config.seed)
        self._traffic_truth = (None if config.traffic is None else
                               TrafficTruth(config.traffic, self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m))

        # the body and the autopilot
        self.body_model = Body(self.dialect.name, config.ideal, config.seed, PHYSICS_DT_S, self.home_yaw_rad,
                               self.params, config.wind)
        self.unsupported_ids = (ap_class.UNSUPPORTED_IDS
                                | (frozenset() if config.sensors else frozenset(SENSOR_IDS))
                                | (frozenset() if config.traffic is not None else frozenset(TRAFFIC_IDS)))
        self.streams = StreamSchedule(self.dialect.name, self.unsupported_ids, config.sensor_rate_hz,
                                      config.traffic_rate_hz)
        self.missions = MissionServer(self.link.mav, self.send, allow_float_requests=ap_class.ALLOWS_FLOAT_MISSION_REQUESTS,
                                      on_commit=lambda t, items: self.fence_store.on_commit(t, items),
                                      on_no_space=lambda t, n, cap: self.fence_store.on_no_space(t, n, cap),
                                      capacity={MAV_MISSION_TYPE_FENCE: self.fence_capacity})
        self.autopilot: Autopilot = ap_class(self, self.params, self.missions, self.fence, self.streams,
                                             self.body_model.tracker, self.body_model.battery, self.origin, self.faults)
        self.fence_store = FenceStore(self, self.autopilot, self.missions, self.fence, self.origin)
        if config.fences_path is not None:
            self.fence_store.install(load_fence_file(config.fences_path, self.origin), update_list=True)

        # truth: snapshot, in-memory track, truth log
        self._snapshot = self._make_snapshot()
        self._track: deque[tuple[float, float, float, float]] = deque(maxlen=config.track_max_samples)
        self._next_log_s = 0.0

        # I/O
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread: int | None = None
        self._task: asyncio.Task | None = None
        self._t0_wall = 0.0
        self._closed = False

    # ---------------------------------------------------------------------------------------
    # lifecycle

    async def __aenter__(self) -> "MockVehicle":
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._loop_thread = threading.get_ident()
        if self.config.log_path is not None:
            self._log = TruthLog(self.config.log_path)
            self._log.write({"event": "start", "dialect": self.dialect.name, "sysid": self.config.sysid,
                             "frame": "local_ned", "origin": "home", "origin_lat_deg": self.origin.lat_deg,
                             "origin_lon_deg": self.origin.lon_deg, "origin_alt_m": self.origin.alt_m,
                             "rate_hz": LOG_RATE_HZ, "speedup": self.config.speedup,
                             "zones": len(self.fence.zones), "unmapped": [list(o.polygon.exterior.coords)
                                                                          for o in self.obstacles.obstacles]})
        try:
            await self.link.open(loop)
        except OSError:
            if self._log is not None:
                self._log.close()
            raise
        self._t0_wall = loop.time()
        self._task = loop.create_task(self.run(), name=f"sim-vehicle-{self.config.sysid}")
        log.info("mock %s vehicle sysid %d listening on %s:%d, out %s", self.dialect.name, self.config.sysid,
                 *self.listen_address, self.config.out_targets or "none")
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Stop the simulation loop, cancel pending timers, close the socket and the log (idempotent).
        Strict mode: then raise SimulationError if the vehicle's own code failed (sim/strict.py)."""
        if self._closed:
            return
        self._closed = True
        self.link.closed = True
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self.link.close()
        if self._log is not None:
            self._log.write({"event": "stop", "t_s": self._time_s, "breach_count": self.fence.breach_count,
                             "collision_count": self.collisions.collision_count})
            self._log.close()
        self._errors.raise_if_failed()

    def run_in_thread(self) -> ThreadRunner:
        """Context manager running this vehicle in its own event loop on a background thread."""
        return ThreadRunner(self)

    # ---------------------------------------------------------------------------------------
    # public API

    @property
    def listen_address(self) -> Address:
        return self.link.listen_address

    @property
    def state(self) -> VehicleState:
        return self._snapshot

    @property
    def breach_count(self) -> int:
        return self.fence.breach_count

    @property
    def collision_count(self) -> int:
        """Entries of the true position into an unmapped obstacle (sim/world/collisions.py)."""
        return self.collisions.collision_count

    @property
    def min_traffic_distance_m(self) -> float:
        """Closest horizontal approach (m) of the TRUE position to any present aircraft of
        `config.traffic`, over the truth samples (LOG_RATE_HZ simulated); inf while none was present."""
        return self._update_traffic_truth()

    def _update_traffic_truth(self) -> float:
        if self._traffic_truth is None:
            return math.inf
        # the loop thread is the only writer of the track; another thread reads a copy
        own = self._loop_thread is None or self._loop_thread == threading.get_ident()
        return self._traffic_truth.consume(reversed(self._track) if own else reversed(list(self._track)))

    @property
    def track(self) -> list[tuple[float, float, float, float]]:
        """(t_s, north_m, east_m, down_m) at LOG_RATE_HZ of simulated time."""
        return list(self._track)

    @property
    def peers(self) -> list[Address]:
        """Addresses answered besides the --out targets (senders of valid MAVLink, capped)."""
        return list(self.link.peers)

    @property
    def signing(self) -> SigningGuard | None:
        """The signature checker (counts, streams), None without a signing key."""
        return self.link.signer

    @property
    def failed(self) -> bool:
        """Strict mode: the vehicle's own code raised and the vehicle stopped (sim/strict.py)."""
        return self._errors.failed

    async def wait_failed(self) -> None:
        """Return once a strict vehicle has failed (never for a lenient one)."""
        await self._errors.wait_failed()

    @property
    def fence_capacity(self) -> int:
        """Fence items an upload may hold: VehicleConfig.fence_capacity, else ArduPilot's storage
        bytes / 8 (``max_items``: 560 B -> 70) or PX4's 64."""
        cap = self.config.fence_capacity
        if cap is not None:
            return cap
        return self.config.fence_storage_b // 8 if self.dialect.fence_storage else self.dialect.fence_capacity

    def set_faults(self, loss: float | None = None, latency_ms: float | None = None,
                   reject_arm: bool | None = None) -> None:
        def apply() -> None:
            self.faults.set(loss=loss, latency_ms=latency_ms)
            if reject_arm is not None:
                self.faults.reject_arm = bool(reject_arm)
        self._call_in_loop(apply)

    def start_outage(self, duration_s: float) -> None:
        """Cut the link (both ways) for `duration_s` simulated seconds from now."""
        self._call_in_loop(lambda: self.faults.add_outage(self._time_s, duration_s))

    def start_gps_glitch(self) -> None:
        """Start a GPS glitch now (simulated time), as `--gps-glitch T` does at T (sim/faults.py)."""
        self._call_in_loop(lambda: self.faults.start_gps_glitch(self._time_s))

    def pilot_set_mode(self, mode: str) -> None:
        """What an RC mode switch does: change mode without any MAVLink command."""
        if mode not in self.dialect.modes():
            raise ValueError(f"unknown {self.dialect.name} mode {mode!r}")
        self._call_in_loop(lambda: self.autopilot.set_mode(mode, reason="pilot"))

    def set_param(self, name: str, value: float) -> None:
        self._call_in_loop(lambda: self.params.set(name, value))

    def set_battery(self, remaining_pct: float) -> None:
        """Set the remaining battery capacity (0..100 %); below the low threshold the battery failsafe runs."""
        if not (0.0 <= remaining_pct <= 100.0):
            raise ValueError(f"remaining_pct must be in [0, 100], got {remaining_pct}")

        def apply() -> None:
            self.body_model.battery.set(remaining_pct)
            self.autopilot.reset_battery_failsafe()
        self._call_in_loop(apply)

    async def wait_until(self, predicate: Callable[[VehicleState], bool], timeout_s: float = 30.0) -> VehicleState:
        """Wait (wall clock) until predicate(state) holds; raises TimeoutError (strict: SimulationError)."""
        async with asyncio.timeout(timeout_s):
            while True:
                self._errors.raise_if_failed()
                s = self._snapshot
                if predicate(s):
                    return s
                await asyncio.sleep(0.01)

    def wait_until_blocking(self, predicate: Callable[[VehicleState], bool], timeout_s: float = 30.0) -> VehicleState:
        """Blocking variant of wait_until for a vehicle run with run_in_thread()."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._errors.raise_if_failed()
            s = self._snapshot
            if predicate(s):
                return s
            if time.monotonic() > deadline:
                raise TimeoutError(f"vehicle state condition not met within {timeout_s} s (last state {s})")
            time.sleep(0.01)

    def _call_in_loop(self, fn: Callable[[], Any]) -> None:
        if self._loop is None or self._loop_thread == threading.get_ident() or self._loop.is_closed():
            fn()
        else:
            self._loop.call_soon_threadsafe(fn)

    # ---------------------------------------------------------------------------------------
    # the fixed-step loop (errors here are the vehicle's own: sim/strict.py)

    async def run(self) -> None:
        """The vehicle's background task: fixed physics steps catching up with wall time x speedup."""
        assert self._loop is not None
        loop = self._loop
        speedup = self.config.speedup
        # At most MAX_CATCHUP_S of simulated time per tick: after the host stalls, incoming
        # datagrams (setpoints) are read between ticks instead of the vehicle living through a
        # second of silence at once and declaring an offboard loss. When it cannot keep up,
        # simulated time slows down, as lockstep SITL does.
        max_steps = max(1, int(round(MAX_CATCHUP_S / PHYSICS_DT_S)))
        tick_s = max(TICK_WALL_S, min(4 * TICK_WALL_S, PHYSICS_DT_S / speedup))  # ~one physics step per tick
        while not self._errors.failed:  # strict: the first error of the vehicle's own code stops it
            await asyncio.sleep(tick_s)
            target_s = (loop.time() - self._t0_wall) * speedup
            steps = 0
            try:
                while self._time_s + PHYSICS_DT_S <= target_s + 1e-9 and steps < max_steps:
                    self.step_physics()
                    steps += 1
            except Exception as exc:
                self._errors.record("simulation step failed", exc, "sim_errors")
                if self._errors.failed:
                    return
                self._time_s = round(self._time_s + PHYSICS_DT_S, 9)
            if steps == max_steps:  # behind: slow simulated time down rather than jump
                self._t0_wall = loop.time() - self._time_s / speedup
            try:
                self.periodic()
            except Exception as exc:
                self._errors.record("periodic work failed", exc)

    def step_physics(self) -> None:
        """One PHYSICS_DT_S step: the autopilot's command, the body, then fence, collisions, battery, truth."""
        ap = self.autopilot
        t = self._time_s
        cmd, limits = ap.update(t)  # failsafes, guidance, shaped as the real autopilot flies it
        was_on_ground = self.body_model.state.on_ground
        pm = self.body_model.step(cmd, limits)
        self._time_s = t = round(t + PHYSICS_DT_S, 9)
        if not pm.on_ground and ap.armed and not ap.flew_since_arm and self.config.traffic is not None:
            self.config.traffic.clock.took_off(t)  # lift-off: a "takeoff" traffic clock starts now
        ap.after_step(t, was_on_ground)
        for b in self.fence.update(t, pm.north_m, pm.east_m):
            ap.on_breach(b)
        for c in self.collisions.update(t, pm.north_m, pm.east_m):
            log.warning("collision with %s at %.1f s (%.2f, %.2f)", c.obstacle, t, c.north_m, c.east_m)
            self.log_event({"event": "collision", "t_s": round(t, 3), "north_m": c.north_m, "east_m": c.east_m,
                            "down_m": pm.down_m, "obstacle": c.obstacle,
                            "collision_count": self.collisions.collision_count})
        self.body_model.drain(ap.armed)
        if t + 1e-9 >= self._next_log_s:
            self._next_log_s += 1.0 / LOG_RATE_HZ
            self._snapshot = s = self._make_snapshot()
            self._track.append((t, pm.north_m, pm.east_m, pm.down_m))
            self.log_event({"t_s": round(t, 3), "north_m": s.north_m, "east_m": s.east_m, "down_m": s.down_m,
                            "vn": s.vn, "ve": s.ve, "vd": s.vd, "lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
                            "alt_m": s.alt_m, "armed": s.armed, "mode": s.mode, "landed": s.landed,
                            "breach_count": s.breach_count, "in_breach": s.in_breach, "yaw_deg": s.yaw_deg,
                            "collision_count": s.collision_count, "in_collision": s.in_collision})

    def periodic(self) -> None:
        """Once per tick: snapshot, peers and signing upkeep, mission timeouts, GPS glitch texts, streams."""
        self._snapshot = self._make_snapshot()
        now_wall = time.monotonic()
        self.link.tick(now_wall)
        self.missions.tick(now_wall)
        t = self._time_s
        edge = self.faults.glitch_edge(t)
        if edge is not None:  # the autopilot's texts (ArduCopter events.cpp; PX4's estimator check)
            self.autopilot.on_gps_glitch_edge(edge)
            self.log_event({"event": "gps_glitch", "t_s": t, "state": edge})
        scan_msgs: list = []  # one proximity scan's OBSTACLE_DISTANCE + DISTANCE_SENSORs: one datagram
        for mid in self.streams.due(t, now_wall):
            if mid in SENSOR_IDS:
                scan_msgs += telemetry.messages_for(self, mid)
            else:
                telemetry.send_message_id(self, mid)
        if scan_msgs:
            self.link.send_many(scan_msgs)
        for mid in self.autopilot.extras_due(t):  # PX4's ids 8, 380, 411, 436 (sim/autopilot/events.py)
            self.send(telemetry.px4_extra(self, mid))

    def _make_snapshot(self) -> VehicleState:
        """The true state now (local NED relative to home, and geodetic)."""
        pm = self.body_model.state
        lat, lon, alt = pymap3d.ned2geodetic(pm.north_m, pm.east_m, pm.down_m,
                                             self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m)
        ap = self.autopilot
        return VehicleState(
            time_s=self._time_s, north_m=pm.north_m, east_m=pm.east_m, down_m=pm.down_m,
            vn=pm.vn_mps, ve=pm.ve_mps, vd=pm.vd_mps, lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt),
            rel_alt_m=-pm.down_m, yaw_deg=math.degrees(pm.yaw_rad) % 360.0, armed=ap.armed, mode=ap.mode,
            landed=pm.on_ground, landed_state=ap.landed_state(), breach_count=self.fence.breach_count,
            in_breach=self.fence.breached, collision_count=self.collisions.collision_count,
            in_collision=self.collisions.in_collision)

    # ---------------------------------------------------------------------------------------
    # what the autopilot and telemetry see of the vehicle (sim/autopilot/host.py, sim/telemetry.py)

    @property
    def mav(self) -> Any:
        """The encoder (sequence numbers, outgoing signing)."""
        return self.link.mav

    @property
    def time_s(self) -> float:
        return self._time_s

    @property
    def body(self) -> PointMass:
        return self.body_model.state

    @property
    def battery(self) -> Battery:
        return self.body_model.battery

    @property
    def ekf_ned_m(self) -> tuple[float, float, float]:
        return self.body_model.tracker.ekf_ned_m

    @property
    def tilt_ne_rad(self) -> tuple[float, float]:
        return self.body_model.tilt_ne_rad

    def autopilot_status(self) -> AutopilotStatus:
        return self.autopilot.status()

    def sample_traffic(self) -> None:
        self._update_traffic_truth()

    def send(self, msg: Any, only: Callable[[Address], bool] | None = None) -> None:
        self.link.send(msg, only)

    def send_many(self, msgs: list[Any]) -> None:
        self.link.send_many(msgs)

    def is_gcs(self, addr: Address) -> bool:
        return self.link.gcs_peers.is_gcs(addr)

    def knows(self, mid: int) -> bool:
        return mid in telemetry.GENERATORS

    def can_send(self, mid: int) -> bool:
        return mid in telemetry.GENERATORS and mid not in self.unsupported_ids

    def send_message_id(self, mid: int) -> None:
        telemetry.send_message_id(self, mid)

    def log_event(self, record: dict[str, Any]) -> None:
        if self._log is not None:
            self._log.write(record)

    def state_changed(self) -> None:
        """Arm/disarm/mode change, a command, a datagram's messages: refresh the snapshot. Clients see a
        mode in the next 1 Hz HEARTBEAT, as on ArduCopter and PX4 (neither pushes an extra HEARTBEAT)."""
        self._snapshot = self._make_snapshot()

    def record_error(self, what: str, exc: BaseException) -> None:
        self._errors.record(what, exc)
