"""The companion's own failsafes: link loss, pilot takeover, and "stuck" (no feasible step / no progress).

- **Link loss**: no vehicle HEARTBEAT for ``link_loss_s`` → stop commanding at once (the
  autopilot's own failsafe is in charge: PX4 leaves OFFBOARD after COM_OF_LOSS_T, ArduPilot holds
  its last position target). When heartbeats return: ``resume`` — if the vehicle is still in the
  guided mode, carry on; if PX4 dropped out of OFFBOARD *during the outage* (its offboard-loss
  failsafe, into AUTO.LOITER / POSCTL / ALTCTL), stream the current position for > 1 s and
  re-enter OFFBOARD; any other mode means someone else took over → stop. ``abort`` — command
  hold and exit with :class:`LinkLost`. No return within ``link_return_s`` → :class:`LinkLost`.
- **Pilot takeover**: the vehicle leaves GUIDED/OFFBOARD while the link is up → the telemetry
  listener stops the setpoint stream in the same instant (:meth:`TakeoverWatch.on_heartbeat`),
  and the guard raises :class:`ModeChangedByPilot`. The companion never switches back.
- **Stuck**: :class:`StuckDetector` — ``infeasible_limit`` planning cycles in a row without a
  feasible (and re-checked clear) step, or no ``progress_m`` of progress towards the goal for
  ``stuck_s`` → hold, report, optionally retry ``stuck_retries`` times after ``retry_wait_s``.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass
from typing import Literal

from companion.flight.errors import LinkLost, ModeChangedByPilot

log = logging.getLogger(__name__)

LinkLossAction = Literal["resume", "abort"]
#: PX4 modes its offboard-loss failsafe (COM_OBL_RC_ACT / COM_OBL_ACT) can switch to.
PX4_OFFBOARD_LOSS_MODES = frozenset({"AUTO.LOITER", "POSCTL", "ALTCTL", "AUTO.LAND", "AUTO.RTL"})


@dataclass(frozen=True, slots=True)
class FailsafeConfig:
    """Thresholds of the companion's failsafes (wall-clock seconds)."""

    link_loss_s: float = 3.0
    link_return_s: float = 60.0
    on_link_loss: LinkLossAction = "resume"
    stuck_s: float = 30.0
    progress_m: float = 1.0
    infeasible_limit: int = 20
    stuck_retries: int = 0
    retry_wait_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("link_loss_s", "link_return_s", "stuck_s", "retry_wait_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0 s, got {v!r}")
        if self.on_link_loss not in ("resume", "abort"):
            raise ValueError(f"on_link_loss must be 'resume' or 'abort', got {self.on_link_loss!r}")


class StuckDetector:
    """Counts infeasible cycles and watches progress towards the goal (pure; the caller feeds it)."""

    def __init__(self, cfg: FailsafeConfig, clock=time.monotonic) -> None:
        self.cfg = cfg
        self.clock = clock
        self.reset()

    def reset(self) -> None:
        self.infeasible = 0
        self.best_dist = math.inf
        self.best_t = self.clock()

    def feasible(self, dist_to_goal_m: float) -> None:
        self.infeasible = 0
        self.observe(dist_to_goal_m)

    def infeasible_step(self) -> None:
        self.infeasible += 1

    def observe(self, dist_to_goal_m: float) -> None:
        if dist_to_goal_m < self.best_dist - self.cfg.progress_m:
            self.best_dist = dist_to_goal_m
            self.best_t = self.clock()

    def stuck_reason(self) -> str | None:
        if self.infeasible >= self.cfg.infeasible_limit:
            return f"no feasible step in {self.infeasible} planning cycles in a row"
        if self.clock() - self.best_t > self.cfg.stuck_s:
            return f"no progress of {self.cfg.progress_m:g} m towards the goal for {self.cfg.stuck_s:g} s"
        return None


class TakeoverWatch:
    """Stops the stream the moment a HEARTBEAT shows the vehicle left the guided mode.

    Installed as a link listener by the mission; ``armed`` once we have put the vehicle into
    the guided mode ourselves, disarmed before we change mode ourselves (hold, land, RTL).
    """

    def __init__(self, vehicle) -> None:
        self.vehicle = vehicle
        self.armed = False
        self.link_lost = False
        self.mode_seen: str | None = None

    def on_message(self, m) -> None:
        v = self.vehicle
        if not self.armed or m.get_type() != "HEARTBEAT" or v.target is None:
            return
        if (m.get_srcSystem(), m.get_srcComponent()) != v.target:
            return
        mode = v.dialect.decode_mode(m.custom_mode)
        if mode != v.dialect.guided_mode and self.mode_seen is None:
            if self.link_lost:
                return  # the guard decides when the link returns
            v.commanding = False
            self.mode_seen = mode
            log.warning("vehicle left %s (now %s): stopped commanding", v.dialect.guided_mode, mode)


async def guard(vehicle, watch: TakeoverWatch, cfg: FailsafeConfig, on_event=None, poll_s: float = 0.02,
                time_scale: float = 1.0) -> None:
    """The failsafe task: raises :class:`ModeChangedByPilot` or :class:`LinkLost`; runs until cancelled.

    ``on_event(name, **fields)`` is told about ``link_lost``, ``link_back``, ``offboard_reengaged``.
    """
    emit = on_event or (lambda *_a, **_k: None)
    loss_s = cfg.link_loss_s / time_scale
    poll_s = min(poll_s, loss_s / 10)
    lost_since: float | None = None
    while True:
        await asyncio.sleep(poll_s)
        if watch.mode_seen is not None:
            raise ModeChangedByPilot(watch.mode_seen, vehicle.dialect.guided_mode)
        age = vehicle.link_age_s()
        if lost_since is None:
            if age > loss_s:
                lost_since = time.monotonic()
                watch.link_lost = True
                vehicle.commanding = False
                log.warning("vehicle heartbeat lost for %.1f s: stopped commanding", age)
                emit("link_lost", heartbeat_age_s=age)
            continue
        if age > loss_s:
            if time.monotonic() - lost_since > cfg.link_return_s:
                raise LinkLost(f"vehicle heartbeat lost and not back within {cfg.link_return_s:g} s")
            continue
        # heartbeats are back
        outage = (time.monotonic() - lost_since) * time_scale
        mode = vehicle.state.mode
        log.warning("vehicle heartbeat back after %.1f s (mode %s)", outage, mode)
        emit("link_back", outage_s=outage, mode=mode, action=cfg.on_link_loss)
        if cfg.on_link_loss == "abort":
            watch.armed = False
            try:
                async with asyncio.timeout(10):
                    await vehicle.hold()
            except Exception as exc:  # report the link loss, not the failed hold
                log.warning("hold after link loss failed: %s", exc)
            raise LinkLost(f"vehicle link lost for {outage:.1f} s; --on-link-loss abort: the vehicle was told to hold")
        if not vehicle.dialect.is_px4:
            # ArduPilot holds its last position target through an outage: still GUIDED → carry on.
            watch.link_lost = False
            if mode != vehicle.dialect.guided_mode:
                raise ModeChangedByPilot(mode, vehicle.dialect.guided_mode)
            lost_since = None
            vehicle.set_setpoint(vehicle.position_ne())
            vehicle.commanding = True
            emit("resumed", mode=mode)
            continue
        # PX4: stream the current position at once (keeps OFFBOARD if it survived), then let its
        # offboard-loss timer settle: a drop to a failsafe mode now is the outage's, not a pilot's.
        vehicle.set_setpoint(vehicle.position_ne())
        vehicle.commanding = True
        await asyncio.sleep(1.5 / time_scale)
        mode = vehicle.state.mode
        if mode != vehicle.dialect.guided_mode:
            if mode not in PX4_OFFBOARD_LOSS_MODES or not vehicle.state.armed:
                vehicle.commanding = False
                watch.link_lost = False
                raise ModeChangedByPilot(mode, vehicle.dialect.guided_mode)
            vehicle.set_setpoint(vehicle.position_ne())
            async with asyncio.timeout(15):
                await vehicle.set_mode(vehicle.dialect.guided_mode)
            log.warning("re-entered OFFBOARD after PX4's offboard-loss failsafe (%s)", mode)
            emit("offboard_reengaged", from_mode=mode)
        else:
            emit("resumed", mode=mode)
        watch.link_lost = False
        lost_since = None
