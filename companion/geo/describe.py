"""A human-readable summary of a fence set, for `beeline fences show`."""

from __future__ import annotations

from companion.geo.fences import FenceSet


def describe_fences(fs: FenceSet) -> str:
    out = [f"source: {fs.source or '?'}"]
    if fs.frame is not None:
        f = fs.frame
        out.append(f"origin: {f.lat_deg:.7f}, {f.lon_deg:.7f}, {f.alt_m:.1f} m (local NED: x north, y east)")
    else:
        out.append("origin: none (local frame only)")
    if fs.bounds is not None:
        out.append("bounds: x %.1f..%.1f m, y %.1f..%.1f m" % (fs.bounds[0], fs.bounds[2], fs.bounds[1], fs.bounds[3]))
    exc, inc = fs.exclusions, fs.inclusions
    out.append(f"zones: {len(exc)} exclusion, {len(inc)} inclusion")
    for i, z in enumerate(fs.zones):
        if z.kind == "circle":
            c = z.vertices_ne[0]
            shape = f"circle centre ({c[0]:.1f}, {c[1]:.1f}) m, radius {z.radius_m:.1f} m"
        else:
            b = z.bbox()
            kind = "rectangle" if z.is_axis_rect else f"polygon of {len(z.vertices_ne)} vertices"
            shape = f"{kind}, x {b[0]:.1f}..{b[2]:.1f} m, y {b[1]:.1f}..{b[3]:.1f} m"
        out.append(f"  [{i}] {z.role:9s} {shape}" + (f"  '{z.name}'" if z.name else ""))
    for name in ("start_ne", "goal_ne"):
        p = getattr(fs, name)
        if p is not None:
            out.append(f"{name[:-3]}: ({p[0]:.2f}, {p[1]:.2f}) m")
    if len(fs.waypoints_ne):
        out.append(f"waypoints: {len(fs.waypoints_ne)}")
        for i, p in enumerate(fs.waypoints_ne):
            alt = f", alt {fs.altitudes_m[i]:.1f} m" if i < len(fs.altitudes_m) else ""
            out.append(f"  {i + 1}: ({p[0]:.2f}, {p[1]:.2f}) m{alt}")
    return "\n".join(out)
