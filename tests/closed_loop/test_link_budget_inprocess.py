"""The link budget per tick (flightcore/io/loop.py, LINK_BUDGET_US_PER_TICK): the real core loop (CoreLoop) drives an
in-process vehicle (tests/vehicle_harness.py) whose simulator answers in memory, so the loop's own timing and budget
are what is tested, tick by tick on simulated time, while the link work is measured on the wall clock as in a flight.
A flood on one link leaves another link's client answered; the budget bounds the link work of every service and is
counted in the tick's timing; PARAM_REQUEST_LIST makes one paced listing however often it is asked (PX4's
`_send_all_index`); a PARAM_SET storm fsyncs nothing on the loop thread. The same floods against a real vehicle over
UDP, with the real-time factor they leave: bench/bench_flood.py."""

import io
import os
import random
import statistics
import threading
import time

from fuzzframes import fuzz_frames
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.io.loop import FACE_DIVISOR, LINK_BUDGET_US_PER_TICK, CoreLoop
from flightcore.io.mavlink.link import DATAGRAM_MAX_BYTES
from flightcore.io.params_saver import ParamSaver
from flightcore.io.simlink import SimLinkClosed
from flightcore.params.store import PARAMS

SERVICE_US = FACE_DIVISOR * LINK_BUDGET_US_PER_TICK  # what a service every FACE_DIVISOR ticks may take
OTHER_WORK_US = 150.0  # what a service does besides reading its links (its streams), on a busy host


class MemorySim:
    """The simulator's end of the lockstep for a CoreLoop in process: each state is the SimVehicle's, each answer
    steps it; after the ticks asked for, the 'simulator' goes away (the loop, with exit_on_sim_loss, returns)."""

    host, port = "memory", 0

    def __init__(self, sim):
        self.sim, self.left = sim, 0

    def connect(self, timeout_s: float = 0.5) -> bool:
        return True

    def close(self) -> None:
        pass

    def states(self, timeout_s: float = 0.5, busy_poll: bool = False):
        while self.left > 0:
            self.left -= 1
            yield self.sim.t_us, self.sim.measured_state()
        raise SimLinkClosed("the test's ticks are flown")

    def send(self, t_us: int, commands, armed: bool) -> None:
        self.sim.step(commands)


class LoopedVehicle:
    """An InProcessVehicle whose ticks the real CoreLoop runs (its face serviced with the loop's budget)."""

    def __init__(self):
        self.v = InProcessVehicle()
        self.sim_link = MemorySim(self.v.sim)
        self.out = io.StringIO()
        self.loop = CoreLoop(self.v.core, self.sim_link, exit_on_sim_loss=True, out=self.out, status_period_s=None,
                             face=self.v.face)

    def fly(self, ticks: int) -> None:
        self.sim_link.left = ticks
        assert self.loop.run() == 3  # the memory simulator went away after the ticks asked for

    def service_link_us(self, since: int) -> list[float]:
        """The link work of each serviced tick of the flight that began at tick `since` (each flight's clock starts
        at 0, and the loop services its every FACE_DIVISOR-th tick)."""
        return [float(us) for us in self.loop.stats.link_us()[since + FACE_DIVISOR - 1::FACE_DIVISOR]]


def flood(link, frames, sender=("flood", 1)) -> None:
    for f in frames:
        link.inbox.append((f, sender))


def param_sets(client, sysid: int, n: int) -> list[bytes]:
    """n valid PARAM_SETs (MPC_XY_CRUISE alternating between two allowed values), packed."""
    return [client.mav.param_set_encode(sysid, 1, b"MPC_XY_CRUISE", 5.0 + 0.5 * (i % 2),
                                        M.MAV_PARAM_TYPE_REAL32).pack(client.mav) for i in range(n)]


def test_a_flood_on_one_link_does_not_starve_a_client_on_another():
    lv = LoopedVehicle()
    v = lv.v
    api, gcs = v.client("api"), v.links["gcs"]
    rng = random.Random(3)
    good = [api.mav.command_long_encode(v.sysid, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0).pack(api.mav)]
    frames = fuzz_frames(rng, good, [200, 250], 20000, v.sysid)
    flood(gcs, frames)
    lv.fly(10 * FACE_DIVISOR)  # the flood is being read…
    api.mav.command_long_send(v.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                              0, 0, 0, 0, 0, 0)
    lv.fly(2 * FACE_DIVISOR)  # …and within two services the client on the API link has its answer
    acks = [m for m in api.drain() if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED], lv.out.getvalue()
    assert len(gcs.inbox) > len(frames) // 2  # while most of the flood still waits its turn
    assert gcs.drained > 12  # and the flooded link was read all along too


def test_an_overrun_caused_by_mavlink_handling_is_counted():
    lv = LoopedVehicle()
    v = lv.v
    api = v.client("api")
    lv.fly(FACE_DIVISOR * 5)
    handler, target = v.face.router.handlers["PARAM_REQUEST_READ"]

    def slow(link, msg):  # a handler that takes 2 ms of the loop thread (as one fsync on a slow disk would)
        end = time.perf_counter() + 0.002
        while time.perf_counter() < end:
            pass
        handler(link, msg)

    v.face.router.handlers["PARAM_REQUEST_READ"] = (slow, target)
    before = lv.loop.stats.overruns
    api.mav.param_request_read_send(v.sysid, 1, b"MPC_XY_CRUISE", -1)
    lv.fly(FACE_DIVISOR * 2)
    assert lv.loop.stats.overruns > before
    assert lv.loop.stats.summary()["link_us"]["max"] >= 2000.0
    assert any(m.get_type() == "PARAM_VALUE" for m in api.drain())


def test_a_param_set_storm_is_answered_and_never_fsyncs_on_the_loop_thread(tmp_path, monkeypatch):
    v = InProcessVehicle(params_path=tmp_path / "params.json")
    saver = ParamSaver(v.params, delay_s=0.02)
    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd):
        synced.append(threading.current_thread().name)
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    gcs = v.client("gcs")
    v.run(0.1)
    frames = param_sets(gcs, v.sysid, 2000)
    answers = 0
    for i in range(0, len(frames), 2):  # 2000 a second of simulated time, two a tick
        for f in frames[i:i + 2]:
            gcs.raw(f)
        v.tick()
        answers += sum(m.get_type() == "PARAM_VALUE" for m in gcs.drain())
        if i % 200 == 0:
            time.sleep(0.01)  # let the saver's thread see a burst end now and then (its delay is wall-clock)
    v.run(0.05)
    answers += sum(m.get_type() == "PARAM_VALUE" for m in gcs.drain())
    time.sleep(0.1)
    on_the_loop = [name for name in synced if name == threading.current_thread().name]
    assert answers == len(frames)  # every PARAM_SET answered with the value in force
    assert synced and not on_the_loop, synced  # written, and only by the saver's thread
    assert 1 <= saver.writes < len(frames) // 10  # coalesced: a write per burst, not per PARAM_SET
    assert saver.close()
    assert v.params.get("MPC_XY_CRUISE") == 5.5
def test_the_budget_bounds_the_link_work_of_every_service_and_the_tick_counts_it():
    lv = LoopedVehicle()
    v = lv.v
    gcs_client = v.client("gcs")
    gcs = v.links["gcs"]
    lv.fly(FACE_DIVISOR * 5)
    frames = param_sets(gcs_client, v.sysid, 4000)  # each ≈ 50–100 µs to read and handle: ≈ 0.3 s of work
    flood(gcs, frames, gcs_client.addr)
    taken: list[int] = []  # when each datagram was taken from the flooded link (perf_counter_ns)
    services: list[tuple[int, int, int]] = []  # (called, deadline, returned) of each service
    next_datagram, service = gcs._next_datagram, v.face.service

    def timed_datagram():
        taken.append(time.perf_counter_ns())
        return next_datagram()

    def timed_service(record, deadline_ns=None):
        called = time.perf_counter_ns()
        service(record, deadline_ns)
        services.append((called, deadline_ns, time.perf_counter_ns()))

    gcs._next_datagram, v.face.service = timed_datagram, timed_service
    start_tick = lv.loop.stats.count
    lv.fly(FACE_DIVISOR * 50)
    assert len(services) == 50
    # Each service had a deadline within the budget of the ticks it serves…
    assert all(deadline is not None and deadline - called <= SERVICE_US * 1000 for called, deadline, _ in services)
    # …and was done within about one message of it: taking, parsing and handling one (on this host, now: the
    # median time between two datagrams taken, which includes the handling of the first) and the service's other
    # work (its streams). With a deadline on the reading alone, the handling of what was read would come after it
    # (≈ 2 ms of these a service); without one, a service would take its link's whole backlog.
    gaps = [b - a for a, b in zip(taken, taken[1:], strict=False) if any(c <= a and b <= r for c, _, r in services)]
    message_ns = statistics.median(gaps)
    overshoot_ns = statistics.median(returned - deadline for _, deadline, returned in services)
    assert overshoot_ns <= 2 * message_ns + OTHER_WORK_US * 1000, (overshoot_ns, message_ns)
    handled = gcs.drained
    assert 0 < handled < len(frames)  # bounded, yet the flooded link is served every time
    assert len(taken) >= 50 and all(any(c <= t <= r for t in taken) for c, _, r in services)  # never starved
    answers = [m for m in gcs_client.drain() if m.get_type() == "PARAM_VALUE"]
    assert len(answers) == handled  # every PARAM_SET read was answered
    # The tick's timing holds the link work: each serviced tick's link time covers its service.
    link_us = lv.service_link_us(start_tick)
    assert all(us >= (r - c) / 1000 for us, (c, _, r) in zip(link_us, services, strict=True)), (link_us, services)
    assert lv.loop.stats.summary()["compute_us"]["p50"] < statistics.median(link_us)


def test_a_datagram_packed_with_frames_is_cut_at_the_deadline_and_finished_at_the_next_service():
    """One datagram of PX4's largest (8000 bytes) holds ≈ 150 PARAM_SETs, ≈ 8 ms of work: the deadline is kept
    between two messages, not only between datagrams, and the rest of the datagram is taken first next time."""
    lv = LoopedVehicle()
    v = lv.v
    gcs_client = v.client("gcs")
    gcs = v.links["gcs"]
    lv.fly(FACE_DIVISOR * 5)
    one = param_sets(gcs_client, v.sysid, 1)[0]
    per_datagram = DATAGRAM_MAX_BYTES // len(one)
    packed = [b"".join(param_sets(gcs_client, v.sysid, per_datagram)) for _ in range(4)]
    flood(gcs, packed, gcs_client.addr)
    services: list[tuple[int, int, int]] = []
    service = v.face.service

    def timed_service(record, deadline_ns=None):
        called = time.perf_counter_ns()
        service(record, deadline_ns)
        services.append((called, deadline_ns, time.perf_counter_ns()))

    v.face.service = timed_service
    lv.fly(FACE_DIVISOR * 3)
    answered = len([m for m in gcs_client.drain() if m.get_type() == "PARAM_VALUE"])
    assert gcs.drained == 1 and 0 < answered < per_datagram  # three services into the first datagram
    overshoot_us = statistics.median(r - d for _, d, r in services) / 1000
    assert overshoot_us < OTHER_WORK_US + 300, overshoot_us  # a message's work past the deadline, not a datagram's
    lv.fly(FACE_DIVISOR * 400)  # every message of every datagram is taken in the end, none lost or counted bad
    answered += len([m for m in gcs_client.drain() if m.get_type() == "PARAM_VALUE"])
    assert answered == 4 * per_datagram and gcs.bad_frames == 0 and gcs.drained == 4


def test_a_burst_of_list_requests_makes_one_paced_listing_that_every_client_link_receives():
    v = InProcessVehicle()
    api, gcs = v.client("api"), v.client("gcs")
    v.run(0.1)
    api.drain(), gcs.drain()
    for _ in range(100):
        api.mav.param_request_list_send(v.sysid, 1)
    gcs.mav.param_request_list_send(v.sysid, 1)
    got: dict[str, list] = {"api": [], "gcs": []}
    first_service = None
    for _ in range(int(1.0 * 1000)):  # a second of flight: a listing takes a few services
        v.tick()
        for name, c in (("api", api), ("gcs", gcs)):
            got[name] += [m for m in c.drain() if m.get_type() == "PARAM_VALUE"]
        if first_service is None and got["api"]:
            first_service = len(got["api"])
    n = len(PARAMS)
    for name, values in got.items():
        assert {m.param_index for m in values} == set(range(n)), name  # every parameter reached the client
        assert all(m.param_count == n for m in values)
        # One listing, paced: not a list per request (100 × n), and not all in one service. A restart (a request
        # read in a later service) starts the listing over, as PX4's does.
        assert len(values) < 2 * n, (name, len(values))
    assert first_service < n


