"""Fleet scaling: `flightstack up --vehicles N --hover 2` (no ground station), on this machine's CPUs.

* `--speed 0`, N = 1, 2, 4, 8: each vehicle's real-time factor (simulated s per wall s, from its core's tick
  statistics) and the CPU it takes (CPU-seconds of all processes per vehicle per wall second);
* `--speed 1`, N = 1, 2, …: the largest N whose every vehicle holds real time (≥ 0.95×).

    python bench/bench_fleet.py [--seconds 10] [--instance 100] [--max-realtime 12]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def fly(n: int, speed: float, seconds: float, first: int, work: Path) -> tuple[list[float], float, float]:
    """→ (real-time factor of each vehicle, CPU-seconds per vehicle per wall second, wall seconds)."""
    stats = work / f"stats-{n}-{speed:g}.json"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flightstack.cli", "up", "--no-gcs", "--vehicles", str(n), "--instance",
                    str(first), "--speed", str(speed), "--hover", "2", "--duration", str(seconds), "--stats",
                    str(stats)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   timeout=seconds * 40 + 120)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    files = [stats] if n == 1 else [stats.with_name(f"{stats.stem}-{k}{stats.suffix}") for k in range(n)]
    rtfs = []
    for f in files:
        s = json.loads(f.read_text())
        rtfs.append(1000.0 / s["period_us"]["mean"])
    return rtfs, cpu / n / wall, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--instance", type=int, default=100)
    ap.add_argument("--max-realtime", type=int, default=12)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        print(f"--speed 0, {args.seconds:g} s simulated per vehicle:")
        for n in (1, 2, 4, 8):
            rtfs, cpu, wall = fly(n, 0.0, args.seconds, args.instance, work)
            print(f"  N = {n}: real-time factor per vehicle mean {np.mean(rtfs):5.2f}× (min {min(rtfs):5.2f}×), "
                  f"fleet {sum(rtfs):5.2f}×; CPU {cpu:4.2f} cores per vehicle; wall {wall:5.1f} s")
        print(f"--speed 1, {args.seconds:g} s: does every vehicle hold real time (≥ 0.95×)?")
        best = 0
        for n in range(1, args.max_realtime + 1):
            rtfs, cpu, _ = fly(n, 1.0, args.seconds, args.instance, work)
            ok = min(rtfs) >= 0.95
            print(f"  N = {n}: slowest vehicle {min(rtfs):4.2f}×, CPU {cpu:4.2f} cores per vehicle: "
                  f"{'holds' if ok else 'falls behind'}")
            if not ok:
                break
            best = n
        print(f"largest fleet in real time here: {best} vehicle(s)")


if __name__ == "__main__":
    main()
