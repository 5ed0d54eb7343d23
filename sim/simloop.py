"""The simulation loop: fixed simulated steps of the point-mass dynamics, and the periodic work.

Simulated time = wall time x speedup; physics runs in PHYSICS_DT_S steps so a flight is the same
at any speedup. The truth (snapshot, in-memory track, truth log) is sampled at LOG_RATE_HZ of
simulated time. Errors here are the vehicle's own (sim/strict.py).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from typing import TYPE_CHECKING

import pymap3d
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .physics import point_mass as dyn
from . import failsafes, guidance, modes, telemetry
from .autopilot.flight_profiles import ShapeInputs
from .state import VehicleState
from .link.streams import SENSOR_IDS

if TYPE_CHECKING:
    from .vehicle import MockVehicle

log = logging.getLogger(__name__)

M = mavlink
PHYSICS_DT_S = 0.02
MAX_CATCHUP_S = 0.2  # simulated seconds stepped per tick at most (see run)
LOG_RATE_HZ = 10.0
TICK_WALL_S = 0.005


async def run(v: MockVehicle) -> None:
    """The vehicle's background task: fixed physics steps catching up with wall time x speedup."""
    assert v._loop is not None
    loop = v._loop
    speedup = v.config.speedup
    # At most MAX_CATCHUP_S of simulated time per tick: after the host stalls, incoming
    # datagrams (setpoints) are read between ticks instead of the vehicle living through a
    # second of silence at once and declaring an offboard loss. When it cannot keep up,
    # simulated time slows down, as lockstep SITL does.
    max_steps = max(1, int(round(MAX_CATCHUP_S / PHYSICS_DT_S)))
    tick_s = max(TICK_WALL_S, min(4 * TICK_WALL_S, PHYSICS_DT_S / speedup))  # ~one physics step per tick
    while not v._errors.failed:  # strict: the first error of the vehicle's own code stops it
        await asyncio.sleep(tick_s)
        target_s = (loop.time() - v._t0_wall) * speedup
        steps = 0
        try:
            while v._sim_time_s + PHYSICS_DT_S <= target_s + 1e-9 and steps < max_steps:
                physics_step(v)
                steps += 1
        except Exception as exc:
            v._errors.record("simulation step failed", exc, "sim_errors")
            if v._errors.failed:
                return
            v._sim_time_s = round(v._sim_time_s + PHYSICS_DT_S, 9)
        if steps == max_steps:  # behind: slow simulated time down rather than jump
            v._t0_wall = loop.time() - v._sim_time_s / speedup
        try:
            periodic(v)
        except Exception as exc:
            v._errors.record("periodic work failed", exc)


def physics_step(v: MockVehicle) -> None:
    """One PHYSICS_DT_S step: failsafes, guidance, dynamics, touchdown/takeoff, fence, battery, log."""
    t = v._sim_time_s
    failsafes.step(v, t)
    shape_in = ShapeInputs(t, v._mode, v._armed, v._pm, v._takeoff_alt_m is not None)
    cmd = v._shaper.shape(shape_in, guidance.controller(v, t))  # as the real autopilot flies it
    limits = guidance.current_limits(v)
    was_on_ground = v._pm.on_ground
    v._pm = dyn.step(v._pm, cmd, limits, PHYSICS_DT_S, v._tracker.lag_s)
    v._tracker.advance()
    v._sim_time_s = t = round(t + PHYSICS_DT_S, 9)
    pm = v._pm
    if not pm.on_ground:
        if v._armed and not v._flew_since_arm and v.config.traffic is not None:
            v.config.traffic.clock.took_off(t)  # lift-off: a "takeoff" traffic clock starts now
        v._flew_since_arm = v._flew_since_arm or v._armed
        v._ground_since_s = None
        if v._takeoff_alt_m is not None and -pm.down_m >= v._takeoff_alt_m - 0.3:
            modes.takeoff_done(v)
    elif not was_on_ground:
        v._ground_since_s = t
        v._ap_flying = False
        modes.on_touchdown(v)
    if pm.on_ground and v._ground_since_s is None:
        v._ground_since_s = t
    modes.auto_disarm(v, t)
    for b in v.fence.update(t, pm.north_m, pm.east_m):
        failsafes.on_breach(v, b)
    for c in v.collisions.update(t, pm.north_m, pm.east_m):
        log.warning("collision with %s at %.1f s (%.2f, %.2f)", c.obstacle, t, c.north_m, c.east_m)
        if v._log is not None:
            v._log.write({"event": "collision", "t_s": round(t, 3), "north_m": c.north_m, "east_m": c.east_m,
                          "down_m": pm.down_m, "obstacle": c.obstacle,
                          "collision_count": v.collisions.collision_count})
    if v._armed:
        v._battery_pct = max(0.0, v._battery_pct - PHYSICS_DT_S / 12.0)  # 5 %/min: ~20 min endurance
    if t + 1e-9 >= v._next_log_s:
        v._next_log_s += 1.0 / LOG_RATE_HZ
        v._snapshot = make_snapshot(v)
        v._track.append((t, pm.north_m, pm.east_m, pm.down_m))
        if v._log is not None:
            s = v._snapshot
            v._log.write({"t_s": round(t, 3), "north_m": s.north_m, "east_m": s.east_m, "down_m": s.down_m,
                          "vn": s.vn, "ve": s.ve, "vd": s.vd, "lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
                          "alt_m": s.alt_m, "armed": s.armed, "mode": s.mode, "landed": s.landed,
                          "breach_count": s.breach_count, "in_breach": s.in_breach, "yaw_deg": s.yaw_deg,
                          "collision_count": s.collision_count, "in_collision": s.in_collision})


def periodic(v: MockVehicle) -> None:
    """Once per tick: snapshot, peers and signing upkeep, mission timeouts, GPS glitch texts, streams."""
    v._snapshot = make_snapshot(v)
    now_wall = time.monotonic()
    v._link.tick(now_wall)
    v.missions.tick(now_wall)
    t = v._sim_time_s
    edge = v.faults.glitch_edge(t)
    if edge is not None:  # ArduCopter events.cpp gpsglitch_check texts; PX4 reports the position jump
        if v.dialect.is_px4:
            # PX4's estimator check (a 25 m accuracy is over EKF2_REQ_EPH); it sends no "cleared" text
            text = "GPS Horizontal Position Error too high" if edge == "start" else None
        else:
            text = "GPS Glitch or Compass error" if edge == "start" else "Glitch cleared"
        if text is not None:
            telemetry.statustext(v, text, M.MAV_SEVERITY_CRITICAL)
        if v._log is not None:
            v._log.write({"event": "gps_glitch", "t_s": t, "state": edge})
    scan_msgs: list = []  # one proximity scan's OBSTACLE_DISTANCE + DISTANCE_SENSORs: one datagram
    for mid in v._streams.due(t, now_wall):
        if mid in SENSOR_IDS:
            scan_msgs += telemetry.messages_for(v, mid)
        else:
            telemetry.send_message_id(v, mid)
    if scan_msgs:
        v._link.send_many(scan_msgs)
    if v.dialect.is_px4:  # ids 8, 380, 411, 436 that ardupilotmega does not know (sim/autopilot/events.py)
        for mid in v._px4_extras.due(t):
            v._send_msg(telemetry.px4_extra(v, mid))


def make_snapshot(v: MockVehicle) -> VehicleState:
    """The true state now (local NED relative to home, and geodetic)."""
    pm = v._pm
    lat, lon, alt = pymap3d.ned2geodetic(pm.north_m, pm.east_m, pm.down_m,
                                         v.origin.lat_deg, v.origin.lon_deg, v.origin.alt_m)
    return VehicleState(
        time_s=v._sim_time_s, north_m=pm.north_m, east_m=pm.east_m, down_m=pm.down_m,
        vn=pm.vn_mps, ve=pm.ve_mps, vd=pm.vd_mps, lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt),
        rel_alt_m=-pm.down_m, yaw_deg=math.degrees(pm.yaw_rad) % 360.0, armed=v._armed, mode=v._mode,
        landed=pm.on_ground, landed_state=modes.landed_state(v), breach_count=v.fence.breach_count,
        in_breach=v.fence.breached, collision_count=v.collisions.collision_count,
        in_collision=v.collisions.in_collision)
