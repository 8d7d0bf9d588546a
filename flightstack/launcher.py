"""`flightstack up`: the simulator, the flight core and the ground station as child processes, stopped together.

Children run in their own session, so a Ctrl-C reaches only the launcher, which then stops them in
order (ground station, core, then simulator). Each child also asks the kernel for SIGTERM when its parent dies
(PR_SET_PDEATHSIG), so even a launcher killed with SIGKILL leaves no orphan behind. When one child exits
on its own, the launcher reports it and stops the other.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

from flightmath.hil import sim_port

PLACEMENTS = ("auto", "same", "split", "split-spin", "none")
STOP_GRACE_S = 3.0


def _die_with_parent() -> None:  # runs in the child between fork and exec
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen | None = None


def add_parser(sub) -> None:
    p = sub.add_parser("up", help="start the simulator and the flight core together (the main job)",
                       description="Start sitl and core as child processes in lockstep; Ctrl-C stops both.")
    p.add_argument("--speed", type=float, default=1.0, help="0 = as fast as possible, 1 = real time")
    p.add_argument("--instance", type=int, default=0)
    p.add_argument("--hover", type=float, default=None, metavar="ALT", help="arm, take off and hold ALT metres")
    p.add_argument("--controller", default="ntsmc")
    p.add_argument("--config", default="realistic")
    p.add_argument("--disturbance", default="none")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--placement", default="auto", choices=PLACEMENTS,
                   help="CPU placement: same (both on one CPU), split (a CPU each), split-spin (a CPU each, "
                   "busy-polling: fastest, but takes both CPUs whole), none (the scheduler decides), or auto "
                   "(default: split-spin at --speed 0 when there are two CPUs, same otherwise)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many simulated seconds")
    p.add_argument("--log", default=None, help="the simulator's ground-truth state log")
    p.add_argument("--stats", default=None, help="the core's tick-timing statistics (JSON), written at exit")
    p.add_argument("--params", default=None, help="the core's parameter file (default: one per instance)")
    p.add_argument("--log-dir", default=None, help="where the core writes each run's GCS-link .tlog")
    p.add_argument("--gcs-host", default="127.0.0.1", help="address the ground station's page binds to")
    p.add_argument("--gcs-port", type=int, default=8080, help="the ground station's TCP port")
    p.add_argument("--no-gcs", action="store_true", help="start no ground station (the vehicle still publishes)")
    p.add_argument("--no-telemetry", action="store_true", help="the core publishes no zenoh telemetry")
    from flightstack.processes import add_zenoh_options

    add_zenoh_options(p)
    p.set_defaults(handler=run_up)


def resolve_placement(placement: str, speed: float) -> str:
    if placement != "auto":
        return placement
    return "split-spin" if speed == 0 and len(os.sched_getaffinity(0)) > 1 else "same"


def _cpus(placement: str) -> tuple[int | None, int | None]:
    cpus = sorted(os.sched_getaffinity(0))
    if placement == "none" or not cpus:
        return None, None
    if placement in ("split", "split-spin") and len(cpus) > 1:
        return cpus[0], cpus[1]
    return cpus[0], cpus[0]


def build_children(args) -> list[Child]:
    py = [sys.executable, "-m", "flightstack.cli"]
    placement = resolve_placement(args.placement, args.speed)
    sim_cpu, core_cpu = _cpus(placement)
    sitl = py + ["sitl", "--instance", str(args.instance), "--speed", str(args.speed), "--config", args.config,
                 "--disturbance", args.disturbance, "--seed", str(args.seed)]
    if args.duration is not None:
        sitl += ["--duration", str(args.duration)]
    if args.log:
        sitl += ["--log", args.log]
    core = py + ["core", "--instance", str(args.instance), "--controller", args.controller, "--config", args.config]
    if args.hover is not None:
        core += ["--hover", str(args.hover)]
    if args.stats:
        core += ["--stats", args.stats]
    if args.params:
        core += ["--params", str(args.params)]
    if args.log_dir:
        core += ["--log-dir", str(args.log_dir)]
    if args.no_telemetry:
        core.append("--no-telemetry")
    if sim_cpu is not None:
        sitl += ["--cpu", str(sim_cpu)]
        core += ["--cpu", str(core_cpu)]
    if placement == "split-spin":
        sitl.append("--busy-poll")
        core.append("--busy-poll")
    zenoh = zenoh_args(args)
    children = [Child("sitl", sitl), Child("core", core + zenoh)]
    if not args.no_gcs:
        children.append(Child("gcs", py + ["gcs", "--host", args.gcs_host, "--port", str(args.gcs_port),
                                           "--select", str(1 + args.instance)] + zenoh))
    return children


def zenoh_args(args) -> list[str]:
    out = [f"--zenoh-connect={e}" for e in args.zenoh_connect] + [f"--zenoh-listen={e}" for e in args.zenoh_listen]
    return out + ["--zenoh-mode", args.zenoh_mode]


class Launcher:
    def __init__(self, children: list[Child], out=None):
        self.children = children
        self.out = out or sys.stdout
        self.stopping = False

    def say(self, text: str) -> None:
        print(f"up: {text}", file=self.out, flush=True)

    def start(self) -> None:
        for c in self.children:
            c.proc = subprocess.Popen(c.argv, start_new_session=True, preexec_fn=_die_with_parent)

    def watch(self) -> int:
        """Until a child exits or a stop is asked for → exit code."""
        while not self.stopping:
            for c in self.children:
                code = c.proc.poll()
                if code is not None:
                    if c.name == "sitl" and code == 0:
                        self.say("the simulator finished its run; stopping the core")
                        self.stop_all()
                        return 0
                    self.say(f"{c.name} (pid {c.proc.pid}) exited with code {code}; stopping the rest")
                    self.stop_all()
                    return 1
            time.sleep(0.1)
        self.stop_all()
        return 0

    def stop_all(self) -> None:
        for c in reversed(self.children):  # core first: the simulator must not see a core vanish mid-tick
            p = c.proc
            if p is None or p.poll() is not None:
                continue
            p.terminate()
            try:
                p.wait(STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                self.say(f"{c.name} did not stop in {STOP_GRACE_S:.0f} s; killing it")
                p.kill()
                p.wait()


def check_up_args(args) -> str | None:
    """The children's own checks, made before anything starts (no half-started pair)."""
    import math

    from flightcore.controllers import CONTROLLER_NAMES
    from sitl.config import CONFIG_NAMES
    from sitl.disturbances import NAMED_PROFILES

    if not 0 <= args.instance <= 255:
        return f"--instance must be in 0 … 255, got {args.instance}"
    if not (math.isfinite(args.speed) and args.speed >= 0):
        return f"--speed must be ≥ 0 (0 = as fast as possible), got {args.speed}"
    if args.controller not in CONTROLLER_NAMES:
        return f"unknown controller {args.controller!r}; choose one of {', '.join(CONTROLLER_NAMES)}"
    if args.config not in CONFIG_NAMES:
        return f"unknown config {args.config!r}; choose one of {', '.join(CONFIG_NAMES)}"
    if args.disturbance not in NAMED_PROFILES:
        return f"unknown disturbance {args.disturbance!r}; choose one of {', '.join(NAMED_PROFILES)}"
    if args.hover is not None and not (math.isfinite(args.hover) and 0 < args.hover <= 500):
        return f"--hover altitude must be in (0, 500] m, got {args.hover}"
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        return f"--duration must be > 0 s, got {args.duration}"
    from flightstack.processes import check_zenoh

    err = check_zenoh(args)
    if err:
        return err
    if not args.no_gcs and not tcp_port_free(args.gcs_host, args.gcs_port):
        return (f"the ground station's port {args.gcs_host}:{args.gcs_port} is taken (another ground station?); "
                f"choose --gcs-port or --no-gcs")
    return None


def tcp_port_free(host: str, port: int) -> bool:
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((host, port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def run_up(args) -> int:
    err = check_up_args(args)
    if err:
        print(f"flightstack up: error: {err}", file=sys.stderr)
        return 2
    children = build_children(args)
    launcher = Launcher(children)

    def on_signal(signum, frame):
        launcher.stopping = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    launcher.start()
    placement = resolve_placement(args.placement, args.speed)
    sim_cpu, core_cpu = _cpus(placement)
    launcher.say(f"sitl  pid {children[0].proc.pid}: simulator instance {args.instance} on tcp 127.0.0.1:"
                 f"{sim_port(args.instance)}, speed {args.speed:g}, config {args.config}"
                 + (f", cpu {sim_cpu}" if sim_cpu is not None else ""))
    launcher.say(f"core  pid {children[1].proc.pid}: flight core, controller {args.controller}"
                 + (f", hover at {args.hover:g} m" if args.hover is not None else ", disarmed")
                 + (f", cpu {core_cpu}" if core_cpu is not None else ""))
    if not args.no_gcs:
        launcher.say(f"gcs   pid {children[2].proc.pid}: ground station on http://{args.gcs_host}:{args.gcs_port}")
    launcher.say(f"placement {placement}; Ctrl-C stops {'all three' if not args.no_gcs else 'both'}")
    return launcher.watch()
