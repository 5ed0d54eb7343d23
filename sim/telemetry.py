"""Outgoing telemetry: one generator per streamed / requested message id, and STATUSTEXT.

`GENERATORS` maps a MAVLink message id to the function that builds it from the vehicle; adding a
stream is registering one generator (rates live in sim/link/streams.py). Reported positions are the
truth plus the GPS glitch offset and the EKF noise (sim/physics/tracking.py); units as MAVLink wants them.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, Callable, Protocol

import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .autopilot.dialects import GUIDED, LAND, MISSION, RTL, TAKEOFF, Dialect
from .autopilot.events import (MSG_ID_CURRENT_EVENT_SEQUENCE, MSG_ID_LINK_NODE_STATUS, MSG_ID_TIME_ESTIMATE_TO_TARGET,
                               pack_current_event_sequence, pack_current_mode, pack_link_node_status,
                               pack_time_estimate_to_target)
from .autopilot.host import AutopilotStatus
from .faults import PX4_AT_REST_CLEARS_AFTER_ARM_S, Faults
from .physics.battery import Battery
from .physics.point_mass import PointMass
from .world.fences import FenceMonitor, Origin
from .world.proximity import ProximitySensor
from .world.traffic import TrafficSet


class TelemetrySource(Protocol):
    """The read-only view telemetry builds its messages from (the vehicle provides it)."""

    @property
    def mav(self) -> Any: ...
    @property
    def dialect(self) -> Dialect: ...
    @property
    def origin(self) -> Origin: ...
    @property
    def home_yaw_rad(self) -> float: ...
    @property
    def time_s(self) -> float: ...
    @property
    def body(self) -> PointMass: ...
    @property
    def ekf_ned_m(self) -> tuple[float, float, float]: ...
    @property
    def tilt_ne_rad(self) -> tuple[float, float]: ...
    @property
    def battery(self) -> Battery: ...
    @property
    def faults(self) -> Faults: ...
    @property
    def fence(self) -> FenceMonitor: ...
    @property
    def proximity(self) -> ProximitySensor: ...
    @property
    def counters(self) -> dict[str, int]: ...
    @property
    def sysid(self) -> int: ...
    @property
    def traffic(self) -> TrafficSet | None: ...
    @property
    def unsupported_ids(self) -> frozenset[int]: ...

    def send(self, msg: Any) -> None: ...

    def send_many(self, msgs: list[Any]) -> None: ...
    def autopilot_status(self) -> AutopilotStatus: ...

    def sample_traffic(self) -> None:
        """Bring the traffic truth up to date before traffic is reported."""

log = logging.getLogger(__name__)

M = mavlink
SENSORS_OK = 0x1021802F  # GYRO|ACCEL|MAG|BARO|GPS|MOTORS|RC|AHRS|PREARM_CHECK
SENSOR_GPS = 0x20
SENSOR_PREARM = 0x10000000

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


def messages_for(v: TelemetrySource, mid: int) -> list[Any]:
    """The messages of id `mid` now: a generator returns one message, a list of them or None (nothing)."""
    gen = GENERATORS.get(mid)
    if gen is None or mid in v.unsupported_ids:
        return []
    out = gen(v)
    return out if isinstance(out, list) else [] if out is None else [out]


def send_message_id(v: TelemetrySource, mid: int) -> None:
    """Send message `mid` now; several messages of one id (DISTANCE_SENSOR x 8) go in one datagram
    (ADSB_VEHICLE: ADSB_PER_DATAGRAM per datagram, ~1.2 kB, under a 1500-byte MTU)."""
    msgs = messages_for(v, mid)
    if len(msgs) == 1:
        v.send(msgs[0])
    elif mid == M.MAVLINK_MSG_ID_ADSB_VEHICLE:
        for i in range(0, len(msgs), ADSB_PER_DATAGRAM):
            v.send_many(msgs[i:i + ADSB_PER_DATAGRAM])
    elif msgs:
        v.send_many(msgs)


def reported_ne(v: TelemetrySource) -> tuple[float, float]:
    """Reported horizontal position: truth + GPS glitch offset + EKF noise (sim/physics/tracking.py)."""
    dn, de = v.faults.gps_offset_ne_m(v.time_s)
    en, ee, _ = v.ekf_ned_m
    return v.body.north_m + dn + en, v.body.east_m + de + ee


def reported_down(v: TelemetrySource) -> float:
    """Reported down: truth + EKF noise (a fifth of it on the ground)."""
    ed = v.ekf_ned_m[2]
    return v.body.down_m + (0.2 * ed if v.body.on_ground else ed)


def reported_geo(v: TelemetrySource) -> tuple[float, float, float]:
    n, e = reported_ne(v)
    lat, lon, alt = pymap3d.ned2geodetic(n, e, reported_down(v), v.origin.lat_deg, v.origin.lon_deg,
                                         v.origin.alt_m)
    return float(lat), float(lon), float(alt)


def boot_ms(v: TelemetrySource) -> int:
    return int(v.time_s * 1000) & 0xFFFFFFFF


def battery_mv(v: TelemetrySource) -> int:
    """Pack voltage (mV), sim/physics/battery.py."""
    return v.battery.voltage_mv()


def px4_extra(v: TelemetrySource, mid: int) -> Any:
    """One of PX4's extra onboard-link messages (sim/autopilot/events.py), hand-packed."""
    if mid == MSG_ID_LINK_NODE_STATUS:
        return pack_link_node_status(int(v.time_s * 1e6), v.counters["tx_messages"],
                                     v.counters["rx_messages"])
    if mid == MSG_ID_TIME_ESTIMATE_TO_TARGET:
        return pack_time_estimate_to_target()
    if mid == MSG_ID_CURRENT_EVENT_SEQUENCE:
        return pack_current_event_sequence(v.autopilot_status().last_event_sequence)
    # PX4 (streams/CURRENT_MODE.hpp): nav_state_display and nav_state_user_intention
    st = v.autopilot_status()
    return pack_current_mode(st.custom_mode, st.intended_custom_mode)


def gen_heartbeat(v: TelemetrySource) -> Any:
    st = v.autopilot_status()
    beh = st.behaviour
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if beh in (GUIDED, RTL, LAND, TAKEOFF, MISSION):
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
    if beh in (MISSION, RTL, LAND, TAKEOFF):
        base |= M.MAV_MODE_FLAG_AUTO_ENABLED
    if st.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    status = M.MAV_STATE_ACTIVE if st.armed else M.MAV_STATE_STANDBY
    if st.gcs_failsafe:
        status = M.MAV_STATE_CRITICAL
    return v.mav.heartbeat_encode(v.dialect.mav_type, v.dialect.autopilot, base,
                                   st.custom_mode, status)


def config_sensors(v: TelemetrySource) -> bool:
    """Whether the mock has its proximity sensor (VehicleConfig.sensors)."""
    return M.MAVLINK_MSG_ID_DISTANCE_SENSOR not in v.unsupported_ids


def gen_sys_status(v: TelemetrySource) -> Any:
    present = enabled = health = SENSORS_OK
    if v.faults.gps_glitching(v.time_s) or v.faults.reject_arm:
        health &= ~SENSOR_PREARM
    if v.faults.gps_glitching(v.time_s):
        health &= ~SENSOR_GPS
    # MAV_SYS_STATUS_GEOFENCE as ArduPilot sets it (GCS_MAVLink, AC_Fence::sys_status_*): present
    # when a fence is loaded, enabled when it acts, healthy unless breached — set even with no
    # fence, so a GCS (MAVProxy's fence module) does not announce "fence breach" on connect
    if v.fence.zones:
        present |= M.MAV_SYS_STATUS_GEOFENCE
        if v.autopilot_status().fence_action:
            enabled |= M.MAV_SYS_STATUS_GEOFENCE
    if not v.fence.breached:
        health |= M.MAV_SYS_STATUS_GEOFENCE
    # MAV_SYS_STATUS_SENSOR_PROXIMITY as ArduCopter sets it (GCS_Mavlink: present, enabled, and
    # healthy unless AP_Proximity::sensor_failed — no fresh data); the mock's PX4 sends no such bit
    if config_sensors(v) and v.dialect.reports_proximity_health:
        present |= M.MAV_SYS_STATUS_SENSOR_PROXIMITY
        enabled |= M.MAV_SYS_STATUS_SENSOR_PROXIMITY
        if not v.proximity.in_outage(v.time_s):
            health |= M.MAV_SYS_STATUS_SENSOR_PROXIMITY
    volts = battery_mv(v)
    armed = v.autopilot_status().armed
    return v.mav.sys_status_encode(present, enabled, health, 250, volts, 1000 if armed else 50,
                                   int(v.battery.remaining_pct), 0, 0, 0, 0, 0, 0)


def gen_gps_raw_int(v: TelemetrySource) -> Any:
    lat, lon, alt = reported_geo(v)
    pm = v.body
    fix = v.faults.gps_fix(v.time_s)  # degraded during a GPS glitch
    vel = int(math.hypot(pm.vn_mps, pm.ve_mps) * 100)
    cog = int(math.degrees(math.atan2(pm.ve_mps, pm.vn_mps)) % 360 * 100) if vel > 10 else 65535
    # h_acc (mm, MAVLink 2 extension): the receiver's horizontal accuracy, as ArduPilot forwards it
    h = v.faults.estimator_health(v.time_s)
    return v.mav.gps_raw_int_encode(int(v.time_s * 1e6), fix.fix_type, int(round(lat * 1e7)),
                                     int(round(lon * 1e7)), int(alt * 1000), fix.eph_cm, fix.epv_cm, vel, cog,
                                     fix.satellites, h_acc=int(h.pos_horiz_accuracy_m * 1000))


def gen_ekf_status_report(v: TelemetrySource) -> Any:
    h = v.faults.estimator_health(v.time_s)
    return v.mav.ekf_status_report_encode(h.ekf_flags, h.velocity_ratio, h.pos_horiz_ratio, h.pos_vert_ratio,
                                           h.mag_ratio, 0.0, 0.0)


def at_rest(v: TelemetrySource) -> bool:
    """PX4's land detector ``at_rest``: on the ground, disarmed or armed less than ~0.34 s ago."""
    if not v.body.on_ground:
        return False
    st = v.autopilot_status()
    return not st.armed or st.armed_at_s is None or v.time_s - st.armed_at_s < PX4_AT_REST_CLEARS_AFTER_ARM_S


def gen_estimator_status(v: TelemetrySource) -> Any:
    h = v.faults.estimator_health(v.time_s)
    return v.mav.estimator_status_encode(int(v.time_s * 1e6), h.estimator_flags(at_rest(v)), h.velocity_ratio,
                                          h.pos_horiz_ratio, h.pos_vert_ratio, h.mag_ratio, 0.0, 0.0,
                                          h.pos_horiz_accuracy_m, h.pos_vert_accuracy_m)


def gen_global_position_int(v: TelemetrySource) -> Any:
    lat, lon, alt = reported_geo(v)
    pm = v.body
    hdg = int(math.degrees(pm.yaw_rad) % 360 * 100)
    return v.mav.global_position_int_encode(
        boot_ms(v), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
        int(round(-reported_down(v) * 1000)), int(pm.vn_mps * 100), int(pm.ve_mps * 100),
        int(pm.vd_mps * 100), hdg)


def gen_local_position_ned(v: TelemetrySource) -> Any:
    n, e = reported_ne(v)
    pm = v.body
    return v.mav.local_position_ned_encode(boot_ms(v), n, e, reported_down(v), pm.vn_mps, pm.ve_mps,
                                            pm.vd_mps)


def gen_attitude(v: TelemetrySource) -> Any:
    """ATTITUDE: the airframe's lean (sim/physics/airframe.py) in the body frame at its yaw —
    nose down to accelerate forward, right side down to accelerate right; level on the ground."""
    pm = v.body
    tn, te = v.tilt_ne_rad
    c, s = math.cos(pm.yaw_rad), math.sin(pm.yaw_rad)
    pitch, roll = -(c * tn + s * te), -s * tn + c * te
    yaw = (pm.yaw_rad + math.pi) % (2 * math.pi) - math.pi
    return v.mav.attitude_encode(boot_ms(v), roll, pitch, yaw, 0.0, 0.0, 0.0)


def gen_vfr_hud(v: TelemetrySource) -> Any:
    pm = v.body
    gs = math.hypot(pm.vn_mps, pm.ve_mps)
    return v.mav.vfr_hud_encode(gs, gs, int(math.degrees(pm.yaw_rad) % 360), 50 if not pm.on_ground else 0,
                                 v.origin.alt_m - pm.down_m, -pm.vd_mps)


def gen_extended_sys_state(v: TelemetrySource) -> Any:
    return v.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, v.autopilot_status().landed_state)


def gen_battery_status(v: TelemetrySource) -> Any:
    volts = battery_mv(v)
    cells = [volts] + [65535] * 9
    return v.mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                        1000 if v.autopilot_status().armed else 50,
                                        int((100 - v.battery.remaining_pct) * 33), -1, int(v.battery.remaining_pct))


def gen_home_position(v: TelemetrySource) -> Any:
    o = v.origin
    c, s = math.cos(v.home_yaw_rad / 2), math.sin(v.home_yaw_rad / 2)
    return v.mav.home_position_encode(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                       int(round(o.alt_m * 1000)), 0.0, 0.0, 0.0, [c, 0.0, 0.0, s],
                                       0.0, 0.0, 0.0, int(v.time_s * 1e6))


def gen_gps_global_origin(v: TelemetrySource) -> Any:
    o = v.origin
    return v.mav.gps_global_origin_encode(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                           int(round(o.alt_m * 1000)), int(v.time_s * 1e6))


def gen_fence_status(v: TelemetrySource) -> Any:
    if not v.autopilot_status().fence_enabled:
        return None  # GCS_MAVLINK::send_fence_status: nothing while the fence is disabled
    f = v.fence
    t = f.last_breach_time_s
    return v.mav.fence_status_encode(1 if f.breached else 0, min(f.breach_count, 65535),
                                      M.FENCE_BREACH_BOUNDARY if f.breach_count else M.FENCE_BREACH_NONE,
                                      int(t * 1000) if t is not None else 0,
                                      M.FENCE_MITIGATE_NONE if not v.autopilot_status().fence_action
                                      else M.FENCE_MITIGATE_UNKNOWN)


def gen_position_target_local_ned(v: TelemetrySource) -> Any:
    st = v.autopilot_status()
    tg = st.target
    if tg is None or st.behaviour != GUIDED:
        n, e, d = st.hold_point
        mask, vn, ve, vd, yaw = 0x0DF8, 0.0, 0.0, 0.0, 0.0
    elif tg.kind == "takeoff":
        n, e, d = st.hold_point[0], st.hold_point[1], -(st.takeoff_alt_m or 0.0)
        mask, vn, ve, vd, yaw = 0x0DF8, 0.0, 0.0, 0.0, 0.0
    else:
        n, e, d, vn, ve, vd = tg.n, tg.e, tg.d, tg.vn, tg.ve, tg.vd
        mask, yaw = tg.type_mask, tg.yaw if tg.yaw is not None else 0.0
    return v.mav.position_target_local_ned_encode(boot_ms(v), M.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                                                   vn, ve, vd, 0.0, 0.0, 0.0, yaw, 0.0)


def gen_mission_current(v: TelemetrySource) -> Any:
    st = v.autopilot_status()
    return v.mav.mission_current_encode(st.mission_seq, st.mission_count)


def gen_system_time(v: TelemetrySource) -> Any:
    return v.mav.system_time_encode(int(time.time() * 1e6), boot_ms(v))


def gen_autopilot_version(v: TelemetrySource) -> Any:
    caps = CAPABILITIES[v.dialect.name]
    sw = v.dialect.sw_version
    return v.mav.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741,
                                           0x4245454C494E45 + v.sysid)


def _sensor_scan(v: TelemetrySource) -> Any:
    """The proximity scan now (true pose; sim/world/proximity.py), None in an outage or after a dropout."""
    pm = v.body
    scan = v.proximity.scan(v.time_s, pm.north_m, pm.east_m, pm.yaw_rad)
    return None if scan is None or scan.dropped else scan


def gen_obstacle_distance(v: TelemetrySource) -> Any:
    scan = _sensor_scan(v)
    return None if scan is None else v.proximity.obstacle_distance(v.mav, scan)


def gen_distance_sensor(v: TelemetrySource) -> Any:
    scan = _sensor_scan(v)
    return None if scan is None else v.proximity.distance_sensors(v.mav, scan)


ADSB_PER_DATAGRAM = 24
ADSB_FLAGS = (M.ADSB_FLAGS_VALID_COORDS | M.ADSB_FLAGS_VALID_ALTITUDE | M.ADSB_FLAGS_VALID_HEADING
              | M.ADSB_FLAGS_VALID_VELOCITY | M.ADSB_FLAGS_VALID_CALLSIGN | M.ADSB_FLAGS_SIMULATED)
ADSB_SQUAWK_VFR = 1200


def _clamp(x: float, lo: int, hi: int) -> int:
    return max(lo, min(hi, int(round(x))))


def gen_adsb_vehicle(v: TelemetrySource) -> Any:
    """One ADSB_VEHICLE per aircraft present now (sim/world/traffic.py), as an autopilot forwards what its
    ADS-B receiver hears: geometric altitude AMSL, course over ground, light aircraft, VFR squawk."""
    traffic = v.traffic
    if traffic is None:
        return None
    v.sample_traffic()
    out = []
    for s in traffic.state_at(v.time_s):
        a = s.aircraft
        out.append(v.mav.adsb_vehicle_encode(
            a.icao, int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7)), M.ADSB_ALTITUDE_TYPE_GEOMETRIC,
            _clamp(s.alt_m * 1000, -2**31, 2**31 - 1), int(round(s.heading_deg * 100)) % 36000,
            _clamp(s.ground_speed_mps * 100, 0, 65535), _clamp(s.climb_mps * 100, -32768, 32767),
            a.callsign.ljust(8)[:8].encode("ascii"), M.ADSB_EMITTER_TYPE_LIGHT, 1, ADSB_FLAGS, ADSB_SQUAWK_VFR))
    return out


GENERATORS: dict[int, Callable[[TelemetrySource], Any]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: gen_heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: gen_sys_status,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gen_gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: gen_global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: gen_local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: gen_attitude,
    M.MAVLINK_MSG_ID_VFR_HUD: gen_vfr_hud,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: gen_extended_sys_state,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: gen_battery_status,
    M.MAVLINK_MSG_ID_HOME_POSITION: gen_home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gen_gps_global_origin,
    M.MAVLINK_MSG_ID_FENCE_STATUS: gen_fence_status,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: gen_position_target_local_ned,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: gen_mission_current,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: gen_system_time,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: gen_autopilot_version,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: gen_ekf_status_report,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: gen_estimator_status,
    M.MAVLINK_MSG_ID_OBSTACLE_DISTANCE: gen_obstacle_distance,
    M.MAVLINK_MSG_ID_DISTANCE_SENSOR: gen_distance_sensor,
    M.MAVLINK_MSG_ID_ADSB_VEHICLE: gen_adsb_vehicle,
}
