"""The mock vehicle's configuration: `VehicleConfig`, validated once at construction.

Times are simulated seconds, positions WGS-84 degrees / metres AMSL, addresses (host, port).
`strict` (default True) makes an exception in the vehicle's own code (a handler given a
well-formed message, the physics step, a telemetry stream) fail the run; see sim/strict.py.
The command line (`python -m sim`) turns it off unless BEELINE_SIM_STRICT=1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from .autopilot.dialects import get_dialect
from .world.fences import FenceError
from .world.obstacles import normalised_shape, obstacles_from_shapes
from .link.peers import MAX_PEERS
from .physics.wind import WindConfig
from .world.traffic import TrafficSet

Address = tuple[str, int]

MAX_RANGE_M = 600.0          # the sensor's cm fields are uint16
TRACK_MAX_SAMPLES = 36_000   # in-memory truth track: 1 h at LOG_RATE_HZ (the truth log keeps everything)
DEFAULT_HOME = (47.3977, 8.5456, 488.0, 0.0)


def _addr(value: Any, what: str) -> Address:
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        raise ValueError(f"{what} must be (host, port), got {value!r}")
    host, port = value
    if not isinstance(host, str) or not host:
        raise ValueError(f"{what}: host must be a non-empty string, got {host!r}")
    if isinstance(port, bool) or not isinstance(port, int) or not (0 <= port <= 65535):
        raise ValueError(f"{what}: port must be 0..65535, got {port!r}")
    return (host, port)


def _finite_in(cfg: Any, name: str, lo: float, hi: float, lo_open: bool = False) -> None:
    v = getattr(cfg, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or not (v > lo if lo_open else v >= lo) or v > hi:
        raise ValueError(f"{name} must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {v!r}")


def _check_sensing(cfg: Any) -> None:
    """Validate (and normalise) the obstacle and proximity-sensor fields."""
    _finite_in(cfg, "sensor_range_m", 0.0, MAX_RANGE_M, lo_open=True)
    _finite_in(cfg, "sensor_noise_m", 0.0, 10.0)
    _finite_in(cfg, "sensor_dropout", 0.0, 1.0)
    _finite_in(cfg, "sensor_rate_hz", 0.0, 1000.0, lo_open=True)
    n = cfg.sensor_sectors
    if isinstance(n, bool) or not isinstance(n, int) or not (4 <= n <= 72):
        raise ValueError(f"sensor_sectors must be an int in 4..72, got {n!r}")
    if cfg.sensor_outage is not None:
        try:
            start, dur = (float(x) for x in cfg.sensor_outage)
        except (TypeError, ValueError):
            raise ValueError(f"sensor_outage must be (start_s, duration_s), got {cfg.sensor_outage!r}") from None
        if not (math.isfinite(start) and start >= 0 and math.isfinite(dur) and dur > 0):
            raise ValueError(f"sensor_outage must be (start_s >= 0, duration_s > 0), got {cfg.sensor_outage!r}")
        object.__setattr__(cfg, "sensor_outage", (start, dur))
    if not isinstance(cfg.sensors, bool):
        raise ValueError(f"sensors must be a bool, got {cfg.sensors!r}")
    if not isinstance(cfg.unmapped, (tuple, list)):
        raise ValueError(f"unmapped must be a tuple of shapes, got {cfg.unmapped!r}")
    try:
        obstacles_from_shapes(cfg.unmapped)
    except FenceError as exc:
        raise ValueError(str(exc)) from None
    object.__setattr__(cfg, "unmapped", tuple(normalised_shape(s) for s in cfg.unmapped))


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
    ideal: bool = False                 # no tracking wander, no EKF noise (sim/physics/tracking.py)
    wind: WindConfig | None = None      # mean wind and gusts (sim/physics/wind.py)
    fence_capacity: int | None = None   # fence items accepted; None = the dialect's (ArduPilot storage // 8, PX4 64)
    fence_storage_b: int = 560          # ArduPilot's fence storage, bytes (SITL copter); PX4 ignores it
    params: dict[str, float] = field(default_factory=dict, hash=False)
    signing_state_path: str | None = None   # per-key signing timestamps survive a restart (sim/link/signing.py)
    max_peers: int = MAX_PEERS              # answered non---out addresses at most (sim/link/peers.py)
    track_max_samples: int = TRACK_MAX_SAMPLES  # in-memory truth track length (ring buffer)
    strict: bool = True                     # own-code errors fail the run (sim/strict.py)
    # unmapped physical obstacles and the 360° proximity sensor (sim/world/obstacles.py, sim/world/proximity.py)
    obstacles_path: str | None = None       # GeoJSON polygons (lon/lat) or a scenario JSON's "unmapped"
    unmapped: tuple = ()                    # local NED m from home: (xmin, ymin, xmax, ymax) or ((x, y), ...)
    sensor_range_m: float = 12.0
    sensor_sectors: int = 72
    sensor_noise_m: float = 0.02            # 1-sigma, seeded from `seed`
    sensor_dropout: float = 0.0             # probability that one scan (OBSTACLE_DISTANCE + DISTANCE_SENSORs) is lost
    sensor_rate_hz: float = 10.0            # scans per second of vehicle time (both messages' default rate)
    sensor_outage: tuple[float, float] | None = None   # (start_s, duration_s): no sensor messages at all
    sensors: bool = True                    # publish OBSTACLE_DISTANCE and DISTANCE_SENSOR
    # crewed traffic published as ADSB_VEHICLE, one per present aircraft per period (sim/world/traffic.py)
    traffic: TrafficSet | None = None
    traffic_rate_hz: float = 2.0            # simulated time; the 50 Hz wall cap and link faults apply

    def __post_init__(self) -> None:
        get_dialect(self.dialect)
        fc = self.fence_capacity
        if fc is not None and (isinstance(fc, bool) or not isinstance(fc, int) or fc < 0):
            raise ValueError(f"fence_capacity must be an int >= 0 or None, got {fc!r}")
        fs = self.fence_storage_b
        if isinstance(fs, bool) or not isinstance(fs, int) or fs < 5:
            raise ValueError(f"fence_storage_b must be an int >= 5 (bytes), got {fs!r}")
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
        if not isinstance(self.strict, bool):
            raise ValueError(f"strict must be a bool, got {self.strict!r}")
        _check_sensing(self)
        if self.traffic is not None and not isinstance(self.traffic, TrafficSet):
            raise ValueError(f"traffic must be a TrafficSet or None, got {type(self.traffic).__name__}")
        _finite_in(self, "traffic_rate_hz", 0.0, 50.0, lo_open=True)
        for k, v in self.params.items():
            if not isinstance(k, str) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"params: {k!r}={v!r} is not NAME=finite number")

    @property
    def out_targets(self) -> tuple[Address, ...]:
        """The --out targets as a tuple (possibly empty)."""
        if not self.out:
            return ()
        if isinstance(self.out[0], str):
            return (self.out,)
        return tuple(self.out)

