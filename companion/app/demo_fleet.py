"""``beeline demo`` of a fleet map (a scenario with ``vehicles``): one mock vehicle per entry,
each with its home at its start (``sim.MockFleet``: own UDP endpoint and sysid, the truth
of every pair's separation) in a process of their own (``sim.fleet_process``: the vehicles are
other computers, and one process cannot run six of them and their companion at speedup 5), the
map's ``traffic`` published to all of them as ADSB_VEHICLE, and one companion flying them all
(companion/fleet/runner.py). Exit 0 only if every vehicle arrived,
the vehicles counted no breach, and the true separation never fell below ``separation_m``.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from companion import defaults
from companion.exits import EXIT_OK

if TYPE_CHECKING:
    from companion.fleet.config import FleetConfig
    from companion.fleet.runner import FleetResult
    from companion.fleet.scenario import FleetScenario
    from companion.flight.mission import MissionConfig
    from companion.geo.frames import LocalFrame
    from sim import TrafficSet
    from sim.physics.wind import WindConfig


@dataclass(slots=True)
class FleetDemoResult:
    """The companion's results and the vehicles' truth: least separation (m) and the pair,
    breaches and least distance to traffic per sysid, and every track (t_s, north, east) about
    the first vehicle's home (``origin``)."""

    fleet: FleetResult
    separation_m: float
    min_separation_m: float
    pair: tuple[int, int] | None
    breaches: dict[int, int]
    min_traffic_m: dict[int, float]
    tracks: dict[int, np.ndarray]
    origin: tuple[float, float, float]
    png: Path | None = None
    names: dict[int, str] = field(default_factory=dict)

    @property
    def separation_held(self) -> bool:
        return not (self.min_separation_m < self.separation_m)

    @property
    def ok(self) -> bool:
        return self.exit_code == EXIT_OK

    @property
    def exit_code(self) -> int:
        """The fleet's rule (companion/fleet/runner.py) on the companion's measurements and the
        vehicles' truth together: a breach or a loss of separation either one saw is exit 8."""
        from companion.fleet.runner import fleet_exit_code

        return fleet_exit_code(self.fleet.members, self.separation_held and self.fleet.separation_held,
                               breached=any(self.breaches.values()))

    @property
    def reason(self) -> str:
        parts = []
        if not self.separation_held:
            a, b = self.pair or (0, 0)
            parts.append(f"SEPARATION LOST: {self.names.get(a, a)} and {self.names.get(b, b)} came "
                         f"{self.min_separation_m:.2f} m apart (required {self.separation_m:g} m)")
        for sid, n in self.breaches.items():
            if n:
                parts.append(f"ZONE BREACH: {self.names.get(sid, sid)} counted {n}")
        for m in self.fleet.members:
            if not m.result.reached:
                parts.append(f"{m.spec.name}: {m.result.reason or 'not reached'}")
            elif m.result.exit_code != EXIT_OK:
                parts.append(f"{m.spec.name}: reached, then exit {m.result.exit_code}: {m.result.reason}")
        if not parts and not self.fleet.separation_held:
            parts.append(f"the companion measured {self.fleet.min_separation_m:.2f} m between two vehicles "
                         f"(required {self.separation_m:g} m)")
        return "; ".join(parts)


def traffic_for_sim(fleet: FleetScenario, anchor: LocalFrame) -> TrafficSet | None:
    """The scenario's traffic (local north/east, altitude above the origin) as the mock's
    geodetic :class:`sim.TrafficSet`."""
    from sim import TrafficSet

    if not fleet.traffic:
        return None
    aircraft = []
    for a in fleet.traffic:
        tr = np.asarray(a.track, dtype=float)
        lat, lon = anchor.to_geodetic(tr[:, 1:3])
        aircraft.append({"icao": int(a.icao), "callsign": a.callsign,
                         "track": [[float(t), float(la), float(lo), anchor.alt_m + float(a.alt_m)]
                                   for t, la, lo in zip(tr[:, 0], lat, lon)]})
    return TrafficSet.from_obj({"aircraft": aircraft, "clock": fleet.traffic_clock}, "traffic")


async def run_fleet_demo(map_path: str | Path, dialect: str = defaults.DEMO_DIALECT, speedup: float = defaults.SPEEDUP,
                         out: str | Path | None = None, log_path: str | Path | None = None, seed: int = defaults.SEED,
                         mission_cfg: MissionConfig | None = None, separation_m: float | None = None,
                         vehicle_overrides: dict | None = None,
                         per_vehicle: dict[int, dict] | None = None,
                         fleet_cfg: FleetConfig | None = None) -> FleetDemoResult:
    """Fly every vehicle of the fleet map ``map_path`` against a mock fleet (see the module
    docstring). ``vehicle_overrides`` go to every VehicleConfig, ``per_vehicle[sysid]`` to one
    (fault injection: one vehicle's link outage); ``fleet_cfg`` replaces the separation rules
    (its ``separation_m`` then wins). ``log_path``: the mock
    fleet's truth log (JSON lines; ``beeline plot`` draws it), and each vehicle's flight log beside
    it (``F.<name>.jsonl``, companion/app/fly_fleet.py's :func:`member_log`)."""
    import asyncio

    from companion.app.configs import mission_config
    from companion.app.fly_fleet import member_log
    from companion.fleet.config import FleetConfig
    from companion.fleet.runner import MemberSpec, fly_fleet_async
    from companion.fleet.scenario import read_fleet
    from companion.flight.commands import FlyOptions
    from companion.flight.demo import place_map, vehicle_fence_file
    from companion.flight.flightlog import zones_json
    from sim import VehicleConfig
    from sim import FleetProcess

    fs, anchor, _start, _goal, scenario = place_map(map_path)
    fleet = read_fleet(str(map_path), scenario)
    if fleet is None:
        raise ValueError(f"{map_path}: not a fleet map (no 'vehicles')")
    sep = float(separation_m if separation_m is not None else (fleet.separation_m or defaults.SEPARATION_M))
    if fleet_cfg is not None:
        sep = fleet_cfg.separation_m
    if mission_cfg is None:
        mission_cfg = mission_config(seed=seed, status=False, time_scale=speedup)
    with tempfile.TemporaryDirectory(prefix="beeline-fleet-") as tmpd:
        vfences = vehicle_fence_file(Path(tmpd), fs, anchor, scenario)
        configs, goals = [], []
        for v in fleet.vehicles:
            lat, lon = anchor.to_geodetic(np.asarray(v.start_ne, dtype=float)[None])
            glat, glon = anchor.to_geodetic(np.asarray(v.goal_ne, dtype=float)[None])
            configs.append(VehicleConfig(**{"dialect": dialect, "sysid": v.sysid,
                                            "home": (float(lat[0]), float(lon[0]), anchor.alt_m, 0.0),
                                            "speedup": speedup, "out": None, "listen": ("127.0.0.1", 0),
                                            "fences_path": str(vfences), **(vehicle_overrides or {}),
                                            **(per_vehicle or {}).get(v.sysid, {})}))
            goals.append((float(glat[0]), float(glon[0])))
        async with FleetProcess(configs, separation_m=sep, log_path=None if log_path is None else str(log_path),
                                traffic=traffic_for_sim(fleet, anchor)) as mock:
            specs = []
            for i, (v, (host, port), goal) in enumerate(zip(fleet.vehicles, mock.addresses, goals)):
                opts = FlyOptions(connect=f"udpout:{host}:{port}", goal=goal,
                                  mission_cfg=replace(mission_cfg, seed=mission_cfg.seed + i, status=False),
                                  log_path=member_log(None if log_path is None else str(log_path), v.name))
                specs.append(MemberSpec(v.name, v.sysid, opts, v.priority))
            res = await fly_fleet_async(specs, fleet_cfg or FleetConfig(separation_m=sep), fences=fs)
            await asyncio.sleep(0.2)
        t = mock.truth
        assert t is not None  # set when the process stopped cleanly (else it raised)
        result = FleetDemoResult(res, sep, t.min_separation_m, t.min_separation_pair, dict(t.breaches),
                                 dict(t.min_traffic_m), t.tracks, t.origin, names={v.sysid: v.name for v in fleet.vehicles})
    if out is not None:
        from companion.plot_fleet import plot_fleet

        # drawn in the scenario's own frame: the truth (about the first home) moved by that home's place in it
        o = result.origin
        shift = anchor.to_local(np.array([o[0]]), np.array([o[1]]))[0]
        tracks = [(result.names[sid], np.column_stack([tr[:, 0], tr[:, 1:3] + shift])) for sid, tr in result.tracks.items()]
        traffic = [(a.callsign or f"{a.icao:06X}", np.asarray(a.track, dtype=float)) for a in fleet.traffic]
        sep_txt = "n/a" if not math.isfinite(result.min_separation_m) else f"{result.min_separation_m:.1f} m"
        result.png = plot_fleet(tracks, out, zones=zones_json(fs), margin_m=mission_cfg.margin_m,
                                starts=[np.asarray(v.start_ne) for v in fleet.vehicles],
                                goals=[np.asarray(v.goal_ne) for v in fleet.vehicles],
                                traffic=traffic or None,
                                title=f"beeline demo — {Path(map_path).name}, {dialect}: "
                                      f"{sum(m.result.reached for m in res.members)}/{len(res.members)} reached, "
                                      f"min separation {sep_txt}")
    return result


def demo_fleet(map: str, dialect: str, speedup: float, out: str | None, log: str | None, seed: int, alt_m: float,
               then: str, faults, quiet: bool, wind: WindConfig | None = None) -> int:
    """The command's fleet half (options already checked by ``beeline demo``): fly, print the
    per-vehicle table and the fleet's least separation, return the exit code."""
    import asyncio
    import sys

    from companion.app.configs import flight_planner_config, mission_config
    from companion.app.fleet_summary import print_fleet_summary
    from companion.errors import BeelineError
    from companion.exits import EXIT_BAD_INPUT, EXIT_INTERRUPTED

    mcfg = mission_config(alt_m=alt_m, seed=seed, status=False, time_scale=speedup, then=then,
                          planner=flight_planner_config())
    if not quiet:
        print(f"fleet demo: {map} ({dialect}, speedup {speedup:g}): flying every vehicle at once")
    try:
        res = asyncio.run(run_fleet_demo(map, dialect, speedup, out, log, seed=seed, mission_cfg=mcfg,
                                         vehicle_overrides=faults.vehicle_overrides()
                                         | ({} if wind is None else {"wind": wind})))
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except (BeelineError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT)
    if not res.ok:
        print(f"error: {res.reason}", file=sys.stderr)
    truth = {sid: {"breaches": n} for sid, n in res.breaches.items()}
    print_fleet_summary(res.fleet, res.min_separation_m, truth=truth, title=f"Beeline fleet — {Path(map).name}")
    near = {res.names.get(k, k): d for k, d in res.min_traffic_m.items() if math.isfinite(d)}
    if near:
        print("closest approach to traffic (vehicle truth): "
              + ", ".join(f"{k} {d:.1f} m" for k, d in sorted(near.items())))
    if res.png is not None:
        print(f"picture: {res.png}")
    return res.exit_code
