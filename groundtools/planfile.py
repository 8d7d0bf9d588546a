"""Mission files: QGroundControl `.plan` (JSON) and `QGC WPL 110` waypoint text files, read into and written
from MISSION_ITEM_INT fields.

The home line of a WPL 110 file. The format comes from ArduPilot, whose mission keeps home at seq 0, so the
file's first line (seq 0) is home. PX4 has no home item in its mission: QGroundControl, loading a WPL 110
file, makes line 0 the planned home position and uploads lines 1 … N as mission items 0 … N−1, moving
DO_JUMP targets down by one (MissionController::_loadTextMissionFile; PlanManager when it writes to a PX4).
MAVProxy's `wp load` (pymavlink's MAVWPLoader) uploads every line as it is, line 0 as item 0, which suits
ArduPilot and would make a PX4 fly to home first. This vehicle is a PX4, so we do what QGroundControl does:
line 0 is home and is not uploaded. A `QGC WPL 120` file (old QGroundControl) has no home line; all its
lines are items. Writing a WPL file puts home (or zeros when unknown) back on line 0, so ArduPilot tools read
it as they expect.

A `.plan` file's geoFence (polygons and circles, each an inclusion or an exclusion, and a breach return point)
and rallyPoints become FENCE and RALLY lists (`Mission.fence`, `Mission.rally`) of MISSION_ITEM_INT fields, as
QGroundControl uploads them with mission_type FENCE / RALLY.

A `.plan` file's mission.items are SimpleItems (command, frame, params[7], autoContinue); ComplexItems
(surveys, corridor scans, structure scans) are refused with their names, since flying them would need
QGroundControl's pattern generator. DO_JUMP's param1 is a doJumpId there and becomes the target's seq.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from pymavlink.dialects.v20 import common as M

GLOBAL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                           M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
LOCAL_FRAMES = frozenset({M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_ENU, M.MAV_FRAME_LOCAL_OFFSET_NED,
                          M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD,
                          M.MAV_FRAME_LOCAL_FRD, M.MAV_FRAME_LOCAL_FLU})
KNOWN_FRAMES = frozenset(M.enums["MAV_FRAME"]) - {max(M.enums["MAV_FRAME"])}  # without the _ENUM_END entry
DO_JUMP = M.MAV_CMD_DO_JUMP
FLOAT32_MAX = 3.4028234663852886e38  # param1 … param4 and z travel as float32
MAX_ITEMS = 65535  # MISSION_COUNT's count is a uint16
PLAN_VERSION, MISSION_VERSION = 1, 2


@dataclass(frozen=True, slots=True)
class MissionItem:
    """The fields of one MISSION_ITEM_INT (its seq is its index in the mission). x and y are degrees × 1e7
    in global frames, metres × 1e4 in local frames and param5/param6 as whole numbers otherwise."""

    command: int
    frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: bool = True

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def params(self) -> tuple[float, ...]:
        """param1 … param7 as float, latitude and longitude in degrees for global frames."""
        return (self.param1, self.param2, self.param3, self.param4, *x_y_as_float(self.frame, self.x, self.y),
                self.z)

    @property
    def name(self) -> str:
        entry = M.enums["MAV_CMD"].get(self.command)
        return entry.name.removeprefix("MAV_CMD_") if entry else f"command {self.command}"


@dataclass(frozen=True)
class Mission:
    items: list[MissionItem]
    home: tuple[float, float, float] | None = None  # latitude, longitude (degrees), altitude AMSL (m)
    source: str = ""
    notes: list[str] = field(default_factory=list)  # what reading the file changed or dropped
    fence: list[MissionItem] = field(default_factory=list)  # the .plan's geoFence as FENCE items (mission_type 1)
    rally: list[MissionItem] = field(default_factory=list)  # its rallyPoints as RALLY items (mission_type 2)
    has_fence_rally: bool = False  # a .plan: its fence and rally lists replace the vehicle's (empty ones clear them)


def x_y_as_float(frame: int, x: int, y: int) -> tuple[float, float]:
    if frame in GLOBAL_FRAMES:
        return x / 1e7, y / 1e7
    if frame in LOCAL_FRAMES:
        return x / 1e4, y / 1e4
    return float(x), float(y)


def x_y_as_int(frame: int, x: float, y: float, where: str) -> tuple[int, int]:
    """param5/param6 (x/y) as MISSION_ITEM_INT carries them; ValueError (saying `where`) when they cannot."""
    return _x_y(frame, x, y, lambda name: where)


def _x_y(frame: int, x: float, y: float, at: Callable[[str], str]) -> tuple[int, int]:
    """x_y_as_int, each fault said at `at("param5")` / `at("param6")`."""
    global_frame = frame in GLOBAL_FRAMES
    labels = ("latitude", "longitude") if global_frame else ("param5 (x)", "param6 (y)")
    for field_name, label, v in (("param5", labels[0], x), ("param6", labels[1], y)):
        if not math.isfinite(v):
            raise ValueError(f"{at(field_name)}: expected a finite {label}, got {v}")
    if global_frame:
        if not -90.0 <= x <= 90.0:
            raise ValueError(f"{at('param5')}: latitude {x} is outside −90 … 90")
        if not -180.0 <= y <= 180.0:
            raise ValueError(f"{at('param6')}: longitude {y} is outside −180 … 180")
        return round(x * 1e7), round(y * 1e7)
    for field_name, label, v, scale in (("param5", labels[0], x, 1e4), ("param6", labels[1], y, 1e4)):
        if frame in LOCAL_FRAMES and abs(v * scale) >= 2**31:
            raise ValueError(f"{at(field_name)}: {label} = {v} m is beyond ±{2**31 / scale:.0f} m, what "
                             "MISSION_ITEM_INT carries (metres × 1e4 in an int32)")
        if frame not in LOCAL_FRAMES and (v != int(v) or abs(v) >= 2**31):
            raise ValueError(f"{at(field_name)}: {label} = {v} must be a whole number for frame "
                             f"{frame_name(frame)} (MISSION_ITEM_INT carries it as an int32)")
    if frame in LOCAL_FRAMES:
        return round(x * 1e4), round(y * 1e4)
    return int(x), int(y)


def frame_name(frame: int) -> str:
    entry = M.enums["MAV_FRAME"].get(frame)
    return entry.name.removeprefix("MAV_FRAME_") if entry else str(frame)


def _item(at: Callable[[str], str], command, frame, params, autocontinue) -> MissionItem:
    """Validate one item's values (already numbers or NaN) and build it; `at(field)` says where a field is
    ("command", "frame", "param1" … "param7")."""
    if isinstance(command, bool) or not isinstance(command, int) or not 0 <= command <= 65535:
        raise ValueError(f"{at('command')}: expected a MAV_CMD number (0 … 65535), got {command!r}")
    if isinstance(frame, bool) or not isinstance(frame, int) or frame not in KNOWN_FRAMES:
        raise ValueError(f"{at('frame')}: expected a MAV_FRAME number, got {frame!r}")
    p = [float(v) for v in params]
    for i in range(4):
        if math.isinf(p[i]):  # NaN is MAVLink's "unset"; infinity is not
            raise ValueError(f"{at(f'param{i + 1}')}: expected a finite number or NaN, got {p[i]}")
    for i in (0, 1, 2, 3, 6):
        if math.isfinite(p[i]) and abs(p[i]) > FLOAT32_MAX:
            raise ValueError(f"{at(f'param{i + 1}')}: {p[i]:g} is beyond what MISSION_ITEM_INT's float32 "
                             f"carries (±{FLOAT32_MAX:.4g})")
    if frame in GLOBAL_FRAMES or frame in LOCAL_FRAMES:
        x, y = _x_y(frame, p[4], p[5], at)
    else:  # no position: unset parameters are zero
        x, y = _x_y(frame, 0.0 if math.isnan(p[4]) else p[4], 0.0 if math.isnan(p[5]) else p[5], at)
        if math.isnan(p[6]):
            p[6] = 0.0
    if not math.isfinite(p[6]):
        raise ValueError(f"{at('param7')}: expected a finite altitude (z), got {p[6]}")
    return MissionItem(command, frame, p[0], p[1], p[2], p[3], x, y, p[6], bool(autocontinue))


# --- .plan (JSON) -------------------------------------------------------------------------------------------
# Faults are said at the field's path in the file, e.g. "m.plan: mission.items[3].doJumpId: expected an integer,
# got []" (items counted from 0, as the JSON has them; params[4] is param5).

_PLAN_FIELDS = {"command": "command", "frame": "frame", **{f"param{k}": f"params[{k - 1}]" for k in range(1, 8)}}


def _number(v, where: str) -> float:
    if v is None:
        return math.nan  # QGroundControl writes NaN as null
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{where}: expected a number or null, got {v!r}")
    try:
        return float(v)
    except OverflowError:  # a JSON integer past a double's range
        raise ValueError(f"{where}: expected a number, got an integer of {len(str(abs(v)))} digits") from None


def _key(d: dict, key: str, where: str):
    if key not in d:
        raise ValueError(f"{where}: missing \"{key}\"")
    return d[key]


def _kind(v) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "true/false"}.get(type(v), repr(v))


def parse_plan(text: str, source: str = "<plan>") -> Mission:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{source}: not a JSON .plan file: {e.msg} at line {e.lineno}, column {e.colno}") \
            from None
    except RecursionError:
        raise ValueError(f"{source}: not a .plan file: JSON nested too deeply") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: a .plan file is a JSON object, not {type(doc).__name__}")
    if doc.get("fileType") != "Plan":
        raise ValueError(f"{source}: fileType is {doc.get('fileType')!r}, expected \"Plan\"")
    if doc.get("version") != PLAN_VERSION or isinstance(doc.get("version"), bool):
        raise ValueError(f"{source}: plan version {doc.get('version')!r} is not supported (only {PLAN_VERSION})")
    mission = _key(doc, "mission", source)
    if not isinstance(mission, dict):
        raise ValueError(f"{source}: mission: expected an object, got {_kind(mission)}")
    if mission.get("version") != MISSION_VERSION or isinstance(mission.get("version"), bool):
        raise ValueError(f"{source}: mission version {mission.get('version')!r} is not supported "
                         f"(only {MISSION_VERSION})")
    raw_items = _key(mission, "items", f"{source}: mission")
    if not isinstance(raw_items, list):
        raise ValueError(f"{source}: mission.items: expected a list, got {_kind(raw_items)}")
    home = _planned_home(mission, source)

    complex_items = [f"mission.items[{i}] ({it.get('complexItemType', '?')})" for i, it in enumerate(raw_items)
                     if isinstance(it, dict) and it.get("type") == "ComplexItem"]
    if complex_items:
        raise ValueError(f"{source}: unsupported ComplexItem(s): {', '.join(complex_items)} — only SimpleItems "
                         "can be flown; in QGroundControl, save a copy with the pattern converted to waypoints")
    items, jump_ids, jumps = [], {}, []
    for i, it in enumerate(raw_items):
        base = f"{source}: mission.items[{i}]"
        if not isinstance(it, dict):
            raise ValueError(f"{base}: expected an object, got {_kind(it)}")
        kind = _key(it, "type", base)
        if kind != "SimpleItem":
            raise ValueError(f"{base}.type: expected \"SimpleItem\", got {kind!r}")
        command = _key(it, "command", base)
        frame = _key(it, "frame", base)
        params = _key(it, "params", base)
        if not isinstance(params, list) or len(params) != 7:
            raise ValueError(f"{base}.params: expected a list of 7 numbers, got {params!r}")
        params = [_number(v, f"{base}.params[{k}]") for k, v in enumerate(params)]
        auto = it.get("autoContinue", True)
        if not isinstance(auto, bool):
            raise ValueError(f"{base}.autoContinue: expected true or false, got {auto!r}")
        item = _item(lambda name, base=base: f"{base}.{_PLAN_FIELDS[name]}", command, frame, params, auto)
        if "doJumpId" in it:
            jump_id = it["doJumpId"]
            if isinstance(jump_id, bool) or not isinstance(jump_id, int):
                raise ValueError(f"{base}.doJumpId: expected an integer, got {jump_id!r}")
            if jump_id in jump_ids:
                raise ValueError(f"{base}.doJumpId: {jump_id} is mission.items[{jump_ids[jump_id]}]'s too")
            jump_ids[jump_id] = len(items)
        if command == DO_JUMP:
            jumps.append((len(items), f"{base}.params[0]"))
        items.append(item)
    for index, where in jumps:  # param1 names a doJumpId; the vehicle wants the target's seq
        target = items[index].param1
        seq = jump_ids.get(int(target)) if math.isfinite(target) and target == int(target) else None
        if seq is None:
            raise ValueError(f"{where}: DO_JUMP to doJumpId {target:g}: no item has that doJumpId")
        items[index] = replace(items[index], param1=float(seq))
    fence = _geofence(doc.get("geoFence"), source)
    rally = _rally_points(doc.get("rallyPoints"), source)
    return Mission(_counted(items, f"{source}: mission.items"), home, source, fence=fence, rally=rally,
                   has_fence_rally=True)


# --- geoFence and rallyPoints: QGroundControl's GeoFenceController / RallyPointController JSON ----------------
# geoFence {"version": 2, "polygons": [{"version": 1, "inclusion": bool, "polygon": [[lat, lon], …]}],
#           "circles": [{"version": 1, "inclusion": bool, "circle": {"center": [lat, lon], "radius": m}}],
#           "breachReturn": [lat, lon, alt] (optional)}
# rallyPoints {"version": 2, "points": [[lat, lon, alt above home], …]}
# As QGroundControl's GeoFenceManager / RallyPointManager upload them: one item per polygon vertex, param1 the
# polygon's vertex count; a circle's param1 its radius; the breach return point and rally points with altitude.

FENCE_FRAME = M.MAV_FRAME_GLOBAL_INT  # a fence has no altitude; QGroundControl sends it in a global frame
RALLY_FRAME = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT  # QGroundControl's rally altitudes are above home
FENCE_VERSION, RALLY_VERSION = 2, 2


def _point(v, where: str, n: int) -> tuple[float, ...]:
    """[lat, lon] (n = 2) or [lat, lon, alt] (n = 3), range-checked."""
    if not isinstance(v, list) or len(v) != n:
        raise ValueError(f"{where}: expected [latitude, longitude{', altitude' if n == 3 else ''}], got {v!r}")
    p = tuple(_number(x, f"{where}[{k}]") for k, x in enumerate(v))
    _x_y(M.MAV_FRAME_GLOBAL, p[0], p[1], lambda name: f"{where}[{int(name[-1]) - 5}]")
    if n == 3 and not (math.isfinite(p[2]) and abs(p[2]) <= FLOAT32_MAX):  # z is a float32 on the wire
        raise ValueError(f"{where}[2]: expected a finite altitude, got {p[2]}")
    return p


def _section(doc, name: str, version: int, source: str):
    if doc is None:
        return None
    where = f"{source}: {name}"
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: expected an object, got {_kind(doc)}")
    if doc.get("version") != version or isinstance(doc.get("version"), bool):
        raise ValueError(f"{where}: version {doc.get('version')!r} is not supported (only {version})")
    return where


def _inclusion(entry: dict, where: str) -> bool:
    inc = entry.get("inclusion", True)
    if not isinstance(inc, bool):
        raise ValueError(f"{where}.inclusion: expected true or false, got {inc!r}")
    return inc


def _geofence(doc, source: str) -> list[MissionItem]:
    where = _section(doc, "geoFence", FENCE_VERSION, source)
    if where is None:
        return []
    out: list[MissionItem] = []
    polygons, circles = doc.get("polygons", []), doc.get("circles", [])
    for key, entries in (("polygons", polygons), ("circles", circles)):
        if not isinstance(entries, list):
            raise ValueError(f"{where}.{key}: expected a list, got {_kind(entries)}")
    for i, poly in enumerate(polygons):
        at = f"{where}.polygons[{i}]"
        if not isinstance(poly, dict):
            raise ValueError(f"{at}: expected an object, got {_kind(poly)}")
        cmd = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if _inclusion(poly, at) else \
            M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        vertices = _key(poly, "polygon", at)
        if not isinstance(vertices, list):
            raise ValueError(f"{at}.polygon: expected a list of [latitude, longitude], got {_kind(vertices)}")
        for k, v in enumerate(vertices):  # too few vertices, or crossing edges, are the vehicle's to refuse
            lat, lon = _point(v, f"{at}.polygon[{k}]", 2)
            out.append(MissionItem(cmd, FENCE_FRAME, float(len(vertices)), x=round(lat * 1e7), y=round(lon * 1e7)))
    for i, circ in enumerate(circles):
        at = f"{where}.circles[{i}]"
        if not isinstance(circ, dict):
            raise ValueError(f"{at}: expected an object, got {_kind(circ)}")
        cmd = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if _inclusion(circ, at) else M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        c = _key(circ, "circle", at)
        if not isinstance(c, dict):
            raise ValueError(f"{at}.circle: expected an object, got {_kind(c)}")
        lat, lon = _point(_key(c, "center", f"{at}.circle"), f"{at}.circle.center", 2)
        radius = _number(_key(c, "radius", f"{at}.circle"), f"{at}.circle.radius")
        if not (math.isfinite(radius) and abs(radius) <= FLOAT32_MAX):  # param1 is a float32 on the wire
            raise ValueError(f"{at}.circle.radius: expected a finite radius, got {radius}")
        out.append(MissionItem(cmd, FENCE_FRAME, radius, x=round(lat * 1e7), y=round(lon * 1e7)))
    if doc.get("breachReturn") is not None:
        lat, lon, alt = _point(doc["breachReturn"], f"{where}.breachReturn", 3)
        out.append(MissionItem(M.MAV_CMD_NAV_FENCE_RETURN_POINT, RALLY_FRAME, x=round(lat * 1e7),
                               y=round(lon * 1e7), z=alt))
    return _counted(out, f"{where}")


def _rally_points(doc, source: str) -> list[MissionItem]:
    where = _section(doc, "rallyPoints", RALLY_VERSION, source)
    if where is None:
        return []
    points = doc.get("points", [])
    if not isinstance(points, list):
        raise ValueError(f"{where}.points: expected a list, got {_kind(points)}")
    out = []
    for i, p in enumerate(points):
        lat, lon, alt = _point(p, f"{where}.points[{i}]", 3)
        out.append(MissionItem(M.MAV_CMD_NAV_RALLY_POINT, RALLY_FRAME, x=round(lat * 1e7), y=round(lon * 1e7), z=alt))
    return _counted(out, f"{where}.points")


def fence_areas(items: list[MissionItem]) -> list[tuple]:
    """FENCE items back as areas: ("polygon", inclusion, [(lat, lon), …]) and ("circle", inclusion, (lat, lon),
    radius_m), consecutive vertices of one command grouped by their param1 count (as PX4's geofence reads them)."""
    out, i = [], 0
    while i < len(items):
        it = items[i]
        lat, lon = it.x / 1e7, it.y / 1e7
        if it.command in (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            n = max(int(it.param1), 1)
            group = [(v.x / 1e7, v.y / 1e7) for v in items[i:i + n] if v.command == it.command]
            out.append(("polygon", it.command == M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, group))
            i += len(group)
            continue
        if it.command in (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            out.append(("circle", it.command == M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, (lat, lon), it.param1))
        i += 1
    return out


def _counted(items: list, where: str) -> list:
    if len(items) > MAX_ITEMS:
        raise ValueError(f"{where}: {len(items)} items, more than MISSION_COUNT carries ({MAX_ITEMS})")
    return items


def _planned_home(mission: dict, source: str) -> tuple[float, float, float] | None:
    h = mission.get("plannedHomePosition")
    if h is None:
        return None
    where = f"{source}: mission.plannedHomePosition"
    if not isinstance(h, list) or len(h) != 3:
        raise ValueError(f"{where}: expected [latitude, longitude, altitude], got {h!r}")
    lat, lon, alt = (_number(v, f"{where}[{k}]") for k, v in enumerate(h))
    _x_y(M.MAV_FRAME_GLOBAL, lat, lon, lambda name: f"{where}[{int(name[-1]) - 5}]")  # range and NaN checks
    if not math.isfinite(alt):
        raise ValueError(f"{where}[2]: expected a finite altitude, got {alt}")
    return lat, lon, alt


def format_plan(mission: Mission) -> str:
    def num(v: float):
        return None if math.isnan(v) else v

    items = []
    seq_to_id = {i: i + 1 for i in range(len(mission.items))}  # QGroundControl's doJumpId: 1-based
    for i, it in enumerate(mission.items):
        params = list(it.params)
        if it.command == DO_JUMP:
            params[0] = seq_to_id.get(int(params[0]), params[0])
        entry = {"type": "SimpleItem", "autoContinue": it.autocontinue, "command": it.command,
                 "doJumpId": seq_to_id[i], "frame": it.frame, "params": [num(p) for p in params]}
        items.append(entry)
    polygons, circles = [], []
    for area in fence_areas(mission.fence):
        if area[0] == "polygon":
            polygons.append({"inclusion": area[1], "polygon": [list(v) for v in area[2]], "version": 1})
        else:
            circles.append({"circle": {"center": list(area[2]), "radius": area[3]}, "inclusion": area[1],
                            "version": 1})
    fence_doc = {"circles": circles, "polygons": polygons, "version": FENCE_VERSION}
    ret = [it for it in mission.fence if it.command == M.MAV_CMD_NAV_FENCE_RETURN_POINT]
    if ret:
        fence_doc["breachReturn"] = [ret[0].x / 1e7, ret[0].y / 1e7, ret[0].z]
    doc = {"fileType": "Plan", "groundStation": "flightstack", "version": PLAN_VERSION,
           "geoFence": fence_doc,
           "rallyPoints": {"points": [[r.x / 1e7, r.y / 1e7, r.z] for r in mission.rally], "version": RALLY_VERSION},
           "mission": {"version": MISSION_VERSION, "firmwareType": M.MAV_AUTOPILOT_PX4,
                       "vehicleType": M.MAV_TYPE_QUADROTOR, "cruiseSpeed": 15, "hoverSpeed": 5,
                       "globalPlanAltitudeMode": 1,
                       "plannedHomePosition": list(mission.home) if mission.home else None,
                       "items": items}}
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


# --- QGC WPL 110 / 120 (text) -------------------------------------------------------------------------------

def parse_wpl(text: str, source: str = "<wpl>") -> Mission:
    lines = text.splitlines()
    header = lines[0].strip() if lines else ""
    if header not in ("QGC WPL 110", "QGC WPL 120"):
        raise ValueError(f"{source}: line 1: header {header[:40]!r} is not \"QGC WPL 110\"")
    has_home = header == "QGC WPL 110"
    items, home, expect = [], None, 0
    for n, line in enumerate(lines[1:], start=2):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        where = f"{source}: line {n}"
        fields = s.split("\t") if "\t" in s else s.split()
        fields = [f.strip() for f in fields]
        if len(fields) != 12:
            raise ValueError(f"{where}: {len(fields)} fields, expected 12 (seq current frame command p1 p2 p3 p4 "
                             "x y z autocontinue, tab-separated)")
        try:
            seq, current, frame, command, autocontinue = (int(fields[k]) for k in (0, 1, 2, 3, 11))
        except ValueError:
            raise ValueError(f"{where}: seq, current, frame, command and autocontinue must be whole numbers: "
                             f"{s!r}") from None
        try:
            params = [float(f) for f in fields[4:11]]
        except ValueError:
            raise ValueError(f"{where}: p1 … p4, x, y, z must be numbers: {s!r}") from None
        if seq != expect:
            raise ValueError(f"{where}: seq {seq}, expected {expect}")
        expect += 1
        if autocontinue not in (0, 1) or current not in (0, 1):
            raise ValueError(f"{where}: current and autocontinue must be 0 or 1")
        if has_home and seq == 0:
            lat, lon, alt = params[4:7]
            if lat == 0.0 and lon == 0.0:
                home = None  # a placeholder home (Mission Planner writes one before it knows home)
            else:
                x_y_as_int(M.MAV_FRAME_GLOBAL, lat, lon, f"{where} (home)")
                if not math.isfinite(alt):
                    raise ValueError(f"{where} (home): altitude is {alt}")
                home = (lat, lon, alt)
            continue
        items.append(_item(lambda name, where=where: where, command, frame, params, autocontinue))
    notes = []
    if has_home:
        notes.append("line 0 (seq 0) is home, not a mission item (as QGroundControl reads WPL 110 for PX4)")
        for i, it in enumerate(items):  # DO_JUMP targets counted home as seq 0
            if it.command == DO_JUMP:
                whole = math.isfinite(it.param1) and it.param1 == int(it.param1)
                target = int(it.param1) - 1 if whole else -1
                if not 0 <= target < len(items):
                    raise ValueError(f"{source}: DO_JUMP (item {i + 1}) to seq {it.param1:g}: no such item "
                                     "(seq 0 is home)")
                items[i] = replace(it, param1=float(target))
    return Mission(_counted(items, source), home, source, notes)


def _fmt(v: float) -> str:
    return "nan" if math.isnan(v) else repr(float(v))


def format_wpl(mission: Mission) -> str:
    """QGC WPL 110 with home on line 0 (zeros when unknown)."""
    lat, lon, alt = mission.home or (0.0, 0.0, 0.0)
    out = ["QGC WPL 110", "\t".join(["0", "1", "0", "16", "0", "0", "0", "0", f"{lat:.7f}", f"{lon:.7f}",
                                     _fmt(alt), "1"])]
    for i, it in enumerate(mission.items, start=1):
        p = list(it.params)
        if it.command == DO_JUMP:
            p[0] = p[0] + 1
        xy = [f"{v:.7f}" for v in p[4:6]] if it.is_global else [_fmt(v) for v in p[4:6]]
        out.append("\t".join([str(i), "0", str(it.frame), str(it.command), *(_fmt(v) for v in p[:4]), *xy,
                              _fmt(p[6]), str(int(it.autocontinue))]))
    return "\n".join(out) + "\n"


# --- files --------------------------------------------------------------------------------------------------

def parse(text: str, source: str) -> Mission:
    """A .plan (JSON object) or a WPL file, told apart by content. Every fault is a ValueError naming the file and
    the field (a user's file is input, never a reason for a traceback)."""
    if text.lstrip().startswith("QGC WPL"):
        return _guarded(parse_wpl, text, source)
    if text.lstrip().startswith("{") or source.endswith(".plan"):
        return _guarded(parse_plan, text, source)
    first = text.lstrip().splitlines()[0][:40] if text.strip() else ""
    raise ValueError(f"{source}: line 1: {first!r}: neither a QGroundControl .plan (JSON) nor a "
                     "\"QGC WPL 110\" waypoint file")


def _guarded(parser, text: str, source: str) -> Mission:
    """The parser's own checks name the field; a fault they missed is still said, as a fault of the file."""
    try:
        return parser(text, source)
    except ValueError:
        raise
    except (TypeError, OverflowError, RecursionError, AttributeError, KeyError, IndexError) as e:
        raise ValueError(f"{source}: cannot be read as a mission: {type(e).__name__}: {e}") from None


def load(path) -> Mission:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a text file ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read: {e.strerror}") from None
    return parse(text, str(path))


def save(path, mission: Mission) -> None:
    """Write as .plan when the name ends in .plan, else as QGC WPL 110."""
    path = Path(path)
    path.write_text(format_plan(mission) if path.suffix == ".plan" else format_wpl(mission), encoding="utf-8")
