"""What the vehicle gives its autopilot (a Protocol), and the autopilot's read-only status record.

The autopilot owns its state; it reads the body's state, sends through the host and reports what
changed. Telemetry reads `AutopilotStatus`, a frozen snapshot, never the autopilot's fields.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

from ..config import Address, VehicleConfig
from ..physics.point_mass import PointMass
from ..state import Target


class Host(Protocol):
    """The vehicle, as its autopilot sees it."""

    config: VehicleConfig
    counters: dict[str, int]

    @property
    def mav(self) -> Any:
        """The encoder (sequence numbers, outgoing signing)."""

    @property
    def time_s(self) -> float:
        """Simulated seconds since boot."""

    @property
    def body(self) -> PointMass:
        """The true kinematic state (read-only)."""

    def send(self, msg: Any, only: Callable[[Address], bool] | None = None) -> None: ...

    def is_gcs(self, addr: Address) -> bool: ...

    def send_message_id(self, mid: int) -> None:
        """Build message `mid` from telemetry now and send it."""

    def knows(self, mid: int) -> bool:
        """Telemetry has a generator for `mid`."""

    def can_send(self, mid: int) -> bool:
        """Telemetry has a generator for `mid` and this vehicle sends it."""

    def log_event(self, record: dict[str, Any]) -> None:
        """One line of the truth log (nothing without a log)."""

    def state_changed(self) -> None:
        """Arm/disarm/mode/command: refresh the state snapshot."""

    def record_error(self, what: str, exc: BaseException) -> None:
        """An error of the mock's own code (sim/strict.py)."""


@dataclass(frozen=True, slots=True)
class AutopilotStatus:
    """What telemetry reads of the autopilot, at one instant."""

    mode: str
    behaviour: str
    custom_mode: int
    intended_custom_mode: int
    armed: bool
    armed_at_s: float | None
    gcs_failsafe: bool
    landed_state: int
    fence_action: int
    target: Target | None
    hold_point: tuple[float, float, float]
    takeoff_alt_m: float | None
    mission_seq: int
    mission_count: int
    last_event_sequence: int
    fence_enabled: bool = False   # FENCE_ENABLE (ArduPilot): FENCE_STATUS is sent only then
