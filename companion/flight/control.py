"""Who commands the vehicle, and towards what: the one writer of the companion's authority and target.

:class:`Control` alone decides whether the setpoint streamer sends (``commanding``) and what it sends
(``target_ne``, ``alt_m``). Every other part of the flight layer — the takeoff, the plan loop, the
holds, the failsafe guard, the takeover watch — *requests* a named transition; none assigns the state.

States (:class:`Owner`) and who may request which transition::

    NOBODY ──take──▶ COMPANION ◀──take── RELEASED / AUTOPILOT / PAUSED
                        │
                        ├── release ──▶ RELEASED     (Vehicle: hold/land/RTL; MissionRunner: error, Ctrl-C)
                        ├── pause ────▶ PAUSED       (failsafe guard; link_back: back to the state before)
                        ├── autopilot_failsafe ──▶ AUTOPILOT   (takeover watch, guard)
    any state ──────────┴── pilot_took_over ──▶ PILOT  (final: take / pause / autopilot refused)

- ``NOBODY``: before the companion first commands (the start state); the streamer is silent.
- ``COMPANION``: the companion commands; the streamer re-sends the target at its rate. Requested with
  :meth:`take` (and :meth:`hold_at`, which also aims) by the takeoff, the plan loop's retry after a
  "stuck" hold, a hold in the guided mode and the re-engage after PX4's offboard-loss failsafe.
- ``RELEASED``: the companion handed the vehicle to a mode of its own choice (hold, land, RTL) or
  stopped (an error, Ctrl-C): :meth:`release` by the Vehicle's mode changes and the MissionRunner.
  A release keeps ``PILOT`` / ``AUTOPILOT``: it never hides who has the vehicle.
- ``PAUSED``: the vehicle went silent; the stream stops. :meth:`pause` (the failsafe guard only)
  remembers the state before it; :meth:`link_back` returns to that state when the link returns before
  the companion put the vehicle in the guided mode or after it handed it over (the phase in charge
  judges the rest). A take while paused (a phase ending during the outage) is allowed, as before.
- ``AUTOPILOT``: the autopilot's own failsafe has the vehicle (:meth:`autopilot_failsafe`, the takeover
  watch and the guard); a later :meth:`take` re-engages.
- ``PILOT``: a pilot took over (:meth:`pilot_took_over`: the takeover watch, the guard, the takeoff):
  final — the companion never takes the vehicle back.

``commanding`` is True exactly in ``COMPANION``: every request maps to the True/False writes the flight
layer made before this object existed, so the streamer sends the same messages in the same order.
Transitions are not logged (the log stays what it was); a refused take is. ``history`` keeps the last
transitions (from, to, reason) for tests and post-mortems.
"""

from __future__ import annotations

import collections
import enum
import logging

import numpy as np

log = logging.getLogger(__name__)

#: Transitions kept in :attr:`Control.history`.
HISTORY_KEPT = 64


class Owner(enum.Enum):
    """Who has the vehicle (see the module docstring)."""

    NOBODY = "nobody"
    COMPANION = "companion"
    RELEASED = "released"
    PAUSED = "paused"
    AUTOPILOT = "autopilot"
    PILOT = "pilot"


class Control:
    """The companion's authority over the vehicle and the setpoint target; the streamer reads it.

    ``target_ne`` (2,) is in the planning frame (m), ``alt_m`` above home (m); None/0 until aimed.
    """

    def __init__(self) -> None:
        self._owner = Owner.NOBODY
        self._before_pause = Owner.NOBODY
        self._target_ne: np.ndarray | None = None
        self._vel_ne: np.ndarray | None = None
        self._alt_m = 0.0
        self.reason = ""
        self.history: collections.deque[tuple[Owner, Owner, str]] = collections.deque(maxlen=HISTORY_KEPT)

    # ---------------------------------------------------------------- reads
    @property
    def owner(self) -> Owner:
        return self._owner

    @property
    def commanding(self) -> bool:
        """Whether the companion commands (the streamer sends): the owner is ``COMPANION``."""
        return self._owner is Owner.COMPANION

    @property
    def target_ne(self) -> np.ndarray | None:
        """The target the streamer sends, (2,) ``[north_m, east_m]`` in the planning frame."""
        return self._target_ne

    @property
    def vel_ne(self) -> np.ndarray | None:
        """The target's velocity (2,) m/s, north and east (continuous flight's position + velocity
        targets); None: a position-only target."""
        return self._vel_ne

    @property
    def alt_m(self) -> float:
        """The target's altitude above home (m)."""
        return self._alt_m

    # ---------------------------------------------------------------- the target
    def aim(self, ne: np.ndarray, alt_m: float | None = None, vel_ne: np.ndarray | None = None) -> None:
        """The target from now on: ``ne`` (2,) in the planning frame; ``alt_m`` above home (kept if None);
        ``vel_ne`` (2,) m/s its velocity (None: position only — every hold is). Aiming does not
        change who commands."""
        self._target_ne = np.asarray(ne, dtype=float).reshape(2).copy()
        self._vel_ne = None if vel_ne is None else np.asarray(vel_ne, dtype=float).reshape(2).copy()
        if alt_m is not None:
            self._alt_m = float(alt_m)

    def hold_at(self, ne: np.ndarray, reason: str) -> bool:
        """Aim at ``ne`` (keeping the altitude) and :meth:`take`: hold there in the guided mode."""
        self.aim(ne)
        return self.take(reason)

    # ---------------------------------------------------------------- transitions
    def take(self, reason: str) -> bool:
        """The companion commands from now on. Refused (False) after a pilot took over."""
        if self._owner is Owner.PILOT:
            log.warning("control: not taking the vehicle back (%s): a pilot has it", reason)
            return False
        self._set(Owner.COMPANION, reason)
        return True

    def release(self, reason: str) -> bool:
        """The companion stops commanding (a mode of its own choice, or the flight ended). Keeps
        ``PILOT`` and ``AUTOPILOT`` (False then): they already have the vehicle."""
        if self._owner in (Owner.PILOT, Owner.AUTOPILOT):
            return False
        self._set(Owner.RELEASED, reason)
        return True

    def pause(self, reason: str) -> bool:
        """The link is lost: stop the stream and remember the state before it (the guard only)."""
        if self._owner is Owner.PILOT:
            return False
        if self._owner is not Owner.PAUSED:
            self._before_pause = self._owner
        self._set(Owner.PAUSED, reason)
        return True

    def link_back(self, reason: str) -> bool:
        """The link is back with no phase in charge of judging it: the state before :meth:`pause`,
        whatever was requested during the outage (the guard only)."""
        if self._owner is Owner.PILOT:
            return False
        self._set(self._before_pause, reason)
        return True

    def autopilot_failsafe(self, reason: str) -> bool:
        """The autopilot's own failsafe has the vehicle; the stream stops."""
        if self._owner is Owner.PILOT:
            return False
        self._set(Owner.AUTOPILOT, reason)
        return True

    def pilot_took_over(self, reason: str) -> bool:
        """A pilot has the vehicle: the stream stops for good."""
        self._set(Owner.PILOT, reason)
        return True

    def _set(self, owner: Owner, reason: str) -> None:
        self.history.append((self._owner, owner, reason))
        self._owner = owner
        self.reason = reason
