"""`flightstack fly FILE`: upload a QGroundControl .plan or QGC WPL 110 mission to a running vehicle, arm,
start it and follow it to the end.

The default connection is the one a PX4 SITL user expects for an API client: `udpin:127.0.0.1:14540+I`, the
port the vehicle's API link sends to (MAVSDK's `udpin://0.0.0.0:14540`, on loopback). Only one program can
listen there; with another client on it, pass --connect (e.g. `udpin:127.0.0.1:14550` for the GCS link).

Exit codes: 0 the mission completed (and, if it ends in LAND or RTL, the vehicle landed and disarmed);
1 rejected, timed out or link lost (the message says which); 2 a bad file or argument (nothing is sent).
"""

from __future__ import annotations

import sys
import time

from pymavlink.dialects.v20 import common as M

from flightproto import ports
from flightproto.mission_state import MissionState
from groundtools import planfile
from groundtools.missionclient import MissionClient, MissionError, connect

HEARTBEAT_TIMEOUT_S = 30.0
LINK_LOST_S = 5.0
COMMAND_RETRIES = 3
ENTER_MISSION_S = 10.0
LANDING_COMMANDS = {M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_VTOL_LAND}
RUNNING_MODES = {"MISSION", "TAKEOFF"}  # a mission armed on the ground may take off first


def add_parser(sub) -> None:
    p = sub.add_parser("fly", help="upload a .plan / QGC WPL mission, arm, fly it and wait for the end",
                       description=__doc__, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("file", help="QGroundControl .plan (JSON) or QGC WPL 110 waypoint file")
    p.add_argument("--instance", type=int, default=0,
                   help="vehicle instance I: sysid 1 + I, port 14540 + I (14549 past instance 9, as PX4)")
    p.add_argument("--connect", default=None, metavar="URL",
                   help="pymavlink connection (default udpin:127.0.0.1:14540+I)")
    p.add_argument("--no-arm", action="store_true",
                   help="do not arm: a disarmed vehicle only gets the mission uploaded; an armed one flies it")
    p.add_argument("--timeout", type=float, default=3600.0, help="give up after this many seconds of flight")
    p.set_defaults(handler=run_fly)


def say(text: str) -> None:
    print(text, flush=True)


def fail(text: str, code: int = 1) -> int:
    print(f"flightstack fly: {text}", file=sys.stderr, flush=True)
    return code


def mode_name(hb) -> str:
    from pymavlink import mavutil

    return mavutil.mode_string_v10(hb)


class Follower:
    """What the vehicle says while the mission flies; it prints as it goes."""

    def __init__(self, items, sysid: int):
        self.items = items
        self.sysid = sysid
        self.n = len(items)
        self.armed = False
        self.mode = ""
        self.last_hb = time.monotonic()
        self.current = None
        self.state = 0
        self.reached: set[int] = set()
        self.seen_running = False
        self.seen_active = False
        self.complete = False
        self.landed_state = None
        self.started = False  # item progress is printed once the mission has been started

    def feed(self, m) -> None:
        if m.get_srcSystem() != self.sysid:
            return
        t = m.get_type()
        if t == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.last_hb = time.monotonic()
            armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = mode_name(m)
            if armed != self.armed:
                say("armed" if armed else "disarmed")
            if mode != self.mode:
                say(f"mode {mode}")
            self.armed, self.mode = armed, mode
            self.seen_running = self.seen_running or mode in RUNNING_MODES
        elif t == "MISSION_CURRENT":
            state = getattr(m, "mission_state", 0)
            if self.started and m.seq != self.current and 0 <= m.seq < self.n:
                say(f"item {m.seq + 1}/{self.n}: {self.items[m.seq].name}")
            self.current = m.seq
            if state == MissionState.ACTIVE and self.started:
                self.seen_active = True
            if state == MissionState.COMPLETE and self.started and (self.seen_active or self.reached) \
                    and not self.complete:
                self.complete = True
                say("mission complete")
            self.state = state
        elif t == "MISSION_ITEM_REACHED" and self.started:
            if m.seq not in self.reached:
                name = self.items[m.seq].name if 0 <= m.seq < self.n else "?"
                say(f"reached item {m.seq + 1}/{self.n}: {name}")
            self.reached.add(m.seq)
            self.seen_active = True
            # a vehicle that reports no mission_state
            if m.seq == self.n - 1 and self.state == MissionState.UNKNOWN and not self.complete:
                self.complete = True
                say("mission complete (last item reached)")
        elif t == "STATUSTEXT":
            say(f"vehicle: {m.text}")
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = m.landed_state


def command(conn, follower: Follower, cmd: int, *params) -> tuple[int | None, str]:
    """COMMAND_LONG with retries → (MAV_RESULT or None, its name)."""
    p = list(params) + [0.0] * (7 - len(params))
    for attempt in range(COMMAND_RETRIES + 1):
        conn.mav.command_long_send(follower.sysid, 1, cmd, attempt, *p)
        deadline = time.monotonic() + 1.0
        while (left := deadline - time.monotonic()) > 0:
            m = conn.recv_match(blocking=True, timeout=min(left, 0.25))
            if m is None:
                continue
            if m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == follower.sysid and m.command == cmd:
                if m.result == M.MAV_RESULT_IN_PROGRESS:
                    deadline = time.monotonic() + 1.0
                    continue
                return m.result, M.enums["MAV_RESULT"][m.result].name
            follower.feed(m)
    return None, "no COMMAND_ACK"


def run_fly(args) -> int:
    try:
        mission = planfile.load(args.file)
    except ValueError as e:
        return fail(str(e), 2)
    if not mission.items:
        return fail(f"{args.file}: the mission has no items", 2)
    if args.instance < 0 or not args.timeout > 0:
        return fail("--instance must be ≥ 0 and --timeout > 0", 2)
    items = mission.items
    for note in mission.notes:
        say(f"{args.file}: {note}")
    say(f"{args.file}: {len(items)} items: " + ", ".join(it.name for it in items))
    if mission.fence or mission.rally:
        say(f"{args.file}: fence of {len(planfile.fence_areas(mission.fence))} areas, "
            f"{len(mission.rally)} rally points")

    url = args.connect or f"udpin:127.0.0.1:{ports.api_client_port(args.instance)}"
    try:
        conn = connect(url, source_system=255, source_component=190)
    except Exception as e:  # noqa: BLE001 - pymavlink raises many kinds
        return fail(f"cannot open {url}: {e}" + (" (another client on the port? use --connect)"
                                                 if "in use" in str(e) else ""))
    try:
        return _fly(args, conn, url, items, mission)
    finally:
        conn.close()


def upload_plan(conn, sysid: int, items, plan=None, observer=None) -> None:
    """A .plan's fence and rally points (mission_type FENCE and RALLY; empty lists clear the vehicle's), then the
    mission; MissionError when the vehicle refuses one. The fence goes first so that the vehicle checks the mission
    against the fence it will fly with; QGroundControl sends the same lists with the same types."""
    if plan is not None and plan.has_fence_rally:
        for mission_type, noun, lst in ((M.MAV_MISSION_TYPE_FENCE, "fence items", plan.fence),
                                        (M.MAV_MISSION_TYPE_RALLY, "rally points", plan.rally)):
            MissionClient(conn, sysid, 1, observer=observer, log=say, mission_type=mission_type).upload(lst)
            say(f"uploaded {len(lst)} {noun}" if lst else f"no {noun} in the plan: the vehicle's cleared")
    client = MissionClient(conn, sysid, 1, observer=observer, log=say)
    client.upload(items)
    say(f"uploaded {len(items)} items" + (f" ({client.resent} resent)" if client.resent else ""))


def _fly(args, conn, url: str, items, plan=None) -> int:
    want = ports.sysid(args.instance) if args.connect is None else None
    deadline = time.monotonic() + HEARTBEAT_TIMEOUT_S
    hb = None
    while time.monotonic() < deadline:
        m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if m is not None and m.get_srcComponent() == 1 and m.type != M.MAV_TYPE_GCS \
                and (want is None or m.get_srcSystem() == want):
            hb = m
            break
    if hb is None:
        return fail(f"no vehicle heartbeat on {url} within {HEARTBEAT_TIMEOUT_S:g} s (is `flightstack up "
                    f"--instance {args.instance}` running?)")
    sysid = hb.get_srcSystem()
    say(f"connected to system {sysid} on {url}")
    follower = Follower(items, sysid)
    follower.feed(hb)

    try:
        upload_plan(conn, sysid, items, plan, follower.feed)
    except MissionError as e:
        return fail(str(e))

    if not follower.armed:
        if args.no_arm:
            say("vehicle disarmed and --no-arm: mission uploaded, not started")
            return 0
        result, name = command(conn, follower, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if result != M.MAV_RESULT_ACCEPTED:
            return fail(f"arming refused: {name}")
        say("arm accepted")
    result, name = command(conn, follower, M.MAV_CMD_MISSION_START, 0, len(items) - 1)
    if result != M.MAV_RESULT_ACCEPTED:
        return fail(f"mission start refused: {name}")
    say("mission started")
    follower.started = True
    follower.current = None  # print the item the vehicle is on
    return _follow(args, conn, follower)


def _follow(args, conn, f: Follower) -> int:
    started = time.monotonic()
    nav = [it for it in f.items if it.command < M.MAV_CMD_NAV_LAST]  # DO_/CONDITION_ items may trail
    ends_landing = bool(nav) and nav[-1].command in LANDING_COMMANDS
    was_armed = f.armed
    while True:
        now = time.monotonic()
        if now - started > args.timeout:
            return fail(f"timed out after {args.timeout:g} s at item "
                        f"{(f.current or 0) + 1}/{f.n}")
        if now - f.last_hb > LINK_LOST_S:
            return fail(f"link lost: no heartbeat for {LINK_LOST_S:g} s")
        if not f.seen_running and now - started > ENTER_MISSION_S:
            return fail(f"the vehicle did not enter AUTO.MISSION within {ENTER_MISSION_S:g} s (mode {f.mode})")
        m = conn.recv_match(blocking=True, timeout=0.25)
        if m is not None:
            f.feed(m)
        was_armed = was_armed or f.armed
        if f.complete and not ends_landing:
            say("done: holding after the last item")
            return 0
        if was_armed and not f.armed:
            last_items = f.current is not None and f.current >= f.n - 1 or f.n - 1 in f.reached
            if f.complete or (ends_landing and last_items):
                say("done: landed and disarmed")
                return 0
            return fail(f"the vehicle disarmed at item {(f.current or 0) + 1}/{f.n} before the mission completed")
        if f.seen_running and f.mode not in RUNNING_MODES and not f.complete:
            final = f.current is not None and f.current >= f.n - 1
            if not (final and ends_landing and f.mode in ("RTL", "LAND")):
                return fail(f"mission interrupted: mode {f.mode} at item {(f.current or 0) + 1}/{f.n}")
