"""The companion's own failsafes: link loss, the autopilot's own failsafes, pilot takeover, and "stuck".

- **Link loss**: nothing from the vehicle for ``link_loss_s`` (vehicle seconds) → stop commanding at
  once (the autopilot's own failsafe is in charge: PX4 leaves OFFBOARD after COM_OF_LOSS_T and, with
  no RC, flies AUTO.RTL; ArduPilot holds its last position target). When the vehicle is heard again
  the outage is measured from its last message before the gap to its first after it, and the mode is
  the one of the first HEARTBEAT after it. ``resume``: still in the guided mode → hold here and carry
  on; PX4 in one of its failsafe modes → stream the current position (PX4 returns to OFFBOARD by
  itself when setpoints flow again, as real PX4 SITL did within 0.5–0.9 s) and, if it does not within
  ``reengage_s``, switch it back; ArduPilot in one of its failsafe modes → :class:`LinkLost` (its own
  failsafe has the vehicle now); any other mode → a pilot took over. ``abort``: hold, :class:`LinkLost`.
- **The autopilot's failsafe after a short outage**: a HEARTBEAT showing one of the dialect's
  failsafe modes within ``outage_window_s`` after a gap in the vehicle's traffic or in our setpoint
  stream is a link event, whatever the gap's length (PX4's 1 s offboard-loss timer fires long before
  ``link_loss_s``) — handled as above, never as a takeover.
- **Pilot takeover**: the vehicle leaves GUIDED/OFFBOARD with no such gap → the telemetry listener
  stops the setpoint stream in the same instant (:meth:`TakeoverWatch.on_message`), and the guard
  raises :class:`ModeChangedByPilot`. The companion never switches back.
- **Who commands**: every failsafe here only *requests* a transition of the vehicle's
  :class:`~companion.flight.control.Control` (``pause`` / ``link_back`` on link loss, ``pilot_took_over``,
  ``autopilot_failsafe``, a hold here = ``take``); it never sets the commanding state itself.
- **Stuck**: :class:`StuckDetector` — no feasible (and re-checked clear) step for ``infeasible_s``
  vehicle seconds, or no ``progress_m`` of progress towards the goal for ``stuck_s`` → hold, report,
  optionally retry ``stuck_retries`` times after ``retry_wait_s``.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass
from typing import Literal

from companion import defaults
from companion.flight.errors import AutopilotGeofence, LinkLost, ModeChangedByPilot, NotReady
from companion.flight.vehicle import recent_wall_s

log = logging.getLogger(__name__)

LinkLossAction = Literal["resume", "abort"]
#: The shortest silence (wall seconds) counted as a lost link, whatever the time scale.
LINK_LOSS_MIN_WALL_S = 0.2


@dataclass(frozen=True, slots=True)
class FailsafeConfig:
    """Thresholds of the companion's failsafes (vehicle seconds: wall seconds times the mock's speedup)."""

    link_loss_s: float = defaults.LINK_LOSS_TIMEOUT_S
    link_return_s: float = 60.0
    on_link_loss: LinkLossAction = defaults.ON_LINK_LOSS
    stuck_s: float = 30.0
    progress_m: float = 1.0
    infeasible_s: float = 10.0
    stuck_retries: int = defaults.STUCK_RETRIES
    retry_wait_s: float = 5.0
    #: A failsafe mode seen within this long after an outage ended is the outage's doing.
    outage_window_s: float = 5.0
    #: PX4: how long to let the autopilot return to OFFBOARD by itself before switching it back.
    reengage_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("link_loss_s", "link_return_s", "stuck_s", "retry_wait_s", "infeasible_s", "outage_window_s",
                     "reengage_s"):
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
        self.infeasible_since: float | None = None
        self.best_dist = math.inf
        self.best_t = self.clock()

    def route_changed(self) -> None:
        """The world changed, so the distance to go did (a discovered wall lengthens the route):
        progress is measured afresh from the next observation. The infeasible count is kept."""
        self.best_dist = math.inf
        self.best_t = self.clock()

    def feasible(self, dist_to_goal_m: float) -> None:
        self.infeasible = 0
        self.infeasible_since = None
        self.observe(dist_to_goal_m)

    def infeasible_step(self) -> None:
        self.infeasible += 1
        if self.infeasible_since is None:
            self.infeasible_since = self.clock()

    def observe(self, dist_to_goal_m: float) -> None:
        if dist_to_goal_m < self.best_dist - self.cfg.progress_m:
            self.best_dist = dist_to_goal_m
            self.best_t = self.clock()

    def stuck_reason(self) -> str | None:
        if self.infeasible_since is not None and self.clock() - self.infeasible_since >= self.cfg.infeasible_s:
            return (f"no feasible step for {self.clock() - self.infeasible_since:.1f} s "
                    f"({self.infeasible} planning cycles in a row)")
        if self.clock() - self.best_t > self.cfg.stuck_s:
            return f"no progress of {self.cfg.progress_m:g} m towards the goal for {self.cfg.stuck_s:g} s"
        return None


class TakeoverWatch:
    """Tells a pilot's mode change from the autopilot's own failsafe, the moment a HEARTBEAT shows it.

    Installed as a link listener by the mission; ``armed`` once we have put the vehicle into the
    guided mode ourselves (:meth:`expect_guided`), disarmed before we change mode ourselves (hold,
    land: :meth:`own_mode_change`). A failsafe mode
    right after an outage sets :attr:`failsafe_mode` (the guard recovers); anything else stops the
    stream at once and sets :attr:`mode_seen` (the guard raises :class:`ModeChangedByPilot`).
    """

    def __init__(self, vehicle, cfg: FailsafeConfig | None = None) -> None:
        self.vehicle = vehicle
        self.cfg = cfg or FailsafeConfig()
        self._armed = False
        self.link_lost = False
        self.mode_seen: str | None = None
        self.failsafe_mode: str | None = None
        #: (mode, report): the autopilot's own geofence switched the vehicle to ``mode`` after ``report``.
        self.geofence: tuple[str, str] | None = None

    @property
    def armed(self) -> bool:
        """Whether a mode other than the guided one is now someone else's doing (a pilot, or the
        autopilot's failsafe); written only through :meth:`expect_guided` / :meth:`own_mode_change`."""
        return self._armed

    def expect_guided(self) -> None:
        """The companion has put the vehicle in the guided mode (takeoff done, a retry): watch from now on."""
        self._armed = True

    def own_mode_change(self) -> None:
        """The companion changes the mode itself (hold, land, RTL) or stops: no mode change is a takeover."""
        self._armed = False

    def after_outage(self) -> float | None:
        """Length (vehicle s) of a gap in the vehicle's traffic or our setpoint stream that ended
        within ``outage_window_s`` — or 0 when the vehicle itself said a link-loss failsafe fired
        then (a gap only it saw: a stall on its side) — else None."""
        v = self.vehicle
        now = time.monotonic()
        best = None
        window = recent_wall_s(self.cfg.outage_window_s, v.time_scale)
        said = getattr(v, "last_failsafe_text", None)
        if said is not None and now - said <= window:
            best = 0.0  # the vehicle said its link-loss failsafe fired: a gap it saw, however short for us
        for gap in (v.state.last_outage, v.last_stream_gap):
            if gap is not None and now - gap[1] <= window:
                length = (gap[1] - gap[0]) * v.time_scale
                best = length if best is None else max(best, length)
        return best

    def _breach_report(self) -> str | None:
        """The vehicle's breach report of the last ``outage_window_s``, if any."""
        v = self.vehicle
        b = getattr(v, "last_breach_report", None)
        if b is None or time.monotonic() - b[0] > recent_wall_s(self.cfg.outage_window_s, v.time_scale):
            return None
        return b[1]

    def on_message(self, m) -> None:
        v = self.vehicle
        if not self.armed or m.get_type() != "HEARTBEAT" or v.target is None:
            return
        if (m.get_srcSystem(), m.get_srcComponent()) != v.target:
            return
        mode = v.dialect.decode_mode(m.custom_mode)
        if (mode == v.dialect.guided_mode or self.mode_seen is not None or self.failsafe_mode is not None
                or self.geofence is not None):
            return
        if self.link_lost:
            return  # the guard decides when the link returns
        report = self._breach_report()
        if report is not None:
            self.geofence = (mode, report)
            v.control.autopilot_failsafe(f"the autopilot's geofence: {report} -> {mode}")
            log.error("%s after the vehicle reported %r: the autopilot's geofence, not a pilot", mode, report)
            return
        gap = self.after_outage()
        if gap is not None and mode in v.dialect.failsafe_modes:
            self.failsafe_mode = mode
            if v.dialect.is_px4:
                v.hold_here()  # PX4 comes back to OFFBOARD when setpoints flow; hold where it is now
            else:
                v.control.autopilot_failsafe(f"{mode} after a link gap")
            log.warning("%s after a %.1f s gap in the link: the autopilot's own failsafe, not a pilot", mode, gap)
            return
        v.control.pilot_took_over(f"vehicle left {v.dialect.guided_mode} for {mode}")
        self.mode_seen = mode
        log.warning("vehicle left %s (now %s): stopped commanding", v.dialect.guided_mode, mode)


async def reengage(vehicle, from_mode: str | None, cfg: FailsafeConfig, emit) -> None:
    """After an outage on PX4: hold here in OFFBOARD — wait ``reengage_s`` for PX4 to come back by itself
    (it does once setpoints flow), else switch it back. Raises :class:`ModeChangedByPilot` if the vehicle
    goes to a mode its failsafes do not use, or disarms."""
    v = vehicle
    guided = v.dialect.guided_mode
    v.hold_here()
    try:
        await v.wait_until(lambda: v.state.mode == guided or (v.state.mode not in v.dialect.failsafe_modes)
                           or not v.state.armed, cfg.reengage_s / v.time_scale, "OFFBOARD after the outage")
    except NotReady:
        pass
    mode = v.state.mode
    if mode == guided:
        emit("offboard_reengaged", from_mode=from_mode, by="autopilot")
        return
    if mode not in v.dialect.failsafe_modes or not v.state.armed:
        v.control.pilot_took_over(f"{mode} while re-engaging after the outage")
        raise ModeChangedByPilot(mode, guided)
    v.hold_here()
    async with asyncio.timeout(15):
        await v.set_mode(guided)
    log.warning("re-entered %s after PX4's offboard-loss failsafe (%s)", guided, mode)
    emit("offboard_reengaged", from_mode=mode, by="companion")


async def guard(vehicle, watch: TakeoverWatch, cfg: FailsafeConfig, on_event=None, poll_s: float = 0.02,
                time_scale: float = 1.0) -> None:
    """The failsafe task: raises :class:`ModeChangedByPilot` or :class:`LinkLost`; runs until cancelled.

    ``on_event(name, **fields)`` is told about ``link_lost``, ``link_back``, ``autopilot_failsafe``,
    ``offboard_reengaged``, ``resumed``.
    """
    emit = on_event or (lambda *_a, **_k: None)
    # never below 0.2 s of wall time: a busy host's scheduling stall is not a lost link
    loss_s = max(cfg.link_loss_s / time_scale, LINK_LOSS_MIN_WALL_S)
    poll_s = min(poll_s, loss_s / 10)
    lost_since: float | None = None
    while True:
        await asyncio.sleep(poll_s)
        if watch.geofence is not None:
            raise AutopilotGeofence(*watch.geofence)
        if watch.mode_seen is not None:
            raise ModeChangedByPilot(watch.mode_seen, vehicle.dialect.guided_mode)
        if watch.failsafe_mode is not None and lost_since is None:
            mode, gap = watch.failsafe_mode, watch.after_outage() or 0.0
            emit("autopilot_failsafe", mode=mode, gap_s=round(gap, 2))
            try:
                await _after_outage(vehicle, watch, cfg, mode, gap, emit)
            finally:
                watch.failsafe_mode = None
            continue
        age = vehicle.link_age_s()
        if lost_since is None:
            if age > loss_s:
                lost_since = time.monotonic()
                watch.link_lost = True
                vehicle.control.pause("link lost")
                log.warning("vehicle silent for %.1f s: stopped commanding", age * time_scale)
                emit("link_lost", silent_s=age * time_scale)
            continue
        if age > loss_s:
            if (time.monotonic() - lost_since) * time_scale > cfg.link_return_s:
                raise LinkLost(f"vehicle link lost and not back within {cfg.link_return_s:g} s")
            continue
        # The vehicle is heard again: the outage runs from its last message before the gap to its
        # first after it; the mode is the one of the first HEARTBEAT after it.
        try:
            await vehicle.wait_until(lambda: vehicle.state.mode_after_outage is not None, 2.5 / time_scale,
                                     "a HEARTBEAT after the outage")
        except NotReady:
            pass
        gap = vehicle.state.last_outage
        outage = (gap[1] - gap[0]) * time_scale if gap is not None else (time.monotonic() - lost_since) * time_scale
        mode = vehicle.state.mode_after_outage or vehicle.state.mode
        log.warning("vehicle heard again after a %.1f s outage (mode %s)", outage, mode)
        emit("link_back", outage_s=round(outage, 2), mode=mode, action=cfg.on_link_loss)
        lost_since = None
        watch.link_lost = False
        if cfg.on_link_loss == "abort":
            watch.own_mode_change()
            try:
                async with asyncio.timeout(10):
                    await vehicle.hold()
            except Exception as exc:  # report the link loss, not the failed hold
                log.warning("hold after link loss failed: %s", exc)
            raise LinkLost(f"vehicle link lost for {outage:.1f} s; --on-link-loss abort: the vehicle was told to hold "
                           f"({vehicle.dialect.hold_mode})")
        if not watch.armed:
            # Before the companion has put the vehicle into the guided mode (takeoff) or after it
            # handed it over (landing): no mode is a takeover; the phase in charge judges what it sees.
            vehicle.control.link_back("link back, no phase in charge")
            continue
        await _after_outage(vehicle, watch, cfg, mode, outage, emit)


async def _after_outage(vehicle, watch: TakeoverWatch, cfg: FailsafeConfig, mode: str | None, outage_s: float,
                        emit) -> None:
    """Resume after an outage of ``outage_s`` that left the vehicle in ``mode`` (see the module doc)."""
    d = vehicle.dialect
    if mode == d.guided_mode:
        vehicle.hold_here()
        emit("resumed", mode=mode)
        return
    if mode not in d.failsafe_modes:
        vehicle.control.pilot_took_over(f"{mode} after the outage")
        raise ModeChangedByPilot(mode, d.guided_mode)
    if not d.is_px4:
        vehicle.control.autopilot_failsafe(f"ArduPilot's {mode} after the outage")
        raise LinkLost(f"ArduPilot's own failsafe switched to {mode} during a {outage_s:.1f} s link outage; "
                       "the companion stopped commanding and leaves the vehicle to it")
    await reengage(vehicle, mode, cfg, emit)
