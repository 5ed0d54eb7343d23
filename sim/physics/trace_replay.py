"""Replay a recorded autopilot trace's setpoints into the mock's horizontal motion.

A trace (tests/data/traces/, recorded from ArduCopter SITL and PX4 SIH; JSON lines: a header
with the parameters read back, then ``setpoint`` and ``position`` records on the vehicle's
clock) is replayed from its first position: the same setpoints at the same vehicle times, with
the vehicle's own parameters. :func:`compare` returns the figures the fidelity test and
docs/sim.md state tolerances for: position error (RMS, max), peak speed, time to 90 % of a step,
overshoot, stopping distance, and the corner's deviation on the L routes.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .horizontal import motion_for
from .position_control import PX4_NAVIGATOR_REACTION_S, HorizontalTarget, PX4Gains
from .shaper import stopping_point
from .wind import Wind, WindConfig

POS_ONLY_MASK_BITS = 0b111000  # velocity ignored
DT_S = 0.02
#: ArduCopter BRAKE's deceleration (config.h BRAKE_MODE_DECEL_RATE, 750 cm/s²)
BRAKE_MODE_DECEL_MPS2 = 7.5


@dataclass(frozen=True)
class Trace:
    """One recorded trace: its header, setpoints (t, mask, x, y, vx, vy) and positions (t, x, y, vx, vy)."""

    name: str
    dialect: str
    header: dict[str, Any]
    setpoints: np.ndarray
    positions: np.ndarray
    t_cmd: float | None = None

    @property
    def mode_change(self) -> tuple[float, str] | None:
        """(time, mode) of the trace's switch out of GUIDED / OFFBOARD, if it has one."""
        h = self.header
        if self.dialect == "ardupilot" and "BRAKE" in str(h.get("what", "")) and "t_cmd" in h:
            return float(h["t_cmd"]), "BRAKE"
        for key, mode in (("loiter_cmd", "AUTO.LOITER"), ("land_cmd", "AUTO.LAND")):
            if isinstance(h.get(key), dict):
                return float(h[key]["t"]), mode
        return None

    @property
    def params(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.header.get("params", {}).items() if isinstance(v, (int, float))}

    @property
    def wind(self) -> WindConfig | None:
        w = self.header.get("wind")
        if self.dialect == "ardupilot" and isinstance(w, dict) and w.get("SIM_WIND_SPD"):
            return WindConfig(float(w["SIM_WIND_SPD"]), float(w.get("SIM_WIND_DIR", 0.0)), 0.0, ref_alt_m=0.0)
        p = self.params
        if self.dialect == "ardupilot" and self.name.startswith("wind") and p.get("SIM_WIND_SPD"):
            return WindConfig(p["SIM_WIND_SPD"], p.get("SIM_WIND_DIR", 0.0), 0.0, ref_alt_m=0.0)
        return None


def load_trace(path: Path) -> Trace:
    """Read one trace file (the dialect from its header's ``autopilot``)."""
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    sps: list[tuple[float, ...]] = []
    pos: list[tuple[float, ...]] = []
    for line in lines[1:]:
        r = json.loads(line)
        kind = r.get("kind")
        if kind == "setpoint":
            sps.append((r["t"], r["type_mask"], r["x"], r["y"], r.get("vx", 0.0), r.get("vy", 0.0)))
        elif kind == "position":
            pos.append((r["t"], r["x"], r["y"], r["vx"], r["vy"]))
        elif kind == "mark" and r.get("what") == "step commanded":
            header.setdefault("t_cmd", r["t"])
    dialect = "px4" if "PX4" in str(header.get("autopilot", "")) else "ardupilot"
    t_cmd = header.get("t_cmd")
    if t_cmd is None and sps:
        t_cmd = sps[0][0]
    return Trace(header.get("name") or header.get("trace") or path.stem, dialect, header,
                 np.array(sps, dtype=float).reshape(-1, 6), np.array(pos, dtype=float).reshape(-1, 5),
                 None if t_cmd is None else float(t_cmd))


def replay(trace: Trace, wind: WindConfig | None = None, seed: int = 0) -> np.ndarray:
    """The mock's track (t, x, y, vx, vy) at the trace's position times, from its first position."""
    pos = trace.positions
    t0, x0, y0, vx0, vy0 = pos[0]
    wcfg = wind if wind is not None else trace.wind
    w = Wind(wcfg, np.random.default_rng(seed), DT_S) if wcfg is not None else None
    motion = motion_for(trace.dialect, trace.params, w, DT_S)
    target = HorizontalTarget(float(x0), float(y0))
    t_target = float(t0)
    sps = trace.setpoints
    i_sp = 0
    change = trace.mode_change
    n, e, vn, ve = float(x0), float(y0), float(vx0), float(vy0)
    out = np.empty((len(pos), 5))
    t = float(t0)
    j = 0
    while j < len(pos):
        while j < len(pos) and pos[j, 0] <= t + 1e-9:
            out[j] = (pos[j, 0], n, e, vn, ve)  # the state at the last step at or before the sample
            j += 1
        if change is not None and change[0] <= t + 1e-9:
            target = mode_target(trace.dialect, change[1], trace.params, n, e, vn, ve)
            change = None
            i_sp = len(sps)  # the autopilot's own mode flies now: no more setpoints taken
        while i_sp < len(sps) and sps[i_sp, 0] <= t + 1e-9:
            _, mask, x, y, vx, vy = sps[i_sp]
            use_vel = (int(mask) & POS_ONLY_MASK_BITS) == 0
            target = HorizontalTarget(float(x), float(y), float(vx) if use_vel else 0.0,
                                      float(vy) if use_vel else 0.0, t_set_s=float(sps[i_sp, 0]))
            t_target = float(sps[i_sp, 0])
            i_sp += 1
        n, e, vn, ve = motion.step(target, n, e, vn, ve, target_age_s=t - t_target)
        t += DT_S
    return out


def mode_target(dialect: str, mode: str, params: dict[str, float], n: float, e: float, vn: float,
                ve: float) -> HorizontalTarget:
    """The horizontal target a mode switch at state (n, e, vn, ve) gives: ArduCopter BRAKE stops
    the velocity at 7.5 m/s² (ModeBrake); PX4's AUTO.LOITER / AUTO.LAND smooth towards the point
    where a stop at MPC_ACC_HOR / MPC_JERK_AUTO ends (the navigator's hold / land point)."""
    if dialect == "ardupilot" and mode == "BRAKE":
        return HorizontalTarget(n, e, 0.0, 0.0, velocity_only=True, accel_mps2=BRAKE_MODE_DECEL_MPS2, reinit=True)
    if dialect == "px4":
        g = PX4Gains.from_params(params)
        hn, he = stopping_point(n, e, vn, ve, g.accel_mps2, g.jerk_mps3, PX4_NAVIGATOR_REACTION_S)
        return HorizontalTarget(hn, he, smooth=True)
    return HorizontalTarget(n, e)


@dataclass
class Figures:
    """What a track shows, the figures compared between the recording and the mock."""

    peak_speed_mps: float
    t90_s: float | None = None
    overshoot_m: float | None = None
    stopping_m: float | None = None
    corner_wide_m: float | None = None
    corner_cut_m: float | None = None
    arrival_s: float | None = None
    extra: dict[str, float] = field(default_factory=dict)


def _speed(track: np.ndarray) -> np.ndarray:
    return np.hypot(track[:, 3], track[:, 4])


def figures(trace: Trace, track: np.ndarray) -> Figures:
    """The figures of one track (recorded or replayed) of this trace's manoeuvre."""
    h = trace.header
    f = Figures(peak_speed_mps=float(_speed(track).max()))
    t = track[:, 0]
    if "step_m" in h and trace.t_cmd is not None:
        k0 = int(np.searchsorted(t, trace.t_cmd))
        start = track[k0, 1:3]
        after = trace.setpoints[trace.setpoints[:, 0] >= trace.t_cmd - 1e-6]
        tx, ty = (after if len(after) else trace.setpoints)[0, 2:4]
        axis = np.array([tx, ty]) - start
        length = float(np.hypot(*axis))
        u = axis / length
        along = (track[k0:, 1:3] - start) @ u
        past = np.nonzero(along >= 0.9 * length)[0]
        f.t90_s = float(t[k0 + past[0]] - trace.t_cmd) if len(past) else None
        f.overshoot_m = max(0.0, float(along.max() - length))
    route = h.get("route_ne") or h.get("route_ned")
    if route is not None:
        r = np.array(route, dtype=float)[:, :2]
        corner = r[1]
        # wide: beyond the corner along leg 1's direction; cut: inside the turn
        d1 = (r[1] - r[0]) / np.linalg.norm(r[1] - r[0])
        d2 = (r[2] - r[1]) / np.linalg.norm(r[2] - r[1])
        rel = track[:, 1:3] - corner
        f.corner_wide_m = max(0.0, float((rel @ d1).max()))
        dist_to_corner = np.hypot(rel[:, 0], rel[:, 1])
        f.corner_cut_m = float(dist_to_corner.min())
        end = r[-1]
        d_end = np.hypot(track[:, 1] - end[0], track[:, 2] - end[1])
        near = np.nonzero(d_end <= 1.0)[0]
        if len(trace.setpoints) and len(near):
            f.arrival_s = float(t[near[0]] - trace.setpoints[0, 0])
        # past the end of leg 2 (on along d2 beyond the end)
        f.extra["past_end_m"] = max(0.0, float(((track[:, 1:3] - end) @ d2).max()))
    brake_t = None
    if "v_at_cmd_mps" in h and trace.t_cmd is not None:
        brake_t = trace.t_cmd
    else:
        for key in ("brake_cmd", "loiter_cmd", "land_cmd"):
            bc = h.get(key)
            if isinstance(bc, dict) and "t" in bc:
                brake_t = float(bc["t"])
    if brake_t is not None:
        k0 = int(np.searchsorted(t, brake_t))
        start = track[k0, 1:3]
        v0 = track[k0, 3:5]
        u = v0 / max(1e-9, float(np.hypot(*v0)))
        f.stopping_m = float(((track[k0:, 1:3] - start) @ u).max())
    return f


def errors(recorded: np.ndarray, replayed: np.ndarray) -> tuple[float, float]:
    """Horizontal position error of the replay against the recording: (RMS, max) in metres."""
    d = np.hypot(recorded[:, 1] - replayed[:, 1], recorded[:, 2] - replayed[:, 2])
    return float(math.sqrt(float(np.mean(d * d)))), float(d.max())
