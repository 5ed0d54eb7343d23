"""The fence and mission lists the autopilot stores: an upload committed (validated, ArduPilot's
storage bytes), a fence installed into the world's breach monitor, a new mission restarted."""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..world.fences import (CMD_RETURN_POINT, FENCE_COMMANDS, FenceError, FenceMonitor, Origin, Zone, rows_from_zones,
                            storage_bytes, zones_from_rows)
from .base import Autopilot
from .host import Host
from .missions import (MAV_MISSION_ACCEPTED, MAV_MISSION_ERROR, MAV_MISSION_INVALID, MAV_MISSION_TYPE_FENCE,
                       MAV_MISSION_TYPE_MISSION, MissionItem, MissionServer)

log = logging.getLogger(__name__)

M = mavlink


class FenceStore:
    """Commits uploads of the mission server (MissionServer's on_commit / on_no_space hooks)."""

    def __init__(self, host: Host, ap: Autopilot, missions: MissionServer, fence: FenceMonitor, origin: Origin):
        self._host = host
        self._ap = ap
        self._missions = missions
        self._fence = fence
        self._origin = origin

    def install(self, zones: list[Zone], update_list: bool) -> None:
        self._fence.set_zones(zones)
        if update_list:
            items = []
            for i, (cmd, p1, lat, lon) in enumerate(rows_from_zones(zones, self._origin)):
                items.append(MissionItem(i, M.MAV_FRAME_GLOBAL, cmd, 0, 0, p1, 0.0, 0.0, 0.0,
                                         int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, MAV_MISSION_TYPE_FENCE))
            self._missions.set_list(MAV_MISSION_TYPE_FENCE, items)

    def on_commit(self, mission_type: int, items: list[MissionItem]) -> int:
        if mission_type == MAV_MISSION_TYPE_FENCE:
            rows = [(it.command, it.param1, it.lat_deg, it.lon_deg) for it in items if it.command in FENCE_COMMANDS]
            try:
                zones = zones_from_rows(rows, self._origin.to_ne)
            except FenceError as exc:
                self._ap.report(f"Fence upload rejected: {exc}"[:50], M.MAV_SEVERITY_WARNING)
                return MAV_MISSION_INVALID
            need = storage_bytes(zones, sum(it.command == CMD_RETURN_POINT for it in items))
            if self._ap.dialect.fence_storage and need > self._host.config.fence_storage_b:
                # AC_PolyFence_loader::write_fence, after validation; the stored fence stays as it was
                log.info("fence upload refused: %d B over %d B of storage", need, self._host.config.fence_storage_b)
                self._host.log_event({"event": "upload_over_storage", "t_s": self._host.time_s, "bytes": need,
                                "storage_b": self._host.config.fence_storage_b})
                self._ap.report("Fence exceeds storage size", M.MAV_SEVERITY_WARNING)
                return MAV_MISSION_ERROR
            self.install(zones, update_list=False)
            log.info("fence uploaded: %d zones", len(zones))
            self._host.log_event({"event": "fence", "t_s": self._host.time_s, "zones": len(zones)})
        elif mission_type == MAV_MISSION_TYPE_MISSION:
            self._ap.navigator.restart()
        return MAV_MISSION_ACCEPTED

    def on_no_space(self, mission_type: int, count: int, capacity: int) -> None:
        """An upload larger than the vehicle holds: ArduPilot says so (MissionItemProtocol.cpp), PX4 does not."""
        self._host.log_event({"event": "upload_no_space", "t_s": self._host.time_s, "mission_type": mission_type,
                        "count": count, "capacity": capacity})
        self._ap.on_no_space(mission_type, count, capacity)
