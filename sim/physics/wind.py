"""Wind: a mean that blows *from* a direction (degrees true), plus seeded gusts.

The speed is the wind at and above ``ref_alt_m`` (10 m, the height weather reports give it
for); below, it weakens as √(alt / ref_alt_m), the profile ArduPilot SITL applies below
SIM_WIND_T_ALT (SIM_WIND_T 0), so a vehicle that descends finds less of it.

Gusts are an Ornstein-Uhlenbeck process per horizontal axis (standard deviation ``gust_mps``,
correlation time ``gust_tau_s``), advanced once per physics step from pre-drawn normals of a
seeded ``numpy.random.Generator``, so a flight in wind is reproducible. ``--wind
SPEED,FROM_DEG[,GUST]`` on ``beeline sim`` / ``beeline demo`` parses to a :class:`WindConfig`.
ArduPilot SITL's SIM_WIND_SPD / SIM_WIND_DIR / SIM_WIND_TURB are the same three numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_BLOCK = 4096


@dataclass(frozen=True, slots=True)
class WindConfig:
    """A wind of ``speed_mps`` from ``from_deg`` (true), with gusts of ``gust_mps`` (1 sigma)."""

    speed_mps: float = 0.0
    from_deg: float = 0.0
    gust_mps: float = 0.0
    gust_tau_s: float = 2.0
    ref_alt_m: float = 10.0   # full speed at and above this height; √(alt / ref) below (0: everywhere)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_mps) and 0.0 <= self.speed_mps <= 40.0):
            raise ValueError(f"wind speed must be 0..40 m/s, got {self.speed_mps!r}")
        if not math.isfinite(self.from_deg):
            raise ValueError(f"wind direction must be a finite number of degrees, got {self.from_deg!r}")
        if not (math.isfinite(self.gust_mps) and 0.0 <= self.gust_mps <= 20.0):
            raise ValueError(f"gust must be 0..20 m/s, got {self.gust_mps!r}")
        if not (math.isfinite(self.gust_tau_s) and self.gust_tau_s > 0.0):
            raise ValueError(f"gust correlation time must be > 0 s, got {self.gust_tau_s!r}")
        if not (math.isfinite(self.ref_alt_m) and self.ref_alt_m >= 0.0):
            raise ValueError(f"wind reference height must be >= 0 m, got {self.ref_alt_m!r}")

    def scale_at(self, alt_m: float) -> float:
        """The fraction of the wind at ``alt_m`` above the ground."""
        if self.ref_alt_m <= 0.0 or alt_m >= self.ref_alt_m:
            return 1.0
        return math.sqrt(max(0.0, alt_m) / self.ref_alt_m)

    @property
    def calm(self) -> bool:
        return self.speed_mps == 0.0 and self.gust_mps == 0.0

    @property
    def mean_ne_mps(self) -> tuple[float, float]:
        """The mean air velocity over the ground (NE m/s): a wind *from* the east blows west."""
        a = math.radians(self.from_deg)
        return -self.speed_mps * math.cos(a), -self.speed_mps * math.sin(a)

    @classmethod
    def parse(cls, text: str) -> WindConfig:
        """``SPEED,FROM_DEG[,GUST]`` (m/s, degrees true, m/s); ValueError naming what is wrong."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) not in (2, 3):
            raise ValueError(f"--wind wants SPEED,FROM_DEG[,GUST], got {text!r}")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"--wind wants numbers SPEED,FROM_DEG[,GUST], got {text!r}") from None
        return cls(values[0], values[1] % 360.0 if math.isfinite(values[1]) else values[1],
                   values[2] if len(values) == 3 else 0.0)

    def describe(self) -> str:
        gust = f", gusts {self.gust_mps:g} m/s" if self.gust_mps else ""
        return f"{self.speed_mps:g} m/s from {self.from_deg:g}°{gust}"


class Wind:
    """The air's velocity over the ground now (NE m/s), one physics step at a time."""

    def __init__(self, config: WindConfig, rng: np.random.Generator, dt_s: float):
        self.config = config
        self._mean = config.mean_ne_mps
        self._a = math.exp(-dt_s / config.gust_tau_s)
        self._b = config.gust_mps * math.sqrt(max(0.0, 1.0 - self._a * self._a))
        self._gn = self._ge = 0.0
        self._scale = 1.0
        self._rng = rng
        self._block = np.empty(0)
        self._i = 0

    def advance(self) -> None:
        """One physics step of the gusts."""
        if self._b == 0.0:
            return
        if self._i + 2 > len(self._block):
            self._block = self._rng.standard_normal(_BLOCK * 2)
            self._i = 0
        self._gn = self._a * self._gn + self._b * float(self._block[self._i])
        self._ge = self._a * self._ge + self._b * float(self._block[self._i + 1])
        self._i += 2

    def at_altitude(self, alt_m: float) -> None:
        """The vehicle's height above the ground now (the profile's scale)."""
        self._scale = self.config.scale_at(alt_m)

    @property
    def ne_mps(self) -> tuple[float, float]:
        k = self._scale
        return k * (self._mean[0] + self._gn), k * (self._mean[1] + self._ge)
