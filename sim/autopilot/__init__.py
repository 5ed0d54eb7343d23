"""The simulated firmware: one autopilot class per dialect, its modes, commands, setpoints, params,
missions, failsafes, flight profiles and events. Import the classes from their modules
(sim/autopilot/ardupilot.py, sim/autopilot/px4.py); this package imports nothing at import time.
"""
