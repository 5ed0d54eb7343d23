"""Which of the targets we sent the vehicle may still be flying to.

SET_POSITION_TARGET_* has no ACK, and a link (or a loaded host) can hold setpoints back for
seconds: the vehicle then flies to a target we replaced long ago. The autopilots report the
target they are applying (POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, ArduPilot in GUIDED and PX4 in
OFFBOARD), so every target sent stays *pending* until the vehicle reports it or a later one:
the vehicle may be flying to any of them, in the order sent, and the others of a fleet must keep
clear of all of them. A vehicle that never reported a target keeps its last ``keep_s`` (vehicle s).

A position + velocity target is not reported where it was sent: ArduCopter moves it on by its
velocity every loop (``guided_pos_target_cm``, until GUID_TIMEOUT) and reports the moved point, so
a report matches a target anywhere on its way from the point sent, along its velocity, for as
long as it has been out (at most ``advance_s``). Matched only at the point sent, real ArduCopter
SITL's reports (0.1–0.5 m on at 5 m/s) retired nothing, the ledger filled, and near every zone the
steps from stale targets turned the new ones down: 30–76 re-routes a flight where the mock had 0–2.
"""

from __future__ import annotations

from collections import deque

import numpy as np

#: A report matches a sent target within this (m): float32 local positions, 1e-7° global ones.
MATCH_M = 0.25
#: More pending targets than this is a link so slow that the oldest is dropped (and counted).
MAX_PENDING = 256


class TargetLedger:
    """The targets sent (planning frame, m) that the vehicle has not yet reported passing."""

    def __init__(self, keep_s: float = 5.0, advance_s: float = 3.0) -> None:
        self.keep_s = float(keep_s)
        self.advance_s = float(advance_s)
        self._pending: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self.reports = 0
        self.dropped = 0
        self._head_reported = False  # the oldest pending target was reported (its latency is counted)
        #: the longest a target waited for the vehicle's report (vehicle s): the command latency
        self.max_latency_s = 0.0

    def sent(self, ne: np.ndarray, now_s: float, vel_ne: np.ndarray | None = None) -> None:
        """``ne`` (2,) was sent at ``now_s`` (vehicle s), with the velocity ``vel_ne`` (m/s; None:
        a position-only target); repeats of the last one are not new."""
        p = np.asarray(ne, dtype=float).reshape(2)
        v = np.zeros(2) if vel_ne is None else np.asarray(vel_ne, dtype=float).reshape(2)
        if self._pending and np.array_equal(self._pending[-1][1], p) and np.array_equal(self._pending[-1][2], v):
            return
        self._pending.append((float(now_s), p.copy(), v.copy()))
        if len(self._pending) > MAX_PENDING:
            self._pending.popleft()
            self._head_reported = False
            self.dropped += 1
        self._expire(now_s)

    def reported(self, ne: np.ndarray, now_s: float) -> None:
        """The vehicle reports flying to ``ne`` (2,): targets sent before the one it matches are
        behind it. A report that matches none (another's target, a hold of its own) changes nothing."""
        self.reports += 1
        p = np.asarray(ne, dtype=float).reshape(2)
        hit = None
        for i in range(len(self._pending) - 1, -1, -1):
            if self._on_its_way(self._pending[i], p, float(now_s)):
                hit = i
                break
        if hit is None:
            return
        if hit > 0 or not self._head_reported:  # its first report: how long it took to arrive
            self.max_latency_s = max(self.max_latency_s, float(now_s) - self._pending[hit][0])
        for _ in range(hit):
            self._pending.popleft()
        self._head_reported = True

    def _on_its_way(self, entry: tuple[float, np.ndarray, np.ndarray], p: np.ndarray, now_s: float) -> bool:
        """Whether report ``p`` is the target of ``entry`` as the vehicle may have moved it on:
        within MATCH_M of the segment from the point sent along its velocity for its age (at most
        ``advance_s``; a little more, for the report's own latency)."""
        t_sent, q, v = entry
        run = v * min(max(now_s - t_sent, 0.0) + 0.5, self.advance_s)
        L2 = float(run @ run)
        u = 0.0 if L2 <= 1e-12 else min(max(float((p - q) @ run) / L2, 0.0), 1.0)
        return float(np.hypot(*(p - (q + u * run)))) <= MATCH_M

    def _expire(self, now_s: float) -> None:
        if self.reports:
            return  # a vehicle that reports: only its reports retire targets
        while len(self._pending) > 1 and now_s - self._pending[0][0] > self.keep_s:
            self._pending.popleft()
            self._head_reported = False

    def pending(self, now_s: float) -> np.ndarray:
        """The targets the vehicle may still fly to (K, 2), oldest first (K = 0 before any was sent)."""
        self._expire(now_s)
        if not self._pending:
            return np.zeros((0, 2))
        return np.vstack([p for _, p, _ in self._pending])

    def unconfirmed(self, now_s: float) -> int:
        """How many targets were sent after the one the vehicle last reported (0: it is in step)."""
        return max(len(self.pending(now_s)) - 1, 0)
