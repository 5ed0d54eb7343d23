"""One vehicle interface over ArduPilot and PX4: telemetry snapshot, commands with COMMAND_ACK,
modes, arming, takeoff, the setpoint stream, land/RTL/hold, fence and mission transfer.

:class:`Vehicle` is the facade over its parts, one concept per module:
:mod:`~companion.flight.telemetry` (the state from telemetry), :mod:`~companion.flight.vehicle_commands`
(commands and ACK waits), :mod:`~companion.flight.streamer` (the setpoint stream) and
:mod:`~companion.flight.control` (who commands the vehicle, towards what: the one writer of both);
this module keeps the flight phases (takeoff, hold, land, RTL) and the transfers.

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
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight import transfer
from companion.flight.dialects import dialect_for_autopilot
from companion.flight.errors import CommandRejected, CommandTimeout, ModeChangedByPilot, NotReady
from companion.flight.streamer import POSITION_ONLY_MASK, SetpointFrame, SetpointStreamer, StreamStats
from companion.flight.telemetry import FAILSAFE_TEXT, LANDED_ON_GROUND, OUTAGE_GAP_S, VehicleState
from companion.flight.trust import TrustConfig
from companion.flight.vehicle_commands import TEMPORARILY_REJECTED_RETRIES, command_name, result_name
from companion.mavlink.errors import LinkTimeout
from companion.mavlink.link import Link

__all__ = [
    "FAILSAFE_TEXT", "LANDED_ON_GROUND", "OUTAGE_GAP_S", "POSITION_ONLY_MASK", "TAKEOFF_ATTEMPTS",
    "TEMPORARILY_REJECTED_RETRIES", "SetpointFrame", "StreamStats", "Vehicle", "VehicleState", "command_name",
    "recent_wall_s", "result_name",
]

log = logging.getLogger(__name__)


def recent_wall_s(window_s: float, time_scale: float) -> float:
    """A "just happened" window of ``window_s`` vehicle seconds on the wall clock, never below 1 s:
    at a mock's speedup 20, 5 s of vehicle time is 0.25 s of wall time — less than a busy host may
    take to run the task that asks."""
    return max(window_s / time_scale, 1.0)


#: Takeoff sequences tried when the vehicle disarms itself on the ground before the climb starts.
TAKEOFF_ATTEMPTS = 5


def _arming_refused(exc: Exception) -> bool:
    """The vehicle answered our arm command with a refusal (it never armed)."""
    return isinstance(exc, CommandRejected) and exc.command == "MAV_CMD_COMPONENT_ARM_DISARM"


@dataclass(frozen=True, slots=True)
class SettleRule:
    """When a vehicle has stopped over its landing point: within ``radius_m`` (m) and slower than
    ``speed_mps`` (m/s, measured), waited for at most ``timeout_s`` (vehicle s)."""

    radius_m: float = 0.3
    speed_mps: float = 0.3
    timeout_s: float = 20.0


class Vehicle(SetpointStreamer):
    """The autopilot on the other end of ``link``. Call :meth:`wait_ready` first.

    Who commands it, and towards what, is ``self.control`` (:class:`~companion.flight.control.Control`):
    every phase here requests a transition from it; the streamer sends only while it says so.
    """

    def __init__(self, link: Link, setpoint_frame: SetpointFrame = "auto", command_timeout_s: float = 1.0,
                 command_retries: int = 5, trust: TrustConfig | None = None) -> None:
        super().__init__(link, setpoint_frame, command_timeout_s, command_retries, trust)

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
        # Everything the companion reads, asked for by name: ArduCopter's SRn_* rates default to 0
        # (a port streams only its heartbeat until asked) and PX4's onboard mode leaves some out.
        for msg_id, us in (
            (mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, interval_us),
            # the target the vehicle applies: it retires the ones sent before (target_ledger.py)
            (mav2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, interval_us),
            (mav2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5e5),
            (mav2.MAVLINK_MSG_ID_HOME_POSITION, 1e6),
            *self._health_streams(),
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

    def _health_streams(self) -> tuple[tuple[int, float], ...]:
        """The messages the position trust, the fence watch and the sensed world read (interval µs):
        SYS_STATUS, GPS_RAW_INT, the estimator's report (EKF_STATUS_REPORT / ESTIMATOR_STATUS) and,
        on ArduPilot, FENCE_STATUS (PX4 has none; it reports a breach as an event)."""
        own = ((mav2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 5e5),) if self.dialect.is_px4 else \
            ((mav2.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 5e5), (mav2.MAVLINK_MSG_ID_FENCE_STATUS, 1e6))
        return ((mav2.MAVLINK_MSG_ID_SYS_STATUS, 1e6), (mav2.MAVLINK_MSG_ID_GPS_RAW_INT, 5e5), *own)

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
                # A refusal to arm is final: the vehicle never armed, and its reason will not pass by itself.
                if (attempt == TAKEOFF_ATTEMPTS or loop.time() > deadline or _arming_refused(exc)
                        or not await self._disarmed_on_ground()):
                    raise
                log.warning("takeoff: the vehicle armed, then disarmed on the ground before climbing (%s); "
                            "arming again", exc)
        self.control.take("takeoff done")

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
                self.control.pilot_took_over(f"{self.state.mode} during takeoff")
                raise ModeChangedByPilot(self.state.mode, guided)
            log.warning("%s during takeoff after a link outage: PX4's offboard-loss failsafe; re-engaging", self.state.mode)
            self.set_setpoint(self.position_ne(), alt_m)
            self.control.take("takeoff: re-engage after PX4's failsafe")
            try:
                await self.wait_until(lambda: self.state.mode == guided or not self.state.armed,
                                      recent_wall_s(3.0, self.time_scale), "OFFBOARD after the outage")
            except NotReady:
                await self.set_mode(guided)

    async def _start_takeoff(self, here: np.ndarray, alt_m: float) -> None:
        if self.dialect.is_px4:
            self.set_setpoint(here, alt_m)
            self.control.take("takeoff: PX4 stream before OFFBOARD")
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
            self.control.release(f"to {mode}")
        try:
            await self.set_mode(mode)
        finally:
            self.control.release(f"to {mode}")

    async def land(self, timeout_s: float = 120.0) -> None:
        """LAND where the vehicle is. Both autopilots' LAND descends from where the vehicle stops (PX4
        SITL switched at 3–4.6 m/s touched down 2–6 m past the goal): :meth:`settle_at` the point first."""
        await self.leave_guided(self.dialect.land_mode)
        await self.wait_until(self.is_landed, timeout_s, "landing")

    async def settle_at(self, ne: np.ndarray, rule: SettleRule) -> float:
        """Stream ``ne`` at the current altitude until the vehicle is within ``rule.radius_m`` of it
        and below ``rule.speed_mps`` (measured), at most ``rule.timeout_s`` vehicle seconds; returns
        the distance then. Only while the companion commands (a point already flown to: the goal or
        home). A vehicle that does not settle in time is landed where it is, with a warning."""
        if self.commanding:
            self.set_setpoint(ne, self.altitude_m())

        def settled() -> bool:
            vn, ve, _ = self.state.velocity_ned
            return (float(np.hypot(*(self.position_ne() - ne))) <= rule.radius_m
                    and math.hypot(vn, ve) < rule.speed_mps)

        try:
            await self.wait_until(settled, rule.timeout_s / self.time_scale, "settled over the landing point")
        except NotReady:
            vn, ve, _ = self.state.velocity_ned
            log.warning("not settled over the landing point within %.0f s (%.1f m off, %.2f m/s): landing here",
                        rule.timeout_s, float(np.hypot(*(self.position_ne() - ne))), math.hypot(vn, ve))
        return float(np.hypot(*(self.position_ne() - ne)))

    async def rtl(self) -> None:
        """The autopilot's own RTL (a straight line home): only for when the companion cannot fly the
        way home itself; ``--then rtl`` flies the planner's route instead (MissionRunner)."""
        await self.leave_guided(self.dialect.rtl_mode)

    # ------------------------------------------------------------------ transfers
    async def download(self, mission_type: int = transfer.MISSION) -> list[transfer.MissionItem]:
        assert self.target is not None
        return await transfer.download(self.link, self.target, mission_type)

    async def upload(self, items: list[transfer.MissionItem], mission_type: int = transfer.MISSION) -> None:
        assert self.target is not None
        await transfer.upload(self.link, self.target, items, mission_type)
