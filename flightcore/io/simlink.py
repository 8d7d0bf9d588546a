"""The core's end of the simulator link: a TCP client that yields each tick's state and sends answers.

Only ODOMETRY is decoded on the tick's critical path, by flightproto.simlink's fast path (CRC-checked, ≈ 1.5 µs
against pymavlink's ≈ 10 µs). Frames are cut from the byte stream by their MAVLink 2 header (length byte,
signature flag); HIL_SENSOR / HIL_GPS frames are kept as bytes and decoded by pymavlink only when someone
reads them (a HIL_SENSOR decode costs ≈ 8 µs, a tenth of a lockstep tick).
Anything that does not start with a MAVLink 2 frame marker goes to pymavlink's own resynchronising parser.

Connecting (docs/architecture.md, "Restarts"): attempts back off exponentially (BACKOFF_FIRST_S doubling up to
BACKOFF_MAX_S; a connection that lasted CONNECTED_OK_S resets it), and a connection counts only once the peer has
shown itself a simulator by its first state (within HELLO_S). A port held by another program, or a simulator that
already has a core (it closes a second one at once), is said so — each reason once, and again at most
every REPEAT_S with the number of attempts since — instead of a connect and a loss per attempt. While no state
flows (no simulator, or one that has stalled) `on_idle` is called at least every IDLE_S of wall clock: the core
heartbeats from there. `interrupt` (a stop) ends every wait at once.

Live settings (link version 2, flightproto/simlink.py "Settings"): with `settings` (flightcore.io.simsettings) set,
every connect sends the version handshake and every setting before the first answer, and the simulator's PARAM_VALUE
answers go to it; nothing of it runs per tick.
"""

from __future__ import annotations

import math
import socket
import sys
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from flightproto.ports import sim_port
from flightproto.simlink import BadFrame, decode_state, decode_state_frame, encode_actuators, new_mavlink

_STX2 = 0xFD
_HEADER = 10
_ODOMETRY = mavlink.MAVLINK_MSG_ID_ODOMETRY
_HIL_SENSOR = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
_HIL_GPS = mavlink.MAVLINK_MSG_ID_HIL_GPS

BACKOFF_FIRST_S = 0.1  # the wait before the second attempt …
BACKOFF_MAX_S = 2.0  # … doubling up to this
CONNECTED_OK_S = 1.0  # a connection that lasted this long was a simulator's: the next loss retries at once
HELLO_S = 2.0  # a simulator sends its first tick within ≈ 0.2 s of accepting; a peer silent this long is not one
IDLE_S = 0.25  # on_idle at least this often while no state flows (it paces itself: the heartbeat is 1 Hz)
REPEAT_S = 30.0  # the same reason for not connecting is said again at most this often
SLICE_S = 0.1  # waits are cut in slices this long, so that a stop ends them at once


class SimLinkClosed(Exception):
    pass


class SimLink:
    def __init__(self, instance: int = 0, host: str = "127.0.0.1", say: Callable[[str], None] | None = None):
        """`say`: where the reasons for not connecting go (one line each; default stderr, as the loop's lines)."""
        self.host, self.port = host, sim_port(instance)
        self.mav = new_mavlink(1 + instance, 1)
        self.sock: socket.socket | None = None
        self.bad_frames = 0
        self.attempts = 0  # connection attempts, since start
        self.connections = 0  # of them, to a simulator
        self.on_idle: Callable[[], None] | None = None  # while no state flows, at least every IDLE_S
        self.say = say or (lambda text: print(f"core: {text}", file=sys.stderr, flush=True))
        self._pending = bytearray()
        self._early: list = []  # the states that came with the greeting, for the first states()
        self._sensor_frame: bytes | None = None
        self._gps_frame: bytes | None = None
        self._backoff_s = 0.0  # the wait before the next attempt, from the last one's start
        self._last_attempt = -math.inf
        self._connected_at: float | None = None
        self._said: tuple[str, float] | None = None  # (reason, when) of the last reason said
        self._unsaid = 0  # attempts that failed for the reason said, since it was said
        self._interrupted = False
        self.settings = None  # flightcore.io.simsettings.SimSettings (the simulator's live settings), or None

    @property
    def sensor(self):
        """The latest HIL_SENSOR (decoded on first access), or None."""
        return self._decode_kept("_sensor_frame")

    @property
    def gps(self):
        """The latest HIL_GPS (decoded on first access), or None."""
        return self._decode_kept("_gps_frame")

    def _decode_kept(self, attr: str):
        frame = getattr(self, attr)
        if frame is None or not isinstance(frame, (bytes, bytearray)):
            return frame
        try:
            msg = self.mav.decode(bytearray(frame))
        except Exception:  # a frame that fails its CRC is bad data, not a crash
            self.bad_frames += 1
            msg = None
        setattr(self, attr, msg)
        return msg

    @property
    def connected(self) -> bool:
        return self.sock is not None

    def interrupt(self) -> None:
        """A stop: every wait (the back-off, the greeting, a stalled simulator) ends at once, and no new attempt is
        made. Safe from a signal handler."""
        self._interrupted = True

    def connect(self, timeout_s: float = 0.5) -> bool:
        """One attempt, after the back-off the failed ones before it have earned; True once the peer has sent its
        first state. A peer that is no simulator is said so (see the module's docstring) and closed."""
        if not self._wait_until(self._last_attempt + self._backoff_s) or self._interrupted:
            return False
        self._last_attempt = time.monotonic()
        self.attempts += 1
        try:
            s = socket.create_connection((self.host, self.port), timeout=timeout_s)
        except OSError:  # nobody listens (yet): the loop says once that it waits
            self._failed(None)
            return False
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock = s
        self.mav = new_mavlink(self.mav.srcSystem, self.mav.srcComponent)  # no half frame from a past link
        self._pending.clear()
        self._early = []
        why = self._greet()
        if why is not None:
            self._drop()
            self._failed(why)
            return False
        s.settimeout(None)
        self.connections += 1
        self._connected_at = time.monotonic()
        self._said, self._unsaid = None, 0
        if self.settings is not None:  # the version handshake and every setting, before the first answer
            self.settings.attach(s.sendall, self.mav, self.mav.srcSystem)
        return True

    def _greet(self) -> str | None:
        """Wait for the peer's first state → None, or why the peer is no simulator of ours."""
        peer = f"tcp {self.host}:{self.port}"
        deadline = time.monotonic() + HELLO_S
        received = 0
        while not self._interrupted:
            self._idle()
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self.sock.settimeout(min(left, SLICE_S))
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError as e:
                return f"{peer} broke the connection before sending a state ({e.strerror or e})"
            if not data:
                return (f"{peer} accepted the connection and closed it before sending a state: another core is "
                        f"connected to that simulator, or another program holds its port")
            received += len(data)
            self._early = self._frames(data)
            if self._early:
                return None
        if self._interrupted:
            return "stopped"
        if received:
            return (f"{peer} sent bytes for {HELLO_S:g} s, none of them a simulator state: another program holds "
                    f"the simulator's port")
        return (f"{peer} accepted the connection but sent nothing in {HELLO_S:g} s: not a simulator (another program "
                f"holds its port) or a stuck one")

    def _failed(self, why: str | None) -> None:
        """An attempt that got no simulator: the next waits longer; `why` (None: nobody listened) is said once."""
        self._backoff_s = min(BACKOFF_MAX_S, max(BACKOFF_FIRST_S, 2.0 * self._backoff_s))
        if why is None or why == "stopped":
            return
        now = time.monotonic()
        said = self._said
        if said is not None and said[0] == why and now - said[1] < REPEAT_S:
            self._unsaid += 1
            return
        again = f" ({self._unsaid} more attempts since it was last said)" if said and said[0] == why else ""
        self.say(f"{why}{again}; retrying at most every {BACKOFF_MAX_S:g} s")
        self._said, self._unsaid = (why, now), 0

    def _wait_until(self, when: float) -> bool:
        """Sleep until `when` (monotonic) in slices, calling on_idle; False if interrupted."""
        while not self._interrupted:
            self._idle()
            left = when - time.monotonic()
            if left <= 0:
                return True
            time.sleep(min(left, SLICE_S))
        return False

    def _idle(self) -> None:
        if self.on_idle is not None:
            self.on_idle()

    def _drop(self) -> None:
        if self.settings is not None:
            self.settings.detach()
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def close(self) -> None:
        """Close the connection. One that did not last CONNECTED_OK_S (a peer that sends a state, then leaves)
        counts as a failed attempt, so that even such a peer cannot make the core reconnect in a tight loop."""
        if self._connected_at is not None:
            if time.monotonic() - self._connected_at >= CONNECTED_OK_S:
                self._backoff_s = 0.0
            else:
                self._backoff_s = min(BACKOFF_MAX_S, max(BACKOFF_FIRST_S, 2.0 * self._backoff_s))
            self._connected_at = None
        self._drop()

    def states(self, timeout_s: float = 0.5, busy_poll: bool = False):
        """Wait for the next bytes → [(time_usec, measured state), …] in arrival order ([] on timeout).

        `busy_poll` spins on a non-blocking socket instead of sleeping in recv (see sitl.io.lockstep). A timeout
        (a stalled simulator) calls on_idle; an interrupt (a stop) makes the next call return [] at once."""
        if self._early:
            early, self._early = self._early, []
            return early
        if self._interrupted:
            return []
        try:
            if busy_poll:
                data = self._spin_recv(timeout_s)
            else:
                self.sock.settimeout(timeout_s)
                data = self.sock.recv(65536)
        except TimeoutError:
            self._idle()
            return []
        except OSError as e:
            raise SimLinkClosed(str(e)) from None
        if not data:
            raise SimLinkClosed("the simulator closed the connection")
        return self._frames(data)

    def _frames(self, data: bytes) -> list:
        out = []
        buf = self._pending
        buf += data
        while len(buf) >= _HEADER:
            if buf[0] != _STX2:  # not a frame boundary: let pymavlink resynchronise on the rest
                for msg in self.mav.parse_buffer(bytes(buf)) or ():
                    self._take(msg, out)
                buf.clear()
                break
            size = _HEADER + buf[1] + 2 + (13 if buf[2] & 1 else 0)
            if len(buf) < size:
                break  # the rest of this frame is still on its way
            frame = bytes(buf[:size])
            del buf[:size]
            msgid = frame[7] | frame[8] << 8 | frame[9] << 16
            if msgid == _ODOMETRY:
                try:
                    out.append(decode_state_frame(frame))
                except BadFrame:
                    self.bad_frames += 1
            elif msgid == _HIL_SENSOR:
                self._sensor_frame = frame
            elif msgid == _HIL_GPS:
                self._gps_frame = frame
            else:
                try:
                    self._take(self.mav.decode(bytearray(frame)), out)
                except Exception:
                    self.bad_frames += 1
        return out

    def _take(self, msg, out: list) -> None:
        kind = msg.get_type()
        if kind == "ODOMETRY":
            out.append((msg.time_usec, decode_state(msg)))
        elif kind == "BAD_DATA":
            self.bad_frames += 1
        elif kind == "PARAM_VALUE" and self.settings is not None:  # the simulator's answer to a setting
            self.settings.answer(msg)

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
