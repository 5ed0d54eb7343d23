"""The airframe's horizontal response: tilt that lags the controller's demand, drag, and wind.

The position controllers (:mod:`sim.physics.position_control`) ask for a horizontal
acceleration. A multicopter makes it by tilting its thrust: the tilt follows the demand with the
attitude loop's time constant (ArduCopter's ATC_INPUT_TC shaping and rate loop; PX4's attitude
and rate loops), after a short transport delay (the scheduler, the estimator, the motors), and
the air pushes back with drag on the *air-relative* velocity, so a wind is a force the
controller's integrator must hold off and a tilt limit the vehicle can run out of.

drag (m/s²) = linear·v_air + quadratic·v_air·|v_air|.

The constants are fitted to recorded SITL traces (tests/data/traces/, tools/fit_traces.py):
ArduCopter SITL's ``+`` frame holds 8 m/s of wind at 22° of roll and cruises 10 m/s near its
30° limit; PX4 SIH's drag is SIH_KDV / SIH_MASS = 1 /s, linear (sih.cpp).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True, slots=True)
class AirframeModel:
    """One airframe's horizontal response constants (SI units)."""

    tilt_tau_s: float        # first-order time constant of the achieved thrust acceleration
    delay_s: float           # transport delay from the controller's demand to the tilt's response
    drag_linear_per_s: float
    drag_quadratic_per_m: float
    tilt_rate_max_rps: float = math.inf   # the attitude loop's rate limit (PX4 MC_ROLLRATE_MAX)

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            if not (value >= 0.0 and (math.isfinite(value) or name == "tilt_rate_max_rps")):
                raise ValueError(f"AirframeModel.{name} must be a finite number >= 0, got {value!r}")

    def drag(self, van: float, vae: float) -> tuple[float, float]:
        """Drag deceleration (NE m/s²) at air-relative velocity (van, vae) m/s."""
        speed = math.hypot(van, vae)
        k = self.drag_linear_per_s + self.drag_quadratic_per_m * speed
        return -k * van, -k * vae


ARDUCOPTER_AIRFRAME = AirframeModel(tilt_tau_s=0.12, delay_s=0.06, drag_linear_per_s=0.30,
                                    drag_quadratic_per_m=0.024)
PX4_SIH_AIRFRAME = AirframeModel(tilt_tau_s=0.20, delay_s=0.10, drag_linear_per_s=1.0, drag_quadratic_per_m=0.0,
                                  tilt_rate_max_rps=math.radians(220.0))


class Airframe:
    """The achieved horizontal thrust acceleration (NE m/s²), lagging the demand. Owns its state."""

    def __init__(self, model: AirframeModel, dt_s: float):
        self.model = model
        self.dt_s = dt_s
        n_delay = max(0, int(round(model.delay_s / dt_s)))
        self._queue: deque[tuple[float, float]] = deque([(0.0, 0.0)] * n_delay, maxlen=max(1, n_delay))
        self._delayed = n_delay > 0
        self._k = 1.0 - math.exp(-dt_s / model.tilt_tau_s) if model.tilt_tau_s > 0 else 1.0
        self.thrust_n = 0.0
        self.thrust_e = 0.0
        self._tilt_n = 0.0
        self._tilt_e = 0.0

    def reset(self, an: float = 0.0, ae: float = 0.0) -> None:
        """Start level (or with the given thrust acceleration), nothing in the delay line."""
        for i in range(len(self._queue)):
            self._queue[i] = (an, ae)
        self.thrust_n, self.thrust_e = an, ae
        self._tilt_n, self._tilt_e = _tilt_of(an, ae)

    def step(self, demand_n: float, demand_e: float) -> tuple[float, float]:
        """Advance one step with the controller's demand; the achieved thrust acceleration.

        The lag and the rate limit act on the tilt vector (the thrust's lean, rad, per axis
        direction), and the acceleration is g·tan(tilt) along it."""
        if self._delayed:
            dn, de = self._queue[0]
            self._queue.append((demand_n, demand_e))
        else:
            dn, de = demand_n, demand_e
        want_n, want_e = _tilt_of(dn, de)
        step_n = (want_n - self._tilt_n) * self._k
        step_e = (want_e - self._tilt_e) * self._k
        cap = self.model.tilt_rate_max_rps * self.dt_s
        m = math.hypot(step_n, step_e)
        if m > cap:
            step_n, step_e = step_n * cap / m, step_e * cap / m
        self._tilt_n += step_n
        self._tilt_e += step_e
        self.thrust_n, self.thrust_e = _accel_of(self._tilt_n, self._tilt_e)
        return self.thrust_n, self.thrust_e

    @property
    def tilt_rad(self) -> float:
        """The lean of the thrust now (rad)."""
        return math.hypot(self._tilt_n, self._tilt_e)

    @property
    def tilt_ne_rad(self) -> tuple[float, float]:
        """The lean as a vector (rad): towards north, towards east."""
        return self._tilt_n, self._tilt_e


def _tilt_of(an: float, ae: float) -> tuple[float, float]:
    a = math.hypot(an, ae)
    if a <= 0.0:
        return 0.0, 0.0
    k = math.atan(a / GRAVITY_MPS2) / a
    return an * k, ae * k


def _accel_of(tn: float, te: float) -> tuple[float, float]:
    t = math.hypot(tn, te)
    if t <= 0.0:
        return 0.0, 0.0
    k = GRAVITY_MPS2 * math.tan(min(t, 1.5)) / t
    return tn * k, te * k
