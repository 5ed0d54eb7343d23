"""How `python -m sim` runs until told to stop: SIGINT/SIGTERM set an event, and the run ends on
that event or on a (strict) failure of the vehicles — whichever comes first."""

from __future__ import annotations

import asyncio
import contextlib
import signal
from typing import Awaitable, Iterator


@contextlib.contextmanager
def stop_on_signals() -> Iterator[asyncio.Event]:
    """An event set by SIGINT or SIGTERM while inside (handlers removed on the way out)."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    installed = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
            installed.append(sig)
        except (NotImplementedError, RuntimeError, ValueError):
            pass
    try:
        yield stop
    finally:
        for sig in installed:
            loop.remove_signal_handler(sig)


async def until_stopped(stop: asyncio.Event, failed: Awaitable[object]) -> None:
    """Return once ``stop`` is set or ``failed`` completes; the other wait is cancelled."""
    waits = [asyncio.ensure_future(stop.wait()), asyncio.ensure_future(failed)]
    try:
        await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for w in waits:
            w.cancel()
