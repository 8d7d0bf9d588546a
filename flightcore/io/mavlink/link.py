"""One MAVLink link of the vehicle. `Link` is the framing and who may speak: parse each datagram on its own, drop
what must not be obeyed (bad frames; frames that fail signing where it is required, flightcore.io.mavlink.signing;
frames that claim the vehicle's own sysid), and send each frame, packed and numbered once, to every peer the link
serves (flightcore.io.mavlink.peers: its default remote always, and up to 8 recent senders). `UdpLink` puts it
on a non-blocking UDP socket (PX4's ports, flightproto.ports) that the core drains between ticks; tests put the
same framing on memory (tests/vehicle_harness.py).

The budget hook: `receive(deadline_ns)` yields the obeyable messages one at a time, each parsed as it is taken,
and stops once `time.perf_counter_ns()` passes the deadline — between two messages, not only between datagrams, so
a datagram packed with frames cannot hold the loop (what is left of it is kept and taken first at the next call).
At least one message is always taken, so a deadline set too tight starves no link; the datagrams not read stay in
the socket's buffer, and what overflows that buffer is dropped by the kernel, as on any UDP link. A datagram is read
into at most DATAGRAM_MAX_BYTES, as PX4's receiver does (a longer one is cut, and its cut frame counted bad).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

from flightcore.io.mavlink.peers import Peers
from flightcore.io.mavlink.tlog import Tlog
from flightproto.ports import LinkPorts
from flightproto.simlink import new_mavlink

MAX_DATAGRAMS = 32  # per link and call, whatever the deadline
DATAGRAM_MAX_BYTES = 8000  # PX4's UDP receive buffer (mavlink_receiver.cpp, POSIX: buf[1600 * 5])
_INVALID_SIGNATURE = "Invalid signature"  # pymavlink's reason for a frame its signing refused


class Link:
    """The framing of one link, whatever carries its datagrams (`_next_datagram` and `_transmit` in a subclass)."""

    def __init__(self, name: str, remote: tuple[str, int], system_id: int, tlog: Tlog | None = None,
                 streams: bool = True, clock: Callable[[], float] = time.monotonic):
        """`remote`: the default address, always served; `streams`: whether periodic telemetry goes out on this
        link (else only heartbeats and answers); `clock`: the peer table's (seconds)."""
        self.name = name
        self.streams = streams
        self.tlog = tlog
        self.remote = remote
        self.peers = Peers(remote, clock)
        self.signing = None  # flightcore.io.mavlink.signing.Signing, once attached
        self.mav = new_mavlink(system_id, 1)  # packs what we send (and numbers and signs it)
        self._system_id = system_id
        self.parser = self._new_parser()
        self._unfinished = None  # the messages still to take of a datagram left part-way (a generator)
        self.received = 0  # valid frames (right CRC), before the checks below
        self.bad_frames = 0
        self.signing_rejected = 0  # unsigned, badly signed or replayed where signing is required
        self.own_sysid = 0  # frames claiming the vehicle's own sysid

    @property
    def clock(self) -> Callable[[], float]:
        return self.peers.clock

    @clock.setter
    def clock(self, clock: Callable[[], float]) -> None:
        self.peers.clock = clock

    def _new_parser(self):
        if self.signing is not None:
            return self.signing.new_parser(self, self._system_id)
        return new_mavlink(self._system_id, 1)

    def reset_parser(self) -> None:
        self.parser = self._new_parser()

    def accept(self, data: bytes, addr):
        """The messages of one received datagram that may be obeyed, parsed one at a time as the caller takes
        them (a generator); the rest counted, never raised. A sender of such a message becomes a peer (where
        signing is required, only by a signed one): garbage, forgeries and allow-listed unsigned heartbeats cannot
        take a place in the peer table."""
        if self.tlog is not None:
            self.tlog.write(data)
        peer = False
        signed_only = self.signing is not None and self.signing.required(self)
        parser = self.parser
        msg = parser.parse_char(data)
        while msg is not None:
            if msg.get_type() == "BAD_DATA":
                if msg.reason == _INVALID_SIGNATURE:
                    self.received += 1
                    self.signing_rejected += 1
                else:
                    self.bad_frames += 1
            else:
                self.received += 1
                if msg.get_srcSystem() == self._system_id:  # another "us": a spoof or a loop, never obeyed
                    self.own_sysid += 1
                else:
                    if not peer and (not signed_only or msg.get_signed()):
                        peer = True
                        self.peers.heard(addr)  # before the message is handled: its answer goes to its sender
                    yield msg
            msg = parser.parse_char(b"")
        if parser is self.parser and parser.buf_len():
            # A frame cut off at the end of a datagram never continues in the next one (UDP keeps
            # boundaries): drop it, or it would swallow the next sender's good frame.
            self.bad_frames += 1
            self.reset_parser()

    def send(self, msg) -> None:
        """Pack (number, sign) once; to every peer of the link."""
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        if self.tlog is not None:
            self.tlog.write(data)
        for addr in self.peers.targets():
            self._transmit(data, addr)

    def receive(self, deadline_ns: int | None = None):
        """The messages waiting, as the caller takes them (a generator: each is parsed when taken and handled
        before the next is parsed): from at most MAX_DATAGRAMS new datagrams, and none more once
        `time.perf_counter_ns()` is past `deadline_ns` — checked after each message and after each datagram, so
        one message or one datagram of garbage is always taken. A datagram left part-way is finished first at the
        next call."""
        if self.signing is not None:
            self.signing.stamp(self)
        datagrams, worked = 0, False
        while True:
            if self._unfinished is None:
                if datagrams == MAX_DATAGRAMS:
                    return
                datagram = self._next_datagram()
                if datagram is None:
                    return
                datagrams += 1
                self._unfinished = self.accept(*datagram)
            msg = next(self._unfinished, None)
            if msg is None:  # that datagram is done (garbage only, perhaps: then parsing it was the work)
                self._unfinished = None
                worked = worked or datagrams > 0
            else:
                worked = True
                yield msg
            if worked and deadline_ns is not None and time.perf_counter_ns() >= deadline_ns:
                return

    def status(self) -> dict:
        """What link_status reports of this link."""
        return {"peer": _address(self.peers.last), "peers": [_address(a) for a in self.peers.targets()],
                "received": self.received, "bad_frames": self.bad_frames,
                "signing_rejected": self.signing_rejected, "own_sysid": self.own_sysid,
                "peers_refused": self.peers.refused,
                "signing": "required" if self.signing is not None and self.signing.required(self) else
                ("on" if self.signing is not None and self.signing.active else "off")}

    def _next_datagram(self) -> tuple[bytes, tuple] | None:
        raise NotImplementedError

    def _transmit(self, data: bytes, addr) -> None:
        raise NotImplementedError

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.close()


def _address(addr) -> str:
    return f"{addr[0]}:{addr[1]}"


class UdpLink(Link):
    def __init__(self, ports: LinkPorts, system_id: int, host: str = "127.0.0.1", remote_host: str = "127.0.0.1",
                 tlog: Tlog | None = None):
        """Binds `host`:ports.local; sends to `remote_host`:ports.remote always, and to whoever speaks."""
        super().__init__(ports.name, (remote_host, ports.remote), system_id, tlog, ports.streams)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, ports.local))
        except OSError as e:
            self.sock.close()
            raise OSError(f"{ports.name} link: cannot bind UDP {host}:{ports.local} ({e.strerror})") from None
        self.sock.setblocking(False)
        self.local_port = ports.local

    def _next_datagram(self) -> tuple[bytes, tuple] | None:
        try:
            return self.sock.recvfrom(DATAGRAM_MAX_BYTES)  # a longer datagram is cut, as PX4 reads it
        except BlockingIOError:
            return None
        except OSError:  # e.g. ICMP port unreachable from an earlier send: nothing to read
            return None

    def _transmit(self, data: bytes, addr) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError:  # nobody listening there (yet): UDP telemetry is fire-and-forget
            pass

    def close(self) -> None:
        self.sock.close()
        super().close()
