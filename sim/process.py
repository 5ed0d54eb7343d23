"""Helpers for tests and tools: a free UDP port, and `python -m sim` as a managed subprocess.

SimProcess reads the one machine-readable start line ("SIM LISTEN HOST PORT") and stops the child
with SIGINT (then SIGKILL if it does not exit).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any, Sequence

START_LINE_PREFIX = "SIM LISTEN "


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on `host` that was free a moment ago (bind port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class SimProcess:
    """`python -m sim ARGS` in a subprocess. Use as a context manager; `listen_address` is (host, port)."""

    def __init__(self, args: Sequence[str], start_timeout_s: float = 20.0, stderr: Any = None):
        self.args = [str(a) for a in args]
        self.start_timeout_s = start_timeout_s
        self._stderr = stderr
        self.proc: subprocess.Popen[str] | None = None
        self.listen_address: tuple[str, int] | None = None
        self.returncode: int | None = None

    def start(self) -> "SimProcess":
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        env.setdefault("PYTHONUNBUFFERED", "1")
        self.proc = subprocess.Popen([sys.executable, "-m", "sim", *self.args], stdout=subprocess.PIPE,
                                     stderr=self._stderr, text=True, env=env)
        line_box: list[str] = []
        reader = threading.Thread(target=lambda: line_box.append(self.proc.stdout.readline()), daemon=True)  # type: ignore[union-attr]
        reader.start()
        reader.join(self.start_timeout_s)
        line = line_box[0] if line_box else ""
        if not line.startswith(START_LINE_PREFIX):
            self.stop()
            raise RuntimeError(f"python -m sim did not start (first line {line!r}, exit code {self.returncode})")
        host, port = line[len(START_LINE_PREFIX):].split()
        self.listen_address = (host, int(port))
        return self

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT, wait, then kill. Returns the exit code (idempotent)."""
        if self.proc is None:
            return self.returncode
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self.returncode = self.proc.returncode
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self.proc = None
        return self.returncode

    def __enter__(self) -> "SimProcess":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()
