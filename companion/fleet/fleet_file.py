"""The fleet file of ``beeline fly --fleet FILE``: one entry per vehicle (JSON).

.. code-block:: json

    {"separation_m": 5,
     "vehicles": [
       {"name": "alpha", "connect": "udpout:127.0.0.1:14550", "goal": [47.3981, 8.5461], "priority": 1},
       {"name": "bravo", "connect": "udpout:127.0.0.1:14560", "goal_ne": [60, 0]},
       {"name": "charlie", "connect": "udpout:127.0.0.1:14570", "mission": "charlie.plan", "target_system": 3}]}

Each vehicle has its own link (``connect``: one autopilot per link, as several SITL instances or
radios are reached) and one of ``goal`` (lat, lon), ``goal_ne`` (metres in its own local frame) or
``mission`` (a mission file, relative to the fleet file). ``priority`` (default 0, higher first)
then the order in the file give the right of way; ``target_system`` locks the link to one
autopilot (default: the first heard). Everything else (fences, altitude, planner, margin, rates)
comes from the command line and is the same for every vehicle. Errors name the file and key.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from companion.errors import BeelineError

MAX_VEHICLES = 64
_KEYS = {"name", "connect", "goal", "goal_ne", "mission", "priority", "target_system"}


@dataclass(frozen=True)
class FleetEntry:
    name: str
    connect: str
    goal: tuple[float, float] | None = None
    goal_ne: tuple[float, float] | None = None
    mission: str | None = None
    priority: int = 0
    target_system: int | None = None


@dataclass(frozen=True)
class FleetFile:
    vehicles: tuple[FleetEntry, ...]
    separation_m: float | None = None


def _err(path: str, key: str, msg: str) -> BeelineError:
    return BeelineError(f"--fleet {path}: {key}: {msg}")


def _pair(path: str, key: str, v: object) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
        raise _err(path, key, f"expected [A, B] (two numbers), got {v!r}")
    a, b = float(v[0]), float(v[1])
    if not (math.isfinite(a) and math.isfinite(b)):
        raise _err(path, key, f"numbers must be finite, got {v!r}")
    return a, b


def load_fleet_file(path: str) -> FleetFile:
    """Read and check a fleet file (BeelineError naming the file and key; nothing connects)."""
    from companion.flight import fly_input

    p = Path(path)
    try:
        obj = json.loads(p.read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise BeelineError(f"--fleet {path}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise BeelineError(f"--fleet {path}: not a readable JSON file ({type(exc).__name__})") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("vehicles"), list) or not obj["vehicles"]:
        raise BeelineError(f"--fleet {path}: expected an object with a non-empty 'vehicles' list")
    sep = obj.get("separation_m")
    if sep is not None and not (isinstance(sep, (int, float)) and not isinstance(sep, bool) and math.isfinite(sep) and sep > 0):
        raise _err(path, "separation_m", f"must be a number > 0, got {sep!r}")
    raw = obj["vehicles"]
    if len(raw) > MAX_VEHICLES:
        raise _err(path, "vehicles", f"at most {MAX_VEHICLES} vehicles, got {len(raw)}")
    out: list[FleetEntry] = []
    for i, v in enumerate(raw):
        k = f"vehicles[{i}]"
        if not isinstance(v, dict):
            raise _err(path, k, f"expected an object, got {type(v).__name__}")
        extra = sorted(set(v) - _KEYS)
        if extra:
            raise _err(path, f"{k}.{extra[0]}", f"unknown key (expected {', '.join(sorted(_KEYS))})")
        name = v.get("name", f"v{i + 1}")
        if not isinstance(name, str) or not name.strip():
            raise _err(path, f"{k}.name", f"must be a non-empty string, got {name!r}")
        connect = v.get("connect")
        if not isinstance(connect, str):
            raise _err(path, f"{k}.connect", "missing (a MAVLink connection, e.g. udpout:127.0.0.1:14550)")
        try:
            fly_input.check_connect(connect)
        except (BeelineError, ValueError) as exc:
            raise _err(path, f"{k}.connect", str(exc)) from None
        given = [key for key in ("goal", "goal_ne", "mission") if v.get(key) is not None]
        if len(given) != 1:
            raise _err(path, k, f"give exactly one of goal, goal_ne, mission (got {', '.join(given) or 'none'})")
        goal = _pair(path, f"{k}.goal", v["goal"]) if v.get("goal") is not None else None
        if goal is not None and not (-90 <= goal[0] <= 90 and -180 <= goal[1] <= 180):
            raise _err(path, f"{k}.goal", f"latitude/longitude out of range: {list(goal)}")
        goal_ne = _pair(path, f"{k}.goal_ne", v["goal_ne"]) if v.get("goal_ne") is not None else None
        mission = None
        if v.get("mission") is not None:
            if not isinstance(v["mission"], str):
                raise _err(path, f"{k}.mission", "must be a file name")
            m = Path(v["mission"])
            m = m if m.is_absolute() else p.parent / m
            if not m.is_file():
                raise _err(path, f"{k}.mission", f"{m}: no such file")
            mission = str(m)
        prio = v.get("priority", 0)
        if isinstance(prio, bool) or not isinstance(prio, int):
            raise _err(path, f"{k}.priority", f"must be an integer, got {prio!r}")
        ts = v.get("target_system")
        if ts is not None and (isinstance(ts, bool) or not isinstance(ts, int) or not 1 <= ts <= 255):
            raise _err(path, f"{k}.target_system", f"must be 1..255, got {ts!r}")
        out.append(FleetEntry(name.strip(), connect, goal, goal_ne, mission, prio, ts))
    names = [e.name for e in out]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise _err(path, "vehicles", f"two vehicles are named {dup!r}")
    links = [(e.connect, e.target_system) for e in out]
    if len(set(links)) != len(links):
        raise _err(path, "vehicles", "two vehicles share one connect and target_system (give each its own link, "
                                     "or distinct target_system on a shared link)")
    return FleetFile(tuple(out), None if sep is None else float(sep))
