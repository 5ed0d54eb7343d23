"""Typed errors of the MAVLink link layer."""

from __future__ import annotations

from companion.errors import BeelineError


class LinkError(BeelineError):
    """The link cannot be opened or used (bad connection string, port in use, unreachable peer)."""


class LinkTimeout(LinkError):
    """Nothing matching arrived from the vehicle within the allowed time."""

    def __init__(self, what: str, timeout_s: float) -> None:
        self.what = what
        self.timeout_s = timeout_s
        super().__init__(f"no {what} from the vehicle within {timeout_s:g} s")
