"""Realistic tracking error and EKF noise for the mock vehicle (seeded; off with `ideal`).

Real autopilots do not sit on their position target: ArduCopter's truth track came 0.01–0.12 m
inside a 2 m margin at a corner whose targets lay exactly on the margin, PX4's 0.2–1 m, and PX4
SIH's EKF altitude wandered 9.2–11.7 m at a 10 m target. The controller's own overshoot and lag
come from the autopilot's position controller (sim/physics/); two cheap effects add the rest:

- a slow horizontal *wander* of the point the controller actually holds (gusts, estimator bias):
  an Ornstein-Uhlenbeck process added to every position target, so the truth moves too;
- EKF noise on the *reported* position only (a fast OU process per axis; PX4's vertical one is
  slow and large, as its barometer is in SIH).

Every process is advanced once per physics step from pre-drawn blocks of normals
(numpy.random.Generator, seeded), so a flight is reproducible and a tick costs a few multiplies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_BLOCK = 4096  # normals drawn at once


@dataclass(frozen=True, slots=True)
class TrackingProfile:
    """Magnitudes of one autopilot's tracking imperfections (metres, seconds)."""

    wander_sigma_m: float   # stationary std-dev of the held point's horizontal offset (per axis)
    wander_tau_s: float     # its correlation time
    ekf_h_sigma_m: float    # reported horizontal noise (per axis)
    ekf_h_tau_s: float
    ekf_v_sigma_m: float    # reported vertical noise
    ekf_v_tau_s: float

    def __post_init__(self) -> None:
        for name in self.__slots__:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"TrackingProfile.{name} must be a finite number >= 0, got {v!r}")


# Tuned so a corner flown with targets on a line crosses it by ~0.01-0.12 m (ArduCopter) and
# ~0.2-1 m (PX4), see tests/sim/test_realism.py.
ARDUPILOT_TRACKING = TrackingProfile(wander_sigma_m=0.03, wander_tau_s=4.0,
                                     ekf_h_sigma_m=0.02, ekf_h_tau_s=0.5, ekf_v_sigma_m=0.03, ekf_v_tau_s=1.0)
# PX4's estimate: on PX4 SIH the companion's clearance figure (from the EKF's position) read
# 0.17-0.45 m more than the truth at map #1's corners, a slowly drifting error (GPS-like), not
# white noise: 0.2 m per axis, correlated over 8 s (../shared/notes real-autopilots-observed.md).
PX4_TRACKING = TrackingProfile(wander_sigma_m=0.25, wander_tau_s=3.0,
                               ekf_h_sigma_m=0.2, ekf_h_tau_s=8.0, ekf_v_sigma_m=0.5, ekf_v_tau_s=3.0)
IDEAL_TRACKING = TrackingProfile(0.0, 1.0, 0.0, 1.0, 0.0, 1.0)


def profile_for(dialect: str, ideal: bool) -> TrackingProfile:
    """The tracking profile of a dialect ("ardupilot" | "px4"); IDEAL_TRACKING when ideal."""
    if ideal:
        return IDEAL_TRACKING
    return PX4_TRACKING if dialect == "px4" else ARDUPILOT_TRACKING


class _OU:
    """Discrete Ornstein-Uhlenbeck process x' = a x + b n for a fixed step (a = exp(-dt/tau))."""

    __slots__ = ("a", "b", "x")

    def __init__(self, sigma: float, tau_s: float, dt_s: float):
        self.a = math.exp(-dt_s / tau_s) if tau_s > 0 else 0.0
        self.b = sigma * math.sqrt(max(0.0, 1.0 - self.a * self.a))
        self.x = 0.0


class Tracker:
    """Wander of the held point and EKF noise, advanced one fixed step at a time."""

    def __init__(self, profile: TrackingProfile, rng: np.random.Generator, dt_s: float):
        self.profile = profile
        self.active = any((profile.wander_sigma_m, profile.ekf_h_sigma_m, profile.ekf_v_sigma_m))
        p = profile
        self._wn, self._we = _OU(p.wander_sigma_m, p.wander_tau_s, dt_s), _OU(p.wander_sigma_m, p.wander_tau_s, dt_s)
        self._nn, self._ne = _OU(p.ekf_h_sigma_m, p.ekf_h_tau_s, dt_s), _OU(p.ekf_h_sigma_m, p.ekf_h_tau_s, dt_s)
        self._nd = _OU(p.ekf_v_sigma_m, p.ekf_v_tau_s, dt_s)
        self._procs = (self._wn, self._we, self._nn, self._ne, self._nd)
        self._rng = rng
        self._block = np.empty(0)
        self._i = 0

    def advance(self) -> None:
        """One physics step of every process."""
        if not self.active:
            return
        if self._i + 5 > len(self._block):
            self._block = self._rng.standard_normal(_BLOCK * 5)
            self._i = 0
        blk, i = self._block, self._i
        for k, proc in enumerate(self._procs):
            proc.x = proc.a * proc.x + proc.b * float(blk[i + k])
        self._i = i + 5

    @property
    def wander_ne_m(self) -> tuple[float, float]:
        """Offset (north, east) of the point the position controller really holds."""
        return self._wn.x, self._we.x

    @property
    def ekf_ned_m(self) -> tuple[float, float, float]:
        """Error (north, east, down) of the reported position against the truth."""
        return self._nn.x, self._ne.x, self._nd.x
