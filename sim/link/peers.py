"""The addresses the mock vehicle sends telemetry to besides its --out targets (issue 9).

Only an address that sent a *valid* MAVLink message (decoded, CRC right, and accepted by the
signing policy: with --require-signing a protected message must be validly signed) becomes a peer — never the sender of any datagram — and at most
``max_peers`` (default MAX_PEERS = 8) are kept. A full table refuses new addresses (counted in
``refused``) instead of evicting one: evicting the least recently heard would let a sender
churning through source ports push the real GCS out. A peer silent for ``timeout_s`` (wall
clock, default 10 s) is dropped, which frees its slot.
"""

from __future__ import annotations

from typing import Iterator

Address = tuple[str, int]

MAX_PEERS = 8
PEER_TIMEOUT_WALL_S = 10.0


class PeerTable:
    """Capped, expiring set of peer addresses (insertion ordered)."""

    def __init__(self, max_peers: int = MAX_PEERS, timeout_s: float = PEER_TIMEOUT_WALL_S):
        if max_peers < 0:
            raise ValueError(f"max_peers must be >= 0, got {max_peers}")
        self.max_peers = int(max_peers)
        self.timeout_s = float(timeout_s)
        self._seen: dict[Address, float] = {}
        self.refused = 0

    def heard(self, addr: Address, now_s: float) -> bool:
        """A valid message came from `addr`: refresh it or add it. False if the table is full."""
        if addr in self._seen:
            self._seen[addr] = now_s
            return True
        if len(self._seen) >= self.max_peers:
            self.refused += 1
            return False
        self._seen[addr] = now_s
        return True

    def expire(self, now_s: float) -> list[Address]:
        """Drop the peers silent for longer than the timeout; returns them."""
        gone = [a for a, seen in self._seen.items() if now_s - seen > self.timeout_s]
        for a in gone:
            del self._seen[a]
        return gone

    def __iter__(self) -> Iterator[Address]:
        return iter(list(self._seen))

    def __len__(self) -> int:
        return len(self._seen)

    def __contains__(self, addr: object) -> bool:
        return addr in self._seen
