"""One MAVLink-over-UDP link of the vehicle (PX4's ports): it sends to a default address until someone
speaks to it, then answers whoever spoke last. Non-blocking: the core drains it between ticks."""

from __future__ import annotations

import socket

from flightmath.hil import new_mavlink


class UdpLink:
    def __init__(self, name: str, local_port: int, remote: tuple[str, int], system_id: int, host: str = "127.0.0.1"):
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, local_port))
        except OSError as e:
            self.sock.close()
            raise OSError(f"{name} link: cannot bind UDP {host}:{local_port} ({e.strerror})") from None
        self.sock.setblocking(False)
        self.local_port = local_port
        self.remote = remote
        self.mav = new_mavlink(system_id, 1)
        self.received = 0
        self.bad_frames = 0

    def receive(self) -> list:
        """Every message waiting now (each datagram parsed on its own; bad frames counted, not raised)."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except BlockingIOError:
                return out
            except OSError:  # e.g. ICMP port unreachable from an earlier send: nothing to read
                return out
            self.remote = addr  # answer whoever spoke to us
            for msg in self.mav.parse_buffer(data) or ():
                if msg.get_type() == "BAD_DATA":
                    self.bad_frames += 1
                else:
                    self.received += 1
                    out.append(msg)

    def send(self, msg) -> None:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        try:
            self.sock.sendto(data, self.remote)
        except OSError:  # nobody listening yet: UDP telemetry is fire-and-forget
            pass

    def close(self) -> None:
        self.sock.close()
