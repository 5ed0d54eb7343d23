"""Commands to the vehicle: COMMAND_LONG with its COMMAND_ACK, modes, arming, bounded waits.

Every command waits for its COMMAND_ACK, is retried on timeout (``confirmation`` + 1), and a
refusal raises :class:`CommandRejected` with the MAV_RESULT and the latest STATUSTEXT; every wait
on the vehicle is bounded (``asyncio.timeout``).
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Callable, NoReturn

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.errors import CommandRejected, CommandTimeout, NotReady, SigningRefused
from companion.flight.telemetry import VehicleTelemetry
from companion.flight.trust import TrustConfig
from companion.mavlink.errors import LinkTimeout
from companion.mavlink.link import Link
from companion.mavlink.receive import is_generic_refusal

log = logging.getLogger("companion.flight.vehicle")  # the Vehicle's log records keep their name

#: Later tries of a command answered MAV_RESULT_TEMPORARILY_REJECTED before it counts as refused.
TEMPORARILY_REJECTED_RETRIES = 3


def command_name(cmd: int) -> str:
    e = mav2.enums["MAV_CMD"].get(cmd)
    return e.name if e else f"MAV_CMD {cmd}"


def result_name(res: int) -> str:
    e = mav2.enums["MAV_RESULT"].get(res)
    return e.name if e else str(res)


class VehicleCommands(VehicleTelemetry):
    """The command half of :class:`~companion.flight.vehicle.Vehicle` (one command at a time)."""

    def __init__(self, link: Link, command_timeout_s: float = 1.0, command_retries: int = 5,
                 trust: TrustConfig | None = None) -> None:
        super().__init__(link, trust)
        self.command_timeout_s = command_timeout_s
        self.command_retries = command_retries
        self._cmd_lock = asyncio.Lock()

    async def command(self, cmd: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0, p4: float = 0.0,
                      p5: float = 0.0, p6: float = 0.0, p7: float = 0.0, timeout_s: float | None = None,
                      retries: int | None = None, done: Callable[[], bool] | None = None) -> int:
        """COMMAND_LONG and wait for its COMMAND_ACK; returns MAV_RESULT_ACCEPTED or raises.

        IN_PROGRESS extends the wait (no resend); a timeout is retried with ``confirmation`` + 1 —
        unless ``done()`` says the command already took effect (a late ACK on a slow link: the
        vehicle would execute the resend too, e.g. a mode change again after the next one).
        """
        assert self.target is not None, "wait_ready() first"
        target = self.target  # locked once by wait_ready, never replaced
        timeout_s = self.command_timeout_s if timeout_s is None else timeout_s
        retries = self.command_retries if retries is None else retries
        name = command_name(cmd)
        temp_retries = TEMPORARILY_REJECTED_RETRIES
        async with self._cmd_lock:
            t_sent = time.monotonic()
            confirmation = timeouts = 0
            while timeouts <= retries:
                self.link.send(mav2.MAVLink_command_long_message(
                    target[0], target[1], cmd, min(confirmation, 255), p1, p2, p3, p4, p5, p6, p7))
                confirmation += 1
                deadline = timeout_s
                while True:
                    try:
                        ack = await self.link.recv_match(
                            "COMMAND_ACK", lambda m: m.command == cmd and m.get_srcSystem() == target[0], timeout_s=deadline)
                    except LinkTimeout:
                        if done is not None and done():
                            return mav2.MAV_RESULT_ACCEPTED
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
                    raise CommandRejected(name, ack.result, result_name(ack.result), await self._refusal_reason(t_sent - 0.5))
        self._raise_no_ack(name, timeout_s, retries + 1)

    async def _refusal_reason(self, since_monotonic: float, wait_s: float = 0.5) -> str:
        """Why the vehicle refused: its most informative text since ``since_monotonic``. The text often
        follows the ACK, and PX4's failed check may follow its generic refusal: wait up to ``wait_s``
        (wall seconds) for a specific one."""
        loop = asyncio.get_running_loop()
        end = loop.time() + wait_s
        await asyncio.sleep(0.05)
        while True:
            vt = self.link.latest_vehicle_text(since_monotonic, max_severity=mav2.MAV_SEVERITY_WARNING)
            if (vt is not None and not is_generic_refusal(vt)) or loop.time() >= end:
                return self.latest_statustext(since_monotonic)
            await asyncio.sleep(0.05)

    def _raise_no_ack(self, name: str, timeout_s: float, attempts: int) -> NoReturn:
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

    async def set_message_interval(self, msg_id: int, interval_us: float, strict: bool = False,
                                   optional: bool = False) -> None:
        """SET_MESSAGE_INTERVAL; a refusal is logged (as a warning unless the stream is ``optional``,
        e.g. ADS-B on a vehicle without a receiver), a silence raises only when ``strict``."""
        try:
            await self.command(mav2.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), float(interval_us))
        except CommandRejected as exc:
            (log.info if optional else log.warning)("stream rate for message %d not set: %s", msg_id, exc)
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
        await self.command(mav2.MAV_CMD_DO_SET_MODE, p1, p2, p3, done=lambda: self.state.mode == mode)
        await self.wait_until(lambda: self.state.mode == mode, timeout_s, f"mode {mode}")

    async def arm(self, timeout_s: float = 5.0) -> None:
        await self.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        await self.wait_until(lambda: self.state.armed, timeout_s, "armed")
