"""`flightstack gcs`: the viser ground station as a process of its own (gcs.app does the work;
docs/architecture.md, "Processes").

The argument parser and the run function; flightstack/cli.py only dispatches here. The page's link carries this
run's token (gcs/access.py): it is printed here, and the token may be given in the environment
(FLIGHTSTACK_GCS_TOKEN, as `flightstack up` does), never on the command line, where `ps` shows it to everyone.
"""

from __future__ import annotations

import sys
import traceback

from flightproto.ports import ONBOARD_LOCAL_BASE
from flightproto.process import (
    EXIT_DEADLINE_S,
    Stop,
    add_zenoh_options,
    arm_exit_deadline,
    check_zenoh,
    fail,
    install_stop_handlers,
    leave_now,
)


def add_parser(sub) -> None:
    g = sub.add_parser("gcs", help="the ground station: a web page of every vehicle on zenoh, commanding over MAVLink",
                       description="Serve the ground station's page; it shows every vehicle whose telemetry it "
                                   "receives over zenoh and commands the selected one over MAVLink (its onboard "
                                   f"link, UDP {ONBOARD_LOCAL_BASE} + I, leaving 14550 and 14540 to "
                                   "QGroundControl and MAVSDK).")
    g.add_argument("--host", default="127.0.0.1",
                   help="address the page binds to (default loopback only; beyond loopback, whoever has the link "
                        "with its token can command the vehicles, and plain HTTP carries the token unencrypted)")
    g.add_argument("--port", type=int, default=8080, help="the page's TCP port")
    g.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    g.add_argument("--select", type=int, default=None, metavar="SYSID",
                   help="show this vehicle first (default: the first one seen)")
    g.add_argument("--mavlink-host", action="append", default=[], metavar="[SYSID=]HOST",
                   help=f"where the vehicles are: commands go to HOST's UDP {ONBOARD_LOCAL_BASE} + I, their onboard "
                        "links (default 127.0.0.1; SYSID=HOST for one vehicle elsewhere; repeatable)")
    add_zenoh_options(g)
    g.set_defaults(handler=run)


def parse_hosts(items) -> tuple[dict, str | None]:
    """--mavlink-host [SYSID=]HOST … → ({sysid or None: host}, the first error or None)."""
    hosts: dict = {}
    err = None
    for item in items:
        sysid, eq, host = item.rpartition("=")
        if eq and not sysid.isdigit():
            err = err or f"--mavlink-host {item!r}: expected HOST or SYSID=HOST"
        hosts[int(sysid) if eq and sysid.isdigit() else None] = host
    return hosts, err


def run(args) -> int:
    err = check_zenoh(args)
    hosts, host_err = parse_hosts(args.mavlink_host)
    err = host_err or err
    if err is None and not 1 <= args.port <= 65535:
        err = f"--port must be in 1 … 65535, got {args.port}"
    from gcs.access import TokenError, page_token

    try:
        token = page_token()
    except TokenError as e:
        err = err or str(e)
    if err:
        return fail("gcs", err)
    from gcs.app import GroundStation, PortTaken

    try:
        station = GroundStation(args.host, args.port, args.zenoh_connect, args.zenoh_listen, args.zenoh_mode,
                                select=args.select, vehicle_hosts=hosts, token=token,
                                zenoh_config=args.zenoh_config)
    except PortTaken as e:
        return fail("gcs", str(e))
    except Exception as e:  # zenoh's ZError when a session cannot open
        return fail("gcs", f"cannot start the ground station ({e})")
    print(f"gcs: ground station on {station.url} (zenoh {args.zenoh_mode}; telemetry from every vehicle seen)",
          file=sys.stderr, flush=True)
    if station.access.exposed:
        print(f"gcs: the page is bound to {args.host}, beyond loopback: every host that reaches TCP {args.port} "
              f"here can load it, and whoever holds its link (its token) can command every vehicle; plain HTTP "
              f"carries the token unencrypted, so use this only on a network you trust (or bind to loopback and "
              f"tunnel: ssh -L {args.port}:127.0.0.1:{args.port})", file=sys.stderr, flush=True)
    # A stop signal raises Stop in the page's loop (its waits end at once) and bounds the rest of the process's life.
    install_stop_handlers(exit_within_s=EXIT_DEADLINE_S, prog="gcs")
    code = 0
    try:
        station.run(args.duration)
    except Stop:
        pass
    except Exception:  # a bug in the page's loop: said, and the process still leaves (exit 1) within the deadline
        traceback.print_exc()
        code = 1
    finally:
        # zenoh runs Python callbacks on a non-daemon thread: the interpreter's own shutdown would wait for it
        # for ever, so the clean-up is bounded and the process leaves with os._exit (leave_now) in any case.
        arm_exit_deadline("gcs", code)
        station.close()
        refused = ", ".join(f"{n} for their {kind}" for kind, n in sorted(station.guard.refused.items())) or "none"
        print(f"gcs: stopped; {station.feed.received} records received, {station.feed.malformed} malformed and "
              f"{station.feed.unknown_version} of an unknown version dropped; page requests refused: {refused}",
              file=sys.stderr, flush=True)
    return leave_now(code)
