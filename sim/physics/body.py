"""The simulated airframe as one object: a command in, the next state out (ArduPilot SITL's
`Aircraft::update(input)` / `fill_fdm`). Owns the point mass, the autopilot's horizontal position
control flying the airframe in wind (sim/physics/horizontal.py, from the parameters it holds),
the tracking/estimator model and the battery; knows nothing of modes or MAVLink."""

from __future__ import annotations

import numpy as np

from . import point_mass as dyn
from .battery import Battery
from .horizontal import motion_for
from .position_control import ParamReader
from .tracking import Tracker, profile_for
from .wind import Wind, WindConfig


class Body:
    """The true state of one vehicle, stepped at a fixed dt_s."""

    def __init__(self, dialect: str, ideal: bool, seed: int, dt_s: float, yaw_rad: float = 0.0,
                 params: ParamReader | None = None, wind: WindConfig | None = None):
        self.dt_s = dt_s
        self.tracker = Tracker(profile_for(dialect, ideal), np.random.default_rng([seed, 1]), dt_s)
        self.battery = Battery()
        self._params: ParamReader = params if params is not None else {}
        self.wind = Wind(wind, np.random.default_rng([seed, 3]), dt_s) if wind is not None and not wind.calm else None
        self.motion = motion_for(dialect, self._params, self.wind, dt_s)
        self._state = dyn.PointMass(yaw_rad=yaw_rad)

    @property
    def state(self) -> dyn.PointMass:
        """The true kinematic state (frozen)."""
        return self._state

    @property
    def tilt_ne_rad(self) -> tuple[float, float]:
        """The airframe's lean (rad towards north, towards east); level on the ground."""
        return (0.0, 0.0) if self._state.on_ground else self.motion.airframe.tilt_ne_rad

    def step(self, cmd: dyn.Command, limits: dyn.Limits) -> dyn.PointMass:
        """One dt_s step under `cmd`, with the autopilot's parameters as they are now."""
        self.motion.retune(self._params)
        self._state = dyn.step(self._state, cmd, limits, self.dt_s, motion=self.motion)
        self.tracker.advance()
        return self._state

    def drain(self, armed: bool) -> None:
        """The battery over one step (drains while armed)."""
        if armed:
            self.battery.drain(self.dt_s)
