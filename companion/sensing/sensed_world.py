"""The feed from the proximity sensors into the flight's world: readings arrive from the link
(:meth:`SensorFeed.on_message`, called by the telemetry listener), and before every planning step
:meth:`SensorFeed.fuse` places them with the vehicle's pose at their own time
(:class:`~companion.sensing.pose.PoseHistory`), updates the occupancy grid
(:class:`~companion.sensing.occupancy.OccupancyGrid`) and keeps the world's sensor obstacles in
step with its rectangles: ``upsert`` what is new or changed, ``remove`` what is gone, nothing for
what did not change (so the planner worker gets no delta). Obstacles are ``source="sensor"``,
stamped with the vehicle time they were fused at and never expire by time (``expires_s = inf``):
the grid alone says when something is gone (beams cleared it) — an obstacle out of view is kept.

When the fresh OBSTACLE_DISTANCE stream is there (PX4, or a companion's lidar), DISTANCE_SENSOR
yaw sectors are counted (they keep the stream alive) but not fused: they are a coarse copy of the
same surroundings. Without OBSTACLE_DISTANCE (ArduPilot, which forwards its proximity sectors
only as DISTANCE_SENSOR) each sector is fused as what it is: the minimum over its 45° — a free
disc sector up to the reading and an arc on which the nearest hit lies somewhere
(companion/sensing/occupancy.py).

The work is split so the flight can keep it off its event loop: :meth:`SensorFeed.take` decodes
and places the readings (on the loop, which owns the pose history), :meth:`SensorFeed.apply`
does the grid work (a worker thread), :meth:`SensorFeed.sync` updates the world (the loop).

Staleness is judged on the companion's clock in vehicle seconds (arrival times), not on the
readings' stamps: :meth:`SensorFeed.stale_reason` says why the stream counts as stopped.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.sensing.config import SensorConfig
from companion.sensing.occupancy import CellRect, OccupancyGrid, components
from companion.sensing.pose import PoseHistory
from companion.sensing.readings import Beams, Unsupported, decode_distance_sensor, decode_obstacle_distance
from companion.world import Obstacle, Shape, World

log = logging.getLogger(__name__)

SENSOR_TYPES = frozenset({"OBSTACLE_DISTANCE", "DISTANCE_SENSOR"})
#: What the feed is handed: the readings, and SYS_STATUS for the proximity sensor's health.
FEED_TYPES = SENSOR_TYPES | {"SYS_STATUS"}
#: SYS_STATUS's proximity sensor bit (MAV_SYS_STATUS_SENSOR_PROXIMITY).
PROXIMITY_BIT = 0x4000000
#: A healthy-proximity SYS_STATUS keeps the stream fresh this long (vehicle s): SYS_STATUS comes at
#: 1-2 Hz (ArduPilot's EXTENDED_STATUS group); a failure is its own SYS_STATUS and ends it at once.
HEALTH_FRESH_S = 2.5
#: Messages kept between two fusions at most (the newest): a long pause without planning (takeoff,
#: a hold) must not grow memory; the grid needs the recent ones.
MAX_PENDING = 2000


@dataclass(eq=False)
class Placed:
    """One batch of placed readings (local frame, at vehicle time ``t_s``): narrow rays
    (``origins``/``ends`` clear, ``hits`` hit), wide sectors' free ``discs`` (rows of north, east,
    centre bearing, half width, free radius) and candidate hit ``arcs``; ``count`` readings."""

    t_s: float
    origins: list[np.ndarray] = field(default_factory=list)
    ends: list[np.ndarray] = field(default_factory=list)
    hits: list[np.ndarray] = field(default_factory=list)
    discs: list[np.ndarray] = field(default_factory=list)
    arcs: list[np.ndarray] = field(default_factory=list)
    last_hits: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    last_origin: np.ndarray = field(default_factory=lambda: np.zeros(2))
    pose_t_s: float = math.nan
    pose: tuple[float, float, float] | None = None
    count: int = 0


class SensorFeed:
    """Readings → pose → grid → the world's ``sensor:`` obstacles. ``flog`` (optional) gets the
    ``sensed`` records: the obstacles when they change, sampled hit points of the readings."""

    def __init__(self, cfg: SensorConfig, pose: PoseHistory | None = None, flog=None, start_s: float = 0.0) -> None:
        self.cfg = cfg
        self.pose = pose if pose is not None else PoseHistory(cfg.pose_gap_s)
        self.grid = OccupancyGrid(cfg)
        self.flog = flog
        self._pending: list[tuple[Any, float]] = []
        #: reading messages accepted, and fused into the grid (placed with a pose)
        self.readings = 0
        self.fused = 0
        self.unplaced = 0
        self.unsupported = 0
        self._start_s = float(start_s)
        self._last_rx_s = math.nan  # vehicle time (companion clock) of the newest reading message
        self._last_od_s = -math.inf  # ... of the newest OBSTACLE_DISTANCE
        self._last_healthy_s = -math.inf  # ... of the newest SYS_STATUS with a healthy proximity sensor
        self._current: dict[str, tuple[float, float, float, float]] = {}
        self.discovered = 0
        self._logged_points = 0
        self._n_msgs = 0

    # ---- input -----------------------------------------------------------------------------
    def on_message(self, m, now_s: float) -> None:
        """A sensor message from the link at vehicle time ``now_s`` (kept until :meth:`fuse`)."""
        t = m.get_type()
        if t == "SYS_STATUS":
            bits = (int(m.onboard_control_sensors_present) & int(m.onboard_control_sensors_enabled)
                    & int(m.onboard_control_sensors_health))
            if bits & PROXIMITY_BIT:
                self._last_healthy_s = now_s
            elif int(m.onboard_control_sensors_present) & PROXIMITY_BIT:
                self._last_healthy_s = -math.inf  # reported failed: only readings keep it fresh
            return
        if t not in SENSOR_TYPES:
            return
        self.readings += 1
        self._last_rx_s = now_s
        if t == "OBSTACLE_DISTANCE":
            self._last_od_s = now_s
        self._pending.append((m, now_s))
        if len(self._pending) > MAX_PENDING:
            del self._pending[:len(self._pending) - MAX_PENDING]

    def discard_pending(self) -> int:
        """Drop the readings not fused yet (taken while the pose could not be trusted); how many."""
        n, self._pending = len(self._pending), []
        return n

    def last_reading_s(self) -> float:
        """Vehicle time the newest reading arrived (nan before any)."""
        return self._last_rx_s

    def stale_reason(self, now_s: float) -> str | None:
        """Why the sensor stream counts as stopped at vehicle time ``now_s`` (None: it is fresh).
        A proximity sensor the autopilot reports present, enabled and healthy in SYS_STATUS is
        fresh without readings: ArduPilot sends no DISTANCE_SENSOR for a sector that has never
        seen anything in range (GCS_MAVLINK::send_proximity), so in open air there are none."""
        if now_s - self._last_healthy_s <= max(self.cfg.stale_s, HEALTH_FRESH_S):
            return None
        last = self._last_rx_s
        if math.isnan(last):
            if now_s - self._start_s > self.cfg.stale_s:
                return f"no proximity reading (OBSTACLE_DISTANCE / DISTANCE_SENSOR) in {now_s - self._start_s:.1f} s"
            return None
        if now_s - last > self.cfg.stale_s:
            return f"no proximity reading for {now_s - last:.1f} s (stale after {self.cfg.stale_s:g} s)"
        return None

    # ---- fusion ----------------------------------------------------------------------------
    def fuse(self, world: World, now_s: float) -> bool:
        """Fuse what arrived since the last call and bring ``world``'s sensor obstacles in step
        with the grid; True if the world changed. The three parts of :meth:`take`, :meth:`apply`
        and :meth:`sync`, in one call (the flight runs :meth:`apply` off its event loop)."""
        batch = self.take(now_s)
        if batch is not None:
            self.apply(batch)
        return self.sync(world, now_s)

    def take(self, now_s: float) -> Placed | None:
        """The readings that arrived, decoded and placed with the vehicle's pose at their time
        (cheap; on the thread that owns the pose history); None when there is nothing to fuse."""
        pending, self._pending = self._pending, []
        out = Placed(now_s)
        od_fresh = now_s - self._last_od_s <= self.cfg.stale_s
        for m, _rx in pending:
            try:
                b = decode_obstacle_distance(m) if m.get_type() == "OBSTACLE_DISTANCE" else decode_distance_sensor(m)
            except Unsupported as exc:
                self.unsupported += 1
                log.debug("sensor reading not fused: %s", exc)
                continue
            if b.source == "DISTANCE_SENSOR" and od_fresh:
                continue
            if self._place(b, out):
                self._log_points(out.last_origin if len(b) else None, out.last_hits)
        return out if out.count else None

    def apply(self, batch: Placed) -> None:
        """The grid work of one batch (the update and the rectangles): numpy over the grid, on
        any one thread at a time — the flight runs it in a worker thread so that the setpoint
        stream keeps its rate while a large batch is fused."""
        z = np.zeros((0, 2))
        self.grid.update(np.vstack(batch.origins) if batch.origins else z, np.vstack(batch.hits) if batch.hits else z,
                         np.vstack(batch.ends) if batch.ends else z, batch.t_s,
                         discs=np.vstack(batch.discs) if batch.discs else None, arcs=batch.arcs)
        self.grid.rects()

    def _place(self, b: Beams, out: Placed) -> bool:
        """Put the beams into ``out`` in the local frame; False when the pose at the reading's
        time is not known. Narrow beams are rays (a hit point, a clearing ray); a beam wider than
        ``spread_deg`` (a DISTANCE_SENSOR sector: the minimum over its arc) is a free disc sector
        up to ``clear_stop_m`` short of its range and, when it hit, an arc of candidate hit
        points at its range (companion/sensing/occupancy.py)."""
        if out.pose_t_s == b.t_s:  # the sectors of one scan share its stamp: one lookup
            pose = out.pose
        else:
            pose = self.pose.at(b.t_s)
            if pose is None and not self.pose.covers(b.t_s):
                pose = self.pose.at(self.pose.newest_s)  # a stamp on another clock: the newest pose
            out.pose_t_s, out.pose = b.t_s, pose
        if pose is None:
            self.unplaced += 1
            return False
        self.fused += 1
        out.count += 1
        north, east, yaw = pose
        origin = np.array([north, east])
        ang = b.angles_rad + (yaw if b.body else 0.0)
        # beyond max_range_m a beam only clears up to it: its hit is far from anything the planner
        # looks at, and a 45° arc at ArduPilot SITL's 200 m would be 150 m wide
        r = np.minimum(b.ranges_m, self.cfg.max_range_m)
        hit = b.hit & (b.ranges_m <= self.cfg.max_range_m)
        wide = b.widths_rad > math.radians(self.cfg.spread_deg)
        narrow = ~wide
        u = np.column_stack([np.cos(ang[narrow]), np.sin(ang[narrow])])
        rn = r[narrow]
        stop = np.maximum(rn - self.cfg.clear_stop_m, 0.0)
        out.origins.append(np.repeat(origin[None], len(rn), axis=0))
        out.ends.append(origin + u * stop[:, None])
        hit_n = hit[narrow]
        hits = [origin + u[hit_n] * rn[hit_n, None]]
        for k in np.flatnonzero(wide):
            half = b.widths_rad[k] / 2
            out.discs.append(np.array([[north, east, ang[k], half, max(r[k] - self.cfg.clear_stop_m, 0.0)]]))
            if hit[k]:
                n = max(2, int(math.ceil(r[k] * b.widths_rad[k] / (self.cfg.cell_m / 2))) + 1)
                a = ang[k] + np.linspace(-half, half, n)
                arc = origin + r[k] * np.column_stack([np.cos(a), np.sin(a)])
                out.arcs.append(arc)
                hits.append(arc)
        out.hits.append(hits[0])
        out.last_hits, out.last_origin = np.vstack(hits), origin
        return True

    def _log_points(self, origin, hits: np.ndarray) -> None:
        self._n_msgs += 1
        if self.flog is None or origin is None or self._n_msgs % self.cfg.log_every:
            return
        room = self.cfg.log_max_points - self._logged_points
        if room <= 0 or not len(hits):
            return
        pts = np.round(hits[:room], 2)
        self._logged_points += len(pts)
        self.flog.write("sensed", origin_ne=np.round(origin, 2), points=pts)

    def sync(self, world: World, now_s: float) -> bool:
        """Bring ``world``'s sensor obstacles in step with the grid's rectangles (on the thread
        that owns the world); True if the world changed."""
        rects = self.grid.rects()
        want: dict[str, CellRect] = {r.id: r for r in rects}
        changed = False
        for oid in [k for k in self._current if k not in want]:
            world.remove(oid)
            del self._current[oid]
            changed = True
        for oid, cr in want.items():
            if self._current.get(oid) == cr.rect and world.get(oid) is not None:
                continue
            world.upsert(Obstacle(oid, Shape.rect(*cr.rect), source="sensor", stamp_s=now_s))
            self._current[oid] = cr.rect
            changed = True
        if changed:
            self.discovered = components(rects)
            if self.flog is not None:
                self.flog.write("sensed", obstacles=[list(cr.rect) for cr in rects], groups=self.discovered,
                                readings=self.readings, t_vehicle_s=now_s)
        return changed

    @property
    def obstacles(self) -> tuple[tuple[float, float, float, float], ...]:
        """The raw rectangles now in the world (xmin, ymin, xmax, ymax)."""
        return tuple(self._current[k] for k in sorted(self._current))
