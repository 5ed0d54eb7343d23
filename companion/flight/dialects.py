"""What differs between ArduCopter and PX4 for a companion: mode numbers, the mode we command in,
the hold/land/RTL modes, and how DO_SET_MODE is encoded.

Sources: ArduCopter ``mode.h`` (GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17); PX4
``px4_custom_mode.h`` (custom_mode = main << 16 | sub << 24; OFFBOARD main 6 = 393216;
AUTO.LOITER = main 4 sub 3). The mock vehicle keeps its own copy on purpose (``sim`` never
imports ``companion``), so a wrong number here would show up as a failing loopback test.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav2

ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "FLIP": 14, "AUTOTUNE": 15, "POSHOLD": 16,
    "BRAKE": 17, "THROW": 18, "AVOID_ADSB": 19, "GUIDED_NOGPS": 20, "SMART_RTL": 21,
}
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0),
    "AUTO.READY": (4, 1), "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5), "AUTO.LAND": (4, 6), "AUTO.FOLLOW_TARGET": (4, 8), "AUTO.PRECLAND": (4, 9),
    "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}


@dataclass(frozen=True, slots=True)
class Dialect:
    """One autopilot family as the companion sees it."""

    name: str            # "ardupilot" | "px4"
    autopilot: int       # HEARTBEAT.autopilot
    guided_mode: str     # the mode setpoints are obeyed in
    hold_mode: str       # where "hold" goes (stuck, Ctrl-C, --then hold): a mode that holds without RC sticks
    land_mode: str
    rtl_mode: str
    #: Modes the autopilot's own link-loss failsafes switch to (PX4 offboard loss COM_OBL_RC_ACT,
    #: ArduPilot GCS failsafe): a change into one right after an outage is a link event, not a pilot.
    failsafe_modes: frozenset[str] = frozenset()

    @property
    def is_px4(self) -> bool:
        return self.name == "px4"

    def decode_mode(self, custom_mode: int) -> str:
        """HEARTBEAT.custom_mode → mode name (``MODE(<n>)`` if unknown)."""
        c = int(custom_mode)
        if self.is_px4:
            main, sub = (c >> 16) & 0xFF, (c >> 24) & 0xFF
            if main == 4 and sub == 0:
                sub = 3
            for name, (m, s) in PX4_MODES.items():
                if m == main and (s == sub or m != 4):
                    return name
            return f"MODE({main}.{sub})"
        for name, n in ARDUCOPTER_MODES.items():
            if n == c:
                return name
        return f"MODE({c})"

    def set_mode_params(self, mode: str) -> tuple[float, float, float]:
        """(param1, param2, param3) of MAV_CMD_DO_SET_MODE for ``mode`` (KeyError if unknown)."""
        flag = float(mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if self.is_px4:
            main, sub = PX4_MODES[mode]
            return flag, float(main), float(sub)
        return flag, float(ARDUCOPTER_MODES[mode]), 0.0

    def modes(self) -> list[str]:
        return list(PX4_MODES if self.is_px4 else ARDUCOPTER_MODES)


ARDUPILOT = Dialect("ardupilot", mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, "GUIDED", "BRAKE", "LAND", "RTL",
                    frozenset({"RTL", "SMART_RTL", "LAND", "BRAKE"}))
PX4 = Dialect("px4", mav2.MAV_AUTOPILOT_PX4, "OFFBOARD", "AUTO.LOITER", "AUTO.LAND", "AUTO.RTL",
              frozenset({"AUTO.RTL", "AUTO.LOITER", "AUTO.LAND", "POSCTL", "ALTCTL", "STABILIZED"}))


def dialect_for_autopilot(autopilot: int) -> Dialect:
    """The dialect of a HEARTBEAT.autopilot value; anything not PX4 is treated as ArduPilot
    (the generic MAVLink command set ArduPilot follows)."""
    return PX4 if autopilot == mav2.MAV_AUTOPILOT_PX4 else ARDUPILOT
