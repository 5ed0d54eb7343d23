"""Continuous flight: how far ahead along the route the streamed target (the *carrot*) sits, and
so how fast a position-controlled multicopter flies — the rules, as pure functions.

A position target ``L`` metres ahead makes a multicopter's position loop fly towards it at about
``min(v_max, k·L, sqrt(a·L))`` (a P gain ``k`` near the target, a braking profile further out);
the carrot is therefore kept :func:`lead_for` the wanted speed ahead of the vehicle's progress
along the planned route, and the vehicle never has a target it could not stop at with its own
braking. Every carrot is a *position-only* target (type mask 3576) on the route: a lost link
leaves the vehicle holding a point whose straight segment from it was checked clear.

Since issue 24 these carrots are the fallback target type (``CruiseConfig.feed_forward=False``):
the default streams the timed trajectory's position + velocity (type mask 3520,
companion/flight/trajectory.py and cruise_loop.py), whose velocity feed-forward keeps the target
next to the vehicle — a position-only target must lead by about v²/a to reach v (ArduCopter's
shaper: 40 m at 10 m/s on SITL, cutting a corner by 10.5 m). What a velocity commits the vehicle
to when the stream stops (ArduCopter advances it for GUID_TIMEOUT) is bounded in the profile.
With carrots, the lead follows the trajectory's speed, so they too slow before a corner.

Slower near zones and in turns (:func:`pick_lead`): among the leads whose straight segment from
the measured position is clear of the inflated zones, the longest is taken whose turn keeps the
vehicle's lag (it goes on its way for a moment before it turns) ``margin − tracking budget``
from every zone; the open space, and a turn around the inside of a zone, get the full lead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.geo.obstacles import ObstacleSet

#: The leads tried each tick, as fractions of the full lead (longest first).
LEAD_FRACTIONS = (1.0, 0.85, 0.7, 0.55, 0.42, 0.3, 0.2, 0.12)
#: The autopilots' velocity-response lag (s) the turn rule assumes: real ArduCopter SITL kept its
#: truth track within 0.12 m of a corner's targets, PX4 SITL strayed 0.2–1 m
#: (docs/benchmarks.md; sim/physics/tracking.py models the same with these lags).
TRACKING_LAG_S = {"ardupilot": 0.3, "px4": 0.8}
#: How far a lagging vehicle goes on its way before it turns, in lags of its speed (the
#: overshoot point of :func:`pick_lead`).
OVERSHOOT_LAGS = 2.0
#: Speeds (m/s) the companion accepts for --speed.
SPEED_RANGE_MPS = (0.5, 30.0)


@dataclass(frozen=True, slots=True)
class CruiseConfig:
    """How a continuous flight sets its pace (m, s, m/s).

    ``speed_mps``: the cruise speed asked for (``--speed``; MAV_CMD_DO_CHANGE_SPEED); None = the
    vehicle's cruise setting (WPNAV_SPEED / MPC_XY_CRUISE, read back, capped by its limit).
    ``accel_mps2``: None = the vehicle's
    (WPNAV_ACCEL / MPC_ACC_HOR). ``position_gain``: the autopilot's horizontal position P gain
    (PSC_POSXY_P, MPC_XY_P ≈ 1/s). ``tracking_lag_s``: its velocity-response lag, for the turn rule;
    None = the autopilot's (:data:`TRACKING_LAG_S`).
    ``continuous``: False flies step by step, waiting at every target (the flight before issue 16).
    ``feed_forward``: stream the trajectory's position + velocity (type mask 3520); False streams
    position-only carrots a lead ahead, the lead set by the trajectory's speed (issue 24).
    ``lookahead_s``: how far ahead of the commanded point on the trajectory a target is taken (s;
    the setpoint's own latency).
    """

    speed_mps: float | None = None
    accel_mps2: float | None = None
    position_gain: float = 1.0
    tracking_lag_s: float | None = None
    min_lead_m: float = 1.0
    continuous: bool = True
    feed_forward: bool = True
    lookahead_s: float = 0.2

    def __post_init__(self) -> None:
        lo, hi = SPEED_RANGE_MPS
        if self.speed_mps is not None and not (math.isfinite(self.speed_mps) and lo <= self.speed_mps <= hi):
            raise ValueError(f"--speed must be {lo:g}..{hi:g} m/s, got {self.speed_mps!r}")
        if self.accel_mps2 is not None and not (math.isfinite(self.accel_mps2) and self.accel_mps2 > 0):
            raise ValueError(f"cruise acceleration must be > 0 m/s², got {self.accel_mps2!r}")
        for name in ("position_gain", "min_lead_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"cruise {name} must be > 0, got {v!r}")
        if not (math.isfinite(self.lookahead_s) and 0 <= self.lookahead_s <= 2.0):
            raise ValueError(f"cruise lookahead_s must be 0..2 s, got {self.lookahead_s!r}")
        if self.tracking_lag_s is not None and not (math.isfinite(self.tracking_lag_s) and self.tracking_lag_s >= 0):
            raise ValueError(f"cruise tracking_lag_s must be >= 0 s, got {self.tracking_lag_s!r}")


@dataclass(frozen=True, slots=True)
class Pace:
    """The pace of one flight: the speed flown (m/s), the vehicle's limit and acceleration, and
    where they came from (for the summary); then what the trajectory needs of the vehicle, read
    back where it can be (companion/flight/speed_setting.py): the lateral acceleration a turn may
    ask (m/s²; None = ``accel_mps2``) and how long a position + velocity target commits the vehicle
    to fly on along its velocity when the stream stops (s: ArduCopter's GUID_TIMEOUT, PX4's
    1 / MPC_XY_P — its position loop settles v/P beyond the last target)."""

    speed_mps: float
    limit_mps: float
    accel_mps2: float
    source: str
    lat_accel_mps2: float | None = None
    commit_s: float = 3.0
    tilt_limit_rad: float | None = None   # ANGLE_MAX / MPC_TILTMAX_AIR (None: not read)
    stop_lag_s: float = 0.0               # how late a stop from full speed begins (speed_setting.AP_STOP_LAG_S)


def lead_for(speed_mps: float, accel_mps2: float, gain: float) -> float:
    """The carrot distance (m) at which a position loop flies ``speed_mps``: the larger of the
    P-gain distance v/k and the distance v²/a it needs to stop on the target at half its
    acceleration (the braking profile of a multicopter that must not overshoot)."""
    return max(speed_mps / gain, speed_mps * speed_mps / accel_mps2)


def pick_lead(p_ne: np.ndarray, v_ne: np.ndarray, carrots: np.ndarray, obstacles: ObstacleSet, budget_m: float,
              lag_s: float, need_fit: bool = False) -> int | None:
    """Index of the carrot (K, 2, longest lead first) to stream from the measured position
    ``p_ne`` with velocity ``v_ne``, or None when no carrot's straight segment may be flown (the
    planner's own rule, :meth:`ObstacleSet.steps_valid`).

    A vehicle that lags ``lag_s`` behind its target's direction keeps going its way for a moment:
    it flies inside the triangle of ``p``, the *overshoot point* ``o = p + v·OVERSHOOT_LAGS·lag_s`` and the
    carrot. The first carrot whose triangle keeps ``margin − budget_m`` from every zone is taken
    (the turn fits); when none does — fast, towards a zone — the shortest clear one, so the
    vehicle brakes. ``need_fit``: only a carrot whose turn fits (None otherwise)."""
    p = np.asarray(p_ne, dtype=float).reshape(2)
    keep = obstacles.margin_m - budget_m
    clear = obstacles.segment_clearance(p, carrots)
    o = p + np.asarray(v_ne, dtype=float).reshape(2) * (OVERSHOOT_LAGS * lag_s)
    if float(obstacles.segment_clearance(p, o[None])[0]) >= keep:
        fits = obstacles.segment_clearance(o, carrots) >= keep
    else:
        fits = np.zeros(len(carrots), dtype=bool)
    # the clearance says which segments are likely clear; the planner's rule decides, one at a time
    likely = clear >= obstacles.margin_m
    order = [*np.flatnonzero(likely & fits)] + ([] if need_fit else [*np.flatnonzero(likely & ~fits)[::-1]])
    for k in order:
        if obstacles.steps_valid(p, carrots[k][None])[0]:
            return int(k)
    if likely.all() or need_fit:
        return None
    ok = obstacles.steps_valid(p, carrots)  # inside the margin: the escape rule
    return int(np.flatnonzero(ok)[-1]) if ok.any() else None


def straight_on(p_ne: np.ndarray, v_ne: np.ndarray, carrot: np.ndarray, lead_m: float, obstacles: ObstacleSet,
                budget_m: float, lag_s: float) -> np.ndarray | None:
    """Where the route turns at a zone's corner a carrot past it would cut the corner, and the one
    :func:`pick_lead` keeps (``carrot``, short of the corner) would make the vehicle brake into it:
    the point ``lead_m`` from ``p_ne`` straight on through ``carrot`` instead — past the corner on
    its outer side — when its segment is clear and its turn fits (None otherwise)."""
    p = np.asarray(p_ne, dtype=float).reshape(2)
    way = np.asarray(carrot, dtype=float).reshape(2) - p
    d = float(np.hypot(*way))
    if d <= 1e-6 or d >= lead_m:
        return None
    ahead = p + way * (lead_m / d)
    return ahead if pick_lead(p, v_ne, ahead[None], obstacles, budget_m, lag_s, need_fit=True) == 0 else None
