"""Floods against a real vehicle: the real-time factor, the core's overruns and the hover error each leaves at
--speed 1, for this code and for a checkout of the code before issue 11, side by side.

    python bench/bench_flood.py [--seconds 10] [--instance 240] [--before /tmp/before | --no-before] [--strace]

One `flightstack up --no-gcs --speed 1 --hover 2` per code version (PYTHONPATH points at it; `--before DIR` is
made with `git worktree add DIR 06dddae` when missing). Once it hovers, each flood runs for `--seconds` of wall
clock from a process of its own pinned to the CPU the vehicle does not use (placement same puts both of the
vehicle's processes on the first):

    none                 nothing
    fuzz                 20 000 frames/s of tests/fuzzframes.py (noise, mutated, cut, and every message of the
                         dialect with random fields and a right CRC, half addressed to the vehicle), half to the GCS
                         link and half to the onboard link
    param_request_list   3 000 PARAM_REQUEST_LIST/s to the GCS link
    param_set            2 000 valid PARAM_SET/s to the GCS link (MPC_XY_CRUISE, two values in turn)
    packed               100 datagrams/s of 8000 bytes (PX4's receive buffer), each packed with ≈ 230 such
                         PARAM_SETs (≈ 23 000 frames/s), to the GCS link

The vehicle is watched from a pymavlink client on the API link (never flooded): the real-time factor is its
ATTITUDE.time_boot_ms (simulated time) against the client's wall clock over the flood; the hover error is the
largest distance of LOCAL_POSITION_NED from the hover point (0, 0, −2 m NED) in it; the overruns are the core's
status lines' count (every 5 s) from the last line before the flood to the first line after it. "achieved" is
what the flooder managed to send; "answers/s" the PARAM_VALUEs that came back to it. `--strace` then counts the
core's fsyncs per thread under the PARAM_SET flood (strace slows every syscall: no figures are taken then).

Target (issue 11): real-time factor ≥ 0.9 at --speed 1 under 20 000 fuzzed frames/s and 3 000
PARAM_REQUEST_LIST/s. The machine's load (uptime) is printed with the table: read the figures of one run together.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import random
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from fuzzframes import fuzz_frames  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as M  # noqa: E402

from flightproto.ports import api_port, gcs_port, onboard_port, port_free, sysid, vehicle_ports  # noqa: E402

BEFORE_COMMIT = "06dddae"  # the last commit before issue 11
HOVER_M = 2.0
FLOODS = (("none", 0), ("fuzz", 20000), ("param_request_list", 3000), ("param_set", 2000), ("packed", 100))
PARAM_VALUE_ID = M.MAVLINK_MSG_ID_PARAM_VALUE
STATUS = re.compile(r"core: t = .*?\(([\d.]+)× real time\)(?:.*?link (\d+) µs/tick)?.*?overruns (\d+)")


# --- the flooder: a process of its own, on the other CPU -----------------------------------------------------------

def flood_frames(kind: str, instance: int) -> tuple[list[bytes], list[tuple[str, int]]]:
    """The frames of a flood and where they go, in turn."""
    mav = M.MAVLink(None, srcSystem=250, srcComponent=190)
    target = sysid(instance)
    gcs = ("127.0.0.1", gcs_port(instance))
    if kind == "fuzz":
        good = [mav.command_long_encode(target, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
                mav.param_request_read_encode(target, 1, b"MPC_XY_CRUISE", -1).pack(mav),
                mav.mission_request_int_encode(target, 1, 2).pack(mav)]
        frames = fuzz_frames(random.Random(11), good, [200, 250, 251], 20000, target)
        return frames, [gcs, ("127.0.0.1", onboard_port(instance))]
    if kind == "param_request_list":
        frames = []
        for i in range(256):  # numbered as a client would
            mav.seq = i
            frames.append(mav.param_request_list_encode(target, 1).pack(mav))
        return frames, [gcs]
    if kind == "param_set":
        frames = []
        for i in range(256):
            mav.seq = i
            frames.append(mav.param_set_encode(target, 1, b"MPC_XY_CRUISE", 5.0 + 0.5 * (i % 2),
                                               M.MAV_PARAM_TYPE_REAL32).pack(mav))
        return frames, [gcs]
    if kind == "packed":
        one = mav.param_set_encode(target, 1, b"MPC_XY_CRUISE", 5.0, M.MAV_PARAM_TYPE_REAL32).pack(mav)
        frames = []
        for d in range(8):
            datagram = b""
            for i in range(8000 // len(one)):
                mav.seq = (d * 256 + i) % 256
                datagram += mav.param_set_encode(target, 1, b"MPC_XY_CRUISE", 5.0 + 0.5 * (i % 2),
                                                 M.MAV_PARAM_TYPE_REAL32).pack(mav)
            frames.append(datagram)
        return frames, [gcs]
    raise ValueError(kind)


def flooder(kind: str, instance: int, rate: float, seconds: float, cpu: int | None, ready, results) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    frames, targets = flood_frames(kind, instance) if rate else ([], [])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    ready.set()
    sent = refused = answers = 0
    start = time.perf_counter()
    while (now := time.perf_counter() - start) < seconds:
        due = int(now * rate)
        while sent + refused < due:
            k = sent + refused
            try:
                sock.sendto(frames[k % len(frames)], targets[k % len(targets)])
                sent += 1
            except OSError:  # ENOBUFS / ECONNREFUSED: counted, the flood goes on
                refused += 1
        while True:  # what came back: PARAM_VALUEs counted by their MAVLink 2 message id
            try:
                data = sock.recv(65536)
            except OSError:
                break
            if len(data) > 9 and data[0] == 0xFD and data[7] | data[8] << 8 | data[9] << 16 == PARAM_VALUE_ID:
                answers += 1
        time.sleep(0.0005)
    results.put((sent, time.perf_counter() - start, answers))


# --- the vehicle ---------------------------------------------------------------------------------------------------

class Vehicle:
    """`flightstack up` of one code version, its output read line by line, and a client on its API link."""

    def __init__(self, code: Path, instance: int, work: Path, telemetry: bool):
        self.instance = instance
        env = {**os.environ, "PYTHONPATH": str(code), "XDG_DATA_HOME": str(work)}
        argv = [sys.executable, "-m", "flightstack.cli", "up", "--no-gcs", "--speed", "1", "--hover", str(HOVER_M),
                "--instance", str(instance), "--params", str(work / "params.json"), "--log-dir", str(work / "logs"),
                *(() if telemetry else ("--no-telemetry",))]
        self.proc = subprocess.Popen(argv, cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines: list[tuple[float, str]] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()
        self.client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{api_port(instance)}", source_system=255,
                                                 source_component=190, dialect="common")
        self._heartbeat_due = 0.0

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._lock:
                self.lines.append((time.monotonic(), line.rstrip("\n")))

    def text(self) -> str:
        with self._lock:
            return "\n".join(line for _, line in self.lines)

    def pid_of(self, name: str) -> int | None:
        m = re.search(rf"up: {name}\s+pid (\d+)", self.text())
        return int(m[1]) if m else None

    def status(self) -> list[tuple[float, float, int | None, int]]:
        """(wall, real-time factor, link µs/tick or None, overruns) of each status line so far."""
        with self._lock:
            lines = list(self.lines)
        out = []
        for wall, line in lines:
            m = STATUS.search(line)
            if m:
                out.append((wall, float(m[1]), int(m[2]) if m[2] else None, int(m[3])))
        return out

    def keep_talking(self) -> None:
        """A GCS heartbeat every 0.5 s: the client stays a peer of the API link (and the data link alive)."""
        now = time.monotonic()
        if now >= self._heartbeat_due:
            self._heartbeat_due = now + 0.5
            self.client.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def watch(self, seconds: float) -> tuple[list, list]:
        """For `seconds` of wall clock: (wall, time_boot_ms) of each ATTITUDE and (x, y, z) of each
        LOCAL_POSITION_NED from this vehicle."""
        times, positions = [], []
        end = time.monotonic() + seconds
        me = sysid(self.instance)
        while (left := end - time.monotonic()) > 0:
            self.keep_talking()
            if self.proc.poll() is not None:
                raise RuntimeError(f"the vehicle stopped:\n{self.text()}")
            m = self.client.recv_match(type=["ATTITUDE", "LOCAL_POSITION_NED"], blocking=True,
                                       timeout=min(left, 0.2))
            if m is None or m.get_srcSystem() != me:
                continue
            if m.get_type() == "ATTITUDE":
                times.append((time.monotonic(), m.time_boot_ms))
            else:
                positions.append((m.x, m.y, m.z))
        return times, positions

    def wait_hover(self, timeout_s: float = 90.0) -> None:
        """Until it has held the hover point within 5 cm for 3 s."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            _, positions = self.watch(3.0)
            if positions and max(hover_error_m(p) for p in positions) < 0.05:
                return
        raise RuntimeError(f"no hover within {timeout_s:g} s:\n{self.text()}")

    def latest_status(self, timeout_s: float = 12.0):
        end = time.monotonic() + timeout_s
        while not self.status():
            if time.monotonic() > end:
                raise RuntimeError(f"no status line:\n{self.text()}")
            self.watch(0.5)
        return self.status()[-1]

    def next_status_after(self, wall: float, timeout_s: float = 12.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            later = [s for s in self.status() if s[0] > wall]
            if later:
                return later[0]
            self.watch(0.5)
        raise RuntimeError(f"no status line after the flood:\n{self.text()}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self.client.close()


def hover_error_m(p) -> float:
    x, y, z = p
    return math.sqrt(x * x + y * y + (z + HOVER_M) ** 2)


def rtf(times: list) -> float:
    """Simulated seconds per wall second over the samples (first to last)."""
    if len(times) < 2:
        return math.nan
    (w0, b0), (w1, b1) = times[0], times[-1]
    return (b1 - b0) * 1e-3 / (w1 - w0)


def run_floods(code: Path, instance: int, seconds: float, other_cpu: int | None, telemetry: bool,
               strace: bool) -> dict:
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench-flood-") as tmp:
        v = Vehicle(code, instance, Path(tmp), telemetry)
        try:
            v.wait_hover()
            for kind, rate in FLOODS:
                last = v.latest_status()  # the last line before the flood
                ready, queue = mp.Event(), mp.Queue()
                p = mp.Process(target=flooder, args=(kind, instance, rate, seconds, other_cpu, ready, queue))
                p.start()
                ready.wait(60)
                start = time.monotonic()
                times, positions = v.watch(seconds)
                end = time.monotonic()
                sent, elapsed, answers = queue.get(timeout=60)
                p.join(10)
                after = v.next_status_after(end)
                during = [s for s in v.status() if start < s[0] <= after[0]]
                links = [s[2] for s in during if s[2] is not None]
                results[kind] = {
                    "offered": rate, "achieved": sent / elapsed if elapsed else 0.0, "answers": answers / elapsed,
                    "rtf": rtf(times), "overruns": after[3] - last[3],
                    "hover_cm": 100 * max((hover_error_m(q) for q in positions), default=math.nan),
                    "link_us": max(links) if links else None, "window_s": end - start,
                }
            if strace:
                results["strace"] = fsyncs_per_thread(v, instance, other_cpu)
        finally:
            v.stop()
    return results


def fsyncs_per_thread(v: Vehicle, instance: int, other_cpu: int | None, seconds: float = 5.0) -> dict:
    """The core's fsync and fdatasync calls per thread under the PARAM_SET flood: {"loop": n, "other": n}."""
    pid = v.pid_of("core")
    if pid is None:
        return {"error": "no core pid"}
    out = Path(tempfile.mkstemp(prefix="strace-")[1])
    tracer = subprocess.Popen(["strace", "-f", "-qq", "-e", "trace=fsync,fdatasync", "-o", str(out), "-p", str(pid)],
                              stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    ready, queue = mp.Event(), mp.Queue()
    p = mp.Process(target=flooder, args=("param_set", instance, 2000, seconds, other_cpu, ready, queue))
    p.start()
    v.watch(seconds + 1.0)
    queue.get(timeout=60)
    p.join(10)
    tracer.send_signal(signal.SIGINT)
    tracer.wait(10)
    counts = {"loop": 0, "other": 0}
    for line in out.read_text().splitlines():
        m = re.match(r"(\d+)\s+f(?:data)?sync\(", line)
        if m:
            counts["loop" if int(m[1]) == pid else "other"] += 1
    out.unlink()
    return counts


# --- the table -----------------------------------------------------------------------------------------------------

def fmt(value, spec: str, missing: str = "—") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return missing
    return format(value, spec)


def table(runs: dict[str, dict]) -> str:
    names = list(runs)
    head = ["flood", "offered/s"]
    for label in ("achieved/s", "answers/s", "RTF", "overruns", "hover err cm", "link µs/tick"):
        head += [f"{label} {n}" for n in names]
    rows = [head]
    for kind, rate in FLOODS:
        row = [kind, f"{rate:,}"]
        for key, spec in (("achieved", ",.0f"), ("answers", ",.0f"), ("rtf", ".2f"), ("overruns", "d"),
                          ("hover_cm", ".1f"), ("link_us", "d")):
            row += [fmt(runs[n].get(kind, {}).get(key), spec) for n in names]
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def ensure_before(path: Path) -> None:
    if (path / "flightcore").is_dir():
        return
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(path), BEFORE_COMMIT], check=True,
                   stdout=subprocess.DEVNULL)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.partition("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="wall-clock seconds of each flood")
    ap.add_argument("--instance", type=int, default=240)
    ap.add_argument("--before", type=Path, default=Path("/tmp/before"),
                    help=f"a checkout of {BEFORE_COMMIT} (made with git worktree when missing)")
    ap.add_argument("--no-before", action="store_true", help="only this code")
    ap.add_argument("--telemetry", action="store_true", help="with zenoh telemetry (off: other users' pages)")
    ap.add_argument("--strace", action="store_true", help="count the core's fsyncs per thread under PARAM_SET")
    args = ap.parse_args()
    taken = [f"{proto} {port}" for proto, port in vehicle_ports(args.instance) if not port_free(proto, port)]
    if taken:
        print(f"bench_flood: instance {args.instance}'s ports are taken ({', '.join(taken)}); pick another "
              f"--instance", file=sys.stderr)
        return 2
    cpus = sorted(os.sched_getaffinity(0))
    other_cpu = cpus[1] if len(cpus) > 1 else None  # `up --placement same` takes the first
    if other_cpu is not None:
        os.sched_setaffinity(0, {other_cpu})  # this client too; the vehicle's processes pin themselves
    versions = {"after": REPO}
    if not args.no_before:
        ensure_before(args.before)
        versions["before"] = args.before
    print(f"load before: {os.popen('uptime').read().strip()}")
    runs = {}
    for name, code in versions.items():
        t0 = time.monotonic()
        runs[name] = run_floods(code, args.instance, args.seconds, other_cpu, args.telemetry,
                                args.strace and name == "after")
        print(f"{name} ({code}): {time.monotonic() - t0:.0f} s; load {os.popen('uptime').read().strip()}",
              flush=True)
    print()
    print(f"--speed 1, hover at {HOVER_M:g} m, {args.seconds:g} s per flood; RTF = simulated / wall seconds; overruns"
          f" = ticks whose loop-thread work passed 1 ms (before: compute only); link µs/tick = the busiest status"
          f" line's link work per tick (after only)")
    print(table(runs))
    if "strace" in runs.get("after", {}):
        s = runs["after"]["strace"]
        print(f"\nfsync under 2 000 PARAM_SET/s ({s}): on the loop thread {s.get('loop')}, on others {s.get('other')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
