"""The fleet and traffic options of `python -m sim` / `beeline sim`: --vehicles, --fleet-spacing,
--separation, --traffic; the per-vehicle configs and the fleet's run loop.

`--vehicles N` (N > 1) starts N vehicles as ArduPilot SITL's multi-instance does: vehicle i is
instance -I + i (sysid --sysid + i, default --out port and a non-zero --listen port + 10 per
instance), one UDP endpoint each, because that is how several SITL instances are reached and a
companion's link locks on one autopilot per link. Explicit --out targets are shared (not offset).
Vehicle i's home is --fleet-spacing * i metres east of --home (or the fence file's start).
Every check here raises ValueError before anything binds; sim/cli.py turns it into one line, exit 2.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import math
import sys
from typing import Any

from ..config import VehicleConfig
from ..world.fences import Origin
from .fleet import MockFleet
from ..signals import stop_on_signals, until_stopped
from ..world.traffic import TrafficSet, load_traffic

MAX_VEHICLES = 64


def _vehicles(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {value!r}") from None
    if not 1 <= n <= MAX_VEHICLES:
        raise argparse.ArgumentTypeError(f"must be 1..{MAX_VEHICLES}, got {n}")
    return n


def _metres(lo_open: bool):
    def parse(value: str) -> float:
        try:
            x = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
        if not (math.isfinite(x) and (x > 0 if lo_open else x >= 0) and x <= 10_000):
            raise argparse.ArgumentTypeError(f"expected metres in {'(' if lo_open else '['}0, 10000], got {value!r}")
        return x
    return parse


def add_fleet_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicles", type=_vehicles, default=1, metavar="N",
                   help=f"run N vehicles (1..{MAX_VEHICLES}, default 1) like N SITL instances: vehicle i is "
                        "instance -I + i with sysid --sysid + i, its own UDP endpoint (default --out port and a "
                        "non-zero --listen port + 10 per instance; explicit --out targets are shared), home "
                        "--fleet-spacing * i m east of --home. One endpoint per vehicle, because a companion's "
                        "link locks on one autopilot. Prints 'SIM LISTEN HOST PORT SYSID' per vehicle; --log "
                        "is then the fleet's truth log (positions, min separation, breaches)")
    p.add_argument("--fleet-spacing", type=_metres(lo_open=False), default=10.0, metavar="M",
                   help="metres between neighbouring homes of --vehicles, west to east (default 10)")
    p.add_argument("--separation", type=_metres(lo_open=True), default=5.0, metavar="M",
                   help="fleet truth: a pair closer than M metres (3-D distance) is a separation violation "
                        "(counted once per episode; default 5)")
    p.add_argument("--traffic", metavar="FILE",
                   help="crewed traffic JSON {\"aircraft\": [{\"icao\", \"callsign\", \"track\": [[t_s, lat, lon, "
                        "alt_m], ...]}]}: published as ADSB_VEHICLE (2 Hz simulated per aircraft) by every vehicle")


def load_traffic_option(ns: argparse.Namespace) -> TrafficSet | None:
    if ns.traffic is None:
        return None
    try:
        return load_traffic(ns.traffic)
    except ValueError as exc:
        raise ValueError(f"--traffic: {exc}") from None


def fleet_configs(ns: argparse.Namespace, base: VehicleConfig, traffic: TrafficSet | None) -> list[VehicleConfig]:
    """The N vehicles' configs from the single-vehicle one (`base`, instance -I, already offset)."""
    n = ns.vehicles
    if n == 1:
        return [dataclasses.replace(base, traffic=traffic)]
    last = base.sysid + n - 1
    if last > 255:
        raise ValueError(f"--vehicles {n} with --sysid {base.sysid}: sysids {base.sysid}..{last} exceed 255")
    if ns.signing_state is not None:
        raise ValueError("--signing-state keeps one vehicle's timestamps: not with --vehicles > 1")
    lat, lon, alt, hdg = base.home
    home0 = Origin(lat, lon, alt)
    out: list[VehicleConfig] = []
    for i in range(n):
        shift = 10 * i
        if ns.out is None:  # the default --out port moves with the instance, explicit ones are shared
            outs: Any = tuple((h, p + shift) for h, p in base.out_targets)
        else:
            outs = base.out
        listen = base.listen
        if listen is not None and listen[1] != 0:
            listen = (listen[0], listen[1] + shift)
        for h, p in ((listen,) if listen is not None else ()) + (outs if ns.out is None else ()):
            if p > 65535:
                raise ValueError(f"--vehicles {n} with -I {ns.instance}: port {p} of vehicle {i + 1} is above 65535")
        vlat, vlon = home0.to_latlon(0.0, ns.fleet_spacing * i)
        out.append(dataclasses.replace(base, sysid=base.sysid + i, home=(vlat, vlon, alt, hdg), out=outs or None,
                                       listen=listen, seed=base.seed + i, log_path=None, traffic=traffic))
    return out


async def serve(configs: list[VehicleConfig], separation_m: float, log_path: str | None) -> None:
    """Run the fleet until SIGINT/SIGTERM (or a strict failure); one summary line on stderr at the end."""
    fleet = MockFleet(configs, separation_m=separation_m, log_path=log_path)
    try:
        with stop_on_signals() as stop:
            async with fleet:
                for v in fleet.vehicles:
                    host, port = v.listen_address
                    print(f"SIM LISTEN {host} {port} {v.config.sysid}", flush=True)
                await until_stopped(stop, fleet.wait_failed())
    finally:
        if fleet.min_separation_pair is not None or fleet.separation_violations:
            print(summary_line(fleet), file=sys.stderr, flush=True)


def summary_line(fleet: MockFleet) -> str:
    d = fleet.min_separation_m
    pair = fleet.min_separation_pair
    where = f" ({pair[0]}-{pair[1]} at {fleet.min_separation_t_s:.1f} s)" if pair and fleet.min_separation_t_s is not None else ""
    sep = f"{d:.2f} m{where}" if math.isfinite(d) else "n/a"
    breaches = ", ".join(f"{k}: {n}" for k, n in fleet.breaches.items())
    return (f"sim fleet: min separation {sep}, {fleet.separation_violations} separation violation(s) "
            f"< {fleet.separation_m:g} m, breaches {{{breaches}}}")
