"""Helpers for loopback flights: the real companion against the mock vehicle over UDP on 127.0.0.1."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MAP1 = REPO / "geofences" / "map1.json"

#: Used when the planner author's map #1 is not in the tree yet: same kind of scenario.
FALLBACK_MAP = {
    "frame": "local_ned", "bounds": [0, 0, 100, 100], "start": [5, 5], "goal": [90, 90],
    "obstacles": [[20, 10, 40, 60], [50, 40, 70, 95], [60, 0, 80, 30]],
}


@pytest.fixture
def map1(tmp_path: Path) -> Path:
    if MAP1.exists():
        return MAP1
    p = tmp_path / "map1.json"
    p.write_text(json.dumps(FALLBACK_MAP), encoding="utf-8")
    return p
