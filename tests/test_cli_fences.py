"""`beeline fences convert | upload | download` through the command line (issue 15, item 3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from companion.app.cli import app
from companion.geo.formats import load_fences, load_mission
from companion.geo.obstacles import ObstacleSet

ROOT = Path(__file__).resolve().parents[1]
MAP1 = str(ROOT / "geofences" / "map1.json")
MAP2 = str(ROOT / "geofences" / "map2.json")
EXAMPLE = str(ROOT / "geofences" / "example.plan")
runner = CliRunner()


def _same_zones(a, b, seed: int = 0) -> None:
    """Every zone of ``a`` equals one of ``b`` (degE7 rounding ~1 cm aside), checked on points."""
    b = b.with_frame(a.frame)
    oa, ob = ObstacleSet.from_fences(a), ObstacleSet.from_fences(b)
    assert oa.count == ob.count and len(a.zones) == len(b.zones)
    x0, y0, x1, y1 = a.extent(5)
    pts = np.random.default_rng(seed).uniform([x0, y0], [x1, y1], size=(3000, 2))
    assert np.mean(oa.point_violations(pts) != ob.point_violations(pts)) < 0.002


def _local_scenario(tmp_path: Path) -> Path:
    d = json.loads(Path(MAP1).read_text())
    d.pop("origin")
    d["waypoints"] = [[20.0, 20.0], [50.0, 80.0]]
    p = tmp_path / "local.json"
    p.write_text(json.dumps(d))
    return p


def test_convert_keeps_waypoints_in_wpl_and_says_where(tmp_path):
    out = tmp_path / "c.waypoints"
    r = runner.invoke(app, ["fences", "convert", EXAMPLE, str(out)])
    assert r.exit_code == 0, r.output
    side = tmp_path / "c.mission.waypoints"
    assert f"wrote {out}" in r.stdout and f"wrote {side}" in r.stdout
    src = load_mission(EXAMPLE)
    mission = load_mission(side)
    assert np.allclose(mission.waypoints_ne, src.waypoints_ne, atol=0.01)
    assert mission.altitudes_m == pytest.approx(src.altitudes_m)
    _same_zones(load_fences(EXAMPLE), load_fences(out))


def test_convert_to_plan_keeps_altitudes_and_names_each_drop(tmp_path):
    src = tmp_path / "amsl.waypoints"  # an AMSL-frame mission (frame 0) from home at 488 m, plus relative rows
    src.write_text("QGC WPL 110\n"
                   "0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\t488\t1\n"
                   "1\t0\t0\t16\t0\t0\t0\t0\t47.3979\t8.5458\t513\t1\n"
                   "2\t0\t3\t16\t0\t0\t0\t0\t47.3981\t8.5460\t40\t1\n")
    out = tmp_path / "m.geojson"
    r = runner.invoke(app, ["fences", "convert", str(src), str(out)])
    assert r.exit_code == 0, r.output
    assert load_mission(out).altitudes_m == pytest.approx((25.0, 40.0))
    plan = tmp_path / "m.plan"
    r = runner.invoke(app, ["fences", "convert", MAP1, str(plan)])
    assert r.exit_code == 0, r.output
    drops = [ln for ln in r.stderr.splitlines() if ln.startswith("dropped:")]
    assert len(drops) == 2 and "start" in drops[0] and "goal" in drops[1]
    back = load_fences(plan)
    assert len(back.inclusions) == 1  # the map's bounds: the operating area as the inclusion fence
    assert len(back.exclusions) == len(load_fences(MAP1).exclusions)


def test_convert_origin_places_a_local_scenario(tmp_path):
    local = _local_scenario(tmp_path)
    out = tmp_path / "l.plan"
    r = runner.invoke(app, ["fences", "convert", str(local), str(out)])
    assert r.exit_code == 2 and "--origin" in r.stderr and not out.exists()
    r = runner.invoke(app, ["fences", "convert", str(local), str(out), "--origin", "47.1,8.2,400"])
    assert r.exit_code == 0, r.output
    back = load_mission(out)
    assert (back.frame.lat_deg, back.frame.lon_deg, back.frame.alt_m) == (47.1, 8.2, 400.0)
    assert np.allclose(back.waypoints_ne, [[20, 20], [50, 80]], atol=0.01)
    assert "no altitude" in r.stderr


@pytest.mark.parametrize("origin", ["47.1", "47,8,x", "95,8", "nan,8"])
def test_convert_bad_origin_exit_2_one_line(tmp_path, origin):
    out = tmp_path / "never.plan"
    r = runner.invoke(app, ["fences", "convert", MAP1, str(out), "--origin", origin])
    assert r.exit_code == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--origin" in lines[0] and not out.exists()


def test_upload_then_download_round_trips_map2(tmp_path):
    from sim import MockVehicle, VehicleConfig

    fs = load_fences(MAP2)
    lat, lon = fs.frame.to_geodetic(np.asarray(fs.start_ne, dtype=float)[None])
    home = (float(np.ravel(lat)[0]), float(np.ravel(lon)[0]), fs.frame.alt_m, 0.0)
    out = tmp_path / "down.geojson"
    with MockVehicle(VehicleConfig(home=home, speedup=10.0, listen=("127.0.0.1", 0), fence_capacity=200)).run_in_thread() as v:
        url = f"udpout:127.0.0.1:{v.listen_address[1]}"
        r = runner.invoke(app, ["fences", "upload", MAP2, "--connect", url, "--ready-timeout", "15"])
        assert r.exit_code == 0, r.output
        assert "uploaded" in r.stdout
        r = runner.invoke(app, ["fences", "download", str(out), "--connect", url, "--ready-timeout", "15"])
        assert r.exit_code == 0, r.output
    down = load_fences(out)
    _same_zones(fs, down)


def test_download_bad_output_exit_2_before_connecting(tmp_path):
    r = runner.invoke(app, ["fences", "download", str(tmp_path / "x.docx"), "--connect", "udpout:127.0.0.1:9"])
    assert r.exit_code == 2 and len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1


def test_no_vehicle_is_one_line_and_no_file(tmp_path):
    out = tmp_path / "never.geojson"
    r = runner.invoke(app, ["fences", "download", str(out), "--connect", "udpout:127.0.0.1:9", "--ready-timeout", "1"])
    assert r.exit_code not in (0, 2)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "heartbeat" in lines[0] and not out.exists()


def test_upload_fits_the_zones_to_a_small_vehicle(tmp_path):
    from sim import MockVehicle, VehicleConfig

    fs = load_fences(MAP2)  # 13 zones, 52 fence items
    lat, lon = fs.frame.to_geodetic(np.asarray(fs.start_ne, dtype=float)[None])
    home = (float(np.ravel(lat)[0]), float(np.ravel(lon)[0]), fs.frame.alt_m, 0.0)
    with MockVehicle(VehicleConfig(home=home, speedup=10.0, listen=("127.0.0.1", 0), fence_capacity=30)).run_in_thread() as v:
        url = f"udpout:127.0.0.1:{v.listen_address[1]}"
        r = runner.invoke(app, ["fences", "upload", MAP2, "--connect", url, "--ready-timeout", "15"])
    assert r.exit_code == 0, r.output
    assert "of 13 zones uploaded" in r.stdout and "of 30 items" in r.stdout


def test_upload_to_a_vehicle_with_less_fence_storage_is_fitted_into_its_bytes(tmp_path):
    """Map #2 is 52 items, 446 B. A 400 B store says "Only 50 items are supported" (its size / 8):
    the fit takes 50 items, 400 B from that. A store that takes 70 items but only 400 B refuses
    after the last item ("Fence exceeds storage size"): unfittable without its size, fitted
    into it with --fence-storage 400."""
    from sim import MockVehicle, VehicleConfig

    fs = load_fences(MAP2)
    lat, lon = fs.frame.to_geodetic(np.asarray(fs.start_ne, dtype=float)[None])
    home = (float(np.ravel(lat)[0]), float(np.ravel(lon)[0]), fs.frame.alt_m, 0.0)
    upload = ["fences", "upload", MAP2, "--ready-timeout", "15", "--connect"]
    with MockVehicle(VehicleConfig(home=home, speedup=10.0, listen=("127.0.0.1", 0), fence_storage_b=400)).run_in_thread() as v:
        r = runner.invoke(app, upload + [f"udpout:127.0.0.1:{v.listen_address[1]}"])
    assert r.exit_code == 0, r.output
    assert "of 50 items" in r.stdout and "B of ArduCopter's 400 B fence storage" in r.stdout
    assert "(the vehicle refused 52 items, 446 B)" in r.stdout
    with MockVehicle(VehicleConfig(home=home, speedup=10.0, listen=("127.0.0.1", 0), fence_storage_b=400,
                                   fence_capacity=70)).run_in_thread() as v:
        url = f"udpout:127.0.0.1:{v.listen_address[1]}"
        r = runner.invoke(app, upload + [url])
        assert r.exit_code == 10, r.output
        assert "MAV_MISSION_ERROR" in r.stderr and "Fence exceeds storage size" in r.stderr and "446 B" in r.stderr
        r = runner.invoke(app, upload + [url, "--fence-storage", "400"])
    assert r.exit_code == 0, r.output
    assert "B of ArduCopter's 400 B fence storage" in r.stdout


def test_a_bad_fence_storage_is_one_line_exit_2():
    r = runner.invoke(app, ["fences", "upload", MAP2, "--connect", "udpout:127.0.0.1:9", "--fence-storage", "3"])
    assert r.exit_code == 2 and [ln for ln in r.stderr.splitlines() if ln.strip()] == [
        "error: --fence-storage must be 5..65535 bytes, got 3"], r.stderr
