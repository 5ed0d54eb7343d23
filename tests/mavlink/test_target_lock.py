"""One vehicle, chosen on purpose: spoofed HEARTBEATs never capture the target; udp links lock to its address."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.mavlink.errors import LinkError, LinkTimeout
from companion.mavlink.link import LinkConfig, open_link

from .peers import Sender, udp_peer, until

pytestmark = pytest.mark.timeout(30)


def cfg(**kw) -> LinkConfig:
    return LinkConfig(url="udpin:127.0.0.1:0", heartbeat_hz=0, **kw)


async def test_spoofed_heartbeat_from_another_sysid_first_is_not_adopted():
    async with open_link(cfg(target_system=7)) as link:
        link.feed(Sender(9, 1).heartbeat())
        assert link.target is None
        assert link.other_autopilots == [(9, 1)]
        with pytest.raises(LinkTimeout, match="heard only 9/1"):
            await link.wait_target(0.05)
        link.feed(Sender(7, 1).heartbeat())
        assert await link.wait_target(1) == (7, 1)
        assert link.mav.srcSystem == 7


async def test_spoofed_heartbeat_from_another_compid_first_is_not_adopted():
    async with open_link(cfg(target_system=7, target_component=1)) as link:
        link.feed(Sender(7, 2).heartbeat())  # same system, another component claiming to be an autopilot
        assert link.target is None and link.other_autopilots == [(7, 2)]
        link.feed(Sender(7, 1).heartbeat())
        assert link.target == (7, 1)


async def test_second_autopilot_after_the_target_is_reported_never_adopted(caplog):
    async with open_link(cfg()) as link:
        link.feed(Sender(1, 1).heartbeat())
        assert link.target == (1, 1)
        for _ in range(3):
            link.feed(Sender(2, 1).heartbeat())  # another vehicle
            link.feed(Sender(1, 5).heartbeat())  # another component of ours claiming to be an autopilot
        assert link.target == (1, 1) and link.target_heartbeat.get_srcSystem() == 1
        assert link.other_autopilots == [(2, 1), (1, 5)]
        assert link.counters.other_autopilot_heartbeats == 6
        warnings = [r for r in caplog.records if "second autopilot" in r.getMessage()]
        assert len(warnings) == 2  # once per intruder


async def test_gcs_and_onboard_heartbeats_are_never_targets_nor_reported():
    async with open_link(cfg()) as link:
        for t in (mav2.MAV_TYPE_GCS, mav2.MAV_TYPE_ONBOARD_CONTROLLER, mav2.MAV_TYPE_GIMBAL, mav2.MAV_TYPE_CAMERA):
            link.feed(Sender(1, 100 + t).heartbeat(mav_type=t))
        link.feed(Sender(1, 3).heartbeat(autopilot=mav2.MAV_AUTOPILOT_INVALID))
        assert link.target is None and link.other_autopilots == []


async def test_is_from_target_needs_sysid_and_compid():
    async with open_link(cfg()) as link:
        assert not link.is_from_target(link.feed(Sender(1, 1).position())[0])  # no target yet
        link.feed(Sender(1, 1).heartbeat())
        assert link.is_from_target(link.feed(Sender(1, 1).position())[0])
        assert not link.is_from_target(link.feed(Sender(1, 2).position())[0])
        assert not link.is_from_target(link.feed(Sender(3, 1).position())[0])


def test_target_ids_are_validated():
    for bad in ({"target_system": 0}, {"target_system": 256}, {"target_component": 0}, {"signing_future_s": -1.0}):
        with pytest.raises(LinkError):
            cfg(**bad)


async def test_udpin_locks_to_the_vehicle_address():
    vehicle_sock, spoof_sock = await udp_peer(), await udp_peer()
    vehicle, spoof = Sender(1, 1), Sender(1, 1)  # the spoofer even uses the vehicle's ids
    try:
        async with open_link(cfg()) as link:
            addr = ("127.0.0.1", link.local_address[1])
            seen = []
            link.add_listener(seen.append)
            vehicle_sock.transport.sendto(vehicle.heartbeat(), addr)
            await link.wait_target(5)
            assert link.target_address == vehicle_sock.address
            spoof_sock.transport.sendto(spoof.heartbeat(), addr)
            spoof_sock.transport.sendto(spoof.position(), addr)
            await until(lambda: link.counters.foreign_datagrams == 2)
            vehicle_sock.transport.sendto(vehicle.position(), addr)
            await until(lambda: any(m.get_type() == "GLOBAL_POSITION_INT" for m in seen))
            assert [m.get_type() for m in seen] == ["HEARTBEAT", "GLOBAL_POSITION_INT"]
            assert link.counters.drops == 0  # the spoofer's sequence numbers never mixed in
            link.send_heartbeat()  # replies go to the vehicle, not to the last sender
            await until(lambda: vehicle_sock.rx)
            assert spoof_sock.rx == []
    finally:
        vehicle_sock.transport.close()
        spoof_sock.transport.close()


async def test_udpin_before_the_lock_answers_valid_senders_only():
    noise_sock, vehicle_sock = await udp_peer(), await udp_peer()
    try:
        async with open_link(cfg()) as link:
            addr = ("127.0.0.1", link.local_address[1])
            vehicle_sock.transport.sendto(Sender(1, 1).heartbeat(), addr)
            await link.wait_target(5)
            noise_sock.transport.sendto(b"\x00garbage that is no MAVLink", addr)
            await until(lambda: link.counters.foreign_datagrams == 1)
            link.send_heartbeat()
            await until(lambda: vehicle_sock.rx)
            assert noise_sock.rx == []
    finally:
        noise_sock.transport.close()
        vehicle_sock.transport.close()


async def test_udpout_drops_datagrams_from_strangers_after_the_lock():
    vehicle_sock, stranger_sock = await udp_peer(), await udp_peer()
    try:
        async with open_link(LinkConfig(url=f"udpout:127.0.0.1:{vehicle_sock.address[1]}", heartbeat_hz=0)) as link:
            addr = ("127.0.0.1", link.local_address[1])
            vehicle_sock.transport.sendto(Sender(1, 1).heartbeat(), addr)
            await link.wait_target(5)
            stranger_sock.transport.sendto(Sender(2, 1).heartbeat(), addr)
            await until(lambda: link.counters.foreign_datagrams == 1)
            assert link.other_autopilots == []  # dropped before parsing
    finally:
        vehicle_sock.transport.close()
        stranger_sock.transport.close()
