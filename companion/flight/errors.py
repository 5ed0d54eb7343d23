"""Typed errors of the flight layer; each carries the exit code ``beeline fly`` returns for it."""

from __future__ import annotations

from companion.errors import BeelineError
# The exit codes are declared in companion/exits.py; re-exported here for the flight's importers.
from companion.exits import (EXIT_BAD_INPUT, EXIT_BREACH, EXIT_FAILED, EXIT_FENCES, EXIT_INTERRUPTED,  # noqa: F401
                             EXIT_LINK, EXIT_OK, EXIT_PILOT, EXIT_POSITION, EXIT_REJECTED, EXIT_SENSORS, EXIT_SIGNING,
                             EXIT_STUCK, EXIT_WIND)
from companion.mavlink.errors import LinkTimeout


class FlightError(BeelineError):
    """Base of the flight errors."""

    exit_code = EXIT_FAILED


class NotReady(FlightError):
    """The vehicle did not become ready (no heartbeat, no position, no home) in time."""

    exit_code = EXIT_LINK


class CommandTimeout(FlightError, LinkTimeout):
    """A command got no COMMAND_ACK after all retries."""

    exit_code = EXIT_LINK

    def __init__(self, command: str, timeout_s: float, attempts: int) -> None:
        self.command = command
        self.attempts = attempts
        LinkTimeout.__init__(self, f"COMMAND_ACK for {command} ({attempts} attempts)", timeout_s)


class CommandRejected(FlightError):
    """The autopilot answered a command with a MAV_RESULT other than ACCEPTED."""

    exit_code = EXIT_REJECTED

    def __init__(self, command: str, result: int, result_name: str = "", statustext: str = "") -> None:
        self.command = command
        self.result = result
        self.result_name = result_name or str(result)
        self.statustext = statustext
        msg = f"the vehicle refused {command}: {self.result_name} ({result})"
        if statustext:
            msg += f' — "{statustext}"'
        super().__init__(msg)


class ModeChangedByPilot(FlightError):
    """The vehicle left GUIDED/OFFBOARD while we were commanding it: someone else has control."""

    exit_code = EXIT_PILOT

    def __init__(self, mode: str | None, expected: str) -> None:
        self.mode = mode
        self.expected = expected
        super().__init__(
            f"the vehicle left {expected} (now {mode or 'unknown'}): a pilot or the autopilot took over; "
            "the companion stopped commanding and will not take control back"
        )


class AutopilotGeofence(FlightError):
    """The autopilot's own geofence fired (it reported a breach and switched to its fence action):
    a breach, never a pilot's takeover."""

    exit_code = EXIT_BREACH

    def __init__(self, mode: str, report: str) -> None:
        self.mode = mode
        self.report = report
        super().__init__(f'the autopilot\'s geofence fired: "{report}"; it switched to {mode} (its fence action); '
                         'the companion stopped commanding')


class LinkLost(FlightError):
    """The vehicle's heartbeat stopped and the link-loss rule says abort."""

    exit_code = EXIT_LINK


class SigningRefused(FlightError):
    """The vehicle signs its traffic and ignores our unsigned commands (or our key is wrong)."""

    exit_code = EXIT_SIGNING


class PlanningStuck(FlightError):
    """No feasible step, or no progress towards the goal for too long; the vehicle was told to hold."""

    exit_code = EXIT_STUCK


class MissionTransferError(FlightError):
    """A mission / fence / rally upload or download failed (NACK, timeout, bad sequence)."""

    exit_code = EXIT_LINK


class BreachDetected(FlightError):
    """The vehicle reported a fence breach, or the measured track entered a zone."""

    exit_code = EXIT_BREACH


class PositionUntrusted(FlightError):
    """The position estimate stayed untrustworthy (no 3D fix, EKF/GPS unhealthy, a jump the
    vehicle cannot have flown) for longer than the companion waits; the vehicle was told to hold."""

    exit_code = EXIT_POSITION


class FenceError(FlightError):
    """The vehicle refused the fence upload (e.g. MAV_MISSION_NO_SPACE), or has no zones to fly around."""

    exit_code = EXIT_FENCES


class SensorsLost(FlightError):
    """The proximity sensor stream (OBSTACLE_DISTANCE / DISTANCE_SENSOR) stopped and did not come
    back while the companion held (``SensorConfig.give_up_s``); the vehicle was told to hold."""

    exit_code = EXIT_SENSORS


class WindBeyondLimit(FlightError):
    """The vehicle leaned at its tilt limit and still lost ground to the wind: it was landed where
    it was (companion/flight/wind_guard.py)."""

    exit_code = EXIT_WIND


class Interrupted(FlightError):
    """Ctrl-C: the vehicle was told to hold and the companion exited."""

    exit_code = EXIT_INTERRUPTED
