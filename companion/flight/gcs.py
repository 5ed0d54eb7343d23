"""What the ground station sees of the companion: STATUSTEXT on each phase, and the planned route.

:class:`GcsReporter` turns the flight's events (:meth:`MissionRunner._event`) into STATUSTEXT
messages on the vehicle's link: ``Beeline: `` then at most 50 characters in all (the MAVLink
STATUSTEXT ``text`` field), severity INFO for phases and legs, WARNING for holds (with their
reason), link events and errors, CRITICAL for a zone breach. STATUSTEXT has no target: it is
broadcast, and the autopilot forwards it to the other links (ArduPilot routes untargeted
messages to every channel; PX4 with ``MAV_x_FORWARD``), so MAVProxy / QGroundControl on the
telemetry radio see it in their message panes.

``--show-route`` (:func:`route_items`, :func:`upload_route`): the planner's whole route — the
shortest path around the inflated zones from the current position to each leg's goal over the
guided profile's visibility graph, the route the flight follows — as the vehicle's MISSION, so
the GCS draws it. It is for display only: the companion never switches to AUTO (it flies in
GUIDED / OFFBOARD, as always). A route whose segment would cross an inflated zone is never
uploaded.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Sequence

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

log = logging.getLogger(__name__)

PREFIX = "Beeline: "
#: The STATUSTEXT ``text`` field holds 50 characters.
TEXT_MAX = 50
INFO, WARNING, CRITICAL = mav2.MAV_SEVERITY_INFO, mav2.MAV_SEVERITY_WARNING, mav2.MAV_SEVERITY_CRITICAL
#: The same text is not repeated within this many wall seconds.
_REPEAT_S = 1.0


def _ne(v: Any) -> str:
    try:
        n, e = (float(x) for x in v)
    except (TypeError, ValueError):
        return "?"
    return f"{n:.0f},{e:.0f}"


def _why(v: Any, room: int = 40) -> str:
    text = " ".join(str(v).split())
    return text if len(text) <= room else text[: room - 1] + "~"


def describe(name: str, f: dict, legs: int) -> tuple[int, str] | None:
    """(severity, text without the prefix) for one flight event, or None when the GCS is not told."""
    if name == "takeoff":
        return INFO, f"takeoff to {float(f.get('alt_m', 0)):.0f} m"
    if name == "leg":
        i = int(f.get("index", 0)) + 1
        return INFO, f"leg {i}/{legs} start to {_ne(f.get('goal_ne'))}"
    if name == "leg_reached":
        return INFO, f"leg {int(f.get('index', 0)) + 1}/{legs} reached"
    if name == "then":
        a = f.get("action", "")
        return INFO, {"land": "all legs reached, landing", "rtl": "all legs reached, going home",
                      "hold": "all legs reached, holding"}.get(a, f"all legs reached, {a}")
    if name == "return_home":
        return INFO, "return home around the zones"
    if name == "home_reached":
        return INFO, "home reached, landing"
    if name == "position_untrusted":
        return WARNING, f"hold: position untrusted ({_why(f.get('reason', ''), 20)})"
    if name == "position_trusted":
        return INFO, "position trusted, resume"
    if name == "stuck":
        return WARNING, f"hold: stuck ({_why(f.get('reason', ''), 26)})"
    if name == "retry":
        return INFO, "resume after hold"
    if name == "link_lost":
        return WARNING, "hold: vehicle link lost"
    if name == "link_back":
        return INFO, f"link back, {f.get('action', 'resume')}"
    if name == "resumed":
        return INFO, "resume"
    if name == "autopilot_failsafe":
        return WARNING, f"autopilot failsafe ({_why(f.get('mode', ''), 20)})"
    if name == "interrupted":
        return WARNING, "interrupted: hold"
    if name == "track_breach":
        return CRITICAL, f"ZONE BREACH at {_ne(f.get('pos_ne'))}"
    if name == "error":
        return WARNING, f"stop: {_why(f.get('message', f.get('type', '')), 34)}"
    if name == "wind_strong":
        return WARNING, f"strong wind: lean {float(f.get('tilt_deg', 0)):.0f} of {float(f.get('limit_deg', 0)):.0f} deg"
    if name == "wind_beyond_limit":
        return CRITICAL, f"WIND beyond limit, drift {float(f.get('drift_mps', 0)):.1f} m/s: landing"
    if name == "autopilot_rtl_unsafe":
        return WARNING, "autopilot RTL would cross a zone"
    return None


def clip(text: str) -> bytes:
    """``PREFIX + text`` as ASCII, at most :data:`TEXT_MAX` bytes."""
    return (PREFIX + " ".join(str(text).split())).encode("ascii", "replace")[:TEXT_MAX]


class GcsReporter:
    """Sends STATUSTEXT on ``link`` (anything with ``send(msg)``). Never raises: a message that
    cannot be sent is logged, the flight goes on. ``sent`` keeps (severity, text) of each."""

    def __init__(self, link: Any, legs: int = 1, clock: Callable[[], float] = time.monotonic) -> None:
        self.link = link
        self.legs = legs
        self._clock = clock
        self._last: dict[bytes, float] = {}
        self.sent: list[tuple[int, str]] = []

    def say(self, severity: int, text: str) -> None:
        raw = clip(text)
        now = self._clock()
        if now - self._last.get(raw, -1e9) < _REPEAT_S:
            return
        self._last[raw] = now
        try:
            self.link.send(mav2.MAVLink_statustext_message(severity, raw))
        except Exception as exc:  # a fake or closed link: the flight does not depend on it
            log.debug("STATUSTEXT not sent: %s", exc)
            return
        self.sent.append((severity, raw.decode("ascii")))

    def on_event(self, name: str, fields: dict) -> None:
        d = describe(name, fields, self.legs)
        if d is not None:
            self.say(*d)

    def on_end(self, verdict: str, legs_reached: int, legs: int, reason: str) -> None:
        sev = INFO if verdict == "OK" else (CRITICAL if verdict == "BREACH" else WARNING)
        why = "" if verdict == "OK" else f": {_why(reason, 20)}"
        self.say(sev, f"end {verdict} {legs_reached}/{legs} legs{why}")


# ---------------------------------------------------------------------------- --show-route
def route_ne(obstacles: Any, start_ne: np.ndarray, legs_ne: np.ndarray, bounds: Any = None) -> list[np.ndarray]:
    """Per leg, the route (K, 2) from the previous leg's end (the start for the first) to its goal:
    the shortest path around ``obstacles`` (inflated) over the visibility graph. Raises
    ValueError when a leg has no such path or any segment is not clear."""
    from companion.planning.visibility_index import goal_routes

    out = []
    prev = np.asarray(start_ne, dtype=float).reshape(2)
    for i, goal in enumerate(np.asarray(legs_ne, dtype=float).reshape(-1, 2)):
        path = goal_routes(obstacles, goal, bounds).path_to_goal(prev)  # sparse over many zones
        if len(path) < 2 or not np.allclose(path[-1], goal):
            raise ValueError(f"leg {i + 1}: no route to its goal around the zones")
        if not bool(np.all(obstacles.segments_clear(path[:-1], path[1:]))):
            raise ValueError(f"leg {i + 1}: a route segment crosses an inflated zone")
        out.append(path)
        prev = goal
    return out


def route_items(frame: Any, routes: Sequence[np.ndarray], alts_m: Sequence[float], *, ardupilot: bool,
                home: tuple[float, float, float] | None = None) -> list:
    """MISSION items (:class:`companion.flight.transfer.MissionItem`) for the routes: NAV_WAYPOINT
    at each route point after the first, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT at its leg's altitude.
    ArduPilot's item 0 is home (it overwrites it)."""
    from companion.flight import transfer

    items = []
    if ardupilot:
        h = home or (frame.lat_deg, frame.lon_deg, frame.alt_m)
        items.append(transfer.MissionItem(seq=0, frame=mav2.MAV_FRAME_GLOBAL, command=mav2.MAV_CMD_NAV_WAYPOINT,
                                          lat_e7=int(round(h[0] * 1e7)), lon_e7=int(round(h[1] * 1e7)),
                                          alt_m=float(h[2]), current=0))
    for path, alt in zip(routes, alts_m):
        pts = np.asarray(path, dtype=float)[1:]
        lat, lon = frame.to_geodetic(pts)
        for la, lo in zip(lat, lon):
            items.append(transfer.MissionItem(seq=len(items), frame=mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                              command=mav2.MAV_CMD_NAV_WAYPOINT, lat_e7=int(round(float(la) * 1e7)),
                                              lon_e7=int(round(float(lo) * 1e7)), alt_m=float(alt),
                                              current=int(len(items) == 0)))
    return items


async def upload_route(vehicle: Any, obstacles: Any, legs_ne: np.ndarray, alts_m: Sequence[float],
                       bounds: Any = None) -> list:
    """Plan the route from the vehicle's position and upload it as its MISSION (display only);
    returns the items uploaded. The graph is built in a thread so the link keeps running."""
    import asyncio

    from companion.flight import transfer

    start = vehicle.position_ne()
    routes = await asyncio.to_thread(route_ne, obstacles, start, legs_ne, bounds)
    items = route_items(vehicle.frame, routes, alts_m, ardupilot=vehicle.dialect.name == "ardupilot",
                        home=vehicle.state.home)
    await vehicle.upload(items, transfer.MISSION)
    return items
