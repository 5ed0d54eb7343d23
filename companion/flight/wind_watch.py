"""A wind the vehicle cannot fly against, told from what every autopilot reports.

Neither autopilot reports the wind by default (ArduCopter's EKF3 estimates none without drag
fusion; PX4 sends WIND_COV only with its wind estimator), so the companion judges it from three
signs the vehicle cannot hide, each sustained for ``sustain_s``:

- the lean (ATTITUDE roll and pitch) at its limit (ANGLE_MAX / MPC_TILTMAX_AIR): the autopilot has
  no more to give;
- the ground speed towards where the vehicle is sent is short of what was asked (below
  ``min_progress_mps``);
- the vehicle drifts: its speed over the ground *away* from its target exceeds ``drift_mps``
  (a target that runs ahead of a slow vehicle is not a drift: the vehicle must lose ground), and
  downwind — within 60° of the direction opposite to the lean it hovered at (an overshoot of a
  target upwind or across the wind is the vehicle's momentum, not the wind).

On ArduCopter SITL at 12 m/s from the east the copter sat at its 30° limit and was blown west at
2–4 m/s, 41–95 m, out of the operating area; at 8 m/s it held (22°). The watch says so early: a
verdict names the lean, the limit and the drift, and the flight acts on it (companion/flight).
Pure: no clock, no I/O; the caller feeds it vehicle time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class WindWatchConfig:
    """Thresholds (rad, s, m/s, m)."""

    tilt_limit_rad: float = math.radians(30.0)
    at_limit_fraction: float = 0.9      # "at its limit": lean ≥ this fraction of the limit
    strong_fraction: float = 0.7        # "strong wind": sustained lean ≥ this fraction (told once)
    sustain_s: float = 1.5
    min_progress_mps: float = 0.5
    drift_mps: float = 0.7
    #: "strong" is judged only this slow over the ground (m/s): in flight the lean also carries the
    #: drag and the acceleration (a calm ArduCopter leans 22° accelerating to 5 m/s and 29° at
    #: 10 m/s), near rest it is the wind's alone
    strong_below_mps: float = 1.5

    def __post_init__(self) -> None:
        if not (0.05 < self.tilt_limit_rad < 1.5):
            raise ValueError(f"tilt limit must be 3..85 degrees, got {math.degrees(self.tilt_limit_rad):.1f}")


@dataclass(frozen=True, slots=True)
class WindVerdict:
    """What the watch concluded: ``kind`` "strong" (told once) or "overpowered" (act now)."""

    kind: str
    t_s: float
    tilt_deg: float
    limit_deg: float
    drift_mps: float
    drift_towards_deg: float   # the direction the vehicle is pushed (degrees true)

    def describe(self) -> str:
        if self.kind == "strong":
            return (f"strong wind: leaning {self.tilt_deg:.0f}° of its {self.limit_deg:.0f}° limit to hold "
                    f"the track")
        return (f"wind beyond the vehicle's limit: leaning {self.tilt_deg:.0f}° of {self.limit_deg:.0f}° and "
                f"pushed {self.drift_mps:.1f} m/s towards {self.drift_towards_deg:.0f}°")


def tilt_ne_of(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float]:
    """The lean over the ground (rad towards north, towards east): nose down (pitch < 0) leans
    forward along the heading, right side down (roll > 0) to its right (small angles)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return -c * pitch_rad - s * roll_rad, -s * pitch_rad + c * roll_rad


def tilt_of(roll_rad: float, pitch_rad: float) -> float:
    """The lean of the body's z axis from the vertical (rad) for ATTITUDE's roll and pitch."""
    c = math.cos(roll_rad) * math.cos(pitch_rad)
    return math.acos(max(-1.0, min(1.0, c)))


class WindWatch:
    """Feeds on samples of (time, lean, velocity, position, target); says when wind wins. Owns its state."""

    def __init__(self, config: WindWatchConfig = WindWatchConfig()):
        self.config = config
        self._at_limit_since: float | None = None
        self._strong_since: float | None = None
        self._told_strong = False
        self.hover_lean_ne: np.ndarray | None = None   # the lean at the last windy hover
        self.max_tilt_rad = 0.0

    def update(self, t_s: float, tilt_rad: float, v_ne: np.ndarray, p_ne: np.ndarray,
               target_ne: np.ndarray | None, tilt_ne_rad: tuple[float, float] | None = None) -> WindVerdict | None:
        """One sample. ``target_ne`` is where the vehicle is sent (None: nothing asked, nothing judged);
        ``tilt_ne_rad`` the lean over the ground (None: downwind is not judged)."""
        cfg = self.config
        self.max_tilt_rad = max(self.max_tilt_rad, tilt_rad)
        v_arr = np.asarray(v_ne, dtype=float)
        if tilt_ne_rad is not None and float(np.hypot(*v_arr)) < 0.5 and tilt_rad > 0.5 * cfg.strong_fraction * cfg.tilt_limit_rad:
            self.hover_lean_ne = np.asarray(tilt_ne_rad, dtype=float)  # hovering against the wind
        if target_ne is None:
            self._at_limit_since = self._strong_since = None
            return None
        to_target = np.asarray(target_ne, dtype=float) - np.asarray(p_ne, dtype=float)
        dist = float(np.hypot(*to_target))
        v = np.asarray(v_ne, dtype=float)
        speed = float(np.hypot(*v))
        toward = float(v @ to_target / dist) if dist > 1e-6 else 0.0
        short = toward < cfg.min_progress_mps and (dist > 1.0)
        drifting = -toward > cfg.drift_mps and self._downwind(v)
        at_limit = tilt_rad >= cfg.at_limit_fraction * cfg.tilt_limit_rad
        if at_limit and short and drifting:
            if self._at_limit_since is None:
                self._at_limit_since = t_s
        else:
            self._at_limit_since = None
        if tilt_rad >= cfg.strong_fraction * cfg.tilt_limit_rad and speed < cfg.strong_below_mps:
            if self._strong_since is None:
                self._strong_since = t_s
        else:
            self._strong_since = None
        bearing = math.degrees(math.atan2(v[1], v[0])) % 360.0 if speed > 1e-6 else 0.0
        verdict = dict(t_s=t_s, tilt_deg=math.degrees(tilt_rad), limit_deg=math.degrees(cfg.tilt_limit_rad),
                       drift_mps=max(0.0, -toward) if dist > 1e-6 else speed, drift_towards_deg=bearing)
        if self._at_limit_since is not None and t_s - self._at_limit_since >= cfg.sustain_s:
            return WindVerdict("overpowered", **verdict)
        if (not self._told_strong and self._strong_since is not None
                and t_s - self._strong_since >= cfg.sustain_s):
            self._told_strong = True
            return WindVerdict("strong", **verdict)
        return None


    def _downwind(self, v: np.ndarray) -> bool:
        """Whether velocity ``v`` points within 60° of downwind (True when no hover lean is known)."""
        lean = self.hover_lean_ne
        if lean is None:
            return True
        speed, lm = float(np.hypot(*v)), float(np.hypot(*lean))
        if speed < 1e-6 or lm < 1e-6:
            return True
        return float(-(v @ lean)) / (speed * lm) >= math.cos(math.radians(60.0))
