"""`flightstack core`: the flight core as a process — the 1 kHz tick against the simulator on TCP 4560 + I,
its MAVLink links, its zenoh telemetry and its logs (docs/architecture.md, "Processes").

The argument parser and the run function; flightstack/cli.py only dispatches here.
"""

from __future__ import annotations

import gc
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

from flightcore.control.controllers import CONTROLLER_NAMES
from flightcore.control.controllers.presets import GAIN_SETS
from flightproto.ports import instance_error, mavlink_links, sysid
from flightproto.process import (
    EXIT_DEADLINE_S,
    add_zenoh_options,
    arm_exit_deadline,
    check_zenoh,
    choice_error,
    cpu_error,
    fail,
    first_error,
    install_stop_handlers,
    leave_now,
    parse_home,
    pin_cpu,
    stop_requested,
)
from flightproto.px4_env import apply_px4_env


def add_parser(sub) -> None:
    c = sub.add_parser("core", help="the flight core: the 1 kHz tick, connected to the simulator",
                       description="Run the flight core against a simulator on TCP 4560 + instance.")
    c.add_argument("--instance", type=int, default=None, help="instance I (default $PX4_INSTANCE, else 0)")
    c.add_argument("--controller", default="ntsmc", help=f"one of {', '.join(CONTROLLER_NAMES)}")
    c.add_argument("--config", default="realistic", help="gain set, and whether thrust can reverse (paper)")
    c.add_argument("--hover", type=float, default=None, metavar="ALT", help="arm, take off and hold ALT metres")
    c.add_argument("--exit-on-sim-loss", action="store_true",
                   help="exit (code 3) when the simulator goes away, instead of waiting for it")
    c.add_argument("--stats", type=Path, default=None, help="write tick-timing statistics (JSON) here at exit")
    c.add_argument("--params", type=Path, default=None,
                   help="parameter file (default: $XDG_DATA_HOME/flightstack/instance-I/params.json)")
    c.add_argument("--no-mavlink", action="store_true", help="no MAVLink links (GCS 18570 + I, API 14580 + I)")
    c.add_argument("--log-dir", type=Path, default=None,
                   help="where each run's logs go: the GCS link's .tlog, the 1 kHz tick's .corelog and each flight's "
                        "ULog in YYYY-MM-DD/HH_MM_SS.ulg (default: $XDG_DATA_HOME/flightstack/instance-I/logs)")
    c.add_argument("--tlog-max-mb", type=float, default=512.0, metavar="MB",
                   help="the .tlog stops growing at this size (MiB; what it no longer takes is counted and said once)")
    c.add_argument("--cpu", type=int, default=None, help="pin the process to this CPU")
    c.add_argument("--busy-poll", action="store_true", help="spin on the socket instead of sleeping (a CPU each)")
    add_zenoh_options(c)
    c.add_argument("--no-telemetry", action="store_true", help="publish no zenoh telemetry")
    from flightproto.ros2_keys import distro_arg
    c.add_argument("--ros2", type=distro_arg, default=None, metavar="DISTRO",
                   help="also publish ROS 2 messages as rmw_zenoh does, for humble or jazzy (docs/ros2.md)")
    c.add_argument("--home", default=None, help="LAT,LON,ALT of the local frame's origin: the simulator's --home "
                   "(default $PX4_HOME_LAT, $PX4_HOME_LON, $PX4_HOME_ALT, else PX4's)")
    c.add_argument("--sim-host", default="127.0.0.1", help="the simulator's address")
    c.add_argument("--mavlink-host", default="127.0.0.1", help="address the MAVLink links bind to (0.0.0.0: any)")
    c.add_argument("--mavlink-remote", default="127.0.0.1",
                   help="where the links send until a client speaks: QGroundControl's and the API client's host")
    c.set_defaults(handler=run)


def instance_dir(instance: int) -> Path:
    base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return base / "flightstack" / f"instance-{instance}"


def default_params_path(instance: int) -> Path:
    return instance_dir(instance) / "params.json"


def new_tlog_path(log_dir: Path) -> Path:
    import time

    log_dir.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    path, n = log_dir / f"{stamp}.tlog", 1
    while path.exists() or path.with_suffix(".corelog").exists():  # the run's .corelog shares the name
        path, n = log_dir / f"{stamp}_{n}.tlog", n + 1
    return path


def check_args(args) -> str | None:
    hover_ok = args.hover is None or (math.isfinite(args.hover) and 0 < args.hover <= 500)
    return first_error(
        instance_error(args.instance), choice_error("config", args.config, GAIN_SETS), cpu_error(args.cpu),
        choice_error("controller", args.controller, CONTROLLER_NAMES),
        None if hover_ok else f"--hover altitude must be in (0, 500] m, got {args.hover}",
        None if math.isfinite(args.tlog_max_mb) and args.tlog_max_mb > 0
        else f"--tlog-max-mb must be a positive size in MiB, got {args.tlog_max_mb}",
    ) or check_zenoh(args)  # last: it may try to reach a router


EXIT_CRASH = 1  # an error: its traceback is printed


def run(args) -> int:
    """`flightstack core` (see _run); an error while it sets up (before the loop's own clean-up is in place) is
    said with its traceback and bounded like every other way out: exit 1 within EXIT_DEADLINE_S."""
    try:
        return _run(args)
    except Exception:
        traceback.print_exc()
        arm_exit_deadline("core", EXIT_CRASH)
        return leave_now(EXIT_CRASH)


def _run(args) -> int:
    """Exit codes: 0 after a stop signal (SIGTERM, SIGINT, SIGHUP); 3 when the simulator went away with
    `--exit-on-sim-loss`; 1 after an error (its traceback printed); 2 for bad arguments, a port or a file it cannot
    use. Every way out closes the files first (parameters, the tick log and its END record, the .tlog), then the
    links and zenoh, and ends with os._exit: the process is gone within flightproto.process.EXIT_DEADLINE_S of a
    stop signal (or of the start of its clean-up) whatever is still waiting — a zenoh session that will not close,
    a thread of zenoh's that threading's shutdown would wait for forever."""
    from flightcore.io.loop import CoreLoop
    from flightcore.io.simlink import SimLink
    from flightcore.nav.commander import Arm, Commander, Takeoff
    from flightcore.tick import FlightCore
    from flightmath.airframe import Airframe

    # From here on a stop signal ends the loop at a tick's boundary (before, its default action ends the process).
    on_stop: list = []
    install_stop_handlers(lambda name: [stop() for stop in on_stop], EXIT_DEADLINE_S, "core")
    err = apply_px4_env(args, os.environ, home=True, instance=True) or check_args(args)
    home = None
    if err is None:
        home, err = parse_home(args.home)
    if err:
        return fail("core", err)
    from flightcore.io.mavlink.face import MavlinkFace
    from flightcore.params.store import ParamStore

    session = None
    if not args.no_telemetry:  # opened before pinning: zenoh's own threads keep every CPU
        from flightproto.zenoh_session import open_session
        try:
            session = open_session(args.zenoh_connect, args.zenoh_listen, args.zenoh_mode,
                                   config_file=args.zenoh_config)
        except Exception as e:  # zenoh raises its own ZError
            return fail("core", f"cannot open the zenoh session ({e})")
    pin_cpu(args.cpu)
    # MAV_SYS_ID defaults to 1 + instance, as PX4's rcS sets it; a stored one is this boot's sysid (read once).
    params = ParamStore(args.params or default_params_path(args.instance), args.config,
                        defaults={"MAV_SYS_ID": sysid(args.instance)})
    vehicle_sysid = int(params.get("MAV_SYS_ID"))
    for warning in params.load_warnings:
        print(f"core: {warning}", file=sys.stderr)
    from flightcore.io.params_saver import ParamSaver
    from flightcore.nav.settings import FlightSettings

    saver = ParamSaver(params)  # a PARAM_SET is written off the loop thread; a clean stop flushes
    # --hover: arm and take off at the first state after every (re)start of the clock, then hold. The commander
    # flies by the stored parameters, MAVLink or not. A vehicle found flying is taken over in the air instead,
    # and then held or landed as COM_TAKEOVER_ACT says (read at that moment).
    airframe = Airframe()
    commander = Commander(FlightSettings.from_params(params.get), airframe=airframe,
                          start_requests=(Arm(), Takeoff(args.hover)) if args.hover is not None else (),
                          takeover_action=lambda: int(params.get("COM_TAKEOVER_ACT")))
    core = FlightCore(args.controller, GAIN_SETS[args.config], airframe, commander,
                      thrust_reversible=args.config == "paper")
    from flightcore.io.flightlog import FlightLog

    face, tlog = None, None
    log_dir = args.log_dir or instance_dir(args.instance) / "logs"
    if not args.no_mavlink:
        try:
            tlog = new_tlog_path(log_dir)
            face = MavlinkFace(args.instance, core, params, home, args.mavlink_host, tlog, args.mavlink_remote,
                               tlog_max_bytes=int(args.tlog_max_mb * 1024 * 1024), log_dir=log_dir)
            gcs, api, onboard = mavlink_links(args.instance)
            print(f"core: MAVLink on udp {gcs.local} → {gcs.remote} (GCS), {api.local} → {api.remote} (API) and "
                  f"{onboard.local} → {onboard.remote} (onboard); GCS traffic logged to {tlog}", file=sys.stderr)
        except OSError as e:
            saver.close()
            return _leave(session, fail("core", str(e)))
    try:  # the core's own 1 kHz log, every run, next to the .tlog and named as it is
        meta = {"instance": args.instance, "controller": args.controller, "config": args.config,
                "hover_m": args.hover, "tick_us": 1000, "tlog": tlog.name if tlog else None}
        flog = FlightLog((tlog or new_tlog_path(log_dir)).with_suffix(".corelog"), meta=meta)
    except OSError as e:
        saver.close()
        if face is not None:
            face.close()
        return _leave(session, fail("core", f"cannot write the tick log: {e}"))
    print(f"core: each tick logged to {flog.path}", file=sys.stderr)
    from flightcore.io.ulog import FlightULog  # a .ulg per flight, as PX4's logger (SDLOG_MODE 0)

    ulog = FlightULog(log_dir, commander, params, face.sysid if face is not None else sysid(args.instance), home,
                      max_thrust_n=airframe.max_thrust_n, reversible=args.config == "paper")
    if face is not None:
        face.ulog = ulog
    link = SimLink(args.instance, args.sim_host)
    from flightcore.io.simsettings import SimSettings
    from flightcore.nav.commander import Event

    # The simulator's live settings (SIM_WIND_*, SIM_DIST_*): every one at each connect, and each when it is set.
    link.settings = SimSettings(params, lambda text, severity: core.events.append(Event(text, severity)))
    loop = CoreLoop(core, link, args.exit_on_sim_loss, busy_poll=args.busy_poll, face=face, flog=flog,
                    label=f"sysid {vehicle_sysid}")
    loop.ulog = ulog
    telemetry = None
    if session is not None:
        telemetry = loop.telemetry = start_telemetry(args, session, loop, face, home, vehicle_sysid)
        if args.ros2:  # ROS 2 messages beside the telemetry, on its session (flightcore/io/ros2.py)
            from flightcore.io.ros2 import with_ros2
            telemetry = loop.telemetry = with_ros2(telemetry, args.ros2, session, vehicle_sysid, home)
    link.on_idle = SimLossBeacon(link, core, face, telemetry)
    on_stop += [loop.stop, link.interrupt]
    gc.freeze()  # start-up objects out of the collector's way: old-generation passes pause ≈ 1 ms
    code = 0
    try:
        if stop_requested() is None:  # none came while it was being set up
            code = loop.run()
    except Exception:
        traceback.print_exc()
        code = EXIT_CRASH
    finally:
        arm_exit_deadline("core", code)  # (a stop signal armed it already: the first arming stands)
        _close("the parameter file", saver.close)  # the latest values on disk first: nothing may keep them from it
        _close("the simulator link", loop.link.close)
        _close("the tick log", flog.close)  # pending records and the END record: a log of a clean stop is whole
        _close("the ULog", ulog.close)  # a flight still armed at the stop: its .ulg as far as it went
        if face is not None:
            _close("the MAVLink links", face.close)  # the .tlog with them
        _close("the last line", lambda: loop.say(f"stopped; {loop.stats.text()}; non-finite outputs {core.nonfinite}"))
        if args.stats:
            _close("the statistics", lambda: write_stats(args.stats, loop, core))
        if telemetry is not None:
            _close("the telemetry", telemetry.close)
    leave_now(code)  # every file is closed: nothing left for the interpreter's own shutdown to wait for


def _leave(session, code: int) -> int:
    """Close a zenoh session on the way out (a set-up that failed); one that will not close (see
    flightproto.zenoh_session) makes the process exit at once with `code`, its output flushed."""
    if session is not None:
        from flightproto.zenoh_session import close_session

        if not close_session(session):
            leave_now(code)
    return code


def _close(what: str, close) -> None:
    """One step of the clean-up (`what` it closes or writes); a failure is said and does not keep the next steps
    from running."""
    try:
        close()
    except Exception as e:
        try:
            print(f"core: {what} failed at the stop ({type(e).__name__}: {e})", file=sys.stderr, flush=True)
        except (OSError, ValueError):  # stderr itself is gone (its reader died): nothing to tell
            pass


def write_stats(path: Path, loop, core) -> None:
    import numpy as np

    summary = {**loop.stats.summary(), "nonfinite_outputs": core.nonfinite}
    path.write_text(json.dumps(summary, indent=2) + "\n")
    np.save(path.with_suffix(".periods.npy"), loop.stats.periods_us())


class SimLossBeacon:
    """What the vehicle says while no simulator state flows (flightcore.io.simlink calls it while it waits, at
    least every IDLE_S): a HEARTBEAT every HEARTBEAT_S of wall clock on every link, with system_status
    MAV_STATE_CRITICAL — the vehicle is there but senses and commands nothing (PX4 in lockstep would simply block
    and fall silent; PX4 sends MAV_STATE_CRITICAL for an armed vehicle in failsafe) — and, once per loss of a
    simulator it flew with, a STATUSTEXT (CRITICAL) that says so, on MAVLink and zenoh. Base and custom mode are the
    commander's as they were."""

    HEARTBEAT_S = 1.0

    def __init__(self, link, core, face, telemetry):
        from pymavlink.dialects.v20 import common as mavlink

        self.link, self.core, self.face, self.telemetry = link, core, face, telemetry
        self.critical = mavlink.MAV_STATE_CRITICAL
        self.severity = mavlink.MAV_SEVERITY_CRITICAL
        self.beats = 0
        self.errors = 0  # heartbeats that could not be sent (a link's socket refused)
        self._next = 0.0
        self._announced = 0  # the link's connection count at the last loss said

    def __call__(self) -> None:
        now = time.monotonic()
        link, face = self.link, self.face
        if face is not None and now >= self._next:
            self._next = now + self.HEARTBEAT_S
            try:
                beat = face.streams.build("HEARTBEAT", face.record)
                beat.system_status = self.critical
                face.send_all(beat)
                self.beats += 1
            except Exception:  # a link's socket error costs one heartbeat, never the wait
                self.errors += 1
        if not link.connected and link.connections > self._announced:
            self._announced = link.connections
            text = f"simulator lost: waiting for it on tcp {link.host}:{link.port}; the vehicle's time stands still"
            try:
                if face is not None:
                    face.statustext(text, self.severity)  # the face tells the telemetry too
                elif self.telemetry is not None:
                    self.telemetry.event(self.core.last_t_us or 0, text, self.severity)
            except Exception:
                self.errors += 1


def start_telemetry(args, session, loop, face, origin, vehicle_sysid: int):
    """The zenoh publisher of this vehicle."""
    import time

    from flightcore.io.telemetry import TelemetryPublisher, vehicle_status
    from flightproto import telemetry as schema
    from flightproto.zenoh_session import DEFAULT_ENDPOINT
    last = {"wall": time.perf_counter(), "ticks": 0, "t_us": 0}

    def describe() -> dict:
        now, ticks, t_us = time.perf_counter(), loop.stats.count, loop.core.last_t_us or 0
        dt = now - last["wall"]
        rate = (ticks - last["ticks"]) / dt if dt > 0 else 0.0
        rtf = (t_us - last["t_us"]) * 1e-6 / dt if dt > 0 and t_us >= last["t_us"] else 0.0
        last.update(wall=now, ticks=ticks, t_us=t_us)
        out = {"tick_rate_hz": round(rate, 1), "rtf": round(rtf, 3), "ticks": ticks,
               "overruns": loop.stats.overruns, "instance": args.instance, "config": args.config,
               "controllers": list(CONTROLLER_NAMES)}
        out.update(vehicle_status(loop.core.commander, origin))
        if face is not None:
            out.update(face.link_status())
        return out

    publisher = TelemetryPublisher(session, vehicle_sysid, describe)
    if face is not None:
        face.on_text = publisher.event
    ends = ", ".join([*([DEFAULT_ENDPOINT] if args.zenoh_mode == "peer" else []), *args.zenoh_connect,
                      *args.zenoh_listen])
    print(f"core: telemetry on zenoh as {schema.key(vehicle_sysid, '…')} ({args.zenoh_mode}; {ends})", file=sys.stderr)
    return publisher
