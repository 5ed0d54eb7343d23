"""The timed trajectory of a continuous flight: the route ahead rounded at its corners and given a
speed profile under the vehicle's limits — pure functions over numpy and the obstacle queries;
nothing here knows of MAVLink or of the vehicle.

Geometry. The route is a polyline (N, 2) in the planning frame (north, east, m). Each interior
vertex ``i`` with turn (deflection) angle θ_i is replaced by a circular arc tangent to both of its
segments at the *blend distance* d_i from the vertex (radius R_i = d_i / tan(θ_i / 2)). d_i is at
most half of each adjacent segment, so arcs never overlap; with obstacles it is the largest of
:data:`BLEND_LADDER` whose arc stays out of the inflated zones (the arc cuts the corner on its
inside, and the margin is not the arc's to spend). The rounded path keeps the route's own arc
length ``s`` (m along the polyline) as its parameter — ``s`` over [S_i − d_i, S_i + d_i] maps
uniformly onto the arc — so a projection of the vehicle on the route indexes the trajectory.

Speed. Samples about every :data:`SAMPLE_M` carry a speed cap: the cruise speed; on an arc
sqrt(a_lat · R); at a vertex no arc could round, the speed whose velocity step 2·v·sin(θ/2) stays
under :data:`SHARP_STEP_MPS`; and, for targets that carry a velocity (``commit_s`` > 0), the speed
whose stop straight on along the tangent — ``v · stop_lag_s + v² / (2a)`` — keeps
``margin − slack`` from every zone. A forward pass from ``v_start`` and a backward pass to 0 at
the end of the route (what is planned and checked is where the vehicle can always stop), both
with |dv²/dσ| ≤ 2a over the path length σ, give the time-optimal profile under those caps.

Feed-forward. A velocity streamed with the target is what the autopilot flies on by itself when
the stream stops (ArduCopter advances a position + velocity target for GUID_TIMEOUT, PX4 settles
v / MPC_XY_P past it): its *commitment* ``ff · commit_s`` straight on, then the stop from the
planned speed, must keep ``margin − slack`` too. So each sample also carries the feed-forward
speed ``ff ≤ v`` whose commitment fits (:attr:`Trajectory.ff_mps`); where it is below the planned
speed the position loop makes up the rest from the target's lead (companion/flight/cruise_loop.py),
and the vehicle keeps its speed near zones instead of crawling at the speed the whole
commitment would allow (map #1 on ArduCopter SITL: 1.5–2.5 m/s for 7 s).

:func:`time_optimal_s` is the same profile over a whole route from rest to rest with the vehicle's
full limits and the largest rounding the geometry allows (no zones, no commitment): the lower
bound a flight of that route is measured against (``beeline bench cruise``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.geo.obstacles import ObstacleSet

#: Path sampling step (m of route).
SAMPLE_M = 0.5
#: Samples on every arc (at least).
ARC_SAMPLES = 8
#: The velocity step (m/s) a vertex no arc could round may ask of the vehicle.
SHARP_STEP_MPS = 0.5
#: Turns below this (rad) are straight.
MIN_TURN_RAD = 1e-3
#: Fractions of the largest blend distance tried at each vertex (largest first).
BLEND_LADDER = (1.0, 0.7, 0.45, 0.25, 0.12)
#: Chords an arc is checked as.
ARC_CHORDS = 6
#: Fractions of the full commitment length tried for each sample's straight-on ray.
COMMIT_LADDER = (1.0, 0.75, 0.55, 0.4, 0.28, 0.18, 0.1, 0.05)
#: The commitment cap never asks for less than this (m/s): a creep, not a stop mid-route.
CREEP_MPS = 0.3
GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True, slots=True)
class Limits:
    """What a trajectory may ask of the vehicle: cruise speed (m/s), longitudinal acceleration
    (m/s²), lateral acceleration in a turn (m/s²), and how long a streamed target's velocity
    commits the vehicle to fly on if the stream stops (s; 0: position-only targets)."""

    speed_mps: float
    accel_mps2: float
    lat_accel_mps2: float
    commit_s: float = 0.0
    stop_lag_s: float = 0.0   # the stop starts this late at full speed (s: ArduCopter's jerk, BRAKE's restart)

    def __post_init__(self) -> None:
        for name in ("speed_mps", "accel_mps2", "lat_accel_mps2", "commit_s", "stop_lag_s"):
            object.__setattr__(self, name, float(getattr(self, name)))  # an int speed made the caps ints
        for name in ("speed_mps", "accel_mps2", "lat_accel_mps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"trajectory {name} must be > 0, got {v!r}")
        for name in ("commit_s", "stop_lag_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"trajectory {name} must be >= 0 s, got {v!r}")

    def scaled(self, fraction: float) -> "Limits":
        """The same limits with the accelerations scaled by ``fraction`` (headroom for feedback)."""
        return Limits(self.speed_mps, self.accel_mps2 * fraction, self.lat_accel_mps2 * fraction, self.commit_s,
                      self.stop_lag_s)

    def stop_m(self, v_mps: float | np.ndarray) -> float | np.ndarray:
        """How far (m) the vehicle goes on from ``v_mps`` before it stands: v·stop_lag_s + v²/(2a)."""
        return v_mps * self.stop_lag_s + v_mps * v_mps / (2.0 * self.accel_mps2)

    def commit_m(self, v_mps: float | np.ndarray, ff_mps: float | np.ndarray | None = None) -> float | np.ndarray:
        """How far (m) a target streamed with feed-forward ``ff_mps`` (default ``v_mps``) carries a
        vehicle flying ``v_mps`` on when the stream stops: ff·commit_s, then its stop."""
        ff = v_mps if ff_mps is None else ff_mps
        return ff * self.commit_s + self.stop_m(v_mps)

    def speed_for_stop(self, d_m: np.ndarray) -> np.ndarray:
        """(K,) the speed whose :meth:`stop_m` is ``d_m`` (K,) — the inverse, never negative."""
        a, T = self.accel_mps2, self.stop_lag_s
        d = np.maximum(np.asarray(d_m, dtype=float), 0.0)
        return a * (-T + np.sqrt(T * T + 2.0 * d / a))

    def ff_for_commit(self, d_m: np.ndarray, v_mps: np.ndarray) -> np.ndarray:
        """(K,) the feed-forward (0..v) whose :meth:`commit_m` at speed ``v_mps`` is at most ``d_m``."""
        if self.commit_s <= 0:
            return np.asarray(v_mps, dtype=float)
        room = np.asarray(d_m, dtype=float) - self.stop_m(np.asarray(v_mps, dtype=float))
        return np.clip(room / self.commit_s, 0.0, v_mps)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples of the timed trajectory, ordered by ``s_m``: route arc length (K,), position on the
    rounded path (K, 2), unit tangent (K, 2), planned speed (K,) m/s, time from the first (K,) s."""

    s_m: np.ndarray
    p_ne: np.ndarray
    u_ne: np.ndarray
    v_mps: np.ndarray
    t_s: np.ndarray
    ff_mps: np.ndarray | None = None   # (K,) the feed-forward speed a target there may carry (None: v)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def end_s(self) -> float:
        return float(self.s_m[-1])

    def speed_at(self, s_m: float) -> float:
        return float(np.interp(s_m, self.s_m, self.v_mps))

    def state_at(self, s_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (2,) and velocity (2,) m/s at route arc length ``s_m`` (clamped to the samples)."""
        s = float(np.clip(s_m, self.s_m[0], self.s_m[-1]))
        p = np.array([np.interp(s, self.s_m, self.p_ne[:, 0]), np.interp(s, self.s_m, self.p_ne[:, 1])])
        u = np.array([np.interp(s, self.s_m, self.u_ne[:, 0]), np.interp(s, self.s_m, self.u_ne[:, 1])])
        n = float(np.hypot(*u))
        u = u / n if n > 1e-9 else u
        return p, u * self.speed_at(s)

    def ff_at(self, s_m: float) -> float:
        """The feed-forward speed (m/s) a target at ``s_m`` may carry (module docstring)."""
        return self.speed_at(s_m) if self.ff_mps is None else float(np.interp(s_m, self.s_m, self.ff_mps))

    def time_at(self, s_m: float) -> float:
        return float(np.interp(s_m, self.s_m, self.t_s))

    def advance(self, s_m: float, dt_s: float) -> float:
        """The route arc length reached ``dt_s`` seconds after ``s_m`` along the profile."""
        return float(np.interp(self.time_at(s_m) + dt_s, self.t_s, self.s_m))


def _clean(route_ne: np.ndarray) -> np.ndarray:
    pts = np.asarray(route_ne, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return pts
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9])
    return pts[keep]


def _arc_points(V, u_in, u_out, d, theta, sgn, f):
    """Points (..., 2) and tangents on the arc of blend distance ``d`` at fractions ``f`` (0..1)
    of it; every argument broadcasts over the leading axes."""
    R = d / np.tan(theta / 2.0)
    perp_in = np.stack([-u_in[..., 1], u_in[..., 0]], -1)
    A = V - d[..., None] * u_in
    C = A + (R * sgn)[..., None] * perp_in
    phi = sgn * f * theta
    c, s = np.cos(phi), np.sin(phi)
    u = np.stack([u_in[..., 0] * c - u_in[..., 1] * s, u_in[..., 0] * s + u_in[..., 1] * c], -1)
    perp = np.stack([-u[..., 1], u[..., 0]], -1)
    return C - (R * sgn)[..., None] * perp, u


def _corners(pts: np.ndarray, obstacles: ObstacleSet | None):
    """Per interior vertex (N−2,): unit tangents in and out, turn angle, sign, blend distance."""
    seg = np.diff(pts, axis=0)
    L = np.hypot(*seg.T)
    u = seg / L[:, None]
    u_in, u_out = u[:-1], u[1:]
    cross = u_in[:, 0] * u_out[:, 1] - u_in[:, 1] * u_out[:, 0]
    dot = np.clip(np.einsum("ij,ij->i", u_in, u_out), -1.0, 1.0)
    theta = np.arccos(dot)
    sgn = np.where(cross >= 0, 1.0, -1.0)
    turning = (theta > MIN_TURN_RAD) & (theta < math.pi - 1e-3)
    d_max = 0.5 * np.minimum(L[:-1], L[1:])
    d = np.where(turning, d_max, 0.0)
    if obstacles is not None and obstacles.count + int(obstacles.has_inclusion) and turning.any():
        idx = np.flatnonzero(turning)
        V = pts[1:-1][idx]
        ladder = np.asarray(BLEND_LADDER)
        dd = d_max[idx][:, None] * ladder[None]                                # (M, J)
        f = np.linspace(0.0, 1.0, ARC_CHORDS + 1)
        P, _ = _arc_points(V[:, None, None], u_in[idx][:, None, None], u_out[idx][:, None, None],
                           dd[:, :, None], theta[idx][:, None, None], sgn[idx][:, None, None], f[None, None])
        a, b = P[:, :, :-1].reshape(-1, 2), P[:, :, 1:].reshape(-1, 2)
        ok = obstacles.segments_clear(a, b).reshape(len(idx), len(ladder), ARC_CHORDS).all(axis=2)
        first = np.where(np.any(ok, axis=1), np.argmax(ok, axis=1), -1)
        d[idx] = np.where(first >= 0, dd[np.arange(len(idx)), np.maximum(first, 0)], 0.0)
    return u_in, u_out, theta, sgn, d


def plan(route_ne: np.ndarray, limits: Limits, s_from_m: float = 0.0, v_start_mps: float = 0.0,
         obstacles: ObstacleSet | None = None, commit_slack_m: float = 0.0, stop_at_end: bool = True,
         lag_at_end: bool = False) -> Trajectory:
    """The time-optimal trajectory along ``route_ne`` (N, 2) from arc length ``s_from_m`` at
    ``v_start_mps`` to rest at the route's end, under ``limits`` (module docstring). With
    ``obstacles`` (inflated by the margin) arcs stay out of them and, when ``limits.commit_s`` > 0,
    each sample's commitment keeps ``margin − commit_slack_m`` from the raw zones. A start faster
    than the route ahead allows to stop is slowed at once (the profile's first sample says so).
    ``lag_at_end``: the stop at the route's end (the goal) also allows for the autopilot's stop lag
    (``limits.stop_lag_s``: v·L + v²/2a from every sample to the end), so a vehicle that starts its
    stop late comes to rest at the goal, not past it (ArduCopter SITL at 10 m/s entered map #1's
    goal radius at 6.3 m/s and stopped 8.5 m beyond it; the mock 7–10 m)."""
    pts = _clean(route_ne)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]) if len(pts) > 1 else np.zeros(1)
    s0 = float(np.clip(s_from_m, 0.0, cum[-1]))
    if len(pts) < 2 or cum[-1] - s0 <= 1e-9:
        p = pts[-1:] if len(pts) else np.zeros((1, 2))
        return Trajectory(np.array([s0]), p.copy(), np.array([[1.0, 0.0]]), np.zeros(1), np.zeros(1))
    u_in, u_out, theta, sgn, d = _corners(pts, obstacles)
    Sv = cum[1:-1]
    # the sample grid: a regular step, every arc's ends and ARC_SAMPLES inside it, every vertex
    grid: list[np.ndarray] = [np.arange(s0, cum[-1], SAMPLE_M), cum[-1:], Sv]
    arcs = np.flatnonzero(d > 0)
    if len(arcs):
        f = np.linspace(0.0, 1.0, ARC_SAMPLES + 1)
        grid.append(((Sv[arcs] - d[arcs])[:, None] + 2.0 * d[arcs][:, None] * f[None]).ravel())
    s: np.ndarray = np.unique(np.concatenate(grid))
    s = s[(s >= s0) & (s <= cum[-1])]
    seg_i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(pts) - 2)
    useg = np.diff(pts, axis=0) / np.diff(cum)[:, None]
    p = pts[seg_i] + (s - cum[seg_i])[:, None] * useg[seg_i]
    u = useg[seg_i].copy()
    cap = np.full(len(s), limits.speed_mps, dtype=float)
    # which vertex's arc (if any) holds each sample: vertex k = segment index or the one before
    for off in (0, 1):
        k = seg_i - 1 + off                       # interior vertex index (vertex k+1 of pts)
        valid = (k >= 0) & (k < len(Sv))
        kk = np.clip(k, 0, max(len(Sv) - 1, 0))
        if not len(Sv):
            break
        on = valid & (d[kk] > 0) & (np.abs(s - Sv[kk]) <= d[kk])
        if on.any():
            j = kk[on]
            fr = (s[on] - (Sv[j] - d[j])) / (2.0 * d[j])
            P, U = _arc_points(pts[1:-1][j], u_in[j], u_out[j], d[j], theta[j], sgn[j], fr)
            p[on], u[on] = P, U
            R = d[j] / np.tan(theta[j] / 2.0)
            cap[on] = np.minimum(cap[on], np.sqrt(limits.lat_accel_mps2 * R))
        sharp = valid & (d[kk] == 0) & (theta[kk] > MIN_TURN_RAD) & (np.abs(s - Sv[kk]) < 1e-9)
        if sharp.any():
            cap[sharp] = np.minimum(cap[sharp], SHARP_STEP_MPS / (2.0 * np.sin(theta[kk[sharp]] / 2.0)))
    room = None
    if limits.commit_s > 0 and obstacles is not None and obstacles.count + int(obstacles.has_inclusion):
        room = _clear_ahead(p, u, limits, obstacles, commit_slack_m)
    if room is not None:
        stop_cap = np.maximum(limits.speed_for_stop(room), min(CREEP_MPS, limits.speed_mps))
        cap = np.minimum(cap, np.where(np.isinf(room), limits.speed_mps, stop_cap))
    sigma = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    v = _profile(sigma, cap, max(float(v_start_mps), 0.0), limits.accel_mps2, stop_at_end)
    if stop_at_end and lag_at_end and limits.stop_lag_s > 0:
        v = np.minimum(v, limits.speed_for_stop(np.maximum(sigma[-1] - sigma, 0.0)))
    ds = np.diff(sigma)
    vm = 0.5 * (v[:-1] + v[1:])
    dt = np.where(ds > 0, ds / np.maximum(vm, 1e-6), 0.0)
    ff = None if room is None else np.where(np.isinf(room), v, limits.ff_for_commit(room, v))
    return Trajectory(s, p, u, v, np.concatenate([[0.0], np.cumsum(dt)]), ff)


def _clear_ahead(p: np.ndarray, u: np.ndarray, limits: Limits, obstacles: ObstacleSet, slack_m: float) -> np.ndarray:
    """(K,) how far (m) straight on along its tangent each sample keeps ``margin − slack_m`` —
    the longest of :data:`COMMIT_LADDER` of the full commitment at the cruise speed (inf: all of
    it; 0: none)."""
    full = float(limits.commit_m(limits.speed_mps))
    fr = np.asarray(COMMIT_LADDER)
    ends = p[:, None, :] + u[:, None, :] * (full * fr)[None, :, None]
    keep = obstacles.margin_m - slack_m
    clear = obstacles.segment_clearance(np.repeat(p, len(fr), axis=0), ends.reshape(-1, 2)).reshape(len(p), len(fr)) >= keep
    first = np.where(clear.any(axis=1), clear.argmax(axis=1), -1)
    dist = np.where(first >= 0, full * fr[np.maximum(first, 0)], 0.0)
    return np.where(first == 0, np.inf, dist)


def _profile(sigma: np.ndarray, cap: np.ndarray, v0: float, a: float, stop_at_end: bool = True) -> np.ndarray:
    """Forward (from ``v0``, kept: the speed the vehicle was given) and backward (to 0 at the
    end, unless not ``stop_at_end``) passes, |Δ(v²)| ≤ 2a·Δσ, v ≤ cap."""
    n = len(sigma)
    v = np.array(cap, dtype=float)
    v[0] = v0
    ds = np.diff(sigma)
    for i in range(n - 1):
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] * v[i] + 2.0 * a * ds[i]))
    if stop_at_end:
        v[-1] = 0.0
    for i in range(n - 2, 0, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] * v[i + 1] + 2.0 * a * ds[i]))
    return v


def time_optimal_s(route_ne: np.ndarray, limits: Limits, arrive_within_m: float = 0.0) -> float:
    """The lower bound (s) of a flight along ``route_ne`` (N, 2) from rest: the time-optimal
    profile under the vehicle's full ``limits`` with the largest rounding the route's geometry
    allows and no zones (nor commitment) to slow it — to rest at the end, or, with
    ``arrive_within_m`` > 0, to where the route comes that near its end at whatever speed (a flight
    "arrives" inside its acceptance radius, still moving)."""
    lim = Limits(limits.speed_mps, limits.accel_mps2, limits.lat_accel_mps2, 0.0)
    pts = _clean(route_ne)
    if arrive_within_m <= 0.0 or len(pts) < 2:
        return plan(pts, lim).duration_s
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    end = cum[-1] - arrive_within_m
    if end <= 1e-9:
        return 0.0
    k = int(np.searchsorted(cum, end, side="right"))
    cut = pts[k - 1] + (pts[k] - pts[k - 1]) * (end - cum[k - 1]) / (cum[k] - cum[k - 1])
    return plan(np.vstack([pts[:k], cut]), lim, stop_at_end=False).duration_s


def straight_bound_s(length_m: float, speed_mps: float, accel_mps2: float) -> float:
    """The time (s) to cover ``length_m`` from rest to rest under a speed and an acceleration
    bound alone (no turns): the floor of every profile above."""
    if length_m <= 0:
        return 0.0
    if length_m >= speed_mps * speed_mps / accel_mps2:
        return length_m / speed_mps + speed_mps / accel_mps2
    return 2.0 * math.sqrt(length_m / accel_mps2)
