"""Parameter store and the MAVLink parameter protocol encoding (ArduPilot casts ints, PX4 packs them bytewise).

The store is ordered (param_index = insertion order); PARAM_VALUE encoding/decoding lives here so
the vehicle only moves messages. `ParamStore.check` validates a PARAM_SET: non-finite values,
integers that do not fit the parameter's type and values outside the documented range
(PARAM_RANGES, from the ArduCopter / PX4 parameter references) are refused, and the vehicle
answers with the unchanged value. Boot-time overrides and `set` are not range-checked (test setup).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_INT_TYPES = {1, 2, 3, 4, 5, 6, 7, 8}

# name: (default, MAV_PARAM_TYPE). Units follow the real autopilots (ArduPilot WPNAV_* in cm/s, RTL_ALT in cm).
ARDUPILOT_DEFAULTS: dict[str, tuple[float, int]] = {
    "SYSID_THISMAV": (1, MAV_PARAM_TYPE_INT16),
    "SYSID_MYGCS": (255, MAV_PARAM_TYPE_INT16),
    "WPNAV_SPEED": (500.0, MAV_PARAM_TYPE_REAL32),
    "WPNAV_SPEED_UP": (250.0, MAV_PARAM_TYPE_REAL32),
    "WPNAV_SPEED_DN": (150.0, MAV_PARAM_TYPE_REAL32),
    "WPNAV_ACCEL": (250.0, MAV_PARAM_TYPE_REAL32),
    "WPNAV_RADIUS": (200.0, MAV_PARAM_TYPE_REAL32),
    "LAND_SPEED": (150, MAV_PARAM_TYPE_INT16),
    "RTL_ALT": (1500, MAV_PARAM_TYPE_INT32),
    "FENCE_ENABLE": (0, MAV_PARAM_TYPE_INT8),
    "FENCE_ACTION": (1, MAV_PARAM_TYPE_INT8),
    "FENCE_MARGIN": (2.0, MAV_PARAM_TYPE_REAL32),
    "FENCE_TYPE": (7, MAV_PARAM_TYPE_INT8),
    "GUID_TIMEOUT": (3.0, MAV_PARAM_TYPE_REAL32),
    "WP_YAW_BEHAVIOR": (2, MAV_PARAM_TYPE_INT8),
    "FS_GCS_ENABLE": (0, MAV_PARAM_TYPE_INT8),
    "FS_GCS_TIMEOUT": (5.0, MAV_PARAM_TYPE_REAL32),
    "DISARM_DELAY": (10, MAV_PARAM_TYPE_INT8),
    "ARMING_CHECK": (1, MAV_PARAM_TYPE_INT32),
    "BATT_CAPACITY": (3300, MAV_PARAM_TYPE_INT32),
    "BATT_LOW_VOLT": (10.5, MAV_PARAM_TYPE_REAL32),
    "BATT_FS_LOW_ACT": (0, MAV_PARAM_TYPE_INT8),
}
PX4_DEFAULTS: dict[str, tuple[float, int]] = {
    "MAV_SYS_ID": (1, MAV_PARAM_TYPE_INT32),
    "MIS_TAKEOFF_ALT": (2.5, MAV_PARAM_TYPE_REAL32),
    "MPC_XY_VEL_MAX": (12.0, MAV_PARAM_TYPE_REAL32),   # PX4's defaults: the limit 12 m/s, the cruise 5
    "MPC_XY_CRUISE": (5.0, MAV_PARAM_TYPE_REAL32),
    "MPC_Z_VEL_MAX_UP": (2.5, MAV_PARAM_TYPE_REAL32),
    "MPC_Z_VEL_MAX_DN": (1.5, MAV_PARAM_TYPE_REAL32),
    "MPC_ACC_HOR": (2.5, MAV_PARAM_TYPE_REAL32),
    "MPC_LAND_SPEED": (1.5, MAV_PARAM_TYPE_REAL32),
    "COM_OF_LOSS_T": (1.0, MAV_PARAM_TYPE_REAL32),
    "COM_OBL_RC_ACT": (0, MAV_PARAM_TYPE_INT32),
    "COM_DL_LOSS_T": (10, MAV_PARAM_TYPE_INT32),
    "NAV_DLL_ACT": (0, MAV_PARAM_TYPE_INT32),
    "COM_DISARM_LAND": (2.0, MAV_PARAM_TYPE_REAL32),
    "COM_DISARM_PRFLT": (10.0, MAV_PARAM_TYPE_REAL32),
    "GF_ACTION": (2, MAV_PARAM_TYPE_INT32),
    "RTL_RETURN_ALT": (30.0, MAV_PARAM_TYPE_REAL32),
    "NAV_ACC_RAD": (2.0, MAV_PARAM_TYPE_REAL32),
    "SYS_AUTOSTART": (4001, MAV_PARAM_TYPE_INT32),
    "BAT_LOW_THR": (0.15, MAV_PARAM_TYPE_REAL32),
    "COM_LOW_BAT_ACT": (0, MAV_PARAM_TYPE_INT32),
}


# name: (min, max) in the parameter's own units, as documented by ArduCopter 4.5 / PX4 1.15.
PARAM_RANGES: dict[str, tuple[float, float]] = {
    # ArduPilot
    "SYSID_THISMAV": (1, 255), "SYSID_MYGCS": (1, 255),
    "WPNAV_SPEED": (20, 2000), "WPNAV_SPEED_UP": (10, 1000), "WPNAV_SPEED_DN": (10, 500),
    "WPNAV_ACCEL": (50, 500), "WPNAV_RADIUS": (5, 1000), "LAND_SPEED": (30, 200), "RTL_ALT": (200, 300000),
    "FENCE_ENABLE": (0, 3), "FENCE_ACTION": (0, 7), "FENCE_MARGIN": (1, 10), "FENCE_TYPE": (0, 15),
    "GUID_TIMEOUT": (0.1, 5), "FS_GCS_ENABLE": (0, 7), "FS_GCS_TIMEOUT": (2, 120), "DISARM_DELAY": (0, 127),
    "WP_YAW_BEHAVIOR": (0, 3),
    "BATT_CAPACITY": (0, 1_000_000), "BATT_LOW_VOLT": (0, 100), "BATT_FS_LOW_ACT": (0, 7),
    # PX4
    "MAV_SYS_ID": (1, 255), "MIS_TAKEOFF_ALT": (0, 80), "MPC_XY_VEL_MAX": (0, 20), "MPC_XY_CRUISE": (3, 20),
    "MPC_Z_VEL_MAX_UP": (0.5, 8), "MPC_Z_VEL_MAX_DN": (0.5, 4), "MPC_ACC_HOR": (2, 15),
    "MPC_LAND_SPEED": (0.6, 4), "COM_OF_LOSS_T": (0, 60), "COM_OBL_RC_ACT": (0, 7), "COM_DL_LOSS_T": (5, 300),
    "NAV_DLL_ACT": (0, 6), "COM_DISARM_LAND": (-1, 20), "COM_DISARM_PRFLT": (-1, 20), "GF_ACTION": (0, 5),
    "RTL_RETURN_ALT": (0, 150), "NAV_ACC_RAD": (0.05, 200), "BAT_LOW_THR": (0.12, 0.5),
    "COM_LOW_BAT_ACT": (0, 3),
}
# MAV_PARAM_TYPE -> (min, max) of the integer types.
_INT_LIMITS: dict[int, tuple[int, int]] = {
    1: (0, 2**8 - 1), 2: (-2**7, 2**7 - 1), 3: (0, 2**16 - 1), 4: (-2**15, 2**15 - 1),
    5: (0, 2**32 - 1), 6: (-2**31, 2**31 - 1), 7: (0, 2**64 - 1), 8: (-2**63, 2**63 - 1),
}
_F32_MAX = 3.4028234663852886e38


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@dataclass(slots=True)
class Param:
    name: str
    value: float
    type: int

    @property
    def is_int(self) -> bool:
        return self.type in _INT_TYPES


class ParamStore:
    """Ordered parameters with wire encoding for one dialect."""

    def __init__(self, defaults: dict[str, tuple[float, int]], bytewise: bool, overrides: dict[str, float] | None = None):
        self._bytewise = bytewise
        self._params: dict[str, Param] = {}
        for name, (value, ptype) in defaults.items():
            self._params[name] = Param(name, float(value), ptype)
        for name, value in (overrides or {}).items():
            name = name.upper()
            value = float(value)
            if name in self._params:
                p = self._params[name]
                p.value = float(int(value)) if p.is_int else _f32(value)
            else:
                is_int = value.is_integer() and abs(value) < 2**31
                self._params[name] = Param(name, value, MAV_PARAM_TYPE_INT32 if is_int else MAV_PARAM_TYPE_REAL32)
        self._names = list(self._params)
        #: counts the changes (set): a reader that derives from the values re-derives only then
        self.generation = 0

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: str) -> bool:
        return name in self._params

    def get(self, name: str, default: float | None = None) -> float:
        p = self._params.get(name)
        if p is None:
            if default is None:
                raise KeyError(name)
            return default
        return p.value

    def set(self, name: str, value: float) -> Param | None:
        """Set by logical value (ints are truncated). Returns the parameter, None if unknown."""
        p = self._params.get(name)
        if p is None:
            return None
        if not math.isfinite(value):
            return p
        p.value = float(int(value)) if p.is_int else _f32(value)
        self.generation += 1
        return p

    def check(self, p: Param, value: float) -> str | None:
        """Why a PARAM_SET of `value` for `p` is refused (None = accepted), as the autopilots validate."""
        if not math.isfinite(value):
            return "not a finite number"
        if p.is_int:
            lo, hi = _INT_LIMITS.get(p.type, _INT_LIMITS[6])
            if not lo <= value <= hi:
                return f"does not fit its integer type ({lo}..{hi})"
        elif abs(value) > _F32_MAX:
            return "does not fit a float"
        rng = PARAM_RANGES.get(p.name)
        if rng is not None and not rng[0] <= value <= rng[1]:
            return f"out of range {rng[0]:g}..{rng[1]:g}"
        return None

    def by_index(self, index: int) -> Param | None:
        if 0 <= index < len(self._names):
            return self._params[self._names[index]]
        return None

    def by_name(self, name: str) -> Param | None:
        return self._params.get(name)

    def index_of(self, name: str) -> int:
        return self._names.index(name)

    def names(self) -> list[str]:
        return list(self._names)

    # --- wire encoding -----------------------------------------------------------------
    def encode_value(self, p: Param) -> float:
        """PARAM_VALUE.param_value for a parameter (bytewise for PX4 ints, a cast for ArduPilot)."""
        if p.is_int and self._bytewise:
            return struct.unpack("<f", struct.pack("<i", int(p.value)))[0]
        return p.value

    def decode_set(self, p: Param, wire_value: float, wire_type: int) -> float:
        """Logical value of a PARAM_SET for parameter p."""
        if self._bytewise and wire_type in _INT_TYPES:
            try:
                return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
            except (OverflowError, struct.error):
                return p.value
        return wire_value
