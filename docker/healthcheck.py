"""The image's HEALTHCHECK: healthy only when the vehicle's own HEARTBEAT is heard (docker/README.md).

    python /opt/flightstack/healthcheck.py [--instance I] [--host H] [--within S]

It speaks first to the vehicle's onboard link (UDP 14280 + I, flightproto/ports.py: the link QGroundControl and
MAVSDK do not use, so it takes no place among their links' peers), sending a HEARTBEAT of its own every 0.5 s
(the vehicle sends to whoever speaks to it), and waits for a HEARTBEAT from sysid 1 + I, the autopilot component.
Exit 0 when one came within `--within` seconds (default 3), 1 otherwise — a vehicle not started, a core whose
simulator is gone long enough for it to stop, a wrong instance; 2 for bad arguments (including a bad
PX4_INSTANCE: the instance defaults to $PX4_INSTANCE, as `flightstack up` does). Standard library, pymavlink and
the project's port table only.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

SEND_EVERY_S = 0.5


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="healthcheck", description="Exit 0 if the vehicle's HEARTBEAT is heard.")
    p.add_argument("--instance", type=int, default=None, help="vehicle instance I (default $PX4_INSTANCE, else 0)")
    p.add_argument("--host", default="127.0.0.1", help="where the vehicle's links are")
    p.add_argument("--within", type=float, default=3.0, metavar="S", help="how long to wait for it (s)")
    args = p.parse_args(argv)
    from flightproto.ports import instance_error, onboard_port, sysid
    from flightproto.px4_env import apply_px4_env

    err = apply_px4_env(args, os.environ, instance=True) or instance_error(args.instance)
    if err is None and not (math.isfinite(args.within) and args.within > 0):
        err = f"--within must be > 0 s, got {args.within}"
    if err:
        print(f"healthcheck: error: {err}", file=sys.stderr)
        return 2
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    want, port = sysid(args.instance), onboard_port(args.instance)
    # sysid 254, compid MAV_COMP_ID_USER1: no vehicle's, and no ground station's usual 255/190
    link = mavutil.mavlink_connection(f"udpout:{args.host}:{port}", source_system=254,
                                      source_component=mavutil.mavlink.MAV_COMP_ID_USER1)
    try:
        deadline = time.monotonic() + args.within
        next_send = 0.0
        while (now := time.monotonic()) < deadline:
            if now >= next_send:
                link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                        mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_send = now + SEND_EVERY_S
            msg = link.recv_match(type="HEARTBEAT", blocking=True, timeout=min(0.1, max(0.0, deadline - now)))
            if msg is not None and msg.get_srcSystem() == want \
                    and msg.get_srcComponent() == mavutil.mavlink.MAV_COMP_ID_AUTOPILOT1:
                print(f"healthy: HEARTBEAT from sysid {want} on udp {args.host}:{port} "
                      f"(system status {msg.system_status})")
                return 0
    finally:
        link.close()
    print(f"unhealthy: no HEARTBEAT from sysid {want} on udp {args.host}:{port} within {args.within:g} s",
          file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
