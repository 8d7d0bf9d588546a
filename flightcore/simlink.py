"""The core's end of the simulator link: a TCP client that yields each tick's state and sends answers."""

from __future__ import annotations

import socket
import time

from flightmath.hil import decode_state, encode_actuators, new_mavlink, sim_port


class SimLinkClosed(Exception):
    pass


class SimLink:
    def __init__(self, instance: int = 0, host: str = "127.0.0.1"):
        self.host, self.port = host, sim_port(instance)
        self.mav = new_mavlink(1 + instance, 1)
        self.sock: socket.socket | None = None
        self.bad_frames = 0
        self.sensor = None  # the latest HIL_SENSOR
        self.gps = None  # the latest HIL_GPS

    def connect(self, timeout_s: float = 0.5) -> bool:
        """One attempt; True when connected."""
        try:
            s = socket.create_connection((self.host, self.port), timeout=timeout_s)
        except OSError:
            return False
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.settimeout(None)
        self.sock = s
        self.mav = new_mavlink(self.mav.srcSystem, self.mav.srcComponent)  # no half frame from a past link
        return True

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def states(self, timeout_s: float = 0.5, busy_poll: bool = False):
        """Wait for the next bytes → [(time_usec, measured state), …] in arrival order ([] on timeout).

        `busy_poll` spins on a non-blocking socket instead of sleeping in recv (see sitl.lockstep)."""
        try:
            if busy_poll:
                data = self._spin_recv(timeout_s)
            else:
                self.sock.settimeout(timeout_s)
                data = self.sock.recv(65536)
        except TimeoutError:
            return []
        except OSError as e:
            raise SimLinkClosed(str(e)) from None
        if not data:
            raise SimLinkClosed("the simulator closed the connection")
        out = []
        for msg in self.mav.parse_buffer(data) or ():
            kind = msg.get_type()
            if kind == "ODOMETRY":
                out.append((msg.time_usec, decode_state(msg)))
            elif kind == "HIL_SENSOR":
                self.sensor = msg
            elif kind == "HIL_GPS":
                self.gps = msg
            elif kind == "BAD_DATA":
                self.bad_frames += 1
        return out

    def _spin_recv(self, timeout_s: float) -> bytes:
        self.sock.settimeout(0.0)
        deadline = time.perf_counter() + timeout_s
        while True:
            try:
                return self.sock.recv(65536)
            except BlockingIOError:
                if time.perf_counter() > deadline:
                    raise TimeoutError from None

    def send(self, t_us: int, commands: tuple, armed: bool) -> None:
        try:
            self.sock.sendall(encode_actuators(self.mav, t_us, commands, armed))
        except OSError as e:
            raise SimLinkClosed(str(e)) from None
