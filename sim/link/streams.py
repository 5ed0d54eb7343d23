"""Telemetry stream rates: which message is due when (simulated time), and how clients change them.

Defaults are the dialect's usual rates (Hz); SET_MESSAGE_INTERVAL (µs) and REQUEST_DATA_STREAM
(ArduPilot's SRx groups, Hz) change them. No stream is sent faster than MAX_WALL_RATE_HZ in wall
time, whatever the speedup. The messages themselves are built in sim/telemetry.py.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
MAX_WALL_RATE_HZ = 50.0      # no stream is sent faster than this in wall time, whatever the speedup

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
# The proximity sensor (sim/world/proximity.py): one scan feeds both; default rate VehicleConfig.sensor_rate_hz.
SENSOR_IDS = (M.MAVLINK_MSG_ID_OBSTACLE_DISTANCE, M.MAVLINK_MSG_ID_DISTANCE_SENSOR)
# Crewed traffic (sim/world/traffic.py): one ADSB_VEHICLE per present aircraft; rate VehicleConfig.traffic_rate_hz.
TRAFFIC_IDS = (M.MAVLINK_MSG_ID_ADSB_VEHICLE,)
#: Off until asked for. ArduCopter SITL sent no POSITION_TARGET_LOCAL_NED in a whole guided flight on
#: a port where the companion asked for others (SET_MESSAGE_INTERVAL turns it on); PX4 streams it.
NOT_STREAMED_BY: dict[str, tuple[int, ...]] = {
    "ardupilot": (M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED),
    "px4": (M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,)}
ON_REQUEST_ONLY = (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)
#: Dialects whose default stream rates are all 0: ArduCopter (AP_MAV_DEFAULT_STREAM_RATE_* in
#: libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp are 0 for Copter; on SITL a companion's port
#: got only what it asked for). The rates above are then what a client that asks gets by default.
QUIET_UNTIL_ASKED = frozenset({"ardupilot"})

# REQUEST_DATA_STREAM groups: ArduPilot's SRx_* groups as in libraries/GCS_MAVLink/
# GCS_MAVLink_Parameters.cpp (STREAM_*_msgs), for the messages the mock sends. HOME_POSITION,
# GPS_GLOBAL_ORIGIN, EXTENDED_SYS_STATE and POSITION_TARGET_LOCAL_NED are in no group: asked for
# one by one (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE), as is ADSB_VEHICLE (SRx_ADSB has no
# MAV_DATA_STREAM id).
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT,
                                         M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_FENCE_STATUS),
    M.MAV_DATA_STREAM_RC_CHANNELS: (),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_DISTANCE_SENSOR, M.MAVLINK_MSG_ID_SYSTEM_TIME,
                                M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}


class StreamSchedule:
    """Per message id: the interval (simulated s, None = off) and when it is next due."""

    def __init__(self, dialect_name: str, unsupported_ids: frozenset[int], sensor_rate_hz: float = 10.0,
                 traffic_rate_hz: float = 2.0):
        self.defaults_hz = dict(DEFAULT_RATES_HZ)
        for mid in SENSOR_IDS:  # the proximity sensor's scan rate (VehicleConfig.sensor_rate_hz)
            self.defaults_hz[mid] = sensor_rate_hz
        for mid in TRAFFIC_IDS:  # ADSB_VEHICLE (VehicleConfig.traffic_rate_hz); unsupported without traffic
            self.defaults_hz[mid] = traffic_rate_hz
        self.intervals: dict[int, float | None] = {mid: 1.0 / hz for mid, hz in self.defaults_hz.items()}
        for mid in NOT_STREAMED_BY[dialect_name]:
            self.intervals[mid] = None
        if dialect_name in QUIET_UNTIL_ASKED:
            # every SRn_* group defaults to 0 on ArduCopter: a port streams nothing but its heartbeat
            # until a client asks (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM, as every GCS does)
            for mid in self.intervals:
                if mid != M.MAVLINK_MSG_ID_HEARTBEAT:
                    self.intervals[mid] = None
        for mid in unsupported_ids:
            self.intervals.pop(mid, None)
        self._next_due: dict[int, float] = {}
        self._last_sent_wall: dict[int, float] = {}

    def due(self, t: float, now_wall: float) -> list[int]:
        """The ids to send now (in stream order), marked as sent."""
        min_wall_gap = 1.0 / MAX_WALL_RATE_HZ
        out = []
        for mid, interval in self.intervals.items():
            if interval is None:
                continue
            due = self._next_due.get(mid, 0.0)
            if t + 1e-9 < due or now_wall - self._last_sent_wall.get(mid, -1e9) < min_wall_gap:
                continue
            self._next_due[mid] = max(due + interval, t) if due + interval > t - interval else t + interval
            self._last_sent_wall[mid] = now_wall
            out.append(mid)
        return out

    def set_interval_us(self, mid: int, interval_us: float, t: float) -> None:
        """SET_MESSAGE_INTERVAL: 0 (or not finite) = default rate, < 0 = off, else every interval_us µs from now."""
        if not math.isfinite(interval_us) or interval_us == 0:
            hz = self.defaults_hz.get(mid)
            self.intervals[mid] = 1.0 / hz if hz else None
        elif interval_us < 0:
            self.intervals[mid] = None
        else:
            self.intervals[mid] = max(interval_us / 1e6, 0.001)
            self._next_due[mid] = t

    def interval_us(self, mid: int) -> int:
        """GET_MESSAGE_INTERVAL's answer: µs, -1 when off."""
        iv = self.intervals.get(mid)
        return -1 if iv is None else int(iv * 1e6)

    def request_data_stream(self, stream_id: int, rate_hz: float, start: int, t: float) -> None:
        """REQUEST_DATA_STREAM: rate in Hz for a group (MAV_DATA_STREAM_ALL: all); stop or rate 0 = off."""
        if stream_id == M.MAV_DATA_STREAM_ALL:
            ids = sorted({mid for group in DATA_STREAMS.values() for mid in group})
        else:
            ids = list(DATA_STREAMS.get(stream_id, ()))
        for mid in ids:
            if not start or rate_hz == 0:
                self.intervals[mid] = None
            else:
                self.intervals[mid] = 1.0 / float(rate_hz)
                self._next_due[mid] = t
