"""The JSON flight log: latitude/longitude at full precision, metres to (better than) a millimetre,
and a log that never destroys an existing file (issues 9 and 10)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.errors import BeelineError
from companion.flight.flightlog import FlightLog, LogExistsError, LogFileError, check_log_path, is_geodetic, read_log


def test_latitude_and_longitude_are_logged_at_full_precision(tmp_path):
    path = tmp_path / "f.jsonl"
    origin = [-33.865143212345, 151.209900987654, 58.123456]
    home = (47.397742123456, 8.545594765432, 488.01)
    with FlightLog(path) as flog:
        flog.write("start", origin=origin, zones=[], margin_m=2.0)
        flog.write("event", event="origin", origin=origin, home=home, ekf_origin=np.array(origin),
                   fix={"lat_deg": 12.3456789012, "lon_deg": -0.000000123, "alt_m": 1.23456789})
        flog.write("cycle", pos_ne=np.array([12.3456789, -7.0004999]), target_ne=[1.23449, 2.0], plan_s=0.000123456)
    start, ev, cyc = read_log(path)
    assert start["origin"] == origin  # exact: every digit of the float kept
    assert ev["home"] == list(home) and ev["ekf_origin"] == origin
    assert ev["fix"]["lat_deg"] == 12.3456789012 and ev["fix"]["lon_deg"] == -0.000000123
    assert abs(ev["fix"]["alt_m"] - 1.23456789) < 1e-3  # metres: to the millimetre (0.1 mm)
    for got, want in zip(cyc["pos_ne"], [12.3456789, -7.0004999]):
        assert abs(got - want) <= 5e-5
    assert cyc["pos_ne"] != [12.3456789, -7.0004999]  # metres are still rounded: the log stays small
    assert abs(cyc["plan_s"] - 0.000123456) < 1e-4


def test_before_the_fix_lat_lon_were_rounded_to_4_decimals_about_4_m(tmp_path):
    path = tmp_path / "f.jsonl"
    with FlightLog(path) as flog:
        flog.write("event", origin=[47.3977421, 8.5455947, 488.0])
    (rec,) = read_log(path)
    lat, lon = rec["origin"][:2]
    assert abs(lat - 47.3977421) < 1e-9 and abs(lon - 8.5455947) < 1e-9  # was 47.3977, 8.5456


@pytest.mark.parametrize("key, geodetic", [
    ("origin", True), ("home", True), ("lat", True), ("lon_deg", True), ("goal_ll", True), ("lat_e7", True),
    ("pos_ne", False), ("alt_m", False), ("along_track_m", False), ("longest_gap_s", False), ("roll_deg", False),
])
def test_which_fields_are_geodetic(key, geodetic):
    assert is_geodetic(key) is geodetic


def test_non_finite_numbers_become_null_and_numpy_types_plain(tmp_path):
    path = tmp_path / "f.jsonl"
    with FlightLog(path) as flog:
        flog.write("event", a=float("nan"), b=np.float32(1.5), c=np.int64(3), d=np.bool_(True), origin=[np.inf, 1.0])
    (rec,) = read_log(path)
    assert rec["a"] is None and rec["b"] == 1.5 and rec["c"] == 3 and rec["d"] is True and rec["origin"] == [None, 1.0]


def test_an_existing_log_is_never_overwritten(tmp_path):
    path = tmp_path / "old.jsonl"
    path.write_text('{"kind": "start", "precious": true}\n')
    with pytest.raises(LogExistsError, match="--overwrite-log") as info:
        FlightLog(path)
    assert isinstance(info.value, BeelineError) and info.value.exit_code == 2
    assert path.read_text() == '{"kind": "start", "precious": true}\n'
    with pytest.raises(LogExistsError):
        check_log_path(path)
    check_log_path(path, overwrite=True)  # asked for: allowed
    with FlightLog(path, overwrite=True) as flog:
        flog.write("start", origin=[1.0, 2.0, 3.0])
    assert [r["kind"] for r in read_log(path)] == ["start"]


def test_a_log_in_a_missing_directory_is_a_one_line_error_and_creates_nothing(tmp_path):
    path = tmp_path / "missing" / "f.jsonl"
    with pytest.raises(LogFileError, match="--log"):
        FlightLog(path)
    with pytest.raises(BeelineError, match="does not exist"):
        check_log_path(path)
    assert not (tmp_path / "missing").exists()


def test_without_a_path_records_stay_in_memory(tmp_path):
    flog = FlightLog(None)
    flog.write("event", origin=[1.123456789, 2.0, 0.0])
    assert flog.records[0]["origin"][0] == 1.123456789
    assert json.loads(json.dumps(flog.records[0]))["kind"] == "event"
    flog.close()
