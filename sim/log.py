"""JSON-lines truth log: the true state at a fixed simulated rate, plus events (breaches, modes, failsafes).

One object per log file; `write` is cheap (line-buffered text), `close` is idempotent.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, TextIO


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class TruthLog:
    """Appends one JSON object per line to `path` (created/truncated at open)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fh: TextIO | None = open(self.path, "w", encoding="utf-8", buffering=1)

    def write(self, record: dict[str, Any]) -> None:
        if self._fh is None:
            return
        self._fh.write(json.dumps({k: _clean(v) for k, v in record.items()}, separators=(",", ":")) + "\n")

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    @property
    def closed(self) -> bool:
        return self._fh is None


def read_log(path: str | Path) -> list[dict[str, Any]]:
    """All records of a truth log (helper for tests and tools)."""
    with open(path, encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]
