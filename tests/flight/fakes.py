"""A tiny scripted autopilot on loopback UDP for protocol tests of the vehicle facade (no physics)."""

from __future__ import annotations

import asyncio

from pymavlink.dialects.v20 import ardupilotmega as mav2


class FakeAutopilot(asyncio.DatagramProtocol):
    """Answers commands from ``results`` (command id → MAV_RESULT, default ACCEPTED), serves
    ``mission[type]`` for download, stores uploads, streams position/home at ``rate_hz``."""

    def __init__(self, autopilot=mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, drop_first_requests: int = 0) -> None:
        self.mav = mav2.MAVLink(self, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.autopilot = autopilot
        self.results: dict[int, int] = {}
        self.statustext: dict[int, str] = {}
        self.mission: dict[int, list] = {0: [], 1: []}
        self.uploaded: dict[int, list] = {}
        self._upload: dict[int, tuple[int, list]] = {}
        self.commands: list = []
        self.peer = None
        self.transport = None
        self.custom_mode = 0
        self.armed = False
        self.drop_requests = drop_first_requests
        self._buf: list[bytes] = []

    def write(self, buf):
        if self.transport is not None and self.peer is not None:
            self.transport.sendto(bytes(buf), self.peer)

    def connection_made(self, transport):
        self.transport = transport

    @property
    def port(self) -> int:
        return self.transport.get_extra_info("sockname")[1]

    def datagram_received(self, data, addr):
        self.peer = addr
        for m in self.mav.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA":
                self.handle(m)

    def send(self, msg):
        self.mav.send(msg)

    def heartbeat(self):
        base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        self.send(mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_QUADROTOR, self.autopilot, base, self.custom_mode, 4, 3))

    def telemetry(self):
        self.send(mav2.MAVLink_global_position_int_message(0, 473977420, 85455940, 488000, 0, 0, 0, 0, 0))
        self.send(mav2.MAVLink_local_position_ned_message(0, 0, 0, 0, 0, 0, 0))
        self.send(mav2.MAVLink_home_position_message(473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))

    async def run(self, rate_hz: float = 20.0):
        while True:
            if self.peer is not None:
                self.heartbeat()
                self.telemetry()
            await asyncio.sleep(1.0 / rate_hz)

    def handle(self, m):
        t = m.get_type()
        if t == "COMMAND_LONG":
            self.commands.append(m)
            res = self.results.get(m.command, mav2.MAV_RESULT_ACCEPTED)
            if res is None:
                return  # never answer
            if m.command == mav2.MAV_CMD_DO_SET_MODE and res == mav2.MAV_RESULT_ACCEPTED:
                self.custom_mode = int(m.param2)
            if m.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM and res == mav2.MAV_RESULT_ACCEPTED:
                self.armed = m.param1 == 1
            self.send(mav2.MAVLink_command_ack_message(m.command, res, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
            if m.command in self.statustext:
                self.send(mav2.MAVLink_statustext_message(mav2.MAV_SEVERITY_CRITICAL, self.statustext[m.command].encode()))
        elif t == "MISSION_REQUEST_LIST":
            self.send(mav2.MAVLink_mission_count_message(m.get_srcSystem(), m.get_srcComponent(),
                                                         len(self.mission[m.mission_type]), m.mission_type))
        elif t == "MISSION_REQUEST_INT":
            if self.drop_requests > 0:
                self.drop_requests -= 1
                return
            it = self.mission[m.mission_type][m.seq]
            self.send(it.to_msg((m.get_srcSystem(), m.get_srcComponent())))
        elif t == "MISSION_COUNT":
            self._upload[m.mission_type] = (m.count, [])
            if m.count == 0:
                self.send(mav2.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(), 0, m.mission_type))
            else:
                self.send(mav2.MAVLink_mission_request_int_message(m.get_srcSystem(), m.get_srcComponent(), 0, m.mission_type))
        elif t == "MISSION_ITEM_INT":
            count, items = self._upload[m.mission_type]
            if m.seq == len(items):
                items.append(m)
            if len(items) < count:
                self.send(mav2.MAVLink_mission_request_int_message(m.get_srcSystem(), m.get_srcComponent(), len(items), m.mission_type))
            else:
                self.uploaded[m.mission_type] = items
                self.send(mav2.MAVLink_mission_ack_message(m.get_srcSystem(), m.get_srcComponent(), 0, m.mission_type))


async def start_fake(**kw):
    loop = asyncio.get_running_loop()
    transport, fake = await loop.create_datagram_endpoint(lambda: FakeAutopilot(**kw), local_addr=("127.0.0.1", 0))
    task = asyncio.ensure_future(fake.run())
    return fake, transport, task
