"""The mock behaves like real ArduCopter / PX4 (issue 10 item 5, notes/real-autopilots-observed.md).

pymavlink clients over UDP loopback. Durations are read from the vehicle's simulated clock (truth
track and truth-log events), never from the wall clock; waits are wait_until(predicate, timeout).
"""

from __future__ import annotations

import struct
import threading
import time
from typing import Callable

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega, development
from pymavlink.generator.mavcrc import x25crc

from sim.physics import point_mass as dyn
from sim.autopilot.events import CRC_EXTRA, EVENTS, event_id, events_for_statustext
from sim.log import read_log
from sim.physics.horizontal import motion_for
from sim.physics.tracking import ARDUPILOT_TRACKING, Tracker

MAV = mavutil.mavlink
NAN = float("nan")
OFFBOARD = 6 << 16
OFFBOARD_OR_HOLD = {"OFFBOARD": OFFBOARD, "AUTO.LOITER": (4 << 16) | (3 << 24)}


# --- helpers ------------------------------------------------------------------------------------
class Streamer:
    """Sends SET_POSITION_TARGET_LOCAL_NED at ~20 Hz wall; the target is a function of simulated time."""

    def __init__(self, c, v, target: Callable[[float], tuple[float, float, float]]):
        self._c, self._v, self.target = c, v, target
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.last_sent_sim_s = 0.0

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            t = self._v.state.time_s
            n, e, d = self.target(t)
            self._c.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, 3576, n, e, d,
                                                             0, 0, 0, 0, 0, 0, 0, 0)
            self.last_sent_sim_s = t

    def __enter__(self) -> "Streamer":
        if not self._thread.is_alive() and not self._stop.is_set():
            self._thread.start()
        return self

    def stop(self) -> float:
        """Stop; returns the simulated time of the last setpoint sent."""
        self._stop.set()
        self._thread.join(2.0)
        return self.last_sent_sim_s

    def __exit__(self, *exc) -> None:
        self.stop()


def ap_takeoff(v, c, alt: float) -> float:
    """GUIDED, arm, NAV_TAKEOFF; returns the simulated time the takeoff was accepted."""
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == 0
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert c.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == 0
    t0 = v.state.time_s
    v.wait_until_blocking(lambda s: s.rel_alt_m > alt - 0.3, 60)
    return t0


def px4_offboard_airborne(v, c, alt: float, target=None) -> Streamer:
    """Arm in AUTO.LOITER, stream a setpoint, OFFBOARD: the setpoint above ground takes off."""
    st = Streamer(c, v, target or (lambda t: (0.0, 0.0, -alt))).__enter__()
    v.wait_until_blocking(lambda s: s.time_s > 1.0, 10)
    assert c.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    time.sleep(0.3)
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 6, 0) == 0
    v.wait_until_blocking(lambda s: s.mode == "OFFBOARD" and s.rel_alt_m > alt - 0.5, 40)
    return st


def mode_events(log_path) -> list[dict]:
    return [r for r in read_log(log_path) if r.get("event") == "mode"]


# --- 1. tracking error and EKF noise ---------------------------------------------------------------
def _corner_path(t: float, t0: float, speed: float = 2.0) -> tuple[float, float, float]:
    """Targets on the edge of a margin: east along north = 0 to (0, 20), then south along east = 20."""
    s = max(0.0, (t - t0) * speed)
    if s <= 20.0:
        return (0.0, s, -10.0)
    return (-(min(s, 40.0) - 20.0), 20.0, -10.0)


def _fly_corner(v, c) -> float:
    """Flies the corner path; returns the deepest truth excursion past the target lines (m)."""
    ap = v.dialect.name == "ardupilot"
    if ap:
        ap_takeoff(v, c, 10.0)
        st = None
    else:
        st = px4_offboard_airborne(v, c, 10.0)
    v.wait_until_blocking(lambda s: abs(s.rel_alt_m - 10.0) < 0.5, 30)
    t0 = v.state.time_s + 1.0
    if st is None:
        st = Streamer(c, v, lambda t: _corner_path(t, t0)).__enter__()
    else:
        st.target = lambda t: _corner_path(t, t0)
    with st:
        v.wait_until_blocking(lambda s: s.time_s > t0 + 25.0, 60)
    depth = 0.0
    for (t, n, e, _d) in v.track:
        if t < t0:
            continue
        depth = max(depth, n, e - 20.0)  # "inside the margin": north of the first line, east of the second
    return depth


@pytest.mark.timeout(120)
@pytest.mark.parametrize("dialect,lo,hi", [("ardupilot", 0.005, 0.3), ("px4", 0.15, 1.5)])
def test_tracking_error_takes_the_vehicle_over_a_margin_line(threaded_vehicle, client_factory, dialect, lo, hi):
    v = threaded_vehicle(dialect=dialect, speedup=5.0, seed=4)
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        depth = _fly_corner(v, c)
    assert lo <= depth <= hi, depth


@pytest.mark.timeout(120)
def test_ideal_has_no_wander_and_no_estimator_noise(threaded_vehicle, client_factory):
    """`ideal` takes the noise away, not the autopilot's controller: the corner is flown as PX4's
    position controller flies it (a fraction of a metre past the lines), the report is the truth."""
    v = threaded_vehicle(dialect="px4", speedup=5.0, ideal=True)
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        depth = _fly_corner(v, c)
    assert 0.0 < depth < 1.5
    c.drain()
    lp = c.recv("LOCAL_POSITION_NED", cond=lambda m: abs(m.z + 10.0) < 0.5)
    assert lp is not None
    s = v.state
    assert abs(lp.z - s.down_m) < 0.05  # no EKF noise (the vehicle hovers: truth moves < 5 cm per report)


@pytest.mark.timeout(120)
def test_px4_reported_altitude_wanders_like_sih_baro_truth_does_not(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=8.0, seed=2)
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        st = px4_offboard_airborne(v, c, 10.0)
        with st:
            v.wait_until_blocking(lambda s: abs(s.rel_alt_m - 10.0) < 0.2, 30)
            c.drain()
            t_end = v.state.time_s + 60.0
            reported = []
            while v.state.time_s < t_end:
                m = c.recv("GLOBAL_POSITION_INT", 2.0)
                if m is not None:
                    reported.append(m.relative_alt / 1000.0)
    truth = [-d for (t, _n, _e, d) in v.track if t > t_end - 60.0]
    assert len(reported) > 100
    assert max(reported) - min(reported) > 0.8          # observed 9.2-11.7 m at a 10 m target
    assert 7.5 < min(reported) and max(reported) < 12.5
    assert max(truth) - min(truth) < 0.3                 # the noise is on the report, not the vehicle


def test_tracker_is_seeded_and_ardupilot_noise_is_centimetres():
    def run(seed):
        tr = Tracker(ARDUPILOT_TRACKING, np.random.default_rng([seed, 1]), 0.02)
        out = []
        for _ in range(20_000):
            tr.advance()
            out.append(tr.ekf_ned_m + tr.wander_ne_m)
        return np.array(out)
    a, b, other = run(1), run(1), run(2)
    assert np.array_equal(a, b) and not np.array_equal(a, other)
    assert 0.01 < a[:, 0].std() < 0.04 and 0.02 < a[:, 3].std() < 0.08  # EKF ~2 cm, wander ~4 cm


def test_each_dialect_overshoots_a_step_as_its_autopilot_does():
    """A 2 m step through the point-mass step with each dialect's fitted motion: ArduCopter SITL
    overshot 0.13 m, PX4 SIH 0.11-0.24 m (tests/data/traces); the ideal profile does not."""
    lim = dyn.Limits(max_speed_h_mps=5.0)

    def peak(motion):
        s = dyn.PointMass(on_ground=False, down_m=-10.0)
        best = 0.0
        for _ in range(500):
            s = dyn.step(s, dyn.GoTo(2.0, 0.0, -10.0), lim, 0.02, motion=motion)
            best = max(best, s.north_m)
        return best - 2.0
    assert peak(None) <= 1e-9
    assert 0.03 < peak(motion_for("ardupilot", {}, None, 0.02)) < 0.2
    assert 0.05 < peak(motion_for("px4", {}, None, 0.02)) < 0.4


# --- 2. fence capacity ---------------------------------------------------------------------------
def _circles(v, n: int) -> list[dict]:
    items = []
    for i in range(n):
        lat, lon = v.origin.to_latlon(50.0 * (i // 10), 50.0 * (i % 10))
        items.append(dict(command=5004, param1=5.0, x=int(round(lat * 1e7)), y=int(round(lon * 1e7))))
    return items


def _squares(v, n: int) -> list[dict]:
    """``n`` 10 m exclusion squares (4 items, 2 + 8·4 = 34 B of ArduPilot fence storage each)."""
    items = []
    for i in range(n):
        n0, e0 = 50.0 * (i // 10), 50.0 * (i % 10)
        for dn, de in ((0, 0), (0, 10), (10, 10), (10, 0)):
            lat, lon = v.origin.to_latlon(n0 + dn, e0 + de)
            items.append(dict(command=5002, param1=4.0, x=int(round(lat * 1e7)), y=int(round(lon * 1e7))))
    return items


@pytest.mark.timeout(90)
@pytest.mark.parametrize("dialect,cap", [("ardupilot", 70), ("px4", 64)])
def test_fence_capacity_by_dialect(threaded_vehicle, client_factory, dialect, cap):
    v = threaded_vehicle(dialect=dialect, speedup=4.0)
    c = client_factory(v.listen_address[1])
    assert v.fence_capacity == cap
    c.drain()
    assert c.upload(_circles(v, cap + 1), MAV.MAV_MISSION_TYPE_FENCE) == MAV.MAV_MISSION_NO_SPACE
    text = c.recv("STATUSTEXT", 1.5, cond=lambda t: "items are supported" in t.text)
    if dialect == "ardupilot":
        assert text is not None and text.text == f"Only {cap} items are supported"
    else:
        assert text is None  # PX4 answers NO_SPACE without a text
    assert v.fence.zones == []
    # PX4 takes as many as it counts; 70 circles pass ArduCopter's count but not its 560 B (914 B)
    fits = cap if dialect == "px4" else 42  # 4 + 42 * 13 = 550 B
    assert c.upload(_circles(v, fits), MAV.MAV_MISSION_TYPE_FENCE) == 0
    assert len(v.fence.zones) == fits


@pytest.mark.timeout(90)
@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_arducopter_refuses_a_fence_over_its_storage_bytes_after_the_last_item(threaded_vehicle, client_factory,
                                                                                dialect):
    """17 squares are 68 items, 4 + 17 * 34 = 582 B. ArduCopter passes the count (<= 70),
    requests every item, then answers MAV_MISSION_ERROR with "Fence exceeds storage size" and
    keeps its fence; 16 squares (548 B) it takes. PX4 refuses 68 > 64 at MISSION_COUNT."""
    v = threaded_vehicle(dialect=dialect, speedup=4.0)
    c = client_factory(v.listen_address[1])
    assert c.upload(_squares(v, 16), MAV.MAV_MISSION_TYPE_FENCE) == 0 and len(v.fence.zones) == 16
    c.drain()
    if dialect == "px4":  # PX4 counts items only: 68 > 64 is refused at MISSION_COUNT, 64 taken whatever their bytes
        assert c.upload(_squares(v, 17), MAV.MAV_MISSION_TYPE_FENCE) == MAV.MAV_MISSION_NO_SPACE
        assert c.upload(_circles(v, 64), MAV.MAV_MISSION_TYPE_FENCE) == 0 and len(v.fence.zones) == 64
        return
    texts: list[str] = []
    assert c.upload(_squares(v, 17), MAV.MAV_MISSION_TYPE_FENCE, texts=texts) == MAV.MAV_MISSION_ERROR
    assert "Fence exceeds storage size" in texts  # sent by write_fence, before the ACK
    assert len(v.fence.zones) == 16  # the stored fence is unchanged


@pytest.mark.timeout(60)
def test_fence_capacity_is_configurable(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=4.0, fence_capacity=3)
    c = client_factory(v.listen_address[1])
    assert c.upload(_circles(v, 4), MAV.MAV_MISSION_TYPE_FENCE) == MAV.MAV_MISSION_NO_SPACE
    assert c.upload(_circles(v, 3), MAV.MAV_MISSION_TYPE_FENCE) == 0
    # ArduPilot's item limit follows its storage: 672 B (a Pixhawk) hold 84 items, 51 circles (667 B)
    v2 = threaded_vehicle(dialect="ardupilot", speedup=4.0, fence_storage_b=672)
    c2 = client_factory(v2.listen_address[1])
    assert v2.fence_capacity == 84
    assert c2.upload(_circles(v2, 52), MAV.MAV_MISSION_TYPE_FENCE) == MAV.MAV_MISSION_ERROR
    assert c2.upload(_circles(v2, 51), MAV.MAV_MISSION_TYPE_FENCE) == 0


# --- 3. ArduCopter stick modes without RC, BRAKE ----------------------------------------------------
@pytest.mark.timeout(90)
def test_ardupilot_loiter_without_rc_descends_and_lands(threaded_vehicle, client_factory, tmp_path):
    log = tmp_path / "t.jsonl"
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0, log_path=str(log))
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        ap_takeoff(v, c, 15.0)
        assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 5) == 0  # LOITER
        v.wait_until_blocking(lambda s: s.landed, 30)
        v.wait_until_blocking(lambda s: not s.armed, 30)
    t_loiter = next(r["t_s"] for r in mode_events(log) if r["to"] == "LOITER")
    t_ground = next(t for (t, _n, _e, d) in v.track if t > t_loiter and d >= 0.0)
    assert 5.5 <= t_ground - t_loiter <= 9.0  # observed 15 m -> ground in ~7 s
    assert v.state.mode == "LOITER"


@pytest.mark.timeout(90)
@pytest.mark.parametrize("mode,number", [("BRAKE", 17), ("GUIDED", 4)])
def test_ardupilot_brake_and_guided_hold_without_sticks(threaded_vehicle, client_factory, mode, number):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0)
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        ap_takeoff(v, c, 10.0)
        assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, number) == 0
        assert c.wait_heartbeat(cond=lambda h: h.custom_mode == number) is not None
        t0 = v.state.time_s
        v.wait_until_blocking(lambda s: s.time_s > t0 + 15.0, 20)
    assert v.state.mode == mode and v.state.armed
    assert min(-d for (t, _n, _e, d) in v.track if t > t0) > 9.5


@pytest.mark.timeout(60)
def test_ardupilot_poshold_and_althold_follow_the_low_stick(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=5.0)
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        ap_takeoff(v, c, 10.0)
        v.pilot_set_mode("POSHOLD")
        v.wait_until_blocking(lambda s: s.rel_alt_m < 7.0, 20)
        v.pilot_set_mode("ALT_HOLD")
        v.wait_until_blocking(lambda s: s.landed, 20)


# --- 4. PX4 offboard loss ---------------------------------------------------------------------------
@pytest.mark.timeout(120)
def test_px4_offboard_loss_returns_then_resumes_offboard(threaded_vehicle, client_factory, tmp_path):
    log = tmp_path / "t.jsonl"
    v = threaded_vehicle(dialect="px4", speedup=4.0, log_path=str(log))
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        st = px4_offboard_airborne(v, c, 10.0)
        t_stop = st.stop()
        s = v.wait_until_blocking(lambda s: s.mode == "AUTO.RTL", 10)
        v.wait_until_blocking(lambda s: s.rel_alt_m > 14.0, 20)  # climbing to RTL_RETURN_ALT (30 m)
        st2 = Streamer(c, v, lambda t: (0.0, 0.0, -12.0)).__enter__()
        with st2:
            v.wait_until_blocking(lambda s: s.mode == "OFFBOARD", 10)
            v.wait_until_blocking(lambda s: abs(s.rel_alt_m - 12.0) < 1.0, 30)
    ev = mode_events(log)
    rtl = next(r for r in ev if r["to"] == "AUTO.RTL")
    assert rtl["reason"] == "offboard loss" and 1.6 <= rtl["t_s"] - t_stop <= 2.5  # observed 1.9-2.0 s
    back = next(r for r in ev if r["t_s"] > rtl["t_s"] and r["to"] == "OFFBOARD")
    assert back["reason"] == "offboard regained"
    assert s.armed


@pytest.mark.timeout(120)
def test_px4_explicit_hold_action_is_kept(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=4.0, params={"COM_OBL_RC_ACT": 5})
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        st = px4_offboard_airborne(v, c, 8.0)
        st.stop()
        v.wait_until_blocking(lambda s: s.mode == "AUTO.LOITER", 10)
        with Streamer(c, v, lambda t: (0.0, 0.0, -8.0)):
            t0 = v.state.time_s
            v.wait_until_blocking(lambda s: s.time_s > t0 + 4.0, 10)
        assert v.state.mode == "AUTO.LOITER"


@pytest.mark.timeout(120)
def test_px4_restores_user_mode_after_landing_and_disarm(threaded_vehicle, client_factory, tmp_path):
    log = tmp_path / "t.jsonl"
    v = threaded_vehicle(dialect="px4", speedup=6.0, log_path=str(log))
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        st = px4_offboard_airborne(v, c, 4.0)
        with st:
            assert c.command(MAV.MAV_CMD_NAV_LAND, *[NAN] * 7) == 0
            v.wait_until_blocking(lambda s: s.mode == "AUTO.LAND", 5)
            st.target = lambda t: (0.0, 0.0, 0.0)
            s = v.wait_until_blocking(lambda s: not s.armed, 40)
            s = v.wait_until_blocking(lambda s: s.mode == "OFFBOARD", 5)
    order = [r["to"] for r in mode_events(log)]
    assert order[-2:] == ["AUTO.LAND", "OFFBOARD"]


# --- 5. PX4 STATUSTEXT to ground stations only, EVENT to all, extra ids ---------------------------------
def _raw(msg) -> tuple[int, bytes, bool]:
    """(msg id, payload, CRC ok) of a MAVLink 2 frame pymavlink could not name: the CRC is recomputed with
    the message's CRC_EXTRA, as a decoder that knows the message would."""
    buf = bytes(msg.get_msgbuf())
    assert buf[0] == 0xFD
    plen = buf[1]
    mid = buf[7] | buf[8] << 8 | buf[9] << 16
    crc = x25crc(buf[1:10 + plen])
    crc.accumulate(struct.pack("B", CRC_EXTRA[mid]))
    return mid, buf[10:10 + plen], crc.crc == struct.unpack("<H", buf[10 + plen:12 + plen])[0]


def _collect(c, types, seconds: float) -> list:
    out, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = c.recv(types, max(0.01, deadline - time.monotonic()))
        if m is not None:
            out.append(m)
    return out


def _event_ids(msgs) -> list[int]:
    ids = []
    for m in msgs:
        if m.get_type() == "UNKNOWN_410":
            mid, payload, ok = _raw(m)
            assert mid == 410 and ok
            ids.append(struct.unpack("<I", payload.ljust(53, b"\0")[:4])[0])
    return ids


@pytest.mark.timeout(90)
def test_px4_statustext_only_to_gcs_events_to_everyone(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=4.0)
    port = v.listen_address[1]
    gcs = client_factory(port)
    onboard = client_factory(port, source_system=1, source_component=191)
    onboard.heartbeat = lambda: onboard.m.mav.heartbeat_send(MAV.MAV_TYPE_ONBOARD_CONTROLLER,  # type: ignore
                                                             MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    onboard.heartbeat()
    time.sleep(0.2)
    gcs.drain()
    onboard.drain()
    # OFFBOARD without a setpoint stream: refused with a reason
    onboard.m.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
    got = _collect(onboard, ["COMMAND_ACK", "STATUSTEXT", "UNKNOWN_410"], 2.0)
    (spec,) = events_for_statustext("Switching to mode 'Offboard' is currently not possible")
    assert spec.id == event_id("commander_modeswitch_not_avail")
    assert any(m.get_type() == "COMMAND_ACK" and m.result == MAV.MAV_RESULT_TEMPORARILY_REJECTED for m in got)
    assert spec.id in _event_ids(got)
    assert not any(m.get_type() == "STATUSTEXT" for m in got)  # the onboard controller gets no STATUSTEXT
    at_gcs = _collect(gcs, ["STATUSTEXT", "UNKNOWN_410"], 1.0)
    assert any(m.get_type() == "STATUSTEXT" and "Offboard" in m.text for m in at_gcs)
    assert spec.id in _event_ids(at_gcs)
    mid, payload, _ = _raw(next(m for m in at_gcs if m.get_type() == "UNKNOWN_410"))
    assert payload.ljust(53, b"\0")[12] & 0x0F == 2  # log level: critical


@pytest.mark.timeout(60)
def test_px4_extra_message_ids_are_valid_frames_at_about_2_8_per_second(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=4.0)
    c = client_factory(v.listen_address[1])
    counts = {8: 0, 380: 0, 411: 0, 436: 0}
    t0 = v.state.time_s
    dev = development.MAVLink(None)
    deadline = time.monotonic() + 10.0
    apm = ardupilotmega.MAVLink(None)
    apm.robust_parsing = True
    while v.state.time_s < t0 + 20.0 and time.monotonic() < deadline:
        # the test client's dialect (MAVLINK_DIALECT) may know CURRENT_MODE; ardupilotmega knows none of them
        m = c.recv(["UNKNOWN_8", "UNKNOWN_380", "UNKNOWN_411", "UNKNOWN_436", "CURRENT_MODE"], 0.5)
        if m is None:
            continue
        frame = bytes(m.get_msgbuf())
        parsed = apm.parse_buffer(frame)
        assert parsed and isinstance(parsed[0], ardupilotmega.MAVLink_unknown)  # unknown, but not bad data
        mid, _payload, ok = _raw(parsed[0])
        assert ok
        counts[mid] += 1
        if mid == 436:  # development.xml knows CURRENT_MODE: it decodes with a good CRC
            decoded = dev.parse_buffer(frame)
            assert decoded and decoded[0].get_type() == "CURRENT_MODE"
            assert decoded[0].custom_mode == decoded[0].intended_custom_mode == OFFBOARD_OR_HOLD[v.state.mode]
    span = v.state.time_s - t0
    assert all(n > 0 for n in counts.values()), counts
    assert 2.0 <= sum(counts.values()) / span <= 3.6, (counts, span)
    assert c.m.mav.total_receive_errors == 0


def test_event_table_ids_are_distinct_and_px4_namespaced():
    ids = [e.id for e in EVENTS]
    assert len(set(ids)) == len(ids)
    assert all(i >> 24 == 1 for i in ids)


# --- 6. PX4: no FENCE_STATUS, breach reported by event and truth ----------------------------------------
@pytest.mark.timeout(90)
def test_px4_does_not_stream_fence_status_and_reports_breach_by_event(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="px4", speedup=6.0, params={"GF_ACTION": 1})
    c = client_factory(v.listen_address[1])
    lat, lon = v.origin.to_latlon(12.0, 0.0)
    assert c.upload([dict(command=5004, param1=4.0, x=int(lat * 1e7), y=int(lon * 1e7))],
                    MAV.MAV_MISSION_TYPE_FENCE) == 0
    assert c.command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 162, 1e6) == MAV.MAV_RESULT_DENIED
    with c.heartbeating():
        st = px4_offboard_airborne(v, c, 5.0)
        with st:
            st.target = lambda t: (20.0, 0.0, -5.0)
            got = []  # read while waiting: an unread socket overflows and drops datagrams
            deadline = time.monotonic() + 30.0
            while v.breach_count < 1 and time.monotonic() < deadline:
                got += _collect(c, ["UNKNOWN_410", "FENCE_STATUS"], 0.2)
            got += _collect(c, ["UNKNOWN_410", "FENCE_STATUS"], 2.0)
    (spec,) = events_for_statustext("Geofence violation: approaching or outside geofence")
    assert spec.id == 0x01022EAB  # check_gf_violation_custom_gf, as PX4 main sent it
    assert spec.id in _event_ids(got), (v.autopilot.events.sent, [m.get_type() for m in got])
    assert not any(m.get_type() == "FENCE_STATUS" for m in got)


# --- 7. takeoff / landing durations, mode changes in the 1 Hz HEARTBEAT -----------------------------------
@pytest.mark.timeout(120)
def test_ardupilot_takeoff_and_land_durations(threaded_vehicle, client_factory, tmp_path):
    log = tmp_path / "t.jsonl"
    v = threaded_vehicle(dialect="ardupilot", speedup=8.0, log_path=str(log))
    c = client_factory(v.listen_address[1])
    with c.heartbeating():
        t0 = ap_takeoff(v, c, 15.0)
        t_up = v.state.time_s
        assert c.command(MAV.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0) == 0
        v.wait_until_blocking(lambda s: not s.armed, 60)
    assert 9.5 <= t_up - t0 <= 12.0          # observed ~10.7 s to 15 m
    recs = read_log(log)
    t_land = next(r["t_s"] for r in recs if r.get("event") == "mode" and r["to"] == "LAND")
    t_disarm = next(r["t_s"] for r in recs if r.get("event") == "disarmed")
    assert 22.0 <= t_disarm - t_land <= 30.0  # observed ~27 s from 15 m (mock: ~24 s)


@pytest.mark.timeout(60)
def test_mode_changes_show_in_the_1hz_heartbeat_only(threaded_vehicle, client_factory):
    v = threaded_vehicle(dialect="ardupilot", speedup=2.0)
    c = client_factory(v.listen_address[1])
    c.drain()
    t0 = v.state.time_s
    n_hb = 0
    for number in (4, 5, 17, 4, 5, 17, 4, 5):
        c.m.mav.command_long_send(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, 1, number, 0, 0, 0, 0, 0)
        n_hb += int(c.recv("HEARTBEAT", 0.05) is not None)
    while v.state.time_s < t0 + 3.0:
        n_hb += int(c.recv("HEARTBEAT", 0.2) is not None)
    span = v.state.time_s - t0
    assert n_hb <= span + 1.5, (n_hb, span)


# --- 8. result codes -------------------------------------------------------------------------------------
@pytest.mark.timeout(60)
@pytest.mark.parametrize("dialect,expected", [("ardupilot", MAV.MAV_RESULT_FAILED), ("px4", MAV.MAV_RESULT_DENIED)])
def test_invalid_mode_result(threaded_vehicle, client_factory, dialect, expected):
    v = threaded_vehicle(dialect=dialect, speedup=2.0)
    c = client_factory(v.listen_address[1])
    assert c.command(MAV.MAV_CMD_DO_SET_MODE, 1, 99, 0) == expected
    if dialect == "ardupilot":
        c.m.mav.set_mode_send(1, 1, 99)
        ack = c.recv("COMMAND_ACK", 3.0, cond=lambda a: a.command == MAV.MAVLINK_MSG_ID_SET_MODE)
        assert ack is not None and ack.result == MAV.MAV_RESULT_FAILED


def test_cli_ideal_and_fence_capacity_options():
    from sim.cli import build_parser, config_from_args, main
    cfg = config_from_args(build_parser().parse_args(["--ideal", "--fence-capacity", "5", "--out", "none"]))
    assert cfg.ideal and cfg.fence_capacity == 5
    cfg = config_from_args(build_parser().parse_args(["--out", "none"]))
    assert not cfg.ideal and cfg.fence_capacity is None and cfg.fence_storage_b == 560
    assert config_from_args(build_parser().parse_args(["--fence-storage", "672", "--out", "none"])).fence_storage_b == 672
    assert main(["--fence-capacity", "-1"]) == 2
    assert main(["--fence-storage", "4"]) == 2


def test_docs_event_table_matches_the_mock():
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[2] / "docs" / "sim.md").read_text(encoding="utf-8")
    for e in EVENTS:
        assert f"| {e.id} | 0x{e.id:08X} | `{e.name}` | {e.text} | {e.level} |" in doc, e.name
    assert "geofence_violated" not in doc  # a name PX4 never sends
