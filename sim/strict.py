"""Strict mode: errors in the mock vehicle's own code fail the run instead of being logged away.

Two kinds of failure are kept apart:

- hostile input — bytes from the network that do not parse (bad CRC, truncated, garbage, forged
  signatures) — is counted and dropped in every mode (sim/link/transport.py); it never stops the vehicle;
- an exception in the vehicle's own code — a handler given a well-formed message, a command, the
  physics step, a telemetry stream — is a bug of the mock. It is always logged and counted as
  before (`rx_handler_errors`, `sim_errors`). With `VehicleConfig.strict` (the default for library
  use, hence in every test) the first one also stops the vehicle (no more steps, no more
  datagrams handled) and is re-raised as `SimulationError` by `wait_until`, `wait_until_blocking`,
  `aclose` / `__aexit__` and the thread runner's `__exit__`, so a broken mock cannot pass a test.
  `python -m sim` / `beeline sim` run lenient (log and carry on) unless BEELINE_SIM_STRICT=1.
"""

from __future__ import annotations

import asyncio
import logging

log = logging.getLogger("sim.vehicle")

STRICT_ENV = "BEELINE_SIM_STRICT"


class SimulationError(RuntimeError):
    """The mock vehicle's own code raised (strict mode); the original exception is the cause."""


class ErrorTrap:
    """Records errors of the vehicle's own code; call `record` from inside the `except` block."""

    def __init__(self, strict: bool, counters: dict[str, int]):
        self.strict = strict
        self._counters = counters
        self._first: BaseException | None = None
        self._what = ""
        self._failed = asyncio.Event()

    @property
    def failed(self) -> bool:
        """True once a strict vehicle has recorded an error (it then stops)."""
        return self._first is not None

    def record(self, what: str, exc: BaseException, counter: str | None = None) -> None:
        """Log `what` with the traceback, count it, and (strict) keep the first error to re-raise."""
        if counter is not None:
            self._counters[counter] = self._counters.get(counter, 0) + 1
        log.error("%s", what, exc_info=exc)
        if self.strict and self._first is None:
            self._first, self._what = exc, what
            self._failed.set()

    def raise_if_failed(self) -> None:
        """Raise SimulationError (caused by the first recorded error) if there is one."""
        if self._first is not None:
            raise SimulationError(f"mock vehicle: {self._what}: {self._first!r}") from self._first

    async def wait_failed(self) -> None:
        """Return once an error has been recorded (strict mode only; never otherwise)."""
        await self._failed.wait()
