"""A member's feed admits a target only if everything its vehicle may still fly to stays clear of
the others, and a hold at a stale position is a move it refuses (the vehicle keeps its target)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from companion.fleet.board import FleetBoard, Sample
from companion.fleet.config import FleetConfig
from companion.fleet.feed import MemberFeed
from companion.flight.streamer import SetpointStreamer
from companion.flight.target_ledger import TargetLedger
from companion.geo.frames import LocalFrame
from companion.geo.obstacles import ObstacleSet
from companion.world import World

FRAME = LocalFrame(47.0, 8.0, 500.0)


class _Vehicle:
    """What a feed reads of a vehicle: frame, position, telemetry clock, the ledger of targets."""

    def __init__(self, pos):
        self.frame, self.time_scale, self.target = FRAME, 1.0, (1, 1)
        self.pos = np.asarray(pos, dtype=float)
        self.targets = TargetLedger()
        self.state = SimpleNamespace(velocity_ned=(0.0, 0.0, 0.0), armed=True, global_position=None)
        self.link = SimpleNamespace(add_listener=lambda fn: (lambda: None))
        self.hold_guard = None
        self.now = 0.0

    def position_ne(self):
        return self.pos.copy()

    def position_age_s(self):
        return 0.0

    def vehicle_time_s(self):
        return self.now

    def is_landed(self):
        return False


def _pair():
    board, cfg = FleetBoard(), FleetConfig(separation_m=5.0)
    me, other = board.join(1, "me"), board.join(2, "other")
    feed = MemberFeed(board, me, cfg, margin_m=1.0, near_m=11.0)
    v = _Vehicle([0.0, 0.0])
    feed.attach(v)
    # the other hovers 20 m east, going nowhere
    other.sample = lambda: Sample(np.array([0.0, 20.0]), np.zeros(2), 0.0, True)
    other.target = np.array([0.0, 20.0])
    feed.refresh(World(ObstacleSet()), 0.0)
    return feed, v


def test_a_target_is_refused_when_a_late_target_would_lead_the_vehicle_past_the_other():
    feed, v = _pair()
    north = np.array([10.0, 0.0])
    assert feed.admits(v.pos, north)  # in step with the vehicle: the straight step decides
    # an old target 40 m east, beyond the other, not yet reported by the vehicle
    v.targets.sent(np.array([0.0, 40.0]), 0.0)
    v.targets.reported(np.array([0.0, 40.0]), 0.0)
    v.targets.sent(np.array([0.0, 2.0]), 0.5)
    assert not feed.admits(v.pos, north)
    assert feed.refused == 1


def test_a_hold_at_a_stale_position_keeps_the_target_when_it_would_be_a_move():
    feed, v = _pair()
    s = SetpointStreamer.__new__(SetpointStreamer)  # only its hold logic: no link, no task
    from companion.flight.control import Control

    s.control, s.hold_guard, s.holds_kept_target = Control(), v.hold_guard, 0
    s.position_ne = v.position_ne  # type: ignore[method-assign]
    s.control.hold_at(np.array([0.0, -10.0]), "a target west")
    # no target pending beyond the current one: a hold is a hold
    v.targets.sent(np.array([0.0, -10.0]), 0.0)
    s.hold_here()
    assert s.control.target_ne.tolist() == [0.0, 0.0] and s.holds_kept_target == 0
    # a target 40 m east was sent before the other came between (an aircraft, a vehicle whose link
    # dropped), and the vehicle has not reported it: it is nearly there, so "here" (the measured
    # position, seconds old) lies back across the other — the hold keeps the target
    s.control.hold_at(np.array([0.0, 40.0]), "a target east")
    v.targets.sent(np.array([0.0, 40.0]), 1.0)
    s.hold_here()
    assert s.control.target_ne.tolist() == [0.0, 40.0] and s.holds_kept_target == 1
