"""The flight side of the companion: the vehicle facade over two autopilot dialects, the mission
loop that streams cABC setpoints, its failsafes, the demo and the flight log."""
