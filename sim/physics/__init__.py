"""The simulated airframe and its autopilot's position control: physics only (ArduPilot SITL's
`SIM_Aircraft`: a command in, a state out).

point_mass (the fixed-step point mass), position_control / shaper (the autopilots' horizontal
position controllers), airframe (lean, drag), wind, horizontal (the three joined per vehicle),
tracking (tracking wander and estimator noise), battery, body; trace_replay (the fidelity test's
replay of recorded traces). Modes, failsafes and MAVLink belong to the autopilot (sim/autopilot/).
"""
