"""Fitting fences into an autopilot's fence storage (companion.geo.fence_fit): items on PX4,
bytes and items on ArduCopter; never shrink a zone, never cover the route, leave out the
farthest zones first and say so."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.errors import ConfigError
from companion.geo.fence_fit import FenceFitError, FitConfig, fit_fences, item_count, storage_bytes
from companion.geo.fence_storage import ARDUCOPTER_SITL, PX4_FENCE, FenceCapacity
from companion.geo.fences import FenceSet, Zone, circle_zone, rect_zone
from companion.geo.formats import fence_items, load_fences
from companion.geo.obstacles import ObstacleSet
from companion.planning.visibility import GoalGraph

MAPS = Path(__file__).resolve().parents[2] / "geofences"
TOL_M = 1e-4


def planned_route(fences: FenceSet, margin_m: float = 2.0) -> np.ndarray:
    """The shortest start → goal path (K, 2) around the zones inflated by ``margin_m``."""
    obs = ObstacleSet.from_fences(fences, margin_m=margin_m)
    return GoalGraph.build(obs, fences.goal_ne, fences.bounds).path_to_goal(fences.start_ne)


def union_of(zones, role: str = "exclusion"):
    return shapely.unary_union([z.to_shapely() for z in zones if z.role == role])


def assert_sound(result, original: FenceSet, capacity: FenceCapacity, route: np.ndarray) -> None:
    """Within ``capacity``'s items (and bytes, end marker included); the report counts what is
    uploaded; every uploaded polygon simple with >= 3 vertices; every original zone not reported
    as left out lies inside the uploaded zones of its role; the route enters no uploaded
    exclusion zone."""
    up = result.fences
    assert item_count(up.zones) <= capacity.items
    if capacity.storage_b is not None:
        assert storage_bytes(up.zones) + 1 <= capacity.storage_b
    assert (result.report.items_after, result.report.bytes_after) == (item_count(up.zones), storage_bytes(up.zones))
    if up.frame is not None:
        assert len(fence_items(up)) == item_count(up.zones)
    for z in up.zones:
        assert z.problem() is None, z.problem()
        if z.kind == "polygon":
            assert len(z.vertices_ne) >= 3
    left = set(result.report.left_out)
    excl, incl = union_of(up.zones).buffer(TOL_M), union_of(up.zones, "inclusion")
    for z in original.zones:
        if z.name in left:
            continue
        held = excl if z.role == "exclusion" else incl.buffer(TOL_M)
        assert held.covers(z.to_shapely()), f"{z.name} is not inside the uploaded zones"
    line = shapely.LineString(route)
    assert not union_of(up.zones).intersects(line)
    # the planner's view holds every original zone
    assert union_of(result.planner_fences.zones).buffer(TOL_M).covers(union_of(original.zones))


def test_storage_bytes_is_ardupilots_formula():
    square, tri = rect_zone(0, 0, 10, 10), Zone("exclusion", "polygon", [[0, 0], [5, 0], [0, 5]])
    assert storage_bytes([]) == 4
    assert storage_bytes([square]) == 4 + 2 + 8 * 4
    assert storage_bytes([square, tri, circle_zone(0, 0, 5)]) == 4 + 34 + 26 + 13
    # 16 four-vertex polygons fit SITL copter's 560 B (548 B, end marker 549), 17 do not
    assert storage_bytes([square] * 16) == 548 and ARDUCOPTER_SITL.fits_zones([square] * 16)
    assert not ARDUCOPTER_SITL.fits_zones([square] * 17)
    # 70 items fit the item limit but never the bytes: 70 vertices alone are 560 B
    assert ARDUCOPTER_SITL.fits(70, 555) and not ARDUCOPTER_SITL.fits(70, 560) and not ARDUCOPTER_SITL.fits(71, 100)
    assert FenceCapacity.of_storage(672) == FenceCapacity(84, 672, "ArduCopter")


def test_map1_item_fit_overflows_arducopter_storage():
    """The refusal seen on ArduCopter 4.7 SITL: fitting map #1 into 70 items alone gives a set
    ArduCopter's 560 B store does not take."""
    fences = load_fences(MAPS / "map1.geojson")
    res = fit_fences(fences, FenceCapacity(70), planned_route(fences))
    assert res.report.items_after <= 70 and storage_bytes(res.fences.zones) > 560


@pytest.mark.parametrize("cap", [ARDUCOPTER_SITL, PX4_FENCE], ids=["arducopter", "px4"])
def test_map1_fits_arducopter_and_px4_with_every_zone_held(cap):
    fences = load_fences(MAPS / "map1.geojson")
    assert item_count(fences.zones) == 84 == len(fence_items(fences))
    assert storage_bytes(fences.zones) == 4 + 21 * 2 + 84 * 8
    route = planned_route(fences)
    res = fit_fences(fences, cap, route)
    assert_sound(res, fences, cap, route)
    assert len(fence_items(res.fences)) <= cap.items
    r = res.report
    assert r.complete and r.items_before == 84 and r.items_after <= cap.items
    assert r.bytes_before == 718 and r.bytes_after == storage_bytes(res.fences.zones)
    if cap.storage_b is not None:
        assert r.bytes_after <= 559
        assert f"{r.bytes_after} B of ArduCopter's 560 B fence storage" in r.summary()
    else:
        assert " B " not in r.summary()
    assert r.summary().startswith("21 of 21 zones uploaded") and "left out 0" in r.summary()
    assert len(r.merged) > 0
    # the operating area is kept exactly as it was
    assert [z for z in res.fences.zones if z.role == "inclusion"] == list(fences.inclusions)
    # the outward outlines keep the planner's clearance from the route
    assert union_of(res.fences.zones).distance(shapely.LineString(route)) >= 2.0 - 1e-6


def test_map2_fits_without_changing_anything_it_need_not():
    fences = load_fences(MAPS / "map2.geojson")
    route = planned_route(fences)
    res = fit_fences(fences, FenceCapacity(64), route)
    assert_sound(res, fences, FenceCapacity(64), route)
    assert res.report.complete and not res.report.simplified


def test_rectangles_sharing_an_edge_become_one_rectangle():
    fences = FenceSet(zones=(rect_zone(0, 0, 10, 10, name="a"), rect_zone(10, 0, 20, 10, name="b"),
                             rect_zone(50, 50, 60, 60, name="c")))
    route = np.array([[-20.0, -20.0], [-20.0, 80.0]])
    res = fit_fences(fences, FenceCapacity(8), route)
    assert_sound(res, fences, FenceCapacity(8), route)
    merged = [z for z in res.fences.zones if z.name == "a + b"]
    assert len(merged) == 1 and len(merged[0].vertices_ne) == 4
    assert shapely.equals(merged[0].to_shapely(), shapely.box(0, 0, 20, 10))
    assert res.report.merged == ("a", "b") and res.report.complete


def far_apart_row(n: int, gap_m: float = 40.0) -> FenceSet:
    """``n`` 10 m squares in a row along north, ``gap_m`` apart (more than FitConfig.max_gap_m)."""
    return FenceSet(zones=tuple(rect_zone(i * (10 + gap_m), 0, i * (10 + gap_m) + 10, 10, name=f"z{i}") for i in range(n)))


def test_capacity_leaves_out_the_zones_farthest_from_the_route_and_says_so():
    fences = far_apart_row(6)
    route = np.array([[-30.0, -30.0], [-30.0, 40.0]])  # beside z0, ever farther from z1..z5
    res = fit_fences(fences, FenceCapacity(14), route)  # 3 squares of 4 items fit
    assert_sound(res, fences, FenceCapacity(14), route)
    r = res.report
    assert r.left_out == ("z5", "z4", "z3") and list(r.left_out_distance_m) == sorted(r.left_out_distance_m, reverse=True)
    assert [z.name for z in res.fences.zones] == ["z0", "z1", "z2"]
    assert not r.complete
    assert r.summary().startswith("3 of 6 zones uploaded (12 of 14 items), merged 0, left out 3: z5 (")
    assert {z.name for z in res.planner_fences.zones} == {f"z{i}" for i in range(6)}


def test_an_outline_never_covers_the_route_between_two_zones():
    fences = FenceSet(zones=(rect_zone(0, 0, 10, 10, name="west"), rect_zone(0, 14, 10, 24, name="east")))
    route = np.array([[-20.0, 12.0], [30.0, 12.0]])  # flies between them, 2 m from each
    res = fit_fences(fences, FenceCapacity(4), route)
    assert_sound(res, fences, FenceCapacity(4), route)
    assert len(res.report.left_out) == 1  # merging into one box would swallow the route
    # with the route elsewhere the same pair becomes one box and nothing is left out
    res2 = fit_fences(fences, FenceCapacity(4), np.array([[-20.0, -20.0], [-20.0, 40.0]]))
    assert res2.report.complete and res2.report.merged == ("west", "east")
    assert shapely.equals(res2.fences.zones[0].to_shapely(), shapely.box(0, 0, 10, 24))


def ring_of_walls() -> FenceSet:
    """Four walls around a 20 x 20 m courtyard."""
    return FenceSet(zones=(rect_zone(0, 0, 30, 5, name="s"), rect_zone(0, 25, 30, 30, name="n"),
                           rect_zone(0, 5, 5, 25, name="w"), rect_zone(25, 5, 30, 25, name="e")))


def test_a_courtyard_the_route_uses_is_never_filled():
    fences = ring_of_walls()
    inside = np.array([[10.0, 10.0], [20.0, 20.0]])
    res = fit_fences(fences, FenceCapacity(16), inside)
    assert_sound(res, fences, FenceCapacity(16), inside)
    assert sorted(z.name for z in res.fences.zones) == ["e", "n", "s", "w"]
    tight = fit_fences(fences, FenceCapacity(12), inside)
    assert_sound(tight, fences, FenceCapacity(12), inside)
    assert len(tight.report.left_out) == 1


def test_a_courtyard_away_from_the_route_may_be_filled():
    fences = ring_of_walls()
    outside = np.array([[-20.0, -20.0], [-20.0, 60.0]])
    res = fit_fences(fences, FenceCapacity(4), outside)
    assert_sound(res, fences, FenceCapacity(4), outside)
    assert res.report.complete and len(res.fences.zones) == 1
    assert shapely.equals(res.fences.zones[0].to_shapely(), shapely.box(0, 0, 30, 30))


def test_circles_are_one_item_and_are_never_merged():
    fences = FenceSet(zones=(circle_zone(0, 0, 5, name="c0"), circle_zone(8, 0, 5, name="c1"),
                             rect_zone(100, 0, 110, 10, name="far")))
    route = np.array([[0.0, -20.0], [10.0, -20.0]])
    res = fit_fences(fences, FenceCapacity(2), route)
    assert sorted(z.name for z in res.fences.zones) == ["c0", "c1"] and res.report.left_out == ("far",)


def test_l_shapes_are_simplified_outward_only_away_from_the_route():
    notch = Zone("exclusion", "polygon", [[0, 0], [20, 0], [20, 20], [10, 20], [10, 10], [0, 10]], name="L")
    fences = FenceSet(zones=(notch,))
    far = np.array([[-30.0, 40.0], [40.0, 40.0]])
    res = fit_fences(fences, FenceCapacity(4), far)
    assert_sound(res, fences, FenceCapacity(4), far)
    assert res.report.simplified == ("L",) and len(res.fences.zones[0].vertices_ne) <= 4
    into_notch = np.array([[5.0, 25.0], [5.0, 15.0]])  # ends in the notch
    res2 = fit_fences(fences, FenceCapacity(4), into_notch)
    assert res2.report.left_out == ("L",) and not res2.fences.zones


@pytest.mark.parametrize("seed", range(4))
def test_random_fields_stay_sound(seed):
    rng = np.random.default_rng(seed)
    zones = []
    for i in range(18):
        x, y = rng.uniform(0, 120, 2)
        w, h = rng.uniform(3, 12, 2)
        zones.append(rect_zone(x, y, x + w, y + h, name=f"r{i}"))
    zones.append(circle_zone(*rng.uniform(0, 120, 2), rng.uniform(2, 6), name="c"))
    zones.append(rect_zone(-10, -10, 140, 140, role="inclusion", name="area"))
    fences = FenceSet(zones=tuple(zones))
    line = shapely.LineString([[-5, -5], [135, 135]])
    ex = union_of(zones)
    route = np.array([[-5.0, -5.0], [135.0, 135.0]]) if not ex.intersects(line) else np.array([[-5.0, 135.0], [-5.0, -5.0]])
    for cap in (FenceCapacity(60), FenceCapacity(40), FenceCapacity(20), FenceCapacity.of_storage(300),
                FenceCapacity(40, 200)):
        res = fit_fences(fences, cap, route, FitConfig(clearance_m=2.0, max_gap_m=20.0))
        assert_sound(res, fences, cap, route)
        assert res.report.uploaded_zones + len(res.report.left_out) == len(zones)


def test_impossible_and_bad_capacities_are_typed_errors():
    area = FenceSet(zones=(Zone("inclusion", "polygon", [[0, 0], [10, 0], [10, 10], [5, 15], [0, 10]], name="area"),))
    with pytest.raises(FenceFitError, match="inclusion"):
        fit_fences(area, FenceCapacity(4), np.zeros((1, 2)))
    with pytest.raises(FenceFitError, match="B of ArduCopter's 40 B fence storage"):
        fit_fences(area, FenceCapacity(10, 40, "ArduCopter"), np.zeros((1, 2)))  # 4 + 42 B
    for bad in ({"items": 0}, {"items": 10, "storage_b": 4}, {"items": 2.5}, {"items": True}):
        with pytest.raises(ConfigError):
            FenceCapacity(**bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        fit_fences(area, 10, np.zeros((1, 2)))  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        fit_fences(area, FenceCapacity(10), np.zeros((0, 2)))
    with pytest.raises(ConfigError):
        FitConfig(clearance_m=float("nan"))


@st.composite
def fields_and_budgets(draw):
    """A few rectangles, triangles and a circle beside a west-east route along north = -5 m,
    and an ArduCopter-style byte budget or a PX4-style item budget."""
    zones: list[Zone] = []
    for i in range(draw(st.integers(2, 9))):
        x, y = draw(st.floats(0, 80)), draw(st.floats(0, 80))
        w, h = draw(st.floats(2, 15)), draw(st.floats(2, 15))
        if draw(st.booleans()):
            zones.append(rect_zone(x, y, x + w, y + h, name=f"r{i}"))
        else:
            zones.append(Zone("exclusion", "polygon", [[x, y], [x + w, y], [x, y + h]], name=f"t{i}"))
    if draw(st.booleans()):
        zones.append(circle_zone(draw(st.floats(5, 80)), draw(st.floats(5, 80)), draw(st.floats(1, 4)), name="c"))
    fences = FenceSet(zones=tuple(zones))
    if draw(st.booleans()):
        cap = FenceCapacity.of_storage(draw(st.integers(20, storage_bytes(zones) + 8)))
    else:
        cap = FenceCapacity(draw(st.integers(1, item_count(zones) + 2)))
    return fences, cap


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fields_and_budgets())
def test_any_fit_stays_within_the_budget_and_holds_every_zone_it_keeps(case):
    fences, cap = case
    route = np.array([[-5.0, -10.0], [-5.0, 100.0]])
    res = fit_fences(fences, cap, route, FitConfig(clearance_m=2.0))
    assert_sound(res, fences, cap, route)
    assert res.report.uploaded_zones + len(res.report.left_out) == len(fences.zones)
