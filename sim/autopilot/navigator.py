"""AUTO missions and RTL: which item is flown, when it is reached, what it commands; RTL's phases (Navigator).

The navigator owns the mission's progress (current item, the wait at a reached waypoint); it asks
its autopilot to change mode, hold or change speed. Local NED metres relative to home.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..physics import point_mass as dyn
from .missions import MissionItem

if TYPE_CHECKING:
    from .base import Autopilot

M = mavlink


class Navigator:
    """Flies the uploaded mission for its autopilot."""

    def __init__(self, ap: Autopilot):
        self._ap = ap
        self.index = 0
        self._wait_until_s: float | None = None
        self._rtl_phase = 0        # 0 climb, 1 return at altitude, 3 land
        self._rtl_alt_m = 15.0

    def start_rtl(self, alt_m: float) -> None:
        """RTL entered: climb to alt_m (relative) first."""
        self._rtl_phase = 0
        self._rtl_alt_m = alt_m

    @property
    def rtl_landing(self) -> bool:
        return self._rtl_phase == 3

    def rtl_command(self) -> dyn.Command:
        ap = self._ap
        pm = ap.host.body
        alt = self._rtl_alt_m
        if self._rtl_phase == 0:  # climb
            if -pm.down_m >= alt - 0.3 or pm.on_ground and not ap.armed:
                self._rtl_phase = 1
            else:
                return dyn.GoTo(ap.hold_point[0], ap.hold_point[1], -alt)
        if self._rtl_phase == 1:  # return at altitude
            if math.hypot(pm.north_m, pm.east_m) < 0.5:
                self._rtl_phase = 3
            else:
                return dyn.GoTo(0.0, 0.0, -alt)
        return dyn.Land(0.0, 0.0)

    def restart(self, first: int = 0) -> None:
        """Fly from item `first` (a new mission, MISSION_START, AUTO selected)."""
        self.index = first

    def entered(self) -> None:
        """The mission mode was entered: a pending waypoint wait is forgotten."""
        self._wait_until_s = None

    def item_target(self, it: MissionItem) -> tuple[float, float, float]:
        pm = self._ap.host.body
        origin = self._ap.origin
        if it.frame in (1, 7, 8, 9):
            return (it.x / 1e4, it.y / 1e4, it.z)
        if it.x == 0 and it.y == 0:
            n, e = pm.north_m, pm.east_m
        else:
            n, e = origin.to_ne(it.lat_deg, it.lon_deg)
        alt_rel = it.z - origin.alt_m if it.frame in (0, 5) else it.z
        return (n, e, -alt_rel)

    def command(self, t: float, items: list[MissionItem]) -> dyn.Command:
        ap = self._ap
        pm = ap.host.body
        hold = ap.hold_point
        while self.index < len(items):
            it = items[self.index]
            if ap.SKIPS_HOME_ITEM and self.index == 0 and it.command == M.MAV_CMD_NAV_WAYPOINT:
                self.advance(quiet=True)  # ArduPilot: item 0 is home
                hold = ap.hold_point
                continue
            if it.command == M.MAV_CMD_NAV_TAKEOFF:
                alt = it.z if it.frame not in (0, 5) else it.z - ap.origin.alt_m
                if -pm.down_m >= alt - 0.5:
                    self.advance()
                    hold = ap.hold_point
                    continue
                return dyn.GoTo(hold[0], hold[1], -alt)
            if it.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_SPLINE_WAYPOINT):
                n, e, d = self.item_target(it)
                if math.dist((n, e, d), (pm.north_m, pm.east_m, pm.down_m)) < 1.0:
                    hold_s = it.param1 if it.command == M.MAV_CMD_NAV_LOITER_TIME else max(0.0, it.param1)
                    if self._wait_until_s is None:
                        self._wait_until_s = t + (hold_s if math.isfinite(hold_s) else 0.0)
                    if t >= self._wait_until_s:
                        self._wait_until_s = None
                        self.advance()
                        hold = ap.hold_point
                        continue
                return dyn.GoTo(n, e, d)
            if it.command == M.MAV_CMD_NAV_LOITER_UNLIM:
                n, e, d = self.item_target(it)
                return dyn.GoTo(n, e, d)
            if it.command == M.MAV_CMD_NAV_LAND:
                if it.x == 0 and it.y == 0:
                    n, e = hold[0], hold[1]
                else:
                    n, e, _ = self.item_target(it)
                if math.hypot(n - pm.north_m, e - pm.east_m) > 1.0 and not pm.on_ground:
                    return dyn.GoTo(n, e, pm.down_m)
                ap.set_mode(ap.dialect.land_mode, reason="mission land")
                ap.hold_at(n, e, pm.down_m)
                return dyn.Land(n, e)
            if it.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                ap.set_mode(ap.dialect.rtl_mode, reason="mission RTL")
                return self.rtl_command()
            if it.command == M.MAV_CMD_DO_CHANGE_SPEED and it.param2 > 0:
                ap.set_speed_override(it.param2)
            self.advance(quiet=True)  # DO_* and unknown commands: skip
            hold = ap.hold_point
        return dyn.GoTo(*ap.hold_point)  # end of mission: hold where we are

    def advance(self, quiet: bool = False) -> None:
        ap = self._ap
        mav = ap.host.mav
        if not quiet:
            ap.host.send(mav.mission_item_reached_encode(self.index))
        self.index += 1
        ap.capture_hold()
        ap.host.send(mav.mission_current_encode(self.index, len(ap.mission_items())))
