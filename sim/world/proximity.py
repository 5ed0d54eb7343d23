"""The vehicle's 360° proximity sensor (a lidar such as Lightware SF45/B or RPLidar on the body).

One scan = `sectors` readings (default 72, 5° each) taken at the TRUE position and heading at the
scan's vehicle time. Element i looks along body angle i * 360/sectors (0 = the vehicle's heading,
clockwise positive, as MAV_FRAME_BODY_FRD); its range is the minimum over SUBRAYS beams spread
over the sector (its centre and ± a third of the increment), so a sector reports the closest
return inside it, as the lidars do. Within range the reading gets Gaussian noise (`noise_m`,
1-sigma) and is clipped to [min_distance, max_distance]; nothing within range is
max_distance + 1 (the MAVLink convention). Two messages carry a scan:

- OBSTACLE_DISTANCE (330): frame MAV_FRAME_BODY_FRD, angle_offset 0, increment_f = 360/sectors
  (and `increment` its rounded integer), distances in cm (elements beyond `sectors`: UINT16_MAX =
  unknown), min_distance 20 cm, max_distance = range in cm, time_usec = vehicle boot time,
  sensor_type MAV_DISTANCE_SENSOR_LASER;
- DISTANCE_SENSOR (132), as ArduPilot's GCS_MAVLINK::send_proximity forwards its proximity
  sectors: one message per body sector k = 0..7 (orientation MAV_SENSOR_ROTATION_NONE..YAW_315,
  45° sectors centred on 0°, 45°, ...), current_distance = the minimum of the scan's elements whose
  angle lies in the sector ([45k - 22.5°, 45k + 22.5°)), type LASER, id PROXIMITY_SENSOR_ID_START
  (10) + k, covariance 0, horizontal_fov and vertical_fov 0, no quaternion; a sector that sees
  nothing is sent at max_distance once it has ever seen something, and not at all before (the
  ``proximity_ever_valid_bitmask``). ArduPilot never sends OBSTACLE_DISTANCE (the mock's ArduPilot
  dialect refuses to stream it); PX4 streams OBSTACLE_DISTANCE (its ``obstacle_distance_fused``).

Randomness is seeded per scan from (VehicleConfig.seed, the scan's time in ms): the same seed and
the same pose at the same time give the same messages, whatever was scanned before. A dropout
(probability `dropout`) loses the whole scan — both messages; during `outage` (start_s,
duration_s) nothing is scanned or sent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .obstacles import ObstacleField

M = mavlink
SUBRAYS = 3                 # beams per sector (the minimum is reported)
MIN_DISTANCE_CM = 20
UINT16_MAX = 65535
MAVLINK_SECTORS = 72        # OBSTACLE_DISTANCE's fixed array length
DS_SECTORS = 8              # DISTANCE_SENSOR orientations 0..7 (YAW_0..YAW_315)
DS_ID_START = 10            # ArduPilot's PROXIMITY_SENSOR_ID_START: sector k is sensor id 10 + k
MAX_RANGE_M = 600.0         # the cm fields are uint16


@dataclass(frozen=True, slots=True)
class Scan:
    """One scan: the pose it was taken at and the reported distances (cm, max+1 = nothing in range)."""

    t_s: float
    north_m: float
    east_m: float
    yaw_rad: float
    distances_cm: tuple[int, ...]
    dropped: bool


class ProximitySensor:
    """Scans an ObstacleField from a pose and builds the MAVLink messages of a scan."""

    def __init__(self, field: ObstacleField, range_m: float = 12.0, sectors: int = 72, noise_m: float = 0.02,
                 dropout: float = 0.0, outage: tuple[float, float] | None = None, seed: int = 0):
        if not (0 < range_m <= MAX_RANGE_M) or not (4 <= sectors <= MAVLINK_SECTORS):
            raise ValueError("range_m must be in (0, 600] and sectors in 4..72")
        self.field = field
        self.range_m = float(range_m)
        self.sectors = int(sectors)
        self.noise_m = float(noise_m)
        self.dropout = float(dropout)
        self.outage = outage
        self.seed = int(seed)
        self.max_cm = int(round(self.range_m * 100))
        self.increment_deg = 360.0 / self.sectors
        centres = np.arange(self.sectors) * self.increment_deg
        spread = (np.arange(SUBRAYS) - (SUBRAYS - 1) / 2) * self.increment_deg / SUBRAYS
        self._body_rays = np.deg2rad(centres[:, None] + spread[None, :])         # (sectors, SUBRAYS)
        self._ds_sector = (((centres + 22.5) % 360.0) // 45.0).astype(int)       # element -> 0..7
        self.scans = 0
        self.dropped = 0
        self._last: Scan | None = None
        self._ever_valid = 0        # bit k: DISTANCE_SENSOR sector k has seen something (ArduPilot)

    def in_outage(self, t_s: float) -> bool:
        if self.outage is None:
            return False
        start, dur = self.outage
        return start <= t_s < start + dur

    def true_ranges(self, north_m: float, east_m: float, yaw_rad: float) -> np.ndarray:
        """Per element: the exact minimum range (m) over its beams, inf when nothing is within range."""
        bearings = (self._body_rays + yaw_rad).reshape(-1)
        d = self.field.cast(north_m, east_m, bearings, self.range_m)
        return d.reshape(self.sectors, SUBRAYS).min(axis=1)

    def scan(self, t_s: float, north_m: float, east_m: float, yaw_rad: float) -> Scan | None:
        """The scan at vehicle time t_s (one per time: both messages of a cycle share it); None in an outage."""
        if self.in_outage(t_s):
            return None
        last = self._last
        if last is not None and last.t_s == t_s:
            return last
        rng = np.random.default_rng([self.seed, 2, int(round(t_s * 1000)) & 0xFFFFFFFF])
        dropped = bool(rng.random() < self.dropout)
        noise = rng.normal(0.0, 1.0, self.sectors) * self.noise_m
        d = self.true_ranges(north_m, east_m, yaw_rad)
        seen = np.isfinite(d)
        cm = np.full(self.sectors, self.max_cm + 1, dtype=np.int64)
        cm[seen] = np.clip(np.round((d[seen] + noise[seen]) * 100.0), MIN_DISTANCE_CM, self.max_cm)
        self.scans += 1
        self.dropped += int(dropped)
        self._last = Scan(t_s, north_m, east_m, yaw_rad, tuple(int(x) for x in cm), dropped)
        return self._last

    def ranges_m(self, scan: Scan) -> np.ndarray:
        """The scan's readings in metres (inf = nothing in range)."""
        cm = np.asarray(scan.distances_cm, dtype=float)
        return np.where(cm > self.max_cm, np.inf, cm / 100.0)

    def obstacle_distance(self, mav: Any, scan: Scan) -> Any:
        """OBSTACLE_DISTANCE (330) of a scan, MAV_FRAME_BODY_FRD, angle_offset 0."""
        dist = list(scan.distances_cm) + [UINT16_MAX] * (MAVLINK_SECTORS - self.sectors)
        inc = min(255, max(1, int(round(self.increment_deg))))
        return mav.obstacle_distance_encode(int(round(scan.t_s * 1e6)), M.MAV_DISTANCE_SENSOR_LASER, dist, inc,
                                            MIN_DISTANCE_CM, self.max_cm, self.increment_deg, 0.0,
                                            M.MAV_FRAME_BODY_FRD)

    def sector_minima_cm(self, scan: Scan) -> list[int]:
        """DISTANCE_SENSOR's 8 body sectors: the minimum element of each (max+1 when nothing is seen)."""
        cm = np.asarray(scan.distances_cm, dtype=np.int64)
        out = []
        for k in range(DS_SECTORS):
            sel = cm[self._ds_sector == k]
            out.append(int(sel.min()) if sel.size else self.max_cm + 1)
        return out

    def distance_sensors(self, mav: Any, scan: Scan) -> list[Any]:
        """DISTANCE_SENSOR (132) of a scan as ArduPilot's send_proximity sends them: sector k
        (orientation k) as id 10 + k, fov 0; a sector that sees nothing at max_distance, skipped
        until it has seen something once."""
        ms = int(round(scan.t_s * 1000)) & 0xFFFFFFFF
        out = []
        for k, d in enumerate(self.sector_minima_cm(scan)):
            if d <= self.max_cm:
                self._ever_valid |= 1 << k
            elif not self._ever_valid & (1 << k):
                continue
            out.append(mav.distance_sensor_encode(ms, MIN_DISTANCE_CM, self.max_cm, min(d, self.max_cm),
                                                  M.MAV_DISTANCE_SENSOR_LASER, DS_ID_START + k, k, 0,
                                                  0.0, 0.0, [0.0, 0.0, 0.0, 0.0], 0))
        return out
