"""The `paper` and `safe` profiles must stay exactly as they were before issue 6 (the paper
reproduction stays a reproduction): their paths on both paper maps, seeds 0..4, default
config (and `safe` with a 2 m margin), are recorded in tests/data/paper_regression.json and
must be reproduced bit for bit (the fixture stores the points rounded to 1e-9 and a sha256
of the exact float64 bytes).

Re-record (only when a change to these profiles is intended and documented):
``python tests/planning/test_paper_regression.py --record``."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.geo.formats import load_fences
from companion.geo.obstacles import ObstacleSet
from companion.planning.config import PlannerConfig
from companion.planning.planner import plan_path

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "data" / "paper_regression.json"
CASES = [
    (m, prof, margin, seed)
    for m in ("map1.json", "map2.json")
    for prof, margin in (("paper", 0.0), ("safe", 0.0), ("safe", 2.0))
    for seed in range(5)
]


def _key(m: str, prof: str, margin: float, seed: int) -> str:
    return f"{m}|{prof}|m{margin:g}|s{seed}"


def _digest(path: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(path, dtype="<f8").tobytes()).hexdigest()


def _plan(m: str, prof: str, margin: float, seed: int):
    fs = load_fences(ROOT / "geofences" / m)
    obs = ObstacleSet.from_fences(fs, margin_m=margin)
    cfg = PlannerConfig(profile=prof, margin_m=margin)  # type: ignore[arg-type]
    return plan_path(obs, fs.start_ne, fs.goal_ne, cfg, np.random.default_rng(seed), fs.bounds)


def _record() -> dict:
    out = {}
    for case in CASES:
        r = _plan(*case)
        out[_key(*case)] = {
            "success": bool(r.success),
            "steps": int(r.steps),
            "path": [[round(float(x), 9), round(float(y), 9)] for x, y in r.path],
            "sha256": _digest(r.path),
        }
    return out


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads(FIXTURE.read_text())


@pytest.mark.parametrize("case", CASES, ids=[_key(*c) for c in CASES])
def test_paper_and_safe_paths_unchanged(case, recorded):
    want = recorded[_key(*case)]
    r = _plan(*case)
    assert bool(r.success) == want["success"]
    assert int(r.steps) == want["steps"]
    assert _digest(r.path) == want["sha256"]
    assert np.array_equal(np.round(r.path, 9), np.asarray(want["path"]).reshape(-1, 2))


if __name__ == "__main__" and "--record" in sys.argv:
    FIXTURE.write_text(json.dumps(_record(), indent=None, separators=(",", ":")) + "\n")
    print(f"wrote {FIXTURE}")
