"""BreachWatch: the flight is judged by the vehicle's reports and the measured track, never by belief."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.flight.breach import BreachWatch, is_breach_text
from companion.geo.obstacles import ObstacleSet


def _watch() -> BreachWatch:
    return BreachWatch(ObstacleSet.from_rects(np.array([[10.0, 10.0, 20.0, 20.0]])), target=None)


def test_breach_texts():
    for t in ("Fence Breached", "Polygon fence breached", "Geofence violated", "GEOFENCE BREACH"):
        assert is_breach_text(t), t
    for t in ("Fence breach cleared", "Fence disabled", "GPS Glitch", "Arming motors"):
        assert not is_breach_text(t), t


def test_fence_status_counts_the_rise_over_the_first_value():
    w = _watch()
    w.on_message(mav2.MAVLink_fence_status_message(0, 2, 0, 0))  # two breaches from before our flight
    assert w.count == 0
    w.on_message(mav2.MAVLink_fence_status_message(1, 3, 3, 1000))
    assert w.count == 1 and w.fence_status_count == 1


def test_texts_and_track_entries():
    from companion.mavlink.px4_events import px4_event_id
    from companion.mavlink.texts import VehicleText

    w = _watch()
    w.on_text(VehicleText(0.0, 2, "Fence Breached", 1, 1))
    gf = px4_event_id("check_gf_violation_custom_gf")
    w.on_text(VehicleText(0.0, 3, "Geofence violation: approaching or outside geofence", 1, 1, source="EVENT",
                          event_id=gf))
    w.on_text(VehicleText(0.0, 6, "Glitch cleared", 1, 1))
    # a PX4 EVENT is judged by its id: a mission check's words are no breach of the vehicle
    w.on_text(VehicleText(0.0, 3, "Geofence violation for mission", 1, 1, source="EVENT",
                          event_id=px4_event_id("navigator_mis_geofence_violation")))
    assert w.statustext_count == 2
    assert not w.on_position(np.array([5.0, 5.0]))
    assert w.on_position(np.array([15.0, 15.0]))       # entry
    assert not w.on_position(np.array([15.5, 15.0]))   # still inside: the same breach
    assert not w.on_position(np.array([25.0, 25.0]))
    assert w.on_position(np.array([12.0, 19.0]))       # a second entry
    assert w.track_count == 2 and w.count == 2
    assert w.summary()["breaches"] == 2
