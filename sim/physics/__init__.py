"""The mock vehicle's physics: the autopilots' position controllers, the airframe, the wind."""
