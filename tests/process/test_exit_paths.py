"""Every way out of every process is bounded (docs/architecture.md, "Every way out is bounded"): a stop signal
(SIGINT, SIGTERM, SIGHUP) at a random moment of a process's life, the death of its parent, the loss of its
simulator and an error inside it each end the process within EXIT_S, with its documented exit code, no child left
behind, and its files whole (the tick log with its END record, the state log in whole rows as many as it stepped,
the .tlog readable to its end, the parameter file valid and no temporary left).

The moments are drawn from a seeded generator when the module is imported (SEED; FLIGHTSTACK_EXIT_SEED draws
others) and are in each test's id, so a failure names the moment that found it, whatever order the tests run in.
Processes run at `--speed 1` so that a moment is a moment of a flight, not of a burst. An error is injected by
a sitecustomize module that only these tests put on the path: it makes the n-th call of one method raise.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import time
from pathlib import Path

import pytest
from cli_process import START_S, pid_gone
from netutil import free_tcp_port
from pymavlink import mavutil
from sim_instances import free_instance, wait_for

from flightcore.io.flightlog import read_core_log
from sitl.io.statelog import COLUMNS

EXIT_S = 2.0  # from the signal (or the error) to the process reaped
SEED = int(os.environ.get("FLIGHTSTACK_EXIT_SEED", "11"))
RNG = random.Random(SEED)
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# Before a process has installed its stop handlers (importing), a signal's default action ends it.
DEFAULT_ACTION = {signal.SIGTERM: {-15}, signal.SIGHUP: {-1}, signal.SIGINT: {-2, 130}}


def moment(lo: float, hi: float) -> tuple[float, signal.Signals]:
    return round(RNG.uniform(lo, hi), 2), RNG.choice(SIGNALS)


UP_MOMENTS = [moment(0.0, 1.2), moment(1.5, 4.0)]  # from its start: setting up, then flying
SITL_MOMENTS = [moment(0.0, 1.5)]  # from its core's connection: flying
CORE_MOMENTS = [moment(0.0, 2.0)]  # from the loss of its simulator: waiting for it, heartbeating
GCS_MOMENTS = [moment(0.0, 2.5)]  # from its start
FAULT_TICKS = [RNG.randrange(50, 1500) for _ in range(2)]  # the core's tick (1 kHz) and the simulator's step
KILL_AT = [round(RNG.uniform(0.0, 1.0), 2) for _ in range(2)]  # after connection: SIGKILL to up, to up's core

FAULTS = '''
import os, sys
spec = os.environ.get("FLIGHTSTACK_TEST_FAULT")
if spec:
    import importlib
    module, attr, n = spec.split(":")
    owner_name, method = attr.split(".")
    owner = getattr(importlib.import_module(module), owner_name)
    real, calls = getattr(owner, method), [0]
    def failing(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == int(n):
            print(f"injected failure: {attr} call {n}", file=sys.stderr, flush=True)
            raise RuntimeError(f"injected failure: {attr} call {n}")
        return real(self, *args, **kwargs)
    setattr(owner, method, failing)
'''


def ids(ms) -> list[str]:
    return [f"{sig.name}@{at:g}s" for at, sig in ms]


def stop_within(proc, sig, what: str) -> tuple[int, float]:
    """Signal `proc` → (its exit code, seconds until it was reaped), asserting EXIT_S."""
    t0 = time.monotonic()
    proc.signal(sig)
    code = proc.wait(START_S)
    took = time.monotonic() - t0
    assert took < EXIT_S, f"{what} took {took:.2f} s to exit after {sig.name}:\n{proc.text()}"
    return code, took


def expected(code: int, sig, ready: bool, proc) -> None:
    """0 once the process is set up; before, 0 or the signal's default action."""
    allowed = {0} if ready else {0} | DEFAULT_ACTION[sig]
    assert code in allowed, f"exit code {code} after {sig.name} ({'set up' if ready else 'starting'}):\n{proc.text()}"
    assert "Traceback" not in proc.text() or not ready, proc.text()


def assert_files_whole(directory: Path) -> None:
    """Every log and parameter file under `directory` is whole."""
    for path in directory.rglob("*.corelog"):
        log = read_core_log(path)
        assert log.closed and not log.truncated_bytes, f"{path}: {log.notes}"
        t = log.data["t_us"]
        assert (t[1:] > t[:-1]).all(), f"{path}: records repeated or out of order"
    for path in directory.rglob("*.tlog"):
        mlog = mavutil.mavlink_connection(str(path))
        bad = 0
        while (m := mlog.recv_match()) is not None:
            bad += m.get_type() == "BAD_DATA"
        mlog.close()
        assert bad == 0, f"{path}: {bad} bad frames"
    for path in directory.rglob("params*.json"):
        assert json.loads(path.read_text())["format"] == "flightstack-params-1", path
    assert not list(directory.rglob(".params-*")), "a temporary parameter file was left"


def assert_state_log_whole(path: Path, stopped_line: str) -> None:
    """Whole rows, as many as the simulator says it stepped."""
    if not path.exists():
        return
    raw = path.read_bytes()
    header, _, body = raw.partition(b"\n")
    row = 8 * len(COLUMNS)
    ticks = int(re.search(r"ticks=(\d+)", stopped_line).group(1))
    assert len(body) % row == 0 and len(body) // row == ticks, \
        f"{path}: {len(body)} bytes = {len(body) / row:g} rows for {ticks} ticks"


def describe(pids: list[int]) -> str:
    """What each of these processes is and where it waits (for a failure's message)."""
    out = []
    for pid in pids:
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[-60:]
            state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
            threads = len(list(Path(f"/proc/{pid}/task").iterdir()))
            out.append(f"pid {pid} ({cmd.strip()}) state {state}, {threads} threads")
        except OSError:
            out.append(f"pid {pid} gone")
    return "; ".join(out)


def up_children(up) -> list[int]:
    pids = [int(p) for p in re.findall(r"^up: \w+\s+pid (\d+)", "\n".join(up.lines["out"]), re.M)]
    up.children += pids
    return pids


def up_args(tmp_path: Path, n: int) -> list:
    return ["up", "--speed", "1", "--hover", "1", "--instance", n, "--gcs-port", free_tcp_port(),
            "--log", tmp_path / "state.log", "--params", tmp_path / "params.json", "--log-dir", tmp_path / "logs"]


@pytest.mark.parametrize("at,sig", UP_MOMENTS, ids=ids(UP_MOMENTS))
def test_up_and_its_children_stop_within_2_s_of_a_signal_at_any_moment(spawn, tmp_path, at, sig):
    up = spawn(up_args(tmp_path, free_instance()))
    time.sleep(at)
    ready = bool(up.matching(r"^up: placement", "out"))  # its handlers were in before it started a child
    children = up_children(up)
    code, _ = stop_within(up, sig, "up")
    left = [pid for pid in children if Path(f"/proc/{pid}").exists()]  # reaped, not merely dying
    expected(code, sig, ready, up)
    assert not left, f"`up` exited, its children {left} still there:\n{up.text()}"
    if children:
        assert_files_whole(tmp_path)
        stopped = up.matching(r"sitl\[\d+\]: stopped at t = ")
        if stopped:
            assert_state_log_whole(tmp_path / "state.log", stopped[0])
    assert "did not stop" not in up.text() and "leaving now" not in up.text(), up.text()


@pytest.mark.parametrize("at", KILL_AT[:1], ids=lambda at: f"SIGKILL@{at:g}s")
def test_the_children_of_a_killed_up_stop_within_2_s(spawn, tmp_path, at):
    up = spawn(up_args(tmp_path, free_instance()))
    up.wait_line(r"sitl\[\d+\]: core connected")
    time.sleep(at)
    children = up_children(up)
    assert len(children) == 3, up.text()
    t0 = time.monotonic()
    up.signal(signal.SIGKILL)  # the parent dies without a word: each child has the kernel's SIGTERM
    try:
        wait_for(lambda: all(pid_gone(pid) for pid in children), EXIT_S, "the orphans to stop (PR_SET_PDEATHSIG)")
    except AssertionError:
        raise AssertionError(f"still there after {EXIT_S} s: {describe([p for p in children if not pid_gone(p)])}"
                             f"\n{up.text()}") from None
    assert time.monotonic() - t0 < EXIT_S
    wait_for(lambda: up.matching(r"core: stopped;") and up.matching(r"sitl\[\d+\]: stopped at"), 1.0,
             "both to say they stopped")
    assert_files_whole(tmp_path)


@pytest.mark.parametrize("at", KILL_AT[1:], ids=lambda at: f"SIGKILL@{at:g}s")
def test_an_up_whose_core_dies_stops_the_rest_and_exits_1_within_2_s(spawn, tmp_path, at):
    up = spawn([*up_args(tmp_path, free_instance()), "--no-gcs"])
    up.wait_line(r"sitl\[\d+\]: core connected")
    time.sleep(at)
    sitl_pid, core_pid = up_children(up)
    t0 = time.monotonic()
    os.kill(core_pid, signal.SIGKILL)
    left = []
    assert up.wait(START_S, then=lambda: left.extend(p for p in (sitl_pid,) if Path(f"/proc/{p}").exists())) == 1
    assert time.monotonic() - t0 < EXIT_S, up.text()
    assert not left, f"`up` exited, the simulator {sitl_pid} still there:\n{up.text()}"
    assert_state_log_whole(tmp_path / "state.log", up.wait_line(r"sitl\[\d+\]: stopped at t = "))


@pytest.mark.parametrize("sitl_at,sitl_sig", SITL_MOMENTS, ids=ids(SITL_MOMENTS))
@pytest.mark.parametrize("core_at,core_sig", CORE_MOMENTS, ids=ids(CORE_MOMENTS))
def test_a_flying_simulator_and_then_its_waiting_core_each_stop_within_2_s_of_a_signal(spawn, tmp_path, sitl_at,
                                                                                     sitl_sig, core_at, core_sig):
    n = free_instance()
    log = tmp_path / "state.log"
    sitl = spawn(["sitl", "--instance", n, "--speed", "1", "--log", log])
    core = spawn(["core", "--instance", n, "--hover", "1", "--params", tmp_path / "params.json",
                  "--log-dir", tmp_path / "logs"])  # with its MAVLink links and zenoh telemetry: every thread
    sitl.wait_line(r"core connected")
    time.sleep(sitl_at)
    code, _ = stop_within(sitl, sitl_sig, "the simulator")
    expected(code, sitl_sig, True, sitl)
    assert_state_log_whole(log, sitl.wait_line(r"stopped at t = "))
    core.wait_line(r"^core: lost the simulator")
    time.sleep(core_at)  # it waits for the simulator, heartbeating
    code, _ = stop_within(core, core_sig, "the core")
    expected(code, core_sig, True, core)
    core.wait_line(r"^core: stopped;")
    assert_files_whole(tmp_path)


def faulty(monkeypatch, tmp_path: Path, spec: str) -> None:
    """The next process spawned fails as `spec` says (module:Owner.method:n)."""
    inject = tmp_path / "inject"
    inject.mkdir(exist_ok=True)
    (inject / "sitecustomize.py").write_text(FAULTS)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(inject), os.environ["PYTHONPATH"]]))
    monkeypatch.setenv("FLIGHTSTACK_TEST_FAULT", spec)


def failed_within(proc, what: str) -> int:
    """Its exit code, asserting it came within EXIT_S of the injected failure."""
    proc.wait_line(r"^injected failure")
    t0 = time.monotonic()
    code = proc.wait(EXIT_S + 1.0)
    took = time.monotonic() - t0
    assert took < EXIT_S, f"{what} took {took:.2f} s to exit after its error:\n{proc.text()}"
    assert "RuntimeError: injected failure" in proc.text(), f"the error was not reported:\n{proc.text()}"
    return code


def test_a_core_that_fails_exits_1_within_2_s_with_its_files_whole(spawn, tmp_path, monkeypatch):
    n = free_instance()
    sitl = spawn(["sitl", "--instance", n, "--speed", "1", "--stall-timeout", "60"])
    with monkeypatch.context() as m:
        faulty(m, tmp_path, f"flightcore.tick:FlightCore.tick:{FAULT_TICKS[0]}")
        core = spawn(["core", "--instance", n, "--hover", "1", "--params", tmp_path / "params.json",
                      "--log-dir", tmp_path / "logs"])
        assert failed_within(core, "the core") == 1
    assert core.matching(r"^core: stopped;"), core.text()
    assert_files_whole(tmp_path)
    sitl.wait_line(r"core disconnected")
    assert sitl.running(), sitl.text()  # it waits for the next core


def test_a_core_that_fails_while_it_sets_up_exits_1_within_2_s(spawn, tmp_path, monkeypatch):
    """An error after its telemetry started (a zenoh queryable: its callback thread is not a daemon) but before its
    loop's clean-up is in place: without a bound, that thread would hold the interpreter's shutdown for ever."""
    n = free_instance()
    with monkeypatch.context() as m:
        faulty(m, tmp_path, "flightcore.main:SimLossBeacon.__init__:1")  # after the telemetry has started
        core = spawn(["core", "--instance", n, "--params", tmp_path / "params.json", "--log-dir", tmp_path / "logs"])
        assert failed_within(core, "the core") == 1


def test_a_simulator_that_fails_exits_1_and_its_core_3_each_within_2_s(spawn, tmp_path, monkeypatch):
    n = free_instance()
    log = tmp_path / "state.log"
    with monkeypatch.context() as m:
        faulty(m, tmp_path, f"sitl.model.vehicle:SimVehicle.step:{FAULT_TICKS[1]}")
        sitl = spawn(["sitl", "--instance", n, "--speed", "1", "--log", log])
    core = spawn(["core", "--instance", n, "--hover", "1", "--exit-on-sim-loss", "--no-telemetry",
                  "--log-dir", tmp_path / "logs"])
    assert failed_within(sitl, "the simulator") == 1
    assert_state_log_whole(log, sitl.wait_line(r"stopped at t = "))
    t0 = time.monotonic()  # the simulator's loss: the core's own way out
    assert core.wait(START_S) == 3, core.text()
    assert time.monotonic() - t0 < EXIT_S, core.text()
    assert_files_whole(tmp_path)


@pytest.mark.parametrize("at,sig", GCS_MOMENTS, ids=ids(GCS_MOMENTS))
def test_the_ground_station_stops_within_2_s_of_a_signal(spawn, at, sig):
    gcs = spawn(["gcs", "--port", free_tcp_port()])
    time.sleep(at)
    ready = bool(gcs.matching(r"^gcs: ground station on"))
    code, _ = stop_within(gcs, sig, "the ground station")
    expected(code, sig, ready, gcs)


def test_a_ground_station_that_fails_exits_1_within_2_s(spawn, tmp_path, monkeypatch):
    with monkeypatch.context() as m:
        faulty(m, tmp_path, "gcs.app:GroundStation.run:1")  # an error that escapes the page's loop
        gcs = spawn(["gcs", "--port", free_tcp_port()])
    assert failed_within(gcs, "the ground station") == 1
