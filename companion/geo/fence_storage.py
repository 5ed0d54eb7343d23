"""What a fence set costs an autopilot's fence store, and how much room the store has.

PX4 counts fence items (64 fence points in dataman). ArduPilot counts bytes as well: its
fence store (``StorageManager::StorageFence``, 560 B on SITL copter) holds a 4 B header, then
per polygon (inclusion or exclusion) a type byte, a vertex-count byte and 8 B per vertex (lat,
lon as int32), per circle a type byte and 12 B (lat, lon, radius), per return point a type byte
and 8 B — ``AC_PolyFence_loader::fence_storage_space_required``; an upload over the store's
size is refused when it is committed ("Fence exceeds storage size", MAV_MISSION_ERROR). After
the items, ``write_fence`` writes a 1 B end-of-storage marker that formula does not count, so a
fit keeps that byte free too. The item limit, checked at MISSION_COUNT, is the store's size / 8
("Only 70 items are supported", MAV_MISSION_NO_SPACE). Pure arithmetic: no MAVLink, no shapely.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from companion.errors import ConfigError
from companion.geo.fences import Zone

#: Bytes of the store's format header (magic and three zero bytes).
STORAGE_HEADER_B = 4
#: The end-of-storage marker ``write_fence`` puts after the last item (not in ArduPilot's sum).
STORAGE_END_MARKER_B = 1
#: Bytes per polygon besides its vertices (type, vertex count), per vertex, per circle.
POLYGON_B, VERTEX_B, CIRCLE_B = 2, 8, 13
#: ArduPilot's item limit is its fence store's size divided by this (``max_items``).
ITEM_B = 8


def zone_items(z: Zone) -> int:
    """Fence items one zone takes: 1 for a circle, one per vertex for a polygon."""
    return 1 if z.kind == "circle" else len(z.vertices_ne)


def item_count(zones: Iterable[Zone]) -> int:
    """Fence items the zones take on the vehicle."""
    return sum(zone_items(z) for z in zones)


def zone_storage_b(z: Zone) -> int:
    """Bytes one zone takes in ArduPilot's fence store: 13 for a circle, 2 + 8·n for a polygon."""
    return CIRCLE_B if z.kind == "circle" else POLYGON_B + VERTEX_B * len(z.vertices_ne)


def storage_bytes(zones: Iterable[Zone]) -> int:
    """ArduPilot's ``fence_storage_space_required`` of the zones: 4 + Σ(2 + 8·n) + 13·circles (B)."""
    return STORAGE_HEADER_B + sum(zone_storage_b(z) for z in zones)


@dataclass(frozen=True, slots=True)
class FenceCapacity:
    """Room in a vehicle's fence: ``items`` fence items and, when not None, ``storage_b`` bytes
    of ArduPilot fence store. ``autopilot`` names the vehicle in messages ("ArduCopter")."""

    items: int
    storage_b: int | None = None
    autopilot: str = "the vehicle"

    def __post_init__(self) -> None:
        for name, least in (("items", 1), ("storage_b", STORAGE_HEADER_B + STORAGE_END_MARKER_B)):
            v = getattr(self, name)
            if v is None and name == "storage_b":
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise ConfigError(f"FenceCapacity.{name} must be an integer >= {least}, got {v!r}")

    @classmethod
    def of_storage(cls, storage_b: int, autopilot: str = "ArduCopter") -> "FenceCapacity":
        """An ArduPilot store of ``storage_b`` bytes: it also takes at most storage_b // 8 items."""
        return cls(max(1, storage_b // ITEM_B), storage_b, autopilot)

    def fits(self, items: int, bytes_: int) -> bool:
        """Whether ``items`` fence items costing ``bytes_`` (:func:`storage_bytes`) fit, the end
        marker included."""
        return items <= self.items and (self.storage_b is None or bytes_ + STORAGE_END_MARKER_B <= self.storage_b)

    def fits_zones(self, zones: Iterable[Zone]) -> bool:
        zs = list(zones)
        return self.fits(item_count(zs), storage_bytes(zs))

    def describe(self, items: int, bytes_: int) -> str:
        """E.g. "68 of 70 items, 590 B of ArduCopter's 560 B fence storage"."""
        s = f"{items} of {self.items} items"
        if self.storage_b is not None:
            s += f", {bytes_} B of {self._owner()} {self.storage_b} B fence storage"
        return s

    def _owner(self) -> str:
        return "the vehicle's" if self.autopilot == "the vehicle" else f"{self.autopilot}'s"


#: ArduCopter SITL (4.7): a 560 B store, so 70 items; PX4: 64 fence points, no byte limit.
ARDUCOPTER_SITL = FenceCapacity(70, 560, "ArduCopter")
PX4_FENCE = FenceCapacity(64, None, "PX4")
