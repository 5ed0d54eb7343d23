"""The flight log (JSON lines, one object per event) and its picture (``beeline plot``).

Events: ``start`` (origin, origin_source, setpoint frame, dialect, zones in the local frame,
margin, legs), ``cycle`` (one planning cycle: measured position, new target, goal, planning
time, feasibility), ``event`` (failsafes, mode changes, phases), ``end`` (the summary).
Positions are local ``[north_m, east_m]``; ``t_s`` is seconds since the start of the flight.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from companion.geo.fences import FenceSet


def _clean(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return round(f, 4) if math.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def zones_json(fences: FenceSet) -> list[dict]:
    out = []
    for z in fences.zones:
        out.append({"role": z.role, "kind": z.kind, "vertices_ne": z.vertices_ne.tolist(), "radius_m": z.radius_m})
    return out


class FlightLog:
    """Append-only JSON-lines writer (no file when ``path`` is None; events are still kept in memory)."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = None if path is None else Path(path)
        self._f = None if self.path is None else open(self.path, "w", encoding="utf-8")
        self._t0 = time.monotonic()
        self.records: list[dict] = []

    def write(self, kind: str, **fields: Any) -> None:
        rec = {"kind": kind, "t_s": round(time.monotonic() - self._t0, 4), **_clean(fields)}
        self.records.append(rec)
        if self._f is not None:
            self._f.write(json.dumps(rec) + "\n")
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None

    def __enter__(self) -> "FlightLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_log(path: str | Path) -> list[dict]:
    """All records of a flight log; a malformed line raises ValueError naming the line."""
    out = []
    with open(path, encoding="utf-8") as f:
        for i, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}: line {i}: not JSON ({exc.msg})") from None
    return out


def plot_track(zones: list[dict], track_ne: np.ndarray, out: str | Path, *, margin_m: float = 0.0,
               targets_ne: np.ndarray | None = None, legs_ne: np.ndarray | None = None,
               start_ne=None, title: str = "") -> Path:
    """Draw zones (and their inflated outlines), the flown track (K, 2) and the targets; east right, north up."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely

    fig, ax = plt.subplots(figsize=(7, 7))
    for z in zones:
        v = np.asarray(z["vertices_ne"], dtype=float)
        geom = shapely.Point(v[0]).buffer(z["radius_m"], quad_segs=32) if z["kind"] == "circle" else shapely.Polygon(v)
        ring = np.asarray(geom.exterior.coords)
        if z["role"] == "exclusion":
            ax.fill(ring[:, 1], ring[:, 0], color="tab:red", alpha=0.35, lw=0)
            if margin_m > 0:
                r = np.asarray(geom.buffer(margin_m).exterior.coords)
                ax.plot(r[:, 1], r[:, 0], color="tab:red", lw=0.6, ls="--")
        else:
            ax.plot(ring[:, 1], ring[:, 0], color="tab:green", lw=1.2)
    if targets_ne is not None and len(targets_ne):
        ax.plot(targets_ne[:, 1], targets_ne[:, 0], ".", color="tab:orange", ms=3, label="setpoints")
    if len(track_ne):
        ax.plot(track_ne[:, 1], track_ne[:, 0], color="tab:blue", lw=1.5, label="flown track")
        ax.plot(track_ne[0, 1], track_ne[0, 0], "o", color="tab:blue")
    if start_ne is not None:
        ax.plot(start_ne[1], start_ne[0], "o", color="k", label="start")
    if legs_ne is not None and len(legs_ne):
        ax.plot(legs_ne[:, 1], legs_ne[:, 0], "*", color="k", ms=12, label="goal / waypoints")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    out = Path(out)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_log(path: str | Path, out: str | Path | None = None) -> Path:
    """Draw a flight log written by ``beeline fly`` / ``beeline demo``; returns the PNG path."""
    recs = read_log(path)
    start = next((r for r in recs if r["kind"] == "start"), None)
    if start is None:
        raise ValueError(f"{path}: no 'start' record: not a Beeline flight log")
    cycles = [r for r in recs if r["kind"] == "cycle"]
    track = np.array([r["pos_ne"] for r in recs if r.get("pos_ne") is not None], dtype=float).reshape(-1, 2)
    targets = np.array([r["target_ne"] for r in cycles if r.get("target_ne") is not None], dtype=float).reshape(-1, 2)
    legs = np.array(start.get("legs_ne") or [], dtype=float).reshape(-1, 2)
    end = next((r for r in recs if r["kind"] == "end"), {})
    title = f"{start.get('dialect', '')} flight — {'reached' if end.get('reached') else 'not reached'}"
    out = Path(out) if out is not None else Path(path).with_suffix(".png")
    return plot_track(start.get("zones", []), track, out, margin_m=start.get("margin_m", 0.0), targets_ne=targets,
                      legs_ne=legs, title=title)
