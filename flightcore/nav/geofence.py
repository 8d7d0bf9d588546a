"""The uploaded geofence as pure geometry in the local NWU frame of home (m), PX4's way
(src/modules/navigator/geofence.cpp, navigator_main.cpp `geofence_breach_check`,
GeofenceBreachAvoidance/geofence_breach_avoidance.cpp).

A fence is polygons and circles, each an inclusion or an exclusion area. As PX4's `isInsidePolygonOrCircle`
does, a point is inside the fence when it is inside EVERY inclusion area and outside every exclusion area (PX4
ANDs the areas); an empty fence takes every point. The polygon test is PX4's PNPOLY, the circle test
`dx² + dy² < r²`. Areas have no altitude: PX4 ignores a fence item's altitude.

The checks of an upload (mission type FENCE, item by item: `item_problem`; the whole list: `parse`) are what
PX4's mavlink_mission.cpp refuses plus what its PNPOLY silently gets wrong:
- a command other than the fence commands → MAV_MISSION_UNSUPPORTED; a frame other than the global ones →
  MAV_MISSION_UNSUPPORTED_FRAME (PX4's parse_mavlink_mission_item);
- a latitude/longitude off Earth → MAV_MISSION_INVALID_PARAM5_X / _PARAM6_Y;
- a polygon vertex with param1 (the polygon's vertex count) < 3 → MAV_MISSION_ERROR, as PX4 ("Fence: too few
  vertices");
- a vertex whose count or kind differs from its polygon's first vertex, or a polygon cut short by another area
  or by the end of the list → MAV_MISSION_ERROR (PX4 would read the items as a different polygon);
- a polygon whose edges cross (or that has no area) → MAV_MISSION_ERROR (PX4 takes it; PNPOLY then answers
  nonsense inside);
- a circle radius ≤ 0 or not finite → MAV_MISSION_INVALID_PARAM1 (PX4 takes it; an inclusion circle of 0 m
  would be breached everywhere).

GF_PREDICT (`predicted_point`): PX4 tests the point the vehicle would stop at — the current position moved along
the horizontal velocity by the multicopter braking distance (a jerk-limited stop from the current speed,
starting at the largest acceleration, plus the distance flown in one 0.2 s check interval) and vertically by
the vertical braking distance; the fence, GF_MAX_HOR_DIST and GF_MAX_VER_DIST are then tested at that point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightcore.nav import bounds
from flightmath.frames import ned_to_nwu
from flightmath.geo import Home, geodetic_to_ned
from flightproto import mission_items as MI

# MAV_CMD of the fence items (the common dialect's numbers; tests/unit/test_geofence.py holds them to pymavlink's)
FENCE_RETURN_POINT = 5000
POLYGON_INCLUSION = 5001
POLYGON_EXCLUSION = 5002
CIRCLE_INCLUSION = 5003
CIRCLE_EXCLUSION = 5004
POLYGONS = (POLYGON_INCLUSION, POLYGON_EXCLUSION)
CIRCLES = (CIRCLE_INCLUSION, CIRCLE_EXCLUSION)
FENCE_COMMANDS = (FENCE_RETURN_POINT, *POLYGONS, *CIRCLES)
GLOBAL_FRAMES = (MI.MAV_FRAME_GLOBAL, MI.MAV_FRAME_GLOBAL_INT, MI.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 MI.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
MAV_MISSION_ERROR = MI.MAV_MISSION_ERROR
MAX_FENCE_ITEMS = 256  # a fence this vehicle stores (PX4: DM_KEY_FENCE_POINTS_MAX)

# The braking model of GF_PREDICT reads MPC_ACC_HOR, MPC_ACC_UP_MAX and MPC_ACC_DOWN_MAX from the settings;
# MPC_ACC_HOR_MAX is no parameter here: PX4's default. MPC_JERK_AUTO from the settings (its default here).
ACC_HOR_MPS2, ACC_HOR_MAX_MPS2, JERK_AUTO_MPS3 = 3.0, 5.0, 4.0
ACC_UP_MAX_MPS2, ACC_DOWN_MAX_MPS2 = 4.0, 3.0
CHECK_INTERVAL_S = 0.2  # navigator's GEOFENCE_CHECK_INTERVAL_US


@dataclass(frozen=True, slots=True)
class Polygon:
    vertices: tuple[tuple[float, float], ...]  # NWU x, y (m)
    inclusion: bool

    def inside(self, x: float, y: float) -> bool:
        """PNPOLY (W. R. Franklin), as PX4's insidePolygon; a point on an edge may fall either way."""
        c = False
        v = self.vertices
        j = len(v) - 1
        for i in range(len(v)):
            (xi, yi), (xj, yj) = v[i], v[j]
            if (yi >= y) != (yj >= y) and x <= (xj - xi) * (y - yi) / (yj - yi) + xi:
                c = not c
            j = i
        return c


@dataclass(frozen=True, slots=True)
class Circle:
    center: tuple[float, float]  # NWU x, y (m)
    radius_m: float
    inclusion: bool

    def inside(self, x: float, y: float) -> bool:
        dx, dy = x - self.center[0], y - self.center[1]
        return dx * dx + dy * dy < self.radius_m * self.radius_m


@dataclass(frozen=True, slots=True)
class Fence:
    areas: tuple = ()  # Polygon and Circle

    def __bool__(self) -> bool:
        return bool(self.areas)

    def contains(self, x: float, y: float) -> bool:
        """Inside every inclusion area and outside every exclusion area (PX4's isInsidePolygonOrCircle)."""
        return all(a.inside(x, y) == a.inclusion for a in self.areas)

    def without_areas_excluding(self, points: list[tuple[float, float]]) -> tuple[Fence, int]:
        """The fence without the areas a point of `points` breaches, and how many were dropped: PX4's navigator
        discards an area that does not hold home ("Geofence invalid, doesn't contain Home position"), and in
        flight one that does not hold the vehicle (checkHomeRequirementsForGeofence, ...CurrentPosition...)."""
        kept = tuple(a for a in self.areas if all(a.inside(x, y) == a.inclusion for x, y in points))
        return Fence(kept), len(self.areas) - len(kept)


NO_FENCE = Fence()


# --- the upload's checks -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Problem:
    result: int  # MAV_MISSION_RESULT
    reason: str


def _xy(w, home: Home) -> tuple[float, float]:
    x, y, _ = ned_to_nwu(geodetic_to_ned(home, w.x / 1e7, w.y / 1e7, home.alt_m))
    return x, y


def _polygon_start(before: list) -> tuple[int, int]:
    """→ (index where the polygon in progress began, vertices still missing), or (-1, 0) when none is open."""
    i = 0
    while i < len(before):
        w = before[i]
        if w.command in POLYGONS:
            n = _count(w)
            if i + n > len(before):
                return i, i + n - len(before)
            i += n
        else:
            i += 1
    return -1, 0


def _count(w) -> int:
    return int(w.param1 + 0.5) if math.isfinite(w.param1) and w.param1 >= 0 else 0  # as PX4 rounds it


def item_problem(w, before: list, home: Home) -> Problem | None:
    """Why fence item `w` cannot follow the items `before` it (the upload so far), or None."""
    where = f"fence item {w.seq}"
    if w.command not in FENCE_COMMANDS:
        return Problem(MI.MAV_MISSION_UNSUPPORTED, f"{where}: command {w.command} is not a fence item")
    if w.frame not in GLOBAL_FRAMES:
        return Problem(MI.MAV_MISSION_UNSUPPORTED_FRAME, f"{where}: frame {w.frame} not supported")
    if problem := bounds.latitude(w.x / 1e7):
        return Problem(MI.MAV_MISSION_INVALID_PARAM5_X, f"{where}: {problem}")
    if problem := bounds.longitude(w.y / 1e7):
        return Problem(MI.MAV_MISSION_INVALID_PARAM6_Y, f"{where}: {problem}")
    start, missing = _polygon_start(before)
    if missing:
        first = before[start]
        if w.command != first.command or _count(w) != _count(first):
            return Problem(MAV_MISSION_ERROR, f"{where}: the polygon from item {start} has {_count(first)} "
                                              f"vertices; {missing} still missing")
        if missing == 1:  # the polygon is complete: it must be a simple one
            vertices = [_xy(v, home) for v in before[start:]] + [_xy(w, home)]
            if problem := polygon_problem(vertices):
                return Problem(MAV_MISSION_ERROR, f"fence polygon of items {start}-{w.seq}: {problem}")
        return None
    if w.command in POLYGONS:
        n = _count(w)
        if not (math.isfinite(w.param1) and n >= 3):
            return Problem(MAV_MISSION_ERROR, f"{where}: a polygon of {w.param1:g} vertices; at least 3")
    if w.command in CIRCLES and not (math.isfinite(w.param1) and w.param1 > 0.0):
        return Problem(MI.MAV_MISSION_INVALID_PARAM1, f"{where}: circle radius {w.param1:g} m is not > 0")
    return None


def polygon_problem(v: list[tuple[float, float]]) -> str | None:
    """Why a closed polygon (NWU vertices) is not a simple one: two edges that cross, or no area. A vertex repeated
    next to itself (a closed ring's last one, as GeoJSON writes it) is no edge: dropped here (PNPOLY skips it too)."""
    v = [p for i, p in enumerate(v) if p != v[i - 1]] or v[:1]
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        for j in range(i + 1, n):
            if j == i or (j + 1) % n == i or j == (i + 1) % n:
                continue  # neighbouring edges share a vertex
            if _segments_cross(a, b, v[j], v[(j + 1) % n]):
                return f"edges {i}-{(i + 1) % n} and {j}-{(j + 1) % n} cross"
    area2 = sum(v[i][0] * v[(i + 1) % n][1] - v[(i + 1) % n][0] * v[i][1] for i in range(n))
    if abs(area2) < 1e-6:
        return "it has no area"
    return None


def _orient(p, q, r) -> float:
    return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])


def _segments_cross(a, b, c, d) -> bool:
    """Do segments ab and cd meet (touching counts: a vertex on another edge makes the polygon not simple)?"""
    d1, d2, d3, d4 = _orient(c, d, a), _orient(c, d, b), _orient(a, b, c), _orient(a, b, d)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True

    def on(p, q, r):  # r on segment pq, given collinear
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])

    eps = 1e-9
    return ((abs(d1) < eps and on(c, d, a)) or (abs(d2) < eps and on(c, d, b))
            or (abs(d3) < eps and on(a, b, c)) or (abs(d4) < eps and on(a, b, d)))


def parse(wires: list, home: Home) -> tuple[Fence | None, Problem | None]:
    """A whole uploaded fence list → (Fence, None) or (None, the first problem). Return points are kept on the
    list (a download gives them back) and, as in PX4, not flown."""
    if len(wires) > MAX_FENCE_ITEMS:
        return None, Problem(MI.MAV_MISSION_NO_SPACE, f"fence of {len(wires)} items: at most {MAX_FENCE_ITEMS}")
    for i, w in enumerate(wires):
        if problem := item_problem(w, wires[:i], home):
            return None, problem
    start, missing = _polygon_start(wires)
    if missing:
        return None, Problem(MAV_MISSION_ERROR, f"fence polygon from item {start}: {missing} vertices missing")
    areas, i = [], 0
    while i < len(wires):
        w = wires[i]
        if w.command in POLYGONS:
            n = _count(w)
            areas.append(Polygon(tuple(_xy(v, home) for v in wires[i:i + n]), w.command == POLYGON_INCLUSION))
            i += n
            continue
        if w.command in CIRCLES:
            areas.append(Circle(_xy(w, home), float(w.param1), w.command == CIRCLE_INCLUSION))
        i += 1
    return Fence(tuple(areas)), None


# --- in flight ----------------------------------------------------------------------------------------------


def braking_distance_m(speed_mps: float, accel0_mps2: float, accel_mps2: float, jerk_mps3: float) -> float:
    """The distance a jerk-limited stop from `speed_mps` covers, starting at acceleration `accel0_mps2` (still
    speeding up, PX4's assumption for the delay) and braking at most at `accel_mps2` — the end position of PX4's
    VelocitySmoothing from (accel0, speed) to rest, in closed form."""
    v = abs(speed_mps)
    if v == 0.0 and accel0_mps2 == 0.0:
        return 0.0
    j, a0 = jerk_mps3, accel0_mps2
    peak = math.sqrt(j * v + 0.5 * a0 * a0)  # the braking needed if it never saturates
    hold_s = 0.0
    if peak > accel_mps2:
        peak = accel_mps2
        hold_s = (v + a0 * a0 / (2 * j) - peak * peak / j) / peak
    x, vel, acc = 0.0, v, a0
    for jerk, t in ((-j, (a0 + peak) / j), (0.0, hold_s), (j, peak / j)):
        x += vel * t + acc * t * t / 2 + jerk * t ** 3 / 6
        vel += acc * t + jerk * t * t / 2
        acc += jerk * t
    return x


def predicted_point(pos: tuple[float, float, float], vel: tuple[float, float, float], acc_hor: float = ACC_HOR_MPS2,
                    acc_up: float = ACC_UP_MAX_MPS2, acc_down: float = ACC_DOWN_MAX_MPS2,
                    jerk: float = JERK_AUTO_MPS3) -> tuple[float, float, float]:
    """Where GF_PREDICT tests the fence: ahead along the horizontal velocity by the multicopter braking distance
    (plus one check interval flown), and up or down by the vertical one (navigator_main.cpp)."""
    vx, vy, vz = vel
    speed = math.hypot(vx, vy)
    ahead = braking_distance_m(speed, max(acc_hor, ACC_HOR_MAX_MPS2), acc_hor, jerk) \
        + CHECK_INTERVAL_S * speed
    climb_brake = acc_down if vz > 0 else acc_up
    up = braking_distance_m(vz, max(acc_up, acc_down), climb_brake, jerk) + CHECK_INTERVAL_S * abs(vz)
    ux, uy = (vx / speed, vy / speed) if speed > 0 else (0.0, 0.0)
    sign = (vz > 0) - (vz < 0)  # matrix::sign: at rest no vertical offset
    return pos[0] + ux * ahead, pos[1] + uy * ahead, pos[2] + sign * up


def breached(fence: Fence, pos, vel, home, s) -> bool:
    """Is the vehicle (NWU position and velocity) outside the fence — the uploaded areas, and with GF_PREDICT the
    distance limits too, at the predicted point (without it, the failsafe row tests the limits at the position).
    `s`: the FlightSettings (GF_PREDICT, GF_MAX_HOR_DIST, GF_MAX_VER_DIST, MPC_ACC_HOR/_UP_MAX/_DOWN_MAX,
    MPC_JERK_AUTO)."""
    if not s.fence_predict:
        return not fence.contains(pos[0], pos[1])
    x, y, z = predicted_point(pos, vel, s.acc_hor_mps2, s.acc_up_mps2, s.acc_down_mps2, s.jerk_auto_mps3)
    return (not fence.contains(x, y)
            or (s.fence_radius_m > 0 and math.hypot(x - home[0], y - home[1]) > s.fence_radius_m)
            or (s.fence_height_m > 0 and z - home[2] > s.fence_height_m))


def target_problem(fence: Fence, xy: tuple[float, float], action: int | None = None) -> str | None:
    """Why a target (NWU) may not be flown to: outside the uploaded fence. For DO_REPOSITION and offboard
    positions (`action` = GF_ACTION) only while GF_ACTION acts, as PX4's `geofence_allows_position` (0 none and
    1 warning let it through); for mission items (`action` None) always, as PX4's feasibility checker."""
    if not fence or action in (0, 1) or fence.contains(*xy):
        return None
    return "outside the geofence"
