"""The simulator link through real sockets: a fake core (a plain TCP socket speaking MAVLink) against the
simulator, run as `flightstack sitl` in a subprocess or as a `LockstepServer` in a thread of this process.

What is checked (docs/architecture.md, "Lockstep"): no answer, no step; every tick carries ODOMETRY and
HIL_SENSOR (HIL_GPS every GPS_PERIOD_TICKS) with time_usec = k·1000; late, duplicated, future, non-finite
answers, bad bytes, other messages and second clients are counted and ignored, and the lockstep goes on;
the simulator stops at once on SIGTERM/SIGINT even while it waits for an answer.

No test asserts how fast anything is: deadlines are generous and only bound a wait.
"""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from cli_process import START_S
from sim_instances import INSTANCES, free_instance, wait_for

from flightcore.io.simlink import SimLink
from flightmath.airframe import Airframe
from flightmath.state import MeasuredState
from flightproto.ports import sim_port
from flightproto.process import Stop, install_stop_handlers
from flightproto.simlink import GPS_PERIOD_TICKS, encode_actuators, encode_state, new_mavlink
from sitl.io.lockstep import LinkCounters, LockstepServer
from sitl.io.statelog import StateLog, read_log
from sitl.model.config import plant_config
from sitl.model.disturbances import named_profile
from sitl.model.vehicle import SimVehicle

IO_S = 10.0  # one message round trip, generously
TICK_US = 1000


# --- helpers ---------------------------------------------------------------------------------------


def parse_summary(line: str) -> dict[str, int]:
    """'sitl[N]: stopped at t = … s; ticks=3, connects=1, …' → {'ticks': 3, 'connects': 1, …}."""
    counters = dict((k, int(v)) for k, v in re.findall(r"(\w+)=(\d+)", line.partition(";")[2]))
    expected = {f for f in LinkCounters.__dataclass_fields__}
    assert set(counters) == expected, f"summary line lacks counters {expected - set(counters)}: {line!r}"
    return counters


class FakeCore:
    """A core that is only a socket: it reads what the simulator sends and answers exactly what it is told."""

    def __init__(self, port: int, timeout: float = START_S):
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise AssertionError(f"no simulator accepted a connection on port {port} "
                                         f"within {timeout:g} s") from None
                time.sleep(0.05)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.mav = new_mavlink(250, 1)  # our encoder
        self._parser = new_mavlink(250, 1)
        self.inbox: deque = deque()
        self.closed_by_peer = False

    def close(self) -> None:
        self.sock.close()

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def answer_bytes(self, t_us: int, commands=(0.0, 0.0, 0.0, 0.0)) -> bytes:
        return encode_actuators(self.mav, t_us, tuple(commands), False)

    def answer(self, t_us: int, commands=(0.0, 0.0, 0.0, 0.0)) -> None:
        self.send(self.answer_bytes(t_us, commands))

    def _fill(self, timeout: float) -> bool:
        """One recv → False on timeout; raises when the simulator has closed the link."""
        self.sock.settimeout(max(timeout, 0.001))
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return False
        if not data:
            self.closed_by_peer = True
            raise AssertionError("the simulator closed the link")
        self.inbox.extend(self._parser.parse_buffer(data) or ())
        return True

    def next_message(self, timeout: float = IO_S):
        """The next message, or None if nothing arrives within the timeout."""
        deadline = time.monotonic() + timeout
        while not self.inbox:
            left = deadline - time.monotonic()
            if left <= 0 or not self._fill(left):
                return None
        return self.inbox.popleft()

    def collect(self, duration: float) -> list:
        """Everything that arrives within `duration` seconds."""
        out, deadline = [], time.monotonic() + duration
        while (left := deadline - time.monotonic()) > 0:
            m = self.next_message(left)
            if m is not None:
                out.append(m)
        return out

    def wait_state(self, t_us: int, allowed: set[int] = frozenset(), timeout: float = IO_S) -> list:
        """Read until an ODOMETRY for t_us arrives → the messages read. Any other state time than t_us or
        those `allowed` (re-sends of the tick just answered) fails the test."""
        seen, deadline = [], time.monotonic() + timeout
        while True:
            m = self.next_message(max(deadline - time.monotonic(), 0.0))
            if m is None:
                raise AssertionError(f"no ODOMETRY with time_usec {t_us} within {timeout:g} s; received "
                                     f"{[(x.get_type(), getattr(x, 'time_usec', None)) for x in seen]}")
            seen.append(m)
            if m.get_type() == "ODOMETRY":
                if m.time_usec == t_us:
                    return seen
                assert m.time_usec in allowed, \
                    f"expected the state of t = {t_us} µs, got ODOMETRY time_usec {m.time_usec}"

    def wait_resends(self, t_us: int, n: int = 2, timeout: float = IO_S) -> None:
        """Read until the state of t_us has arrived n more times, and nothing of any other tick: the
        simulator is still waiting at that tick, it did not step."""
        for _ in range(n):
            self.wait_state(t_us, timeout=timeout)


def vehicle(seed: int = 0) -> SimVehicle:
    return SimVehicle(Airframe(), plant_config("realistic"), named_profile("none", seed), seed=seed)


class LineSink:
    """A file-like `out` for LockstepServer that keeps its lines."""

    def __init__(self):
        self.lines: list[str] = []
        self._partial = ""

    def write(self, s: str) -> int:
        self._partial += s
        *done, self._partial = self._partial.split("\n")
        self.lines.extend(done)
        return len(s)

    def flush(self) -> None:
        pass


class InProcessSim:
    """A LockstepServer on a free instance, served by a thread of this process (real sockets)."""

    def __init__(self, log_path: Path):
        self.out = LineSink()
        for _ in range(len(INSTANCES)):
            inst = free_instance()
            self.server = LockstepServer(vehicle(), inst, speed=0.0, stall_timeout_s=60.0, out=self.out)
            try:
                self.server.listen()
                break
            except OSError:
                continue
        self.instance, self.port = inst, sim_port(inst)
        self.log_path = log_path
        self.server.log = StateLog(log_path)
        self.error: BaseException | None = None
        self.code: int | None = None
        self.thread = threading.Thread(target=self._run, name=f"sitl-{inst}", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.code = self.server.run()
        except BaseException as e:  # a crash is what these tests look for: keep it for the assertion
            self.error = e

    @property
    def counters(self) -> LinkCounters:
        return self.server.counters

    def assert_serving(self) -> None:
        assert self.error is None, f"the simulator thread crashed: {self.error!r}"
        assert self.thread.is_alive(), f"the simulator thread ended: {self.out.lines}"

    def wait_counter(self, name: str, value: int, timeout: float = IO_S) -> None:
        wait_for(lambda: getattr(self.counters, name) >= value, timeout, f"counters.{name} ≥ {value} "
                 f"(now {self.counters.summary()})")
        assert getattr(self.counters, name) == value, f"{name} counted more than once: {self.counters.summary()}"

    def stop(self) -> int | None:
        self.server.stop()
        self.thread.join(IO_S)
        assert not self.thread.is_alive(), "the simulator thread did not end after stop()"
        assert self.error is None, f"the simulator thread crashed: {self.error!r}"
        return self.code


@pytest.fixture
def sim(tmp_path):
    s = InProcessSim(tmp_path / "state.log")
    yield s
    s.server.stop()
    s.thread.join(IO_S)


def cmd(k: int) -> tuple:
    """A distinct, valid command set for tick k, so that the state log tells which answer drove a step."""
    u = 0.01 * (k % 50 + 1)
    return (u, u, u, u)


def assert_log_steps(path: Path, n: int) -> None:
    """The state log holds exactly n steps, t = 1 … n ms, each driven by the answer cmd(k) for its tick."""
    log = read_log(path)
    assert len(log) == n, f"the simulator stepped {len(log)} times, expected exactly {n}"
    np.testing.assert_array_equal(log.t, np.arange(1, n + 1) * TICK_US * 1e-6,
                                  err_msg="time did not advance 1 ms a step")
    want = np.array([np.float32(cmd(k)[0]) for k in range(n)], dtype=float)
    for c in ("cmd1", "cmd2", "cmd3", "cmd4"):
        np.testing.assert_array_equal(log[c], want, err_msg=f"{c}: a step used commands that were not the "
                                      "valid answer for its tick")


# --- 1. no answer, no step -------------------------------------------------------------------------


def test_simulator_never_steps_without_a_matching_answer(spawn, tmp_path):
    n = free_instance()
    log = tmp_path / "state.log"
    sitl = spawn(["sitl", "--instance", n, "--speed", "0", "--log", log, "--duration", "0.005",
                  "--stall-timeout", "60"])
    core = FakeCore(sim_port(n))

    # Tick 0: its state, its sensors and a GPS fix (tick 0 is a GPS tick), all at time_usec 0.
    first = []
    while {"ODOMETRY", "HIL_SENSOR", "HIL_GPS"} - {m.get_type() for m in first}:
        m = core.next_message()
        assert m is not None, f"tick 0 incomplete: {[x.get_type() for x in first]}"
        first.append(m)
    assert {m.time_usec for m in first} == {0}, [(m.get_type(), m.time_usec) for m in first]

    # No answer: only re-sends of tick 0 arrive (at least one), never tick 1.
    core.wait_resends(0, n=1)
    quiet = core.collect(0.5)
    assert all(m.time_usec == 0 for m in quiet), \
        f"the simulator moved on without an answer: {[(m.get_type(), m.time_usec) for m in quiet]}"

    # The answer → tick 1, then four more ticks; the run ends after its 5 ticks.
    core.answer(0, cmd(0))
    core.wait_state(1000, allowed={0})
    for k in range(1, 5):
        core.answer(k * TICK_US, cmd(k))
        if k < 4:
            core.wait_state((k + 1) * TICK_US, allowed={k * TICK_US})
    assert sitl.wait(IO_S) == 0, sitl.text()
    core.close()
    assert_log_steps(log, 5)
    counters = parse_summary(sitl.wait_line(r"stopped at t = 0\.005 s"))
    assert counters["ticks"] == 5 and counters["stalls"] == 0, counters
    assert counters["resends"] >= 1, counters


def test_every_tick_carries_state_and_sensors_and_gps_every_100_ticks(sim):
    core = FakeCore(sim.port)
    n = 2 * GPS_PERIOD_TICKS + 1
    by_tick: dict[int, list[str]] = {}
    for k in range(n + 1):
        msgs = core.wait_state(k * TICK_US, allowed={(k - 1) * TICK_US} if k else set())
        for m in msgs:
            by_tick.setdefault(m.time_usec, []).append(m.get_type())
        if k < n:
            core.answer(k * TICK_US, cmd(k))
    for m in core.collect(0.05):  # the sensors of the last tick may follow its state
        by_tick.setdefault(m.time_usec, []).append(m.get_type())
    assert sorted(by_tick) == [k * TICK_US for k in range(n + 1)], "time_usec is not k·1000"
    for t, kinds in by_tick.items():
        assert "ODOMETRY" in kinds and "HIL_SENSOR" in kinds, f"t = {t} µs carried {kinds}"
        assert set(kinds) <= {"ODOMETRY", "HIL_SENSOR", "HIL_GPS"}, f"t = {t} µs carried {kinds}"
    gps = sorted(t for t, kinds in by_tick.items() if "HIL_GPS" in kinds)
    assert gps == [k * TICK_US for k in range(0, n + 1, GPS_PERIOD_TICKS)], f"HIL_GPS at {gps}"
    assert sim.stop() == 0
    assert_log_steps(sim.log_path, n)


# --- 2. late, duplicated, out-of-order, wrong-time and non-finite answers ---------------------------


def test_only_the_matching_finite_answer_steps(sim):
    core = FakeCore(sim.port)
    c = sim.counters
    junk = (0.9, 0.9, 0.9, 0.9)  # never a valid answer: the log would show it if it drove a step

    def stays_at(k: int) -> None:
        sim.assert_serving()
        assert sim.server.vehicle.t_us == k * TICK_US and c.ticks == k, \
            f"the simulator stepped on an answer it should have ignored: t = {sim.server.vehicle.t_us} µs, " \
            f"{c.summary()}"

    core.wait_state(0)
    core.answer(0, cmd(0))
    core.wait_state(1000, allowed={0})

    # A late duplicate of tick 0's answer: stale, no step. Then the right one steps.
    core.answer(0, junk)
    sim.wait_counter("stale_answers", 1)
    stays_at(1)
    core.answer(999, junk)  # a wrong time_usec in the past
    sim.wait_counter("stale_answers", 2)
    stays_at(1)
    core.answer(1000, cmd(1))
    core.wait_state(2000, allowed={1000})

    # Answers from the future: ignored, no step.
    core.answer(3000, junk)
    sim.wait_counter("future_answers", 1)
    core.answer(2001, junk)
    sim.wait_counter("future_answers", 2)
    stays_at(2)
    core.answer(2000, cmd(2))
    core.wait_state(3000, allowed={2000})

    # The right tick with non-finite commands: invalid, no step.
    for i, bad in enumerate([(math.nan, 0.5, 0.5, 0.5), (0.5, 0.5, 0.5, math.inf), (0.5, -math.inf, 0.5, 0.5)]):
        core.answer(3000, bad)
        sim.wait_counter("invalid_answers", i + 1)
        stays_at(3)
    core.answer(3000, cmd(3))
    core.wait_state(4000, allowed={3000})

    # Duplicated in one write: the first steps, the copy is stale; exactly one step.
    core.send(core.answer_bytes(4000, cmd(4)) + core.answer_bytes(4000, junk))
    core.wait_state(5000, allowed={4000})
    sim.wait_counter("stale_answers", 3)
    stays_at(5)

    # Out of order in one write: a future answer, then the right one; a NaN one, then the right one.
    core.send(core.answer_bytes(6000, junk) + core.answer_bytes(5000, cmd(5)))
    core.wait_state(6000, allowed={5000})
    sim.wait_counter("future_answers", 3)
    core.send(core.answer_bytes(6000, (math.nan,) * 4) + core.answer_bytes(6000, cmd(6)))
    core.wait_state(7000, allowed={6000})
    sim.wait_counter("invalid_answers", 4)
    stays_at(7)

    assert sim.stop() == 0
    assert_log_steps(sim.log_path, 7)
    assert (c.bad_frames, c.other_messages, c.extra_clients, c.disconnects) == (0, 0, 0, 0), c.summary()


# --- 3. bad input on the simulator port --------------------------------------------------------------


def test_bad_input_is_counted_and_ignored(sim):
    core = FakeCore(sim.port)
    c = sim.counters
    k = 0

    def step_ok() -> None:
        """Answer the current tick (and its re-sends, as a real core does) until the next one arrives."""
        nonlocal k
        t = k * TICK_US
        core.answer(t, cmd(k))
        deadline = time.monotonic() + IO_S
        while True:
            m = core.next_message(max(deadline - time.monotonic(), 0.0))
            assert m is not None, f"the lockstep stopped at t = {t} µs: {c.summary()}"
            if m.get_type() != "ODOMETRY":
                continue
            if m.time_usec == t + TICK_US:
                break
            assert m.time_usec == t, f"unexpected state time {m.time_usec} µs while at {t} µs"
            core.answer(t, cmd(k))  # a re-send: answer it again (the simulator's recovery path)
        k += 1
        sim.assert_serving()

    core.wait_state(0)
    step_ok()

    # Garbage bytes (no MAVLink start marker in them): one bad frame, no step, the lockstep goes on.
    core.send(b"this is not MAVLink \x00\x01\x02\x03" * 3)
    sim.wait_counter("bad_frames", 1)
    assert c.ticks == k
    step_ok()

    # Garbage in front of the answer, in one write: counted, and the answer still steps.
    core.send(b"\x00\x11\x22garbage" + core.answer_bytes(k * TICK_US, cmd(k)))
    core.wait_state((k + 1) * TICK_US, allowed={k * TICK_US})
    k += 1
    sim.wait_counter("bad_frames", 2)

    # A truncated frame: the parser waits for its missing bytes and eats into the next answer; re-sends
    # and repeated answers recover the lockstep.
    frame = core.answer_bytes(k * TICK_US, cmd(k))
    core.send(frame[: len(frame) // 3])  # (TCP: the parser sees the same bytes whether or not they come in one read)
    step_ok()
    assert c.bad_frames >= 3, f"the truncated frame was not counted as bad: {c.summary()}"
    step_ok()

    # Another message type (a GCS heartbeat, a stray sensor message): counted, ignored, no step.
    hb = core.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(core.mav)
    core.send(hb)
    sim.wait_counter("other_messages", 1)
    assert c.ticks == k
    core.send(hb + core.mav.hil_sensor_encode(k * TICK_US, *([0.0] * 13), 0).pack(core.mav))
    sim.wait_counter("other_messages", 3)
    assert c.ticks == k
    step_ok()

    # A second client while a core is connected: refused (closed), counted; the first core goes on.
    second = socket.create_connection(("127.0.0.1", sim.port), timeout=IO_S)
    second.settimeout(IO_S)
    assert second.recv(65536) == b"", "a second client was served while a core is connected"
    second.close()
    sim.wait_counter("extra_clients", 1)
    step_ok()
    step_ok()

    assert c.disconnects == 0 and c.connects == 1, c.summary()
    assert sim.stop() == 0
    assert_log_steps(sim.log_path, k)
    assert any("refused a second client" in x for x in sim.out.lines), sim.out.lines


def test_a_core_that_connects_before_the_loop_starts_is_taken_on_like_any_other():
    """The accept thread may take a core before the lockstep loop first looks: it is still counted, said and given
    a fresh codec and settings handshake (it once went straight to the ticks: `connects` 0 in the summary)."""
    out = LineSink()
    inst = free_instance()
    server = LockstepServer(vehicle(), inst, speed=0.0, stall_timeout_s=60.0, out=out, duration_s=0.002)
    server.listen()
    core = FakeCore(sim_port(inst))
    wait_for(lambda: server._client is not None, IO_S, "the accept thread to take the core")
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    for k in range(2):
        core.wait_state(k * TICK_US, allowed={(k - 1) * TICK_US} if k else set())
        core.answer(k * TICK_US, cmd(k))
    thread.join(IO_S)
    core.close()
    assert not thread.is_alive() and server.counters.ticks == 2, out.lines
    assert server.counters.connects == 1, server.counters.summary()
    assert any("core connected at t = 0.000 s" in line for line in out.lines), out.lines


def test_a_core_that_leaves_and_a_new_one_continue_the_same_tick(sim):
    core = FakeCore(sim.port)
    core.wait_state(0)
    core.answer(0, cmd(0))
    core.wait_state(1000, allowed={0})
    core.close()  # leaves while the simulator waits for tick 1's answer
    wait_for(lambda: sim.counters.disconnects == 1, IO_S, "the simulator to notice the core left")
    sim.assert_serving()
    assert sim.server.vehicle.t_us == 1000, "the simulator stepped while no core was connected"

    again = FakeCore(sim.port)
    again.wait_state(1000)  # the same tick again: no time passed without a core
    again.answer(1000, cmd(1))
    again.wait_state(2000, allowed={1000})
    assert sim.counters.connects == 2
    assert sim.stop() == 0
    assert_log_steps(sim.log_path, 2)


# --- 2 and 3 against the real process: the counters in its summary line ----------------------------


def test_sitl_process_counts_and_reports_what_it_ignored(spawn, tmp_path):
    n = free_instance()
    log = tmp_path / "state.log"
    ticks = 8
    sitl = spawn(["sitl", "--instance", n, "--speed", "0", "--log", log, "--duration", f"{ticks / 1000:g}",
                  "--stall-timeout", "60"])
    core = FakeCore(sim_port(n))
    junk = (0.9, 0.9, 0.9, 0.9)
    hb = core.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(core.mav)
    # At each tick, what to send before the right answer; each must leave the simulator waiting.
    before = {
        1: [core.answer_bytes(0, junk)],  # late duplicate → stale
        2: [core.answer_bytes(5000, junk)],  # future
        3: [core.answer_bytes(3000, (math.nan, 0.5, 0.5, 0.5))],  # invalid
        4: [b"\x00\x01not mavlink at all\x02"],  # bad frame
        5: [hb],  # other message
    }
    for k in range(ticks):
        t = k * TICK_US
        core.wait_state(t, allowed={t - TICK_US} if k else set())
        for junk_bytes in before.get(k, []):
            core.send(junk_bytes)
            core.wait_resends(t)  # still at this tick after two re-sends: no step on junk
        if k == 6:
            second = socket.create_connection(("127.0.0.1", sim_port(n)), timeout=IO_S)
            second.settimeout(IO_S)
            assert second.recv(65536) == b"", "a second client was served while a core is connected"
            second.close()
            sitl.wait_line(r"refused a second client", timeout=IO_S)
        core.answer(t, cmd(k))
    assert sitl.wait(IO_S) == 0, sitl.text()
    core.close()
    summary = sitl.wait_line(r"stopped at t = ")
    counters = parse_summary(summary)
    want = dict(ticks=ticks, connects=1, disconnects=0, stalls=0, stale_answers=1, future_answers=1,
                invalid_answers=1, bad_frames=1, other_messages=1, extra_clients=1)
    assert {key: counters[key] for key in want} == want, summary
    assert counters["resends"] >= 10, summary
    assert "Traceback" not in sitl.text(), sitl.text()
    assert_log_steps(log, ticks)


# --- 6 (simulator side). It never hangs on exit -------------------------------------------------------


@pytest.mark.parametrize("state,sig", [("waiting for an answer", signal.SIGTERM),
                                       ("waiting for an answer", signal.SIGINT),
                                       ("waiting for a core", signal.SIGTERM)])
def test_sitl_stops_at_once_on_a_signal(spawn, state, sig):
    n = free_instance()
    sitl = spawn(["sitl", "--instance", n, "--speed", "0", "--stall-timeout", "60"])
    if state == "waiting for an answer":
        core = FakeCore(sim_port(n))
        core.wait_state(0)
        core.answer(0, cmd(0))
        core.wait_state(1000, allowed={0})
        core.wait_resends(1000, n=1)  # it waits for tick 1's answer now
    else:
        sitl.wait_line(r"waiting for a core")
    sitl.popen.send_signal(sig)
    assert sitl.wait(START_S) == 0, sitl.text()
    summary = sitl.wait_line(r"stopped at t = ")
    assert parse_summary(summary)["ticks"] == (1 if state == "waiting for an answer" else 0), summary
    assert "Traceback" not in sitl.text(), sitl.text()


# --- shutdown and reconnection edge cases ------------------------------------------------------------


def test_sitl_prints_its_stopped_summary_once_on_sigterm(spawn):
    n = free_instance()
    sitl = spawn(["sitl", "--instance", n, "--speed", "0"])
    sitl.wait_line(r"waiting for a core")
    sitl.popen.send_signal(signal.SIGTERM)
    assert sitl.wait(30) == 0
    lines = sitl.matching(r"stopped at t = ")
    assert len(lines) == 1, f"the summary line is printed {len(lines)} times: {lines}"


def test_a_closed_server_accepts_no_core_and_frees_its_port(tmp_path):
    sim = InProcessSim(tmp_path / "state.log")
    assert sim.stop() == 0
    try:
        c = socket.create_connection(("127.0.0.1", sim.port), timeout=1.0)
    except ConnectionRefusedError:
        pass
    else:
        c.close()
        raise AssertionError("a stopped LockstepServer still accepted a connection on its port")


def test_a_closed_server_frees_its_port_for_the_next_one(tmp_path):
    sim = InProcessSim(tmp_path / "state.log")
    assert sim.stop() == 0
    again = LockstepServer(vehicle(), sim.instance, speed=0.0)
    try:
        again.listen()
    finally:
        again.close()


def test_a_new_core_is_not_hurt_by_a_half_frame_left_by_the_last_one(tmp_path):
    sim = InProcessSim(tmp_path / "state.log")
    old = FakeCore(sim.port)
    old.wait_state(0)
    frame = old.answer_bytes(0, cmd(0))
    old.send(frame[:20])  # a core that dies in the middle of a write
    # The half frame is in the simulator's parser, waiting for the rest, when the core goes.
    wait_for(lambda: sim.server.mav.buf_len() == 20, IO_S, "the half frame in the simulator's parser")
    old.close()
    deadline = time.monotonic() + IO_S
    while sim.counters.disconnects < 1:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    new = FakeCore(sim.port)
    new.wait_state(0)
    new.answer(0, cmd(0))  # answered once, as a fresh link should need
    new.wait_state(1000, allowed={0}, timeout=2.0)
    assert sim.counters.bad_frames == 0, sim.counters.summary()
    sim.stop()


@pytest.mark.parametrize("kind", ["state", "other"])
def test_a_stop_signal_during_decoding_stops_the_core(monkeypatch, kind):
    """A SIGTERM that lands while the core decodes a frame (the fast state path, or pymavlink's decode for
    anything else) must stop it, not be counted as a bad frame."""
    import flightcore.io.simlink as simlink

    if kind == "state":
        frame = encode_state(new_mavlink(1, 51), 1000, MeasuredState(*(0.0,) * 12))
        real = simlink.decode_state_frame
        target, name = simlink, "decode_state_frame"
    else:
        frame = new_mavlink(1, 51).heartbeat_encode(6, 8, 0, 0, 0).pack(new_mavlink(1, 51))
        link_probe = SimLink(0)
        real = link_probe.mav.decode
        target, name = None, "decode"
    link = SimLink(0)

    def decode_while_sigterm_arrives(buf):
        os.kill(os.getpid(), signal.SIGTERM)  # the handler runs at the next bytecode: inside the decoder
        for _ in range(1000):
            pass
        return real(buf)

    if target is None:
        link.mav.decode = decode_while_sigterm_arrives
    else:
        monkeypatch.setattr(target, name, decode_while_sigterm_arrives)
    old = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGHUP)
    install_stop_handlers()
    try:
        with pytest.raises(Stop):
            link._frames(frame)
    finally:
        signal.signal(signal.SIGTERM, old[0])
        signal.signal(signal.SIGINT, old[1])
        signal.signal(signal.SIGHUP, old[2])
    assert link.bad_frames == 0, "the stop request was counted as a bad frame and swallowed"


def test_a_stop_signal_during_decoding_stops_the_simulator(monkeypatch):
    """The same on the simulator side, through pymavlink itself: its decode() turns any Exception raised while
    a message object is built into a MAVError, which robust parsing reports as BAD_DATA."""
    from pymavlink.dialects.v20 import common as mavlink

    server = LockstepServer(vehicle(), 0, speed=0.0)
    core_mav = new_mavlink(2, 1)
    # Two answers in one read: not the single-frame fast path, so pymavlink's parser builds the messages.
    answer = encode_actuators(core_mav, 0, (0.1, 0.1, 0.1, 0.1), False) * 2
    real_init = mavlink.MAVLink_hil_actuator_controls_message.__init__

    def init_while_sigterm_arrives(self, *args, **kwargs):
        raise Stop("SIGTERM")  # what the handler raises when the signal lands here

    monkeypatch.setattr(mavlink.MAVLink_hil_actuator_controls_message, "__init__", init_while_sigterm_arrives)
    try:
        with pytest.raises(Stop):
            server._pick(answer, 0)
    finally:
        monkeypatch.setattr(mavlink.MAVLink_hil_actuator_controls_message, "__init__", real_init)
    assert server.counters.bad_frames == 0, "the stop request was counted as a bad frame and swallowed"


def test_the_simulators_fast_answer_path_agrees_with_the_full_parser():
    """One clean answer per read takes flightproto.simlink's fast path; the same bytes through pymavlink give the
    same commands, and a broken CRC falls back to the full parser, which counts it."""
    server = LockstepServer(vehicle(), 0, speed=0.0)
    core_mav = new_mavlink(2, 1)
    frame = encode_actuators(core_mav, 7000, (0.11, 0.22, 0.33, 0.44), True)
    fast = server._pick(frame, 7000)
    msg = new_mavlink(9, 9).decode(bytearray(frame))
    assert fast == tuple(msg.controls[:4])
    broken = bytearray(encode_actuators(core_mav, 8000, (0.1, 0.1, 0.1, 0.1), True))
    broken[14] ^= 0x01
    assert server._pick(bytes(broken), 8000) is None
    assert server.counters.bad_frames == 1, server.counters.summary()
