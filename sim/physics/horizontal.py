"""The vehicle's horizontal motion: an autopilot's position controller flying an airframe in wind.

:class:`HorizontalMotion` joins the three parts of :mod:`sim.physics` for one vehicle and steps
them at a fixed sub-step (the controllers run at 400 Hz on ArduCopter and 50–250 Hz on PX4; the
sub-step keeps the attitude lag and the jerk shaper stable at the mock's 50 Hz physics step).
The controller acts on the *estimated* position (truth + the estimator's error), so a GPS glitch
or an EKF drift moves the truth, as it does on a real vehicle.

:func:`motion_for` picks the controller by dialect and reads its constants from the vehicle's
parameters, so the companion's parameter writes (WPNAV_SPEED, MPC_XY_VEL_MAX …) change the
motion as they change a real vehicle's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from .airframe import ARDUCOPTER_AIRFRAME, PX4_SIH_AIRFRAME, Airframe, AirframeModel
from .position_control import (ArduCopterGains, ArduCopterPositionControl, HorizontalTarget, ParamReader,
                               PX4Gains, PX4PositionControl)
from .wind import Wind

SUBSTEP_S = 0.005


class PositionController(Protocol):
    gains: Any

    def reset(self, pn: float, pe: float, vn: float, ve: float, trim_n: float = 0.0, trim_e: float = 0.0) -> None: ...

    def update(self, target: HorizontalTarget, pn: float, pe: float, vn: float, ve: float,
               dt: float, target_age_s: float = 0.0) -> tuple[float, float, bool]: ...


class HorizontalMotion:
    """One vehicle's horizontal position and velocity under its autopilot's control. Owns its state."""

    def __init__(self, controller: PositionController, airframe: AirframeModel, wind: Wind | None,
                 dt_s: float, substep_s: float = SUBSTEP_S,
                 gains_from: Callable[[ParamReader], Any] | None = None):
        self.n_sub = max(1, int(round(dt_s / substep_s)))
        self.sub_s = dt_s / self.n_sub
        self.controller = controller
        self.airframe = Airframe(airframe, self.sub_s)
        self.wind = wind
        self._flying = False
        self.limited = False
        self._gains_from = gains_from
        self._params_seen: int | None = None  # the parameter store's generation the gains are of

    def retune(self, params: ParamReader) -> None:
        """Take the autopilot's current parameters (a changed WPNAV_SPEED, MPC_XY_VEL_MAX …)."""
        if self._gains_from is None:
            return
        generation = getattr(params, "generation", None)  # the mock's store counts its changes
        if generation is not None and generation == self._params_seen:
            return
        self._params_seen = generation
        gains = self._gains_from(params)
        if gains != self.controller.gains:
            self.controller.gains = gains

    @property
    def tilt_rad(self) -> float:
        return self.airframe.tilt_rad

    def ground(self) -> None:
        """On the ground (or not under horizontal control): the next flight starts afresh."""
        self._flying = False
        self.limited = False

    def step(self, target: HorizontalTarget, pn: float, pe: float, vn: float, ve: float,
             est_dn: float = 0.0, est_de: float = 0.0, target_age_s: float = 0.0) -> tuple[float, float, float, float]:
        """Advance ``dt_s``: the new true (north, east, vn, ve). ``est_d*`` is the estimate's error."""
        if not self._flying:
            wn, we = self.wind.ne_mps if self.wind is not None else (0.0, 0.0)
            dn, de = self.airframe.model.drag(vn - wn, ve - we)
            # start trimmed against the air: a vehicle already flying holds its wind
            self.controller.reset(pn + est_dn, pe + est_de, vn, ve, -dn, -de)
            self.airframe.reset(-dn, -de)
            self._flying = True
        h = self.sub_s
        limited = False
        if self.wind is not None:
            self.wind.advance()  # gusts move once per physics step (the Wind's own step)
            wn, we = self.wind.ne_mps
        else:
            wn = we = 0.0
        for _ in range(self.n_sub):
            an, ae, lim = self.controller.update(target, pn + est_dn, pe + est_de, vn, ve, h, target_age_s)
            limited = limited or lim
            tn, te = self.airframe.step(an, ae)
            dn, de = self.airframe.model.drag(vn - wn, ve - we)
            acc_n, acc_e = tn + dn, te + de
            pn += vn * h + 0.5 * acc_n * h * h
            pe += ve * h + 0.5 * acc_e * h * h
            vn += acc_n * h
            ve += acc_e * h
            target_age_s += h
        self.limited = limited
        return pn, pe, vn, ve


def motion_for(dialect: str, params: ParamReader, wind: Wind | None, dt_s: float) -> HorizontalMotion:
    """The fitted horizontal motion of a dialect ("ardupilot" | "px4") with its parameters."""
    if dialect == "px4":
        return HorizontalMotion(PX4PositionControl(PX4Gains.from_params(params)), PX4_SIH_AIRFRAME, wind, dt_s,
                                gains_from=PX4Gains.from_params)
    return HorizontalMotion(ArduCopterPositionControl(ArduCopterGains.from_params(params)), ARDUCOPTER_AIRFRAME,
                            wind, dt_s, gains_from=ArduCopterGains.from_params)
