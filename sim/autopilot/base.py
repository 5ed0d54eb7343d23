"""The autopilot both dialects share: modes and arming, guidance (what each mode flies, AUTO
missions, RTL), setpoints, the failsafes' common frame, and message/command dispatch.

`Autopilot` owns its state (mode, arming, targets, takeoff, RTL, mission progress, failsafe
latches); nothing else writes it. Each step the vehicle calls `update(t)` and gets the physics
command and limits back, then `after_step(t)` with the new body state. What differs between
ArduCopter and PX4 are the hooks that sim/autopilot/ardupilot.py and sim/autopilot/px4.py
implement. Local NED metres relative to home, m/s, simulated seconds.
"""

from __future__ import annotations

import logging
import math
from typing import Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..link.hardening import position_problem
from ..link.streams import ON_REQUEST_ONLY, StreamSchedule
from ..physics import point_mass as dyn
from ..faults import Faults
from ..physics.battery import Battery
from ..physics.shaper import braking_point
from ..physics.tracking import Tracker
from ..state import LANDED_IN_AIR, LANDED_LANDING, LANDED_ON_GROUND, LANDED_TAKEOFF, Target
from ..world.fences import FenceMonitor, Origin
from .commands import FollowUps
from .failsafes import Failsafes
from .dialects import GUIDED, HOLD, LAND, MISSION, RTL, TAKEOFF, Dialect
from .flight_profiles import ShapeInputs, Shaper
from .navigator import Navigator
from .missions import MAV_MISSION_TYPE_MISSION, MissionItem, MissionServer
from .params import ParamStore
from .host import AutopilotStatus, Host
from .messages import MessageHandler
from .setpoints import reposition_target, setpoint_target

log = logging.getLogger(__name__)

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
DENIED = M.MAV_RESULT_DENIED
FAILED = M.MAV_RESULT_FAILED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED

class Autopilot:
    """The firmware of one mock vehicle; subclasses are the dialects."""

    DIALECT: ClassVar[Dialect]
    DEFAULT_PARAMS: ClassVar[dict[str, tuple[float, int]]]
    SYSID_PARAM: ClassVar[str]
    ALLOWS_FLOAT_MISSION_REQUESTS: ClassVar[bool]
    UNSUPPORTED_IDS: ClassVar[frozenset[int]] = frozenset()  # messages this autopilot never sends
    REFUSED: ClassVar[int] = FAILED             # a command that cannot run now
    ARM_REFUSED: ClassVar[int] = FAILED
    COMMAND_LONG_FRAME: ClassVar[int] = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    LOCAL_FRAMES: ClassVar[frozenset[int]] = frozenset()  # accepted beyond LOCAL_NED/BODY_NED (setpoints.py)
    SKIPS_HOME_ITEM: ClassVar[bool] = False     # mission item 0 is home (ArduPilot)
    FENCE_BREACH_TEXT: ClassVar[str] = "Fence Breached"
    ARMED_TEXT: ClassVar[str] = "Arming motors"

    def __init__(self, host: Host, params: ParamStore, missions: MissionServer, fence: FenceMonitor,
                 streams: StreamSchedule, tracker: Tracker, battery: Battery, origin: Origin, faults: Faults):
        self.host = host
        self.params = params
        self.missions = missions
        self.fence = fence
        self.streams = streams
        self.origin = origin
        self.faults = faults
        self.battery = battery
        self.dialect = self.DIALECT
        self.shaper = Shaper(self.dialect.name, params, tracker)
        self._limits = dyn.Limits()
        self._limits_key: tuple[float, ...] | None = None
        self._armed = False
        self._armed_at_s: float | None = None
        self._mode = self.dialect.boot_mode
        self._hold_point = (0.0, 0.0, 0.0)
        self._target: Target | None = None          # guided/offboard target (active in GUIDED behaviour)
        self._last_setpoint_s = -1e9
        self._takeoff_alt_m: float | None = None     # active takeoff (relative altitude)
        self._flew_since_arm = False
        self._ground_since_s: float | None = None
        self.navigator = Navigator(self)
        self._speed_override_mps: float | None = None
        self.failsafe = Failsafes(self)
        self._absurd_target_reported = False
        self.messages = MessageHandler(self)

    # ---------------------------------------------------------------------------------------
    # read-only views

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def flew_since_arm(self) -> bool:
        return self._flew_since_arm

    @property
    def speed_override_mps(self) -> float | None:
        """DO_CHANGE_SPEED's speed while it applies (None: the parameters' own)."""
        return self._speed_override_mps

    def status(self) -> AutopilotStatus:
        items = self.mission_items()
        return AutopilotStatus(
            mode=self._mode, behaviour=self.dialect.behaviour(self._mode),
            custom_mode=self.dialect.custom_mode(self._mode),
            intended_custom_mode=self.dialect.custom_mode(self.intended_mode()), armed=self._armed,
            armed_at_s=self._armed_at_s, gcs_failsafe=self.failsafe.gcs_failsafe, landed_state=self.landed_state(),
            fence_action=self.fence_action(), target=self.applied_target(self.host.time_s), hold_point=self._hold_point,
            takeoff_alt_m=self._takeoff_alt_m, mission_seq=min(self.navigator.index, max(len(items) - 1, 0)),
            mission_count=len(items), last_event_sequence=self.last_event_sequence(),
            fence_enabled=bool(self.params.get("FENCE_ENABLE", 0)))

    def intended_mode(self) -> str:
        """The user's intended mode (PX4's CURRENT_MODE); the mode shown unless a failsafe will undo itself."""
        return self._mode

    def last_event_sequence(self) -> int:
        return 0

    def landed_state(self) -> int:
        if self.host.body.on_ground:
            return LANDED_ON_GROUND
        beh = self.dialect.behaviour(self._mode)
        if self._takeoff_alt_m is not None:
            return LANDED_TAKEOFF
        if beh == LAND or (beh == RTL and self.navigator.rtl_landing):
            return LANDED_LANDING
        return LANDED_IN_AIR

    # ---------------------------------------------------------------------------------------
    # reporting

    def report(self, text: str, severity: int, report: str | None = None) -> None:
        """STATUSTEXT to every link (ArduPilot; PX4 overrides)."""
        self._log_text(text)
        self.host.send(self._statustext(text, severity))

    def _log_text(self, text: str) -> None:
        log.info("STATUSTEXT %s", text)

    def _statustext(self, text: str, severity: int) -> Any:
        return self.host.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50])

    def boot_ms(self) -> int:
        return int(self.host.time_s * 1000) & 0xFFFFFFFF

    # ---------------------------------------------------------------------------------------
    # modes and arming

    def capture_hold(self, stopping_point: bool = False) -> None:
        """Hold here, or (stopping_point) where braking at the acceleration limit ends, as LOITER/BRAKE do."""
        pm = self.host.body
        if not stopping_point or pm.on_ground:
            self._hold_point = (pm.north_m, pm.east_m, pm.down_m)
            return
        k_v = 1.0 / (2.0 * self._limits.max_accel_v_mps2)
        d = pm.down_m + pm.vd_mps * abs(pm.vd_mps) * k_v
        self._hold_point = (*self._horizontal_stopping_point(pm), min(d, 0.0))

    def set_mode(self, mode: str, reason: str = "") -> None:
        if mode == self._mode:
            return
        old = self._mode
        self._mode = mode
        beh = self.dialect.behaviour(mode)
        self.capture_hold(stopping_point=True)
        self._takeoff_alt_m = None  # a takeoff belongs to the mode that started it
        if beh == GUIDED:
            self._target = self._guided_entry_target()
        if beh == RTL:
            self.navigator.start_rtl(max(-self.host.body.down_m, self._rtl_altitude_param_m()))
        if beh == MISSION and old != mode:
            self.navigator.entered()
        log.info("mode %s -> %s%s", old, mode, f" ({reason})" if reason else "")
        self.host.log_event({"event": "mode", "t_s": self.host.time_s, "from": old, "to": mode, "reason": reason})
        self._mode_changed(mode, reason)
        self.host.state_changed()

    def request_mode(self, mode: str | None) -> int:
        if mode is None:
            return self.dialect.invalid_mode_result  # ArduPilot FAILED, PX4 DENIED
        if mode == self._mode:
            return ACCEPTED
        beh = self.dialect.behaviour(mode)
        refused = self._refuse_mode(beh)
        if refused is not None:
            return refused
        if beh == MISSION and not self.mission_items():
            return self.REFUSED
        if beh == MISSION:
            self.navigator.restart()
        self.set_mode(mode, reason="command")
        if beh == TAKEOFF:
            self._takeoff_alt_m = self.params.get("MIS_TAKEOFF_ALT", 2.5)
        return ACCEPTED

    def takeoff_done(self) -> None:
        alt = self._takeoff_alt_m or 0.0
        self._takeoff_alt_m = None
        pm = self.host.body
        self._hold_point = (pm.north_m, pm.east_m, -alt)
        if self._target is not None and self._target.kind == "takeoff":
            self._target = Target("pos", pm.north_m, pm.east_m, -alt, t_s=self.host.time_s, type_mask=0x0DF8)
        self._takeoff_complete()

    def on_touchdown(self) -> None:
        self._takeoff_alt_m = None
        self.capture_hold()
        self.host.log_event({"event": "touchdown", "t_s": self.host.time_s})

    def auto_disarm(self, t: float) -> None:
        if not self._armed or not self.host.body.on_ground or self._ground_since_s is None:
            return
        if self._takeoff_alt_m is not None:
            return
        delay = self._disarm_delay_s(self.dialect.behaviour(self._mode))
        if delay is not None and delay > 0 and t - self._ground_since_s >= delay:
            self.disarm("auto disarm after landing" if self._flew_since_arm else "auto disarm (not flying)")

    def arm(self, force: bool) -> int:
        if self._armed:
            return ACCEPTED
        reason = None if force else self._prearm_failure()
        if reason is not None:
            self._report_arm_refusal(reason)
            return self.ARM_REFUSED
        t = self.host.time_s
        self._armed = True
        self._armed_at_s = t
        self._flew_since_arm = False
        self._armed_now()
        self._ground_since_s = t if self.host.body.on_ground else None
        self.capture_hold()
        self.report(self.ARMED_TEXT, M.MAV_SEVERITY_INFO)
        self.host.log_event({"event": "armed", "t_s": t})
        self.host.state_changed()
        return ACCEPTED

    def disarm(self, reason: str = "", force: bool = True) -> int:
        if not self._armed:
            return ACCEPTED
        if not force and not self.host.body.on_ground:
            self.report("Disarming denied: not landed", M.MAV_SEVERITY_CRITICAL)
            return self.REFUSED
        self._armed = False
        self._takeoff_alt_m = None
        self._target = None
        self.failsafe.clear_gcs()
        self.report(self._disarmed_text(reason), M.MAV_SEVERITY_INFO)
        self.host.log_event({"event": "disarmed", "t_s": self.host.time_s, "reason": reason})
        self.host.state_changed()
        return ACCEPTED

    def setpoints_fresh(self, window_s: float) -> bool:
        return self.host.time_s - self._last_setpoint_s <= window_s

    # ---------------------------------------------------------------------------------------
    # the step: inputs and time in, a physics command out

    def update(self, t: float) -> tuple[dyn.Command, dyn.Limits]:
        """Failsafes, then what the mode flies, shaped as the real autopilot flies it, and the limits."""
        self.failsafes(t)
        pm = self.host.body
        shape_in = ShapeInputs(t, self._mode, self._armed, pm, self._takeoff_alt_m is not None)
        cmd = self.shaper.shape(shape_in, self._shape_mode_command(self.controller(t)))  # shaped per dialect
        return cmd, self.current_limits()

    def after_step(self, t: float, was_on_ground: bool) -> None:
        """The body moved to its state at t: lift-off, takeoff reached, touchdown, automatic disarm."""
        pm = self.host.body
        if not pm.on_ground:
            self._flew_since_arm = self._flew_since_arm or self._armed
            self._ground_since_s = None
            if self._takeoff_alt_m is not None and -pm.down_m >= self._takeoff_alt_m - 0.3:
                self.takeoff_done()
        elif not was_on_ground:
            self._ground_since_s = t
            self._touched_down()
            self.on_touchdown()
        if pm.on_ground and self._ground_since_s is None:
            self._ground_since_s = t
        self.auto_disarm(t)

    def current_limits(self) -> dyn.Limits:
        vmax, climb, descent, accel, land = self._limit_params()
        if self._speed_override_mps is not None and self._speed_override_applies():
            vmax = self._speed_override_mps
        fix = lambda v, d: v if (math.isfinite(v) and v > 0) else d  # noqa: E731
        lim = (fix(vmax, 5.0), fix(accel, 2.5), fix(climb, 2.5), fix(descent, 1.5), fix(land, 1.5))
        if self._limits_key != lim:
            self._limits_key = lim
            self._limits = dyn.Limits(max_speed_h_mps=lim[0], max_accel_h_mps2=lim[1], max_climb_mps=lim[2],
                                      max_descent_mps=lim[3], land_speed_mps=lim[4])
        return self._limits

    def controller(self, t: float) -> dyn.Command:
        pm = self.host.body
        if not self._armed:
            return dyn.Idle()
        beh = self.dialect.behaviour(self._mode)
        if self._takeoff_alt_m is not None and beh in (GUIDED, TAKEOFF, MISSION):
            if beh != GUIDED or self._target is None or self._target.kind == "takeoff":
                hn, he, _ = self._hold_point
                return dyn.GoTo(hn, he, -self._takeoff_alt_m)
        if beh in (HOLD, TAKEOFF):  # PX4 AUTO.TAKEOFF without a pending altitude: hold
            return self._hold_command()
        if beh == LAND:
            hn, he, _ = self._hold_point
            return dyn.Land(hn, he)
        if beh == RTL:
            return self.navigator.rtl_command()
        if beh == MISSION:
            return self.mission_command(t)
        grounded = self._guided_on_ground(pm)  # GUIDED / OFFBOARD
        if grounded is not None:
            return grounded
        tg = self._target
        if tg is None or tg.kind == "takeoff":
            hn, he, hd = self._hold_point
            return dyn.GoTo(hn, he, hd)
        yaw = tg.yaw if tg.yaw is not None else self.auto_yaw()
        if tg.kind == "vel":
            if self._velocity_timed_out(tg, t):
                return dyn.Velocity(0.0, 0.0, 0.0, yaw)
            return dyn.Velocity(tg.vn, tg.ve, tg.vd, yaw)
        # The position controller acts on the EKF's estimate: during a GPS glitch it flies the *estimate* to the target.
        dn, de = self.faults.gps_offset_ne_m(t)
        ff = 0.0 if tg.type_mask & 0b111000 else 1.0  # a position + velocity setpoint: velocity feed-forward
        return dyn.GoTo(tg.n - dn, tg.e - de, tg.d, yaw, vn_ff_mps=tg.vn * ff, ve_ff_mps=tg.ve * ff, t_set_s=tg.t_s,
                        age_s=t - tg.t_s)

    def auto_yaw(self) -> float | None:
        """The heading a guided/offboard target that ignores yaw gets (None = keep the current one)."""
        return None

    # ---------------------------------------------------------------------------------------
    # AUTO missions (sim/autopilot/navigator.py flies them)

    def mission_items(self) -> list[MissionItem]:
        return self.missions.lists[MAV_MISSION_TYPE_MISSION]

    def mission_command(self, t: float) -> dyn.Command:
        return self.navigator.command(t, self.mission_items())

    def hold_at(self, n: float, e: float, d: float) -> None:
        self._hold_point = (n, e, d)

    @property
    def hold_point(self) -> tuple[float, float, float]:
        return self._hold_point

    # ---------------------------------------------------------------------------------------
    # failsafes

    def fence_action(self) -> int: raise NotImplementedError  # the configured fence action (0 = none)

    def failsafes(self, t: float) -> None:
        """All failsafes for the physics step at simulated time t (sim/autopilot/failsafes.py)."""
        self.failsafe.step(t)

    def on_breach(self, b: Any) -> None:
        self.failsafe.on_breach(b)

    def reset_battery_failsafe(self) -> None:
        self.failsafe.reset_battery()

    def apply_setpoint(self, mask: int, x: float, y: float, z: float, vx: float, vy: float, vz: float,
                       yaw: float | None) -> None:
        tg = setpoint_target(mask, x, y, z, vx, vy, vz, yaw, self.host.time_s)
        if tg is None:
            self.host.counters["setpoints_rejected"] += 1
        elif isinstance(tg, str):
            self.refuse_target(tg)
        else:
            self._accept_setpoint(tg, tg.kind == "pos")

    def refuse_target(self, why: str) -> None:
        """Count (and report once) a target that is never flown towards (sim/link/hardening.py)."""
        self.host.counters["setpoints_rejected"] += 1
        self.host.counters["targets_implausible"] += 1
        log.info("target refused: %s", why)
        if not self._absurd_target_reported:
            self._absurd_target_reported = True
            self.report(f"Target refused: {why}"[:50], M.MAV_SEVERITY_WARNING)

    def set_speed_override(self, speed_mps: float | None) -> None:
        self._speed_override_mps = speed_mps

    def start_mission(self, first: int) -> int:
        if not self.mission_items():
            return DENIED
        self.navigator.restart(first)
        self.set_mode(self.dialect.mission_mode, reason="MISSION_START")
        return ACCEPTED

    def land_command(self) -> int:
        if not self._armed:
            return self.REFUSED
        self.set_mode(self.dialect.land_mode, reason="NAV_LAND")
        return ACCEPTED

    def takeoff_command(self, p7: float, frame: int) -> int:
        raise NotImplementedError

    def reposition_command(self, speed: float, flags: float, yaw_deg: float, x: float, y: float, z: float,
                           is_int: bool, frame: int) -> int:
        pm = self.host.body
        if not self._armed or pm.on_ground:
            return self.REFUSED
        target = reposition_target(pm, self.origin, speed, x, y, z, is_int, frame)
        if isinstance(target, str):
            self.refuse_target(target)
            return DENIED
        n, e, d = target
        if math.isfinite(speed) and speed > 0:
            self._speed_override_mps = float(speed)
        yaw = math.radians(yaw_deg) if math.isfinite(yaw_deg) else None
        return self._reposition_to(n, e, d, yaw, flags)

    def set_message_interval(self, mid: int, interval_us: float, follow_up: FollowUps) -> int:
        if not self.host.can_send(mid) or mid in ON_REQUEST_ONLY:
            if mid not in ON_REQUEST_ONLY:
                self._no_stream(mid, follow_up)
            return DENIED
        self.streams.set_interval_us(mid, interval_us, self.host.time_s)
        return ACCEPTED

    def _no_stream(self, mid: int, follow_up: FollowUps) -> None: pass  # SET_MESSAGE_INTERVAL of a non-stream

    def fence_enable_command(self, enable: bool) -> int:
        return UNSUPPORTED

    # ---------------------------------------------------------------------------------------
    # hooks: what each dialect does its own way (sim/autopilot/ardupilot.py, sim/autopilot/px4.py)
    def _guided_entry_target(self) -> Target | None: return None
    def _shape_mode_command(self, cmd: dyn.Command) -> dyn.Command: return cmd
    def _hold_command(self) -> dyn.Command: return dyn.GoTo(*self._hold_point)
    def _horizontal_stopping_point(self, pm: dyn.PointMass) -> tuple[float, float]:  # v²/2a on
        return braking_point(pm.north_m, pm.east_m, pm.vn_mps, pm.ve_mps, self._limits.max_accel_h_mps2)
    def _rtl_altitude_param_m(self) -> float: raise NotImplementedError
    def _mode_changed(self, mode: str, reason: str) -> None: pass
    def _refuse_mode(self, behaviour: str) -> int | None: return None
    def _takeoff_complete(self) -> None: pass
    def _touched_down(self) -> None: pass
    def _armed_now(self) -> None: pass
    def _disarm_delay_s(self, behaviour: str) -> float | None: raise NotImplementedError
    def _prearm_failure(self) -> str | None: raise NotImplementedError

    def _report_arm_refusal(self, reason: str) -> None:
        self.report(reason, M.MAV_SEVERITY_CRITICAL)

    def _disarmed_text(self, reason: str) -> str:
        return "Disarming motors"

    def _limit_params(self) -> tuple[float, float, float, float, float]: raise NotImplementedError  # vmax, climb, descent, accel, land
    def _speed_override_applies(self) -> bool: return True
    def _guided_on_ground(self, pm: dyn.PointMass) -> dyn.Command | None: return None
    def _velocity_timed_out(self, tg: Target, t: float) -> bool: return False
    def applied_target(self, t: float) -> Target | None: return self._target  # as reported (ArduPilot moves it on)
    def dialect_failsafes(self, t: float) -> None: pass
    def gcs_loss_params(self) -> tuple[int, float]: raise NotImplementedError
    def report_gcs_failsafe(self) -> None: raise NotImplementedError
    def gcs_loss_action(self, action: int) -> None: raise NotImplementedError
    def report_gcs_regained(self) -> None: raise NotImplementedError

    def battery_is_low(self) -> bool: raise NotImplementedError
    def report_battery_low(self) -> None: raise NotImplementedError
    def battery_action_param(self) -> int: raise NotImplementedError
    def battery_action(self, action: int) -> None: raise NotImplementedError
    def fence_breach_action(self, action: int) -> None: raise NotImplementedError
    def is_gcs_heartbeat(self, msg: Any, src: tuple[int, int]) -> bool: raise NotImplementedError
    def _accept_setpoint(self, tg: Target, use_pos: bool) -> None: raise NotImplementedError

    def on_heartbeat(self, msg: Any, src: tuple[int, int]) -> None:
        if self.is_gcs_heartbeat(msg, src):
            self.failsafe.gcs_heard(self.host.time_s)

    def on_request_event(self, msg: Any, src: tuple[int, int]) -> None:
        """PX4's events protocol (REQUEST_EVENT); ArduPilot ignores it."""

    def ack_set_mode(self, result: int, src: tuple[int, int]) -> None:
        """PX4 does not ACK SET_MODE (ArduPilot overrides)."""
    def _reposition_to(self, n: float, e: float, d: float, yaw: float | None, flags: float) -> int: raise NotImplementedError

    def on_gps_glitch_edge(self, edge: str) -> None: pass  # a GPS glitch started or ended: the texts
    def extras_due(self, t: float) -> list[int]: return []  # extra message ids due now (PX4's)
    def on_no_space(self, mission_type: int, count: int, capacity: int) -> None: pass  # upload too large
