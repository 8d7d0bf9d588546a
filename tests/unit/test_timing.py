"""The loop's tick statistics count the link work with the tick, and the link budget earns per tick of simulated time
what the link work may spend (flightcore/io/timing.py; the loop that uses both: flightcore/io/loop.py)."""

import pytest

from flightcore.io.timing import TICK_BUDGET_US, LinkBudget, TickStats

US = 1000  # ns


def test_link_time_is_counted_with_the_tick_and_apart_from_compute():
    s = TickStats()
    t = 10_000_000
    # 3 quiet ticks: 100 µs of compute, 10 µs of logs, no link work
    for k in range(3):
        start = t + k * 1000 * US
        s.record(start, start + 100 * US, start + 110 * US, 0)
    # a serviced tick: 100 µs compute, then 950 µs of MAVLink handling — together over the tick's 1 ms
    start = t + 3 * 1000 * US
    s.record(start, start + 100 * US, start + 1060 * US, 950 * US)
    assert s.overruns == 1  # the MAVLink work made it overrun, though its compute alone did not
    summary = s.summary()
    assert summary["compute_us"]["max"] == pytest.approx(100.0)
    assert summary["link_us"]["max"] == pytest.approx(950.0)
    assert summary["link_us"]["mean"] == pytest.approx(950.0 / 4)
    assert s.link_ns == 950 * US
    assert "link mean 237.5" in s.text()
    # the answer alone, as before: compute over budget is still an overrun
    start = t + 4 * 1000 * US
    s.record(start, start + int((TICK_BUDGET_US + 1) * US))
    assert s.overruns == 2 and s.count == 5


def test_the_budget_is_earned_per_tick_capped_and_never_below_the_floor():
    b = LinkBudget(per_tick_us=150.0, cap_ticks=4, floor_us=50.0)
    now = 1_000_000_000
    assert b.deadline_ns(now) == now + 50 * US  # nothing earned yet: the floor
    for _ in range(4):
        b.tick()
    assert b.deadline_ns(now) == now + 600 * US  # four ticks' worth for a service every fourth tick
    for _ in range(100):  # quiet links: nothing saved up past the cap
        b.tick()
    assert b.deadline_ns(now) == now + 600 * US
    b.spend(600 * US)
    assert b.deadline_ns(now) == now + 50 * US
    b.spend(10_000 * US)  # a service far past its deadline (a host stall): the debt is capped at the cap
    for _ in range(8):
        b.tick()
    assert b.deadline_ns(now) == now + 600 * US  # repaid within two services' worth of ticks
