"""`flightstack up`: the simulator, the flight core and the ground station as child processes, stopped together.

Children run in their own session, so a Ctrl-C reaches only the launcher, which then stops them in
order (ground station and cores, then simulators). Each child also asks the kernel for SIGTERM when its parent dies
(PR_SET_PDEATHSIG), so even a launcher killed with SIGKILL leaves no orphan behind. When one child exits
on its own, the launcher reports it and stops the other.

Exit codes: 0 after SIGINT, SIGTERM or SIGHUP (a closed terminal), or when every simulator has finished its
`--duration`; 1 when a simulator or a core died on its own; 2 for bad arguments or taken ports. A stop takes at most
STOP_BUDGET_S: each child is gone within its own deadline (flightproto.process.EXIT_DEADLINE_S), and whatever is
still there when the budget is spent is killed. `up` itself does not die with its own parent (a shell that `nohup`
or `setsid` left): it is the top of its tree.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

from flightproto.ports import MAX_INSTANCE, instance_error, mavlink_links, port_free, sim_port, sysid, vehicle_ports
from flightproto.process import die_with_parent
from flightproto.px4_env import apply_px4_env

PLACEMENTS = ("auto", "same", "split", "split-spin", "none")
STOP_BUDGET_S = 1.8  # a whole stop: the children's own deadlines are shorter; what is left then is killed
FIRST_GROUP_S = 1.0  # the simulators are stopped once the cores have gone, or after this at the latest


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen | None = None
    env: dict[str, str] | None = None  # its own environment (the gcs's holds the page's token), else up's


def add_parser(sub) -> None:
    p = sub.add_parser("up", help="start the simulator and the flight core together (the main job)",
                       description="Start sitl and core as child processes in lockstep; Ctrl-C stops both.")
    p.add_argument("--speed", type=float, default=None,
                   help="0 = as fast as possible, 1 = real time (default $PX4_SIM_SPEED_FACTOR, else 1)")
    p.add_argument("--instance", type=int, default=None,
                   help="instance I (sysid 1 + I); a fleet's first (default $PX4_INSTANCE, else 0)")
    p.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                   help="the (first) vehicle's home (default $PX4_HOME_LAT, $PX4_HOME_LON, $PX4_HOME_ALT, else PX4's)")
    p.add_argument("--vehicles", type=int, default=1, metavar="N",
                   help="a fleet: N simulators and N cores, instances I … I + N − 1, homes 5 m apart eastwards")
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
    p.add_argument("--tlog-max-mb", type=float, default=512.0, metavar="MB", help="each core's .tlog cap (MiB)")
    p.add_argument("--mavlink-host", default="127.0.0.1",
                   help="address each core's MAVLink links bind to (0.0.0.0: any; a container with -p)")
    p.add_argument("--mavlink-remote", default="127.0.0.1",
                   help="where each core's GCS and API links send first (host.docker.internal from a container)")
    p.add_argument("--gcs-host", default="127.0.0.1", help="address the ground station's page binds to")
    p.add_argument("--gcs-port", type=int, default=8080, help="the ground station's TCP port")
    p.add_argument("--no-gcs", action="store_true", help="start no ground station (the vehicle still publishes)")
    p.add_argument("--no-telemetry", action="store_true", help="the core publishes no zenoh telemetry")
    from flightproto.ros2_keys import distro_arg

    p.add_argument("--ros2", type=distro_arg, default=None, metavar="DISTRO",
                   help="each core also publishes ROS 2 messages for rmw_zenoh: humble or jazzy (docs/ros2.md)")
    from flightproto.process import add_zenoh_options

    add_zenoh_options(p)
    p.set_defaults(handler=run_up)


def resolve_placement(placement: str, speed: float, vehicles: int = 1) -> str:
    if placement != "auto":
        return placement
    if vehicles > 1:  # many processes on few CPUs: let the scheduler spread them
        return "none"
    return "split-spin" if speed == 0 and len(os.sched_getaffinity(0)) > 1 else "same"


def _cpus(placement: str) -> tuple[int | None, int | None]:
    cpus = sorted(os.sched_getaffinity(0))
    if placement == "none" or not cpus:
        return None, None
    if placement in ("split", "split-spin") and len(cpus) > 1:
        return cpus[0], cpus[1]
    return cpus[0], cpus[0]


HOME_SPACING_M = 5.0  # a fleet's homes lie on a line eastwards, this far apart


def fleet(args) -> list[int]:
    return list(range(args.instance, args.instance + args.vehicles))


def home_of(k: int, home=None) -> str:
    """Vehicle k of a fleet: the first one's home (`home`, a flightmath.geo.Home; default PX4's) moved
    k × HOME_SPACING_M east (LAT,LON,ALT)."""
    from flightmath.geo import DEFAULT_HOME, ned_to_geodetic

    lat, lon, alt = ned_to_geodetic(home or DEFAULT_HOME, 0.0, k * HOME_SPACING_M, 0.0)
    return f"{lat:.8f},{lon:.8f},{alt:.3f}"


def base_home(args):
    """The first vehicle's home: --home (or PX4_HOME_*, once apply_px4_env has run), else PX4's default."""
    from flightproto.process import parse_home

    return parse_home(args.home)[0]


def build_children(args) -> list[Child]:
    py = [sys.executable, "-m", "flightstack.cli"]
    placement = resolve_placement(args.placement, args.speed, args.vehicles)
    zenoh = zenoh_args(args)
    home = base_home(args)
    children = []
    for k, instance in enumerate(fleet(args)):
        sim_cpu, core_cpu = _cpus(placement)
        sitl = py + ["sitl", "--instance", str(instance), "--speed", str(args.speed), "--config", args.config,
                     "--disturbance", args.disturbance, "--seed", str(args.seed + k), "--home", home_of(k, home)]
        if args.duration is not None:
            sitl += ["--duration", str(args.duration)]
        if args.log:
            sitl += ["--log", _per_vehicle(args.log, k, args.vehicles)]
        core = py + ["core", "--instance", str(instance), "--controller", args.controller, "--config", args.config,
                     "--home", home_of(k, home)]
        if args.hover is not None:
            core += ["--hover", str(args.hover)]
        if args.stats:
            core += ["--stats", _per_vehicle(args.stats, k, args.vehicles)]
        if args.params:
            core += ["--params", _per_vehicle(str(args.params), k, args.vehicles)]
        if args.log_dir:
            core += ["--log-dir", _per_vehicle(str(args.log_dir), k, args.vehicles)]
        core += ["--tlog-max-mb", str(args.tlog_max_mb), "--mavlink-host", args.mavlink_host,
                 "--mavlink-remote", args.mavlink_remote]
        if args.no_telemetry:
            core.append("--no-telemetry")
        if args.ros2:
            core += ["--ros2", args.ros2]
        if sim_cpu is not None:
            sitl += ["--cpu", str(sim_cpu)]
            core += ["--cpu", str(core_cpu)]
        if placement == "split-spin":
            sitl.append("--busy-poll")
            core.append("--busy-poll")
        suffix = "" if args.vehicles == 1 else f"-{instance}"
        children += [Child(f"sitl{suffix}", sitl), Child(f"core{suffix}", core + zenoh)]
    if not args.no_gcs:
        children.append(Child("gcs", py + ["gcs", "--host", args.gcs_host, "--port", str(args.gcs_port),
                                           "--select", str(boot_sysid(args, 0, args.instance))] + zenoh))
    return children


def boot_sysid(args, k: int, instance: int) -> int:
    """The sysid vehicle k's core boots with: MAV_SYS_ID in its parameter file (docs/mavlink.md, "Identity and
    standard parameters"), else 1 + instance; a file it cannot read is the core's to report."""
    import json
    from pathlib import Path

    from flightproto.paths import data_dir

    path = Path(_per_vehicle(str(args.params), k, args.vehicles)) if args.params else data_dir(instance) / "params.json"
    try:
        value = json.loads(path.read_text())["values"].get("MAV_SYS_ID")
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return sysid(instance)
    return value if isinstance(value, int) and 1 <= value <= 255 else sysid(instance)


def _per_vehicle(path: str, k: int, n: int) -> str:
    """One file (or directory) per vehicle of a fleet: NAME-k.EXT; a single vehicle keeps the name."""
    if n == 1:
        return str(path)
    from pathlib import Path

    p = Path(path)
    return str(p.with_name(f"{p.stem}-{k}{p.suffix}"))


def zenoh_args(args) -> list[str]:
    out = [f"--zenoh-connect={e}" for e in args.zenoh_connect] + [f"--zenoh-listen={e}" for e in args.zenoh_listen]
    out += ["--zenoh-mode", args.zenoh_mode]
    return out + (["--zenoh-config", args.zenoh_config] if args.zenoh_config else [])


class Launcher:
    def __init__(self, children: list[Child], out=None):
        self.children = children
        self.out = out or sys.stdout
        self.stopping = False

    def say(self, text: str) -> None:
        print(f"up: {text}", file=self.out, flush=True)

    def start(self) -> None:
        me = os.getpid()
        for c in self.children:
            c.proc = subprocess.Popen(c.argv, start_new_session=True, preexec_fn=lambda: die_with_parent(me), env=c.env)

    def watch(self) -> int:
        """Until a child exits or a stop is asked for → exit code."""
        finished: set[str] = set()
        sims = {c.name for c in self.children if c.name.startswith("sitl")}
        while not self.stopping:
            for c in self.children:
                code = c.proc.poll()
                if code is not None:
                    if c.name.startswith("sitl") and code == 0:  # its --duration is over
                        finished.add(c.name)
                        if finished == sims:  # every simulator of the fleet: the run is over
                            self.say("the simulator finished its run; stopping the rest")
                            self.stop_all()
                            return 0
                        continue
                    if c.name == "gcs":  # the page is not the flight: say so, and keep the vehicles flying
                        self.say(f"the ground station (pid {c.proc.pid}) exited with code {code}; the vehicles "
                                 f"fly on (start it again with `flightstack gcs`)")
                        self.children.remove(c)
                        break
                    self.say(f"{c.name} (pid {c.proc.pid}) exited with code {code}; stopping the rest")
                    self.stop_all()
                    return 1
            time.sleep(0.1)
        self.stop_all()
        return 0

    def stop_all(self) -> None:
        """Ground station and cores first, all at once, then the simulators once the cores have gone (a simulator
        should see its core leave, not stop under it), all within STOP_BUDGET_S; whatever is left then is killed."""
        start = time.monotonic()
        live = [c for c in self.children if c.proc is not None and c.proc.poll() is None]
        first = [c for c in live if not c.name.startswith("sitl")]
        for c in first:
            c.proc.terminate()
        _wait_all([c for c in first if c.name != "gcs"], start + FIRST_GROUP_S)  # the page need not be waited for
        for c in live:
            if c not in first:
                c.proc.terminate()
        _wait_all(live, start + STOP_BUDGET_S)
        for c in live:
            if c.proc.poll() is None:
                self.say(f"{c.name} did not stop in {STOP_BUDGET_S:g} s; killing it")
                c.proc.kill()
                c.proc.wait()


def _wait_all(children: list[Child], until: float) -> None:
    """Until each of them has exited (and is reaped), or `until` (monotonic) has come."""
    for c in children:
        try:
            c.proc.wait(max(0.0, until - time.monotonic()))
        except subprocess.TimeoutExpired:
            return


def check_up_args(args) -> str | None:
    """The children's own checks (sitl/main.py's and flightcore/main.py's, each once), made before anything
    starts (no half-started pair), then the fleet's and the ports'."""
    import argparse

    import flightcore.main
    import sitl.main
    from flightproto.process import parse_home

    err = apply_px4_env(args, os.environ, speed=True, home=True, instance=True) or parse_home(args.home)[1]
    if err:
        return err
    if instance_error(args.instance):
        return instance_error(args.instance)
    if not 1 <= args.vehicles <= MAX_INSTANCE + 1 - args.instance:
        return (f"--vehicles must be in 1 … {MAX_INSTANCE + 1 - args.instance} from instance {args.instance}, "
                f"got {args.vehicles}")
    if args.vehicles > 1 and args.placement in ("same", "split", "split-spin"):
        return f"--placement {args.placement} pins one vehicle's pair; a fleet runs with --placement none (or auto)"
    child = argparse.Namespace(**vars(args), cpu=None)  # the CPUs are the launcher's to choose
    err = sitl.main.check_args(child) or flightcore.main.check_args(child)
    if err:
        return err
    taken = taken_ports(fleet(args))
    if taken:
        return (f"ports taken, so another vehicle (or program) uses these instances: {', '.join(taken)}; "
                f"choose another --instance")
    if not args.no_gcs and not port_free("tcp", args.gcs_port, args.gcs_host):
        return (f"the ground station's port {args.gcs_host}:{args.gcs_port} is taken (another ground station?); "
                f"choose --gcs-port or --no-gcs")
    return None


def taken_ports(instances) -> list[str]:
    """The ports of these instances that something already holds: the simulator's TCP port and the links'
    UDP ports (a second `up` on the same instance, or anything else)."""
    return [f"{what} {port} (instance {i})" for i in instances for what, port in vehicle_ports(i)
            if not port_free(what, port)]


def run_up(args) -> int:
    err = check_up_args(args)
    if err:
        print(f"flightstack up: error: {err}", file=sys.stderr)
        return 2
    children = build_children(args)
    launcher = Launcher(children)

    def on_signal(signum, frame):
        launcher.stopping = True

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, on_signal)
    if not args.no_gcs:  # the page's token reaches the gcs in its environment, never on a command line (ps shows it)
        from gcs.access import TOKEN_ENV, TokenError, page_token

        try:
            gcs_token = page_token()
        except TokenError as e:
            print(f"flightstack up: error: {e}", file=sys.stderr)
            return 2
        for c in children:  # only the gcs gets it: the simulators and cores have no use for it
            env = {k: v for k, v in os.environ.items() if k != TOKEN_ENV}
            c.env = {**env, TOKEN_ENV: gcs_token} if c.name == "gcs" else env
    launcher.start()
    placement = resolve_placement(args.placement, args.speed, args.vehicles)
    sim_cpu, core_cpu = _cpus(placement)
    by_name = {c.name: c for c in children}
    home = base_home(args)
    for k, instance in enumerate(fleet(args)):
        suffix = "" if args.vehicles == 1 else f"-{instance}"
        sim, core = by_name[f"sitl{suffix}"], by_name[f"core{suffix}"]
        launcher.say(f"sitl{suffix}  pid {sim.proc.pid}: simulator instance {instance} on tcp 127.0.0.1:"
                     f"{sim_port(instance)}, speed {args.speed:g}, config {args.config}, home {home_of(k, home)}"
                     + (f", cpu {sim_cpu}" if sim_cpu is not None else ""))
        gcs_link, api_link, _ = mavlink_links(instance)
        launcher.say(f"core{suffix}  pid {core.proc.pid}: flight core sysid {boot_sysid(args, k, instance)}, "
                     f"controller {args.controller}"
                     + (f", hover at {args.hover:g} m" if args.hover is not None else ", disarmed")
                     + f"; MAVLink udp {gcs_link.local} → {gcs_link.remote}, {api_link.local} → {api_link.remote}"
                     + (f", cpu {core_cpu}" if core_cpu is not None else ""))
    if not args.no_gcs:
        from gcs.access import PageAccess

        page = PageAccess(args.gcs_host, args.gcs_port, gcs_token)
        launcher.say(f"gcs   pid {by_name['gcs'].proc.pid}: ground station on {page.url}"
                     + (" (beyond loopback: whoever holds this link can command the vehicles)" if page.exposed else ""))
    launcher.say(f"placement {placement}; Ctrl-C stops them all")
    return launcher.watch()
