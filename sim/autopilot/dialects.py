"""Autopilot dialects (ArduCopter vs PX4): HEARTBEAT identity, custom_mode encode/decode, mode behaviours.

A dialect is pure data plus small pure functions; the vehicle asks it what a mode number means
and which behaviour (hold, guided, takeoff, land, rtl, mission, ...) a mode name selects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# MAVLink constants used here (values from common.xml; kept local so this module has no I/O deps).
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
MAV_RESULT_DENIED = 2
MAV_RESULT_FAILED = 4

# Behaviour kinds the vehicle implements.
HOLD = "hold"          # hold the position captured at mode entry
GUIDED = "guided"      # follow SET_POSITION_TARGET_* (ArduPilot GUIDED, PX4 OFFBOARD)
TAKEOFF = "takeoff"    # PX4 AUTO.TAKEOFF: climb to MIS_TAKEOFF_ALT then AUTO.LOITER
LAND = "land"
RTL = "rtl"
MISSION = "mission"    # fly the uploaded mission (AUTO / AUTO.MISSION)

ARDUPILOT_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "CIRCLE": 7, "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "SMART_RTL": 21,
}
ARDUPILOT_BEHAVIOUR: dict[str, str] = {
    "STABILIZE": HOLD, "ACRO": HOLD, "ALT_HOLD": HOLD, "AUTO": MISSION, "GUIDED": GUIDED,
    "LOITER": HOLD, "RTL": RTL, "CIRCLE": HOLD, "LAND": LAND, "POSHOLD": HOLD, "BRAKE": HOLD,
    "SMART_RTL": RTL,
}
# ArduCopter modes whose allows_arming() is true for a GCS arm request.
ARDUPILOT_ARMABLE = frozenset({"STABILIZE", "ACRO", "ALT_HOLD", "GUIDED", "LOITER", "POSHOLD", "CIRCLE"})

# PX4: name -> (main_mode, sub_mode); custom_mode = main << 16 | sub << 24.
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0),
    "AUTO.READY": (4, 1), "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5), "AUTO.LAND": (4, 6), "AUTO.FOLLOW_TARGET": (4, 8), "AUTO.PRECLAND": (4, 9),
    "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
PX4_BEHAVIOUR: dict[str, str] = {
    "MANUAL": HOLD, "ALTCTL": HOLD, "POSCTL": HOLD, "AUTO.READY": HOLD, "AUTO.TAKEOFF": TAKEOFF,
    "AUTO.LOITER": HOLD, "AUTO.MISSION": MISSION, "AUTO.RTL": RTL, "AUTO.LAND": LAND,
    "AUTO.FOLLOW_TARGET": HOLD, "AUTO.PRECLAND": LAND, "ACRO": HOLD, "OFFBOARD": GUIDED,
    "STABILIZED": HOLD,
}
PX4_ARMABLE = frozenset({"MANUAL", "ALTCTL", "POSCTL", "AUTO.LOITER", "AUTO.TAKEOFF", "AUTO.MISSION",
                         "AUTO.READY", "ACRO", "OFFBOARD", "STABILIZED"})


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4 HEARTBEAT.custom_mode for (main, sub)."""
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


@dataclass(frozen=True, slots=True)
class Dialect:
    """What differs between ArduCopter and PX4 on the wire and in mode handling."""

    name: str                      # "ardupilot" | "px4"
    autopilot: int                 # HEARTBEAT.autopilot
    mav_type: int = MAV_TYPE_QUADROTOR
    boot_mode: str = "STABILIZE"
    hold_mode: str = "LOITER"      # the mode "hold"/brake maps to
    guided_mode: str = "GUIDED"
    land_mode: str = "LAND"
    rtl_mode: str = "RTL"
    mission_mode: str = "AUTO"
    default_out_port: int = 14550
    params_bytewise: bool = False  # PX4 puts ints bytewise in PARAM_VALUE.param_value
    armable: frozenset[str] = field(default_factory=frozenset)
    fence_capacity: int = 70       # fence items accepted (ArduCopter 70, PX4 64: dataman's fence point limit)
    fence_storage: bool = True     # bytes of fence storage are checked at commit too (ArduPilot; PX4 counts items)
    streams_fence_status: bool = True   # PX4 does not send FENCE_STATUS at all
    invalid_mode_result: int = MAV_RESULT_FAILED  # answer to an unknown mode number
    reports_proximity_health: bool = True   # SYS_STATUS's proximity bit (ArduCopter's GCS_Mavlink)
    sw_version: int = (4 << 24) | (5 << 16) | (0 << 8) | 255   # AUTOPILOT_VERSION flight_sw_version

    @property
    def is_px4(self) -> bool:
        return self.name == "px4"

    def modes(self) -> list[str]:
        return list(PX4_MODES if self.is_px4 else ARDUPILOT_MODES)

    def custom_mode(self, mode: str) -> int:
        """HEARTBEAT.custom_mode of a mode name (KeyError if unknown)."""
        if self.is_px4:
            return px4_custom_mode(*PX4_MODES[mode])
        return ARDUPILOT_MODES[mode]

    def decode_custom_mode(self, custom_mode: int) -> str | None:
        """Mode name of a HEARTBEAT/SET_MODE custom_mode, None if unknown."""
        custom_mode = int(custom_mode)
        if self.is_px4:
            main = (custom_mode >> 16) & 0xFF
            sub = (custom_mode >> 24) & 0xFF
            return self.decode_px4(main, sub)
        for name, number in ARDUPILOT_MODES.items():
            if number == custom_mode:
                return name
        return None

    @staticmethod
    def decode_px4(main: int, sub: int) -> str | None:
        if main == 4 and sub == 0:
            sub = 3  # AUTO without a sub mode: PX4 treats it as LOITER
        for name, (m, s) in PX4_MODES.items():
            if m == main and (s == sub or (m != 4 and s == 0)):
                return name
        return None

    def mode_from_do_set_mode(self, param2: float, param3: float) -> str | None:
        """Mode requested by MAV_CMD_DO_SET_MODE (param1 is not validated, as MAVSDK sends stale flags)."""
        if not math.isfinite(param2):
            return None
        if self.is_px4:
            sub = int(param3) if math.isfinite(param3) else 0
            return self.decode_px4(int(param2), sub)
        return self.decode_custom_mode(int(param2))

    def behaviour(self, mode: str) -> str:
        table = PX4_BEHAVIOUR if self.is_px4 else ARDUPILOT_BEHAVIOUR
        return table.get(mode, HOLD)

    def allows_arming(self, mode: str) -> bool:
        return mode in self.armable


ARDUPILOT = Dialect(
    name="ardupilot", autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA, boot_mode="STABILIZE", hold_mode="LOITER",
    guided_mode="GUIDED", land_mode="LAND", rtl_mode="RTL", mission_mode="AUTO", default_out_port=14550,
    params_bytewise=False, armable=ARDUPILOT_ARMABLE, fence_capacity=70, streams_fence_status=True,
    invalid_mode_result=MAV_RESULT_FAILED,
)
PX4 = Dialect(
    name="px4", autopilot=MAV_AUTOPILOT_PX4, boot_mode="AUTO.LOITER", hold_mode="AUTO.LOITER",
    guided_mode="OFFBOARD", land_mode="AUTO.LAND", rtl_mode="AUTO.RTL", mission_mode="AUTO.MISSION",
    default_out_port=14540, params_bytewise=True, armable=PX4_ARMABLE, fence_capacity=64, fence_storage=False,
    streams_fence_status=False, invalid_mode_result=MAV_RESULT_DENIED, reports_proximity_health=False,
    sw_version=(1 << 24) | (15 << 16) | 255,
)


def get_dialect(name: str) -> Dialect:
    """The dialect called `name` ("ardupilot" or "px4")."""
    try:
        return {"ardupilot": ARDUPILOT, "px4": PX4}[name]
    except KeyError:
        raise ValueError(f"unknown dialect {name!r} (expected 'ardupilot' or 'px4')") from None
