"""Command line of the mock vehicle (`python -m sim`, `beeline sim`): parse options, run until SIGINT/SIGTERM.

Prints exactly one line on stdout once the socket is bound: "SIM LISTEN HOST PORT". Exit codes:
0 after a clean stop, 2 for bad options or unreadable fence files.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import signal
import sys

from .fences import FenceError
from .vehicle import DEFAULT_HOME, MockVehicle, VehicleConfig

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


def _prob(value: str) -> float:
    try:
        p = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
    if not 0.0 <= p <= 1.0:
        raise argparse.ArgumentTypeError(f"--loss must be in [0, 1], got {value}")
    return p


def _nonneg(value: str) -> float:
    try:
        x = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
    if not (math.isfinite(x) and x >= 0):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {value!r}")
    return x


def _positive(value: str) -> float:
    x = _nonneg(value)
    if x <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {value!r}")
    return x


def build_parser(prog: str = "python -m sim") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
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
    p.add_argument("-I", "--instance", type=int, default=0, metavar="N",
                   help="instance number: adds 10*N to the default --out port and to a non-zero --listen port")
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1); compid is always 1")
    p.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT,HDG",
                   help="home = EKF origin: degrees, degrees, metres AMSL, heading degrees (default %(default)s)")
    p.add_argument("--speedup", type=_positive, default=1.0, metavar="K",
                   help="simulated time runs K times faster than the wall clock (default 1)")
    p.add_argument("--fences", metavar="FILE",
                   help="fence file: GeoJSON, QGC .plan, QGC WPL 110 (5001-5004), local_ned scenario JSON, "
                        "or legacy 'lat lon' list; breaches are counted against it")
    p.add_argument("--log", metavar="FILE.jsonl", help="write the true state (10 Hz simulated) and events here")
    p.add_argument("--loss", type=_prob, default=0.0, metavar="P", help="drop each datagram (both ways) with probability P")
    p.add_argument("--latency", type=_nonneg, default=0.0, metavar="MS", help="delay each datagram (both ways) by MS ms")
    p.add_argument("--outage", type=_outage, metavar="START:DURATION",
                   help="link outage (both ways) from START for DURATION simulated seconds")
    p.add_argument("--reject-arm", action="store_true", help="fail every arming request (pre-arm check failure)")
    p.add_argument("--gps-glitch", type=_nonneg, metavar="T",
                   help="at simulated time T the reported position jumps 15 m N and E for 10 s (truth unchanged)")
    p.add_argument("--signing-key", type=_key, metavar="HEX", help="MAVLink 2 signing key (64 hex digits): sign outgoing")
    p.add_argument("--require-signing", action="store_true",
                   help="ignore unsigned COMMAND_*, SET_POSITION_TARGET_*, SET_MODE, MISSION_*, PARAM_SET")
    p.add_argument("--param", action="append", type=_param, default=[], metavar="NAME=VALUE",
                   help="set a parameter at boot (repeatable), e.g. --param FENCE_ENABLE=1")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault generator (default 0)")
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug) to stderr")
    return p


def config_from_args(ns: argparse.Namespace) -> VehicleConfig:
    offset = 10 * ns.instance
    if ns.out is None:
        port = 14540 if ns.dialect == "px4" else 14550
        outs: list[tuple[str, int]] = [("127.0.0.1", port + offset)]
    else:
        outs = [o for o in ns.out if o is not None]
    listen = ns.listen
    if listen is not None and listen[1] != 0:
        listen = (listen[0], listen[1] + offset)
    return VehicleConfig(
        dialect=ns.dialect, sysid=ns.sysid, home=ns.home, speedup=ns.speedup,
        out=tuple(outs) if outs else None, listen=listen, fences_path=ns.fences, log_path=ns.log,
        loss=ns.loss, latency_ms=ns.latency, outage=ns.outage, reject_arm=ns.reject_arm,
        gps_glitch_at_s=ns.gps_glitch, signing_key=ns.signing_key, require_signing=ns.require_signing,
        seed=ns.seed, params=dict(ns.param))


async def _serve(cfg: VehicleConfig) -> None:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    installed = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
            installed.append(sig)
        except (NotImplementedError, RuntimeError, ValueError):
            pass
    try:
        async with MockVehicle(cfg) as v:
            host, port = v.listen_address
            print(f"SIM LISTEN {host} {port}", flush=True)
            await stop.wait()
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)


def main(argv: list[str] | None = None, prog: str = "python -m sim") -> int:
    """Entry point; returns the process exit code (0 clean stop or --help, 2 bad options/files)."""
    parser = build_parser(prog)
    try:
        ns = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return int(exc.code or 0)
    level = logging.WARNING - 10 * min(ns.verbose, 2)
    logging.basicConfig(level=level, stream=sys.stderr, format="%(asctime)s sim %(levelname)s %(message)s")
    try:
        cfg = config_from_args(ns)
        if cfg.signing_key is None and ns.require_signing:
            raise ValueError("--require-signing needs --signing-key")
    except ValueError as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
    try:
        asyncio.run(_serve(cfg))
    except FenceError as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"sim: error: cannot open socket or log: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pass
    return 0
