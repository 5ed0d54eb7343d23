"""One vehicle interface over ArduPilot and PX4: telemetry snapshot, commands with COMMAND_ACK,
modes, arming, takeoff, the setpoint stream, land/RTL/hold, fence and mission transfer.

The telemetry listener is the only writer of :class:`VehicleState`. Every wait on the vehicle
is bounded (``asyncio.timeout``); every command waits for its COMMAND_ACK, is retried on
timeout, and a refusal raises :class:`CommandRejected` with the MAV_RESULT and the latest
STATUSTEXT.

Frames. Planning happens in a :class:`LocalFrame` anchored at the vehicle's local origin: the
EKF origin (GPS_GLOBAL_ORIGIN) when the autopilot reports one, else HOME_POSITION
(``origin_source`` says which; both are logged). Setpoints:

- ``setpoint_frame="auto"`` (default): SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED) when
  the planning origin *is* the EKF origin — the frame both autopilots support best and the one
  LOCAL_POSITION_NED is measured in, so command and measurement cannot disagree — and
  SET_POSITION_TARGET_GLOBAL_INT (GLOBAL_RELATIVE_ALT_INT) when only home is known, because
  LOCAL_NED is relative to the EKF origin, which is not always home; a global target is immune
  to that mismatch.
- ``"local"`` / ``"global"`` force one.

Measured position: LOCAL_POSITION_NED (x, y) when the origin is the EKF origin, else
GLOBAL_POSITION_INT converted into the planning frame.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
import re
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight import transfer
from companion.flight.dialects import ARDUPILOT, Dialect, dialect_for_autopilot
from companion.flight.errors import CommandRejected, CommandTimeout, ModeChangedByPilot, NotReady, SigningRefused
from companion.flight.trust import PositionTrust, TrustConfig
from companion.geo.frames import LocalFrame
from companion.mavlink.errors import LinkTimeout
from companion.mavlink.link import Link

log = logging.getLogger(__name__)

SetpointFrame = Literal["auto", "local", "global"]
POSITION_ONLY_MASK = 0x0DF8  # ignore velocity, acceleration, yaw, yaw rate (POSITION_TARGET_TYPEMASK)
LANDED_ON_GROUND = mav2.MAV_LANDED_STATE_ON_GROUND
#: A silence from the vehicle at least this long (vehicle seconds) is an outage: telemetry streams at
#: >= 10 Hz, so even 30 % loss leaves gaps well below it.
OUTAGE_GAP_S = 0.7
#: What autopilots say when a link-loss failsafe fires (PX4 "Failsafe: offboard signal lost" / "no
#: datalink", ArduPilot "GCS Failsafe"); "... Cleared" / "regained" are not matched.
FAILSAFE_TEXT = re.compile(r"failsafe(?!.*clear)|signal lost|no datalink", re.IGNORECASE)
def recent_wall_s(window_s: float, time_scale: float) -> float:
    """A "just happened" window of ``window_s`` vehicle seconds on the wall clock, never below 1 s:
    at a mock's speedup 20, 5 s of vehicle time is 0.25 s of wall time — less than a busy host may
    take to run the task that asks."""
    return max(window_s / time_scale, 1.0)


#: Later tries of a command answered MAV_RESULT_TEMPORARILY_REJECTED before it counts as refused.
TEMPORARILY_REJECTED_RETRIES = 3
#: Takeoff sequences tried when the vehicle disarms itself on the ground before the climb starts.
TAKEOFF_ATTEMPTS = 5


def command_name(cmd: int) -> str:
    e = mav2.enums["MAV_CMD"].get(cmd)
    return e.name if e else f"MAV_CMD {cmd}"


def result_name(res: int) -> str:
    e = mav2.enums["MAV_RESULT"].get(res)
    return e.name if e else str(res)


@dataclass(slots=True)
class VehicleState:
    """The latest telemetry. Written only by :meth:`Vehicle._on_message`."""

    mode: str | None = None
    custom_mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    heartbeat_monotonic: float | None = None
    heartbeats: int = 0
    rx_monotonic: float | None = None                        # any message from the autopilot
    #: The latest outage: (last message before it, first message after it), monotonic seconds.
    last_outage: tuple[float, float] | None = None
    #: The mode of the first HEARTBEAT after :attr:`last_outage` (None until it arrives).
    mode_after_outage: str | None = None
    velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s, from the position source
    local_ned: tuple[float, float, float] | None = None      # (north_m, east_m, down_m) from the EKF origin
    local_monotonic: float | None = None
    global_position: tuple[float, float, float, float] | None = None  # (lat_deg, lon_deg, alt_amsl_m, rel_alt_m)
    global_monotonic: float | None = None
    home: tuple[float, float, float] | None = None          # (lat_deg, lon_deg, alt_amsl_m)
    ekf_origin: tuple[float, float, float] | None = None    # (lat_deg, lon_deg, alt_amsl_m)
    landed_state: int | None = None
    fence_breaches: int | None = None
    statustexts: collections.deque = field(default_factory=lambda: collections.deque(maxlen=32))


@dataclass(frozen=True, slots=True)
class StreamStats:
    sent: int
    duration_s: float

    @property
    def rate_hz(self) -> float:
        return self.sent / self.duration_s if self.duration_s > 0 else 0.0


class Vehicle:
    """The autopilot on the other end of ``link``. Call :meth:`wait_ready` first."""

    def __init__(self, link: Link, setpoint_frame: SetpointFrame = "auto", command_timeout_s: float = 1.0,
                 command_retries: int = 5, trust: TrustConfig | None = None) -> None:
        self.link = link
        self.state = VehicleState()
        self.dialect: Dialect = ARDUPILOT
        self.target: tuple[int, int] | None = None
        self.frame: LocalFrame | None = None
        self.origin_source: str | None = None
        self.setpoint_frame_request: SetpointFrame = setpoint_frame
        self.command_timeout_s = command_timeout_s
        self.command_retries = command_retries
        self._cmd_lock = asyncio.Lock()
        self._t0 = time.monotonic()
        # setpoint stream (written by the mission loop, read by the streamer task)
        self.setpoint_ne: np.ndarray | None = None
        self.setpoint_alt_m: float = 0.0
        self.commanding = False
        self.setpoints_sent = 0
        self.max_stream_gap_s = 0.0  # longest pause between two setpoints while streaming (wall s)
        self._gap_ref: float | None = None
        #: The latest pause of our own setpoint stream long enough for PX4's offboard-loss timer
        #: (start, end) monotonic s — a host stall, not a pause we chose.
        self.last_stream_gap: tuple[float, float] | None = None
        self._stream_started: float | None = None
        self._stream_first_send: float | None = None
        self.time_scale = 1.0  # vehicle seconds per wall second (the mock's speedup)
        #: Whether the position estimate may be planned from (GPS/EKF health, jumps).
        self.trust = PositionTrust(trust)
        self._await_hb_after_outage = False
        #: When the vehicle last said one of its link-loss failsafes fired ("Failsafe: offboard signal
        #: lost", "GCS Failsafe" ...), monotonic s — its own word that a mode change is the link's doing.
        self.last_failsafe_text: float | None = None
        self._remove = link.add_listener(self._on_message)
        self._remove_text = link.add_text_listener(self._on_text)

    # ------------------------------------------------------------------ telemetry
    def vehicle_time_s(self, monotonic_s: float | None = None) -> float:
        """Vehicle seconds (wall seconds times the mock's speedup) of a monotonic time (default now)."""
        return (time.monotonic() if monotonic_s is None else monotonic_s) * self.time_scale

    def _on_message(self, m) -> None:
        # Positions, modes and reports only from the locked autopilot component (sysid AND compid):
        # another component or system on the link can neither move our idea of the vehicle nor its mode.
        if self.target is None or (m.get_srcSystem(), m.get_srcComponent()) != self.target:
            return
        t = m.get_type()
        s = self.state
        now = time.monotonic()
        if s.rx_monotonic is not None and (now - s.rx_monotonic) * self.time_scale >= OUTAGE_GAP_S:
            s.last_outage = (s.rx_monotonic, now)
            s.mode_after_outage = None
            self._await_hb_after_outage = True
        s.rx_monotonic = now
        now_v = now * self.time_scale
        self.trust.on_message(m, now_v)
        if t == "HEARTBEAT":
            s.heartbeat_monotonic = now
            s.heartbeats += 1
            s.custom_mode = m.custom_mode
            s.mode = self.dialect.decode_mode(m.custom_mode) if m.base_mode & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
            s.armed = bool(m.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
            s.system_status = m.system_status
            if self._await_hb_after_outage:
                s.mode_after_outage = s.mode
                self._await_hb_after_outage = False
        elif t == "LOCAL_POSITION_NED":
            s.local_ned = (m.x, m.y, m.z)
            s.local_monotonic = now
            if self.origin_source == "GPS_GLOBAL_ORIGIN":
                s.velocity_ned = (m.vx, m.vy, m.vz)
                self.trust.on_position(m.x, m.y, m.vx, m.vy, now_v)
        elif t == "GLOBAL_POSITION_INT":
            s.global_position = (m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, m.relative_alt / 1000.0)
            s.global_monotonic = now
            if self.frame is not None and self.origin_source != "GPS_GLOBAL_ORIGIN":
                vn, ve = m.vx / 100.0, m.vy / 100.0
                s.velocity_ned = (vn, ve, m.vz / 100.0)
                ne = self.frame.to_local(np.array([m.lat / 1e7]), np.array([m.lon / 1e7]))[0]
                self.trust.on_position(float(ne[0]), float(ne[1]), vn, ve, now_v)
        elif t == "HOME_POSITION":
            s.home = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
        elif t == "GPS_GLOBAL_ORIGIN":
            s.ekf_origin = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
        elif t == "EXTENDED_SYS_STATE":
            s.landed_state = m.landed_state
        elif t == "FENCE_STATUS":
            s.fence_breaches = m.breach_count
        elif t == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else bytes(m.text).decode("utf-8", "replace")
            s.statustexts.append((now, m.severity, text.rstrip("\x00")))
            log.info("vehicle: %s", text)

    def _on_text(self, vt) -> None:
        if self.target is not None and (vt.src_system, vt.src_component) != self.target:
            return
        if FAILSAFE_TEXT.search(vt.text):
            self.last_failsafe_text = vt.monotonic_s

    def latest_statustext(self, since_monotonic: float = 0.0) -> str:
        """The newest reason the vehicle gave since ``since_monotonic``: a STATUSTEXT or, from PX4 (which
        sends STATUSTEXT only to ground stations), a decoded EVENT; "" if none."""
        text = self.link.latest_text(since_monotonic, max_severity=mav2.MAV_SEVERITY_WARNING)
        if text:
            return text
        for t, _sev, text in reversed(self.state.statustexts):
            if t >= since_monotonic:
                return text
        return ""

    def heartbeat_age_s(self) -> float:
        hb = self.state.heartbeat_monotonic
        return math.inf if hb is None else time.monotonic() - hb

    def link_age_s(self) -> float:
        """Seconds since anything (heartbeat or telemetry) arrived from the autopilot."""
        t = self.state.rx_monotonic
        return math.inf if t is None else time.monotonic() - t

    # ------------------------------------------------------------------ readiness
    async def wait_ready(self, timeout_s: float = 15.0, rate_hz: float = 10.0, origin_wait_s: float = 2.0) -> None:
        """Heartbeat → dialect → stream rates → position → home (and EKF origin if reported).

        Raises :class:`NotReady` / :class:`SigningRefused` naming what never came.
        """
        try:
            self.target = await self.link.wait_target(timeout_s)
        except LinkTimeout as exc:
            raise NotReady(f"no autopilot heartbeat on {self.link.config.url} within {timeout_s:g} s") from exc
        hb = self.link.target_heartbeat
        self.dialect = dialect_for_autopilot(hb.autopilot)
        self._on_message(hb)
        log.info("autopilot %s (sysid %d compid %d)", self.dialect.name, *self.target)
        interval_us = 1e6 / rate_hz
        # The first command doubles as a check that the vehicle listens to us at all.
        await self.set_message_interval(mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us, strict=True)
        for msg_id, us in (
            (mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, interval_us),
            (mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5e5),
            (mav2.MAVLINK_MSG_ID_HOME_POSITION, 1e6),
        ):
            await self.set_message_interval(msg_id, us)
        for msg_id in (mav2.MAVLINK_MSG_ID_HOME_POSITION, mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN):
            try:
                await self.command(mav2.MAV_CMD_REQUEST_MESSAGE, float(msg_id), retries=1)
            except (CommandRejected, CommandTimeout) as exc:
                log.info("request message %d: %s", msg_id, exc)
        try:
            async with asyncio.timeout(timeout_s):
                while self.state.global_position is None or self.state.home is None:
                    await asyncio.sleep(0.05)
        except TimeoutError:
            missing = [n for n, v in (("GLOBAL_POSITION_INT", self.state.global_position), ("HOME_POSITION", self.state.home)) if v is None]
            raise NotReady(f"the vehicle never sent {' and '.join(missing)} within {timeout_s:g} s (no GPS fix / no home yet?)") from None
        try:
            async with asyncio.timeout(origin_wait_s):
                while self.state.ekf_origin is None:
                    await asyncio.sleep(0.05)
        except TimeoutError:
            pass
        self._choose_origin()

    def _choose_origin(self) -> None:
        s = self.state
        if s.ekf_origin is not None:
            self.frame = LocalFrame(*s.ekf_origin)
            self.origin_source = "GPS_GLOBAL_ORIGIN"
        else:
            assert s.home is not None
            self.frame = LocalFrame(*s.home)
            self.origin_source = "HOME_POSITION"
        log.info("local origin %s: %.7f %.7f %.1f m", self.origin_source, self.frame.lat_deg, self.frame.lon_deg, self.frame.alt_m)

    @property
    def setpoint_frame(self) -> Literal["local", "global"]:
        if self.setpoint_frame_request == "auto":
            return "local" if self.origin_source == "GPS_GLOBAL_ORIGIN" else "global"
        return self.setpoint_frame_request

    def position_ne(self) -> np.ndarray:
        """Measured horizontal position (2,) ``[north_m, east_m]`` in the planning frame."""
        s = self.state
        if self.origin_source == "GPS_GLOBAL_ORIGIN" and s.local_ned is not None:
            return np.array(s.local_ned[:2], dtype=float)
        if s.global_position is None or self.frame is None:
            raise NotReady("no position yet")
        return self.frame.to_local(np.array([s.global_position[0]]), np.array([s.global_position[1]]))[0]

    def altitude_m(self) -> float:
        """Measured altitude above home (m)."""
        s = self.state
        if s.global_position is not None:
            return s.global_position[3]
        if s.local_ned is not None:
            return -s.local_ned[2]
        return 0.0

    def position_age_s(self) -> float:
        t = self.state.local_monotonic if self.origin_source == "GPS_GLOBAL_ORIGIN" else self.state.global_monotonic
        return math.inf if t is None else time.monotonic() - t

    # ------------------------------------------------------------------ commands
    async def command(self, cmd: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0, p4: float = 0.0,
                      p5: float = 0.0, p6: float = 0.0, p7: float = 0.0, timeout_s: float | None = None,
                      retries: int | None = None) -> int:
        """COMMAND_LONG and wait for its COMMAND_ACK; returns MAV_RESULT_ACCEPTED or raises.

        IN_PROGRESS extends the wait (no resend); a timeout is retried with ``confirmation`` + 1.
        """
        assert self.target is not None, "wait_ready() first"
        timeout_s = self.command_timeout_s if timeout_s is None else timeout_s
        retries = self.command_retries if retries is None else retries
        name = command_name(cmd)
        temp_retries = TEMPORARILY_REJECTED_RETRIES
        async with self._cmd_lock:
            t_sent = time.monotonic()
            confirmation = timeouts = 0
            while timeouts <= retries:
                self.link.send(mav2.MAVLink_command_long_message(
                    self.target[0], self.target[1], cmd, min(confirmation, 255), p1, p2, p3, p4, p5, p6, p7))
                confirmation += 1
                deadline = timeout_s
                while True:
                    try:
                        ack = await self.link.recv_match(
                            "COMMAND_ACK", lambda m: m.command == cmd and m.get_srcSystem() == self.target[0], timeout_s=deadline)
                    except LinkTimeout:
                        timeouts += 1
                        break
                    if ack.result == mav2.MAV_RESULT_IN_PROGRESS:
                        deadline = max(timeout_s, 3.0)
                        continue
                    if ack.result == mav2.MAV_RESULT_ACCEPTED:
                        return ack.result
                    if ack.result == mav2.MAV_RESULT_TEMPORARILY_REJECTED and temp_retries > 0:
                        # "try again later" (PX4: not enough setpoints yet for OFFBOARD, a transient
                        # pre-arm state): a bounded number of later tries, 1 s of vehicle time apart
                        temp_retries -= 1
                        await asyncio.sleep(max(1.0 / self.time_scale, 0.2))
                        break
                    await asyncio.sleep(0.05)  # a STATUSTEXT explaining the refusal often follows the ACK
                    raise CommandRejected(name, ack.result, result_name(ack.result), self.latest_statustext(t_sent - 0.5))
        self._raise_no_ack(name, timeout_s, retries + 1)

    def _raise_no_ack(self, name: str, timeout_s: float, attempts: int):
        signing = self.link.mav.signing
        if not self.link.signing and signing.sig_count > 0:
            raise SigningRefused(
                f"the vehicle signs its messages (MAVLink 2 signing) and ignored our unsigned {name}: "
                "pass --signing-key with the vehicle's key"
            )
        if self.link.signing and self.state.heartbeats > 0:
            hint = " (is the signing key the vehicle's?)"
        else:
            hint = " (if the vehicle requires MAVLink 2 signing, pass --signing-key)"
        exc = CommandTimeout(name, timeout_s, attempts)
        exc.args = (str(exc) + hint,)
        raise exc

    async def set_message_interval(self, msg_id: int, interval_us: float, strict: bool = False) -> None:
        try:
            await self.command(mav2.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), float(interval_us))
        except CommandRejected as exc:
            log.warning("stream rate for message %d not set: %s", msg_id, exc)
        except CommandTimeout:
            if strict:
                raise
            log.warning("stream rate for message %d: no answer", msg_id)

    async def wait_until(self, pred, timeout_s: float, what: str) -> None:
        try:
            async with asyncio.timeout(timeout_s):
                while not pred():
                    await asyncio.sleep(0.02)
        except TimeoutError:
            raise NotReady(f"{what}: not within {timeout_s:g} s") from None

    async def set_mode(self, mode: str, timeout_s: float = 5.0) -> None:
        """DO_SET_MODE and wait until HEARTBEAT reports ``mode``."""
        p1, p2, p3 = self.dialect.set_mode_params(mode)
        if self.state.mode == mode:
            return
        await self.command(mav2.MAV_CMD_DO_SET_MODE, p1, p2, p3)
        await self.wait_until(lambda: self.state.mode == mode, timeout_s, f"mode {mode}")

    async def arm(self, timeout_s: float = 5.0) -> None:
        await self.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        await self.wait_until(lambda: self.state.armed, timeout_s, "armed")

    # ------------------------------------------------------------------ setpoints
    def set_setpoint(self, ne: np.ndarray, alt_m: float | None = None) -> None:
        """The target the streamer sends from now on: ``ne`` (2,) in the planning frame, altitude above home."""
        self.setpoint_ne = np.asarray(ne, dtype=float).reshape(2).copy()
        if alt_m is not None:
            self.setpoint_alt_m = float(alt_m)

    def _local_down(self, alt_m: float) -> float:
        s = self.state
        if self.frame is not None and s.home is not None and self.origin_source == "GPS_GLOBAL_ORIGIN":
            return -(alt_m + s.home[2] - self.frame.alt_m)
        return -alt_m

    def send_setpoint(self) -> None:
        """Send the current target once (SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT)."""
        if self.setpoint_ne is None or self.target is None:
            return
        t_ms = int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF
        n, e = (float(v) for v in self.setpoint_ne)
        if self.setpoint_frame == "local":
            msg = mav2.MAVLink_set_position_target_local_ned_message(
                t_ms, self.target[0], self.target[1], mav2.MAV_FRAME_LOCAL_NED, POSITION_ONLY_MASK,
                n, e, self._local_down(self.setpoint_alt_m), 0, 0, 0, 0, 0, 0, 0, 0)
        else:
            assert self.frame is not None
            lat, lon = self.frame.to_geodetic(np.array([[n, e]]))
            msg = mav2.MAVLink_set_position_target_global_int_message(
                t_ms, self.target[0], self.target[1], mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY_MASK,
                int(round(float(lat[0]) * 1e7)), int(round(float(lon[0]) * 1e7)), self.setpoint_alt_m,
                0, 0, 0, 0, 0, 0, 0, 0)
        self.link.send(msg)
        self.setpoints_sent += 1
        now = time.monotonic()
        if self._stream_first_send is None:
            self._stream_first_send = now
        if self._gap_ref is not None:
            self.max_stream_gap_s = max(self.max_stream_gap_s, now - self._gap_ref)
            if (now - self._gap_ref) * self.time_scale >= OUTAGE_GAP_S:
                self.last_stream_gap = (self._gap_ref, now)
        self._gap_ref = now
        self._stream_last_send = now

    async def stream_setpoints(self, rate_hz: float = 10.0) -> None:
        """The setpoint streamer task: re-sends the latest target at ``rate_hz`` while ``commanding``."""
        period = 1.0 / rate_hz
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        self._stream_started = time.monotonic()
        while True:
            if self.commanding:
                self.send_setpoint()
            else:
                self._gap_ref = None  # a pause we chose is not a gap
            next_t += period
            delay = next_t - loop.time()
            if delay < -period:  # fell behind (a stalled loop): do not burst to catch up
                next_t = loop.time()
                delay = 0.0
            await asyncio.sleep(max(delay, 0.0))

    def stream_stats(self) -> StreamStats:
        if self._stream_first_send is None:
            return StreamStats(0, 0.0)
        return StreamStats(self.setpoints_sent, getattr(self, "_stream_last_send", self._stream_first_send) - self._stream_first_send)

    def stream_age_s(self) -> float:
        last = getattr(self, "_stream_last_send", None)
        return math.inf if last is None else time.monotonic() - last

    # ------------------------------------------------------------------ flight phases
    async def takeoff(self, alt_m: float, timeout_s: float = 60.0) -> None:
        """Arm and climb to ``alt_m`` above home in the guided mode, holding the current position.

        ArduPilot: GUIDED, arm, MAV_CMD_NAV_TAKEOFF (param7 = alt above home). PX4: the streamer
        must be running; stream the climb setpoint for > 1 s, arm, OFFBOARD (PX4 refuses it
        without a live stream), and climb on the setpoints.
        """
        here = self.position_ne()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        for attempt in range(1, TAKEOFF_ATTEMPTS + 1):
            try:
                await self._start_takeoff(here, alt_m)
                await self._climb(alt_m, deadline)
                break
            except (CommandRejected, NotReady) as exc:
                # Armed but not yet climbing, an autopilot disarms on its own (ArduCopter DISARM_DELAY
                # 10 s, PX4 COM_DISARM_PRFLT; PX4 also after an offboard loss on the ground): a lossy
                # link or an outage can delay our next command past it. Armed again from the start,
                # a bounded number of times; anything else is final.
                if attempt == TAKEOFF_ATTEMPTS or loop.time() > deadline or not await self._disarmed_on_ground():
                    raise
                log.warning("takeoff: the vehicle disarmed on the ground before climbing (%s); arming again", exc)
        self.commanding = True

    async def _climb(self, alt_m: float, deadline: float) -> None:
        """Wait for the climb to ``alt_m`` in the guided mode (NotReady if the vehicle disarms)."""
        guided = self.dialect.guided_mode
        loop = asyncio.get_running_loop()
        while True:
            await self.wait_until(lambda: self.altitude_m() >= 0.9 * alt_m or not self.state.armed
                                  or self.state.mode != guided, max(deadline - loop.time(), 0.0), f"climb to {alt_m:g} m")
            if not self.state.armed:
                raise NotReady(f"the vehicle disarmed during takeoff ({self.latest_statustext() or 'no reason given'})")
            if self.state.mode == guided:
                return
            # Out of the guided mode mid-climb: after an outage, into a failsafe mode, it is the
            # autopilot's own link-loss action — PX4 comes back to OFFBOARD when setpoints flow again.
            if not (self.dialect.is_px4 and self.state.mode in self.dialect.failsafe_modes and self._outage_recent()):
                self.commanding = False
                raise ModeChangedByPilot(self.state.mode, guided)
            log.warning("%s during takeoff after a link outage: PX4's offboard-loss failsafe; re-engaging", self.state.mode)
            self.set_setpoint(self.position_ne(), alt_m)
            self.commanding = True
            try:
                await self.wait_until(lambda: self.state.mode == guided or not self.state.armed,
                                      recent_wall_s(3.0, self.time_scale), "OFFBOARD after the outage")
            except NotReady:
                await self.set_mode(guided)

    async def _start_takeoff(self, here: np.ndarray, alt_m: float) -> None:
        if self.dialect.is_px4:
            self.set_setpoint(here, alt_m)
            self.commanding = True
            await asyncio.sleep(1.2 / self.time_scale)
            if self.setpoints_sent == 0:
                raise NotReady("PX4 takeoff needs the setpoint stream running")
            await self.arm()
            await self.set_mode(self.dialect.guided_mode)
            if not self.state.armed:
                raise NotReady("the vehicle disarmed before OFFBOARD was entered")
        else:
            await self.set_mode(self.dialect.guided_mode)
            await self.arm()
            try:
                await self.command(mav2.MAV_CMD_NAV_TAKEOFF, p7=float(alt_m))
            except CommandRejected:
                # A resent NAV_TAKEOFF (its first ACK lost) reaches a vehicle already climbing on the
                # first one, and ArduCopter refuses a takeoff while flying: that refusal is a success.
                if not self._climbing():
                    raise
                log.info("NAV_TAKEOFF repeated after a lost ACK was refused: the vehicle is already climbing")
            self.set_setpoint(here, alt_m)

    def _climbing(self) -> bool:
        """Armed and off the ground (EXTENDED_SYS_STATE in air / taking off, or above 0.3 m)."""
        s = self.state
        in_air = s.landed_state in (mav2.MAV_LANDED_STATE_IN_AIR, mav2.MAV_LANDED_STATE_TAKEOFF)
        return s.armed and (in_air or self.altitude_m() > 0.3)

    async def _disarmed_on_ground(self) -> bool:
        """After a refused takeoff step: did the vehicle disarm itself, still on the ground? Waits for
        the HEARTBEAT that would show it (1 Hz, so up to ~2.5 s of vehicle time, and at least 1 s of
        wall time for a lossy link)."""
        try:
            await self.wait_until(lambda: not self.state.armed, max(2.5 / self.time_scale, 1.0), "disarmed")
        except NotReady:
            return False
        return self.altitude_m() < 1.0

    def _outage_recent(self, window_s: float = 5.0) -> bool:
        """A gap in the vehicle's traffic or our setpoint stream ended within ``window_s`` vehicle seconds."""
        now = time.monotonic()
        wall_s = recent_wall_s(window_s, self.time_scale)
        if self.last_failsafe_text is not None and now - self.last_failsafe_text <= wall_s:
            return True
        return any(g is not None and now - g[1] <= wall_s for g in (self.state.last_outage, self.last_stream_gap))

    async def hold(self) -> None:
        """Stop commanding and hold position in the dialect's hold mode: ArduCopter BRAKE, PX4
        AUTO.LOITER — both hold without RC sticks (ArduCopter LOITER follows the throttle stick and,
        with no RC, descends to the ground)."""
        await self.leave_guided(self.dialect.hold_mode)

    async def leave_guided(self, mode: str) -> None:
        """Switch to ``mode`` and stop commanding. On PX4 the offboard stream goes on (holding the
        current position) until the HEARTBEAT confirms the new mode: stopped first, PX4's
        offboard-loss failsafe fires after COM_OF_LOSS_T and, with no RC, flies AUTO.RTL straight
        home — through the zones — whenever the mode change is slow (a lost command, a retry)."""
        keep_streaming = self.dialect.is_px4 and self.commanding and self.state.mode == self.dialect.guided_mode
        if keep_streaming:
            try:
                self.hold_here()
            except NotReady:
                pass
        else:
            self.commanding = False
        try:
            await self.set_mode(mode)
        finally:
            self.commanding = False

    def hold_here(self) -> None:
        """Hold in the guided mode: stream the current measured position as the target (the vehicle
        holds where its own estimate says it is, without sticks, and the companion can go on
        from here without a mode change)."""
        self.set_setpoint(self.position_ne())
        self.commanding = True

    async def land(self, timeout_s: float = 120.0) -> None:
        await self.leave_guided(self.dialect.land_mode)
        await self.wait_until(self.is_landed, timeout_s, "landing")

    async def rtl(self) -> None:
        """The autopilot's own RTL (a straight line home): only for when the companion cannot fly the
        way home itself; ``--then rtl`` flies the planner's route instead (MissionRunner)."""
        await self.leave_guided(self.dialect.rtl_mode)

    def is_landed(self) -> bool:
        s = self.state
        return (s.landed_state == LANDED_ON_GROUND) or (not s.armed and self.altitude_m() < 0.5)

    # ------------------------------------------------------------------ transfers
    async def download(self, mission_type: int = transfer.MISSION) -> list[transfer.MissionItem]:
        assert self.target is not None
        return await transfer.download(self.link, self.target, mission_type)

    async def upload(self, items: list[transfer.MissionItem], mission_type: int = transfer.MISSION) -> None:
        assert self.target is not None
        await transfer.upload(self.link, self.target, items, mission_type)

    def close(self) -> None:
        self._remove()
        self._remove_text()
