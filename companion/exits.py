"""Beeline's exit codes: the one place they are declared (SPEC §8; docs/usage.md "Exit codes").

Every command returns one of these, and :class:`~companion.flight.mission.MissionResult` carries
the flight's. A leaf module (it imports nothing of the project), so every layer can use it.
"""

from __future__ import annotations

from typing import Final

EXIT_OK: Final = 0
EXIT_FAILED: Final = 1          # flew, but did not reach the goal (or a breach was counted, demo)
EXIT_BAD_INPUT: Final = 2       # bad input: one line on stderr naming the option, nothing done
EXIT_LINK: Final = 3            # no vehicle, or the link was lost and the rule said abort
EXIT_REJECTED: Final = 4        # the autopilot refused a command (arm, mode, takeoff ...)
EXIT_PILOT: Final = 5           # the pilot took over (mode changed away from GUIDED/OFFBOARD)
EXIT_STUCK: Final = 6           # the planner found no feasible step / made no progress
EXIT_SIGNING: Final = 7         # the vehicle requires MAVLink 2 signing and ignores us
EXIT_BREACH: Final = 8          # a zone was breached (vehicle FENCE_STATUS / STATUSTEXT, or the measured track): never success
EXIT_POSITION: Final = 9        # the position estimate could not be trusted (GPS/EKF health, a jump) and did not recover
EXIT_FENCES: Final = 10         # the vehicle refused the fence upload, or holds no zones and --allow-no-fences was not given
EXIT_SENSORS: Final = 11        # the proximity sensor stream stopped and did not come back
EXIT_WIND: Final = 12           # a wind beyond the vehicle's limit: it was landed where it was
EXIT_INTERRUPTED: Final = 130   # Ctrl-C: the vehicle was told to hold

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "EXIT_LINK", "EXIT_REJECTED", "EXIT_PILOT", "EXIT_STUCK",
           "EXIT_SIGNING", "EXIT_BREACH", "EXIT_POSITION", "EXIT_FENCES", "EXIT_SENSORS", "EXIT_WIND", "EXIT_INTERRUPTED"]
