"""The simulated airframe as one object: a command in, the next state out (ArduPilot SITL's
`Aircraft::update(input)` / `fill_fdm`). Owns the point mass, the tracking/estimator model and
the battery; knows nothing of modes or MAVLink."""

from __future__ import annotations

import numpy as np

from . import point_mass as dyn
from .battery import Battery
from .tracking import Tracker, profile_for


class Body:
    """The true state of one vehicle, stepped at a fixed dt_s."""

    def __init__(self, dialect: str, ideal: bool, seed: int, dt_s: float, yaw_rad: float = 0.0):
        self.dt_s = dt_s
        self.tracker = Tracker(profile_for(dialect, ideal), np.random.default_rng([seed, 1]), dt_s)
        self.battery = Battery()
        self._state = dyn.PointMass(yaw_rad=yaw_rad)

    @property
    def state(self) -> dyn.PointMass:
        """The true kinematic state (frozen)."""
        return self._state

    def step(self, cmd: dyn.Command, limits: dyn.Limits) -> dyn.PointMass:
        """One dt_s step under `cmd`."""
        self._state = dyn.step(self._state, cmd, limits, self.dt_s, self.tracker.lag_s)
        self.tracker.advance()
        return self._state

    def drain(self, armed: bool) -> None:
        """The battery over one step (drains while armed)."""
        if armed:
            self.battery.drain(self.dt_s)
