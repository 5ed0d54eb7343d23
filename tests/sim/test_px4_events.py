"""The mock's PX4 EVENTs are PX4's own: every name, text and argument layout is in PX4's event
metadata (companion/mavlink/data/px4_events.json, made from PX4 main's sources)."""

from __future__ import annotations

import struct

from companion.mavlink.px4_event_catalog import BASE_TYPES, default_catalog
from sim.autopilot.events import EVENTS, REPORTS, event_id, pack_event


def test_every_mock_event_is_a_px4_event_with_its_text_and_arguments():
    cat = default_catalog()
    for spec in EVENTS:
        real = cat.get(spec.id)
        assert real is not None, f"{spec.name}: PX4 sends no such event"
        assert real.name == spec.name and real.message == spec.text, spec.name
        sizes = [struct.calcsize("<" + cat._base(t)[0]) for t in real.args]
        assert struct.calcsize(spec.args_format or "<") == sum(sizes), spec.name


def test_mock_events_decode_to_what_px4_would_show():
    cat = default_catalog()
    texts = {}
    for text, specs in REPORTS.items():
        for spec in specs:
            msg = pack_event(spec, 0, 0, custom_mode=(6 << 16))
            payload = msg._raw_payload
            eid, = struct.unpack_from("<I", payload)
            texts[(text, spec.name)] = cat.text(eid, payload[13:])
    assert texts[("geofence: Hold", "commander_failsafe_enter_generic")] == "Failsafe activated: switching to Hold"
    assert texts[("offboard loss: RTL", "commander_failsafe_enter_generic")] == "Failsafe activated: switching to RTL"
    assert texts[("offboard loss: RTL", "check_modes_offboard_signal")] == "No offboard signal"
    assert texts[("GCS connection loss: switching to RTL", "commander_failsafe_enter")] == \
        "GCS connection loss: switching to RTL"
    assert texts[("Armed by external command", "commander_armed_by")] == "Armed by external command"
    assert texts[("Preflight Fail: No connection to the GCS", "check_rc_dl_no_dllink")] == \
        "No connection to the ground control station"


def test_no_mock_only_event_names():
    # the names the mock once used (never sent by PX4) are gone
    for name in ("geofence_violated", "arming_denied_health", "failsafe_offboard_lost", "offboard_not_available"):
        assert all(s.id != event_id(name) for s in EVENTS)
    assert set(BASE_TYPES) >= {"uint8_t", "uint32_t", "float"}
