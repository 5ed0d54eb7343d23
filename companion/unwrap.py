"""Exceptions out of asyncio TaskGroups, reduced to the one error a user should read.

A failure inside a ``TaskGroup`` reaches the caller as an ``ExceptionGroup`` (possibly nested,
possibly beside the ``CancelledError``\\s of its siblings). The CLI reports the first leaf that
is a Ctrl-C, else the first :class:`~companion.errors.BeelineError` (its message and its
``exit_code``), else the first leaf of any other kind (a bug: re-raised on its own, so its
traceback is the real one, not the group's).
"""

from __future__ import annotations

import asyncio

from companion.errors import BeelineError


def leaves(exc: BaseException) -> list[BaseException]:
    """Every non-group exception inside ``exc``, depth first, in order (``[exc]`` for a plain one)."""
    if isinstance(exc, BaseExceptionGroup):
        out: list[BaseException] = []
        for sub in exc.exceptions:
            out.extend(leaves(sub))
        return out
    return [exc]


def first_error(exc: BaseException) -> BaseException:
    """The leaf of ``exc`` to report: KeyboardInterrupt, else the first BeelineError, else the
    first leaf that is not a cancellation, else ``exc`` itself."""
    found = leaves(exc)
    for kind in (KeyboardInterrupt, BeelineError):
        for e in found:
            if isinstance(e, kind):
                return e
    for e in found:
        if not isinstance(e, asyncio.CancelledError):
            return e
    return found[0] if found else exc
