"""The log download's rate and what it costs the vehicle: a 10 MB log fetched over LOG_REQUEST_DATA / LOG_DATA from a
vehicle hovering at --speed 1, against the same vehicle idle, side by side.

    python bench/bench_log_download.py [--mb 10] [--idle-s 10] [--instance 230]

One `flightstack up --no-gcs --speed 1 --hover 2` with a log directory holding a 10 MB .ulg (PX4's dated layout:
YYYY-MM-DD/HH_MM_SS.ulg; its bytes random: the protocol does not read them). Once it hovers, a pymavlink client on
the API link (14540 + I), on a CPU the vehicle does not use, is first silent for --idle-s seconds of wall clock,
then lists the logs and asks for the whole big one (one LOG_REQUEST_DATA, then one more for each gap, as MAVSDK and
QGroundControl fill them) until every byte has come and matches the file. The core's status lines (every 5 s) give
the overruns, the real-time factor and the link work per tick: each phase counts from the last line before it to
the first line after it, and the table gives overruns per minute, so the two phases compare whatever their lengths.
The machine's load (uptime) is printed with it: read the figures of one run together.
"""

from __future__ import annotations

import argparse
import os
import re
import select
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO)]

from pymavlink import mavutil  # noqa: E402

from flightproto.ports import api_client_port, port_free, sysid, vehicle_ports  # noqa: E402

STATUS = re.compile(r"core: t = +([\d.]+) s .*?\(([\d.]+)× real time\).*?link (\d+) µs/tick.*?overruns (\d+)")


class Vehicle:
    def __init__(self, instance: int, log_dir: Path, work: Path):
        env = {**os.environ, "PYTHONPATH": str(REPO), "XDG_DATA_HOME": str(work)}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "flightstack.cli", "up", "--no-gcs", "--speed", "1", "--hover", "2",
             "--instance", str(instance), "--log-dir", str(log_dir), "--params", str(work / "params.json")],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
        self.lines: list[tuple[float, str]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line.rstrip()))

    def status(self) -> list[tuple[float, float, float, int, int]]:
        """(wall, simulated s, real-time factor, overruns, link µs/tick since the line before) of each status
        line so far."""
        out = []
        for wall, line in list(self.lines):
            m = STATUS.search(line)
            if m:
                out.append((wall, float(m.group(1)), float(m.group(2)), int(m.group(4)), int(m.group(3))))
        return out

    def link_us(self, a, b) -> float:
        """The mean link work per tick between two status lines (each line's is over the 5 s before it)."""
        lines = [s for s in self.status() if a[0] < s[0] <= b[0]]
        return sum(s[4] for s in lines) / len(lines) if lines else float("nan")

    def wait(self, predicate, timeout_s: float, what: str):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            got = predicate()
            if got:
                return got
            time.sleep(0.1)
        raise SystemExit(f"{what} not within {timeout_s} s:\n" + "\n".join(line for _, line in self.lines[-30:]))

    def status_after(self, wall: float):
        return self.wait(lambda: next((s for s in self.status() if s[0] > wall), None), 15, "a status line")

    def stop(self) -> None:
        try:
            os.killpg(self.proc.pid, 15)
            self.proc.wait(5)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(self.proc.pid, 9)


LOG_DATA_ID = 120
LOG_DATA_LEN = 97  # ofs uint32, id uint16, count uint8, data[90]


def log_data_frames(sock):
    """(id, ofs, count, data) of each LOG_DATA datagram waiting, read raw (MAVLink 2 framing; a truncated payload
    padded again): pymavlink's parser would take a whole CPU at this rate and crowd the vehicle's. The CRC is not
    checked: every byte is compared with the file at the end."""
    while True:
        try:
            d = sock.recv(512, socket.MSG_DONTWAIT)
        except BlockingIOError:
            return
        if len(d) < 12 or d[0] != 0xFD or int.from_bytes(d[7:10], "little") != LOG_DATA_ID:
            continue
        payload = d[10:10 + d[1]].ljust(LOG_DATA_LEN, b"\0")
        ofs, log_id, count = struct.unpack_from("<IHB", payload)
        yield log_id, ofs, count, payload[7:7 + count]


def download(conn, target: int, log_id: int, size: int, timeout_s: float = 120.0) -> tuple[bytes, int, float]:
    """Every byte of log `log_id`: (the bytes, LOG_REQUEST_DATAs sent, seconds from the first request)."""
    got = bytearray(size)
    have = bytearray((size + 89) // 90)  # pieces received
    requests, t0 = 0, time.monotonic()
    end = t0 + timeout_s
    want = [(0, size)]
    sock = conn.port
    while want and time.monotonic() < end:
        ofs, count = want.pop(0)
        conn.mav.log_request_data_send(target, 1, log_id, ofs, count)
        requests += 1
        quiet_until, done = time.monotonic() + 0.5, False
        while not done and time.monotonic() < quiet_until:
            select.select([sock], [], [], 0.05)
            for i, o, n, data in log_data_frames(sock):
                if i != log_id:
                    continue
                quiet_until = time.monotonic() + 0.5
                if n:
                    got[o:o + n] = data
                    have[o // 90] = 1
                if o + n >= ofs + count or n < 90:
                    done = True
        if not want:  # the gaps left, each one request (as MAVSDK asks for missing bins)
            i = 0
            while i < len(have):
                if not have[i]:
                    j = i
                    while j < len(have) and not have[j]:
                        j += 1
                    want.append((i * 90, min(j * 90, size) - i * 90))
                    i = j
                else:
                    i += 1
    return bytes(got), requests, time.monotonic() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mb", type=float, default=10.0)
    ap.add_argument("--idle-s", type=float, default=10.0)
    ap.add_argument("--instance", type=int, default=230)
    args = ap.parse_args()
    taken = [p for p in vehicle_ports(args.instance) if not port_free(*p)]
    if taken:
        raise SystemExit(f"instance {args.instance}: ports taken {taken}")
    with tempfile.TemporaryDirectory(prefix="bench-logs-") as tmp:
        work = Path(tmp)
        log_dir = work / "logs"
        (log_dir / "2020-01-01").mkdir(parents=True)
        big = log_dir / "2020-01-01" / "00_00_00.ulg"
        data = os.urandom(int(args.mb * 1024 * 1024))
        big.write_bytes(data)
        v = Vehicle(args.instance, log_dir, work)
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) > 1:  # the client off the vehicle's CPU (placement same puts sitl and core on the first)
            os.sched_setaffinity(0, cpus[1:])
        try:
            conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api_client_port(args.instance)}",
                                              source_system=250, dialect="common")
            conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
            v.wait(lambda: conn.recv_match(type="HEARTBEAT", blocking=False), 30, "a heartbeat")
            v.wait(lambda: any("holding" in line for _, line in v.lines) or len(v.status()) >= 2, 60, "the hover")
            first = v.status_after(time.monotonic())  # idle: from this line …
            time.sleep(args.idle_s)
            idle_end = v.status_after(time.monotonic())  # … to this one
            target = sysid(args.instance)
            conn.mav.log_request_list_send(target, 1, 0, 0xFFFF)
            entries = {}
            while True:
                m = conn.recv_match(type="LOG_ENTRY", blocking=True, timeout=3)
                if m is None:
                    break
                entries[m.id] = m
                if m.id == m.last_log_num:
                    break
            log_id = next(i for i, e in entries.items() if e.size == len(data))
            before = v.status()[-1]
            got, requests, seconds = download(conn, target, log_id, len(data))
            after = v.status_after(time.monotonic())
            link_idle, link_down = v.link_us(first, idle_end), v.link_us(before, after)
            conn.mav.log_request_end_send(target, 1)
        finally:
            v.stop()
    load = os.getloadavg()
    ok = got == data

    def per_min(a, b):
        return (b[3] - a[3]) / (b[0] - a[0]) * 60

    def rtf(a, b):
        return (b[1] - a[1]) / (b[0] - a[0])

    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; --speed 1, hovering at 2 m; a {args.mb:g} MB log")
    print(f"{'':24s}{'idle':>14s}{'downloading':>14s}")
    print(f"{'wall seconds':24s}{idle_end[0] - first[0]:14.1f}{after[0] - before[0]:14.1f}")
    print(f"{'overruns':24s}{idle_end[3] - first[3]:14d}{after[3] - before[3]:14d}")
    print(f"{'overruns / minute':24s}{per_min(first, idle_end):14.1f}{per_min(before, after):14.1f}")
    print(f"{'real-time factor':24s}{rtf(first, idle_end):14.3f}{rtf(before, after):14.3f}")
    print(f"{'link work µs/tick':24s}{link_idle:14.0f}{link_down:14.0f}")
    print(f"{'download kB/s':24s}{'':>14s}{len(data) / 1000 / seconds:14.1f}")
    print(f"download: {len(data)} bytes in {seconds:.2f} s, {requests} LOG_REQUEST_DATA, "
          f"{'every byte right' if ok else 'BYTES DIFFER'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
