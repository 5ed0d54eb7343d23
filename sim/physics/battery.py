"""The battery: a linear capacity model (5 %/min armed, ~20 min endurance) and its pack voltage."""

from __future__ import annotations

S_PER_PCT = 12.0  # seconds armed per percent


class Battery:
    """Remaining capacity (%, 0..100) and the pack voltage it gives."""

    def __init__(self, remaining_pct: float = 100.0):
        self.remaining_pct = remaining_pct

    def set(self, remaining_pct: float) -> None:
        if not (0.0 <= remaining_pct <= 100.0):
            raise ValueError(f"remaining_pct must be in [0, 100], got {remaining_pct}")
        self.remaining_pct = float(remaining_pct)

    def drain(self, dt_s: float) -> None:
        """Armed for dt_s seconds."""
        self.remaining_pct = max(0.0, self.remaining_pct - dt_s / S_PER_PCT)

    def voltage_mv(self) -> int:
        """Pack voltage (mV): 12.6 V full to 10.0 V empty, linear in remaining capacity."""
        return int(10000 + 26.0 * self.remaining_pct)
