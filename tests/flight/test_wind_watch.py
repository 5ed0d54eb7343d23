"""The wind watch against the mock's fitted ArduCopter motion: 12 m/s from the east overpowers a
copter at its 30° limit (as on SITL) and is told within seconds; 8 m/s is strong but held."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.flight.wind_watch import WindWatch, WindWatchConfig, tilt_ne_of, tilt_of
from sim.physics.horizontal import motion_for
from sim.physics.position_control import HorizontalTarget
from sim.physics.wind import Wind, WindConfig

DT = 0.02


def _hold(wind_mps: float, seconds: float = 30.0, target=(0.0, 0.0)):
    wind = Wind(WindConfig(wind_mps, 90.0), np.random.default_rng(0), DT)
    motion = motion_for("ardupilot", {"WPNAV_SPEED": 500.0}, wind, DT)
    watch = WindWatch(WindWatchConfig(tilt_limit_rad=math.radians(30.0)))
    n = e = vn = ve = 0.0
    tgt = HorizontalTarget(*target)
    verdicts = []
    worst = 0.0
    for k in range(int(seconds / DT)):
        n, e, vn, ve = motion.step(tgt, n, e, vn, ve)
        worst = max(worst, math.hypot(n - target[0], e - target[1]))
        v = watch.update(k * DT, motion.tilt_rad, np.array([vn, ve]), np.array([n, e]), np.array(target),
                         motion.airframe.tilt_ne_rad)
        if v is not None:
            verdicts.append((v, math.hypot(n - target[0], e - target[1])))
            if v.kind == "overpowered":
                break
    return verdicts, worst


def test_a_wind_beyond_the_tilt_limit_is_told_before_the_vehicle_is_blown_far():
    verdicts, _ = _hold(12.0)
    kinds = [v.kind for v, _ in verdicts]
    assert kinds[-1] == "overpowered"
    v, drift_m = verdicts[-1]
    assert drift_m < 15.0  # SITL was blown 41-95 m before anyone said a word
    assert v.limit_deg == pytest.approx(30.0) and v.tilt_deg >= 27.0
    assert 225.0 < v.drift_towards_deg < 315.0  # from the east: pushed west
    assert "wind beyond the vehicle's limit" in v.describe()


def test_eight_metres_per_second_is_strong_but_held():
    verdicts, worst = _hold(8.0)
    assert [v.kind for v, _ in verdicts] == ["strong"]
    assert worst < 1.5


def test_calm_says_nothing():
    verdicts, worst = _hold(0.0, 10.0)
    assert verdicts == [] and worst < 0.05


def test_a_calm_fast_flight_is_not_a_strong_wind():
    """Calm, 10 m/s north: the drag and the acceleration lean a fitted ArduCopter ~29°, at its limit
    but making way — neither strong wind (judged near rest) nor overpowered (it progresses)."""
    motion = motion_for("ardupilot", {"WPNAV_SPEED": 1000.0}, None, DT)
    watch = WindWatch(WindWatchConfig(tilt_limit_rad=math.radians(30.0)))
    n = e = vn = ve = 0.0
    worst = 0.0
    for k in range(int(20.0 / DT)):
        tgt = HorizontalTarget(n, e, 10.0, 0.0, velocity_only=True)
        n, e, vn, ve = motion.step(tgt, n, e, vn, ve)
        worst = max(worst, motion.tilt_rad)
        v = watch.update(k * DT, motion.tilt_rad, np.array([vn, ve]), np.array([n, e]), np.array([n + 50.0, e]),
                         motion.airframe.tilt_ne_rad)
        assert v is None, v
    assert worst > 0.7 * math.radians(30.0)  # it did lean as much as a strong wind asks


def test_an_overshoot_upwind_is_not_a_drift():
    """At the limit and moving away from its target — but upwind of its hover lean: momentum."""
    watch = WindWatch(WindWatchConfig(tilt_limit_rad=math.radians(30.0)))
    lean_into_east = (0.0, math.radians(22.0))
    watch.update(0.0, math.radians(22.0), np.zeros(2), np.zeros(2), np.zeros(2), lean_into_east)  # windy hover
    for k in range(100):
        v = watch.update(0.1 * k, math.radians(30.0), np.array([0.0, 2.0]), np.array([0.0, 5.0 + 0.2 * k]),
                         np.zeros(2), (0.0, -math.radians(30.0)))
        assert v is None or v.kind == "strong"
    west = [watch.update(10.0 + 0.1 * k, math.radians(30.0), np.array([0.0, -2.0]), np.array([0.0, -0.2 * k]),
                         np.array([0.0, 5.0]), lean_into_east) for k in range(40)]
    assert any(v is not None and v.kind == "overpowered" for v in west)  # blown downwind: told


def test_tilt_of_roll_and_pitch():
    assert tilt_of(0.0, 0.0) == 0.0
    assert tilt_of(math.radians(30), 0.0) == pytest.approx(math.radians(30))
    assert tilt_of(0.3, 0.4) > 0.4


def test_nothing_is_judged_without_a_target():
    watch = WindWatch()
    for k in range(500):
        assert watch.update(k * 0.1, math.radians(30), np.array([-3.0, 0.0]), np.array([0.0, 0.0]), None) is None


def test_the_lean_over_the_ground_from_roll_pitch_and_yaw():
    assert tilt_ne_of(0.0, -0.2, 0.0) == pytest.approx((0.2, 0.0))  # nose down heading north: north
    assert tilt_ne_of(0.2, 0.0, 0.0) == pytest.approx((0.0, 0.2))   # right side down: east
    n, e = tilt_ne_of(0.0, -0.2, math.pi / 2)                        # nose down heading east: east
    assert n == pytest.approx(0.0, abs=1e-12) and e == pytest.approx(0.2)
