"""Pictures of scenarios and paths (matplotlib, imported only here and only when drawing).

Local frame x is north and y is east; pictures put east to the right and north up, so every
point (x, y) is drawn at (y, x).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.geo.fences import FenceSet, Zone


def _figure(title: str | None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 7.5), dpi=110)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    if title:
        ax.set_title(title, fontsize=9)
    return fig, ax


def draw_fences(ax, fs: FenceSet, margin_m: float = 0.0) -> None:
    """Exclusion zones filled (with their margin as a dashed outline), inclusion zones outlined."""
    import shapely
    from matplotlib.patches import Polygon as MplPolygon

    def patch(geom, **kw):
        for g in getattr(geom, "geoms", [geom]):
            xy = np.asarray(g.exterior.coords)
            ax.add_patch(MplPolygon(xy[:, ::-1], closed=True, **kw))

    for z in fs.zones:
        g = z.to_shapely()
        if z.role == "exclusion":
            patch(g, facecolor="#c0392b", edgecolor="#7b241c", alpha=0.55, lw=0.8)
            if margin_m > 0:
                patch(g.buffer(margin_m, quad_segs=8), fill=False, edgecolor="#c0392b", ls="--", lw=0.7)
        else:
            patch(g, fill=False, edgecolor="#1e8449", lw=1.6)
            if margin_m > 0:
                inner = g.buffer(-margin_m)
                if not inner.is_empty:
                    patch(inner, fill=False, edgecolor="#1e8449", ls="--", lw=0.7)
    if fs.bounds is not None:
        b = fs.bounds
        ax.add_patch(MplPolygon([[b[1], b[0]], [b[3], b[0]], [b[3], b[2]], [b[1], b[2]]], fill=False, edgecolor="0.4", lw=1.0))
    _ = shapely  # shapely builds the geometries above


def draw_points(ax, start=None, goal=None, waypoints=None) -> None:
    if start is not None:
        ax.plot(start[1], start[0], "o", ms=10, color="#2471a3", label="start", zorder=5)
    if goal is not None:
        ax.plot(goal[1], goal[0], "*", ms=15, color="#d4ac0d", mec="k", label="goal", zorder=5)
    if waypoints is not None and len(waypoints):
        w = np.asarray(waypoints)
        ax.plot(w[:, 1], w[:, 0], "D", ms=6, color="#8e44ad", label="waypoints", zorder=5)


def draw_path(ax, path: np.ndarray, region_m: float | None = None, squares: int = 4, label: str = "path", color="#1f618d") -> None:
    """The path with its points; the sensing squares R_k of a few evenly spaced steps."""
    from matplotlib.patches import Rectangle

    p = np.asarray(path, dtype=float)
    if len(p) == 0:
        return
    ax.plot(p[:, 1], p[:, 0], "-", color=color, lw=1.6, label=label, zorder=4)
    ax.plot(p[:, 1], p[:, 0], ".", color=color, ms=4, zorder=4)
    if region_m and len(p) > 1:
        h = region_m / 2
        for k in np.unique(np.linspace(0, len(p) - 2, min(squares, len(p) - 1)).astype(int)):
            c = p[k]
            ax.add_patch(Rectangle((c[1] - h, c[0] - h), region_m, region_m, fill=False, ec="#5d6d7e", ls=":", lw=1.0, zorder=3))


CROSSING_COLOR = "#ff00ff"


def draw_crossings(ax, segments, label: str = "crosses a zone") -> None:
    """Segments ``[(a, b), ...]`` (local metres) that cross an inflated zone or leave the operating
    area: a thick magenta line over the path (red would vanish on the red zones), each one labelled
    "✗ k" at its middle, one legend entry for all."""
    for k, (a, b) in enumerate(segments, start=1):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        ax.plot([a[1], b[1]], [a[0], b[0]], "-", color=CROSSING_COLOR, lw=3.2, zorder=6,
                label=f"{label} ({len(segments)})" if k == 1 else None)
        m = 0.5 * (a + b)
        ax.annotate(f"✗ {k}", (m[1], m[0]), color=CROSSING_COLOR, fontsize=8, fontweight="bold", zorder=7,
                    xytext=(4, 4), textcoords="offset points")


def finish(fig, ax, fs: FenceSet | None, out: str | Path, extra_points: np.ndarray | None = None) -> Path:
    import matplotlib.pyplot as plt

    pts = [] if extra_points is None else [np.asarray(extra_points).reshape(-1, 2)]
    if fs is not None:
        x0, y0, x1, y1 = fs.extent(pad_m=3.0)
        pts.append(np.array([[x0, y0], [x1, y1]]))
    if pts:
        a = np.vstack(pts)
        ax.set_xlim(a[:, 1].min() - 2, a[:, 1].max() + 2)
        ax.set_ylim(a[:, 0].min() - 2, a[:, 0].max() + 2)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    ax.grid(alpha=0.25)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.png")
    fig.savefig(tmp, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(out)
    return out


def plot_scenario(
    fs: FenceSet,
    out: str | Path,
    margin_m: float = 0.0,
    path: np.ndarray | None = None,
    region_m: float | None = None,
    title: str | None = None,
    crossings=None,
) -> Path:
    """Write a PNG of the fence set, its start/goal/waypoints and optionally a planned path;
    ``crossings`` ``[(a, b), ...]``: the path's segments that cross a zone, marked (see
    :func:`draw_crossings`; ``companion.planning.offline.path_crossings`` finds them)."""
    fig, ax = _figure(title)
    draw_fences(ax, fs, margin_m)
    draw_points(ax, fs.start_ne, fs.goal_ne, fs.waypoints_ne if len(fs.waypoints_ne) else None)
    if path is not None:
        draw_path(ax, path, region_m)
    if crossings:
        draw_crossings(ax, crossings)
    return finish(fig, ax, fs, out, extra_points=path)


def zone_outline(z: Zone) -> np.ndarray:
    """(K, 2) outline of a zone in local coordinates (circles polygonised finely)."""
    g = z.to_shapely()
    return np.asarray(g.exterior.coords)
