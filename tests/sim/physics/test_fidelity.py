"""The mock moves like the real autopilots: every recorded trace's setpoints replayed into the
mock's horizontal motion give the recorded track, within the tolerances stated here and in
docs/sim.md ("Fidelity").

The traces (tests/data/traces/, SOURCE.md) are ArduCopter 4.7 SITL and PX4 SIH responses to
position steps, carrots, position + velocity feed-forward, braking and (ArduCopter) an 8 m/s
wind. PX4 SIH hovered up to 0.62 m off its held target at rest (its estimator wanders), so PX4's
position tolerances are wider than ArduCopter's.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.physics.trace_replay import errors, figures, load_trace, replay

TRACES = Path(__file__).resolve().parents[2] / "data" / "traces"
REPLAYED = ("step", "carrot", "posvel", "ff", "geofence_ff", "brake", "wind8", "loiter", "land")

# (RMS, max) position error in metres, per dialect; the wind trace has its own (below).
POSITION_TOL_M = {"ardupilot": (0.25, 0.5), "px4": (0.75, 2.0)}
WIND_POSITION_TOL_M = (2.5, 6.5)   # the turn into an 8 m/s wind at the tilt limit: see docs/sim.md
# a switch to the autopilot's own stop (ArduCopter BRAKE, PX4 AUTO.LOITER / AUTO.LAND)
MODE_POSITION_TOL_M = {"ardupilot": (0.5, 1.0), "px4": (1.0, 2.0)}
PEAK_SPEED_REL = 0.10              # peak speed within 10 %
T90_TOL_S = {"ardupilot": 0.25, "px4": 0.45}   # time to 90 % of a step
OVERSHOOT_TOL_M = {"ardupilot": 0.1, "px4": 0.35}
STOPPING_REL = 0.15                # stopping distance within 15 %
CORNER_TOL_M = {"ardupilot": 0.6, "px4": 1.2}   # wide of the corner and closest to it


def _traces() -> list[Path]:
    return sorted(p for p in TRACES.glob("*/*.jsonl") if p.stem.startswith(REPLAYED))


def test_every_recorded_manoeuvre_is_replayed() -> None:
    names = {p.stem for p in _traces()}
    assert len(names) == 35, sorted(names)  # 18 ArduCopter + 17 PX4 (not PX4's takeoff / offboard-loss)


@pytest.mark.parametrize("path", _traces(), ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_replay_matches_the_recording(path: Path) -> None:
    trace = load_trace(path)
    track = replay(trace)
    rms, worst = errors(trace.positions, track)
    wind = trace.wind is not None
    rms_tol, max_tol = (WIND_POSITION_TOL_M if wind else MODE_POSITION_TOL_M[trace.dialect]
                        if trace.mode_change is not None else POSITION_TOL_M[trace.dialect])
    assert rms <= rms_tol and worst <= max_tol, f"position error rms {rms:.2f} m, max {worst:.2f} m"
    real, mock = figures(trace, trace.positions), figures(trace, track)
    assert abs(mock.peak_speed_mps - real.peak_speed_mps) <= PEAK_SPEED_REL * real.peak_speed_mps, \
        (real.peak_speed_mps, mock.peak_speed_mps)
    # PX4 SIH's hover wander (up to 0.62 m) is a third of a 2 m step: its t90 there is the
    # wander's, not the controller's (3.9 s recorded against 2.5 s at 5 m), so PX4's t90 and
    # overshoot are held on steps of 5 m and more
    step_m = float(trace.header.get("step_m", 0.0))
    if real.t90_s is not None and (trace.dialect == "ardupilot" or step_m >= 5.0):
        assert mock.t90_s is not None and abs(mock.t90_s - real.t90_s) <= T90_TOL_S[trace.dialect], \
            (real.t90_s, mock.t90_s)
        assert real.overshoot_m is not None and mock.overshoot_m is not None
        assert abs(mock.overshoot_m - real.overshoot_m) <= OVERSHOOT_TOL_M[trace.dialect], \
            (real.overshoot_m, mock.overshoot_m)
    if real.stopping_m is not None:
        assert mock.stopping_m is not None
        assert abs(mock.stopping_m - real.stopping_m) <= STOPPING_REL * real.stopping_m, \
            (real.stopping_m, mock.stopping_m)
    if real.corner_wide_m is not None and not wind:
        assert mock.corner_wide_m is not None and mock.corner_cut_m is not None and real.corner_cut_m is not None
        tol = CORNER_TOL_M[trace.dialect]
        assert abs(mock.corner_wide_m - real.corner_wide_m) <= tol, (real.corner_wide_m, mock.corner_wide_m)
        assert abs(mock.corner_cut_m - real.corner_cut_m) <= tol, (real.corner_cut_m, mock.corner_cut_m)


def test_the_wind_trace_keeps_its_corner_and_its_time() -> None:
    """In 8 m/s from the east the copter goes 8.9 m wide (north) of the corner and crawls east
    into the wind at the tilt limit; the mock does both, and takes the same time."""
    trace = load_trace(TRACES / "arducopter" / "wind8_carrot_L_05mps.jsonl")
    real, mock = figures(trace, trace.positions), figures(trace, replay(trace))
    assert mock.corner_wide_m is not None and real.corner_wide_m is not None
    assert abs(mock.corner_wide_m - real.corner_wide_m) <= 1.0
    assert real.arrival_s is not None and mock.arrival_s is not None
    assert abs(mock.arrival_s - real.arrival_s) <= 0.1 * real.arrival_s


def test_a_calm_replay_of_the_wind_trace_is_not_the_recording() -> None:
    """The test can fail: without the wind the replay misses the recorded track by metres."""
    from sim.physics.wind import WindConfig

    trace = load_trace(TRACES / "arducopter" / "wind8_carrot_L_05mps.jsonl")
    rms, _ = errors(trace.positions, replay(trace, wind=WindConfig(0.0, 0.0)))
    assert rms > WIND_POSITION_TOL_M[0]


def test_a_changed_parameter_retunes_the_motion_and_only_a_change_does():
    """The autopilot's parameters are read back into the controller's gains when the store says
    they changed (its generation), not re-derived every physics step."""
    from sim.autopilot.params import ARDUPILOT_DEFAULTS, ParamStore
    from sim.physics.horizontal import motion_for

    class Counting(ParamStore):
        reads = 0

        def get(self, name, default=None):
            self.reads += 1
            return super().get(name, default)

    store = Counting(ARDUPILOT_DEFAULTS, bytewise=False)
    motion = motion_for("ardupilot", store, None, 0.01)
    motion.retune(store)
    before, reads = motion.controller.gains, store.reads
    motion.retune(store)
    assert store.reads == reads and motion.controller.gains is before
    store.set("WPNAV_SPEED", 1000.0)
    motion.retune(store)
    assert store.reads > reads and motion.controller.gains.speed_mps == 10.0
