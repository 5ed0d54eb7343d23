"""Experiment output: a table beside the paper's values (rich), Markdown and CSV files written
atomically, and figures (best path of each row over its map as the paper's Figs. 4–9; the
objective heat map of the inverse problem).

Files are built whole in memory and replaced atomically (temporary file + ``os.replace``), so an
interrupted experiment never leaves a half-written table or picture. Pictures put east to the
right and north up: a local point (x north, y east) is drawn at (y, x). matplotlib is imported
only when a figure is drawn.
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from companion.fileio import atomic_write

Value = float | int | str


@dataclass(frozen=True)
class Table:
    """A titled table: ``columns`` names, ``rows`` of values (floats printed to ``digits``);
    columns whose name starts with ``paper`` hold the paper's printed values."""

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[Value, ...], ...]
    note: str = ""


def fmt(v: Value) -> str:
    """A cell as text: integers (and integral floats) as integers, |x| >= 100 to 0 decimals,
    >= 10 to 1, else 3 significant digits; NaN as '—', infinity as 'inf'."""
    if isinstance(v, str):
        return v
    f = float(v)
    if math.isnan(f):
        return "—"
    if math.isinf(f):
        return "inf" if f > 0 else "-inf"
    if f == int(f) and abs(f) < 1e6:
        return str(int(f))
    a = abs(f)
    if a >= 100:
        return f"{f:.0f}"
    if a >= 10:
        return f"{f:.1f}"
    return f"{f:.3g}"


# ---------------------------------------------------------------------------- text formats
def to_markdown(table: Table) -> str:
    """A GitHub Markdown table with a level-3 title; NaN cells as '—'."""
    lines = [f"### {table.title}", ""]
    if table.note:
        lines += [table.note, ""]
    lines.append("| " + " | ".join(table.columns) + " |")
    lines.append("|" + "|".join("---:" for _ in table.columns) + "|")
    for row in table.rows:
        lines.append("| " + " | ".join(fmt(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def to_csv(table: Table) -> str:
    """CSV with a header row; floats at full precision (repr), NaN as empty."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table.columns)
    for row in table.rows:
        w.writerow(["" if isinstance(v, float) and math.isnan(v) else (repr(float(v)) if isinstance(v, float) else v) for v in row])
    return buf.getvalue()


def read_csv(path: str | Path) -> tuple[list[str], list[list[float | str]]]:
    """Parse a table CSV back: (header, rows) with numbers as floats, empty cells as NaN."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    return rows[0], [[_num(c) for c in r] for r in rows[1:]]


def read_markdown(path: str | Path) -> tuple[list[str], list[list[float | str]]]:
    """Parse the first Markdown table of a file back: (header, rows), '—' as NaN."""
    lines = [ln.strip() for ln in Path(path).read_text(encoding="utf-8").splitlines()]
    body = [ln for ln in lines if ln.startswith("|")]
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in body]
    header, rows = cells[0], [r for r in cells[2:]]
    return header, [[_num(c) for c in r] for r in rows]


def _num(c: str) -> float | str:
    if c in ("", "—"):
        return math.nan
    try:
        return float(c)
    except ValueError:
        return c


def write_text_files(files: dict[Path, str]) -> list[Path]:
    """Write every (path, text) atomically, creating the folders; returns the paths."""
    out = []
    for path, text in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, text)
        out.append(path)
    return out


# ---------------------------------------------------------------------------- terminal
def print_table(table: Table, console=None) -> None:
    """Print the table with rich; a column ``c`` with a ``paper c`` partner is shown as one
    column "ours (paper)" so the comparison fits a terminal."""
    from rich.console import Console
    from rich.table import Table as RichTable

    console = console or Console()
    cols = list(table.columns)
    partner = {c: cols.index(f"paper {c}") for c in cols if f"paper {c}" in cols}
    shown = [i for i, c in enumerate(cols) if not (c.startswith("paper ") and c[6:] in partner)]
    t = RichTable(title=table.title, caption=table.note or None, caption_justify="left")
    for i in shown:
        c = cols[i]
        t.add_column(f"{c}\n[dim](paper)[/]" if c in partner else c, justify="right")
    for row in table.rows:
        t.add_row(*(f"{fmt(row[i])} [dim]({fmt(row[partner[cols[i]]])})[/]" if cols[i] in partner else fmt(row[i])
                    for i in shown))
    console.print(t)


# ---------------------------------------------------------------------------- figures
def _save_figure(fig, out: Path) -> Path:
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png", bbox_inches="tight")
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return out


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(scenario, panels: Sequence[tuple[str, np.ndarray, bool]], out: str | Path, title: str = "") -> Path:
    """One panel per row: its best path (K, 2) over the map, start and goal. ``panels`` holds
    (label, path, success); a failed path is drawn dashed and red. Segments that cross a zone
    or leave the map (the ``paper`` profile checks points only, as the paper does) are marked
    in magenta and counted in the panel's title."""
    from companion import plotting
    from companion.planning.offline import path_crossings

    plt = _pyplot()
    n = max(1, len(panels))
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), dpi=100, squeeze=False)
    for ax, (label, path, ok) in zip(axes.ravel(), panels):
        ax.set_aspect("equal")
        plotting.draw_fences(ax, scenario.fences)
        plotting.draw_points(ax, scenario.start_ne, scenario.goal_ne)
        plotting.draw_path(ax, path, color="#1f618d" if ok else "#c0392b",
                           label="best path" if ok else "no arrival (nearest end)")
        if not ok:
            ax.lines[-2].set_linestyle("--")
        crossings = path_crossings(scenario.fences, scenario.obstacles, path) if len(path) > 1 else []
        if crossings:
            plotting.draw_crossings(ax, [(c.a, c.b) for c in crossings])
            label = f"{label}\n{len(crossings)} segment(s) cross a zone"
        if scenario.bounds is not None:
            b = scenario.bounds
            ax.set_xlim(b[1] - 2, b[3] + 2)
            ax.set_ylim(b[0] - 2, b[2] + 2)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    for ax in axes.ravel()[len(panels):]:
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return _save_figure(fig, Path(out))


def plot_heatmap(w1: Sequence[float], w2: Sequence[float], w3: Sequence[float], values: np.ndarray,
                 out: str | Path, best: tuple[float, float, float] | None = None, title: str = "") -> Path:
    """Heat map of the objective avgP/(1+target) (eq. 11): ``values`` (len w1, len w2, len w3),
    one panel per ω3, ω1 across and ω2 up; +inf (no run reached the goal) drawn grey; ω* ringed."""
    plt = _pyplot()
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    n = len(w3)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n + 1.2, 3.8), dpi=100, squeeze=False)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.75")
    im = None
    for c, ax in enumerate(axes[0]):
        data = np.ma.masked_invalid(np.where(np.isfinite(v[:, :, c]), v[:, :, c], np.nan)).T
        im = ax.imshow(data, origin="lower", cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
        ax.set_xticks(range(len(w1)), [f"{x:g}" for x in w1], fontsize=7)
        ax.set_yticks(range(len(w2)), [f"{x:g}" for x in w2], fontsize=7)
        ax.set_xlabel("ω1")
        if c == 0:
            ax.set_ylabel("ω2")
        ax.set_title(f"ω3 = {w3[c]:g}", fontsize=9)
        for i in range(len(w1)):
            for j in range(len(w2)):
                x = v[i, j, c]
                light = not np.isfinite(x) or (x - vmin) > 0.6 * (vmax - vmin)
                ax.text(i, j, "inf" if not np.isfinite(x) else f"{x:.1f}", ha="center", va="center", fontsize=6,
                        color="k" if light else "w")
        if best is not None and np.isclose(best[2], w3[c]):
            i = int(np.argmin(np.abs(np.asarray(w1) - best[0])))
            j = int(np.argmin(np.abs(np.asarray(w2) - best[1])))
            ax.plot(i, j, "o", ms=16, mfc="none", mec="r", mew=2)
    fig.colorbar(im, ax=axes[0].tolist(), label="avgP / (1 + target)  [m]")
    if title:
        fig.suptitle(title, fontsize=10)
    return _save_figure(fig, Path(out))
