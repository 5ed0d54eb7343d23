"""The simulated airframe: physics only (ArduPilot SITL's `SIM_Aircraft`: a command in, a state out).

point_mass (the fixed-step point mass), tracking (tracking error and estimator noise), battery.
Modes, failsafes and MAVLink belong to the autopilot (sim/autopilot/).
"""
