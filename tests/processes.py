"""Helpers for tests that run the CLI as a subprocess."""

from __future__ import annotations

import os
import subprocess
import threading
from pathlib import Path


def read_lines(proc: subprocess.Popen, n: int, timeout_s: float = 20.0) -> list[str]:
    """Up to ``n`` lines of ``proc``'s stdout, waiting at most ``timeout_s`` (a reader thread, so a
    process that prints fewer lines never blocks the test)."""
    lines: list[str] = []

    def read() -> None:
        for _ in range(n):
            lines.append(proc.stdout.readline())  # type: ignore[union-attr]

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(timeout_s)
    return lines


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, exited but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return " Z " not in Path(f"/proc/{pid}/stat").read_text().split(")", 1)[1][:4]
    except OSError:
        return False
