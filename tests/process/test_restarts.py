"""Restarts (docs/architecture.md, "Restarts"): a core that starts while its simulator holds the vehicle in the air
takes it over there instead of cutting the motors; the simulator says what it really does while no core is
connected (time stands still); a core whose simulator is gone heartbeats MAV_STATE_CRITICAL at 1 Hz and says the
loss; a core whose simulator port another program holds says so once and retries with back-off.

The flight runs at `--speed 0` and waits on what the processes say; the heartbeat and the back-off are wall-clock
behaviours, measured on the wall clock.
"""

from __future__ import annotations

import io
import re
import signal
import socket
import threading
import time

from cli_process import START_S
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from sim_instances import free_instance, wait_for

from flightcore.control.controllers.presets import GAIN_SETS
from flightcore.io import simlink
from flightcore.io.loop import CoreLoop
from flightcore.io.simlink import SimLink
from flightcore.nav.commander import Commander
from flightcore.tick import FlightCore
from flightmath.airframe import Airframe
from flightproto.ports import mavlink_links, sim_port
from flightproto.statustext import Joiner
from sitl.io.statelog import read_log

HOLD_M = 5.0
CAP_S = 0.8


def log_rows(path) -> int:
    try:
        return len(read_log(path))
    except (OSError, ValueError):
        return 0


class Listener:
    """A pymavlink client listening where the vehicle's API link sends (as a MAVSDK user's script does)."""

    def __init__(self, instance: int):
        _, api, _ = mavlink_links(instance)
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api.remote}", source_system=250)
        self.joiner = Joiner()

    def text(self, pattern: str, timeout: float = START_S) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.mav.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
            whole = None if m is None else self.joiner.add(m.id, m.text)
            if whole is not None and re.search(pattern, whole):
                return whole
        raise AssertionError(f"no STATUSTEXT matching {pattern!r} within {timeout:g} s")

    def drain(self) -> None:
        """Read what is waiting: a socket nobody reads fills and drops what comes next (the vehicle streams)."""
        while self.mav.recv_match(blocking=False) is not None:
            pass

    def heartbeats(self, n: int, predicate, timeout: float) -> list[tuple[float, object]]:
        """The next n HEARTBEATs that satisfy `predicate`, with their wall-clock arrival times."""
        got, deadline = [], time.monotonic() + timeout
        while len(got) < n and time.monotonic() < deadline:
            m = self.mav.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None and predicate(m):
                got.append((time.monotonic(), m))
        assert len(got) == n, f"{len(got)} of {n} such heartbeats within {timeout:g} s"
        return got


class Proxy:
    """A TCP relay from 127.0.0.2:port to the simulator on 127.0.0.1:port whose connections can be cut (a link that
    breaks while both ends live on)."""

    def __init__(self, port: int):
        self.port = port
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.2", port))
        self.sock.listen(4)
        self.pairs: list[tuple[socket.socket, socket.socket]] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                down, _ = self.sock.accept()
            except OSError:
                return
            up = socket.create_connection(("127.0.0.1", self.port))
            for s in (down, up):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.pairs.append((down, up))
            for a, b in ((down, up), (up, down)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    @staticmethod
    def _pump(a: socket.socket, b: socket.socket) -> None:
        try:
            while data := a.recv(65536):
                b.sendall(data)
        except OSError:
            pass
        for s in (a, b):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def cut(self) -> None:
        for pair in self.pairs:
            for s in pair:
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
        self.pairs.clear()

    def close(self) -> None:
        self.cut()
        self.sock.close()


def test_a_core_reconnected_or_restarted_in_flight_takes_over_and_heartbeats_critical_when_its_simulator_goes(
        spawn, tmp_path):
    n = free_instance()
    log = tmp_path / "state.log"
    sitl = spawn(["sitl", "--instance", n, "--speed", "0", "--log", log, "--stall-timeout", "60"])
    proxy = Proxy(sim_port(n))
    try:
        first = spawn(["core", "--instance", n, "--hover", HOLD_M, "--no-mavlink", "--no-telemetry",
                       "--sim-host", "127.0.0.2", "--log-dir", tmp_path / "first"])
        first.wait_line(r"^core: take-off altitude reached; holding")
        proxy.cut()  # the link breaks, both ends alive: the core reconnects and finds the vehicle flying
        first.wait_line(r"^core: connected to the simulator", count=2)
        first.wait_line(r"^core: taking over in the air at 5\.0 m: holding")
        assert not first.matching(r"take-off refused|already armed"), first.text()  # --hover's requests dropped
        sitl.wait_line(r"core connected", count=2)
    finally:
        proxy.close()
    first.signal(signal.SIGKILL)  # then the core crashes with the vehicle at 5 m
    gone = float(re.search(r"t = ([\d.]+) s", sitl.wait_line(r"core disconnected at t = ", count=2)).group(1))
    # What the simulator says now is what it does: nothing moves, time included, the vehicle held in the air.
    waiting = sitl.wait_line(r"waiting for a core", count=3)
    assert "time stands still" in waiting and "rests on the ground" not in waiting, waiting
    assert abs(float(re.search(r"([\d.]+) m up", waiting).group(1)) - HOLD_M) < 0.1, waiting

    client = Listener(n)
    second = spawn(["core", "--instance", n, "--no-telemetry", "--log-dir", tmp_path / "second"])  # no --hover
    assert client.text(r"^taking over in the air") == f"taking over in the air at {HOLD_M:.1f} m: holding"
    second.wait_line(r"^core: taking over in the air at 5\.0 m: holding")
    client.heartbeats(1, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
                      and m.system_status == M.MAV_STATE_ACTIVE, START_S)
    wait_for(lambda: log_rows(log) > round((gone + 4.0) * 1000), START_S, "4 s of flight with the second core")

    client.drain()
    sitl.signal(signal.SIGKILL)  # now the simulator goes, the vehicle in the air
    second.wait_line(r"^core: lost the simulator at t = ")
    assert client.text(r"^simulator lost").startswith(f"simulator lost: waiting for it on tcp 127.0.0.1:{sim_port(n)}")
    beats = client.heartbeats(3, lambda m: m.system_status == M.MAV_STATE_CRITICAL, 6.0)
    assert all(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED for _, m in beats), "the heartbeat forgot it is armed"
    gaps = [b[0] - a[0] for a, b in zip(beats, beats[1:], strict=False)]
    assert all(0.6 < g < 1.6 for g in gaps), f"not 1 Hz while the simulator is gone: gaps {gaps} s"
    assert second.running(), second.text()

    cut = float(re.search(r"t = ([\d.]+) s", sitl.wait_line(r"core disconnected at t = ")).group(1))
    data = read_log(log)
    after = data.z[data.t > cut]  # both take-overs: after the reconnection, and by the restarted core
    assert len(after) > 4000 and min(after) > HOLD_M - 0.15 and max(after) < HOLD_M + 0.15, \
        f"the take-overs did not hold {HOLD_M} m: z from {min(after):.3f} to {max(after):.3f} m"
    assert "Traceback" not in second.text() + sitl.text()


class Imposter:
    """Another program on the simulator's port: it accepts each connection and closes it at once."""

    def __init__(self, port: int):
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", port))
        self.sock.listen(16)
        self.accepted: list[float] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.accepted.append(time.monotonic())
            conn.close()

    def close(self) -> None:
        self.sock.close()


def test_a_taken_simulator_port_is_said_once_and_retried_with_back_off(monkeypatch):
    monkeypatch.setattr(simlink, "BACKOFF_MAX_S", CAP_S)  # the cap reached in a second, not in three
    n = free_instance()
    imposter = Imposter(sim_port(n))
    out = io.StringIO()
    said = []
    link = SimLink(n, say=lambda text: said.append(text))
    core = FlightCore("ntsmc", GAIN_SETS["realistic"], Airframe(), Commander(), thrust_reversible=False)
    loop = CoreLoop(core, link, out=out, status_period_s=None)
    runner = threading.Thread(target=loop.run, daemon=True)
    try:
        runner.start()
        wait_for(lambda: len(imposter.accepted) >= 6, 10.0, "six attempts")  # ≈ 0.2 + 0.2 + 0.4 + 0.8 + 0.8 s
    finally:
        loop.stop()
        link.interrupt()
        runner.join(2.0)
        imposter.close()
    assert not runner.is_alive(), "the loop did not stop at once when asked"
    times = imposter.accepted
    gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
    # The loop sleeps 0.2 s between attempts of its own; the back-off doubles from 0.1 s over it, up to its cap.
    assert gaps[2] > 1.5 * gaps[0] and gaps[3] > 1.5 * gaps[2], f"no exponential back-off: gaps {gaps} s"
    assert all(CAP_S - 0.05 < g < CAP_S + 0.3 for g in gaps[3:5]), f"the back-off is not capped at {CAP_S} s: {gaps}"
    assert len(said) == 1 and "closed it before sending a state" in said[0] and "another program" in said[0], said
    lines = out.getvalue().splitlines()  # the loop's own: it waits, once; no connect and loss per attempt
    assert lines == [f"core: waiting for the simulator on tcp 127.0.0.1:{sim_port(n)}"], lines
