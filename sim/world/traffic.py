"""Simulated crewed traffic: aircraft on timed tracks, published as ADSB_VEHICLE (as ArduPilot and PX4
forward what an ADS-B receiver hears), and the vehicle's truth of how close it came to them.

A traffic file (JSON)::

    {"aircraft": [{"icao": "A1B2C3",            # hex string, or an int 0..0xFFFFFF
                   "callsign": "N123AB",        # optional, <= 8 printable ASCII characters
                   "track": [[t_s, lat_deg, lon_deg, alt_m_amsl], ...]}]}   # >= 2 points, t increasing

t is simulated seconds since the vehicle (or fleet) started — or, with ``"clock": "takeoff"``,
since the first vehicle that shares the traffic lifted off (nothing is present before):
a scenario whose aircraft must meet the vehicle on its route then does so however long the
companion took to start. An aircraft is present while
t0 <= t <= tN: position interpolated linearly between its points, heading, ground speed and climb
rate those of the current segment; outside its track it is not there. Bad input is a ValueError
naming the file and the key (``traffic.json: aircraft[1].track[0]: ...``).
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, NamedTuple

import numpy as np
import pymap3d

MAX_AIRCRAFT = 256
MAX_TRACK_POINTS = 100_000
MAX_TRAFFIC_FILE_BYTES = 16 * 1024 * 1024
MAX_CALLSIGN = 8
_AIRCRAFT_KEYS = frozenset({"icao", "callsign", "track"})
CLOCKS = ("boot", "takeoff")


class TrafficClock:
    """When the traffic's time 0 is, in a vehicle's simulated seconds: at boot (0.0), or at the
    first lift-off of any vehicle sharing the traffic (None until then). Thread-safe:
    the vehicles of a fleet may run on several threads."""

    def __init__(self, clock: str = "boot") -> None:
        self.clock = clock
        self._t0: float | None = 0.0 if clock == "boot" else None
        self._lock = threading.Lock()

    def took_off(self, t_s: float) -> None:
        if self._t0 is not None:
            return
        with self._lock:
            if self._t0 is None:
                self._t0 = float(t_s)

    def traffic_time(self, t_s: float) -> float | None:
        """The traffic's time at simulated time ``t_s`` (None: it has not started)."""
        t0 = self._t0
        return None if t0 is None else t_s - t0

    def __reduce__(self):  # a process of its own starts its own clock
        return (TrafficClock, (self.clock,))


def _fail(where: str, key: str, why: str) -> ValueError:
    return ValueError(f"{where}: {key}: {why}")


def _number(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(where, key, f"expected a finite number, got {value!r}")
    return float(value)


def _icao(where: str, key: str, value: Any) -> int:
    if isinstance(value, str):
        text = value.strip()
        if text.lower().startswith("0x"):
            text = text[2:]
        if not (1 <= len(text) <= 6) or any(c not in "0123456789abcdefABCDEF" for c in text):
            raise _fail(where, key, f"expected 1..6 hex digits (e.g. 'A1B2C3'), got {value!r}")
        return int(text, 16)
    if isinstance(value, bool) or not isinstance(value, int) or not (0 <= value <= 0xFFFFFF):
        raise _fail(where, key, f"expected a hex string or an int 0..0xFFFFFF, got {value!r}")
    return value


def _callsign(where: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or len(value) > MAX_CALLSIGN \
            or any(not (32 <= ord(c) < 127) for c in value):
        raise _fail(where, key, f"expected at most {MAX_CALLSIGN} printable ASCII characters, got {value!r}")
    return value.rstrip()


def _track(where: str, key: str, value: Any) -> tuple[tuple[float, float, float, float], ...]:
    if not isinstance(value, list) or len(value) < 2:
        raise _fail(where, key, "expected a list of >= 2 points [t_s, lat_deg, lon_deg, alt_m]")
    if len(value) > MAX_TRACK_POINTS:
        raise _fail(where, key, f"more than {MAX_TRACK_POINTS} points")
    out: list[tuple[float, float, float, float]] = []
    for k, p in enumerate(value):
        pk = f"{key}[{k}]"
        if not isinstance(p, (list, tuple)) or len(p) != 4:
            raise _fail(where, pk, f"expected [t_s, lat_deg, lon_deg, alt_m], got {p!r}")
        t, lat, lon, alt = (_number(where, pk, x) for x in p)
        if t < 0:
            raise _fail(where, pk, f"t_s must be >= 0 (simulated seconds since start), got {t:g}")
        if not -90 <= lat <= 90:
            raise _fail(where, pk, f"lat_deg must be in [-90, 90], got {lat:g}")
        if not -180 <= lon <= 180:
            raise _fail(where, pk, f"lon_deg must be in [-180, 180], got {lon:g}")
        if not -1000 <= alt <= 30000:
            raise _fail(where, pk, f"alt_m must be in [-1000, 30000] (metres AMSL), got {alt:g}")
        if out and t <= out[-1][0]:
            raise _fail(where, pk, f"t_s {t:g} must be greater than the previous point's {out[-1][0]:g}")
        out.append((t, lat, lon, alt))
    return tuple(out)


@dataclass(frozen=True, slots=True)
class Aircraft:
    """One crewed aircraft: ICAO address, callsign and its timed track (t_s, lat_deg, lon_deg, alt_m AMSL).
    Per-segment heading (deg), ground speed and climb rate (m/s) are computed once."""

    icao: int
    callsign: str
    track: tuple[tuple[float, float, float, float], ...]
    _t: np.ndarray = field(init=False, repr=False, compare=False)
    _seg: np.ndarray = field(init=False, repr=False, compare=False)   # (K-1, 3): heading_deg, speed, climb

    def __post_init__(self) -> None:
        arr = np.asarray(self.track, dtype=float).reshape(-1, 4)
        if len(arr) < 2 or np.any(np.diff(arr[:, 0]) <= 0):
            raise ValueError("an aircraft track needs >= 2 points with strictly increasing t_s")
        dt = np.diff(arr[:, 0])
        n, e, _ = pymap3d.geodetic2ned(arr[1:, 1], arr[1:, 2], arr[:-1, 3], arr[:-1, 1], arr[:-1, 2], arr[:-1, 3])
        n, e = np.asarray(n, dtype=float), np.asarray(e, dtype=float)
        heading = np.degrees(np.arctan2(e, n)) % 360.0
        seg = np.column_stack([heading, np.hypot(n, e) / dt, np.diff(arr[:, 3]) / dt])
        object.__setattr__(self, "_t", arr[:, 0].copy())
        object.__setattr__(self, "_seg", seg)

    @property
    def t0_s(self) -> float:
        return float(self._t[0])

    @property
    def t_end_s(self) -> float:
        return float(self._t[-1])

    def present(self, t_s: float) -> bool:
        return self.t0_s <= t_s <= self.t_end_s


class TrafficState(NamedTuple):
    """Where one aircraft is at a time (a tuple, in this order)."""

    aircraft: Aircraft
    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_deg: float
    ground_speed_mps: float
    climb_mps: float


@dataclass(frozen=True, slots=True)
class TrafficSet:
    """The traffic a vehicle (or a fleet) sees: `from_obj` / `load_traffic` validate a traffic file."""

    aircraft: tuple[Aircraft, ...]
    #: "boot" or "takeoff" (see the module docstring); shared by the vehicles given this set
    clock: TrafficClock = field(default_factory=TrafficClock, compare=False)

    @classmethod
    def from_obj(cls, obj: Any, where: str = "traffic") -> "TrafficSet":
        """Validate a parsed traffic file; ValueError("WHERE: KEY: why") on the first problem."""
        if not isinstance(obj, dict):
            raise ValueError(f"{where}: expected a JSON object {{\"aircraft\": [...]}}, got {type(obj).__name__}")
        if "aircraft" not in obj:
            raise _fail(where, "aircraft", "missing (a list of {icao, callsign, track})")
        unknown_top = sorted(set(obj) - {"aircraft", "clock"})
        if unknown_top:
            raise _fail(where, unknown_top[0], "unknown key (expected aircraft, clock)")
        clock = obj.get("clock", "boot")
        if clock not in CLOCKS:
            raise _fail(where, "clock", f"expected boot or takeoff, got {clock!r}")
        raw = obj["aircraft"]
        if not isinstance(raw, list) or not raw:
            raise _fail(where, "aircraft", "expected a non-empty list of {icao, callsign, track}")
        if len(raw) > MAX_AIRCRAFT:
            raise _fail(where, "aircraft", f"more than {MAX_AIRCRAFT} aircraft")
        out: list[Aircraft] = []
        seen: dict[int, int] = {}
        for i, a in enumerate(raw):
            key = f"aircraft[{i}]"
            if not isinstance(a, dict):
                raise _fail(where, key, f"expected an object {{icao, callsign, track}}, got {a!r}")
            unknown = sorted(set(a) - _AIRCRAFT_KEYS)
            if unknown:
                raise _fail(where, f"{key}.{unknown[0]}", "unknown key (expected icao, callsign, track)")
            if "icao" not in a:
                raise _fail(where, f"{key}.icao", "missing")
            icao = _icao(where, f"{key}.icao", a["icao"])
            if icao in seen:
                raise _fail(where, f"{key}.icao", f"{icao:06X} is aircraft[{seen[icao]}]'s too")
            seen[icao] = i
            callsign = _callsign(where, f"{key}.callsign", a.get("callsign", ""))
            if "track" not in a:
                raise _fail(where, f"{key}.track", "missing")
            out.append(Aircraft(icao, callsign, _track(where, f"{key}.track", a["track"])))
        return cls(tuple(out), TrafficClock(clock))

    def state_at(self, t_s: float) -> list[TrafficState]:
        """Every aircraft whose track spans the traffic's time at the vehicle's simulated time t_s
        (:class:`TrafficClock`): interpolated position, its segment's heading/speed/climb."""
        out: list[TrafficState] = []
        t = self.clock.traffic_time(t_s)
        if t is None:
            return out
        t_s = t
        for a in self.aircraft:
            if not a.present(t_s):
                continue
            k = min(max(int(np.searchsorted(a._t, t_s, side="right")) - 1, 0), len(a._t) - 2)
            t_a, lat_a, lon_a, alt_a = a.track[k]
            t_b, lat_b, lon_b, alt_b = a.track[k + 1]
            f = (t_s - t_a) / (t_b - t_a)
            hdg, gs, climb = (float(x) for x in a._seg[k])
            out.append(TrafficState(a, lat_a + f * (lat_b - lat_a), lon_a + f * (lon_b - lon_a),
                                    alt_a + f * (alt_b - alt_a), hdg, gs, climb))
        return out


def load_traffic(path: str | Path) -> TrafficSet:
    """Read and validate a traffic file; ValueError naming the file (and the key) otherwise."""
    p = Path(path)
    where = str(path)
    try:
        if p.stat().st_size > MAX_TRAFFIC_FILE_BYTES:
            raise ValueError(f"{where}: larger than {MAX_TRAFFIC_FILE_BYTES // (1024 * 1024)} MiB")
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ValueError(f"{where}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not a text file (not UTF-8)") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise ValueError(f"{where}: not valid JSON (nested too deeply)") from None
    return TrafficSet.from_obj(obj, where)


class TrafficTruth:
    """How close a vehicle's TRUE position came to the traffic (horizontal metres, inf until an aircraft
    was present). Fed the vehicle's truth samples (t_s, north_m, east_m, down_m), newest first; the
    aircraft tracks are put once into the vehicle's local NED frame about its home."""

    def __init__(self, traffic: TrafficSet, lat0: float, lon0: float, alt0: float):
        self._clock = traffic.clock
        self._tracks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for a in traffic.aircraft:
            arr = np.asarray(a.track, dtype=float)
            n, e, _ = pymap3d.geodetic2ned(arr[:, 1], arr[:, 2], arr[:, 3], lat0, lon0, alt0)
            self._tracks.append((arr[:, 0], np.asarray(n, dtype=float), np.asarray(e, dtype=float)))
        self.min_distance_m = math.inf
        self._last_t = -math.inf
        self._lock = threading.Lock()

    def distances(self, t_s: np.ndarray, north_m: np.ndarray, east_m: np.ndarray) -> np.ndarray:
        """Per sample (the vehicle's simulated time): the horizontal distance to the nearest present
        aircraft (inf when none is)."""
        t = np.asarray(t_s, dtype=float)
        best = np.full(t.shape, np.inf)
        shift = self._clock.traffic_time(0.0)
        if shift is None:
            return best
        t = t + shift
        for times, n, e in self._tracks:
            present = (t >= times[0]) & (t <= times[-1])
            d = np.hypot(np.interp(t, times, n) - north_m, np.interp(t, times, e) - east_m)
            best = np.where(present, np.minimum(best, d), best)
        return best

    def consume(self, samples_newest_first: Iterable[tuple[float, float, float, float]]) -> float:
        """Fold in the samples newer than the last one seen; returns the minimum so far."""
        with self._lock:
            new = []
            for s in samples_newest_first:
                if s[0] <= self._last_t:
                    break
                new.append(s)
            if new:
                arr = np.asarray(new, dtype=float)
                self._last_t = float(arr[0, 0])
                d = self.distances(arr[:, 0], arr[:, 1], arr[:, 2])
                self.min_distance_m = min(self.min_distance_m, float(d.min()))
            return self.min_distance_m
