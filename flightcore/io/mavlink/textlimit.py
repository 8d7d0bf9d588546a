"""A token bucket for STATUSTEXT, on simulated time: a burst of BURST texts, then RATE_HZ. A flood of refused
commands (each explained in a text) must not turn into a flood of texts on every link; what is held back is
counted, and the face says how many once texts flow again (the count takes a token too). PX4 bounds its texts
the same way in effect: its mavlink_log queue holds a few messages and the STATUSTEXT stream drains it at a
bounded rate."""

from __future__ import annotations

BURST = 20
RATE_HZ = 10.0


class TextLimiter:
    def __init__(self, burst: int = BURST, rate_hz: float = RATE_HZ):
        self.burst, self.rate_hz = burst, rate_hz
        self.tokens = float(burst)
        self._t_us: int | None = None
        self.pending = 0  # suppressed since the last text that went out
        self.suppressed = 0  # in all

    def allow(self, t_us: int) -> bool:
        """Whether a text may go out at `t_us` (one token taken if so, the text counted if not)."""
        if self._t_us is None or t_us < self._t_us:  # the first text, or a restarted clock: a full bucket
            self.tokens = float(self.burst)
        else:
            self.tokens = min(float(self.burst), self.tokens + (t_us - self._t_us) * 1e-6 * self.rate_hz)
        self._t_us = t_us
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        self.pending += 1
        self.suppressed += 1
        return False

    def take_pending(self) -> int:
        """How many were suppressed since the count was last said, if a token is left to say it now (taken);
        else 0 and the count waits: while a flood goes on, saying the count must not double the rate."""
        if not self.pending or self.tokens < 1.0:
            return 0
        self.tokens -= 1.0
        n, self.pending = self.pending, 0
        return n
