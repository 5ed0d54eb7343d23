"""Worker processes that die with their parent (issue 9: a killed companion or experiment must
not leave its planner worker or pool workers running).

:func:`bind_to_parent` runs in a worker's initializer. Two mechanisms, both on:

- Linux: ``prctl(PR_SET_PDEATHSIG, SIGTERM)`` — the kernel sends SIGTERM the moment the parent
  goes (even after SIGKILL). The kernel ties it to the parent *thread* that created the worker,
  so the parent passes ``pdeathsig=False`` when it spawns from a thread that may end first
  (:func:`pdeathsig_safe`).
- Everywhere: a daemon watchdog thread that polls ``os.getppid()`` every ``poll_s`` and ends
  the worker once it changes (the worker was re-parented to init or a subreaper).

Both check once right after they are armed, so a parent that died while the worker was being
spawned is noticed too.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time

log = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1
#: How often the watchdog looks at the parent pid, seconds.
POLL_S = 0.5


def pdeathsig_safe() -> bool:
    """True when a worker spawned now from this thread may use PR_SET_PDEATHSIG: only from the
    main thread, which lives as long as the process (a worker spawned from a short-lived thread
    would be killed when that thread ends)."""
    return threading.current_thread() is threading.main_thread()


def set_pdeathsig(sig: int = signal.SIGTERM) -> bool:
    """Ask the Linux kernel to send ``sig`` to this process when its parent dies; False elsewhere
    or when prctl is unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            log.debug("prctl(PR_SET_PDEATHSIG) failed: errno %d", ctypes.get_errno())
            return False
    except (OSError, AttributeError) as exc:
        log.debug("prctl unavailable: %s", exc)
        return False
    return True


def _end_self() -> None:
    """Terminate this worker as its parent's death would: SIGTERM (default action), then a hard exit."""
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1.0)
    finally:
        os._exit(1)


def _watch(parent_pid: int, poll_s: float) -> None:
    while True:
        if os.getppid() != parent_pid:
            _end_self()
        time.sleep(poll_s)


def bind_to_parent(parent_pid: int, pdeathsig: bool = True, poll_s: float = POLL_S) -> None:
    """Make this (worker) process end when the process ``parent_pid`` ends; see the module docstring.

    Call it first thing in the worker's initializer; ``parent_pid`` is ``os.getpid()`` of the
    parent, taken when the worker was configured."""
    if pdeathsig:
        set_pdeathsig(signal.SIGTERM)
    if os.getppid() != parent_pid:  # the parent went before we were armed
        _end_self()
    threading.Thread(target=_watch, args=(parent_pid, poll_s), name="parent-watchdog", daemon=True).start()
