"""Pictures for docs/results.md: one suite trap map solved by each profile (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from companion.planning.planner import plan_path
from companion.suite.generator import SuiteMap
from companion.suite.runner import suite_config


def draw_profile(m: SuiteMap, profile: str, out: str | Path, seed: int = 0) -> dict:
    """Plan ``m`` with ``profile`` in both sensing modes and draw both paths to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.2, 4.2), dpi=80)
    for r in m.rects:
        ax.add_patch(plt.Rectangle((r[0] - m.margin_m, r[1] - m.margin_m), r[2] - r[0] + 2 * m.margin_m, r[3] - r[1] + 2 * m.margin_m,
                                   color="0.8", lw=0))
    for r in m.rects:
        ax.add_patch(plt.Rectangle(r[:2], r[2] - r[0], r[3] - r[1], color="k", lw=0))
    info = {}
    for sensing, colour in (("region", "tab:blue"), ("known", "tab:orange")):
        res = plan_path(m.obstacles(), m.start, m.goal, suite_config(profile, sensing), np.random.default_rng(seed), m.bounds)
        ratio = res.length_m / m.optimal_m if res.success else float("nan")
        info[sensing] = (bool(res.success), res.steps, ratio)
        label = f"{sensing}: " + (f"arrived, {res.steps} steps, ×{ratio:.2f}" if res.success else f"failed ({res.steps} steps)")
        ax.plot(res.path[:, 0], res.path[:, 1], "-", color=colour, lw=1.2, label=label)
        ax.plot(res.path[:, 0], res.path[:, 1], ".", color=colour, ms=2.5)
    ax.plot(*m.start, "o", color="tab:green", ms=6)
    ax.plot(*m.goal, "*", color="tab:red", ms=10)
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 100)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)
    ax.set_title(f"{m.name}: profile {profile}", fontsize=8)
    ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return info
