"""How the companion fuses its proximity sensors: :class:`SensorConfig` (frozen, validated).

Times are vehicle seconds (the mock's speedup divides them on the wall clock), lengths metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.errors import ConfigError


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """The sensing of one flight (``MissionConfig.sensors``; None there = no sensing at all).

    - ``stale_s``: this long without a reading message means the sensor stream stopped: the
      companion holds (in the guided mode, without sticks) and says why;
    - ``give_up_s``: held that long without readings, the flight ends with ``EXIT_SENSORS`` (11);
    - ``cell_m``: the occupancy grid's cell (companion/sensing/occupancy.py);
    - ``forget_s``: an occupied cell never re-hit for this long while beams pass through it is
      dropped (cells out of view are kept: not seen never means gone);
    - ``pad_m``: each fused rectangle is the bounding box of its hit points grown by this (range
      noise) and snapped outward to a ``pad_m`` grid, so noise alone rarely changes a shape;
    - ``max_range_m``: readings are used up to this range; a farther one only clears up to it
      (ArduPilot SITL's proximity reports up to 200 m: its 45° arcs would be 150 m wide and the
      grid would grow to hold them; the planner looks a region, 10 m, ahead);
    - ``clear_stop_m``: a beam clears the cells it passes through up to this short of its hit
      (a beam grazing a wall crosses the wall's own cells just before it hits);
    - ``clear_tol_m``: a beam clears a cell only where it crosses the box of the cell's hit points
      grown by this (a beam passing beside a wall's face or corner leaves it alone);
    - ``hit_logodds`` / ``free_logodds`` / ``max_logodds`` / ``occupied_logodds``: the log-odds
      update of a hit (one hit makes a cell occupied), of a beam passing through, the clamp and
      the occupied threshold;
    - ``dilate``: grow the occupied cells by one (N, S, E, W) before cutting them into rectangles (fewer,
      steadier rectangles; obstacles less than two cells apart may share one);
    - ``spread_deg``: beams wider than this (the 45° DISTANCE_SENSOR yaw sectors ArduPilot
      forwards) are fused as an arc of hit points over their width (the reading is the minimum of
      the sector, somewhere in it); narrower beams are one ray at their centre;
    - ``pose_gap_s``: a reading farther than this from the vehicle's pose history is not fused;
    - ``components``: component ids of the vehicle's system (besides the autopilot) whose sensor
      messages are accepted, e.g. (196,) for a companion that sends OBSTACLE_DISTANCE to PX4;
    - ``log_every`` / ``log_max_points``: every n-th reading message's hit points go to the
      flight log (``sensed`` records, for ``beeline plot``), at most this many points a flight;
    - ``max_cells``: the grid's size cap (it grows with the flight); hits beyond it are dropped.
    """

    stale_s: float = 1.0
    give_up_s: float = 30.0
    cell_m: float = 0.5
    forget_s: float = 120.0
    pad_m: float = 0.1
    clear_stop_m: float = 1.0
    clear_tol_m: float = 0.05
    hit_logodds: float = 1.0
    free_logodds: float = 0.35
    max_logodds: float = 3.0
    occupied_logodds: float = 0.5
    dilate: bool = True
    spread_deg: float = 10.0
    max_range_m: float = 25.0
    pose_gap_s: float = 0.5
    components: tuple[int, ...] = ()
    log_every: int = 5
    log_max_points: int = 50_000
    max_cells: int = 16_000_000

    def __post_init__(self) -> None:
        positive = ("stale_s", "give_up_s", "cell_m", "forget_s", "pad_m", "hit_logodds", "free_logodds",
                    "max_logodds", "occupied_logodds", "spread_deg", "pose_gap_s", "max_range_m")
        for name in positive:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"sensors: {name} must be a finite number > 0, got {v!r}")
        for name in ("clear_stop_m", "clear_tol_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"sensors: {name} must be a finite number >= 0, got {v!r}")
        if self.occupied_logodds > self.hit_logodds or self.hit_logodds > self.max_logodds:
            raise ConfigError("sensors: need occupied_logodds <= hit_logodds <= max_logodds (one hit makes a cell occupied)")
        if self.give_up_s < self.stale_s:
            raise ConfigError(f"sensors: give_up_s ({self.give_up_s!r}) must be >= stale_s ({self.stale_s!r})")
        for name in ("log_every", "log_max_points", "max_cells"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "log_max_points" else 1):
                raise ConfigError(f"sensors: {name} must be a positive int, got {v!r}")
        if not isinstance(self.dilate, bool):
            raise ConfigError(f"sensors: dilate must be a bool, got {self.dilate!r}")
        comps = tuple(self.components)
        if not all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= 255 for c in comps):
            raise ConfigError(f"sensors: components must be component ids 1..255, got {self.components!r}")
        object.__setattr__(self, "components", comps)
