"""Tick-timing statistics of the 1 kHz loop: the period between ticks, and of each tick the compute time (state in
→ answer out) and the link time (the MAVLink work done on the loop thread after the answer: the events' texts and
the face's service — receive, parse, handle, send).

Everything a tick costs the loop thread counts: the simulator waits for nothing after the answer, but the next
state is read only once the link work is done, so a tick whose compute and link work together exceed one tick of
simulated time (TICK_BUDGET_US) is an overrun. Samples go into preallocated ring buffers (no allocation in the
tick); percentiles are taken on demand.
"""

from __future__ import annotations

import numpy as np

TICK_BUDGET_US = 1000.0  # one tick of simulated time; a tick busier than that overruns real time at --speed 1


class TickStats:
    def __init__(self, capacity: int = 1 << 18):
        self._period = np.zeros(capacity)
        self._compute = np.zeros(capacity)
        self._link = np.zeros(capacity)
        self._cap = capacity
        self.count = 0
        self.overruns = 0  # ticks whose compute + link work took longer than TICK_BUDGET_US
        self.link_ns = 0  # link work on the loop thread, in total (status lines show it per tick)
        self._last_ns: int | None = None

    def record(self, start_ns: int, answered_ns: int, end_ns: int | None = None, link_ns: int = 0) -> None:
        """One tick: its state arrived at start_ns, its answer was sent at answered_ns, and the loop thread was done
        with it (logs, telemetry, link work) at end_ns, of which link_ns were link work."""
        i = self.count % self._cap
        compute = (answered_ns - start_ns) * 1e-3
        self._compute[i] = compute
        self._link[i] = link_ns * 1e-3
        self._period[i] = (start_ns - self._last_ns) * 1e-3 if self._last_ns is not None else np.nan
        self._last_ns = start_ns
        self.count += 1
        self.link_ns += link_ns
        busy = ((end_ns if end_ns is not None else answered_ns) - start_ns) * 1e-3
        if busy > TICK_BUDGET_US:
            self.overruns += 1

    def break_period(self) -> None:
        """The next period spans a reconnection: do not count it."""
        self._last_ns = None

    def periods_us(self):
        """The recorded tick periods (µs), oldest first, without the undefined ones."""
        n = min(self.count, self._cap)
        start = self.count % self._cap if self.count > self._cap else 0
        a = np.roll(self._period[:n], -start)
        return a[np.isfinite(a)]

    def link_us(self):
        """The recorded link work of each tick (µs), oldest first (0 for a tick without any)."""
        n = min(self.count, self._cap)
        start = self.count % self._cap if self.count > self._cap else 0
        return np.roll(self._link[:n], -start)

    def summary(self) -> dict:
        n = min(self.count, self._cap)
        out = {"ticks": self.count, "overruns": self.overruns}
        for name, arr in (("period_us", self._period[:n]), ("compute_us", self._compute[:n]),
                          ("link_us", self._link[:n])):
            a = arr[np.isfinite(arr)]
            if a.size == 0:
                out[name] = None
                continue
            p50, p99, p999 = np.percentile(a, [50, 99, 99.9])
            out[name] = {"p50": float(p50), "p99": float(p99), "p99.9": float(p999), "max": float(a.max()),
                         "mean": float(a.mean())}
        return out

    def text(self) -> str:
        s = self.summary()
        parts = [f"{s['ticks']} ticks, {s['overruns']} overruns"]
        for name in ("period_us", "compute_us", "link_us"):
            v = s[name]
            if v:
                # link work is done every 4th tick (FACE_DIVISOR): its mean says more than its median
                first = f"mean {v['mean']:.1f}" if name == "link_us" else f"p50 {v['p50']:.0f}"
                parts.append(f"{name[:-3]} {first} / p99 {v['p99']:.0f} / p99.9 {v['p99.9']:.0f} / "
                             f"max {v['max']:.0f} µs")
        return "; ".join(parts)


class LinkBudget:
    """Wall-clock time for link work, earned per tick of simulated time and spent by the link work (a token bucket
    of nanoseconds). Each tick earns `per_tick_us`; the balance is capped at `cap_ticks` ticks' worth, so time not
    used while the links were quiet is not saved up for a burst, and a debt (a service that overran its deadline by
    one slow message, or a host stall inside it) is capped alike, so it is repaid within that many ticks. A service
    always gets at least `floor_us`: however far behind, the links are never starved (a few datagrams a service)."""

    def __init__(self, per_tick_us: float, cap_ticks: int, floor_us: float):
        self.per_tick_ns = int(per_tick_us * 1000)
        self.cap_ns = self.per_tick_ns * cap_ticks
        self.floor_ns = int(floor_us * 1000)
        self.balance_ns = 0

    def tick(self) -> None:
        """One tick of simulated time has passed."""
        self.balance_ns = min(self.balance_ns + self.per_tick_ns, self.cap_ns)

    def deadline_ns(self, now_ns: int) -> int:
        """When link work starting at now_ns (time.perf_counter_ns) must stop taking more in."""
        return now_ns + max(self.balance_ns, self.floor_ns)

    def spend(self, ns: int) -> None:
        """Link work took ns of wall-clock time."""
        self.balance_ns = max(self.balance_ns - ns, -self.cap_ns)
