"""ArduPilot's 45° DISTANCE_SENSOR sectors fused as what they are (issue 23 item 8): the minimum
over the sector — free up to the reading, the nearest hit somewhere on the arc. Against shapely:
conservative (every true nearest hit covered), a gap once seen through never closed again, a
phantom part of an arc cleared when a later sector sees the place free."""

from __future__ import annotations

import asyncio
import math
import threading

import numpy as np
import shapely

from companion.geo.obstacles import ObstacleSet
from companion.sensing import SensorConfig, SensorFeed
from companion.world import World
from tests.sensing.scenes import cast, distance_sensors, union

CFG = SensorConfig()
# two boxes with a 5 m gap between them (east -2.5 .. 2.5), north 10-13 m
LEFT, RIGHT = (10.0, -12.0, 13.0, -2.5), (10.0, 2.5, 13.0, 12.0)
GAP_CORE = shapely.box(10.0, -1.0, 13.0, 1.0)  # the middle of the gap, 1 m from either side


def _world() -> World:
    return World(ObstacleSet(margin_m=2.0))


def _read(feed: SensorFeed, geom, pose, t: float) -> None:
    n, e, yaw = pose
    feed.pose.add_position(t, n, e)
    feed.pose.add_yaw(t, yaw)
    for m in distance_sensors(geom, (n, e), yaw, t_s=t):
        feed.on_message(m, t)


def _fused(world: World):
    return shapely.union_all([shapely.box(*o.shape.data) for o in world.dynamic])


def _nearest_hits(geom, pose) -> list[shapely.Point]:
    n, e, yaw = pose
    out = []
    for s in range(8):
        a = yaw + math.radians(45 * s) + np.radians(np.linspace(-22.5, 22.5, 91))
        d = cast(geom, (n, e), a, 12.0)
        if np.isfinite(d).any():
            k = int(np.argmin(d))
            out.append(shapely.Point(n + d[k] * math.cos(a[k]), e + d[k] * math.sin(a[k])))
    return out


def test_a_far_sector_closes_the_gap_then_a_near_one_opens_it_for_good():
    geom = union([LEFT, RIGHT])
    feed, world = SensorFeed(CFG), _world()
    approach = [(float(n), 0.0, 0.0) for n in np.arange(0.0, 8.01, 0.5)]  # up the gap's axis to 2 m short
    t = 0.0
    closed_at = None
    for pose in approach:
        _read(feed, geom, pose, t)
        feed.fuse(world, t)
        fused = _fused(world)
        if closed_at is None and fused.intersects(GAP_CORE):
            closed_at = pose[0]
        for p in _nearest_hits(geom, pose):  # conservative: every true nearest hit is covered
            assert fused.buffer(0.03).covers(p)
        t += 0.1
    # from afar the forward sector's minimum is a corner of the gap: its arc spans the gap
    assert closed_at is not None and closed_at < 4.0
    # near, the forward sector sees through the gap: its free disc reopened it ...
    assert not _fused(world).intersects(GAP_CORE)
    # ... and it stays open while the side sectors, whose arcs reach over it, keep reading the corners
    for k in range(20):
        pose = (8.0, 0.4 * math.sin(k), 0.3 * math.cos(k))  # hovering at the mouth, swaying and turning
        _read(feed, geom, pose, t)
        feed.fuse(world, t)
        assert not _fused(world).intersects(GAP_CORE)
        t += 0.1
    assert _fused(world).buffer(0.03).covers(shapely.Point(10.0, 2.5))
    assert _fused(world).buffer(0.03).covers(shapely.Point(10.0, -2.5))


def test_a_sector_that_sees_nothing_frees_its_disc_only():
    geom = union([(6.0, -1.0, 7.0, 1.0)])
    feed, world = SensorFeed(CFG), _world()
    _read(feed, geom, (0.0, 0.0, 0.0), 0.0)
    feed.fuse(world, 0.0)
    assert _fused(world).buffer(0.03).covers(shapely.Point(6.0, 0.0))
    # the box goes (a gate opens): the next readings see nothing, and the box is dropped
    _read(feed, union([(40.0, 40.0, 41.0, 41.0)]), (0.0, 0.0, 0.0), 0.1)
    feed.fuse(world, 0.1)
    assert not world.dynamic


def test_take_apply_sync_in_a_worker_thread_is_fuse():
    geom = union([LEFT, RIGHT])
    poses = [(float(n), 0.2 * n, 0.1 * n) for n in np.arange(0.0, 8.0, 0.5)]
    a, fa = _world(), SensorFeed(CFG)
    b, fb = _world(), SensorFeed(CFG)
    threads = set()

    async def fly_b() -> None:
        def apply(batch) -> None:
            threads.add(threading.get_ident())
            fb.apply(batch)

        for k, pose in enumerate(poses):
            _read(fb, geom, pose, 0.1 * k)
            batch = fb.take(0.1 * k)
            assert batch is not None and batch.count == 8
            await asyncio.to_thread(apply, batch)
            fb.sync(b, 0.1 * k)

    for k, pose in enumerate(poses):
        _read(fa, geom, pose, 0.1 * k)
        fa.fuse(a, 0.1 * k)
    asyncio.run(fly_b())
    assert threading.get_ident() not in threads
    assert sorted(o.shape.data.tolist() for o in a.dynamic) == sorted(o.shape.data.tolist() for o in b.dynamic)
    assert a.dynamic


def _sitl_sector(orientation: int, cm: int, t_s: float):
    """ArduPilot SITL's proximity sector: min 0, max 200 m (AP_Proximity_SITL)."""
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from tests.sensing.scenes import _roundtrip

    return _roundtrip(mav2.MAVLink_distance_sensor_message(int(t_s * 1e3), 0, 20000, cm, mav2.MAV_DISTANCE_SENSOR_LASER,
                                                           10 + orientation, orientation, 0))


def test_a_far_reading_clears_to_the_range_limit_and_places_nothing():
    # ArduPilot SITL reports up to 200 m: a 45° arc at 150 m would be 115 m wide, and the grid
    # would grow to hold it; beyond max_range_m the sector only clears
    feed, world = SensorFeed(CFG), _world()
    for k in range(10):
        t = 0.1 * k
        feed.pose.add_position(t, 0.0, 0.0)
        feed.pose.add_yaw(t, 0.0)
        feed.on_message(_sitl_sector(0, 15000, t), t)       # forward: something 150 m away
        feed.on_message(_sitl_sector(2, 800, t), t)         # east: 8 m
        for o in (1, 3, 4, 5, 6, 7):
            feed.on_message(_sitl_sector(o, 20000, t), t)   # nothing within 200 m
        feed.fuse(world, t)
    fused = _fused(world)
    assert fused.buffer(0.03).covers(shapely.Point(0.0, 8.0))          # the near one is there
    assert fused.bounds[2] < CFG.max_range_m and fused.bounds[3] < CFG.max_range_m
    from companion.sensing.occupancy import GROW_CELLS

    side = 2 * (CFG.max_range_m + GROW_CELLS * CFG.cell_m) + 2 * CFG.cell_m  # the range, and the grid's growth step
    h, w = feed.grid.shape
    assert h * CFG.cell_m <= side and w * CFG.cell_m <= side
