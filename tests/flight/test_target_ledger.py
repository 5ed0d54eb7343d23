"""The targets a vehicle may still fly to: sent ones stay pending until it reports one of them."""

from __future__ import annotations

import numpy as np

from companion.flight.target_ledger import MAX_PENDING, TargetLedger


def test_a_target_stays_pending_until_the_vehicle_reports_it_or_a_later_one():
    led = TargetLedger()
    for i, t in enumerate(([0, 0], [5, 0], [10, 0])):
        led.sent(np.array(t, float), float(i))
        led.sent(np.array(t, float), i + 0.5)  # the stream re-sends the same target: not a new one
    assert led.pending(3.0).tolist() == [[0, 0], [5, 0], [10, 0]]
    led.reported(np.array([5.05, 0.0]), 3.5)  # the vehicle flies to the second one now
    assert led.pending(3.5).tolist() == [[5, 0], [10, 0]]
    assert led.unconfirmed(3.5) == 1
    assert led.max_latency_s == 2.5  # sent at 1.0, first reported at 3.5
    led.reported(np.array([10.0, 0.0]), 4.0)
    assert led.pending(4.0).tolist() == [[10, 0]] and led.unconfirmed(4.0) == 0
    led.reported(np.array([10.0, 0.0]), 60.0)  # still reporting it a minute on: no later arrival
    assert led.max_latency_s == 2.5


def test_a_report_that_matches_no_target_changes_nothing():
    led = TargetLedger()
    led.sent(np.array([0.0, 0.0]), 0.0)
    led.sent(np.array([5.0, 0.0]), 1.0)
    led.reported(np.array([40.0, 40.0]), 2.0)  # its own hold point in BRAKE, say
    assert len(led.pending(100.0)) == 2  # a reporting vehicle: only reports retire targets


def test_without_reports_the_last_seconds_are_kept_and_always_the_latest():
    led = TargetLedger(keep_s=5.0)
    for i in range(10):
        led.sent(np.array([float(i), 0.0]), float(i))
    assert led.pending(9.0)[:, 0].tolist() == [4, 5, 6, 7, 8, 9]
    assert led.pending(1000.0)[:, 0].tolist() == [9]


def test_a_link_that_never_delivers_keeps_a_bounded_ledger():
    led = TargetLedger()
    led.reported(np.array([1e6, 0.0]), 0.0)
    for i in range(MAX_PENDING + 10):
        led.sent(np.array([float(i), 0.0]), float(i))
    assert len(led.pending(0.0)) == MAX_PENDING and led.dropped == 10


def test_a_position_velocity_target_is_matched_where_the_vehicle_moved_it_on():
    """ArduCopter reports a pos+vel target advanced by its velocity (guided_pos_target_cm): the
    report 0.4 m on at 4 m/s, 0.1 s after sending, retires the targets before it."""
    led = TargetLedger(advance_s=3.0)
    v = np.array([4.0, 0.0])
    for i in range(5):
        led.sent(np.array([0.4 * i, 0.0]), 0.1 * i, v)
    led.reported(np.array([0.4 * 4 + 0.4, 0.02]), 0.5)
    assert led.pending(0.5).tolist() == [[1.6, 0.0]]
    # a position-only target is matched only where it was sent
    led2 = TargetLedger()
    led2.sent(np.array([0.0, 0.0]), 0.0)
    led2.sent(np.array([5.0, 0.0]), 1.0)
    led2.reported(np.array([5.4, 0.0]), 1.1)
    assert len(led2.pending(1.1)) == 2
    # nor further on than its velocity could have moved it in the time it has been out
    led3 = TargetLedger(advance_s=3.0)
    led3.sent(np.array([0.0, 0.0]), 0.0, v)
    led3.sent(np.array([0.5, 0.0]), 0.1, v)
    led3.reported(np.array([8.0, 0.0]), 0.2)
    assert len(led3.pending(0.2)) == 2
