"""The mock vehicle: a MAVLink 2 peer over UDP (asyncio) wrapped around the point-mass dynamics.

`MockVehicle` owns one UDP socket, one background task (the fixed-step simulation loop) and the
timers used for injected latency; all are created in `__aenter__` and torn down in `__aexit__`.
Messages are decoded and encoded with pymavlink's generated codec (sans-IO: `parse_buffer`,
`*_encode`, `pack`), never mavutil. Simulated time = wall time x speedup; physics runs in fixed
simulated steps so a flight is the same at any speedup.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import dynamics as dyn
from .dialects import GUIDED, HOLD, LAND, MISSION, RTL, TAKEOFF, Dialect, get_dialect
from .faults import Faults
from .hardening import latlon_problem, position_problem, velocity_problem
from .fences import (FENCE_COMMANDS, FenceError, FenceMonitor, Origin, Zone, load_fence_file,
                     rows_from_zones, zones_from_rows)
from .log import TruthLog
from .events import (MSG_ID_CURRENT_EVENT_SEQUENCE, MSG_ID_LINK_NODE_STATUS, MSG_ID_TIME_ESTIMATE_TO_TARGET, GcsPeers,
                     Px4Extras, event_for_statustext, pack_current_mode, pack_link_node_status,
                     pack_time_estimate_to_target)
from .flight_profiles import ShapeInputs, Shaper, extra_defaults
from .px4_failsafe import FailsafeInputs, Px4Failsafe
from .tracking import Tracker, profile_for
from .missions import (MAV_MISSION_ACCEPTED, MAV_MISSION_INVALID, MAV_MISSION_TYPE_FENCE,
                       MAV_MISSION_TYPE_MISSION, MissionItem, MissionServer)
from .params import ARDUPILOT_DEFAULTS, PX4_DEFAULTS, ParamStore
from .peers import MAX_PEERS, PeerTable
from .signing import SigningGuard

log = logging.getLogger(__name__)

Address = tuple[str, int]

# --- MAVLink constants ---------------------------------------------------------------------
M = mavlink
MAV_RESULT_ACCEPTED = M.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = M.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = M.MAV_RESULT_FAILED
FORCE_MAGIC = 21196

SENSORS_OK = 0x1021802F  # GYRO|ACCEL|MAG|BARO|GPS|MOTORS|RC|AHRS|PREARM_CHECK
SENSOR_GPS = 0x20
SENSOR_PREARM = 0x10000000

LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4

CAP = {name: value for value, name in ((k, e.name) for k, e in M.enums["MAV_PROTOCOL_CAPABILITY"].items())}


def _cap(*names: str) -> int:
    return sum(CAP["MAV_PROTOCOL_CAPABILITY_" + n] for n in names)


CAPABILITIES = {
    "ardupilot": _cap("MISSION_FLOAT", "PARAM_FLOAT", "MISSION_INT", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED",
                      "SET_POSITION_TARGET_GLOBAL_INT", "MAVLINK2", "MISSION_FENCE", "MISSION_RALLY",
                      "PARAM_ENCODE_C_CAST"),
    "px4": _cap("PARAM_FLOAT", "MISSION_INT", "COMMAND_INT", "PARAM_ENCODE_BYTEWISE", "SET_POSITION_TARGET_LOCAL_NED",
                "SET_POSITION_TARGET_GLOBAL_INT", "MAVLINK2", "MISSION_FENCE", "MISSION_RALLY"),
}

# Messages whose unsigned copies are ignored with --require-signing.
PROTECTED_MSG_IDS = frozenset({
    M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT, M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT, M.MAVLINK_MSG_ID_SET_MODE, M.MAVLINK_MSG_ID_PARAM_SET,
    M.MAVLINK_MSG_ID_MISSION_COUNT, M.MAVLINK_MSG_ID_MISSION_ITEM, M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
    M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, M.MAVLINK_MSG_ID_MISSION_SET_CURRENT, M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_ACK,
    M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_MANUAL_CONTROL, M.MAVLINK_MSG_ID_SETUP_SIGNING,
})

# Default stream rates (Hz, simulated time).
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.2,
    M.MAVLINK_MSG_ID_FENCE_STATUS: 1.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 4.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 0.5,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,    # ArduPilot only (EXTENDED_STATUS group)
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 0.5,     # PX4 only (its "normal" MAVLink mode rate)
}
NOT_STREAMED_BY = {"ardupilot": M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, "px4": M.MAVLINK_MSG_ID_EKF_STATUS_REPORT}
ON_REQUEST_ONLY = (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)

# REQUEST_DATA_STREAM groups (ArduPilot's SRx_* mapping, simplified).
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                         M.MAVLINK_MSG_ID_FENCE_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT,
                                         M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
                                         M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
    M.MAV_DATA_STREAM_RC_CHANNELS: (),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                                M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_SYSTEM_TIME),
}

PHYSICS_DT_S = 0.02
MAX_CATCHUP_S = 0.2  # simulated seconds stepped per tick at most (see _run)
LOG_RATE_HZ = 10.0
TICK_WALL_S = 0.005
MAX_WALL_RATE_HZ = 50.0      # no stream is sent faster than this in wall time, whatever the speedup
PEER_TIMEOUT_WALL_S = 10.0
SIGNING_EPOCH_S = 1420070400
TRACK_MAX_SAMPLES = 36_000   # in-memory truth track: 1 h at LOG_RATE_HZ (the truth log keeps everything)
DEFAULT_HOME = (47.3977, 8.5456, 488.0, 0.0)


# =============================================================================================
# configuration and state


def _addr(value: Any, what: str) -> Address:
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        raise ValueError(f"{what} must be (host, port), got {value!r}")
    host, port = value
    if not isinstance(host, str) or not host:
        raise ValueError(f"{what}: host must be a non-empty string, got {host!r}")
    if isinstance(port, bool) or not isinstance(port, int) or not (0 <= port <= 65535):
        raise ValueError(f"{what}: port must be 0..65535, got {port!r}")
    return (host, port)


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """Everything a mock vehicle is started with (validated; times in simulated seconds)."""

    dialect: str = "ardupilot"
    sysid: int = 1
    compid: int = 1
    home: tuple[float, float, float, float] = DEFAULT_HOME  # lat_deg, lon_deg, alt_m (AMSL), heading_deg
    speedup: float = 1.0
    out: Any = None          # (host, port), a tuple of them, or None
    listen: Address | None = None
    fences_path: str | None = None
    log_path: str | None = None
    loss: float = 0.0
    latency_ms: float = 0.0
    outage: tuple[float, float] | None = None  # (start_s, duration_s)
    reject_arm: bool = False
    gps_glitch_at_s: float | None = None
    signing_key: bytes | None = None
    require_signing: bool = False
    seed: int = 0
    ideal: bool = False                 # exact tracking, no EKF noise (sim/tracking.py)
    fence_capacity: int | None = None   # fence items accepted; None = the dialect's (70 / 64)
    params: dict[str, float] = field(default_factory=dict, hash=False)
    signing_state_path: str | None = None   # per-key signing timestamps survive a restart (sim/signing.py)
    max_peers: int = MAX_PEERS              # answered non---out addresses at most (sim/peers.py)
    track_max_samples: int = TRACK_MAX_SAMPLES  # in-memory truth track length (ring buffer)

    def __post_init__(self) -> None:
        get_dialect(self.dialect)
        fc = self.fence_capacity
        if fc is not None and (isinstance(fc, bool) or not isinstance(fc, int) or fc < 0):
            raise ValueError(f"fence_capacity must be an int >= 0 or None, got {fc!r}")
        for name in ("sysid", "compid"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not (1 <= v <= 255):
                raise ValueError(f"{name} must be an int in 1..255, got {v!r}")
        if len(self.home) != 4 or not all(math.isfinite(float(x)) for x in self.home):
            raise ValueError(f"home must be (lat_deg, lon_deg, alt_m, heading_deg), got {self.home!r}")
        lat, lon, _, _ = self.home
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise ValueError(f"home lat/lon out of range: {self.home!r}")
        object.__setattr__(self, "home", tuple(float(x) for x in self.home))
        if not (math.isfinite(self.speedup) and 0 < self.speedup <= 1000):
            raise ValueError(f"speedup must be in (0, 1000], got {self.speedup!r}")
        outs: tuple[Address, ...]
        if self.out is None:
            outs = ()
        elif isinstance(self.out, (tuple, list)) and len(self.out) == 2 and isinstance(self.out[0], str):
            outs = (_addr(self.out, "out"),)
        else:
            outs = tuple(_addr(o, "out") for o in self.out)
        for host, port in outs:
            if port == 0:
                raise ValueError("out port must not be 0")
        object.__setattr__(self, "out", outs if len(outs) != 1 else outs[0])
        if self.listen is not None:
            object.__setattr__(self, "listen", _addr(self.listen, "listen"))
        if not (0.0 <= self.loss <= 1.0):
            raise ValueError(f"loss must be in [0, 1], got {self.loss!r}")
        if not (math.isfinite(self.latency_ms) and self.latency_ms >= 0):
            raise ValueError(f"latency_ms must be >= 0, got {self.latency_ms!r}")
        if self.outage is not None:
            start, dur = self.outage
            if not (math.isfinite(start) and start >= 0 and math.isfinite(dur) and dur > 0):
                raise ValueError(f"outage must be (start_s >= 0, duration_s > 0), got {self.outage!r}")
        if self.gps_glitch_at_s is not None and not (math.isfinite(self.gps_glitch_at_s) and self.gps_glitch_at_s >= 0):
            raise ValueError(f"gps_glitch_at_s must be >= 0, got {self.gps_glitch_at_s!r}")
        if self.signing_key is not None:
            if not isinstance(self.signing_key, (bytes, bytearray)) or len(self.signing_key) != 32:
                raise ValueError("signing_key must be 32 bytes")
            object.__setattr__(self, "signing_key", bytes(self.signing_key))
        if self.require_signing and self.signing_key is None:
            raise ValueError("require_signing needs a signing_key")
        if self.signing_state_path is not None and self.signing_key is None:
            raise ValueError("signing_state_path needs a signing_key")
        for name in ("max_peers", "track_max_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "max_peers" else 1):
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        for k, v in self.params.items():
            if not isinstance(k, str) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"params: {k!r}={v!r} is not NAME=finite number")

    @property
    def out_targets(self) -> tuple[Address, ...]:
        """The --out targets as a tuple (possibly empty)."""
        if not self.out:
            return ()
        if isinstance(self.out[0], str):
            return (self.out,)  # type: ignore[return-value]
        return tuple(self.out)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """A snapshot of the true state (local NED relative to the EKF origin = home)."""

    time_s: float
    north_m: float
    east_m: float
    down_m: float
    vn: float
    ve: float
    vd: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    rel_alt_m: float
    yaw_deg: float
    armed: bool
    mode: str
    landed: bool
    landed_state: int
    breach_count: int
    in_breach: bool


@dataclass(slots=True)
class _Target:
    """Guided/offboard target in local NED. kind: 'pos' | 'vel'."""

    kind: str
    n: float = 0.0
    e: float = 0.0
    d: float = 0.0
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    yaw: float | None = None
    t_s: float = 0.0
    type_mask: int = 0


class _Sink:
    """File-like object that keeps the last packed frame (the codec's `send` writes here)."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, vehicle: "MockVehicle"):
        self._vehicle = vehicle

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._vehicle._on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable etc.
        self._vehicle.counters["tx_errors"] += 1


# =============================================================================================


class MockVehicle:
    """A SITL-style multicopter. Use `async with MockVehicle(cfg) as v:` or `with ...run_in_thread() as v:`."""

    def __init__(self, config: VehicleConfig):
        self.config = config
        self.dialect: Dialect = get_dialect(config.dialect)
        lat, lon, alt, hdg = config.home
        self.origin = Origin(lat, lon, alt)
        self._home_yaw_rad = math.radians(hdg)
        defaults = dict(PX4_DEFAULTS if self.dialect.is_px4 else ARDUPILOT_DEFAULTS)
        defaults.update(extra_defaults(self.dialect.name))  # takeoff/land/stick profiles (sim/flight_profiles.py)
        sys_param = "MAV_SYS_ID" if self.dialect.is_px4 else "SYSID_THISMAV"
        defaults[sys_param] = (config.sysid, defaults[sys_param][1])
        self.params = ParamStore(defaults, self.dialect.params_bytewise, config.params)
        self.faults = Faults(loss=config.loss, latency_ms=config.latency_ms, reject_arm=config.reject_arm,
                             gps_glitch_at_s=config.gps_glitch_at_s, rng=np.random.default_rng(config.seed))
        if config.outage is not None:
            self.faults.add_outage(*config.outage)
        self.counters: dict[str, int] = {k: 0 for k in (
            "rx_datagrams", "rx_bytes", "rx_messages", "rx_bad_crc", "rx_garbage_bytes", "rx_truncated",
            "rx_bad_length", "rx_bad_other", "rx_unknown", "rx_unsigned_rejected", "rx_not_for_us",
            "rx_handler_errors", "tx_messages", "tx_datagrams", "tx_errors", "dropped_by_loss",
            "dropped_by_outage", "commands", "setpoints", "setpoints_rejected", "targets_implausible",
            "params_refused")}

        # codecs: one encoder (owns seq and outgoing signing), one robust decoder
        self._sink = _Sink()
        self._mav = mavlink.MAVLink(self._sink, srcSystem=config.sysid, srcComponent=config.compid)
        self._rx = mavlink.MAVLink(None, srcSystem=config.sysid, srcComponent=config.compid)
        self._rx.robust_parsing = True
        self._signer: SigningGuard | None = None
        if config.signing_key is not None:
            # pymavlink's own check records a stream's timestamp before the signature is verified;
            # the guard verifies first and persists the timestamps (sim/signing.py)
            self._signer = SigningGuard(config.signing_key, config.signing_state_path)
            self._signer.install(self._mav, sign_outgoing=True)
            self._signer.install(self._rx)
            self._rx.signing.allow_unsigned_callback = self._allow_unsigned

        # fences and missions
        self.fence = FenceMonitor()
        self.missions = MissionServer(self._mav, self._send_msg, allow_float_requests=not self.dialect.is_px4,
                                      on_commit=self._on_mission_commit, on_no_space=self._on_no_space,
                                      capacity={MAV_MISSION_TYPE_FENCE: self.fence_capacity})
        if config.fences_path is not None:
            zones = load_fence_file(config.fences_path, self.origin)
            self._install_fence(zones, update_list=True)

        # simulation state (single writer: the simulation loop and the message handlers, one thread)
        self._limits = dyn.Limits()
        # realism (issue 10): tracking error + EKF noise, ArduCopter profiles, PX4 failsafe and extras
        self._tracker = Tracker(profile_for(self.dialect.name, config.ideal),
                                np.random.default_rng([config.seed, 1]), PHYSICS_DT_S)
        self._shaper = Shaper(self.dialect.name, self.params, self._tracker)
        self._px4_fs = Px4Failsafe(set_mode=lambda m, r: self._set_mode(m, reason=r), disarm=self._disarm,
                                   notify=lambda text: self._statustext(text, M.MAV_SEVERITY_CRITICAL))
        self._gcs_peers = GcsPeers()
        self._px4_extras = Px4Extras()
        self._unsupported_ids = (frozenset() if self.dialect.streams_fence_status
                                 else frozenset({M.MAVLINK_MSG_ID_FENCE_STATUS}))
        self._pm = dyn.PointMass(yaw_rad=self._home_yaw_rad)
        self._sim_time_s = 0.0
        self._armed = False
        self._mode = self.dialect.boot_mode
        self._hold_point = (0.0, 0.0, 0.0)
        self._target: _Target | None = None         # guided/offboard target (active in GUIDED behaviour)
        self._offboard_sp: _Target | None = None     # PX4: last offboard setpoint (proof of life)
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
        self._snapshot = self._make_snapshot()
        self._track: deque[tuple[float, float, float, float]] = deque(maxlen=config.track_max_samples)
        self._next_log_s = 0.0

        # streams: msg id -> interval (sim s) or None (off)
        self._intervals: dict[int, float | None] = {mid: 1.0 / hz for mid, hz in DEFAULT_RATES_HZ.items()}
        self._intervals[NOT_STREAMED_BY[self.dialect.name]] = None
        for mid in self._unsupported_ids:
            self._intervals.pop(mid, None)
        self._next_due: dict[int, float] = {}
        self._last_sent_wall: dict[int, float] = {}

        # I/O
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread: int | None = None
        self._transport: asyncio.DatagramTransport | None = None
        self._task: asyncio.Task | None = None
        self._timers: set[asyncio.TimerHandle] = set()
        self._peers = PeerTable(config.max_peers, PEER_TIMEOUT_WALL_S)  # only senders of valid MAVLink
        self._peer_ids: dict[Address, tuple[int, int]] = {}
        self._t0_wall = 0.0
        self._log: TruthLog | None = None
        self._closed = False

    # ---------------------------------------------------------------------------------------
    # lifecycle

    async def __aenter__(self) -> "MockVehicle":
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._loop_thread = threading.get_ident()
        bind = self.config.listen
        if bind is None:
            outs = self.config.out_targets
            loopback = all(h.startswith("127.") or h == "localhost" for h, _ in outs)
            bind = ("127.0.0.1" if loopback else "0.0.0.0", 0)
        if self.config.log_path is not None:
            self._log = TruthLog(self.config.log_path)
            self._log.write({"event": "start", "dialect": self.dialect.name, "sysid": self.config.sysid,
                             "frame": "local_ned", "origin": "home", "origin_lat_deg": self.origin.lat_deg,
                             "origin_lon_deg": self.origin.lon_deg, "origin_alt_m": self.origin.alt_m,
                             "rate_hz": LOG_RATE_HZ, "speedup": self.config.speedup,
                             "zones": len(self.fence.zones)})
        try:
            self._transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), local_addr=bind)
        except OSError:
            if self._log is not None:
                self._log.close()
            raise
        self._t0_wall = loop.time()
        self._task = loop.create_task(self._run(), name=f"sim-vehicle-{self.config.sysid}")
        log.info("mock %s vehicle sysid %d listening on %s:%d, out %s", self.dialect.name, self.config.sysid,
                 *self.listen_address, self.config.out_targets or "none")
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Stop the simulation loop, cancel pending timers, close the socket and the log (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        for h in list(self._timers):
            h.cancel()
        self._timers.clear()
        if self._transport is not None:
            self._transport.close()
        if self._signer is not None:
            self._signer.close()
        if self._log is not None:
            self._log.write({"event": "stop", "t_s": self._sim_time_s, "breach_count": self.fence.breach_count})
            self._log.close()

    def run_in_thread(self) -> "_ThreadRunner":
        """Context manager running this vehicle in its own event loop on a background thread."""
        return _ThreadRunner(self)

    # ---------------------------------------------------------------------------------------
    # public API

    @property
    def listen_address(self) -> Address:
        if self._transport is None:
            raise RuntimeError("vehicle not started")
        host, port = self._transport.get_extra_info("sockname")[:2]
        return (host, port)

    @property
    def state(self) -> VehicleState:
        return self._snapshot

    @property
    def breach_count(self) -> int:
        return self.fence.breach_count

    @property
    def track(self) -> list[tuple[float, float, float, float]]:
        """(t_s, north_m, east_m, down_m) at LOG_RATE_HZ of simulated time."""
        return list(self._track)

    @property
    def peers(self) -> list[Address]:
        """Addresses answered besides the --out targets (senders of valid MAVLink, capped)."""
        return list(self._peers)

    @property
    def signing(self) -> SigningGuard | None:
        """The signature checker (counts, streams), None without a signing key."""
        return self._signer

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
        self._call_in_loop(lambda: self._set_mode(mode, reason="pilot"))

    def set_param(self, name: str, value: float) -> None:
        self._call_in_loop(lambda: self.params.set(name, value))

    async def wait_until(self, predicate: Callable[[VehicleState], bool], timeout_s: float = 30.0) -> VehicleState:
        """Wait (wall clock) until predicate(state) holds; raises TimeoutError."""
        async with asyncio.timeout(timeout_s):
            while True:
                s = self._snapshot
                if predicate(s):
                    return s
                await asyncio.sleep(0.01)

    def wait_until_blocking(self, predicate: Callable[[VehicleState], bool], timeout_s: float = 30.0) -> VehicleState:
        """Blocking variant of wait_until for a vehicle run with run_in_thread()."""
        deadline = time.monotonic() + timeout_s
        while True:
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
    # transport

    def _signing_now(self) -> int:
        return int((time.time() - SIGNING_EPOCH_S) * 100_000)

    def _allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        return not (self.config.require_signing and msg_id in PROTECTED_MSG_IDS)

    def _targets(self) -> list[Address]:
        targets = list(self.config.out_targets)
        for a in self._peers:
            if a not in targets:
                targets.append(a)
        return targets

    def _send_msg(self, msg: Any, only: Callable[[Address], bool] | None = None) -> None:
        """Encode and send one message to every target (the --out targets and every live peer),
        or to those for which only(addr) holds (PX4's STATUSTEXT goes to ground stations only)."""
        if self._transport is None or self._transport.is_closing():
            return
        if self._signer is not None:
            self._mav.signing.timestamp = self._signer.outgoing_timestamp(self._mav.signing.timestamp)
        self._mav.send(msg)
        data = self._sink.data
        self.counters["tx_messages"] += 1
        if self.faults.in_outage(self._sim_time_s):
            self.counters["dropped_by_outage"] += 1
            return
        delay_s = self.faults.latency_ms / 1000.0
        for addr in self._targets():
            if only is not None and not only(addr):
                continue
            if self.faults.drop():
                self.counters["dropped_by_loss"] += 1
                continue
            if delay_s > 0:
                self._later(delay_s, self._sendto, data, addr)
            else:
                self._sendto(data, addr)

    def _sendto(self, data: bytes, addr: Address) -> None:
        if self._transport is None or self._transport.is_closing():
            return
        try:
            self._transport.sendto(data, addr)
            self.counters["tx_datagrams"] += 1
        except OSError:
            self.counters["tx_errors"] += 1

    def _later(self, delay_s: float, fn: Callable[..., None], *args: Any) -> None:
        assert self._loop is not None
        holder: list[asyncio.TimerHandle] = []

        def fire() -> None:
            self._timers.discard(holder[0])
            fn(*args)

        h = self._loop.call_later(delay_s, fire)
        holder.append(h)
        self._timers.add(h)

    def _on_datagram(self, data: bytes, addr: Address) -> None:
        self.counters["rx_datagrams"] += 1
        self.counters["rx_bytes"] += len(data)
        if self.faults.in_outage(self._sim_time_s):
            self.counters["dropped_by_outage"] += 1
            return
        if self.faults.drop():
            self.counters["dropped_by_loss"] += 1
            return
        delay_s = self.faults.latency_ms / 1000.0
        if delay_s > 0:
            self._later(delay_s, self._process_datagram, data, addr)
        else:
            self._process_datagram(data, addr)

    def _process_datagram(self, data: bytes, addr: Address) -> None:
        if self._closed:
            return
        rx = self._rx
        rx.buf = bytearray()
        rx.buf_index = 0
        rx.expected_length = mavlink.HEADER_LEN_V1 + 2
        rx.have_prefix_error = False
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception as exc:  # the codec must never take the vehicle down
            log.debug("parser error from %s: %s", addr, exc)
            self.counters["rx_bad_other"] += 1
            msgs = []
        if rx.buf_len() > 0:
            self.counters["rx_truncated"] += 1
        for msg in msgs:
            try:
                self._classify_and_handle(msg, addr)
            except Exception:
                self.counters["rx_handler_errors"] += 1
                log.exception("error handling %s from %s", msg.get_type(), addr)
        if msgs:
            self._snapshot = self._make_snapshot()  # a state read after an ACK reflects the command

    def _classify_and_handle(self, msg: Any, addr: Address) -> None:
        if isinstance(msg, mavlink.MAVLink_bad_data):
            reason = str(getattr(msg, "reason", ""))
            if "Bad prefix" in reason or "invalid MAVLink prefix" in reason:
                self.counters["rx_garbage_bytes"] += len(msg.data)
            elif "CRC" in reason:
                self.counters["rx_bad_crc"] += 1
            elif "signature" in reason.lower():
                self.counters["rx_unsigned_rejected"] += 1
            elif "length" in reason:
                self.counters["rx_bad_length"] += 1
            else:
                self.counters["rx_bad_other"] += 1
            return
        if isinstance(msg, mavlink.MAVLink_unknown):
            self.counters["rx_unknown"] += 1
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src[0] == 0:
            self.counters["rx_bad_other"] += 1
            return
        self.counters["rx_messages"] += 1
        if msg.get_msgId() == M.MAVLINK_MSG_ID_HEARTBEAT:
            self._gcs_peers.note_heartbeat(addr, msg.type)  # which links hear PX4's STATUSTEXT
        # a peer only after a valid message, capped; with --require-signing the codec has already
        # dropped every protected message that is not validly signed (sim/peers.py)
        if self._peers.heard(addr, time.monotonic()):
            self._peer_ids[addr] = src
        self._handle(msg, src)

    # ---------------------------------------------------------------------------------------
    # simulation loop

    async def _run(self) -> None:
        assert self._loop is not None
        loop = self._loop
        speedup = self.config.speedup
        # At most MAX_CATCHUP_S of simulated time per tick: after the host stalls, incoming
        # datagrams (setpoints) are read between ticks instead of the vehicle living through a
        # second of silence at once and declaring an offboard loss. When it cannot keep up,
        # simulated time slows down, as lockstep SITL does.
        max_steps = max(1, int(round(MAX_CATCHUP_S / PHYSICS_DT_S)))
        tick_s = max(TICK_WALL_S, min(4 * TICK_WALL_S, PHYSICS_DT_S / speedup))  # ~one physics step per tick
        while True:
            await asyncio.sleep(tick_s)
            target_s = (loop.time() - self._t0_wall) * speedup
            steps = 0
            try:
                while self._sim_time_s + PHYSICS_DT_S <= target_s + 1e-9 and steps < max_steps:
                    self._physics_step()
                    steps += 1
            except Exception:
                self.counters["sim_errors"] = self.counters.get("sim_errors", 0) + 1
                log.exception("simulation step failed")
                self._sim_time_s = round(self._sim_time_s + PHYSICS_DT_S, 9)
            if steps == max_steps:  # behind: slow simulated time down rather than jump
                self._t0_wall = loop.time() - self._sim_time_s / speedup
            try:
                self._periodic()
            except Exception:
                log.exception("periodic work failed")

    def _physics_step(self) -> None:
        t = self._sim_time_s
        self._failsafes(t)
        shape_in = ShapeInputs(t, self._mode, self._armed, self._pm, self._takeoff_alt_m is not None)
        cmd = self._shaper.shape(shape_in, self._controller(t))  # as the real autopilot flies it
        limits = self._current_limits()
        was_on_ground = self._pm.on_ground
        self._pm = dyn.step(self._pm, cmd, limits, PHYSICS_DT_S, self._tracker.lag_s)
        self._tracker.advance()
        self._sim_time_s = t = round(t + PHYSICS_DT_S, 9)
        pm = self._pm
        if not pm.on_ground:
            self._flew_since_arm = self._flew_since_arm or self._armed
            self._ground_since_s = None
            if self._takeoff_alt_m is not None and -pm.down_m >= self._takeoff_alt_m - 0.3:
                self._takeoff_done()
        elif not was_on_ground:
            self._ground_since_s = t
            self._ap_flying = False
            self._on_touchdown()
        if pm.on_ground and self._ground_since_s is None:
            self._ground_since_s = t
        self._auto_disarm(t)
        for b in self.fence.update(t, pm.north_m, pm.east_m):
            self._on_breach(b)
        if self._armed:
            self._battery_pct = max(0.0, self._battery_pct - PHYSICS_DT_S / 12.0)  # 5 %/min: ~20 min endurance
        if t + 1e-9 >= self._next_log_s:
            self._next_log_s += 1.0 / LOG_RATE_HZ
            self._snapshot = self._make_snapshot()
            self._track.append((t, pm.north_m, pm.east_m, pm.down_m))
            if self._log is not None:
                s = self._snapshot
                self._log.write({"t_s": round(t, 3), "north_m": s.north_m, "east_m": s.east_m, "down_m": s.down_m,
                                 "vn": s.vn, "ve": s.ve, "vd": s.vd, "lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
                                 "alt_m": s.alt_m, "armed": s.armed, "mode": s.mode, "landed": s.landed,
                                 "breach_count": s.breach_count, "in_breach": s.in_breach})

    def _periodic(self) -> None:
        self._snapshot = self._make_snapshot()
        now_wall = time.monotonic()
        for addr in self._peers.expire(now_wall):
            self._peer_ids.pop(addr, None)
        if self._signer is not None:
            self._signer.tick()
        self.missions.tick(now_wall)
        t = self._sim_time_s
        edge = self.faults.glitch_edge(t)
        if edge is not None:  # ArduCopter events.cpp gpsglitch_check texts; PX4 reports the position jump
            if self.dialect.is_px4:
                text = "Preflight Fail: GPS position jump" if edge == "start" else None  # PX4: no "cleared" text
            else:
                text = "GPS Glitch or Compass error" if edge == "start" else "Glitch cleared"
            if text is not None:
                self._statustext(text, M.MAV_SEVERITY_CRITICAL)
            if self._log is not None:
                self._log.write({"event": "gps_glitch", "t_s": t, "state": edge})
        min_wall_gap = 1.0 / MAX_WALL_RATE_HZ
        for mid, interval in self._intervals.items():
            if interval is None:
                continue
            due = self._next_due.get(mid, 0.0)
            if t + 1e-9 < due or now_wall - self._last_sent_wall.get(mid, -1e9) < min_wall_gap:
                continue
            self._next_due[mid] = max(due + interval, t) if due + interval > t - interval else t + interval
            self._last_sent_wall[mid] = now_wall
            self._send_message_id(mid)
        if self.dialect.is_px4:  # ids 8, 380, 411, 436 that ardupilotmega does not know (sim/events.py)
            for mid in self._px4_extras.due(t):
                self._send_msg(self._px4_extra(mid))

    def _make_snapshot(self) -> VehicleState:
        pm = self._pm
        lat, lon, alt = pymap3d.ned2geodetic(pm.north_m, pm.east_m, pm.down_m,
                                             self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m)
        return VehicleState(
            time_s=self._sim_time_s, north_m=pm.north_m, east_m=pm.east_m, down_m=pm.down_m,
            vn=pm.vn_mps, ve=pm.ve_mps, vd=pm.vd_mps, lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt),
            rel_alt_m=-pm.down_m, yaw_deg=math.degrees(pm.yaw_rad) % 360.0, armed=self._armed, mode=self._mode,
            landed=pm.on_ground, landed_state=self._landed_state(), breach_count=self.fence.breach_count,
            in_breach=self.fence.breached)

    # ---------------------------------------------------------------------------------------
    # flight logic

    def _current_limits(self) -> dyn.Limits:
        p = self.params
        if self.dialect.is_px4:
            vmax = p.get("MPC_XY_VEL_MAX", 5.0)
            climb, descent = p.get("MPC_Z_VEL_MAX_UP", 2.5), p.get("MPC_Z_VEL_MAX_DN", 1.5)
            accel = p.get("MPC_ACC_HOR", 2.5)
            land = p.get("MPC_LAND_SPEED", 1.5)
        else:
            vmax = p.get("WPNAV_SPEED", 500.0) / 100.0
            climb, descent = p.get("WPNAV_SPEED_UP", 250.0) / 100.0, p.get("WPNAV_SPEED_DN", 150.0) / 100.0
            accel = p.get("WPNAV_ACCEL", 250.0) / 100.0
            land = p.get("LAND_SPEED", 150.0) / 100.0
        if self._speed_override_mps is not None:
            vmax = self._speed_override_mps
        fix = lambda v, d: v if (math.isfinite(v) and v > 0) else d  # noqa: E731
        lim = (fix(vmax, 5.0), fix(accel, 2.5), fix(climb, 2.5), fix(descent, 1.5), fix(land, 1.5))
        if getattr(self, "_limits_key", None) != lim:
            self._limits_key = lim
            self._limits = dyn.Limits(max_speed_h_mps=lim[0], max_accel_h_mps2=lim[1], max_climb_mps=lim[2],
                                      max_descent_mps=lim[3], land_speed_mps=lim[4])
        return self._limits

    def _controller(self, t: float) -> dyn.Command:
        pm = self._pm
        if not self._armed:
            return dyn.Idle()
        beh = self.dialect.behaviour(self._mode)
        if self._takeoff_alt_m is not None and beh in (GUIDED, TAKEOFF, MISSION):
            if beh != GUIDED or self._target is None or self._target.kind == "takeoff":
                hn, he, _ = self._hold_point
                return dyn.GoTo(hn, he, -self._takeoff_alt_m)
        if beh == HOLD:
            hn, he, hd = self._hold_point
            return dyn.GoTo(hn, he, hd)
        if beh == LAND:
            hn, he, _ = self._hold_point
            return dyn.Land(hn, he)
        if beh == TAKEOFF:  # PX4 AUTO.TAKEOFF without a pending altitude: hold
            hn, he, hd = self._hold_point
            return dyn.GoTo(hn, he, hd)
        if beh == RTL:
            return self._rtl_command()
        if beh == MISSION:
            return self._mission_command(t)
        # GUIDED / OFFBOARD
        if not self.dialect.is_px4 and pm.on_ground and not self._ap_flying:
            return dyn.GoTo(pm.north_m, pm.east_m, 0.0)  # ArduPilot needs NAV_TAKEOFF first
        tg = self._target
        if tg is None or tg.kind == "takeoff":
            hn, he, hd = self._hold_point
            return dyn.GoTo(hn, he, hd)
        if tg.kind == "vel":
            if not self.dialect.is_px4 and t - tg.t_s > self.params.get("GUID_TIMEOUT", 3.0):
                return dyn.Velocity(0.0, 0.0, 0.0, tg.yaw)
            return dyn.Velocity(tg.vn, tg.ve, tg.vd, tg.yaw)
        # The position controller acts on the EKF's estimate, not the truth: during a GPS glitch the
        # estimate is off by the glitch, and the vehicle flies so that the *estimate* reaches the target.
        dn, de = self.faults.gps_offset_ne_m(t)
        return dyn.GoTo(tg.n - dn, tg.e - de, tg.d, tg.yaw)

    def _landed_state(self) -> int:
        pm = self._pm
        if pm.on_ground:
            return LANDED_ON_GROUND
        beh = self.dialect.behaviour(self._mode)
        if self._takeoff_alt_m is not None:
            return LANDED_TAKEOFF
        if beh == LAND or (beh == RTL and self._rtl_phase == 3):
            return LANDED_LANDING
        return LANDED_IN_AIR

    def _capture_hold(self, stopping_point: bool = False) -> None:
        """Hold here, or (stopping_point) where braking at the acceleration limit ends, as LOITER/BRAKE do."""
        pm = self._pm
        if not stopping_point or pm.on_ground:
            self._hold_point = (pm.north_m, pm.east_m, pm.down_m)
            return
        lim = self._limits
        k_h = 1.0 / (2.0 * lim.max_accel_h_mps2)
        k_v = 1.0 / (2.0 * lim.max_accel_v_mps2)
        sp_h = math.hypot(pm.vn_mps, pm.ve_mps)
        d = pm.down_m + pm.vd_mps * abs(pm.vd_mps) * k_v
        self._hold_point = (pm.north_m + pm.vn_mps * sp_h * k_h, pm.east_m + pm.ve_mps * sp_h * k_h, min(d, 0.0))

    def _set_mode(self, mode: str, reason: str = "") -> None:
        if mode == self._mode:
            return
        old = self._mode
        self._mode = mode
        beh = self.dialect.behaviour(mode)
        self._capture_hold(stopping_point=True)
        self._takeoff_alt_m = None  # a takeoff belongs to the mode that started it
        if beh == GUIDED:
            self._target = self._offboard_sp if self.dialect.is_px4 else None
        if beh == RTL:
            self._rtl_phase = 0
            if self.dialect.is_px4:
                self._rtl_alt_m = max(-self._pm.down_m, self.params.get("RTL_RETURN_ALT", 30.0))
            else:
                self._rtl_alt_m = max(-self._pm.down_m, self.params.get("RTL_ALT", 1500.0) / 100.0)
        if beh == MISSION and old != mode:
            self._mission_wait_until_s = None
        log.info("mode %s -> %s%s", old, mode, f" ({reason})" if reason else "")
        if self._log is not None:
            self._log.write({"event": "mode", "t_s": self._sim_time_s, "from": old, "to": mode, "reason": reason})
        self._px4_fs.on_mode_change(mode, reason)
        self._state_changed()

    def _takeoff_done(self) -> None:
        alt = self._takeoff_alt_m or 0.0
        self._takeoff_alt_m = None
        pm = self._pm
        self._hold_point = (pm.north_m, pm.east_m, -alt)
        if self._target is not None and self._target.kind == "takeoff":
            pm = self._pm
            self._target = _Target("pos", pm.north_m, pm.east_m, -alt, t_s=self._sim_time_s, type_mask=0x0DF8)
        if self._mode == "AUTO.TAKEOFF":
            self._set_mode("AUTO.LOITER", reason="takeoff complete")

    def _on_touchdown(self) -> None:
        self._takeoff_alt_m = None
        self._capture_hold()
        if self._log is not None:
            self._log.write({"event": "touchdown", "t_s": self._sim_time_s})

    def _auto_disarm(self, t: float) -> None:
        if not self._armed or not self._pm.on_ground or self._ground_since_s is None:
            return
        if self._takeoff_alt_m is not None:
            return
        beh = self.dialect.behaviour(self._mode)
        if self.dialect.is_px4:
            if beh == GUIDED and self._target is not None and self._target.kind == "pos" and self._target.d < -0.5:
                return  # offboard setpoint above ground: about to take off
            delay = self.params.get("COM_DISARM_LAND" if self._flew_since_arm else "COM_DISARM_PRFLT", 2.0)
        else:
            delay = 1.0 if (beh in (LAND, RTL) or self._flew_since_arm) else self.params.get("DISARM_DELAY", 10.0)
        if delay > 0 and t - self._ground_since_s >= delay:
            self._disarm("auto disarm after landing" if self._flew_since_arm else "auto disarm (not flying)")

    def _arm(self, force: bool) -> int:
        if self._armed:
            return MAV_RESULT_ACCEPTED
        reason = None
        if not force:
            if self.faults.reject_arm:
                reason = "Arming denied (injected fault)"
            elif self.faults.gps_glitching(self._sim_time_s):
                reason = "PreArm: GPS glitch" if not self.dialect.is_px4 else "Arming denied: GPS position jump"
            elif not self.dialect.allows_arming(self._mode):
                reason = f"Arming denied: mode {self._mode} not armable" if self.dialect.is_px4 else \
                    "PreArm: Mode not armable"
            elif self.dialect.is_px4 and self._mode == "OFFBOARD" and not self._setpoints_fresh(0.5):
                reason = "Arming denied: no offboard setpoints"
        if reason is not None:
            self._statustext(reason, M.MAV_SEVERITY_CRITICAL)
            return MAV_RESULT_TEMPORARILY_REJECTED if self.dialect.is_px4 else MAV_RESULT_FAILED
        self._armed = True
        self._flew_since_arm = False
        self._ap_flying = False
        self._ground_since_s = self._sim_time_s if self._pm.on_ground else None
        self._capture_hold()
        self._statustext("Arming motors" if not self.dialect.is_px4 else "Armed by external command",
                         M.MAV_SEVERITY_INFO)
        if self._log is not None:
            self._log.write({"event": "armed", "t_s": self._sim_time_s})
        self._state_changed()
        return MAV_RESULT_ACCEPTED

    def _disarm(self, reason: str = "", force: bool = True) -> int:
        if not self._armed:
            return MAV_RESULT_ACCEPTED
        if not force and not self._pm.on_ground:
            self._statustext("Disarming denied: not landed", M.MAV_SEVERITY_CRITICAL)
            return MAV_RESULT_FAILED if not self.dialect.is_px4 else MAV_RESULT_DENIED
        self._armed = False
        self._takeoff_alt_m = None
        self._target = None
        self._gcs_failsafe = False
        self._statustext("Disarming motors" if not self.dialect.is_px4 else "Disarmed", M.MAV_SEVERITY_INFO)
        if self._log is not None:
            self._log.write({"event": "disarmed", "t_s": self._sim_time_s, "reason": reason})
        self._state_changed()
        return MAV_RESULT_ACCEPTED

    def _rtl_command(self) -> dyn.Command:
        pm = self._pm
        alt = self._rtl_alt_m
        if self._rtl_phase == 0:  # climb
            if -pm.down_m >= alt - 0.3 or pm.on_ground and not self._armed:
                self._rtl_phase = 1
            else:
                return dyn.GoTo(self._hold_point[0], self._hold_point[1], -alt)
        if self._rtl_phase == 1:  # return at altitude
            if math.hypot(pm.north_m, pm.east_m) < 0.5:
                self._rtl_phase = 3
            else:
                return dyn.GoTo(0.0, 0.0, -alt)
        return dyn.Land(0.0, 0.0)

    def _setpoints_fresh(self, window_s: float) -> bool:
        return self._sim_time_s - self._last_setpoint_s <= window_s

    # ---- missions (AUTO) ------------------------------------------------------------------
    def _mission_items(self) -> list[MissionItem]:
        return self.missions.lists[MAV_MISSION_TYPE_MISSION]

    def _item_target(self, it: MissionItem) -> tuple[float, float, float]:
        pm = self._pm
        if it.frame in (1, 7, 8, 9):
            return (it.x / 1e4, it.y / 1e4, it.z)
        lat, lon = it.lat_deg, it.lon_deg
        if it.x == 0 and it.y == 0:
            n, e = pm.north_m, pm.east_m
        else:
            n, e = self.origin.to_ne(lat, lon)
        if it.frame in (0, 5):
            alt_rel = it.z - self.origin.alt_m
        else:
            alt_rel = it.z
        return (n, e, -alt_rel)

    def _mission_command(self, t: float) -> dyn.Command:
        items = self._mission_items()
        pm = self._pm
        while self._mission_idx < len(items):
            it = items[self._mission_idx]
            if not self.dialect.is_px4 and self._mission_idx == 0 and it.command == M.MAV_CMD_NAV_WAYPOINT:
                self._advance_mission(quiet=True)  # ArduPilot: item 0 is home
                continue
            if it.command == M.MAV_CMD_NAV_TAKEOFF:
                alt = it.z if it.frame not in (0, 5) else it.z - self.origin.alt_m
                if -pm.down_m >= alt - 0.5:
                    self._advance_mission()
                    continue
                return dyn.GoTo(self._hold_point[0], self._hold_point[1], -alt)
            if it.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_SPLINE_WAYPOINT):
                n, e, d = self._item_target(it)
                if math.dist((n, e, d), (pm.north_m, pm.east_m, pm.down_m)) < 1.0:
                    hold_s = it.param1 if it.command == M.MAV_CMD_NAV_LOITER_TIME else max(0.0, it.param1)
                    if self._mission_wait_until_s is None:
                        self._mission_wait_until_s = t + (hold_s if math.isfinite(hold_s) else 0.0)
                    if t >= self._mission_wait_until_s:
                        self._mission_wait_until_s = None
                        self._advance_mission()
                        continue
                return dyn.GoTo(n, e, d)
            if it.command == M.MAV_CMD_NAV_LOITER_UNLIM:
                n, e, d = self._item_target(it)
                return dyn.GoTo(n, e, d)
            if it.command == M.MAV_CMD_NAV_LAND:
                if it.x == 0 and it.y == 0:
                    n, e = self._hold_point[0], self._hold_point[1]
                else:
                    n, e, _ = self._item_target(it)
                if math.hypot(n - pm.north_m, e - pm.east_m) > 1.0 and not pm.on_ground:
                    return dyn.GoTo(n, e, pm.down_m)
                self._set_mode(self.dialect.land_mode, reason="mission land")
                self._hold_point = (n, e, pm.down_m)
                return dyn.Land(n, e)
            if it.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                self._set_mode(self.dialect.rtl_mode, reason="mission RTL")
                return self._rtl_command()
            if it.command == M.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0:
                self._speed_override_mps = it.param2
            self._advance_mission(quiet=True)  # DO_* and unknown commands: skip
        # end of mission: hold where we are
        return dyn.GoTo(*self._hold_point)

    def _advance_mission(self, quiet: bool = False) -> None:
        if not quiet:
            self._send_msg(self._mav.mission_item_reached_encode(self._mission_idx))
        self._mission_idx += 1
        self._capture_hold()
        self._send_msg(self._mav.mission_current_encode(self._mission_idx, len(self._mission_items())))

    # ---- fences ---------------------------------------------------------------------------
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
                self._statustext(f"Fence upload rejected: {exc}"[:50], M.MAV_SEVERITY_WARNING)
                return MAV_MISSION_INVALID
            self._install_fence(zones, update_list=False)
            log.info("fence uploaded: %d zones", len(zones))
            if self._log is not None:
                self._log.write({"event": "fence", "t_s": self._sim_time_s, "zones": len(zones)})
        elif mission_type == MAV_MISSION_TYPE_MISSION:
            self._mission_idx = 0
        return MAV_MISSION_ACCEPTED

    def _fence_action_enabled(self) -> int:
        """The configured fence action (0 = none)."""
        if self.dialect.is_px4:
            return int(self.params.get("GF_ACTION", 0))
        if int(self.params.get("FENCE_ENABLE", 0)) == 0:
            return 0
        return int(self.params.get("FENCE_ACTION", 0))

    def _on_breach(self, b: Any) -> None:
        log.info("fence breach #%d at t=%.2f s (%.1f, %.1f) %s", self.fence.breach_count, b.time_s, b.north_m,
                 b.east_m, b.zone)
        if self._log is not None:
            self._log.write({"event": "breach", "t_s": b.time_s, "north_m": b.north_m, "east_m": b.east_m,
                             "zone": b.zone, "kind": b.kind, "breach_count": self.fence.breach_count})
        self._statustext("Fence Breached" if not self.dialect.is_px4 else "Geofence violated",
                         M.MAV_SEVERITY_CRITICAL)
        self._send_message_id(M.MAVLINK_MSG_ID_FENCE_STATUS)
        if not self._armed or self._pm.on_ground:
            return
        action = self._fence_action_enabled()
        if self.dialect.is_px4:
            mode = {2: "AUTO.LOITER", 3: "AUTO.RTL", 5: "AUTO.LAND"}.get(action)
            if action == 4:
                self._disarm("geofence terminate")
        else:
            mode = {1: "RTL", 2: "LAND", 3: "RTL", 4: "BRAKE", 5: "RTL", 6: "BRAKE"}.get(action)
        if mode is not None:
            self._set_mode(mode, reason="fence breach")

    # ---- failsafes ------------------------------------------------------------------------
    def _failsafes(self, t: float) -> None:
        if self.dialect.is_px4:  # offboard loss -> AUTO.RTL -> back to OFFBOARD (sim/px4_failsafe.py)
            self._px4_fs.step(FailsafeInputs(t, self._mode, self._armed, self._pm.on_ground, self._last_setpoint_s,
                                             self.params.get("COM_OF_LOSS_T", 1.0),
                                             int(self.params.get("COM_OBL_RC_ACT", 0))))
        self._battery_failsafe()
        # GCS / companion link loss
        if self._gcs_last_hb_s is None or not self._armed or self._pm.on_ground:
            return
        if self.dialect.is_px4:
            action, timeout = int(self.params.get("NAV_DLL_ACT", 0)), self.params.get("COM_DL_LOSS_T", 10.0)
            modes = {1: "AUTO.LOITER", 2: "AUTO.RTL", 3: "AUTO.LAND"}
            kill = action in (5, 6)
        else:
            action, timeout = int(self.params.get("FS_GCS_ENABLE", 0)), self.params.get("FS_GCS_TIMEOUT", 5.0)
            modes = {1: "RTL", 2: "RTL", 3: "RTL", 4: "RTL", 5: "LAND", 6: "RTL", 7: "BRAKE"}
            kill = False
        if action == 0 or self._gcs_failsafe or t - self._gcs_last_hb_s <= timeout:
            return
        self._gcs_failsafe = True
        self._statustext("GCS Failsafe" if not self.dialect.is_px4 else "Failsafe: no datalink",
                         M.MAV_SEVERITY_CRITICAL)
        if self._log is not None:
            self._log.write({"event": "gcs_failsafe", "t_s": t, "action": action})
        if kill:
            self._disarm("datalink loss")
        elif action in modes:
            self._set_mode(modes[action], reason="GCS failsafe")

    def _battery_failsafe(self) -> None:
        if self._battery_low:
            return
        if self.dialect.is_px4:
            low = self._battery_pct / 100.0 <= self.params.get("BAT_LOW_THR", 0.15)
            action = int(self.params.get("COM_LOW_BAT_ACT", 0))
            modes = {1: "AUTO.RTL", 2: "AUTO.LAND", 3: "AUTO.RTL"}
        else:
            low = self._battery_mv() / 1000.0 <= self.params.get("BATT_LOW_VOLT", 10.5)
            action = int(self.params.get("BATT_FS_LOW_ACT", 0))
            modes = {1: "LAND", 2: "RTL", 3: "RTL", 4: "RTL"}
        if not low:
            return
        self._battery_low = True
        self._statustext("Battery 1 is low" if not self.dialect.is_px4 else "Low battery level!",
                         M.MAV_SEVERITY_CRITICAL)
        if self._log is not None:
            self._log.write({"event": "battery_low", "t_s": self._sim_time_s, "remaining_pct": self._battery_pct})
        if not self._armed or self._pm.on_ground:
            return
        if action == 5 and not self.dialect.is_px4:
            self._disarm("battery failsafe terminate")
        elif action in modes:
            self._set_mode(modes[action], reason="battery failsafe")

    def set_battery(self, remaining_pct: float) -> None:
        """Set the remaining battery capacity (0..100 %); below the low threshold the battery failsafe runs."""
        if not (0.0 <= remaining_pct <= 100.0):
            raise ValueError(f"remaining_pct must be in [0, 100], got {remaining_pct}")

        def apply() -> None:
            self._battery_pct = float(remaining_pct)
            self._battery_low = False
        self._call_in_loop(apply)

    # ---------------------------------------------------------------------------------------
    # message handling

    def _handle(self, msg: Any, src: tuple[int, int]) -> None:
        t = msg.get_type()
        target_sys = getattr(msg, "target_system", None)
        target_comp = getattr(msg, "target_component", None)
        if t != "HEARTBEAT" and ((target_sys is not None and target_sys not in (0, self.config.sysid)) or
                                 (target_comp is not None and target_comp not in (0, self.config.compid))):
            self.counters["rx_not_for_us"] += 1
            return
        handler = self._handlers.get(t)
        if handler is not None:
            handler(self, msg, src)
        elif t.startswith("MISSION_"):
            self.missions.handle(msg, src, time.monotonic())

    def _on_heartbeat(self, msg: Any, src: tuple[int, int]) -> None:
        if self.dialect.is_px4:
            is_gcs = msg.type in (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER) or msg.autopilot == M.MAV_AUTOPILOT_INVALID
        else:
            is_gcs = src[0] == int(self.params.get("SYSID_MYGCS", 255))
        if is_gcs:
            self._gcs_last_hb_s = self._sim_time_s
            if self._gcs_failsafe:
                self._gcs_failsafe = False
                self._statustext("GCS Failsafe Cleared" if not self.dialect.is_px4 else "Data link regained",
                                 M.MAV_SEVERITY_INFO)

    def _on_ping(self, msg: Any, src: tuple[int, int]) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            self._send_msg(self._mav.ping_encode(msg.time_usec, msg.seq, src[0], src[1]))

    def _on_timesync(self, msg: Any, src: tuple[int, int]) -> None:
        if msg.tc1 == 0:
            self._send_msg(self._mav.timesync_encode(int(self._sim_time_s * 1e9), msg.ts1))

    def _on_request_data_stream(self, msg: Any, src: tuple[int, int]) -> None:
        """ArduPilot-style stream groups (MAV_DATA_STREAM_*); rate in Hz, start_stop 0 stops the group."""
        sid = int(msg.req_stream_id)
        if sid == M.MAV_DATA_STREAM_ALL:
            ids = sorted({mid for group in DATA_STREAMS.values() for mid in group})
        else:
            ids = list(DATA_STREAMS.get(sid, ()))
        for mid in ids:
            if not msg.start_stop or msg.req_message_rate == 0:
                self._intervals[mid] = None
            else:
                self._intervals[mid] = 1.0 / float(msg.req_message_rate)
                self._next_due[mid] = self._sim_time_s

    # ---- params -------------------------------------------------------------------------
    def _send_param(self, p: Any) -> None:
        name = p.name.encode("ascii")
        self._send_msg(self._mav.param_value_encode(name, self.params.encode_value(p), p.type, len(self.params),
                                                    self.params.index_of(p.name)))

    def _on_param_request_list(self, msg: Any, src: tuple[int, int]) -> None:
        for name in self.params.names():
            self._send_param(self.params.by_name(name))

    def _on_param_request_read(self, msg: Any, src: tuple[int, int]) -> None:
        if msg.param_index >= 0:
            p = self.params.by_index(msg.param_index)
        else:
            name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else msg.param_id
            p = self.params.by_name(name.rstrip("\x00"))
        if p is not None:
            self._send_param(p)

    def _on_param_set(self, msg: Any, src: tuple[int, int]) -> None:
        name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else msg.param_id
        name = name.rstrip("\x00")
        p = self.params.by_name(name)
        if p is None:
            log.debug("PARAM_SET of unknown parameter %s ignored", name)
            return
        value = self.params.decode_set(p, float(msg.param_value), int(msg.param_type))
        why = self.params.check(p, value)
        if why is not None:  # refused: answer with the unchanged value, as ArduPilot/PX4 do
            self.counters["params_refused"] += 1
            log.warning("PARAM_SET %s = %r refused: %s", name, value, why)
            if name not in self._param_refusals_reported:  # once per parameter: no STATUSTEXT flood
                self._param_refusals_reported.add(name)
                self._statustext(f"{name}: value {why}"[:50], M.MAV_SEVERITY_WARNING)
            self._send_param(p)
            return
        self.params.set(name, value)
        if name in ("FENCE_ENABLE",) and self._log is not None:
            self._log.write({"event": "param", "t_s": self._sim_time_s, "name": name, "value": p.value})
        self._send_param(p)

    # ---- modes --------------------------------------------------------------------------
    def _request_mode(self, mode: str | None) -> int:
        if mode is None:
            return self.dialect.invalid_mode_result  # ArduPilot FAILED, PX4 DENIED
        if mode == self._mode:
            return MAV_RESULT_ACCEPTED
        beh = self.dialect.behaviour(mode)
        if beh == GUIDED and self.dialect.is_px4 and not self._setpoints_fresh(0.5):
            self._statustext("Switching to Offboard is currently not available", M.MAV_SEVERITY_CRITICAL)
            return MAV_RESULT_TEMPORARILY_REJECTED
        if beh == MISSION and not self._mission_items():
            return MAV_RESULT_DENIED if self.dialect.is_px4 else MAV_RESULT_FAILED
        if beh == MISSION:
            self._mission_idx = 0
        self._set_mode(mode, reason="command")
        if beh == TAKEOFF:
            self._takeoff_alt_m = self.params.get("MIS_TAKEOFF_ALT", 2.5)
        return MAV_RESULT_ACCEPTED

    def _on_set_mode(self, msg: Any, src: tuple[int, int]) -> None:
        mode = self.dialect.decode_custom_mode(msg.custom_mode)
        result = self._request_mode(mode)
        self._snapshot = self._make_snapshot()
        if not self.dialect.is_px4:  # ArduPilot ACKs SET_MODE with command = message id 11
            self._send_msg(self._mav.command_ack_encode(M.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, src[0], src[1]))

    # ---- setpoints ----------------------------------------------------------------------
    def _on_setpoint_local(self, msg: Any, src: tuple[int, int]) -> None:
        self.counters["setpoints"] += 1
        pm = self._pm
        frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
        x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
        yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        c, s = math.cos(pm.yaw_rad), math.sin(pm.yaw_rad)
        if frame == M.MAV_FRAME_LOCAL_NED:
            pass
        elif frame == M.MAV_FRAME_LOCAL_OFFSET_NED and not self.dialect.is_px4:
            x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
        elif frame == M.MAV_FRAME_BODY_NED:
            vx, vy = c * vx - s * vy, s * vx + c * vy
            if self.dialect.is_px4:
                x, y = c * x - s * y, s * x + c * y
                x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
        elif frame == M.MAV_FRAME_BODY_OFFSET_NED and not self.dialect.is_px4:
            x, y = c * x - s * y, s * x + c * y
            x, y, z = pm.north_m + x, pm.east_m + y, pm.down_m + z
            vx, vy = c * vx - s * vy, s * vx + c * vy
            if yaw is not None:
                yaw = pm.yaw_rad + yaw
        else:
            self.counters["setpoints_rejected"] += 1
            return
        self._apply_setpoint(mask, x, y, z, vx, vy, vz, yaw)

    def _on_setpoint_global(self, msg: Any, src: tuple[int, int]) -> None:
        self.counters["setpoints"] += 1
        frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
        yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
            alt_rel = msg.alt - self.origin.alt_m
        elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            alt_rel = msg.alt  # flat terrain at home altitude
        else:
            self.counters["setpoints_rejected"] += 1
            return
        lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
        if mask & 7 == 0:
            why = latlon_problem(lat, lon)
            if why is not None:
                self._refuse_target(why)
                return
            n, e = self.origin.to_ne(lat, lon)
        else:
            n = e = 0.0
        self._apply_setpoint(mask, n, e, -alt_rel, msg.vx, msg.vy, msg.vz, yaw)

    def _apply_setpoint(self, mask: int, x: float, y: float, z: float, vx: float, vy: float, vz: float,
                        yaw: float | None) -> None:
        use_pos = mask & 0b111 == 0
        use_vel = mask & 0b111000 == 0
        if not (use_pos or use_vel):
            self.counters["setpoints_rejected"] += 1
            return
        why = position_problem(x, y, z) if use_pos else velocity_problem(vx, vy, vz)
        if why is not None:
            self._refuse_target(why)
            return
        if yaw is not None and not math.isfinite(yaw):
            yaw = None
        t = self._sim_time_s
        if use_pos:
            tg = _Target("pos", x, y, z, vx, vy, vz, yaw, t, mask)
        else:
            tg = _Target("vel", 0.0, 0.0, 0.0, vx, vy, vz, yaw, t, mask)
        if self.dialect.is_px4:
            self._last_setpoint_s = t
            self._offboard_sp = tg
            if self._mode == "OFFBOARD":
                self._target = tg
            return
        # ArduPilot: only in GUIDED; destinations inside the fence are silently rejected
        if self.dialect.behaviour(self._mode) != GUIDED:
            self.counters["setpoints_rejected"] += 1
            return
        if use_pos and self._fence_action_enabled() and self.fence.violates(x, y):
            self.counters["setpoints_rejected"] += 1
            return
        self._last_setpoint_s = t
        if self._takeoff_alt_m is not None and use_pos:
            self._takeoff_alt_m = None  # a new target replaces the takeoff
        self._target = tg

    # ---- commands -----------------------------------------------------------------------
    def _on_command_long(self, msg: Any, src: tuple[int, int]) -> None:
        # COMMAND_LONG positions: PX4 reads param7 as AMSL, ArduPilot maps COMMAND_LONG to GLOBAL_RELATIVE_ALT
        frame = M.MAV_FRAME_GLOBAL if self.dialect.is_px4 else M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        self._command(src, msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
                      msg.param5, msg.param6, msg.param7, is_int=False, frame=frame)

    def _on_command_int(self, msg: Any, src: tuple[int, int]) -> None:
        self._command(src, msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
                      float(msg.x), float(msg.y), msg.z, is_int=True, frame=int(msg.frame))

    def _command(self, src: tuple[int, int], command: int, p1: float, p2: float, p3: float, p4: float,
                 x: float, y: float, z: float, is_int: bool, frame: int) -> None:
        self.counters["commands"] += 1
        follow_up: list[Callable[[], None]] = []
        try:
            result = self._dispatch(command, p1, p2, p3, p4, x, y, z, is_int, frame, follow_up)
        except Exception:
            log.exception("command %d failed", command)
            result = MAV_RESULT_FAILED
        self._snapshot = self._make_snapshot()  # state read after the ACK reflects the command
        self._send_msg(self._mav.command_ack_encode(command, result, 0, 0, src[0], src[1]))
        for fn in follow_up:
            fn()

    def _dispatch(self, cmd: int, p1: float, p2: float, p3: float, p4: float, x: float, y: float, z: float,
                  is_int: bool, frame: int, follow_up: list[Callable[[], None]]) -> int:
        px4 = self.dialect.is_px4
        pm = self._pm
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = abs(p2 - FORCE_MAGIC) < 0.5
            if p1 >= 0.5:
                return self._arm(force)
            return self._disarm("command", force=force)
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(z, frame)
        if cmd == M.MAV_CMD_NAV_LAND:
            if not self._armed:
                return MAV_RESULT_DENIED if px4 else MAV_RESULT_FAILED
            self._set_mode(self.dialect.land_mode, reason="NAV_LAND")
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._set_mode(self.dialect.rtl_mode, reason="NAV_RETURN_TO_LAUNCH")
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
            self._set_mode(self.dialect.hold_mode, reason="NAV_LOITER_UNLIM")
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_MODE:
            return self._request_mode(self.dialect.mode_from_do_set_mode(p2, p3))
        if cmd == M.MAV_CMD_MISSION_START:
            if not self._mission_items():
                return MAV_RESULT_DENIED
            self._mission_idx = int(p1) if math.isfinite(p1) and p1 > 0 else 0
            self._set_mode(self.dialect.mission_mode, reason="MISSION_START")
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_DO_REPOSITION:
            return self._cmd_reposition(p1, p2, p4, x, y, z, is_int, frame)
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(p2) and p2 > 0:
                self._speed_override_mps = float(p2)
            elif math.isfinite(p2) and p2 == -2:
                self._speed_override_mps = None
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_DO_FENCE_ENABLE:
            if px4:
                return MAV_RESULT_UNSUPPORTED
            self.params.set("FENCE_ENABLE", 1 if p1 >= 0.5 else 0)
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid = int(p1) if math.isfinite(p1) else -1
            if mid not in self._generators or mid in ON_REQUEST_ONLY or mid in self._unsupported_ids:
                return MAV_RESULT_DENIED
            if not math.isfinite(p2) or p2 == 0:
                hz = DEFAULT_RATES_HZ.get(mid)
                self._intervals[mid] = 1.0 / hz if hz else None
            elif p2 < 0:
                self._intervals[mid] = None
            else:
                self._intervals[mid] = max(p2 / 1e6, 0.001)
                self._next_due[mid] = self._sim_time_s
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p1) if math.isfinite(p1) else -1
            if mid not in self._generators:
                return MAV_RESULT_DENIED
            iv = self._intervals.get(mid)
            us = -1 if iv is None else int(iv * 1e6)
            follow_up.append(lambda: self._send_msg(self._mav.message_interval_encode(mid, us)))
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p1) if math.isfinite(p1) else -1
            if mid not in self._generators or mid in self._unsupported_ids:
                return MAV_RESULT_DENIED
            follow_up.append(lambda: self._send_message_id(mid))
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            follow_up.append(lambda: self._send_message_id(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
            return MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            follow_up.append(lambda: self._send_message_id(M.MAVLINK_MSG_ID_HOME_POSITION))
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_UNSUPPORTED

    def _cmd_takeoff(self, p7: float, frame: int) -> int:
        px4 = self.dialect.is_px4
        pm = self._pm
        if px4:
            if math.isfinite(p7):
                alt = p7 - self.origin.alt_m if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else p7
            else:
                alt = self.params.get("MIS_TAKEOFF_ALT", 2.5)
            if not self._armed:
                self._statustext("Takeoff denied: disarmed", M.MAV_SEVERITY_CRITICAL)
                return MAV_RESULT_DENIED
            if alt <= 0:
                return MAV_RESULT_DENIED
            if position_problem(0.0, 0.0, -alt) is not None:
                self._refuse_target("takeoff altitude out of range")
                return MAV_RESULT_DENIED
            if self._mode != "AUTO.TAKEOFF":
                self._set_mode("AUTO.TAKEOFF", reason="NAV_TAKEOFF")
            self._capture_hold()
            self._takeoff_alt_m = max(alt, -pm.down_m)
            return MAV_RESULT_ACCEPTED
        # ArduPilot: param7 is the altitude above home; must be GUIDED and armed, and not already flying
        alt = p7 if math.isfinite(p7) else 0.0
        if self._mode != "GUIDED" or not self._armed:
            return MAV_RESULT_FAILED
        if position_problem(0.0, 0.0, -alt) is not None:
            self._refuse_target("takeoff altitude out of range")
            return MAV_RESULT_FAILED
        if self._takeoff_alt_m is not None:
            self._takeoff_alt_m = max(alt, 0.5)
            return MAV_RESULT_ACCEPTED
        if not pm.on_ground:
            return MAV_RESULT_FAILED
        self._capture_hold()
        self._takeoff_alt_m = max(alt, 0.5)
        self._ap_flying = True
        self._target = _Target("takeoff", t_s=self._sim_time_s)
        return MAV_RESULT_ACCEPTED

    def _cmd_reposition(self, speed: float, flags: float, yaw_deg: float, x: float, y: float, z: float,
                        is_int: bool, frame: int) -> int:
        pm = self._pm
        if not self._armed or pm.on_ground:
            return MAV_RESULT_DENIED if self.dialect.is_px4 else MAV_RESULT_FAILED
        lat = (x / 1e7 if is_int else x)
        lon = (y / 1e7 if is_int else y)
        if math.isfinite(lat) and math.isfinite(lon) and not (lat == 0 and lon == 0):
            why = latlon_problem(lat, lon)
            if why is not None:
                self._refuse_target(why)
                return MAV_RESULT_DENIED
            n, e = self.origin.to_ne(lat, lon)
        else:
            n, e = pm.north_m, pm.east_m
        if math.isfinite(z):
            rel = z - self.origin.alt_m if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else z
            d = -rel
        else:
            d = pm.down_m
        why = position_problem(n, e, d) or (velocity_problem(speed, 0.0, 0.0) if math.isfinite(speed) else None)
        if why is not None:
            self._refuse_target(why)
            return MAV_RESULT_DENIED
        if math.isfinite(speed) and speed > 0:
            self._speed_override_mps = float(speed)
        yaw = math.radians(yaw_deg) if math.isfinite(yaw_deg) else None
        if self.dialect.is_px4:
            self._set_mode("AUTO.LOITER", reason="DO_REPOSITION")
            self._hold_point = (n, e, d)
            return MAV_RESULT_ACCEPTED
        if self._mode != "GUIDED":
            if int(flags) & 1 if math.isfinite(flags) else False:
                self._set_mode("GUIDED", reason="DO_REPOSITION")
            else:
                return MAV_RESULT_DENIED
        self._ap_flying = True
        self._target = _Target("pos", n, e, d, yaw=yaw, t_s=self._sim_time_s)
        return MAV_RESULT_ACCEPTED

    def _refuse_target(self, why: str) -> None:
        """Count (and report once) a target that is never flown towards (sim/hardening.py)."""
        self.counters["setpoints_rejected"] += 1
        self.counters["targets_implausible"] += 1
        log.info("target refused: %s", why)
        if not self._absurd_target_reported:
            self._absurd_target_reported = True
            self._statustext(f"Target refused: {why}"[:50], M.MAV_SEVERITY_WARNING)

    def _statustext(self, text: str, severity: int) -> None:
        """STATUSTEXT to every link (ArduPilot); PX4: to ground-station links only, plus an EVENT to all."""
        log.info("STATUSTEXT %s", text)
        msg = self._mav.statustext_encode(severity, text.encode("ascii", "replace")[:50])
        if not self.dialect.is_px4:
            self._send_msg(msg)
            return
        self._send_msg(msg, only=self._gcs_peers.is_gcs)
        spec = event_for_statustext(text)
        if spec is not None:
            args = (self.dialect.custom_mode(self._mode),) if spec.args_format else ()
            self._send_msg(self._px4_extras.event(spec, self._boot_ms(), args))

    def _px4_extra(self, mid: int) -> Any:
        """One of PX4's extra onboard-link messages (sim/events.py), hand-packed."""
        if mid == MSG_ID_LINK_NODE_STATUS:
            return pack_link_node_status(int(self._sim_time_s * 1e6), self.counters["tx_messages"],
                                         self.counters["rx_messages"])
        if mid == MSG_ID_TIME_ESTIMATE_TO_TARGET:
            return pack_time_estimate_to_target()
        if mid == MSG_ID_CURRENT_EVENT_SEQUENCE:
            return self._px4_extras.current_event_sequence()
        cm = self.dialect.custom_mode(self._mode)
        return pack_current_mode(cm, cm)

    def _on_no_space(self, mission_type: int, count: int, capacity: int) -> None:
        """An upload larger than the vehicle holds: ArduPilot says so (MissionItemProtocol.cpp), PX4 does not."""
        if self._log is not None:
            self._log.write({"event": "upload_no_space", "t_s": self._sim_time_s, "mission_type": mission_type,
                             "count": count, "capacity": capacity})
        if not self.dialect.is_px4:
            self._statustext(f"Only {capacity} items are supported", M.MAV_SEVERITY_WARNING)

    @property
    def fence_capacity(self) -> int:
        """Fence items an upload may hold (VehicleConfig.fence_capacity, else the dialect's 70 / 64)."""
        cap = self.config.fence_capacity
        return self.dialect.fence_capacity if cap is None else cap

    _handlers: dict[str, Callable[["MockVehicle", Any, tuple[int, int]], None]] = {
        "HEARTBEAT": _on_heartbeat,
        "PING": _on_ping,
        "TIMESYNC": _on_timesync,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "SET_MODE": _on_set_mode,
        "SET_POSITION_TARGET_LOCAL_NED": _on_setpoint_local,
        "SET_POSITION_TARGET_GLOBAL_INT": _on_setpoint_global,
        "COMMAND_LONG": _on_command_long,
        "COMMAND_INT": _on_command_int,
    }

    # ---------------------------------------------------------------------------------------
    # outgoing telemetry

    def _state_changed(self) -> None:
        """Arm/disarm/mode change: refresh the snapshot. Clients see it in the next 1 Hz HEARTBEAT, as on
        ArduCopter and PX4 (neither pushes an extra HEARTBEAT on a change)."""
        self._snapshot = self._make_snapshot()

    def _send_message_id(self, mid: int) -> None:
        gen = self._generators.get(mid)
        if gen is not None and mid not in self._unsupported_ids:
            self._send_msg(gen(self))

    def _reported_ne(self) -> tuple[float, float]:
        """Reported horizontal position: truth + GPS glitch offset + EKF noise (sim/tracking.py)."""
        dn, de = self.faults.gps_offset_ne_m(self._sim_time_s)
        en, ee, _ = self._tracker.ekf_ned_m
        return self._pm.north_m + dn + en, self._pm.east_m + de + ee

    def _reported_down(self) -> float:
        """Reported down: truth + EKF noise (a fifth of it on the ground)."""
        ed = self._tracker.ekf_ned_m[2]
        return self._pm.down_m + (0.2 * ed if self._pm.on_ground else ed)

    def _reported_geo(self) -> tuple[float, float, float]:
        n, e = self._reported_ne()
        lat, lon, alt = pymap3d.ned2geodetic(n, e, self._reported_down(), self.origin.lat_deg, self.origin.lon_deg,
                                             self.origin.alt_m)
        return float(lat), float(lon), float(alt)

    def _boot_ms(self) -> int:
        return int(self._sim_time_s * 1000) & 0xFFFFFFFF

    def _gen_heartbeat(self) -> Any:
        beh = self.dialect.behaviour(self._mode)
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if beh in (GUIDED, RTL, LAND, TAKEOFF, MISSION):
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if beh in (MISSION, RTL, LAND, TAKEOFF):
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        if self._armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if self._armed else M.MAV_STATE_STANDBY
        if self._gcs_failsafe:
            status = M.MAV_STATE_CRITICAL
        return self._mav.heartbeat_encode(self.dialect.mav_type, self.dialect.autopilot, base,
                                          self.dialect.custom_mode(self._mode), status)

    def _battery_mv(self) -> int:
        """Pack voltage (mV): 12.6 V full to 10.0 V empty, linear in remaining capacity."""
        return int(10000 + 26.0 * self._battery_pct)

    def _gen_sys_status(self) -> Any:
        present = enabled = health = SENSORS_OK
        if self.faults.gps_glitching(self._sim_time_s) or self.faults.reject_arm:
            health &= ~SENSOR_PREARM
        if self.faults.gps_glitching(self._sim_time_s):
            health &= ~SENSOR_GPS
        # MAV_SYS_STATUS_GEOFENCE as ArduPilot sets it (GCS_MAVLink, AC_Fence::sys_status_*): present
        # when a fence is loaded, enabled when it acts, healthy unless breached — set even with no
        # fence, so a GCS (MAVProxy's fence module) does not announce "fence breach" on connect
        if self.fence.zones:
            present |= M.MAV_SYS_STATUS_GEOFENCE
            if self._fence_action_enabled():
                enabled |= M.MAV_SYS_STATUS_GEOFENCE
        if not self.fence.breached:
            health |= M.MAV_SYS_STATUS_GEOFENCE
        volts = self._battery_mv()
        return self._mav.sys_status_encode(present, enabled, health, 250, volts, 1000 if self._armed else 50,
                                           int(self._battery_pct), 0, 0, 0, 0, 0, 0)

    def _gen_gps_raw_int(self) -> Any:
        lat, lon, alt = self._reported_geo()
        pm = self._pm
        fix = self.faults.gps_fix(self._sim_time_s)  # degraded during a GPS glitch
        vel = int(math.hypot(pm.vn_mps, pm.ve_mps) * 100)
        cog = int(math.degrees(math.atan2(pm.ve_mps, pm.vn_mps)) % 360 * 100) if vel > 10 else 65535
        return self._mav.gps_raw_int_encode(int(self._sim_time_s * 1e6), fix.fix_type, int(round(lat * 1e7)),
                                            int(round(lon * 1e7)), int(alt * 1000), fix.eph_cm, fix.epv_cm, vel, cog,
                                            fix.satellites)

    def _gen_ekf_status_report(self) -> Any:
        h = self.faults.estimator_health(self._sim_time_s)
        return self._mav.ekf_status_report_encode(h.ekf_flags, h.velocity_ratio, h.pos_horiz_ratio, h.pos_vert_ratio,
                                                  h.mag_ratio, 0.0, 0.0)

    def _gen_estimator_status(self) -> Any:
        h = self.faults.estimator_health(self._sim_time_s)
        return self._mav.estimator_status_encode(int(self._sim_time_s * 1e6), h.estimator_flags, h.velocity_ratio,
                                                 h.pos_horiz_ratio, h.pos_vert_ratio, h.mag_ratio, 0.0, 0.0,
                                                 h.pos_horiz_accuracy_m, h.pos_vert_accuracy_m)

    def _gen_global_position_int(self) -> Any:
        lat, lon, alt = self._reported_geo()
        pm = self._pm
        hdg = int(math.degrees(pm.yaw_rad) % 360 * 100)
        return self._mav.global_position_int_encode(
            self._boot_ms(), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round(-self._reported_down() * 1000)), int(pm.vn_mps * 100), int(pm.ve_mps * 100),
            int(pm.vd_mps * 100), hdg)

    def _gen_local_position_ned(self) -> Any:
        n, e = self._reported_ne()
        pm = self._pm
        return self._mav.local_position_ned_encode(self._boot_ms(), n, e, self._reported_down(), pm.vn_mps, pm.ve_mps,
                                                   pm.vd_mps)

    def _gen_attitude(self) -> Any:
        pm = self._pm
        # small-angle tilt from the commanded acceleration is not tracked; report tilt from velocity (cosmetic)
        c, s = math.cos(pm.yaw_rad), math.sin(pm.yaw_rad)
        fwd, right = c * pm.vn_mps + s * pm.ve_mps, -s * pm.vn_mps + c * pm.ve_mps
        pitch, roll = -0.03 * fwd, 0.03 * right
        yaw = (pm.yaw_rad + math.pi) % (2 * math.pi) - math.pi
        return self._mav.attitude_encode(self._boot_ms(), roll, pitch, yaw, 0.0, 0.0, 0.0)

    def _gen_vfr_hud(self) -> Any:
        pm = self._pm
        gs = math.hypot(pm.vn_mps, pm.ve_mps)
        return self._mav.vfr_hud_encode(gs, gs, int(math.degrees(pm.yaw_rad) % 360), 50 if not pm.on_ground else 0,
                                        self.origin.alt_m - pm.down_m, -pm.vd_mps)

    def _gen_extended_sys_state(self) -> Any:
        return self._mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, self._landed_state())

    def _gen_battery_status(self) -> Any:
        volts = self._battery_mv()
        cells = [volts] + [65535] * 9
        return self._mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                               1000 if self._armed else 50, int((100 - self._battery_pct) * 33), -1,
                                               int(self._battery_pct))

    def _gen_home_position(self) -> Any:
        o = self.origin
        c, s = math.cos(self._home_yaw_rad / 2), math.sin(self._home_yaw_rad / 2)
        return self._mav.home_position_encode(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                              int(round(o.alt_m * 1000)), 0.0, 0.0, 0.0, [c, 0.0, 0.0, s],
                                              0.0, 0.0, 0.0, int(self._sim_time_s * 1e6))

    def _gen_gps_global_origin(self) -> Any:
        o = self.origin
        return self._mav.gps_global_origin_encode(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                                  int(round(o.alt_m * 1000)), int(self._sim_time_s * 1e6))

    def _gen_fence_status(self) -> Any:
        f = self.fence
        t = f.last_breach_time_s
        return self._mav.fence_status_encode(1 if f.breached else 0, min(f.breach_count, 65535),
                                             M.FENCE_BREACH_BOUNDARY if f.breach_count else M.FENCE_BREACH_NONE,
                                             int(t * 1000) if t is not None else 0,
                                             M.FENCE_MITIGATE_NONE if not self._fence_action_enabled()
                                             else M.FENCE_MITIGATE_UNKNOWN)

    def _gen_position_target_local_ned(self) -> Any:
        tg = self._target
        if tg is None or self.dialect.behaviour(self._mode) != GUIDED:
            n, e, d = self._hold_point
            mask, vn, ve, vd, yaw = 0x0DF8, 0.0, 0.0, 0.0, 0.0
        elif tg.kind == "takeoff":
            n, e, d = self._hold_point[0], self._hold_point[1], -(self._takeoff_alt_m or 0.0)
            mask, vn, ve, vd, yaw = 0x0DF8, 0.0, 0.0, 0.0, 0.0
        else:
            n, e, d, vn, ve, vd = tg.n, tg.e, tg.d, tg.vn, tg.ve, tg.vd
            mask, yaw = tg.type_mask, tg.yaw if tg.yaw is not None else 0.0
        return self._mav.position_target_local_ned_encode(self._boot_ms(), M.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                                                          vn, ve, vd, 0.0, 0.0, 0.0, yaw, 0.0)

    def _gen_mission_current(self) -> Any:
        items = self._mission_items()
        return self._mav.mission_current_encode(min(self._mission_idx, max(len(items) - 1, 0)), len(items))

    def _gen_system_time(self) -> Any:
        return self._mav.system_time_encode(int(time.time() * 1e6), self._boot_ms())

    def _gen_autopilot_version(self) -> Any:
        caps = CAPABILITIES[self.dialect.name]
        sw = (4 << 24) | (5 << 16) | (0 << 8) | 255 if not self.dialect.is_px4 else (1 << 24) | (15 << 16) | 255
        return self._mav.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741,
                                                  0x4245454C494E45 + self.config.sysid)

    _generators: dict[int, Callable[["MockVehicle"], Any]] = {
        M.MAVLINK_MSG_ID_HEARTBEAT: _gen_heartbeat,
        M.MAVLINK_MSG_ID_SYS_STATUS: _gen_sys_status,
        M.MAVLINK_MSG_ID_GPS_RAW_INT: _gen_gps_raw_int,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _gen_global_position_int,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _gen_local_position_ned,
        M.MAVLINK_MSG_ID_ATTITUDE: _gen_attitude,
        M.MAVLINK_MSG_ID_VFR_HUD: _gen_vfr_hud,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _gen_extended_sys_state,
        M.MAVLINK_MSG_ID_BATTERY_STATUS: _gen_battery_status,
        M.MAVLINK_MSG_ID_HOME_POSITION: _gen_home_position,
        M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: _gen_gps_global_origin,
        M.MAVLINK_MSG_ID_FENCE_STATUS: _gen_fence_status,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: _gen_position_target_local_ned,
        M.MAVLINK_MSG_ID_MISSION_CURRENT: _gen_mission_current,
        M.MAVLINK_MSG_ID_SYSTEM_TIME: _gen_system_time,
        M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _gen_autopilot_version,
        M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: _gen_ekf_status_report,
        M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: _gen_estimator_status,
    }


class _ThreadRunner:
    """Runs a MockVehicle in its own event loop on a daemon thread (for blocking pymavlink tests)."""

    def __init__(self, vehicle: MockVehicle):
        self._vehicle = vehicle
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None

    def __enter__(self) -> MockVehicle:
        self._thread = threading.Thread(target=self._main, name="sim-vehicle", daemon=True)
        self._thread.start()
        if not self._started.wait(10.0):
            raise RuntimeError("mock vehicle thread did not start")
        if self._error is not None:
            raise self._error
        return self._vehicle

    def _main(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as exc:  # reported to the caller of __enter__
            self._error = exc
            self._started.set()

    async def _serve(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        async with self._vehicle:
            self._started.set()
            await self._stop.wait()

    def __exit__(self, *exc: Any) -> None:
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(10.0)
