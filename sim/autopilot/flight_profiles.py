"""How the real autopilots fly the mock's commands: ArduCopter stick modes, takeoff and land profiles.

The vehicle's controller says *what* a mode does (hold here, land there, climb to N m); `Shaper`
turns that into what ArduCopter SITL was seen doing without an RC transmitter:

- LOITER, POSHOLD, ALT_HOLD (and STABILIZE/ACRO) follow the throttle stick, which without RC sits
  at 1000 us: the copter descends at PILOT_SPEED_DN (0 = PILOT_SPEED_UP, 2.5 m/s) and lands
  (15 m -> ground in ~7 s). BRAKE, GUIDED, RTL, LAND, AUTO are automatic and do not.
- GUIDED takeoff waits for the motors to spool up and the throttle to slew (MOT_SPOOL_TIME +
  TKOFF_SLEW_TIME) before climbing: ~10.7 s to 15 m.
- LAND descends at LAND_SPEED_HIGH (0 = WPNAV_SPEED_DN) above LAND_ALT_LOW, at LAND_SPEED below
  it: ~27 s from 15 m to disarmed.

It also moves every position target by the tracker's wander (sim/physics/tracking.py). Pure: the caller
passes the state, `shape()` returns the command to integrate.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

from ..physics import point_mass as dyn
from ..physics.tracking import Tracker

# ArduCopter parameters the profiles read (name: (default, MAV_PARAM_TYPE)); LAND_SPEED's real default is 50 cm/s.
ARDUPILOT_EXTRA_DEFAULTS: dict[str, tuple[float, int]] = {
    "LAND_SPEED": (50, 4),
    "LAND_SPEED_HIGH": (0, 4),
    "LAND_ALT_LOW": (1000, 4),
    "PILOT_SPEED_UP": (250, 4),
    "PILOT_SPEED_DN": (0, 4),
    "TKOFF_SLEW_TIME": (2.0, 9),
    "MOT_SPOOL_TIME": (0.5, 9),
}
PX4_EXTRA_DEFAULTS: dict[str, tuple[float, int]] = {}

# ArduCopter modes whose climb rate comes from the throttle stick.
ARDUPILOT_STICK_MODES = frozenset({"STABILIZE", "ACRO", "ALT_HOLD", "LOITER", "POSHOLD"})


class ParamSource(Protocol):
    """Anything with ParamStore's get(name, default)."""

    def get(self, name: str, default: float | None = None) -> float: ...


def extra_defaults(dialect: str) -> dict[str, tuple[float, int]]:
    """Parameters added to (or overriding) the dialect's defaults in sim/autopilot/params.py."""
    return dict(PX4_EXTRA_DEFAULTS if dialect == "px4" else ARDUPILOT_EXTRA_DEFAULTS)


@dataclass(frozen=True, slots=True)
class ShapeInputs:
    """The vehicle state the shaper needs."""

    t_s: float
    mode: str
    armed: bool
    pm: dyn.PointMass
    takeoff_pending: bool   # a GUIDED/AUTO.TAKEOFF climb to a takeoff altitude is active


class Shaper:
    """Turns the controller's command into the one the real autopilot would fly."""

    def __init__(self, dialect: str, params: ParamSource, tracker: Tracker):
        self._px4 = dialect == "px4"
        self._params = params
        self._tracker = tracker
        self._takeoff_since_s: float | None = None
        self.stick_descent = False   # last shaped command was a stick descent (for tests/inspection)

    def _p(self, name: str, default: float) -> float:
        return float(self._params.get(name, default))

    def pilot_descent_mps(self) -> float:
        dn = self._p("PILOT_SPEED_DN", 0.0)
        return (dn if dn > 0 else self._p("PILOT_SPEED_UP", 250.0)) / 100.0

    def land_speed_mps(self, alt_m: float) -> float:
        """ArduCopter's two-stage land speed at `alt_m` above the ground."""
        if alt_m > self._p("LAND_ALT_LOW", 1000.0) / 100.0:
            high = self._p("LAND_SPEED_HIGH", 0.0)
            return (high if high > 0 else self._p("WPNAV_SPEED_DN", 150.0)) / 100.0
        return max(self._p("LAND_SPEED", 50.0), 30.0) / 100.0  # ArduCopter clamps LAND_SPEED to >= 30 cm/s

    def shape(self, x: ShapeInputs, cmd: dyn.Command) -> dyn.Command:
        self.stick_descent = False
        pm = x.pm
        if not self._px4 and x.armed:
            cmd = self._ardupilot(x, cmd)
        if pm.on_ground or not self._tracker.active:
            return cmd
        wn, we = self._tracker.wander_ne_m
        if isinstance(cmd, (dyn.GoTo, dyn.Land)):
            return replace(cmd, north_m=cmd.north_m + wn, east_m=cmd.east_m + we)
        return cmd

    def _ardupilot(self, x: ShapeInputs, cmd: dyn.Command) -> dyn.Command:
        pm = x.pm
        # takeoff: motors spool up and the throttle slews before the climb starts
        if x.takeoff_pending and pm.on_ground:
            if self._takeoff_since_s is None:
                self._takeoff_since_s = x.t_s
            wait = self._p("MOT_SPOOL_TIME", 0.5) + self._p("TKOFF_SLEW_TIME", 2.0)
            if x.t_s - self._takeoff_since_s < wait:
                return dyn.GoTo(pm.north_m, pm.east_m, 0.0)
        elif not x.takeoff_pending:
            self._takeoff_since_s = None
        if x.mode in ARDUPILOT_STICK_MODES and isinstance(cmd, dyn.GoTo):
            # throttle stick at minimum without RC: descend at the pilot's full descent rate
            self.stick_descent = True
            return dyn.Land(cmd.north_m, cmd.east_m, self.pilot_descent_mps())
        if isinstance(cmd, dyn.Land) and cmd.speed_mps is None:
            return replace(cmd, speed_mps=self.land_speed_mps(-pm.down_m))
        return cmd
