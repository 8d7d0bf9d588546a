"""Mission items: the wire form a client uploads, checked and turned into what the executor flies.

`WireItem` keeps an item exactly as it came (MISSION_ITEM_INT's fields), so a download returns what was
uploaded. `parse_item` checks one against the home point and the limits and gives either a `MissionItem`
(local NWU metres, radians, seconds) or the MAV_MISSION_RESULT error with a reason a person can read.

Frames: GLOBAL_RELATIVE_ALT_INT (altitude above home), GLOBAL_INT (altitude above mean sea level) and
LOCAL_NED (x, y in 1e-4 m as MISSION_ITEM_INT carries them, z down from home). Items without a position
(RTL, NAV_DELAY, DO_CHANGE_SPEED, DO_JUMP, DO_SET_HOME, DO_LAND_START, DO_SET_ROI_NONE) take any frame.
NAV_LOITER_TURNS and CONDITION_YAW are refused as PX4 refuses them (MAV_MISSION_UNSUPPORTED). A NaN or zero
latitude and longitude on take-off, land and loiter means "where the vehicle is".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightcore.nav import bounds
from flightmath.frames import ned_to_nwu, wrap_pi, yaw_ned_to_nwu
from flightmath.geo import Home, geodetic_to_ned
from flightproto import mission_items as M

MAX_ITEMS = 2000
MAX_DISTANCE_M = bounds.MAX_DISTANCE_M  # from home: further is a mistake in the file, not a flight plan
MAX_ALTITUDE_M = bounds.MAX_ALTITUDE_M
MAX_HOLD_S = 3600.0
MAX_SPEED_MPS = 20.0

GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_INT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL)
POSITION_FRAMES = (*GLOBAL_FRAMES, M.MAV_FRAME_LOCAL_NED)
KINDS = {
    M.MAV_CMD_NAV_WAYPOINT: "waypoint",
    M.MAV_CMD_NAV_TAKEOFF: "takeoff",
    M.MAV_CMD_NAV_LAND: "land",
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: "rtl",
    M.MAV_CMD_NAV_LOITER_TIME: "loiter",
    M.MAV_CMD_NAV_LOITER_UNLIM: "loiter_unlim",
    M.MAV_CMD_NAV_DELAY: "delay",
    M.MAV_CMD_DO_CHANGE_SPEED: "speed",
    M.MAV_CMD_DO_JUMP: "jump",
    M.MAV_CMD_DO_SET_HOME: "set_home",
    M.MAV_CMD_DO_LAND_START: "land_start",
    M.MAV_CMD_DO_SET_ROI_LOCATION: "roi",
    M.MAV_CMD_DO_SET_ROI_NONE: "roi_none",
}
# PX4 answers these two MAV_MISSION_UNSUPPORTED (src/modules/mavlink/mavlink_mission.cpp, parse_mavlink_mission_item
# has no case for them; navigator's MissionFeasibility/FeasibilityChecker.cpp lists neither): so does this vehicle.
REFUSED_AS_PX4 = {M.MAV_CMD_NAV_LOITER_TURNS: "NAV_LOITER_TURNS", M.MAV_CMD_CONDITION_YAW: "CONDITION_YAW"}
_PLAIN = ("rtl", "speed", "delay", "jump", "set_home", "land_start", "roi_none")  # no position: any frame
_NEEDS_POSITION = ("waypoint", "roi")
_MAY_HAVE_POSITION = ("waypoint", "takeoff", "land", "loiter", "loiter_unlim", "roi")
POSITION_KINDS = ("waypoint", "takeoff", "land", "loiter", "loiter_unlim")  # the items the vehicle flies to
MAX_JUMP_REPEAT = 65535  # PX4's do_jump_repeat_count is a uint16_t


@dataclass(frozen=True, slots=True)
class WireItem:
    """MISSION_ITEM_INT's fields, as received (x, y: degrees·1e7 in global frames, metres·1e4 in local)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @classmethod
    def from_msg(cls, msg) -> WireItem:
        """From MISSION_ITEM_INT, or from the legacy MISSION_ITEM (float coordinates)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1e4
            x, y = _scaled(x, scale), _scaled(y, scale)
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                   msg.param3, msg.param4, int(x), int(y), msg.z)


def _scaled(v: float, scale: float) -> int:
    """A legacy float coordinate as MISSION_ITEM_INT's integer; NaN and overflow become an invalid marker."""
    if not math.isfinite(v) or abs(v * scale) >= 2**31:
        return 2**31 - 1
    return int(round(v * scale))


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One item as flown, in the local NWU frame of home (m). `xy` None: where the vehicle is; `z` None:
    the altitude it is at. `radius_m` None: NAV_ACC_RAD; `yaw_rad` None: keep the heading."""

    kind: str  # waypoint, takeoff, land, rtl, loiter, loiter_unlim, delay, speed, jump, set_home, land_start, roi...
    xy: tuple[float, float] | None = None
    z: float | None = None
    hold_s: float = 0.0
    radius_m: float | None = None
    yaw_rad: float | None = None
    speed_mps: float | None = None
    jump_to: int | None = None  # DO_JUMP: the item it jumps to
    repeat: int = 0  # DO_JUMP: how many times it jumps (PX4's do_jump_repeat_count)
    use_current: bool = False  # DO_SET_HOME: home where the vehicle is


@dataclass(frozen=True, slots=True)
class Rejection:
    result: int  # MAV_MISSION_RESULT
    reason: str


def parse_item(w: WireItem, home: Home, fence_hor_m: float = 0.0, fence_ver_m: float = 0.0):
    """→ MissionItem, or Rejection (the MISSION_ACK error and why). Fences of 0 are no limit."""
    kind = KINDS.get(w.command)
    where = f"item {w.seq}"
    if kind is None:
        name = REFUSED_AS_PX4.get(w.command)
        return Rejection(M.MAV_MISSION_UNSUPPORTED, f"{where}: command {w.command}" + (f" ({name})" if name else "")
                         + " not supported")
    if kind in _PLAIN:
        return _parse_plain(kind, w, where, home, fence_hor_m)
    if w.frame not in POSITION_FRAMES:
        return Rejection(M.MAV_MISSION_UNSUPPORTED_FRAME, f"{where}: frame {w.frame} not supported")

    hold = w.param1 if kind in ("waypoint", "loiter") else 0.0
    if not (math.isfinite(hold) and 0.0 <= hold <= MAX_HOLD_S):
        return Rejection(M.MAV_MISSION_INVALID_PARAM1, f"{where}: hold time {hold} s is outside [0, {MAX_HOLD_S:g}]")
    radius = None
    if kind == "waypoint" and w.param2 != 0.0:
        if not (math.isfinite(w.param2) and 0.0 < w.param2 <= 100.0):
            return Rejection(M.MAV_MISSION_INVALID_PARAM2,
                             f"{where}: acceptance radius {w.param2} m is outside (0, 100]")
        radius = w.param2
    yaw = None
    if kind in ("waypoint", "takeoff", "land", "loiter", "loiter_unlim") and not math.isnan(w.param4):
        if not (math.isfinite(w.param4) and -360.0 <= w.param4 <= 360.0):
            return Rejection(M.MAV_MISSION_INVALID_PARAM4, f"{where}: yaw {w.param4} deg is outside [-360, 360]")
        yaw = wrap_pi(yaw_ned_to_nwu(math.radians(w.param4)))

    xy, z, problem = _position(kind, w, home)
    if problem is not None:
        return problem
    limits = bounds.Limits((0.0, 0.0, 0.0), fence_hor_m, fence_ver_m)  # the mission's frame: home at its origin
    if xy is not None and (problem := bounds.horizontal(xy, limits)):
        return Rejection(M.MAV_MISSION_DENIED, f"{where}: {problem}")
    if z is not None and kind not in ("land", "roi"):
        low = bounds.TAKEOFF_MIN_M if kind == "takeoff" else 0.0
        if problem := bounds.altitude(z, limits, low):
            return Rejection(M.MAV_MISSION_INVALID_PARAM7, f"{where}: {problem}")
    if kind == "takeoff" and z is None:
        return Rejection(M.MAV_MISSION_INVALID_PARAM7, f"{where}: take-off needs an altitude")
    if kind == "land":
        z = None
    if kind == "roi":
        return MissionItem("roi", xy, 0.0 if z is None else z)
    return MissionItem(kind, xy, z, hold, radius, yaw)


def _parse_plain(kind: str, w: WireItem, where: str, home: Home, fence_hor_m: float):
    if kind in ("rtl", "land_start", "roi_none"):
        return MissionItem(kind)
    if kind == "delay":  # PX4's NAV_CMD_DELAY: param1 seconds (a time of day, param1 = -1, is not flown here)
        if not (math.isfinite(w.param1) and 0.0 <= w.param1 <= MAX_HOLD_S):
            return Rejection(M.MAV_MISSION_INVALID_PARAM1,
                             f"{where}: delay {w.param1} s is outside [0, {MAX_HOLD_S:g}]")
        return MissionItem("delay", hold_s=w.param1)
    if kind == "jump":
        return _parse_jump(w, where)
    if kind == "set_home":
        return _parse_home(w, where, home, fence_hor_m)
    speed = w.param2
    if not (math.isfinite(speed) and (speed == -1.0 or 0.0 < speed <= MAX_SPEED_MPS)):
        return Rejection(M.MAV_MISSION_INVALID_PARAM2, f"{where}: speed {speed} m/s is outside (0, {MAX_SPEED_MPS:g}]")
    return MissionItem("speed", speed_mps=None if speed == -1.0 else speed)


def _whole(v: float) -> bool:
    return math.isfinite(v) and v == int(v)


def _parse_jump(w: WireItem, where: str):
    """DO_JUMP: param1 the item to go to, param2 how often (the target's existence is checked on the whole mission)."""
    if not (_whole(w.param1) and w.param1 >= 0):
        return Rejection(M.MAV_MISSION_INVALID_PARAM1, f"{where}: DO_JUMP target {w.param1} is not an item number")
    if not (_whole(w.param2) and 0 <= w.param2 <= MAX_JUMP_REPEAT):
        return Rejection(M.MAV_MISSION_INVALID_PARAM2,
                         f"{where}: DO_JUMP repeat count {w.param2} is outside 0..{MAX_JUMP_REPEAT}")
    return MissionItem("jump", jump_to=int(w.param1), repeat=int(w.param2))


def _parse_home(w: WireItem, where: str, home: Home, fence_hor_m: float):
    """DO_SET_HOME: param1 = 1 where the vehicle is, else latitude, longitude (x, y: degrees·1e7) and altitude
    AMSL (z), as PX4's commander takes it."""
    if w.param1 == 1.0:
        return MissionItem("set_home", use_current=True)
    lat, lon = w.x / 1e7, w.y / 1e7
    if problem := bounds.latitude(lat):
        return Rejection(M.MAV_MISSION_INVALID_PARAM5_X, f"{where}: {problem}")
    if problem := bounds.longitude(lon):
        return Rejection(M.MAV_MISSION_INVALID_PARAM6_Y, f"{where}: {problem}")
    if not math.isfinite(w.z):
        return Rejection(M.MAV_MISSION_INVALID_PARAM7, f"{where}: home needs an altitude")
    x, y, _ = ned_to_nwu(geodetic_to_ned(home, lat, lon, home.alt_m))
    if problem := bounds.horizontal((x, y), bounds.Limits((0.0, 0.0, 0.0), fence_hor_m, 0.0)):
        return Rejection(M.MAV_MISSION_DENIED, f"{where}: {problem}")
    return MissionItem("set_home", (x, y), w.z - home.alt_m)


def check_jumps(items: tuple) -> Rejection | None:
    """The whole mission's DO_JUMPs: each target exists, and no loop of jumps flies nothing. PX4 finds both in
    flight (navigator/mission_base.cpp getNonJumpItem: a target out of bounds fails; a chain of more than 10 jumps
    without a position item in between gives up); this vehicle refuses them at upload, with the old mission kept."""
    n = len(items)
    for i, it in enumerate(items):
        if it.kind == "jump" and it.jump_to >= n:
            return Rejection(M.MAV_MISSION_INVALID_PARAM1,
                             f"item {i}: DO_JUMP to item {it.jump_to}, but the mission has {n} items (0..{n - 1})")
    ends = set()  # items from which the walk reaches a position item or the end: each walked once (O(n), not O(n²))
    for i, it in enumerate(items):
        if it.kind != "jump" or it.repeat == 0:
            continue
        j, seen = it.jump_to, set()
        while j < n and items[j].kind not in POSITION_KINDS and j not in seen and j not in ends:
            seen.add(j)
            nxt = items[j]
            j = nxt.jump_to if nxt.kind == "jump" and nxt.repeat > 0 else j + 1
        ends |= seen
        if j in seen:
            return Rejection(M.MAV_MISSION_INVALID,
                             f"item {i}: DO_JUMP to item {it.jump_to} loops without a position item to fly")
    return None


def _position(kind: str, w: WireItem, home: Home):
    """→ (xy NWU or None, z above home or None, Rejection or None)."""
    if w.frame == M.MAV_FRAME_LOCAL_NED:
        n, e = w.x / 1e4, w.y / 1e4
        here = kind not in _NEEDS_POSITION and n == 0.0 and e == 0.0
        x, y, up = ned_to_nwu((n, e, w.z))
        z = up if math.isfinite(up) else None
        if z is None and kind == "waypoint":
            return None, None, Rejection(M.MAV_MISSION_INVALID_PARAM7, f"item {w.seq}: a waypoint needs an altitude")
        return (None if here else (x, y)), z, None
    unset = w.x == 0 and w.y == 0 or w.x == 2**31 - 1
    if unset and kind not in _NEEDS_POSITION:
        xy = None
    else:
        lat, lon = w.x / 1e7, w.y / 1e7
        if problem := bounds.latitude(lat):
            return None, None, Rejection(M.MAV_MISSION_INVALID_PARAM5_X, f"item {w.seq}: {problem}")
        if problem := bounds.longitude(lon):
            return None, None, Rejection(M.MAV_MISSION_INVALID_PARAM6_Y, f"item {w.seq}: {problem}")
        x, y, _ = ned_to_nwu(geodetic_to_ned(home, lat, lon, home.alt_m))
        xy = (x, y)
    relative = w.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    if math.isnan(w.z):
        z = None
    else:
        z = w.z if relative else w.z - home.alt_m
    if z is None and kind == "waypoint":
        return None, None, Rejection(M.MAV_MISSION_INVALID_PARAM7, f"item {w.seq}: a waypoint needs an altitude")
    return xy, z, None


def parse_mission(items: list[WireItem], home: Home, fence_hor_m: float = 0.0, fence_ver_m: float = 0.0):
    """→ (tuple of MissionItem, None) or (None, Rejection) for the first item that fails."""
    out = []
    for w in items:
        parsed = parse_item(w, home, fence_hor_m, fence_ver_m)
        if isinstance(parsed, Rejection):
            return None, parsed
        out.append(parsed)
    refused = check_jumps(tuple(out))
    if refused is not None:
        return None, refused
    return tuple(out), None
