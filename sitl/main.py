"""`flightstack sitl`: the simulated quadrotor as a process, serving the lockstep link on TCP 4560 + I
(docs/architecture.md, "Processes").

The argument parser and the run function; flightstack/cli.py only dispatches here.

Exit codes: 0 after a stop signal (SIGTERM, SIGINT, SIGHUP) or the end of `--duration`; 1 after an error (its
traceback printed); 2 for bad arguments or a port that cannot be listened on. A stop signal ends the run at the
next tick's boundary; the process is gone within flightproto.process.EXIT_DEADLINE_S of it whatever happens.
"""

from __future__ import annotations

import gc
import math
import os
import sys
from pathlib import Path

from flightproto.ports import instance_error, sim_port
from flightproto.process import (
    EXIT_DEADLINE_S,
    Stop,
    arm_exit_deadline,
    choice_error,
    cpu_error,
    fail,
    first_error,
    install_stop_handlers,
    parse_home,
    pin_cpu,
    stop_requested,
)
from flightproto.px4_env import apply_px4_env
from sitl.model.config import CONFIG_NAMES
from sitl.model.disturbances import NAMED_PROFILES


def add_parser(sub) -> None:
    s = sub.add_parser("sitl", help="the simulated quadrotor, serving the lockstep link on TCP 4560 + instance",
                       description="Run the simulator: one 1 ms tick per answer from the flight core.")
    s.add_argument("--instance", type=int, default=None,
                   help="instance I: TCP port 4560 + I, sysid 1 + I (default $PX4_INSTANCE, else 0)")
    s.add_argument("--speed", type=float, default=None,
                   help="0 = as fast as possible, 1 = real time, N = N× real time "
                   "(default $PX4_SIM_SPEED_FACTOR, else 1)")
    s.add_argument("--config", default="realistic", help=f"one of {', '.join(CONFIG_NAMES)}")
    s.add_argument("--disturbance", default="none", help=f"one of {', '.join(NAMED_PROFILES)}: the start-up profile "
                   "(the core's SIM_DIST_PROF -1; wind and profiles change in flight with SIM_WIND_*, SIM_DIST_*)")
    s.add_argument("--seed", type=int, default=0, help="seed of sensor noise and gusts")
    s.add_argument("--home", default=None, help="LAT,LON,ALT of the home point (default $PX4_HOME_LAT, $PX4_HOME_LON, "
                   "$PX4_HOME_ALT, else PX4's: Zürich)")
    s.add_argument("--log", type=Path, default=None, help="write the ground-truth state log here")
    s.add_argument("--duration", type=float, default=None, help="stop after this many simulated seconds")
    s.add_argument("--stall-timeout", type=float, default=1.0, help="report a stall after this many seconds")
    s.add_argument("--cpu", type=int, default=None, help="pin the process to this CPU")
    s.add_argument("--busy-poll", action="store_true", help="spin on the socket instead of sleeping (a CPU each)")
    s.add_argument("--host", default="127.0.0.1", help="address the lockstep link listens on (0.0.0.0: any)")
    s.set_defaults(handler=run)


def check_args(args) -> str | None:
    speed_ok = math.isfinite(args.speed) and args.speed >= 0
    duration_ok = args.duration is None or (math.isfinite(args.duration) and args.duration > 0)
    return first_error(
        instance_error(args.instance), choice_error("config", args.config, CONFIG_NAMES), cpu_error(args.cpu),
        None if speed_ok else f"--speed must be ≥ 0 (0 = as fast as possible), got {args.speed}",
        choice_error("disturbance", args.disturbance, NAMED_PROFILES),
        None if duration_ok else f"--duration must be > 0 s, got {args.duration}",
    )


def run(args) -> int:
    from flightmath.airframe import Airframe
    from sitl.io.lockstep import LockstepServer, Shutdown
    from sitl.io.statelog import StateLog
    from sitl.model.config import plant_config
    from sitl.model.disturbances import named_profile
    from sitl.model.vehicle import SimVehicle

    # From here on a signal asks for a stop (before, its default action ends the process at once): the loop stops
    # at the next tick's boundary, nothing half stepped or half logged.
    running = {}
    install_stop_handlers(lambda name: running["server"].stop() if running else None, EXIT_DEADLINE_S, "sitl")
    err = apply_px4_env(args, os.environ, speed=True, home=True, instance=True) or check_args(args)
    home = None
    if err is None:
        home, err = parse_home(args.home)
    if err:
        return fail("sitl", err)
    pin_cpu(args.cpu)
    vehicle = SimVehicle(Airframe(), plant_config(args.config), named_profile(args.disturbance, args.seed),
                         seed=args.seed)
    log = StateLog(args.log) if args.log else None
    server = running["server"] = LockstepServer(vehicle, args.instance, args.speed, home, log, args.stall_timeout,
                                                args.duration, host=args.host, busy_poll=args.busy_poll)
    if stop_requested():  # it came while the vehicle was being built
        server.close()
        return 0
    try:
        server.listen()
    except OSError as e:
        return fail("sitl", str(e))
    print(f"sitl[{args.instance}]: listening on tcp {args.host}:{sim_port(args.instance)}, speed {args.speed:g}, "
          f"home {home.lat_deg:.7f},{home.lon_deg:.7f},{home.alt_m:.2f}", file=sys.stderr, flush=True)
    gc.freeze()  # start-up objects out of the collector's way: old-generation passes pause ≈ 1 ms
    try:
        return server.run()  # closes the server on the way out, however it leaves
    except (Stop, Shutdown):
        return 0
    except Exception:
        arm_exit_deadline("sitl", 1)  # the traceback is printed on the way out; nothing may hold the exit up
        raise
