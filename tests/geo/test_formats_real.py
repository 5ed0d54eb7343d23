"""Real mission and fence files from other projects (../shared/real_files, see its SOURCES.md):
each loads with the expected zones and waypoints, or is rejected with a clear message."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from companion.errors import FenceFileError
from companion.geo.formats import load_fences, load_mission, save_fences

REAL = Path(os.environ.get("BEELINE_REAL_FILES", Path(__file__).resolve().parents[2].parent / "shared" / "real_files"))

# file -> (load_fences expectation, load_mission expectation)
# a dict {"inc": polygons, "exc": polygons, "circ": circles, "wps": waypoints} or an error substring
OK = dict
EXPECT: dict[str, tuple[object, object]] = {
    "plan/air_router__Pennovation_Xu_2022_07_04_Yaw.plan": (OK(inc=1, exc=3, wps=53), OK(inc=1, exc=3, wps=53)),
    "plan/air_router__Pennovation_Ian_2023.plan": (OK(inc=1, exc=4, wps=29), OK(inc=1, exc=4, wps=29)),
    "plan/semantics_manager__quad.plan": (OK(inc=1, exc=9, wps=31), OK(inc=1, exc=9, wps=31)),
    # TAKEOFF at the planned home is "take off here"; IMAGE_START_CAPTURE and RTL carry no position
    "plan/MAVSDK__qgroundcontrol_sample.plan": (OK(wps=3), OK(wps=3)),
    "plan/MAVSDK__qgroundcontrol_sample_with_survey.plan": ("ComplexItem(s) (survey) skipped", "ComplexItem(s) (survey) skipped"),
    "plan/Icarus-DroneOptimiser__LacFrancois.plan": (OK(wps=7), OK(wps=7)),
    "plan/dataStore2__1727.plan": ("only 6 rally point(s)", "no positional mission items"),
    "plan/dataStore2__1727592-PLAN-TEST.plan": ("line 31 column 17: malformed QGC plan JSON", "malformed QGC plan JSON"),
    # WPL missions: row 0 NAV_WAYPOINT in frame 0 is ArduPilot's home, not a waypoint
    "waypoints/MAVSDK__mission_planner_sample.txt": ("no fence items", OK(wps=3)),
    "waypoints/dronekit-python__mpmission.txt": ("no fence items", OK(wps=6)),
    "waypoints/bvlos-full__mission-11-for-20251003-Condor-Creek--brindabella-road.txt": ("no fence items", OK(wps=57)),
    "waypoints/uas_lol__mission11.waypoints": ("no fence items", OK(wps=52)),
    "waypoints/dataStore2__17275928742.waypoints": ("no fence items", OK(wps=6)),
    "waypoints/dataStore2__1213-PENDLE.waypoints": ("no fence items", OK(wps=3)),
    "waypoints/anafi-ai-survival-kit__flightplan.mavlink": ("no fence items", OK(wps=3)),
    "wpl_fence/bvlos-full__fence.txt": (OK(inc=1, verts=[26]), "it holds fence items"),
    "wpl_fence/PSUUAS-monorepo-2025__fence-items.txt": (OK(inc=1, verts=[12]), "it holds fence items"),
    "wpl_fence/PSUUAS-monorepo-2025__fence.txt": ("no fence items (commands 5001–5004)", OK(wps=5)),
    # rejected, not repaired: the vehicle would refuse a polygon whose count does not match
    "wpl_fence/fence_test__mission.waypoints": ("row 1 (line 3): polygon declares 5 vertices", "declares 5 vertices"),
    "legacy_fence/ardupilot__Dalby-OBC2016-fence.txt": (OK(inc=1, verts=[16]), "fence, not a mission"),
    "legacy_fence/ardupilot__CMAC-fence.txt": (OK(inc=1, verts=[4]), "fence, not a mission"),
    "legacy_fence/ardupilot__copter-avoidance-fence.txt": (OK(inc=1, verts=[3]), "fence, not a mission"),
    "legacy_fence/SUAS_24__boundary.poly": (OK(inc=1, verts=[4]), "fence, not a mission"),
    "legacy_fence/ardupilot__rover-test-rally.txt": ("rally-point file", "rally-point file"),
    "geojson/dc-maps__no-fly-zones.geojson": (OK(exc=2), "no waypoints"),
    "geojson/PizzaDronz__no-fly-zones.geojson": (OK(exc=4), "no waypoints"),
}

pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason=f"real files folder {REAL} not present")


def _check(load, rel: str, expected: object) -> None:
    path = REAL / rel
    if isinstance(expected, str):
        with pytest.raises(FenceFileError) as ei:
            load(path)
        assert expected in str(ei.value) and str(ei.value).startswith(str(path))
        return
    fs = load(path)
    polys = [z for z in fs.zones if z.kind == "polygon"]
    assert sum(z.role == "inclusion" for z in polys) == expected.get("inc", 0)
    assert sum(z.role == "exclusion" for z in polys) == expected.get("exc", 0)
    assert sum(z.kind == "circle" for z in fs.zones) == expected.get("circ", 0)
    assert len(fs.waypoints_ne) == expected.get("wps", 0)
    assert len(fs.altitudes_m) in (0, len(fs.waypoints_ne))
    if "verts" in expected:
        assert [len(z.vertices_ne) for z in polys] == expected["verts"]
    assert fs.frame is not None
    for z in fs.zones:
        assert z.problem() is None


@pytest.mark.parametrize("rel", sorted(EXPECT))
def test_real_file_as_fence(rel):
    _check(load_fences, rel, EXPECT[rel][0])


@pytest.mark.parametrize("rel", sorted(EXPECT))
def test_real_file_as_mission(rel):
    _check(load_mission, rel, EXPECT[rel][1])


def test_every_real_file_is_covered():
    found = {str(p.relative_to(REAL)) for p in REAL.glob("*/*") if p.is_file()}
    assert found == set(EXPECT), found ^ set(EXPECT)


@pytest.mark.parametrize("rel", [r for r, (f, _) in sorted(EXPECT.items()) if isinstance(f, dict) and (f.get("inc") or f.get("exc"))])
@pytest.mark.parametrize("ext", [".geojson", ".plan", ".waypoints"])
def test_real_fences_survive_our_writers(tmp_path, rel, ext):
    fs = load_fences(REAL / rel)
    out = tmp_path / f"copy{ext}"
    save_fences(fs, out)
    back = load_fences(out, origin=fs.frame)
    assert len(back.zones) == len(fs.zones)
    for a, b in zip(sorted(fs.zones, key=lambda z: z.bbox()), sorted(back.zones, key=lambda z: z.bbox())):
        assert a.role == b.role and len(a.vertices_ne) == len(b.vertices_ne)
        assert np.allclose(a.bbox(), b.bbox(), atol=0.01)
