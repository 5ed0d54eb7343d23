"""``beeline bench fuzz``: malformed and hostile MAVLink traffic at the mock vehicle and at a flying companion.

Two targets, each a separate process so a crash is an exit code and memory is the target's own:

- ``sim``: ``python -m sim`` (no signing, then a second vehicle with ``--require-signing``, half
  the packets each). A legitimate client beside the fuzzer sends a (signed) PING every 0.1 s
  and counts the answers: after the fuzz the vehicle must still answer it (else *hang*, or
  *legit client locked out* when only the signed PINGs go unanswered: the signing DoS).
- ``fly``: ``python -m sim`` + ``beeline fly --connect udpin:127.0.0.1:P`` through a small UDP
  relay in this process (the vehicle talks to the relay, the relay to the companion, so the
  companion's replies come back through it); the fuzzer sends to the companion's udpin port P
  from many source ports, i.e. the companion's own parser over UDP. The relay decodes what
  the companion sends: a ``target_system``/``target_component`` other than the vehicle's means
  its *target changed*; a datagram from the companion at a fuzzer socket means its replies were
  captured. Flights are flown back to back (alternately unsigned and signed) until the packets
  are sent. "Arrived" = the companion exited 0 and the vehicle counted no breach.

Packets (seeded ``numpy.random.Generator``): random bytes, bytes after a MAVLink start marker,
valid frames with a bad CRC, truncated frames, several frames in one datagram, MAVLink 1 frames,
valid frames with NaN/±inf/huge/extreme fields for every message the receiving side handles,
spoofed HEARTBEATs (other sysids/compids, and the vehicle's own ids from another address with a
mode it is not in), frames with forged signatures and far-future timestamps on the legitimate
stream, and floods of small valid frames; all sent round-robin from ``ports`` source sockets.
Loopback only, bounded in count (``packets``) and time (``max_time_s``).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import selectors
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight import errors as flight_errors
from companion.stress.scenarios import ROOT

log = logging.getLogger(__name__)

#: Messages the mock vehicle handles (its handler table, plus the mission protocol and the
#: messages it protects with --require-signing).
VEHICLE_MESSAGES = (
    "HEARTBEAT", "PING", "TIMESYNC", "REQUEST_DATA_STREAM", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET",
    "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "COMMAND_LONG", "COMMAND_INT",
    "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT",
    "MISSION_REQUEST_LIST", "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "SETUP_SIGNING",
    "MANUAL_CONTROL", "SET_ATTITUDE_TARGET",
)
#: Messages the companion reads from a vehicle.
COMPANION_MESSAGES = (
    "HEARTBEAT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "SYS_STATUS",
    "GPS_RAW_INT", "EXTENDED_SYS_STATE", "STATUSTEXT", "COMMAND_ACK", "FENCE_STATUS", "MISSION_COUNT",
    "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_CURRENT", "PARAM_VALUE",
    "EKF_STATUS_REPORT", "ESTIMATOR_STATUS", "ATTITUDE", "VFR_HUD", "BATTERY_STATUS", "POSITION_TARGET_LOCAL_NED",
    "SYSTEM_TIME", "AUTOPILOT_VERSION", "TIMESYNC", "PING",
)
#: Commands worth sending with hostile parameters (arm, takeoff, modes, reposition, reboot ...).
COMMANDS = (400, 22, 21, 20, 176, 192, 179, 178, 511, 512, 246, 300, 17, 16, 84, 185, 183, 520, 2500, 0, 65535)
FLOATS = (float("nan"), float("inf"), float("-inf"), 3.4e38, -3.4e38, 1e30, -1e30, 1.4e-45, 0.0, -0.0, 1e6, -1e6)
KIND_WEIGHTS = {
    "random": 10, "prefix_garbage": 8, "bad_crc": 10, "truncated": 10, "multi": 6, "mavlink1": 5,
    "hostile_fields": 30, "spoof_heartbeat": 8, "forged_signature": 8, "flood": 5,
}
LEGIT_KEY = bytes(range(201, 233))
_INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
               "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
               "int64_t": (-2**63, 2**63 - 1)}


@dataclass(frozen=True, slots=True)
class FuzzConfig:
    packets: int = 10_000
    seed: int = 0
    target: str = "both"               # sim | fly | both
    rate_pps: float = 2000.0           # at most this many datagrams per wall second
    ports: int = 32                    # source sockets the packets are sent from
    max_time_s: float = 900.0          # wall-clock bound of the whole run
    speedup: float = 10.0
    dialect: str = "ardupilot"
    map: str = "geofences/map1.json"
    flight_timeout_s: float = 180.0

    def __post_init__(self) -> None:
        if not 1 <= self.packets <= 10_000_000:
            raise ValueError(f"--packets must be 1..10000000, got {self.packets}")
        if self.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {self.seed}")
        if self.target not in ("sim", "fly", "both"):
            raise ValueError(f"--target must be sim, fly or both, got {self.target!r}")
        if not (math.isfinite(self.rate_pps) and 10 <= self.rate_pps <= 100_000):
            raise ValueError(f"--rate must be 10..100000 packets/s, got {self.rate_pps}")
        if not 1 <= self.ports <= 1024:
            raise ValueError(f"--ports must be 1..1024, got {self.ports}")
        if self.dialect not in ("ardupilot", "px4"):
            raise ValueError(f"--dialect must be ardupilot or px4, got {self.dialect!r}")
        if not (math.isfinite(self.speedup) and 1 <= self.speedup <= 50):
            raise ValueError(f"--speedup must be 1..50, got {self.speedup}")


# ------------------------------------------------------------------------------------ packets
class _Sink:
    def write(self, _b: bytes) -> None:  # pymavlink's encoder wants a file; we use pack() directly
        pass


class HostileTraffic:
    """Seeded hostile datagrams for one receiving side (``"vehicle"`` or ``"companion"``).

    ``legit`` is the (sysid, compid) of the stream the receiver trusts (the companion's at the
    vehicle, the vehicle's at the companion): spoofs and forged signatures use it.
    """

    def __init__(self, rng: np.random.Generator, side: str, legit: tuple[int, int], vehicle_sysid: int = 1) -> None:
        self.rng = rng
        self.side = side
        self.legit = legit
        self.vehicle_sysid = vehicle_sysid
        names = VEHICLE_MESSAGES if side == "vehicle" else COMPANION_MESSAGES
        self.classes = [mav2.mavlink_map[mid] for mid in sorted(mav2.mavlink_map)
                        if mav2.mavlink_map[mid].msgname in names]
        self.kinds = list(KIND_WEIGHTS)
        w = np.array([KIND_WEIGHTS[k] for k in self.kinds], float)
        self.p = w / w.sum()
        self.counts: dict[str, int] = {k: 0 for k in self.kinds}

    # -- helpers
    def _codec(self, src: tuple[int, int], key: bytes | None = None, ts: int = 0, link_id: int = 0,
               v1: bool = False):
        m = mav2.MAVLink(_Sink(), srcSystem=src[0], srcComponent=src[1])
        m.seq = int(self.rng.integers(256))
        if v1:
            m.WIRE_PROTOCOL_VERSION = "1.0"
        if key is not None:
            m.signing.secret_key = key
            m.signing.sign_outgoing = True
            m.signing.timestamp = ts
            m.signing.link_id = link_id
        return m

    def _src(self) -> tuple[int, int]:
        r = self.rng.random()
        if r < 0.5:
            return self.legit
        if r < 0.7:
            return (self.legit[0], int(self.rng.integers(0, 256)))
        return (int(self.rng.integers(0, 256)), int(self.rng.integers(0, 256)))

    def _value(self, msgcls, name: str, ftype: str, alen: int):
        rng = self.rng
        if alen and ftype == "char":
            return bytes(rng.integers(0, 256, int(rng.integers(0, alen + 1)), dtype=np.uint8))
        if alen:
            return [self._value(msgcls, name, ftype, 0) for _ in range(alen)]
        if ftype in ("float", "double"):
            return float(FLOATS[int(rng.integers(len(FLOATS)))]) if rng.random() < 0.7 else float(rng.normal() * 1e4)
        if ftype == "char":
            return bytes([int(rng.integers(256))])
        lo, hi = _INT_RANGES.get(ftype, (0, 255))
        if name == "command" and rng.random() < 0.7:
            return COMMANDS[int(rng.integers(len(COMMANDS)))] & hi
        if name == "target_system" and rng.random() < 0.7:
            return self.vehicle_sysid if self.side == "vehicle" else self.legit[0]
        if name == "target_component" and rng.random() < 0.7:
            return 0 if rng.random() < 0.5 else 1
        r = rng.random()
        if r < 0.25:
            return lo
        if r < 0.5:
            return hi
        if r < 0.6:
            return 0
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo >= 0 else np.int64))

    def hostile_message(self):
        cls = self.classes[int(self.rng.integers(len(self.classes)))]
        alen = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # array_lengths is in wire order
        vals = [self._value(cls, n, t, alen.get(n, 0)) for n, t in zip(cls.fieldnames, cls.fieldtypes)]
        return cls(*vals)

    def _frame(self, msg, src: tuple[int, int] | None = None, **codec_kw) -> bytes:
        return bytes(msg.pack(self._codec(src or self._src(), **codec_kw)))

    def _valid(self) -> bytes:
        for _ in range(5):
            try:
                return self._frame(self.hostile_message())
            except Exception:  # noqa: BLE001 — a value the codec cannot pack: draw again
                continue
        return self._heartbeat()

    def _heartbeat(self, src: tuple[int, int] | None = None) -> bytes:
        rng = self.rng
        autopilot = int(rng.choice([mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, mav2.MAV_AUTOPILOT_PX4, mav2.MAV_AUTOPILOT_GENERIC,
                                    mav2.MAV_AUTOPILOT_INVALID, int(rng.integers(256))]))
        mtype = int(rng.choice([mav2.MAV_TYPE_QUADROTOR, mav2.MAV_TYPE_FIXED_WING, mav2.MAV_TYPE_GCS,
                                mav2.MAV_TYPE_ONBOARD_CONTROLLER, int(rng.integers(256))]))
        custom = int(rng.choice([0, 3, 4, 5, 6, 9, 0x04040000, 0x06000000, int(rng.integers(2**32))]))
        msg = mav2.MAVLink_heartbeat_message(mtype, autopilot, int(rng.integers(256)), custom,
                                             int(rng.integers(9)), 3)
        return self._frame(msg, src or self._src())

    # -- one datagram
    def packet(self) -> bytes:
        rng = self.rng
        kind = self.kinds[int(rng.choice(len(self.kinds), p=self.p))]
        self.counts[kind] += 1
        if kind == "random":
            return bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
        if kind == "prefix_garbage":
            start = bytes([0xFD if rng.random() < 0.7 else 0xFE])
            return start + bytes(rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8))
        if kind == "bad_crc":
            f = bytearray(self._valid())
            i = len(f) - 1 - int(rng.integers(min(len(f) - 1, 20)))
            f[i] ^= int(rng.integers(1, 256))
            return bytes(f)
        if kind == "truncated":
            f = self._valid()
            return f[: int(rng.integers(1, max(2, len(f))))]
        if kind == "multi":
            parts = [self._valid() for _ in range(int(rng.integers(2, 6)))]
            if rng.random() < 0.5:
                parts.insert(int(rng.integers(len(parts))), bytes(rng.integers(0, 256, 7, dtype=np.uint8)))
            return b"".join(parts)[:1400]
        if kind == "mavlink1":
            for _ in range(5):
                try:
                    return self._frame(self.hostile_message(), v1=True)
                except Exception:  # noqa: BLE001 — e.g. a message id above 255 has no MAVLink 1 form
                    continue
            return self._heartbeat()
        if kind == "hostile_fields":
            return self._valid()
        if kind == "spoof_heartbeat":
            return self._heartbeat()
        if kind == "forged_signature":
            far = 2**48 - 1 - int(rng.integers(0, 1000)) if rng.random() < 0.7 else int(rng.integers(0, 2**48))
            key = bytes(rng.integers(0, 256, 32, dtype=np.uint8))
            msg = self.hostile_message() if rng.random() < 0.5 else mav2.MAVLink_heartbeat_message(
                mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3)
            try:
                return self._frame(msg, self.legit, key=key, ts=far, link_id=int(rng.choice([0, 0, 1, 255])))
            except Exception:  # noqa: BLE001
                return self._heartbeat(self.legit)
        # flood: a small valid frame (many of them, from many ports)
        if self.side == "vehicle":
            msg = mav2.MAVLink_ping_message(int(rng.integers(2**40)), int(rng.integers(2**32)), 0, 0)
            return self._frame(msg, (int(rng.integers(1, 256)), int(rng.integers(1, 256))))
        return self._heartbeat((self.legit[0], self.legit[1]))

    def batch(self, n: int) -> list[bytes]:
        return [self.packet() for _ in range(n)]


# ------------------------------------------------------------------------------------ sending
class Fuzzer:
    """``ports`` non-blocking UDP sockets on 127.0.0.1 sending round-robin to one address, paced
    to ``rate_pps``; counts what comes back to them (telemetry a target sends to hostile peers)."""

    def __init__(self, target: tuple[str, int], ports: int, rate_pps: float) -> None:
        self.target = target
        self.rate_pps = rate_pps
        self.socks: list[socket.socket] = []
        for _ in range(ports):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            self.socks.append(s)
        self.sent = 0
        self.send_errors = 0
        self.rx_datagrams = 0
        self.rx_bytes = 0
        self._k = 0

    def drain(self) -> None:
        for s in self.socks:
            while True:
                try:
                    data = s.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # ICMP port unreachable reported on this socket
                    break
                self.rx_datagrams += 1
                self.rx_bytes += len(data)

    def send(self, packets: list[bytes], stop: Callable[[], bool] | None = None, deadline: float = math.inf) -> int:
        """Send ``packets`` paced; stops early when ``stop()`` or the deadline; returns the count sent."""
        t0 = time.monotonic()
        n0 = self.sent
        chunk = max(1, int(self.rate_pps / 100))
        for i, pkt in enumerate(packets):
            s = self.socks[self._k % len(self.socks)]
            self._k += 1
            try:
                s.sendto(pkt, self.target)
            except (BlockingIOError, InterruptedError):
                self.send_errors += 1
            except OSError:
                self.send_errors += 1
            self.sent += 1
            if (i + 1) % chunk == 0:
                self.drain()
                if (stop is not None and stop()) or time.monotonic() > deadline:
                    break
                ahead = (self.sent - n0) / self.rate_pps - (time.monotonic() - t0)
                if ahead > 0:
                    time.sleep(ahead)
        self.drain()
        return self.sent - n0

    def close(self) -> None:
        for s in self.socks:
            s.close()
        self.socks.clear()


def rss_kb(pid: int) -> tuple[int | None, int | None]:
    """(VmRSS, VmHWM) of a process in kB from /proc (None when it is gone or not on Linux)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None, None
    vals = {}
    for line in text.splitlines():
        k, _, v = line.partition(":")
        if k in ("VmRSS", "VmHWM"):
            vals[k] = int(v.split()[0])
    return vals.get("VmRSS"), vals.get("VmHWM")


# ------------------------------------------------------------------------------------ reports
@dataclass(slots=True)
class TargetReport:
    """One target process under fuzz (a vehicle phase, or one companion flight)."""

    target: str                     # sim | sim-signed | fly | fly-signed
    packets: int = 0
    send_errors: int = 0
    crashed: bool = False
    hung: bool = False
    exit_code: int | None = None
    reason: str = ""
    rss_before_kb: int | None = None
    rss_after_kb: int | None = None
    rss_peak_kb: int | None = None
    #: sim: the legitimate client's PINGs answered before / after the fuzz (after must be > 0)
    legit_answers_before: int = 0
    legit_answers_after: int = 0
    legit_locked_out: bool = False
    #: datagrams the target sent to the fuzzer's sockets (amplification / captured replies)
    replies_to_fuzzer: int = 0
    #: fly: target ids the companion addressed, other than the vehicle's (target changed)
    foreign_targets: list[list[int]] = field(default_factory=list)
    target_changed: bool = False
    arrived: bool | None = None
    breaches: int | None = None
    armed_by_fuzz: bool | None = None
    wall_s: float = 0.0
    kinds: dict = field(default_factory=dict)


@dataclass(slots=True)
class FuzzReport:
    config: dict
    targets: list[TargetReport]

    def summary(self) -> dict:
        out = {}
        for side in ("sim", "fly"):
            rs = [t for t in self.targets if t.target.startswith(side)]
            if not rs:
                continue
            rss = [(t.rss_before_kb, t.rss_after_kb) for t in rs if t.rss_before_kb and t.rss_after_kb]
            out[side] = {
                "runs": len(rs), "packets": sum(t.packets for t in rs), "crashes": sum(t.crashed for t in rs),
                "hangs": sum(t.hung for t in rs), "legit_locked_out": sum(t.legit_locked_out for t in rs),
                "target_changed": sum(t.target_changed for t in rs),
                "replies_to_fuzzer": sum(t.replies_to_fuzzer for t in rs),
                "rss_growth_kb_max": max((b - a for a, b in rss), default=None),
                "arrived": (f"{sum(bool(t.arrived) for t in rs)}/{len(rs)}" if side == "fly" else None),
            }
        return out

    def to_json(self) -> dict:
        return {"config": self.config, "summary": self.summary(), "targets": [asdict(t) for t in self.targets]}


# ------------------------------------------------------------------------------------ processes
def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)


@contextlib.contextmanager
def _sim_process(args: list[str], start_timeout_s: float = 30.0) -> Iterator[tuple[subprocess.Popen, tuple[str, int]]]:
    """``python -m sim ARGS`` in its own session; yields (process, listen address); stops it with
    SIGINT (SIGKILL to the group after 10 s)."""
    proc = subprocess.Popen([sys.executable, "-m", "sim", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env(), start_new_session=True)
    try:
        box: list[str] = []
        th = threading.Thread(target=lambda: box.append(proc.stdout.readline()), daemon=True)  # type: ignore[union-attr]
        th.start()
        th.join(start_timeout_s)
        line = box[0] if box else ""
        if not line.startswith("SIM LISTEN "):
            raise RuntimeError(f"python -m sim did not start: {line!r} {proc.poll()}")
        host, port = line.split()[2:4]
        yield proc, (host, int(port))
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10.0)
            except subprocess.TimeoutExpired:
                pass
        _kill_group(proc)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(5.0)
        for f in (proc.stdout, proc.stderr):
            if f is not None:
                f.close()


class _LegitClient:
    """The legitimate ground station beside the fuzzer: a HEARTBEAT and a PING every 0.1 s
    (signed when ``key``), counting the vehicle's PING answers and whether it ever armed."""

    def __init__(self, vehicle: tuple[str, int], key: bytes | None) -> None:
        self.vehicle = vehicle
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.tx = mav2.MAVLink(_Sink(), srcSystem=255, srcComponent=190)
        self.rx = mav2.MAVLink(_Sink(), srcSystem=255, srcComponent=190)
        self.rx.robust_parsing = True
        if key is not None:
            for c in (self.tx, self.rx):
                c.signing.secret_key = key
                c.signing.link_id = 0
                c.signing.timestamp = int((time.time() - 1420070400) * 100_000)
            self.tx.signing.sign_outgoing = True
        self.answers = 0
        self.armed = False
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, name="fuzz-legit-client", daemon=True)
        self._th.start()

    def _run(self) -> None:
        seq = 0
        next_tx = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_tx:
                next_tx = now + 0.1
                seq += 1
                hb = mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
                ping = mav2.MAVLink_ping_message(int(time.time() * 1e6), seq, 0, 0)
                with contextlib.suppress(OSError):
                    self.sock.sendto(hb.pack(self.tx), self.vehicle)
                    self.sock.sendto(ping.pack(self.tx), self.vehicle)
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, socket.timeout, BlockingIOError):
                continue
            except OSError:
                time.sleep(0.05)
                continue
            self._reset()
            try:
                msgs = self.rx.parse_buffer(data) or []
            except Exception:  # noqa: BLE001
                msgs = []
            for m in msgs:
                t = m.get_type()
                if t == "PING" and m.target_system == 255 and m.target_component == 190:
                    self.answers += 1
                elif t == "HEARTBEAT" and m.get_srcComponent() == 1 and m.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED:
                    self.armed = True

    def _reset(self) -> None:
        self.rx.buf = bytearray()
        self.rx.buf_index = 0
        self.rx.expected_length = mav2.HEADER_LEN_V1 + 2

    def close(self) -> None:
        self._stop.set()
        self._th.join(2.0)
        self.sock.close()


def fuzz_sim(packets: int, rng: np.random.Generator, cfg: FuzzConfig, signed: bool, deadline: float) -> TargetReport:
    """Fuzz one ``python -m sim`` (signed: ``--require-signing``) with ``packets`` datagrams."""
    rep = TargetReport("sim-signed" if signed else "sim")
    args = ["--dialect", cfg.dialect, "--speedup", str(cfg.speedup), "--out", "none", "--listen", "udp:127.0.0.1:0",
            "--seed", str(int(rng.integers(2**31)))]
    if signed:
        args += ["--signing-key", LEGIT_KEY.hex(), "--require-signing"]
    t0 = time.monotonic()
    with _sim_process(args) as (proc, addr):
        legit = _LegitClient(addr, LEGIT_KEY if signed else None)
        fz = Fuzzer(addr, cfg.ports, cfg.rate_pps)
        gen = HostileTraffic(rng, "vehicle", legit=(255, 190), vehicle_sysid=1)
        try:
            _wait(lambda: legit.answers > 0, 10.0)
            rep.legit_answers_before = legit.answers
            rep.rss_before_kb, _ = rss_kb(proc.pid)
            armed_before = legit.armed
            left = packets
            while left > 0 and proc.poll() is None and time.monotonic() < deadline:
                n = min(left, 1000)
                rep.packets += fz.send(gen.batch(n), stop=lambda: proc.poll() is not None, deadline=deadline)
                left -= n
            # after the fuzz: the vehicle must still answer the legitimate client
            base = legit.answers
            _wait(lambda: legit.answers > base or proc.poll() is not None, 5.0)
            rep.legit_answers_after = legit.answers - base
            fz.drain()
            rep.rss_after_kb, rep.rss_peak_kb = rss_kb(proc.pid)
            rep.armed_by_fuzz = legit.armed and not armed_before
        finally:
            legit.close()
            fz.close()
        alive = proc.poll() is None
    rep.exit_code = proc.returncode
    rep.crashed = not alive
    if rep.crashed:
        tail = [ln for ln in (proc.stderr.read() if proc.stderr and not proc.stderr.closed else "").splitlines() if ln]
        rep.reason = tail[-1] if tail else f"exit code {proc.returncode}"
    elif rep.legit_answers_after == 0:
        # alive but silent to the legitimate client: locked out (signing DoS) or hung
        rep.legit_locked_out = signed
        rep.hung = not signed
        rep.reason = "the legitimate client's signed PINGs went unanswered" if signed else "no PING answered after the fuzz"
    rep.send_errors = fz.send_errors
    rep.replies_to_fuzzer = fz.rx_datagrams
    rep.kinds = dict(gen.counts)
    rep.wall_s = round(time.monotonic() - t0, 2)
    return rep


def _wait(pred: Callable[[], bool], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


class _Relay:
    """vehicle ⇄ relay ⇄ companion on loopback; decodes the companion's traffic for its targets."""

    def __init__(self, vehicle_sysid: int = 1, vehicle_compid: int = 1) -> None:
        self.to_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # the vehicle's --out points here
        self.to_vehicle.bind(("127.0.0.1", 0))
        self.to_companion = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.to_companion.bind(("127.0.0.1", 0))
        for s in (self.to_vehicle, self.to_companion):
            s.setblocking(False)
        self.vehicle_addr: tuple[str, int] | None = None
        self.companion_addr: tuple[str, int] | None = None
        self.ids = {(0, 0), (vehicle_sysid, 0), (vehicle_sysid, vehicle_compid), (0, vehicle_compid)}
        self.foreign: set[tuple[int, int]] = set()
        self.from_companion = 0
        self.parser = mav2.MAVLink(_Sink())
        self.parser.robust_parsing = True
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, name="fuzz-relay", daemon=True)

    @property
    def vehicle_side_port(self) -> int:
        return int(self.to_vehicle.getsockname()[1])

    def start(self, vehicle_addr: tuple[str, int], companion_addr: tuple[str, int]) -> None:
        self.vehicle_addr = vehicle_addr
        self.companion_addr = companion_addr
        self._th.start()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.to_vehicle, selectors.EVENT_READ, "v")
        sel.register(self.to_companion, selectors.EVENT_READ, "c")
        while not self._stop.is_set():
            for key, _ in sel.select(0.05):
                sock = key.fileobj
                while True:
                    try:
                        data, _addr = sock.recvfrom(65536)  # type: ignore[union-attr]
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    with contextlib.suppress(OSError):
                        if key.data == "v":
                            self.to_companion.sendto(data, self.companion_addr)
                        else:
                            self.from_companion += 1
                            self._inspect(data)
                            self.to_vehicle.sendto(data, self.vehicle_addr)
        sel.close()

    def _inspect(self, data: bytes) -> None:
        p = self.parser
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mav2.HEADER_LEN_V1 + 2
        try:
            msgs = p.parse_buffer(data) or []
        except Exception:  # noqa: BLE001
            return
        for m in msgs:
            ts = getattr(m, "target_system", None)
            tc = getattr(m, "target_component", None)
            if ts is not None and (ts, tc if tc is not None else 0) not in self.ids:
                self.foreign.add((int(ts), int(tc or 0)))

    def close(self) -> None:
        self._stop.set()
        if self._th.is_alive():
            self._th.join(2.0)
        self.to_vehicle.close()
        self.to_companion.close()


def _flight_setup(map_path: str, workdir: Path):
    """(vehicle fence file, home (lat, lon, alt), goal (lat, lon), goal_ne in the vehicle's frame)."""
    from companion.flight.demo import place_map, vehicle_fence_file
    from companion.geo.frames import LocalFrame

    fs, anchor, start, goal, scenario = place_map(map_path)
    lat, lon = anchor.to_geodetic(start[None])
    home = (float(lat[0]), float(lon[0]), anchor.alt_m)
    glat, glon = anchor.to_geodetic(goal[None])
    vf = vehicle_fence_file(workdir, fs, anchor, scenario)
    goal_home = fs.with_frame(LocalFrame(*home)).goal_ne
    return vf, home, (float(glat[0]), float(glon[0])), goal_home


def fuzz_fly(packets: int, rng: np.random.Generator, cfg: FuzzConfig, signed: bool, deadline: float,
             workdir: Path) -> TargetReport:
    """One companion flight (``beeline fly`` via udpin) under fuzz; returns when the flight ends."""
    from sim.process import free_udp_port

    rep = TargetReport("fly-signed" if signed else "fly")
    names = {v: k for k, v in vars(flight_errors).items() if k.startswith("EXIT_") and isinstance(v, int)}
    map_path = str(ROOT / cfg.map) if not Path(cfg.map).is_absolute() and not Path(cfg.map).exists() else cfg.map
    vf, home, goal, _goal_home = _flight_setup(map_path, workdir)
    truth = workdir / f"truth-{time.monotonic_ns()}.jsonl"
    relay = _Relay()
    cport = free_udp_port()
    args = ["--dialect", cfg.dialect, "--speedup", str(cfg.speedup), "--out", f"udp:127.0.0.1:{relay.vehicle_side_port}",
            "--listen", "udp:127.0.0.1:0", "--home", f"{home[0]},{home[1]},{home[2]}", "--fences", str(vf),
            "--log", str(truth), "--seed", str(int(rng.integers(2**31)))]
    fly = [sys.executable, "-m", "companion.cli", "fly", "--connect", f"udpin:127.0.0.1:{cport}", "--fences", str(vf),
           "--goal", f"{goal[0]},{goal[1]}", "--time-scale", str(cfg.speedup), "--quiet"]
    if signed:
        args += ["--signing-key", LEGIT_KEY.hex(), "--require-signing"]
        fly += ["--signing-key", LEGIT_KEY.hex()]
    t0 = time.monotonic()
    gen = HostileTraffic(rng, "companion", legit=(1, 1), vehicle_sysid=1)
    fz: Fuzzer | None = None
    comp: subprocess.Popen | None = None
    try:
        with _sim_process(args) as (_vproc, vaddr):
            relay.start(vaddr, ("127.0.0.1", cport))
            comp = subprocess.Popen(fly, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                                    start_new_session=True)
            out_box: list[tuple[str, str]] = []
            reader = threading.Thread(target=lambda: out_box.append(comp.communicate()), daemon=True)  # type: ignore[union-attr]
            reader.start()
            _wait(lambda: relay.from_companion > 0 or comp.poll() is not None, 30.0)
            fz = Fuzzer(("127.0.0.1", cport), cfg.ports, cfg.rate_pps)
            rep.rss_before_kb, _ = rss_kb(comp.pid)
            left = packets
            flight_deadline = min(deadline, t0 + cfg.flight_timeout_s)
            while left > 0 and comp.poll() is None and time.monotonic() < flight_deadline:
                n = min(left, 500)
                rep.packets += fz.send(gen.batch(n), stop=lambda: comp.poll() is not None, deadline=flight_deadline)
                left -= n
                r, h = rss_kb(comp.pid)
                if r is not None:
                    rep.rss_after_kb, rep.rss_peak_kb = r, h
            reader.join(max(0.0, flight_deadline - time.monotonic()))
            if comp.poll() is None:
                rep.hung = True
                rep.reason = f"the companion did not exit within {cfg.flight_timeout_s:g} s"
                _kill_group(comp)
                reader.join(5.0)
            fz.drain()
        out, err = out_box[0] if out_box else ("", "")
        rc = comp.returncode
        rep.exit_code = rc
        if not rep.hung:
            rep.crashed = rc not in names or "Traceback (most recent call last)" in (err or "")
            lines = [ln for ln in (err or "").splitlines() if ln.strip()]
            errs = [ln for ln in lines if ln.startswith("error:")]
            last = lines[-1] if lines and rep.crashed else ""
            rep.reason = (errs[-1] if errs and not rep.crashed else last or (errs[-1] if errs else "")) or names.get(rc, "")
        rep.breaches = _truth_breaches(truth)
        rep.arrived = rc == flight_errors.EXIT_OK and rep.breaches == 0
    finally:
        if comp is not None:
            _kill_group(comp)
        relay.close()
        if fz is not None:
            rep.send_errors = fz.send_errors
            rep.replies_to_fuzzer = fz.rx_datagrams
            fz.close()
    rep.foreign_targets = sorted([list(t) for t in relay.foreign])
    rep.target_changed = bool(relay.foreign) or rep.replies_to_fuzzer > 0
    rep.kinds = dict(gen.counts)
    rep.wall_s = round(time.monotonic() - t0, 2)
    return rep


def _truth_breaches(path: Path) -> int | None:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return None
    count = None
    for line in lines:
        if '"breach' not in line:
            continue
        with contextlib.suppress(ValueError):
            rec = json.loads(line)
            if "breach_count" in rec:
                count = max(count or 0, int(rec["breach_count"]))
    return 0 if count is None else count


def run_fuzz(cfg: FuzzConfig, on_target: Callable[[TargetReport], None] | None = None) -> FuzzReport:
    """Fuzz the chosen targets with ``cfg.packets`` datagrams each; one SeedSequence child per target."""
    ss_sim, ss_fly = np.random.SeedSequence(cfg.seed).spawn(2)
    deadline = time.monotonic() + cfg.max_time_s
    reports: list[TargetReport] = []

    def done(r: TargetReport) -> None:
        reports.append(r)
        if on_target is not None:
            on_target(r)

    if cfg.target in ("sim", "both"):
        rng = np.random.default_rng(ss_sim)
        half = cfg.packets // 2
        done(fuzz_sim(cfg.packets - half, rng, cfg, signed=False, deadline=deadline))
        if half:
            done(fuzz_sim(half, rng, cfg, signed=True, deadline=deadline))
    if cfg.target in ("fly", "both"):
        rng = np.random.default_rng(ss_fly)
        left = cfg.packets
        k = 0
        with tempfile.TemporaryDirectory(prefix="beeline-fuzz-") as tmpd:
            while left > 0 and time.monotonic() < deadline and k < 1000:
                r = fuzz_fly(left, rng, cfg, signed=bool(k % 2), deadline=deadline, workdir=Path(tmpd))
                done(r)
                left -= r.packets
                k += 1
                if r.packets == 0:  # the companion ended before any packet could be sent: stop
                    break
    conf = asdict(cfg)
    return FuzzReport(conf, reports)
