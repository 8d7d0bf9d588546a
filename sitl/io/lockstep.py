"""The simulator side of the lockstep link: TCP 4560 + instance, one tick per answered HIL_ACTUATOR_CONTROLS.

Per tick k (time_usec = k·1000): send ODOMETRY, then [HIL_GPS] + HIL_SENSOR, then wait for one
HIL_ACTUATOR_CONTROLS with the same time_usec and finite commands, and only then integrate. No answer, no
step — never a silent zero command. While waiting, the tick's messages are re-sent every RESEND_S (a
frame lost to garbage on the link must not deadlock both ends; the core answers a repeat from its cache),
and a stall longer than stall_timeout_s is reported once. Answers for other ticks, other message types,
bad frames and second clients are counted and ignored. A PARAM_SET for the simulator is a live setting (link
version 2, flightproto/simlink.py "Settings"): sitl.io.settings checks it and applies it between steps in the
stream's order — one read before the tick's answer before that answer's step, one that follows the answer (the
core sends a setting after answering the tick it was asked for in) right after it, so from the next tick on —
and the PARAM_VALUE in force goes back to the core.

While no core is connected nothing is integrated: time stands still, and the vehicle with it, exactly as the last
answer left it — on the ground at the start, or wherever it was flying when its core went away (its rotors at
their last speeds). The next core to connect gets that very tick: it finds the vehicle as the last one left it.

A stop (`stop`, from another thread or a signal handler) ends the run at the next tick's boundary, never in the
middle of a step or a log write.

The state goes first. With `busy_poll` (each process on a CPU of its own) it goes in a write of its own:
the core computes its answer while the simulator is still encoding the sensors, and the simulator spins
on a non-blocking socket instead of sleeping in recv, which saves the ≈ 30 µs wake-up of a halted vCPU
each way at the price of a full CPU. Without it, one write carries the whole tick.
"""

from __future__ import annotations

import math
import socket
import sys
import threading
import time
from dataclasses import dataclass, fields

from flightmath.frames import body_to_world_velocity, nwu_to_ned
from flightmath.geo import Home, ned_to_geodetic
from flightproto.ports import sim_port
from flightproto.simlink import (
    GPS_PERIOD_TICKS,
    MOTORS,
    encode_gps,
    encode_sensor,
    encode_state,
    for_simulator,
    new_mavlink,
    single_actuators_frame,
)
from sitl.io.settings import SettingsPeer
from sitl.io.statelog import StateLog
from sitl.model.vehicle import SimVehicle

RESEND_S = 0.1
CATCH_UP_S = 0.05  # a paced run that falls further behind than this restarts its schedule
SPIN_S = 0.0002  # sleep until this close to a deadline, then spin (a sleep wakes ≈ 90 µs late here)
RESTING_M = 0.01  # this close to the ground and this slow (m/s), a waiting vehicle is said to rest on it


@dataclass
class LinkCounters:
    ticks: int = 0
    connects: int = 0
    disconnects: int = 0
    stalls: int = 0
    resends: int = 0
    bad_frames: int = 0
    other_messages: int = 0
    stale_answers: int = 0  # for a tick already stepped (late or duplicated)
    future_answers: int = 0  # for a tick not yet sent (wrong time_usec)
    settings: int = 0  # PARAM_SETs for the simulator (live settings and handshakes)
    invalid_answers: int = 0  # right tick, non-finite or missing commands
    extra_clients: int = 0
    late_ticks: int = 0  # paced runs: a tick that started more than one period late

    def summary(self) -> str:
        return ", ".join(f"{f.name}={getattr(self, f.name)}" for f in fields(self))


class Shutdown(BaseException):
    """Leaves a blocking wait at once when a stop was asked for (never swallowed by `except Exception`)."""


class LockstepServer:
    def __init__(self, vehicle: SimVehicle, instance: int = 0, speed: float = 1.0, home: Home | None = None,
                 log: StateLog | None = None, stall_timeout_s: float = 1.0, duration_s: float | None = None,
                 out=None, host: str = "127.0.0.1", busy_poll: bool = False):
        from flightmath.geo import DEFAULT_HOME

        self.vehicle = vehicle
        self.instance, self.speed = instance, speed
        self.home = home or DEFAULT_HOME
        self.log = log
        self.stall_timeout_s = stall_timeout_s
        self.busy_poll = busy_poll
        self.max_ticks = None if duration_s is None else int(round(duration_s * 1e6 / vehicle.dt_us))
        self.out = out or sys.stderr
        self.host, self.port = host, sim_port(instance)
        self.counters = LinkCounters()
        self.mav = new_mavlink(1 + instance, 51)
        self.settings = SettingsPeer(vehicle, self.say)
        self._after_step: list = []  # settings that followed the tick's answer in the stream: applied after its step
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self._served: socket.socket | None = None  # the client the loop took on (counted, said, its codec fresh)
        self._client_lock = threading.Lock()
        self._client_ready = threading.Event()
        self._stop = threading.Event()
        self._stopping = False  # the same as _stop, read at every tick (an attribute costs less than is_set())
        self._closed = False

    def say(self, text: str) -> None:
        print(f"sitl[{self.instance}]: {text}", file=self.out, flush=True)

    # --- connections -------------------------------------------------------------------------------

    def listen(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((self.host, self.port))
        except OSError as e:
            s.close()
            raise OSError(f"cannot listen on {self.host}:{self.port} ({e.strerror}); is another simulator "
                          f"running as instance {self.instance}?") from None
        s.listen(4)
        self._listener = s
        threading.Thread(target=self._accept_loop, name="sitl-accept", daemon=True).start()

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, addr = self._listener.accept()
            except OSError:
                return
            with self._client_lock:
                if self._client is None:
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    self._client = conn
                    self._client_ready.set()
                    continue
            self.counters.extra_clients += 1
            self.say(f"refused a second client from {addr[0]}:{addr[1]} (a core is already connected)")
            conn.close()

    def waiting_text(self) -> str:
        """What the vehicle does while no core is connected: nothing moves, time included."""
        v = self.vehicle
        s = v.state
        speed = math.sqrt(s.vx_flu_mps ** 2 + s.vy_flu_mps ** 2 + s.vz_flu_mps ** 2)
        where = f"t = {v.t_us / 1e6:.3f} s"
        if s.z_m <= RESTING_M and speed <= RESTING_M:
            return f"the vehicle rests on the ground at {where}; time stands still until a core answers"
        return (f"time stands still at {where} until a core answers, and the vehicle is held as its last core "
                f"left it: {s.z_m:.2f} m up, moving at {speed:.2f} m/s, its rotors at their last speeds")

    def _wait_for_client(self) -> socket.socket:
        self.say(f"waiting for a core on tcp {self.host}:{self.port}; {self.waiting_text()}")
        while not self._client_ready.wait(0.2):
            if self._stop.is_set():
                raise Shutdown
        self.counters.connects += 1
        self._served = self._client
        self.mav = new_mavlink(1 + self.instance, 51)  # no half frame left by the last core
        self.settings.reset()  # the new core handshakes anew; the world keeps its settings until it sends its own
        self._after_step.clear()  # the last core's: this one sends every setting at once
        self.say(f"core connected at t = {self.vehicle.t_us / 1e6:.3f} s")
        return self._client

    def _drop_client(self) -> None:
        with self._client_lock:
            if self._client is not None:
                self._client.close()
            self._client = None
            self._client_ready.clear()

    # --- the lockstep loop -------------------------------------------------------------------------

    def state_message(self) -> bytes:
        return encode_state(self.mav, self.vehicle.t_us, self.vehicle.measured_state())

    def sensor_messages(self, k: int) -> bytes:
        """HIL_SENSOR, and HIL_GPS every GPS_PERIOD_TICKS, for the current tick."""
        v = self.vehicle
        t_us = v.t_us
        accel, gyro, pressure, mag = v.raw_sensors()
        parts = []
        s = v.state
        if k % GPS_PERIOD_TICKS == 0:
            n, e, d = nwu_to_ned((s.x_m, s.y_m, s.z_m))
            lat, lon, alt = ned_to_geodetic(self.home, n, e, d)
            parts.append(encode_gps(self.mav, t_us, lat, lon, alt, body_to_world_velocity(s)))
        parts.append(encode_sensor(self.mav, t_us, accel, gyro, pressure, mag, self.home.alt_m + s.z_m))
        return b"".join(parts)

    def _answer(self, sock: socket.socket, expected_us: int, payload: bytes):
        """Block until the answer for `expected_us` arrives → its 4 commands; None if the core left."""
        waited = 0.0
        stalled = False
        sock.settimeout(0.0 if self.busy_poll else RESEND_S)
        while True:
            try:
                data = self._recv(sock)
            except TimeoutError:
                if self._stop.is_set():
                    raise Shutdown from None
                waited += RESEND_S
                if not stalled and waited >= self.stall_timeout_s:
                    stalled = True
                    self.counters.stalls += 1
                    self.say(f"stall: no answer for tick t = {expected_us / 1e6:.3f} s after {waited:.1f} s; "
                             "the vehicle is held and the simulator keeps waiting")
                try:
                    sock.sendall(payload)
                except OSError:  # the core went away while we waited
                    return None
                self.counters.resends += 1
                continue
            except OSError:
                return None
            if not data:
                return None
            commands = self._pick(data, expected_us)
            if commands is not None:
                if stalled:
                    self.say(f"answer arrived after {waited:.1f} s; lockstep resumed")
                return commands

    def _recv(self, sock: socket.socket) -> bytes:
        if not self.busy_poll:
            return sock.recv(65536)
        deadline = time.perf_counter() + RESEND_S
        while True:
            try:
                return sock.recv(65536)
            except BlockingIOError:
                if time.perf_counter() > deadline:
                    raise TimeoutError from None

    def _pick(self, data: bytes, expected_us: int):
        c = self.counters
        if self.mav.buf_len() == 0:  # nothing half-parsed pending: one clean answer takes the fast path
            fast = single_actuators_frame(data)
            if fast is not None:
                t, u = fast
                if t == expected_us and all(math.isfinite(x) for x in u):
                    return tuple(u)
                # anything unusual is counted by the full parser below
        chosen = None
        for msg in self.mav.parse_buffer(data) or ():
            kind = msg.get_type()
            if kind == "HIL_ACTUATOR_CONTROLS":
                t = msg.time_usec
                if t == expected_us and chosen is None:
                    u = msg.controls[:MOTORS]
                    if len(u) == MOTORS and all(math.isfinite(x) for x in u):
                        chosen = tuple(u)
                    else:
                        c.invalid_answers += 1
                elif t <= expected_us:
                    c.stale_answers += 1
                else:
                    c.future_answers += 1
            elif kind == "BAD_DATA":
                c.bad_frames += 1
            elif kind == "PARAM_SET" and for_simulator(msg, self.mav.srcSystem):
                c.settings += 1
                if chosen is None:
                    self._setting(msg)
                else:
                    self._after_step.append(msg)
            else:
                c.other_messages += 1
        return chosen

    def _settings_after_step(self) -> None:
        pending, self._after_step = self._after_step, []
        for msg in pending:
            self._setting(msg)

    def _setting(self, msg) -> None:
        """A live setting, between ticks: applied now (so the next step has it), its PARAM_VALUE sent back."""
        reply = self.settings.handle(self.mav, msg)
        sock = self._client
        if reply is not None and sock is not None:
            try:
                sock.sendall(reply)
            except OSError:  # the core went away: the wait for its answer finds out
                pass

    def run(self) -> int:
        """Serve until stopped (or `duration_s` of simulated time has passed). → exit code."""
        if self._listener is None:
            self.listen()
        v = self.vehicle
        period = v.dt_us * 1e-6 / self.speed if self.speed > 0 else 0.0
        k = v.t_us // v.dt_us
        try:
            while self.max_ticks is None or k < self.max_ticks:
                # A client the accept thread took before the loop got here is taken on like any other.
                sock = self._client if self._client is not None and self._client is self._served \
                    else self._wait_for_client()
                anchor, anchor_k = time.perf_counter(), k
                while self.max_ticks is None or k < self.max_ticks:
                    if self._stopping:  # a tick's boundary: nothing half stepped, half logged or half sent
                        raise Shutdown
                    state = self.state_message()
                    try:
                        if self.busy_poll:  # the core starts its tick while the sensors are encoded
                            sock.sendall(state)
                            sensors = self.sensor_messages(k)
                            sock.sendall(sensors)
                            payload = state + sensors
                        else:  # sharing a CPU there is no overlap to win: one write, one wake-up
                            payload = state + self.sensor_messages(k)
                            sock.sendall(payload)
                    except OSError:
                        commands = None
                    else:
                        commands = self._answer(sock, v.t_us, payload)
                    if commands is None:
                        self.counters.disconnects += 1
                        self.say(f"core disconnected at t = {v.t_us / 1e6:.3f} s")
                        self._drop_client()
                        break
                    v.step(commands)
                    if self._after_step:  # settings sent after this tick's answer: from the next tick on
                        self._settings_after_step()
                    if self.log is not None:
                        self.log.write(v.t_us * 1e-6, v.state, v.wrench, v.rotor_speeds_radps, commands)
                    k += 1
                    self.counters.ticks += 1
                    if period:
                        anchor, anchor_k = self._pace(anchor, anchor_k, k, period)
        except Shutdown:
            pass
        finally:
            self.close()
        return 0

    def _pace(self, anchor: float, anchor_k: int, k: int, period: float):
        """Hold tick k's start until its wall-clock deadline. A tick that starts more than a period late is
        counted; the schedule then catches up (short host stalls of 1–2 ms are survived without drift) unless
        the backlog passes CATCH_UP_S, when it restarts from now instead of racing through a burst."""
        deadline = anchor + (k - anchor_k) * period
        now = time.perf_counter()
        late = now - deadline
        if late > period:
            self.counters.late_ticks += 1
            if late > CATCH_UP_S:
                return now, k
            return anchor, anchor_k
        if deadline - now > SPIN_S:
            time.sleep(deadline - now - SPIN_S)
        while time.perf_counter() < deadline:
            pass
        return anchor, anchor_k

    def stop(self) -> None:
        """End the run at the next tick's boundary (or at once, from a wait); safe from a signal handler."""
        self._stopping = True
        self._stop.set()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stopping = True
        self._stop.set()
        if self._listener is not None:  # first, so no core can connect while we shut down
            try:  # wakes the accept thread; close() alone leaves the kernel socket listening
                self._listener.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self._listener.close()
        self._drop_client()
        if self.log is not None:
            self.log.close()
        self.say(f"stopped at t = {self.vehicle.t_us / 1e6:.3f} s; {self.counters.summary()}")
