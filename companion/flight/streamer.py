"""The setpoint stream: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT at a steady rate, and its health.

:class:`SetpointStreamer` sends what :class:`~companion.flight.control.Control` says — the target it
holds, and only while the companion commands (``control.commanding``); it never decides either. Frames:
``setpoint_frame="auto"`` is LOCAL_NED when the planning origin is the EKF origin (the frame
LOCAL_POSITION_NED is measured in), else GLOBAL_RELATIVE_ALT_INT (LOCAL_NED is relative to the EKF
origin, which is not always home); ``"local"`` / ``"global"`` force one. A pause of our own stream
long enough for PX4's offboard-loss timer that we did not choose is kept as ``last_stream_gap``.
"""

from __future__ import annotations

import asyncio
from collections import deque
import math
import time
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.control import Control
from companion.flight.telemetry import OUTAGE_GAP_S
from companion.flight.trust import TrustConfig
from companion.flight.vehicle_commands import VehicleCommands
from companion.mavlink.link import Link

SetpointFrame = Literal["auto", "local", "global"]
POSITION_ONLY_MASK = 0x0DF8  # ignore velocity, acceleration, yaw, yaw rate (POSITION_TARGET_TYPEMASK)
POSITION_VELOCITY_MASK = 0x0DC0  # 3520: position + velocity; ignore acceleration, yaw, yaw rate
#: A position + velocity target re-sent unchanged moves on along its velocity for up to this long
#: (vehicle s) — as ArduCopter itself advances it — so a re-send never pulls the target back.
MAX_EXTRAPOLATE_S = 0.5


@dataclass(frozen=True, slots=True)
class StreamStats:
    sent: int
    duration_s: float

    @property
    def rate_hz(self) -> float:
        return self.sent / self.duration_s if self.duration_s > 0 else 0.0


class SetpointStreamer(VehicleCommands):
    """The setpoint half of :class:`~companion.flight.vehicle.Vehicle`; ``control`` decides, it sends."""

    def __init__(self, link: Link, setpoint_frame: SetpointFrame = "auto", command_timeout_s: float = 1.0,
                 command_retries: int = 5, trust: TrustConfig | None = None) -> None:
        super().__init__(link, command_timeout_s, command_retries, trust)
        self.setpoint_frame_request: SetpointFrame = setpoint_frame
        self._t0 = time.monotonic()
        #: Who commands the vehicle and towards what: the one writer of both (the streamer only reads it).
        self.control = Control()
        self.setpoints_sent = 0
        self._aimed_s = time.monotonic()  # when the target was last set (wall s)
        self.max_stream_gap_s = 0.0  # longest pause between two setpoints while streaming (wall s)
        self._gap_ref: float | None = None
        #: the latest intervals between two streamed setpoints (wall s): the stream's jitter
        self.stream_intervals_s: deque[float] = deque(maxlen=50_000)
        #: The latest pause of our own setpoint stream long enough for PX4's offboard-loss timer
        #: (start, end) monotonic s — a host stall, not a pause we chose.
        self.last_stream_gap: tuple[float, float] | None = None
        self._stream_started: float | None = None
        self._stream_first_send: float | None = None
        #: Says whether a hold at the measured position may be streamed (a fleet member's feed);
        #: None: always. A refused hold keeps the current target.
        self.hold_guard: Callable[[np.ndarray], bool] | None = None
        self.holds_kept_target = 0

    # ------------------------------------------------------------------ reads of the control
    @property
    def commanding(self) -> bool:
        """Whether the companion commands the vehicle (the streamer sends): :attr:`Control.commanding`."""
        return self.control.commanding

    @property
    def setpoint_ne(self) -> np.ndarray | None:
        """The streamed target (2,) in the planning frame (:attr:`Control.target_ne`)."""
        return self.control.target_ne

    @property
    def setpoint_alt_m(self) -> float:
        """The streamed target's altitude above home (m)."""
        return self.control.alt_m

    @property
    def setpoint_frame(self) -> Literal["local", "global"]:
        if self.setpoint_frame_request == "auto":
            return "local" if self.origin_source == "GPS_GLOBAL_ORIGIN" else "global"
        return self.setpoint_frame_request

    # ------------------------------------------------------------------ setpoints
    def set_setpoint(self, ne: np.ndarray, alt_m: float | None = None, vel_ne: np.ndarray | None = None) -> None:
        """The target the streamer sends from now on: ``ne`` (2,) in the planning frame, altitude above
        home, and ``vel_ne`` (2,) m/s for a position + velocity target (None: position only)."""
        self.control.aim(ne, alt_m, vel_ne)
        self._aimed_s = time.monotonic()

    def _local_down(self, alt_m: float) -> float:
        s = self.state
        if self.frame is not None and s.home is not None and self.origin_source == "GPS_GLOBAL_ORIGIN":
            return -(alt_m + s.home[2] - self.frame.alt_m)
        return -alt_m

    def send_setpoint(self) -> None:
        """Send the current target once (SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT)."""
        target_ne = self.control.target_ne
        if target_ne is None or self.target is None:
            return
        t_ms = int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF
        vel = self.control.vel_ne
        mask, vn, ve = POSITION_ONLY_MASK, 0.0, 0.0
        if vel is not None:
            mask, vn, ve = POSITION_VELOCITY_MASK, float(vel[0]), float(vel[1])
            age_s = min((time.monotonic() - self._aimed_s) * self.time_scale, MAX_EXTRAPOLATE_S)
            target_ne = target_ne + vel * max(age_s, 0.0)
        n, e = (float(v) for v in target_ne)
        if self.setpoint_frame == "local":
            msg = mav2.MAVLink_set_position_target_local_ned_message(
                t_ms, self.target[0], self.target[1], mav2.MAV_FRAME_LOCAL_NED, mask,
                n, e, self._local_down(self.control.alt_m), vn, ve, 0, 0, 0, 0, 0, 0)
        else:
            assert self.frame is not None
            lat, lon = self.frame.to_geodetic(np.array([[n, e]]))
            msg = mav2.MAVLink_set_position_target_global_int_message(
                t_ms, self.target[0], self.target[1], mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask,
                int(round(float(lat[0]) * 1e7)), int(round(float(lon[0]) * 1e7)), self.control.alt_m,
                vn, ve, 0, 0, 0, 0, 0, 0)
        self.link.send(msg)
        self.setpoints_sent += 1
        now = time.monotonic()
        self.targets.sent(target_ne, now * self.time_scale, vel)
        if self._stream_first_send is None:
            self._stream_first_send = now
        if self._gap_ref is not None:
            self.stream_intervals_s.append(now - self._gap_ref)
            self.max_stream_gap_s = max(self.max_stream_gap_s, now - self._gap_ref)
            if (now - self._gap_ref) * self.time_scale >= OUTAGE_GAP_S:
                self.last_stream_gap = (self._gap_ref, now)
        self._gap_ref = now
        self._stream_last_send = now

    async def stream_setpoints(self, rate_hz: float = 10.0) -> None:
        """The setpoint streamer task: re-sends the latest target at ``rate_hz`` while :attr:`Control.commanding`."""
        period = 1.0 / rate_hz
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        self._stream_started = time.monotonic()
        while True:
            if self.control.commanding:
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

    def hold_here(self) -> None:
        """Hold in the guided mode: stream the current measured position as the target (the vehicle
        holds where its own estimate says it is, without sticks, and the companion can go on
        from here without a mode change)."""
        here = self.position_ne()
        current = self.control.target_ne
        if current is not None and self.commanding and self.hold_guard is not None and not self.hold_guard(here):
            # setpoints are late: the vehicle is past ``here`` by now and the hold would send it back
            # through another's way; it keeps its target instead, which was admitted when streamed
            self.holds_kept_target += 1
            self.control.hold_at(current, "hold: keep the target")
            return
        self.control.hold_at(here, "hold here")
