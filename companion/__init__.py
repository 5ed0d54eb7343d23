"""Beeline: a MAVLink companion that flies around no-fly zones with the region-limited cABC planner."""

__version__ = "0.1.0"
