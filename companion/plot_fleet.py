"""Pictures of a fleet (issue 13): every vehicle's track in its own colour with a dot and its time
every few seconds (so two tracks that cross show whether the vehicles were there together), start
and goal markers, crewed traffic dashed; and ``beeline plot`` of the mock fleet's truth log.

East right, north up, equal aspect, as companion/plotting.py (whose zone drawing is reused): a
local point ``[north, east]`` is drawn at (east, north). matplotlib (Agg) is imported only to draw.

The truth log (JSON lines): first ``{"event": "fleet_start", "separation_m", "origin": [lat, lon,
alt], "vehicles": [{"sysid", "dialect", "home": [lat, lon, alt], "listen"}, ...]}``, then
``{"event": "fleet_sample", "t_s", "pos": [[sysid, north, east, alt], ...], "min_sep_m"}`` lines,
last ``{"event": "fleet_stop", "min_separation_m", ...}``; positions in the origin's local frame.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Time labels written along one track at most (the dots stay; labels are thinned evenly).
MAX_LABELS = 40


def _track(name: str, a: Any) -> np.ndarray:
    t = np.asarray(a, dtype=float)
    if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0:
        raise ValueError(f"track {name!r}: expected a (K, 3) array [t_s, north, east], got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"track {name!r}: coordinates must be finite")
    return t


def _marks(t: np.ndarray, every_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, (M, 2) positions) every ``every_s`` from the track's first time, interpolated."""
    times = np.arange(math.ceil(t[0, 0] / every_s) * every_s, t[-1, 0] + 1e-9, every_s)
    if len(t) == 1:
        return t[:1, 0], t[:1, 1:]
    pos = np.column_stack([np.interp(times, t[:, 0], t[:, 1]), np.interp(times, t[:, 0], t[:, 2])])
    return times, pos


def _draw_marks(ax, t: np.ndarray, every_s: float, color, size: float, side: int = 0) -> None:
    """Dots with their times; ``side`` alternates the label's side so tracks that overlap stay legible."""
    times, pos = _marks(t, every_s)
    if not len(times):
        return
    ax.plot(pos[:, 1], pos[:, 0], "o", color=color, ms=size, zorder=5)
    step = max(1, math.ceil(len(times) / MAX_LABELS))
    for k in range(0, len(times), step):
        ax.annotate(f"{times[k]:g}s", (pos[k, 1], pos[k, 0]), color=color, fontsize=6, zorder=6,
                    xytext=(-3 if side % 2 else 3, 3 - 9 * (side % 4 // 2)), textcoords="offset points",
                    ha="right" if side % 2 else "left")


def _traffic_items(traffic) -> list[tuple[str, np.ndarray]]:
    """(label, (K, 3)) of each aircraft: ``(name, array)`` pairs or companion.fleet TrafficTrack objects."""
    out = []
    for k, a in enumerate(traffic or ()):
        if hasattr(a, "track"):
            label = (getattr(a, "callsign", "") or f"{int(getattr(a, 'icao', k)):06X}").strip()
            out.append((label, _track(label, a.track)))
        else:
            name, arr = a
            out.append((str(name), _track(str(name), arr)))
    return out


def _fences(zones: Sequence[dict]):
    """The zones ``zones_json`` writes (role, kind, vertices_ne, radius_m) as a FenceSet."""
    from companion.geo.fences import FenceSet, Zone

    return FenceSet(zones=tuple(Zone(z["role"], z["kind"], np.asarray(z["vertices_ne"], dtype=float),
                                     radius_m=float(z.get("radius_m") or 0.0)) for z in zones))


def _limits(ax, tracks, starts, goals, zones) -> None:
    """Axis limits round everything drawn, no axis under half the other's span (a straight
    north-south flight is not drawn as a sliver)."""
    pts = [t[:, 1:] for _, t in tracks]
    pts += [np.asarray(p, dtype=float).reshape(1, 2) for p in (*(starts or ()), *(goals or ())) if p is not None]
    for z in zones or ():
        v = np.asarray(z["vertices_ne"], dtype=float).reshape(-1, 2)
        r = float(z.get("radius_m") or 0.0)
        pts.append(np.vstack([v - r, v + r]))
    a = np.vstack(pts)
    lo, hi = a.min(axis=0), a.max(axis=0)
    span = hi - lo
    need = np.maximum(span, max(0.5 * float(span.max()), 10.0)) + 0.08 * max(float(span.max()), 10.0)
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[1] - need[1] / 2, mid[1] + need[1] / 2)
    ax.set_ylim(mid[0] - need[0] / 2, mid[0] + need[0] / 2)


def plot_fleet(tracks: Sequence[tuple[str, Any]], out: str | Path, zones: Sequence[dict] | None = None,
               margin_m: float = 0.0, starts: Sequence[Any] | None = None, goals: Sequence[Any] | None = None,
               title: str = "", traffic: Sequence[Any] | None = None, mark_every_s: float = 5.0) -> Path:
    """Draw the fleet: ``tracks`` [(name, (K, 3) [t_s, north, east]), ...] each in its own colour
    with a time-labelled dot every ``mark_every_s``; ``starts``/``goals`` (one [north, east] or
    None per track, in the track's colour); ``traffic`` dashed (``(name, (K, 3))`` pairs or
    TrafficTrack objects); ``zones`` as ``zones_json`` gives them, with their ``margin_m``.
    ValueError for no track, a bad array or time step; ConfigError for an unwritable ``out``."""
    from companion.fileio import check_output_path

    if not len(tracks):
        raise ValueError("no track to draw: a fleet picture needs at least one vehicle")
    if not (math.isfinite(mark_every_s) and mark_every_s > 0):
        raise ValueError(f"mark_every_s must be a finite number > 0 s, got {mark_every_s!r}")
    arrays = [(str(name), _track(str(name), a)) for name, a in tracks]
    planes = _traffic_items(traffic)
    for what, pts in (("starts", starts), ("goals", goals)):
        if pts is not None and len(pts) != len(arrays):
            raise ValueError(f"{what}: {len(pts)} points for {len(arrays)} tracks")
    check_output_path(out, "--out")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from companion.plotting import draw_fences

    fig, ax = plt.subplots(figsize=(7.5, 7.5), dpi=110)
    try:
        if zones:
            draw_fences(ax, _fences(zones), margin_m)
        cmap = plt.get_cmap("tab10" if len(arrays) <= 10 else "tab20")
        for k, (name, t) in enumerate(arrays):
            c = cmap(k % cmap.N)
            ax.plot(t[:, 2], t[:, 1], "-", color=c, lw=1.6, label=name, zorder=4)
            _draw_marks(ax, t, mark_every_s, c, 3.0, side=k)
            if starts is not None and starts[k] is not None:
                s = np.asarray(starts[k], dtype=float).reshape(2)
                ax.plot(s[1], s[0], "o", ms=9, mfc="none", mec=c, mew=2.0, zorder=5)
            if goals is not None and goals[k] is not None:
                g = np.asarray(goals[k], dtype=float).reshape(2)
                ax.plot(g[1], g[0], "*", ms=14, color=c, mec="k", mew=0.6, zorder=5)
        for k, (name, t) in enumerate(planes):
            ax.plot(t[:, 2], t[:, 1], "--", color="0.3", lw=1.2, label=f"traffic {name}" if name else "traffic",
                    zorder=3)
            _draw_marks(ax, t, mark_every_s, "0.3", 2.0, side=k)
        if starts is not None:  # one legend entry per marker kind
            ax.plot([], [], "o", ms=9, mfc="none", mec="k", label="start")
        if goals is not None:
            ax.plot([], [], "*", ms=12, color="w", mec="k", label="goal")
        ax.set_aspect("equal")
        _limits(ax, arrays + planes, starts, goals, zones)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        if title:
            ax.set_title(title, fontsize=9)
        ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
        ax.grid(alpha=0.25)
        out = Path(out)
        tmp = out.with_name(f".{out.name}.tmp.png")
        try:
            fig.savefig(tmp, bbox_inches="tight")
            tmp.replace(out)
        finally:
            tmp.unlink(missing_ok=True)
    finally:
        plt.close(fig)
    return out


# ---- the mock fleet's truth log --------------------------------------------------------------
def is_fleet_log(path: str | Path) -> bool:
    """True when the file's first line is a ``{"event": "fleet_start", ...}`` record."""
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline(1_000_000)
        rec = json.loads(first)
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(rec, dict) and rec.get("event") == "fleet_start"


def fleet_log_tracks(path: str | Path) -> dict:
    """What :func:`plot_fleet_log` draws: ``tracks`` [(name, (K, 3))] per sysid in the start
    record's order (then any other sysid seen), ``homes`` [north, east] or None each, the start
    record, ``min_sep_m`` (the stop record's, else the least sample's; None without either)."""
    from companion.geo.frames import LocalFrame

    recs = []
    with open(path, encoding="utf-8") as f:
        for i, line in enumerate(f, 1):
            if line.strip():
                try:
                    recs.append(json.loads(line))
                except json.JSONDecodeError as exc:
                    raise ValueError(f"line {i}: not JSON ({exc.msg})") from None
    if not recs or not isinstance(recs[0], dict) or recs[0].get("event") != "fleet_start":
        raise ValueError("the first line is not a fleet_start record: not a fleet truth log")
    start = recs[0]
    samples: dict[int, list[list[float]]] = {int(v["sysid"]): [] for v in start.get("vehicles") or []}
    seps = []
    for i, r in enumerate(recs[1:], 2):
        if not isinstance(r, dict) or r.get("event") != "fleet_sample":
            continue
        try:
            t = float(r["t_s"])
            for row in r.get("pos") or []:
                samples.setdefault(int(row[0]), []).append([t, float(row[1]), float(row[2])])
        except (KeyError, TypeError, IndexError, ValueError) as exc:
            raise ValueError(f"line {i}: a fleet_sample needs t_s and pos [[sysid, north, east, alt], ...] ({exc})") \
                from None
        if r.get("min_sep_m") is not None:
            seps.append(float(r["min_sep_m"]))
    stop = next((r for r in reversed(recs) if isinstance(r, dict) and r.get("event") == "fleet_stop"), {})
    min_sep = stop.get("min_separation_m")
    if min_sep is None and seps:
        min_sep = min(seps)
    origin = start.get("origin")
    frame = LocalFrame(*map(float, origin)) if isinstance(origin, list) and len(origin) == 3 else None
    homes_by_id: dict[int, Any] = {}
    for v in start.get("vehicles") or []:
        home = v.get("home")
        if frame is not None and isinstance(home, list) and len(home) >= 2:
            homes_by_id[int(v["sysid"])] = frame.to_local(np.array([float(home[0])]), np.array([float(home[1])]))[0]
    tracks = [(f"sysid {sid}", np.asarray(rows, dtype=float).reshape(-1, 3)) for sid, rows in samples.items() if rows]
    homes = [homes_by_id.get(sid) for sid, rows in samples.items() if rows]
    return {"tracks": tracks, "homes": homes, "start": start, "min_sep_m": None if min_sep is None else float(min_sep)}


def plot_fleet_log(path: str | Path, out: str | Path | None = None) -> Path:
    """``beeline plot`` of a fleet truth log: every vehicle's track with time marks, the least
    separation in the title; the default ``out`` is the log with ``.png``."""
    d = fleet_log_tracks(path)
    if not d["tracks"]:
        raise ValueError("no fleet_sample positions to draw")
    start, sep = d["start"], d["min_sep_m"]
    limit = start.get("separation_m")
    title = f"{Path(path).name}: {len(d['tracks'])} vehicles, min separation " + \
        (f"{sep:.2f} m" if sep is not None else "unknown") + (f" (limit {float(limit):g} m)" if limit is not None else "")
    target = Path(out) if out is not None else Path(path).with_suffix(".png")
    return plot_fleet(d["tracks"], target, zones=start.get("zones"), margin_m=float(start.get("margin_m") or 0.0),
                      starts=d["homes"], title=title)
