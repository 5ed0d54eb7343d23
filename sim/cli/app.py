"""Command line of the mock vehicle (`python -m sim`, `beeline sim`): parse options, run until SIGINT/SIGTERM.

Prints exactly one line on stdout once the socket is bound: "SIM LISTEN HOST PORT" (with --vehicles
N > 1: one "SIM LISTEN HOST PORT SYSID" line per vehicle once all are bound; sim/fleet/fleet_cli.py). Exit codes:
0 after a clean stop, 2 for bad options or unreadable fence / signing-state files — always ONE
line on stderr naming the option or file (the parser's `error` is overridden: no usage dump).
The vehicle runs lenient (its own errors are logged, sim/strict.py); with BEELINE_SIM_STRICT=1
the first one stops it: one line on stderr, exit 1.
An option value that starts with '-' and a digit (``--home -33.9,151.2,10``) is a value, not an
option.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import os
import re
import sys
from pathlib import Path

from ..fleet import fleet_cli
from .sensors import add_sensor_options, check_obstacles, sensor_kwargs
from ..world.fences import FenceError, Origin, load_fence_file
from ..signals import stop_on_signals, until_stopped
from ..link.signing import SigningStateError
from ..physics.wind import WindConfig
from ..strict import STRICT_ENV, SimulationError
from ..vehicle import DEFAULT_HOME, MockVehicle, VehicleConfig

MAX_INSTANCE = 255                      # -I: keeps 14550 + 10*N a valid port
MAX_FENCE_FILE_BYTES = 64 * 1024 * 1024  # --fences larger than this is refused before it is read
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class UsageError(Exception):
    """A bad command line (reported as one line, exit 2)."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that raises UsageError instead of printing the usage and exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)

log = logging.getLogger("sim")


def _udp(value: str) -> tuple[str, int]:
    v = value.strip()
    if v.startswith("udp:"):
        v = v[4:]
    elif v.startswith("udp://"):
        v = v[6:]
    host, sep, port = v.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected udp:HOST:PORT, got {value!r}")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad port in {value!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range in {value!r}")
    return (host, p)


def _wind(value: str) -> WindConfig:
    try:
        return WindConfig.parse(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--wind ")) from None


def _out(value: str) -> tuple[str, int] | None:
    if value.strip().lower() == "none":
        return None
    return _udp(value)


def _home(value: str) -> tuple[float, float, float, float]:
    parts = value.split(",")
    if len(parts) not in (3, 4):
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT[,HDG], got {value!r}")
    try:
        nums = [float(p) for p in parts] + ([0.0] if len(parts) == 3 else [])
    except ValueError:
        raise argparse.ArgumentTypeError(f"non-numeric value in --home {value!r}") from None
    if not all(math.isfinite(x) for x in nums) or not (-90 <= nums[0] <= 90 and -180 <= nums[1] <= 180):
        raise argparse.ArgumentTypeError(f"--home out of range: {value!r}")
    return tuple(nums)  # type: ignore[return-value]


def _outage(value: str) -> tuple[float, float]:
    try:
        start, dur = (float(x) for x in value.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:DURATION (seconds), got {value!r}") from None
    if not (start >= 0 and dur > 0):
        raise argparse.ArgumentTypeError(f"--outage needs START >= 0 and DURATION > 0, got {value!r}")
    return (start, dur)


def _param(value: str) -> tuple[str, float]:
    name, sep, v = value.partition("=")
    try:
        num = float(v)
    except ValueError:
        num = float("nan")
    if not sep or not name or not math.isfinite(num):
        raise argparse.ArgumentTypeError(f"expected NAME=NUMBER, got {value!r}")
    return (name.strip().upper(), num)


def _key(value: str) -> bytes:
    try:
        key = bytes.fromhex(value.strip())
    except ValueError:
        raise argparse.ArgumentTypeError("--signing-key must be 64 hex digits (32 bytes)") from None
    if len(key) != 32:
        raise argparse.ArgumentTypeError(f"--signing-key must be 32 bytes, got {len(key)}")
    return key


def _int_in(lo: int, hi: int | None = None):
    """An argparse type: an integer in lo..hi (hi None: any >= lo)."""
    def parse(value: str) -> int:
        try:
            n = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {value!r}") from None
        if n < lo or (hi is not None and n > hi):
            raise argparse.ArgumentTypeError(f"must be {lo}..{hi}, got {n}" if hi is not None else f"must be >= {lo}, got {n}")
        return n
    return parse


def _float_in(lo: float, hi: float = math.inf, lo_open: bool = False):
    """An argparse type: a finite number in [lo, hi] (``lo_open``: (lo, hi])."""
    def parse(value: str) -> float:
        try:
            x = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
        low_ok = x > lo if lo_open else x >= lo
        if not (math.isfinite(x) and low_ok and x <= hi):
            rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]" if math.isfinite(hi) else f"{'>' if lo_open else '>='} {lo:g}"
            raise argparse.ArgumentTypeError(f"expected a number {rng}, got {value!r}")
        return x
    return parse


_instance = _int_in(0, MAX_INSTANCE)
_seed = _int_in(0)
_sysid = _int_in(1, 255)
_prob = _float_in(0.0, 1.0)
_nonneg = _float_in(0.0)
_speedup = _float_in(0.0, 1000.0, lo_open=True)


def build_parser(prog: str = "python -m sim") -> argparse.ArgumentParser:
    p = _Parser(
        prog=prog,
        description="Mock SITL-style MAVLink 2 multicopter (ArduCopter or PX4 dialect) over UDP. "
                    "Sends telemetry to every --out target from the socket it receives on, and answers "
                    "every peer that talks to it. Prints 'SIM LISTEN HOST PORT' once bound. Ctrl-C stops it.")
    p.add_argument("--dialect", choices=("ardupilot", "px4"), default="ardupilot",
                   help="autopilot to imitate (default: ardupilot)")
    p.add_argument("--out", action="append", type=_out, metavar="udp:HOST:PORT",
                   help="send telemetry to this address (repeatable). Default like SITL: udp:127.0.0.1:14550 "
                        "for ardupilot, udp:127.0.0.1:14540 for px4 (+10*instance). 'none' disables")
    p.add_argument("--listen", type=_udp, metavar="udp:HOST:PORT",
                   help="bind this address (port 0 = any free port); default: an ephemeral port")
    p.add_argument("-I", "--instance", type=_instance, default=0, metavar="N",
                   help=f"instance number 0..{MAX_INSTANCE}: adds 10*N to the default --out port and to a "
                        "non-zero --listen port")
    p.add_argument("--sysid", type=_sysid, default=1, help="MAVLink system id 1..255 (default 1); compid is always 1")
    p.add_argument("--home", type=_home, default=None, metavar="LAT,LON,ALT,HDG",
                   help="home = EKF origin: degrees, degrees, metres AMSL, heading degrees (default: the "
                        f"--fences file's start when it has one, else {DEFAULT_HOME})")
    p.add_argument("--speedup", type=_speedup, default=1.0, metavar="K",
                   help="simulated time runs K times faster than the wall clock (default 1)")
    p.add_argument("--fences", metavar="FILE",
                   help="fence file: GeoJSON, QGC .plan, QGC WPL 110 (5001-5004), local_ned scenario JSON, "
                        "or legacy 'lat lon' list; breaches are counted against it. Without --home, home is "
                        "the file's start (scenario JSON start, GeoJSON role=start Point, .plan planned home)")
    p.add_argument("--log", metavar="FILE.jsonl", help="write the true state (10 Hz simulated) and events here")
    p.add_argument("--loss", type=_prob, default=0.0, metavar="P", help="drop each datagram (both ways) with probability P")
    p.add_argument("--latency", type=_nonneg, default=0.0, metavar="MS", help="delay each datagram (both ways) by MS ms")
    p.add_argument("--outage", type=_outage, metavar="START:DURATION",
                   help="link outage (both ways) from START for DURATION simulated seconds")
    p.add_argument("--reject-arm", action="store_true", help="fail every arming request (pre-arm check failure)")
    p.add_argument("--gps-glitch", type=_nonneg, metavar="T",
                   help="at simulated time T the reported position jumps 15 m N and E for 10 s (truth unchanged)")
    p.add_argument("--signing-key", type=_key, metavar="HEX", help="MAVLink 2 signing key (64 hex digits): sign outgoing")
    p.add_argument("--signing-state", metavar="FILE",
                   help="keep the last signing timestamp of every stream in FILE (created if missing) so a "
                        "restarted vehicle rejects replays of frames it accepted before; default: not kept")
    p.add_argument("--require-signing", action="store_true",
                   help="ignore unsigned COMMAND_*, SET_POSITION_TARGET_*, SET_MODE, MISSION_*, PARAM_SET")
    p.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="set a parameter at boot (repeatable), e.g. --param FENCE_ENABLE=1")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the fault generator (default 0)")
    p.add_argument("--ideal", action="store_true",
                   help="no tracking wander and no EKF noise: report the true position (the autopilot's controller stays)")
    p.add_argument("--wind", type=_wind, default=None, metavar="SPEED,FROM_DEG[,GUST]",
                   help="wind: m/s, the direction it blows from (degrees true), gusts (m/s, 1 sigma); e.g. 8,90")
    p.add_argument("--fence-capacity", type=_seed, default=None, metavar="N",
                   help="fence items an upload may hold (default: ardupilot its storage / 8 = 70, px4 64); "
                        "more -> MISSION_ACK NO_SPACE")
    p.add_argument("--fence-storage", type=_int_in(5), default=560, metavar="BYTES",
                   help="ardupilot's fence storage (default 560, SITL copter): an upload needing more (4 + 2 + 8 per "
                        "polygon vertex + 13 per circle) -> \"Fence exceeds storage size\", MISSION_ACK ERROR")
    add_sensor_options(p)  # --obstacles, --sensor-*, --no-sensors (sim/cli/sensors.py)
    fleet_cli.add_fleet_options(p)  # --vehicles, --fleet-spacing, --separation, --traffic (sim/fleet/fleet_cli.py)
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug) to stderr")
    return p


def config_from_args(ns: argparse.Namespace) -> VehicleConfig:
    if ns.home is None:  # the fence file's start, so `sim --fences MAP` and `fly --fences MAP` agree
        ns.home = _file_start(ns.fences) or _file_start(ns.obstacles) or DEFAULT_HOME
    offset = 10 * ns.instance
    if ns.out is None:
        port = 14540 if ns.dialect == "px4" else 14550
        outs: list[tuple[str, int]] = [("127.0.0.1", port + offset)]
    else:
        outs = [o for o in ns.out if o is not None]
    listen = ns.listen
    if listen is not None and listen[1] != 0:
        listen = (listen[0], listen[1] + offset)
        if listen[1] > 65535:
            raise ValueError(f"-I {ns.instance}: --listen port {listen[1]} is above 65535")
    return VehicleConfig(
        dialect=ns.dialect, sysid=ns.sysid, home=ns.home, speedup=ns.speedup,
        out=tuple(outs) if outs else None, listen=listen, fences_path=ns.fences, log_path=ns.log,
        loss=ns.loss, latency_ms=ns.latency, outage=ns.outage, reject_arm=ns.reject_arm,
        gps_glitch_at_s=ns.gps_glitch, signing_key=ns.signing_key, require_signing=ns.require_signing,
        seed=ns.seed, params=dict(ns.param), signing_state_path=ns.signing_state, ideal=ns.ideal,
        wind=ns.wind, fence_capacity=ns.fence_capacity, fence_storage_b=ns.fence_storage, strict=os.environ.get(STRICT_ENV) == "1", **sensor_kwargs(ns))


def _value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Option strings that take exactly one value."""
    return {s for a in parser._actions if a.option_strings and a.nargs is None and a.const is None
            and not isinstance(a, (argparse._StoreTrueAction, argparse._CountAction))
            for s in a.option_strings}


def _join_negative_values(argv: list[str], parser: argparse.ArgumentParser) -> list[str]:
    """`--home -33.9,151.2,10` -> `--home=-33.9,151.2,10`: argparse would take the value for an option."""
    takes = _value_options(parser)
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok in takes and i + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}" if tok.startswith("--") else f"{tok}{argv[i + 1]}")
            i += 2
            continue
        if tok == "--":
            out.extend(argv[i:])
            break
        out.append(tok)
        i += 1
    return out


def _check_files(ns: argparse.Namespace) -> None:
    """Read the fence file and check the signing-state location now: one-line errors, nothing started."""
    if ns.fences is not None:
        path = Path(ns.fences)
        try:
            size = path.stat().st_size
        except OSError as exc:
            raise ValueError(f"--fences {ns.fences}: cannot read ({exc.strerror})") from None
        if size > MAX_FENCE_FILE_BYTES:
            raise ValueError(f"--fences {ns.fences}: larger than {MAX_FENCE_FILE_BYTES // (1024 * 1024)} MiB")
        lat, lon, alt, _ = ns.home
        try:
            load_fence_file(path, Origin(lat, lon, alt))
        except FenceError as exc:
            raise ValueError(f"--fences: {exc}") from None
        except UnicodeDecodeError:
            raise ValueError(f"--fences {ns.fences}: not a text file (not UTF-8)") from None
        except (ValueError, TypeError, KeyError, IndexError, RecursionError, MemoryError) as exc:
            raise ValueError(f"--fences {ns.fences}: invalid fence file ({type(exc).__name__})") from None
    check_obstacles(ns)
    if ns.signing_state is not None:
        parent = Path(ns.signing_state).resolve().parent
        if not parent.is_dir():
            raise ValueError(f"--signing-state {ns.signing_state}: directory {parent} does not exist")
        if Path(ns.signing_state).is_dir():
            raise ValueError(f"--signing-state {ns.signing_state}: is a directory")
    if ns.log is not None:
        parent = Path(ns.log).resolve().parent
        if not parent.is_dir():
            raise ValueError(f"--log {ns.log}: directory {parent} does not exist")


def _file_start(path: str | None) -> tuple[float, float, float, float] | None:
    """The start a fence file names, as a home (lat, lon, alt AMSL, heading 0), or None when it names
    none or cannot be read (a bad file is reported by `_check_files`): a local_ned scenario's
    ``start`` (converted through its ``origin``), a GeoJSON Point with ``role: start`` (altitude:
    the collection's ``origin`` or the default home's), a QGC .plan's ``plannedHomePosition``."""
    if path is None:
        return None
    try:
        p = Path(path)
        if p.stat().st_size > MAX_FENCE_FILE_BYTES:
            return None
        data = json.loads(p.read_text(encoding="utf-8-sig"))
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    try:
        alt0 = DEFAULT_HOME[2]
        if not isinstance(data, dict):
            return None
        if data.get("frame") == "local_ned" and data.get("start") is not None and data.get("origin") is not None:
            lat0, lon0, alt = (list(data["origin"]) + [alt0])[:3]
            n, e = data["start"][:2]
            lat, lon = Origin(float(lat0), float(lon0), float(alt)).to_latlon(float(n), float(e))
            home = (lat, lon, float(alt), 0.0)
        elif data.get("type") == "FeatureCollection":
            alt = float((list(data.get("origin") or []) + [None, None, alt0])[2] or alt0)
            pts = [f["geometry"]["coordinates"] for f in data.get("features") or []
                   if str((f.get("properties") or {}).get("role", "")).lower() == "start"
                   and (f.get("geometry") or {}).get("type") == "Point"]
            if not pts:
                return None
            home = (float(pts[0][1]), float(pts[0][0]), alt, 0.0)
        elif data.get("fileType") == "Plan":
            php = (data.get("mission") or {}).get("plannedHomePosition")
            if not php:
                return None
            lat, lon, alt = (list(php) + [alt0])[:3]
            home = (float(lat), float(lon), float(alt if alt is not None else alt0), 0.0)
        else:
            return None
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    lat, lon, alt, _ = home
    if not (all(math.isfinite(x) for x in home) and -90 <= lat <= 90 and -180 <= lon <= 180):
        return None
    return home


async def _serve(cfg: VehicleConfig) -> None:
    with stop_on_signals() as stop:
        async with MockVehicle(cfg) as v:
            host, port = v.listen_address
            print(f"SIM LISTEN {host} {port}", flush=True)
            await until_stopped(stop, v.wait_failed())  # a signal, or (strict) a failure


def main(argv: list[str] | None = None, prog: str = "python -m sim") -> int:
    """Entry point; returns the process exit code (0 clean stop or --help, 2 bad options/files, 1 strict failure)."""
    parser = build_parser(prog)
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        ns = parser.parse_args(_join_negative_values(args, parser))
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else 0
    level = logging.WARNING - 10 * min(ns.verbose, 2)
    logging.basicConfig(level=level, stream=sys.stderr, format="%(asctime)s sim %(levelname)s %(message)s")
    try:
        if ns.signing_key is None and ns.require_signing:
            raise ValueError("--require-signing needs --signing-key")
        if ns.signing_key is None and ns.signing_state is not None:
            raise ValueError("--signing-state needs --signing-key")
        cfg = config_from_args(ns)
        _check_files(ns)
        configs = fleet_cli.fleet_configs(ns, cfg, fleet_cli.load_traffic_option(ns))
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        if len(configs) == 1:
            asyncio.run(_serve(configs[0]))
        else:
            asyncio.run(fleet_cli.serve(configs, ns.separation, ns.log))
    except (FenceError, SigningStateError, ValueError) as exc:  # a configuration the vehicle refuses
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{prog}: error: cannot open socket or log: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:  # BEELINE_SIM_STRICT=1: the vehicle's own code failed
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        pass
    return 0
