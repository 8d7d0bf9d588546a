"""Who one link sends to: its configured default remote, always (PX4's remote port, flightproto.ports: the client
that listens there cannot be stolen from by anyone who speaks), and every other sender of valid MAVLink that it
heard within `timeout_s`, at most `max_peers` of them — as mavlink-router fans a link out to its endpoints.

A full table takes no newcomer (counted in `refused`) until a peer falls silent: a flood of senders cannot push
out the clients already served. The clock is the face's (wall clock in the core, where peers are real processes
pacing themselves on it; simulated time in the in-process tests).
"""

from __future__ import annotations

from collections.abc import Callable

MAX_PEERS = 8
TIMEOUT_S = 10.0  # of silence, after which a peer is no longer sent to


class Peers:
    def __init__(self, default: tuple, clock: Callable[[], float], max_peers: int = MAX_PEERS,
                 timeout_s: float = TIMEOUT_S):
        self.default = default
        self.clock = clock
        self.max_peers, self.timeout_s = max_peers, timeout_s
        self._heard: dict[tuple, float] = {}  # address → when it last spoke
        self._targets: list[tuple] = [default]
        self._next_expiry = float("inf")
        self.last = default  # the latest sender (or the default remote, before anyone spoke)
        self.refused = 0  # senders not taken because the table was full

    def heard(self, addr: tuple) -> None:
        """`addr` sent a valid (and, where signing is required, signed) frame."""
        self.last = addr
        if addr == self.default:
            return
        now = self.clock()
        if addr not in self._heard:
            self._expire(now)
            if len(self._heard) >= self.max_peers:
                self.refused += 1
                return
            self._heard[addr] = now
            self._targets.append(addr)
        else:
            self._heard[addr] = now
        self._next_expiry = min(self._next_expiry, now + self.timeout_s)

    def targets(self) -> list[tuple]:
        """Where a frame of this link goes now: the default remote first, then the live peers."""
        if self.clock() >= self._next_expiry:
            self._expire(self.clock())
        return self._targets

    def _expire(self, now: float) -> None:
        cutoff = now - self.timeout_s
        for addr in [a for a, t in self._heard.items() if t <= cutoff]:
            del self._heard[addr]
        self._targets = [self.default, *self._heard]
        self._next_expiry = min(self._heard.values(), default=float("inf")) + self.timeout_s
        if self.last not in self._heard:
            self.last = self.default
