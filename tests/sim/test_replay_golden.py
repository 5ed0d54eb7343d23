"""The mock vehicle replays a scripted ground station message for message (tests/sim/replay.py).

The golden files hold every outbound message of a sans-IO replay per dialect. A change to the
mock that changes what it sends shows here; when the change is meant (new physics), regenerate:
``BEELINE_REGEN_GOLDEN=1 pytest tests/sim/test_replay_golden.py`` and commit the files.
"""

from __future__ import annotations

import json
import os

import pytest

from tests.sim.replay import golden_path, replay


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_replay_matches_the_golden_messages(dialect):
    got = replay(dialect)
    path = golden_path(dialect)
    if os.environ.get("BEELINE_REGEN_GOLDEN") == "1":
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(got) + "\n")
        pytest.skip(f"regenerated {path}")
    want = path.read_text().splitlines()
    for i, (g, w) in enumerate(zip(got, want)):
        assert json.loads(g) == json.loads(w), f"{dialect}: message {i} differs"
    assert len(got) == len(want), f"{dialect}: {len(got)} messages, golden has {len(want)}"
