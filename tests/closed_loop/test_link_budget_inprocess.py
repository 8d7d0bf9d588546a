"""The link budget per tick (flightcore/io/loop.py, LINK_BUDGET_US_PER_TICK): the real core loop (CoreLoop) drives an
in-process vehicle (tests/vehicle_harness.py) whose simulator answers in memory, so the loop's own timing and budget
are what is tested, tick by tick on simulated time, while the link work is measured on the wall clock as in a flight.
A flood on one link leaves another link's client answered; an overrun caused by MAVLink handling is counted in the
tick's timing; a PARAM_SET storm is answered and fsyncs nothing on the loop thread. The same floods against a real
vehicle over UDP, with the real-time factor they leave: bench/bench_flood.py."""

import io
import os
import random
import threading
import time

from fuzzframes import fuzz_frames
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.io.loop import FACE_DIVISOR, CoreLoop
from flightcore.io.params_saver import ParamSaver
from flightcore.io.simlink import SimLinkClosed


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
