"""`beeline bench fuzz`: the hostile traffic is seeded and of every kind, its "valid" frames are
valid MAVLink, and a ~2000-packet smoke run against each side reports counts that add up.

The tool is checked, not the targets: whether a target survived is what the fuzz reports
(docs/benchmarks.md); no timings are asserted.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.stress.fuzz import (COMPANION_MESSAGES, KIND_WEIGHTS, VEHICLE_MESSAGES, FuzzConfig, HostileTraffic,
                                   rss_kb, run_fuzz)


def _decoder():
    d = mav2.MAVLink(None)
    d.robust_parsing = True
    return d


def test_traffic_is_seeded_and_has_every_kind():
    a = HostileTraffic(np.random.default_rng(4), "vehicle", (255, 190)).batch(3000)
    b = HostileTraffic(np.random.default_rng(4), "vehicle", (255, 190)).batch(3000)
    assert a == b
    g = HostileTraffic(np.random.default_rng(5), "companion", (1, 1))
    pkts = g.batch(3000)
    assert all(isinstance(p, bytes) and 1 <= len(p) <= 1400 for p in pkts)
    assert all(g.counts[k] > 0 for k in KIND_WEIGHTS)


@pytest.mark.parametrize("side,names", [("vehicle", VEHICLE_MESSAGES), ("companion", COMPANION_MESSAGES)])
def test_hostile_field_frames_are_valid_mavlink_for_every_handled_message(side, names):
    g = HostileTraffic(np.random.default_rng(1), side, (1, 1))
    assert {c.msgname for c in g.classes} == set(names)
    seen, nonfinite = set(), 0
    for _ in range(1500):
        msg = g.hostile_message()
        try:
            frame = g._frame(msg)
        except Exception:  # noqa: BLE001 — the generator skips values the codec cannot pack
            continue
        (m,) = [x for x in _decoder().parse_buffer(frame) or []]
        assert m.get_type() == msg.get_type()     # CRC and length are right: the receiver's handler runs
        seen.add(m.get_type())
        nonfinite += any(isinstance(v, float) and not np.isfinite(v) for v in m.to_dict().values())
    assert seen == set(names) and nonfinite > 0


def test_forged_signatures_are_signed_frames_with_a_far_future_timestamp():
    g = HostileTraffic(np.random.default_rng(2), "companion", (1, 1))
    g.kinds, g.p = ["forged_signature"], np.array([1.0])
    g.counts = {"forged_signature": 0}
    frames = g.batch(50)
    assert all(f[0] == 0xFD and f[2] & mav2.MAVLINK_IFLAG_SIGNED for f in frames)
    stamps = [int.from_bytes(f[-12:-6], "little") for f in frames]
    assert max(stamps) > 2**48 - 2000


def test_rss_of_this_process():
    rss, hwm = rss_kb(__import__("os").getpid())
    assert rss is None or (rss > 0 and hwm >= rss)


@pytest.mark.timeout(90)
@pytest.mark.parametrize("target", ["sim", "fly"])
def test_fuzz_smoke_counts_add_up(target, tmp_path):
    small = tmp_path / "small.json"
    small.write_text(json.dumps({"frame": "local_ned", "origin": [-33.86, 151.21, 20.0], "bounds": [0, 0, 60, 60],
                                 "start": [5, 5], "goal": [50, 45], "obstacles": [[20, 15, 30, 35]]}))
    cfg = FuzzConfig(packets=2000, seed=3, target=target, rate_pps=2000, ports=16, speedup=20.0, map=str(small),
                     max_time_s=80.0, flight_timeout_s=60.0)
    seen = []
    rep = run_fuzz(cfg, on_target=seen.append)
    assert rep.targets and seen == rep.targets
    s = rep.summary()[target]
    assert s["runs"] == len(rep.targets)
    assert s["packets"] == sum(t.packets for t in rep.targets) <= 2000
    if target == "sim":
        assert [t.target for t in rep.targets] == ["sim", "sim-signed"]
        assert s["packets"] == 2000
    for t in rep.targets:
        assert sum(t.kinds.values()) >= t.packets
        assert not (t.crashed and t.hung)
        if target == "fly":
            assert t.arrived is not None and isinstance(t.target_changed, bool)
    assert json.loads(json.dumps(rep.to_json()))["summary"][target]["packets"] == s["packets"]
