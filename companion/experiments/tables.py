"""The paper's experiments as data: every row of Tables 1–7 with the values the paper prints.

Sinkevych et al., ACPS 2024, §V: Tables 1–5 vary the weights (ω1, ω2, ω3) of Φ (eq. 4) with
I = 8 inner cABC iterations, M = 200 steps and 20 runs per row; Tables 6–7 vary I with K = 30
runs per row. The paper does not say which weights Tables 6–7 used; we use ω* of its own inverse
problem (§VI): [1.05, 0.2, 0.03] for map #1 and [0.73, 0.09, 0.03] for map #2.

Table 6 prints its columns as "avgP stdP target" but the values read (34, 137, 30): an average
path of 34 m is impossible on a map whose straight start–goal line is 63.6 m, so the first two
columns are swapped and we read them as stdP = 34, avgP = 137 (Table 7's order is consistent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from companion.errors import ConfigError

#: The scenario files of the two paper maps (reconstructions: the paper's figures are missing).
GEOFENCES_DIR = Path(__file__).resolve().parents[2] / "geofences"
MAPS = {"map1": GEOFENCES_DIR / "map1.json", "map2": GEOFENCES_DIR / "map2.json"}

#: ω* of the paper's inverse problem (§VI), used for Tables 6–7.
PAPER_OMEGA_STAR = {"map1": (1.05, 0.2, 0.03), "map2": (0.73, 0.09, 0.03)}

NAN = math.nan


@dataclass(frozen=True, slots=True)
class PaperValues:
    """What the paper prints for one row (NaN where it prints nothing)."""

    target: float
    avg_path_m: float
    std_path_m: float
    avg_time_s: float = NAN
    std_time_s: float = NAN


@dataclass(frozen=True, slots=True)
class Row:
    """One experiment row: the weights (ω1, ω2, ω3), the inner iterations I, the paper's values."""

    weights: tuple[float, float, float]
    iters: int
    paper: PaperValues


@dataclass(frozen=True, slots=True)
class Experiment:
    """One of the paper's tables: ``varies`` names the row columns (``w1``/``w2``/``w3``/``iters``)."""

    name: str
    title: str
    map_name: str
    runs: int
    varies: tuple[str, ...]
    rows: tuple[Row, ...]
    note: str = ""

    def __post_init__(self) -> None:
        if self.runs < 1 or not self.rows:
            raise ConfigError(f"{self.name}: needs at least one row and one run")

    def row_label(self, row: Row) -> dict[str, float | int]:
        """The values of the varied columns of ``row``, e.g. {"w1": 0.7, "w3": 0.03}."""
        w1, w2, w3 = row.weights
        return {k: {"w1": w1, "w2": w2, "w3": w3, "iters": row.iters}[k] for k in self.varies}


def _w(w1: float, w2: float, w3: float, target, p, sp, t=NAN, st=NAN, iters: int = 8) -> Row:
    return Row((float(w1), float(w2), float(w3)), iters, PaperValues(float(target), float(p), float(sp), float(t), float(st)))


def _iters(omega, rows) -> tuple[Row, ...]:
    return tuple(Row(tuple(omega), it, PaperValues(float(tg), float(p), float(sp))) for it, p, sp, tg in rows)


TABLES: dict[str, Experiment] = {
    "table1": Experiment(
        "table1", "Pathfinding results for f1 and f2 (map #1)", "map1", 20, ("w1", "w2"),
        (
            _w(0.7, 0.3, 0.0, 5, 113, 31, 1.9, 0.98),
            _w(0.9, 0.1, 0.0, 17, 68, 0.8, 0.4, 0.06),
            _w(1.0, 0.0, 0.0, 16, 66, 1.9, 0.35, 0.05),
        ),
    ),
    "table2": Experiment(
        "table2", "Pathfinding results for f1 and f3 (map #1)", "map1", 20, ("w1", "w3"),
        (
            _w(0.5, 0.0, 0.05, 6, 141, 32, 0.92, 0.3),
            _w(0.6, 0.0, 0.05, 5, 201, 30, 1.5, 0.3),
            _w(0.7, 0.0, 0.03, 17, 118, 44, 0.96, 0.6),
            _w(0.7, 0.0, 0.1, 5, 153, 53, 1.0, 0.53),
            _w(0.8, 0.0, 0.05, 12, 155, 57, 1.1, 0.6),
            _w(0.9, 0.0, 0.1, 3, 180, 58, 1.2, 0.6),
            _w(0.9, 0.0, 0.05, 12, 155, 51, 1.23, 0.7),
        ),
    ),
    "table3": Experiment(
        "table3", "Pathfinding results for f1 and f3 (map #2)", "map2", 20, ("w1", "w3"),
        (
            _w(0.6, 0.0, 0.01, 1, 94.6, 0.0, 0.27, 0.0),
            _w(0.7, 0.0, 0.03, 14, 166, 53, 0.5, 0.2),
            _w(0.7, 0.0, 0.1, 10, 178, 61, 0.36, 0.2),
            _w(0.8, 0.0, 0.05, 13, 179, 46, 0.4, 0.1),
            _w(0.9, 0.0, 0.1, 8, 188, 83, 0.4, 0.2),
            _w(0.9, 0.0, 0.05, 10, 154, 35, 0.35, 0.1),
            _w(1.0, 0.0, 0.05, 14, 173, 70, 0.4, 0.2),
        ),
    ),
    "table4": Experiment(
        "table4", "Pathfinding results for f1, f2 and f3 (map #1)", "map1", 20, ("w1", "w2", "w3"),
        (
            _w(0.8, 0.1, 0.05, 16, 146, 39, 1.1, 0.5),
            _w(0.8, 0.2, 0.1, 9, 186, 50, 1.4, 0.5),
            _w(0.8, 0.3, 0.2, 7, 164, 30, 1.2, 0.3),
            _w(0.9, 0.2, 0.05, 14, 171, 41, 1.6, 0.5),
            _w(0.9, 0.1, 0.1, 6, 133, 25, 0.95, 0.3),
            _w(0.9, 0.3, 0.03, 17, 105, 30, 0.9, 0.4),
            _w(1.0, 0.1, 0.1, 7, 168, 48, 1.2, 0.5),
            _w(1.0, 0.2, 0.03, 17, 90, 30, 0.7, 0.4),
            _w(1.2, 0.1, 0.05, 17, 132, 36, 1.1, 0.5),
        ),
    ),
    "table5": Experiment(
        "table5", "Pathfinding results for f1, f2 and f3 (map #2)", "map2", 20, ("w1", "w2", "w3"),
        (
            _w(0.8, 0.1, 0.05, 11, 141, 41, 0.8, 0.4),
            _w(0.8, 0.2, 0.05, 5, 195, 50, 1.4, 0.4),
            _w(0.8, 0.3, 0.05, 10, 203, 53, 1.43, 0.4),
            _w(0.9, 0.2, 0.05, 14, 165, 58, 1.2, 0.5),
            _w(0.9, 0.1, 0.03, 12, 153, 55, 1.3, 0.6),
            _w(0.8, 0.1, 0.03, 16, 183, 54, 1.5, 0.6),
            _w(0.7, 0.1, 0.03, 14, 166, 60, 1.3, 0.6),
            _w(1.0, 0.1, 0.05, 14, 187, 55, 1.4, 0.5),
            _w(1.2, 0.1, 0.05, 13, 146, 34, 1.1, 0.3),
        ),
    ),
    "table6": Experiment(
        "table6", "Local number of cABC iterations (map #1)", "map1", 30, ("iters",),
        _iters(PAPER_OMEGA_STAR["map1"], [
            (0, 137, 34, 30), (1, 120, 32, 28), (2, 126, 32, 30),
            (5, 125, 32, 26), (8, 132, 24, 20), (10, 116, 24, 12),
        ]),
        note="weights ω* = [1.05, 0.2, 0.03] (the paper's inverse-problem result; it does not print the "
             "weights of Table 6); its printed avgP and stdP columns are swapped (row 0 reads 34, 137) and are read "
             "here as avgP = 137, stdP = 34 and so on",
    ),
    "table7": Experiment(
        "table7", "Local number of cABC iterations (map #2)", "map2", 30, ("iters",),
        _iters(PAPER_OMEGA_STAR["map2"], [
            (0, 205, 72, 13), (1, 200, 60, 15), (2, 202, 50, 14),
            (3, 146, 60, 17), (5, 137, 36, 19), (8, 142, 37, 14),
        ]),
        note="weights ω* = [0.73, 0.09, 0.03] (the paper's inverse-problem result; it does not print the "
             "weights of Table 7)",
    ),
}

#: Names accepted by ``beeline experiment``.
EXPERIMENT_NAMES: tuple[str, ...] = (*TABLES, "inverse")
