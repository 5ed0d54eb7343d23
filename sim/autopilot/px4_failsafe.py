"""PX4 offboard-loss failsafe and mode restore, as observed on PX4 main (SIH) without RC.

Observed: setpoints stop -> after COM_OF_LOSS_T (1 s) plus PX4's failsafe delay (~0.95 s) the
vehicle switches to AUTO.RTL (the position/altitude/manual fallbacks of COM_OBL_RC_ACT 0/1/2
need RC, so with none PX4 ends in Return); it climbs to RTL_RETURN_ALT and flies home. When
setpoints flow again it returns to OFFBOARD by itself (0.5-0.9 s after they resume). An
explicit COM_OBL_RC_ACT of 3/4/5 (Return/Land/Hold) becomes the user's mode and stays; 6/7
(terminate/disarm) disarm. After landing and auto-disarm PX4 shows the user's last selected
mode again (e.g. OFFBOARD), not AUTO.LAND.

Sans-IO: the vehicle calls `step()` once per physics step and `on_mode_change()` from its mode
setter; actions go out through the callbacks given at construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .events import FAILSAFE_ACTION_WORD

OFFBOARD = "OFFBOARD"
FAILSAFE_DELAY_S = 0.95      # after COM_OF_LOSS_T, before the action (observed total 1.9-2.0 s)
REGAIN_STREAM_S = 0.5        # a resumed stream must last this long before OFFBOARD is re-entered
STREAM_GAP_S = 0.5           # a gap longer than this ends a stream
USER_REASONS = frozenset({"command", "pilot"})
_LANDING_MODES = frozenset({"AUTO.LAND", "AUTO.RTL", "AUTO.PRECLAND"})


@dataclass(frozen=True, slots=True)
class FailsafeInputs:
    """What the failsafe reads from the vehicle each step."""

    t_s: float
    mode: str
    armed: bool
    on_ground: bool
    last_setpoint_s: float
    loss_timeout_s: float    # COM_OF_LOSS_T
    loss_action: int         # COM_OBL_RC_ACT


class Px4Failsafe:
    """Offboard loss -> action after a delay -> back to OFFBOARD on a resumed stream; user mode after disarm."""

    def __init__(self, set_mode: Callable[[str, str], None], disarm: Callable[[str], None],
                 notify: Callable[[str], None]):
        self._set_mode = set_mode
        self._disarm = disarm
        self._notify = notify
        self._lost_at_s: float | None = None
        self._failsafe_mode: str | None = None   # the mode we switched to, when it is to be undone
        self._stream_start_s: float | None = None
        self._user_mode: str | None = None
        self._was_armed = False
        self.events: list[tuple[float, str]] = []  # (t_s, what) for tests and the truth log

    def intended_mode(self, mode: str) -> str:
        """The user's intended mode (CURRENT_MODE's intended_custom_mode): during a failsafe that will
        be undone it is still the user's (OFFBOARD), else the mode shown."""
        return OFFBOARD if self._failsafe_mode is not None and mode == self._failsafe_mode else mode

    def on_mode_change(self, mode: str, reason: str) -> None:
        """Called by the vehicle on every mode change; user selections are remembered."""
        if reason in USER_REASONS:
            self._user_mode = mode
            self._failsafe_mode = None  # the user took over

    def step(self, x: FailsafeInputs) -> None:
        t = x.t_s
        gap = t - x.last_setpoint_s
        if gap > STREAM_GAP_S:
            self._stream_start_s = None
        elif self._stream_start_s is None:
            self._stream_start_s = x.last_setpoint_s
        if self._was_armed and not x.armed:
            self._after_disarm(x)
        self._was_armed = x.armed
        if not x.armed:
            self._lost_at_s = None
            self._failsafe_mode = None
            return
        if x.mode == OFFBOARD:
            if gap > x.loss_timeout_s:
                if self._lost_at_s is None:
                    self._lost_at_s = t
                elif t - self._lost_at_s >= FAILSAFE_DELAY_S:
                    self._act(x)
            else:
                self._lost_at_s = None
            return
        self._lost_at_s = None
        if self._failsafe_mode is not None:
            if x.mode != self._failsafe_mode:
                self._failsafe_mode = None
            elif self._stream_start_s is not None and t - self._stream_start_s >= REGAIN_STREAM_S:
                self._failsafe_mode = None
                self.events.append((t, "offboard regained"))
                self._set_mode(OFFBOARD, "offboard regained")

    def _act(self, x: FailsafeInputs) -> None:
        self._lost_at_s = None
        act = x.loss_action
        self.events.append((x.t_s, f"offboard lost, action {act}"))
        if act in (6, 7):
            self._notify("offboard loss: Hold")
            self._set_mode("AUTO.LOITER", "offboard loss")
            self._disarm("offboard loss")
            return
        if x.on_ground:
            self._notify("offboard loss: Hold")
            self._set_mode("AUTO.LOITER", "offboard loss")  # not flying: hold (auto-disarm follows)
            self._failsafe_mode = "AUTO.LOITER"
            return
        explicit = {3: "AUTO.RTL", 4: "AUTO.LAND", 5: "AUTO.LOITER"}.get(act)
        if explicit is not None:
            self._notify(f"offboard loss: {FAILSAFE_ACTION_WORD[explicit]}")
            self._set_mode(explicit, "offboard loss")
            self._user_mode = explicit  # PX4 makes it the user's intended mode: it stays
            return
        # 0 Position, 1 Altitude, 2 Stabilized (and unknown values) need RC: PX4 falls back to Return
        self._notify("offboard loss: RTL")
        self._set_mode("AUTO.RTL", "offboard loss")
        self._failsafe_mode = "AUTO.RTL"

    def _after_disarm(self, x: FailsafeInputs) -> None:
        user = self._user_mode
        if x.mode in _LANDING_MODES and user is not None and user != x.mode:
            self.events.append((x.t_s, f"disarmed: back to {user}"))
            self._set_mode(user, "disarmed: user mode")
