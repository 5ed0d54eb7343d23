"""The fleet's shared picture: where every member is, where it is going, and its rank.

One companion flies every member in one asyncio program, so the board is plain shared memory:
a member's position is read from its own telemetry when another member asks (always the
latest), and its target and route ahead are written by its plan loop the moment a target is
streamed. Positions live in one *fleet frame*, the local frame of the first member that joined;
each member's own planning frame (its EKF origin) is a translation of it, measured once from the
two origins (two tangent planes 1 km apart differ by 1.6e-4 rad: 0.16 m over a kilometre, far
inside any separation).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from companion.geo.frames import LocalFrame

#: A member's state as the others see it.
FLYING, GROUND, LOST, ENDED = "flying", "ground", "lost", "ended"


@dataclass(slots=True)
class Sample:
    """A member's measured state: position and velocity (fleet frame, m and m/s), its age (s)
    and whether it is airborne."""

    pos: np.ndarray
    vel: np.ndarray
    age_s: float
    airborne: bool


@dataclass(slots=True)
class Member:
    """One vehicle of the fleet. ``offset`` (2,) is its planning frame's origin in the fleet
    frame; ``sample`` reads its telemetry (None before its vehicle is ready)."""

    sysid: int
    name: str
    priority: int = 0
    offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    sample: Callable[[], Sample | None] = lambda: None
    #: the targets its vehicle was sent and may still be flying to (K, 2; fleet frame)
    pending: Callable[[], np.ndarray] = lambda: np.zeros((0, 2))
    #: the last target streamed and the route ahead from it (fleet frame), None when none yet
    target: np.ndarray | None = None
    route: np.ndarray | None = None
    #: the vehicle's last known sample (kept when its telemetry stops: a lost vehicle is where it was)
    last: Sample | None = None
    ended: bool = False
    lost_after_s: float = 3.0

    @property
    def rank(self) -> tuple[int, int]:
        """Right of way: the smaller rank goes first (higher priority, then lower sysid)."""
        return (-self.priority, self.sysid)

    def read(self) -> Sample | None:
        s = self.sample()
        if s is not None and s.age_s <= self.lost_after_s:
            self.last = s
        return self.last

    @property
    def status(self) -> str:
        s = self.sample()
        if self.ended and (s is None or not s.airborne):
            return ENDED
        if s is None or s.age_s > self.lost_after_s:
            return LOST
        return FLYING if s.airborne else GROUND


class FleetBoard:
    """Every member's state; see the module docstring. ``min_separation_m`` is the least
    distance between two members' measured positions seen at any :meth:`observe` (the
    companion's own view; the truth is the vehicles')."""

    def __init__(self) -> None:
        self.frame: LocalFrame | None = None
        self.members: dict[int, Member] = {}
        self.min_separation_m = math.inf
        self.min_pair: tuple[int, int] | None = None

    def join(self, sysid: int, name: str, priority: int = 0) -> Member:
        if sysid in self.members:
            raise ValueError(f"fleet member {sysid} joined twice")
        m = self.members[sysid] = Member(sysid, name, priority)
        return m

    def place(self, member: Member, frame: LocalFrame) -> None:
        """Fix ``member``'s planning frame: the first frame placed is the fleet frame."""
        if self.frame is None:
            self.frame = frame
        lat, lon = np.array([frame.lat_deg]), np.array([frame.lon_deg])
        member.offset = np.asarray(self.frame.to_local(lat, lon)[0], dtype=float)

    def others(self, sysid: int) -> list[Member]:
        return [m for k, m in sorted(self.members.items()) if k != sysid]

    def observe(self) -> float:
        """Update :attr:`min_separation_m` from every airborne pair's measured positions; the
        current least distance (inf with fewer than two)."""
        pts = []
        for m in self.members.values():
            s = m.read()
            if s is not None and s.airborne and m.status == FLYING:
                pts.append((m.sysid, s.pos))
        best = math.inf
        for (a, pa), (b, pb) in itertools.combinations(pts, 2):
            d = float(np.hypot(*(pa - pb)))
            if d < best:
                best = d
                if d < self.min_separation_m:
                    self.min_separation_m, self.min_pair = d, (a, b)
        return best
