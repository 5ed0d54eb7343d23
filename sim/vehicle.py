"""The mock vehicle: a MAVLink 2 peer over UDP (asyncio) wrapped around the point-mass dynamics.

`MockVehicle` owns the vehicle's state and one `Link` (UDP socket, codecs, signing; sim/link/transport.py),
one background task (the fixed-step simulation loop, sim/simloop.py) and the timers used for
injected latency; all are created in `__aenter__` and torn down in `__aexit__`. The rest lives in
one module per concept, as functions of the vehicle:

- sim/handlers.py    message type -> handler registry (sim/setpoints.py, sim/commands.py: the
                     SET_POSITION_TARGET_* and COMMAND_LONG/INT ones, commands by MAV_CMD id)
- sim/modes.py       modes, arming, takeoff/touchdown;   sim/guidance.py  what each mode flies
- sim/failsafes.py   fence, GCS-loss, battery, PX4 offboard-loss failsafes
- sim/telemetry.py   message id -> generator registry;    sim/link/streams.py   stream rates
- sim/autopilot/missions.py, sim/world/fences.py  mission/fence/rally upload-download, fence geometry
- sim/world/obstacles.py, sim/world/collisions.py, sim/world/proximity.py  unmapped obstacles, collision truth,
                     the 360° proximity sensor (OBSTACLE_DISTANCE, DISTANCE_SENSOR)
- sim/strict.py      strict mode: an error of the vehicle's own code fails the run
                     (VehicleConfig.strict, default True; `python -m sim` runs lenient)

Simulated time = wall time x speedup; physics runs in fixed simulated steps so a flight is the
same at any speedup. Every method runs on the vehicle's event-loop thread; the public setters
hop onto it with call_soon_threadsafe.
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
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .physics import point_mass as dyn
from . import handlers, modes, simloop, telemetry
from .world.collisions import CollisionMonitor
from .config import DEFAULT_HOME, TRACK_MAX_SAMPLES, Address, VehicleConfig
from .autopilot.dialects import Dialect, get_dialect
from .autopilot.events import Px4Extras
from .faults import Faults
from .world.fences import (CMD_RETURN_POINT, FENCE_COMMANDS, FenceError, FenceMonitor, Origin, Zone, load_fence_file,
                     rows_from_zones, storage_bytes, zones_from_rows)
from .autopilot.flight_profiles import Shaper, extra_defaults
from .link.transport import Link
from .log import TruthLog
from .autopilot.missions import (MAV_MISSION_ACCEPTED, MAV_MISSION_ERROR, MAV_MISSION_INVALID, MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_MISSION,
                       MissionItem, MissionServer)
from .world.obstacles import field_for
from .autopilot.params import ARDUPILOT_DEFAULTS, PX4_DEFAULTS, ParamStore
from .world.proximity import ProximitySensor
from .autopilot.px4_failsafe import Px4Failsafe
from .link.signing import SigningGuard
from .simloop import LOG_RATE_HZ, PHYSICS_DT_S
from .state import Target, VehicleState
from .link.streams import SENSOR_IDS, TRAFFIC_IDS, StreamSchedule
from .strict import ErrorTrap, SimulationError
from .thread_runner import ThreadRunner
from .physics.tracking import Tracker, profile_for
from .world.traffic import TrafficTruth

__all__ = ["DEFAULT_HOME", "TRACK_MAX_SAMPLES", "MockVehicle", "SimulationError", "VehicleConfig", "VehicleState"]

log = logging.getLogger(__name__)

M = mavlink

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
        lat, lon, alt, hdg = config.home
        self.origin = Origin(lat, lon, alt)
        self._home_yaw_rad = math.radians(hdg)
        defaults = dict(PX4_DEFAULTS if self.dialect.is_px4 else ARDUPILOT_DEFAULTS)
        defaults.update(extra_defaults(self.dialect.name))  # takeoff/land/stick profiles (sim/autopilot/flight_profiles.py)
        sys_param = "MAV_SYS_ID" if self.dialect.is_px4 else "SYSID_THISMAV"
        defaults[sys_param] = (config.sysid, defaults[sys_param][1])
        self.params = ParamStore(defaults, self.dialect.params_bytewise, config.params)
        self.faults = Faults(loss=config.loss, latency_ms=config.latency_ms, reject_arm=config.reject_arm,
                             gps_glitch_at_s=config.gps_glitch_at_s, rng=np.random.default_rng(config.seed))
        if config.outage is not None:
            self.faults.add_outage(*config.outage)
        self.counters: dict[str, int] = {k: 0 for k in COUNTERS}
        self._errors = ErrorTrap(config.strict, self.counters)
        self._link = Link(config, self.faults, self.counters, self._errors, sim_time=lambda: self._sim_time_s,
                          on_message=lambda msg, src: handlers.handle(self, msg, src), after_batch=self._after_batch)

        # fences and missions
        self.fence = FenceMonitor()
        self.missions = MissionServer(self._mav, self._send_msg, allow_float_requests=not self.dialect.is_px4,
                                      on_commit=self._on_mission_commit, on_no_space=self._on_no_space,
                                      capacity={MAV_MISSION_TYPE_FENCE: self.fence_capacity})
        if config.fences_path is not None:
            zones = load_fence_file(config.fences_path, self.origin)
            self._install_fence(zones, update_list=True)
        # unmapped obstacles: collision truth and the proximity sensor (sim/world/obstacles.py, sim/world/proximity.py)
        self.obstacles = field_for(config.unmapped, config.obstacles_path, self.origin)
        self.collisions = CollisionMonitor(self.obstacles)
        self.proximity = ProximitySensor(self.obstacles, config.sensor_range_m, config.sensor_sectors,
                                         config.sensor_noise_m, config.sensor_dropout, config.sensor_outage,
                                         config.seed)

        # simulation state (single writer: the simulation loop and the message handlers, one thread)
        self._limits = dyn.Limits()
        self._limits_key: tuple[float, ...] | None = None
        # realism (issue 10): tracking error + EKF noise, ArduCopter profiles, PX4 failsafe and extras
        self._tracker = Tracker(profile_for(self.dialect.name, config.ideal),
                                np.random.default_rng([config.seed, 1]), PHYSICS_DT_S)
        self._shaper = Shaper(self.dialect.name, self.params, self._tracker)
        self._px4_fs = Px4Failsafe(set_mode=lambda m, r: modes.set_mode(self, m, reason=r),
                                   disarm=self._disarm_quietly,
                                   notify=lambda report: telemetry.statustext(self, "Failsafe activated",
                                                                                 M.MAV_SEVERITY_CRITICAL, report))
        self._px4_extras = Px4Extras()
        self._unsupported_ids = ((frozenset() if self.dialect.streams_fence_status
                                  else frozenset({M.MAVLINK_MSG_ID_FENCE_STATUS}))
                                 | (frozenset() if config.sensors else frozenset(SENSOR_IDS))
                                 # ArduPilot has no OBSTACLE_DISTANCE stream (no ap_message for 330):
                                 # its proximity sectors go out as DISTANCE_SENSOR only
                                 | (frozenset() if self.dialect.is_px4 else frozenset({M.MAVLINK_MSG_ID_OBSTACLE_DISTANCE}))
                                 | (frozenset() if config.traffic is not None else frozenset(TRAFFIC_IDS)))
        self._pm = dyn.PointMass(yaw_rad=self._home_yaw_rad)
        self._sim_time_s = 0.0
        self._armed = False
        self._armed_at_s: float | None = None
        self._mode = self.dialect.boot_mode
        self._hold_point = (0.0, 0.0, 0.0)
        self._target: Target | None = None          # guided/offboard target (active in GUIDED behaviour)
        self._offboard_sp: Target | None = None      # PX4: last offboard setpoint (proof of life)
        self._last_setpoint_s = -1e9
        self._takeoff_alt_m: float | None = None     # active takeoff (relative altitude)
        self._ap_flying = False                      # ArduPilot: took off since arming
        self._flew_since_arm = False
        self._ground_since_s: float | None = None
        self._rtl_phase = 0
        self._rtl_alt_m = 15.0
        self._mission_idx = 0
        self._mission_wait_until_s: float | None = None
        self._speed_override_mps: float | None = None
        self._battery_pct = 100.0
        self._battery_low = False
        self._gcs_last_hb_s: float | None = None
        self._gcs_failsafe = False
        self._absurd_target_reported = False
        self._param_refusals_reported: set[str] = set()
        self._snapshot = simloop.make_snapshot(self)
        self._track: deque[tuple[float, float, float, float]] = deque(maxlen=config.track_max_samples)
        self._next_log_s = 0.0
        self._streams = StreamSchedule(self.dialect.name, self._unsupported_ids, config.sensor_rate_hz,
                                       config.traffic_rate_hz)
        self._traffic_truth = (None if config.traffic is None else
                               TrafficTruth(config.traffic, self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m))

        # I/O
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread: int | None = None
        self._task: asyncio.Task | None = None
        self._t0_wall = 0.0
        self._log: TruthLog | None = None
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
            await self._link.open(loop)
        except OSError:
            if self._log is not None:
                self._log.close()
            raise
        self._t0_wall = loop.time()
        self._task = loop.create_task(simloop.run(self), name=f"sim-vehicle-{self.config.sysid}")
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
        self._link.closed = True
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        self._link.close()
        if self._log is not None:
            self._log.write({"event": "stop", "t_s": self._sim_time_s, "breach_count": self.fence.breach_count,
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
        return self._link.listen_address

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
        return list(self._link.peers)

    @property
    def signing(self) -> SigningGuard | None:
        """The signature checker (counts, streams), None without a signing key."""
        return self._link.signer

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
        self._call_in_loop(lambda: self.faults.add_outage(self._sim_time_s, duration_s))

    def start_gps_glitch(self) -> None:
        """Start a GPS glitch now (simulated time), as `--gps-glitch T` does at T (sim/faults.py)."""
        self._call_in_loop(lambda: self.faults.start_gps_glitch(self._sim_time_s))

    def pilot_set_mode(self, mode: str) -> None:
        """What an RC mode switch does: change mode without any MAVLink command."""
        if mode not in self.dialect.modes():
            raise ValueError(f"unknown {self.dialect.name} mode {mode!r}")
        self._call_in_loop(lambda: modes.set_mode(self, mode, reason="pilot"))

    def set_param(self, name: str, value: float) -> None:
        self._call_in_loop(lambda: self.params.set(name, value))

    def set_battery(self, remaining_pct: float) -> None:
        """Set the remaining battery capacity (0..100 %); below the low threshold the battery failsafe runs."""
        if not (0.0 <= remaining_pct <= 100.0):
            raise ValueError(f"remaining_pct must be in [0, 100], got {remaining_pct}")

        def apply() -> None:
            self._battery_pct = float(remaining_pct)
            self._battery_low = False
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
    # glue shared by the rooms

    @property
    def _mav(self) -> Any:
        """The encoder (sequence numbers, outgoing signing)."""
        return self._link.mav

    @property
    def _transport(self) -> asyncio.DatagramTransport | None:
        return self._link.transport

    def _send_msg(self, msg: Any, only: Callable[[Address], bool] | None = None) -> None:
        self._link.send(msg, only)

    def _disarm_quietly(self, reason: str) -> None:
        modes.disarm(self, reason)

    def _after_batch(self) -> None:
        self._snapshot = simloop.make_snapshot(self)

    def _state_changed(self) -> None:
        """Arm/disarm/mode change: refresh the snapshot. Clients see it in the next 1 Hz HEARTBEAT, as on
        ArduCopter and PX4 (neither pushes an extra HEARTBEAT on a change)."""
        self._snapshot = simloop.make_snapshot(self)

    def _install_fence(self, zones: list[Zone], update_list: bool) -> None:
        self.fence.set_zones(zones)
        if update_list:
            items = []
            for i, (cmd, p1, lat, lon) in enumerate(rows_from_zones(zones, self.origin)):
                items.append(MissionItem(i, M.MAV_FRAME_GLOBAL, cmd, 0, 0, p1, 0.0, 0.0, 0.0,
                                         int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, MAV_MISSION_TYPE_FENCE))
            self.missions.set_list(MAV_MISSION_TYPE_FENCE, items)

    def _on_mission_commit(self, mission_type: int, items: list[MissionItem]) -> int:
        if mission_type == MAV_MISSION_TYPE_FENCE:
            rows = [(it.command, it.param1, it.lat_deg, it.lon_deg) for it in items if it.command in FENCE_COMMANDS]
            try:
                zones = zones_from_rows(rows, self.origin.to_ne)
            except FenceError as exc:
                telemetry.statustext(self, f"Fence upload rejected: {exc}"[:50], M.MAV_SEVERITY_WARNING)
                return MAV_MISSION_INVALID
            need = storage_bytes(zones, sum(it.command == CMD_RETURN_POINT for it in items))
            if self.dialect.fence_storage and need > self.config.fence_storage_b:
                # AC_PolyFence_loader::write_fence, after validation; the stored fence stays as it was
                log.info("fence upload refused: %d B over %d B of storage", need, self.config.fence_storage_b)
                if self._log is not None:
                    self._log.write({"event": "upload_over_storage", "t_s": self._sim_time_s, "bytes": need,
                                     "storage_b": self.config.fence_storage_b})
                telemetry.statustext(self, "Fence exceeds storage size", M.MAV_SEVERITY_WARNING)
                return MAV_MISSION_ERROR
            self._install_fence(zones, update_list=False)
            log.info("fence uploaded: %d zones", len(zones))
            if self._log is not None:
                self._log.write({"event": "fence", "t_s": self._sim_time_s, "zones": len(zones)})
        elif mission_type == MAV_MISSION_TYPE_MISSION:
            self._mission_idx = 0
        return MAV_MISSION_ACCEPTED

    def _on_no_space(self, mission_type: int, count: int, capacity: int) -> None:
        """An upload larger than the vehicle holds: ArduPilot says so (MissionItemProtocol.cpp), PX4 does not."""
        if self._log is not None:
            self._log.write({"event": "upload_no_space", "t_s": self._sim_time_s, "mission_type": mission_type,
                             "count": count, "capacity": capacity})
        if not self.dialect.is_px4:
            telemetry.statustext(self, f"Only {capacity} items are supported", M.MAV_SEVERITY_WARNING)
