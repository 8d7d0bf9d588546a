"""The flight core process: connect to the simulator, answer every tick, survive the simulator leaving.

On losing the simulator the core reports it and, by default, waits for it to come back (as PX4 waits for
its simulator); a new simulator restarts time, so the core resets its controllers and commander. With
`exit_on_sim_loss` it exits with code 3 instead.
"""

from __future__ import annotations

import sys
import time

from flightcore.io.simlink import SimLink, SimLinkClosed
from flightcore.io.timing import LinkBudget, TickStats
from flightcore.tick import FlightCore

EXIT_SIM_LOST = 3
FACE_DIVISOR = 4  # the MAVLink face is serviced every 4th tick (250 Hz of simulated time)
# Wall-clock time the link work (receive, parse, handle, send; the events' texts) may take per tick of simulated
# time, whatever arrives: at --speed 1 a tick is 1000 µs of wall clock, of which the lockstep pair sharing one CPU
# (placement same) spends ≈ 300–400 µs (the simulator's step, the core's tick ≈ 130 µs, the wake-ups, the
# streams). 150 µs more keeps the whole under ≈ 550 µs, so real time holds with a host twice as slow; a service
# (every FACE_DIVISOR ticks) gets FACE_DIVISOR ticks' worth, 600 µs, which with the tick stays under 1 ms (a
# flood alone makes no overrun). 15 % of a CPU is ≈ 9000 fuzzed datagrams/s (≈ 16 µs each) or ≈ 2000 PARAM_SETs/s,
# far above what any client sends; the rest waits in the socket's buffer and the kernel drops what overflows it.
LINK_BUDGET_US_PER_TICK = 150.0
# At least this much per service, whatever the balance (a debt after a slow message, a host stall inside the link
# work): a few datagrams a service, so the links are never starved.
LINK_FLOOR_US = 50.0
STATUS_PERIOD_S = 5.0  # wall-clock seconds between status lines (printed between ticks, never inside one)


class CoreLoop:
    def __init__(self, core: FlightCore, link: SimLink, exit_on_sim_loss: bool = False, out=None,
                 busy_poll: bool = False, status_period_s: float | None = STATUS_PERIOD_S, face=None,
                 telemetry=None, flog=None, label: str = "", ulog=None):
        """`label` names the vehicle in the status lines (a fleet's lines interleave)."""
        self.core, self.link = core, link
        self.flog = flog  # flightcore.io.flightlog.FlightLog: a record after every tick, or None
        self.ulog = ulog  # flightcore.io.ulog.FlightULog: the flight's .ulg (armed only), or None
        self.exit_on_sim_loss = exit_on_sim_loss
        self.busy_poll = busy_poll
        self.face = face
        if face is not None:  # the IMU/baro streams read the simulator's latest HIL_SENSOR, decoded only then
            face.streams.sensor = lambda: core.failures.sensor(getattr(link, "sensor", None))  # as failed
        self.label = f"{label}  " if label else ""
        self.telemetry = telemetry
        self.status_period_s = status_period_s
        self._next_status = time.perf_counter() + (status_period_s or 0.0)
        self._status_mark = (time.perf_counter(), 0)  # (wall, ticks) at the last status line
        self.stats = TickStats()
        self.budget = LinkBudget(LINK_BUDGET_US_PER_TICK, FACE_DIVISOR, LINK_FLOOR_US)
        self._status_link_ns = 0  # stats.link_ns at the last status line
        self.out = out or sys.stderr
        self.running = True
        self._answered_t: int | None = None
        self._answer = None  # the TickRecord answered at _answered_t

    def say(self, text: str) -> None:
        print(f"core: {text}", file=self.out, flush=True)

    def stop(self) -> None:
        self.running = False

    def status(self) -> None:
        """One line of how it goes; from counters only (percentiles over the tick history would cost
        ≈ 17 ms of held GIL, stalling ticks and the telemetry thread)."""
        rec = self.core.last
        if rec is None:
            return
        m, t = rec.measured, rec.t_us / 1e6
        now, ticks, link_ns = time.perf_counter(), self.stats.count, self.stats.link_ns
        last_wall, last_ticks = self._status_mark
        self._status_mark = (now, ticks)
        rate = (ticks - last_ticks) / (now - last_wall) if now > last_wall else 0.0
        text = f"{rate:.0f} ticks/s ({rate / 1000:.2f}× real time)" if rate else "—"
        link_us = (link_ns - self._status_link_ns) * 1e-3 / (ticks - last_ticks) if ticks > last_ticks else 0.0
        self._status_link_ns = link_ns
        self.say(f"t = {t:8.2f} s  {self.label}{'ARMED' if rec.armed else 'disarmed'}  position NWU "
                 f"({m.x_m:6.2f}, {m.y_m:6.2f}, {m.z_m:6.2f}) m  {text}  link {link_us:.0f} µs/tick  "
                 f"overruns {self.stats.overruns}")

    def run(self) -> int:
        waiting_reported = False
        while self.running:
            if not self.link.connect():
                if not waiting_reported:
                    self.say(f"waiting for the simulator on tcp {self.link.host}:{self.link.port}")
                    waiting_reported = True
                time.sleep(0.2)
                continue
            waiting_reported = False
            self.say(f"connected to the simulator on tcp {self.link.host}:{self.link.port}")
            self.core.reset()
            self._answered_t = None
            self.stats.break_period()
            try:
                self._serve()
            except SimLinkClosed as e:
                self.say(f"lost the simulator at t = {(self.core.last_t_us or 0) / 1e6:.3f} s ({e})")
                self.link.close()
                if self.flog is not None:  # nothing ticks while we wait: the log is whole up to here
                    self.flog.flush()
                if self.exit_on_sim_loss:
                    return EXIT_SIM_LOST
                continue
        self.link.close()
        return 0

    def _serve(self) -> None:
        link, core, stats, flog, face, budget = self.link, self.core, self.stats, self.flog, self.face, self.budget
        ulog = self.ulog
        perf = time.perf_counter_ns
        while self.running:
            for t_us, measured in link.states(0.5, self.busy_poll):
                start = perf()
                if t_us == self._answered_t:  # the simulator repeated a tick: repeat our answer, don't re-run
                    link.send(t_us, self._answer.commands, self._answer.armed)
                    continue
                if self._answered_t is not None and t_us < self._answered_t:
                    self.say(f"simulator time went back from {self._answered_t / 1e6:.3f} s to "
                             f"{t_us / 1e6:.3f} s: resetting")
                    core.reset()
                rec = core.tick(t_us, measured)
                link.send(t_us, rec.commands, rec.armed)
                answered = perf()
                self._answered_t, self._answer = t_us, rec
                if flog is not None:  # after the answer is out: ≈ 1.5 µs
                    flog.record(rec)
                if ulog is not None:  # returns at once while disarmed
                    ulog.record(rec)
                if self.telemetry is not None:  # the record handed to a queue; its thread does the rest
                    self.telemetry.tick(rec, core)
                # The link work, on this thread: timed with the tick (the next state is read only after it) and
                # bounded by the budget this tick of simulated time has earned.
                budget.tick()
                link_start = perf()
                while core.events:  # reported here, between ticks: the tick itself never prints
                    event = core.events.popleft()
                    self.say(event.text)
                    if face is not None:
                        face.statustext(event.text, event.severity)  # the face tells the telemetry too
                    elif self.telemetry is not None:
                        self.telemetry.event(t_us, event.text, event.severity)
                if face is not None and (core.ticks % FACE_DIVISOR == 0 or face.busy):
                    face.service(rec, deadline_ns=budget.deadline_ns(perf()))
                end = perf()
                budget.spend(end - link_start)
                stats.record(start, answered, end, end - link_start)
            now = time.perf_counter()
            if self.status_period_s and now >= self._next_status:
                self._next_status = now + self.status_period_s  # no burst of lines after a long wait
                self.status()
