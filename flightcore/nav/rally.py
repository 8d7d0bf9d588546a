"""Rally points (mission type RALLY, MAV_CMD_NAV_RALLY_POINT) and where a return goes, as PX4's RTL picks its
destination by RTL_TYPE (src/modules/navigator/rtl.cpp `findRtlDestination`, rtl_params):

- 0 (PX4's default): the closest of home and the rally points, flown directly;
- 1: the closest rally point (or the mission's landing, when the mission has one), home only when there is
  neither;
- 3: the closest of home, the mission's landing and the rally points;
- 5: the closest rally point only (home when there is none);
- 2 and 4 (return along the mission path) and 6 (home if the battery allows) are flown as 0 here: the path
  returns belong to the mission executor, and without a battery-time estimate PX4's 6 is 0 too.

As PX4: a rally point within 10 m of home is not a destination of its own (MAX_DIST_FROM_HOME_FOR_LAND_APPROACHES;
RTL_TYPE 5 excepted), and one wins only when it is at least 2 m nearer than the best so far (MIN_DIST_THRESHOLD).
Distances are horizontal, from where the vehicle is. The mission's landing (`mission_landing`: the commander passes
MissionExecutor.mission_landing, the NAV_LAND after a DO_LAND_START) is flown to directly; PX4 follows the mission's
landing pattern from the DO_LAND_START.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightcore.nav import bounds
from flightmath.frames import ned_to_nwu
from flightmath.geo import Home, geodetic_to_ned
from flightproto import mission_items as MI

RALLY_POINT = 5100  # MAV_CMD_NAV_RALLY_POINT
GLOBAL_FRAMES = (MI.MAV_FRAME_GLOBAL, MI.MAV_FRAME_GLOBAL_INT, MI.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 MI.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
RELATIVE_FRAMES = (MI.MAV_FRAME_GLOBAL_RELATIVE_ALT, MI.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
MAX_RALLY_POINTS = 64
NEAR_HOME_M = 10.0  # PX4's MAX_DIST_FROM_HOME_FOR_LAND_APPROACHES
BETTER_BY_M = 2.0  # PX4's MIN_DIST_THRESHOLD


@dataclass(frozen=True, slots=True)
class Problem:
    result: int  # MAV_MISSION_RESULT
    reason: str


def item_problem(w, home: Home | None = None, fence_hor_m: float = 0.0, fence_ver_m: float = 0.0) -> Problem | None:
    """Why one uploaded rally item is refused, or None. With `home` (the local origin) a point is also held to the
    bounds a mission item is held to (flightcore.nav.bounds: within MAX_DISTANCE_M / GF_MAX_HOR_DIST of home and
    under the ceiling), as a return flies to it; below home is allowed (a rally point down the hill)."""
    where = f"rally item {w.seq}"
    if w.command != RALLY_POINT:
        return Problem(MI.MAV_MISSION_UNSUPPORTED, f"{where}: command {w.command} is not a rally point")
    if w.frame not in GLOBAL_FRAMES:
        return Problem(MI.MAV_MISSION_UNSUPPORTED_FRAME, f"{where}: frame {w.frame} not supported")
    lat, lon = w.x / 1e7, w.y / 1e7
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        return Problem(MI.MAV_MISSION_INVALID_PARAM5_X, f"{where}: latitude {lat:g} deg is outside [-90, 90]")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        return Problem(MI.MAV_MISSION_INVALID_PARAM6_Y, f"{where}: longitude {lon:g} deg is outside [-180, 180]")
    if not math.isfinite(w.z):
        return Problem(MI.MAV_MISSION_INVALID_PARAM7, f"{where}: altitude {w.z} m is not a finite number")
    if home is not None:
        x, y, z = _local(w, home)
        limits = bounds.Limits((0.0, 0.0, 0.0), fence_hor_m, fence_ver_m)
        if problem := bounds.horizontal((x, y), limits):
            return Problem(MI.MAV_MISSION_INVALID_PARAM5_X, f"{where}: {problem}")
        if problem := bounds.altitude(z, limits, low_m=None):
            return Problem(MI.MAV_MISSION_INVALID_PARAM7, f"{where}: {problem}")
    return None


def _local(w, home: Home) -> tuple[float, float, float]:
    """A rally item as NWU (x, y, z above home) in the local frame of `home`."""
    x, y, _ = ned_to_nwu(geodetic_to_ned(home, w.x / 1e7, w.y / 1e7, home.alt_m))
    return x, y, (w.z if w.frame in RELATIVE_FRAMES else w.z - home.alt_m)


def parse(wires: list, home: Home, fence_hor_m: float = 0.0,
          fence_ver_m: float = 0.0) -> tuple[tuple | None, Problem | None]:
    """→ (the rally points as NWU (x, y, z above home) in the local frame of `home`, None) or (None, why not)."""
    if len(wires) > MAX_RALLY_POINTS:
        return None, Problem(MI.MAV_MISSION_NO_SPACE, f"{len(wires)} rally points: at most {MAX_RALLY_POINTS}")
    points = []
    for w in wires:
        if problem := item_problem(w, home, fence_hor_m, fence_ver_m):
            return None, problem
        points.append(_local(w, home))
    return tuple(points), None


def destination(here_xy: tuple[float, float], home: tuple[float, float, float], points: tuple, rtl_type: int,
                mission_landing: tuple[float, float, float] | None = None) -> tuple[float, float, float]:
    """Where a return goes (NWU x, y and the destination's height), as PX4's findRtlDestination."""
    def dist(p):
        return math.hypot(p[0] - here_xy[0], p[1] - here_xy[1])

    rtl_type = int(rtl_type)
    best, best_d = home, dist(home)
    if rtl_type in (1, 5):
        best_d = math.inf  # home only when nothing else is there
    if mission_landing is not None and (rtl_type in (1, 3) or best_d == math.inf) and rtl_type != 5:
        if dist(mission_landing) + BETTER_BY_M < best_d:
            best, best_d = mission_landing, dist(mission_landing)
    for p in points:
        if rtl_type != 5 and math.hypot(p[0] - home[0], p[1] - home[1]) <= NEAR_HOME_M:
            continue
        if dist(p) + BETTER_BY_M < best_d:
            best, best_d = p, dist(p)
    return best
