"""flightcore.nav.geofence and flightcore.nav.rally: the fence's geometry (PX4's PNPOLY, circles, areas ANDed),
the checks of an uploaded fence, GF_PREDICT's braking distance, and where RTL_TYPE sends a return."""

import math

import pytest
from pymavlink.dialects.v20 import common as M

from flightcore.nav import geofence as G
from flightcore.nav import rally
from flightcore.nav.mission import WireItem
from flightcore.nav.settings import FlightSettings
from flightmath.geo import DEFAULT_HOME, ned_to_geodetic

SQUARE = G.Polygon(((10.0, 10.0), (10.0, -10.0), (-10.0, -10.0), (-10.0, 10.0)), True)
# An L: the square's north-west quarter cut away (x north, y west)
ELL = G.Polygon(((10.0, 0.0), (10.0, -10.0), (-10.0, -10.0), (-10.0, 10.0), (0.0, 10.0), (0.0, 0.0)), True)


def test_the_numbers_are_mavlinks():
    assert (G.FENCE_RETURN_POINT, G.POLYGON_INCLUSION, G.POLYGON_EXCLUSION, G.CIRCLE_INCLUSION,
            G.CIRCLE_EXCLUSION, rally.RALLY_POINT) == (
        M.MAV_CMD_NAV_FENCE_RETURN_POINT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_CMD_NAV_RALLY_POINT)


@pytest.mark.parametrize("xy,inside", [((0, 0), True), ((9.9, 9.9), True), ((10.1, 0), False), ((0, -11), False)])
def test_a_square(xy, inside):
    assert SQUARE.inside(*xy) is inside


@pytest.mark.parametrize("xy,inside", [((5, 5), False), ((5, -5), True), ((-5, 5), True), ((-5, -5), True),
                                       ((0.5, 0.5), False), ((-0.5, 0.5), True)])
def test_a_concave_polygon(xy, inside):
    assert ELL.inside(*xy) is inside


def test_areas_are_anded_as_px4_does():
    hole = G.Circle((0.0, 0.0), 3.0, False)
    east = G.Circle((0.0, -8.0), 5.0, True)
    fence = G.Fence((SQUARE, hole, east))
    assert not fence.contains(0.0, 0.0)  # in the exclusion circle
    assert fence.contains(0.0, -5.0)  # in both inclusion areas, out of the hole
    assert not fence.contains(0.0, 8.0)  # in the square only: every inclusion area must hold it
    assert G.NO_FENCE.contains(1e6, 1e6) and not G.NO_FENCE
    kept, dropped = fence.without_areas_excluding([(0.0, 0.0)])  # home in the hole, and outside `east`
    assert dropped == 2 and kept.areas == (SQUARE,)


def test_simple_and_crossing_polygons():
    assert G.polygon_problem(list(SQUARE.vertices)) is None and G.polygon_problem(list(ELL.vertices)) is None
    bowtie = [(10.0, 10.0), (-10.0, -10.0), (10.0, -10.0), (-10.0, 10.0)]
    assert "cross" in G.polygon_problem(bowtie)
    assert "no area" in G.polygon_problem([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)])
    touching = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (5.0, 0.0), (0.0, 10.0)]  # a vertex on another edge
    assert G.polygon_problem(touching) is not None


def wire(seq, command, n=0.0, e=0.0, p1=0.0, frame=M.MAV_FRAME_GLOBAL_INT):
    lat, lon, _ = ned_to_geodetic(DEFAULT_HOME, n, e, 0.0)
    return WireItem(seq, frame, command, 0, 1, p1, 0.0, 0.0, math.nan, int(round(lat * 1e7)), int(round(lon * 1e7)),
                    0.0)


def polygon(corners, first=0, command=G.POLYGON_INCLUSION, count=None):
    return [wire(first + i, command, n, e, float(count or len(corners))) for i, (n, e) in enumerate(corners)]


CORNERS = [(20.0, -20.0), (20.0, 20.0), (-20.0, 20.0), (-20.0, -20.0)]  # north, east


def test_a_fence_parses_to_nwu_areas():
    wires = polygon(CORNERS) + [wire(4, G.CIRCLE_EXCLUSION, 5.0, 5.0, 2.0), wire(5, G.FENCE_RETURN_POINT)]
    fence, problem = G.parse(wires, DEFAULT_HOME)
    assert problem is None and len(fence.areas) == 2
    poly, circle = fence.areas
    assert poly.inclusion and poly.vertices[0] == (pytest.approx(20.0, abs=0.01), pytest.approx(20.0, abs=0.01))
    assert not circle.inclusion and circle.center == (pytest.approx(5.0, abs=0.01), pytest.approx(-5.0, abs=0.01))
    assert fence.contains(0.0, 0.0) and not fence.contains(5.0, -5.0) and not fence.contains(25.0, 0.0)


@pytest.mark.parametrize("wires,result,words", [
    (polygon(CORNERS[:2]), M.MAV_MISSION_ERROR, "at least 3"),  # too few vertices
    (polygon(CORNERS, count=5), M.MAV_MISSION_ERROR, "missing"),  # the list ends inside a polygon
    (polygon(CORNERS[:2], count=4) + [wire(2, G.POLYGON_INCLUSION, -20.0, 20.0, 3.0)], M.MAV_MISSION_ERROR,
     "has 4 vertices"),  # inconsistent vertex counts
    (polygon(CORNERS[:2], count=4) + [wire(2, G.CIRCLE_INCLUSION, 0.0, 0.0, 5.0)], M.MAV_MISSION_ERROR,
     "still missing"),  # an area begins inside a polygon
    (polygon([(20.0, -20.0), (-20.0, 20.0), (20.0, 20.0), (-20.0, -20.0)]), M.MAV_MISSION_ERROR, "cross"),
    ([wire(0, G.CIRCLE_INCLUSION, p1=0.0)], M.MAV_MISSION_INVALID_PARAM1, "radius 0"),
    ([wire(0, G.CIRCLE_EXCLUSION, p1=-3.0)], M.MAV_MISSION_INVALID_PARAM1, "radius -3"),
    ([wire(0, G.CIRCLE_INCLUSION, p1=math.nan)], M.MAV_MISSION_INVALID_PARAM1, "radius nan"),
    ([wire(0, G.POLYGON_INCLUSION, p1=math.nan)], M.MAV_MISSION_ERROR, "at least 3"),
    ([wire(0, M.MAV_CMD_NAV_WAYPOINT)], M.MAV_MISSION_UNSUPPORTED, "not a fence item"),
    ([wire(0, G.CIRCLE_INCLUSION, p1=5.0, frame=M.MAV_FRAME_LOCAL_NED)], M.MAV_MISSION_UNSUPPORTED_FRAME, "frame"),
    ([WireItem(0, 6, G.CIRCLE_INCLUSION, 0, 1, 5.0, 0, 0, 0, 91 * 10**7, 0, 0.0)], M.MAV_MISSION_INVALID_PARAM5_X,
     "latitude"),
    ([WireItem(0, 6, G.CIRCLE_INCLUSION, 0, 1, 5.0, 0, 0, 0, 0, -181 * 10**7, 0.0)], M.MAV_MISSION_INVALID_PARAM6_Y,
     "longitude"),
])
def test_a_bad_fence_is_refused_with_px4s_result(wires, result, words):
    fence, problem = G.parse(wires, DEFAULT_HOME)
    assert fence is None and problem.result == result and words in problem.reason, problem


def _numeric_stop(v, a0, a_max, j, dt=1e-4):
    """A jerk-limited stop integrated step by step: brake harder until the remaining speed needs the release."""
    x, a = 0.0, a0
    while v > 0 or a > 0:
        release = a * a / (2 * j) if a < 0 else 0.0
        jerk = j if (a < 0 and v <= release) else -j
        a = max(-a_max, a + jerk * dt)
        v += a * dt
        x += v * dt
        if v < 0:
            break
    return x


@pytest.mark.parametrize("v", [0.5, 2.0, 5.0, 12.0])
def test_the_braking_distance_is_a_jerk_limited_stop(v):
    got = G.braking_distance_m(v, G.ACC_HOR_MAX_MPS2, G.ACC_HOR_MPS2, G.JERK_AUTO_MPS3)
    assert got == pytest.approx(_numeric_stop(v, G.ACC_HOR_MAX_MPS2, G.ACC_HOR_MPS2, G.JERK_AUTO_MPS3), rel=0.02)
    assert G.braking_distance_m(0.0, 0.0, 3.0, 4.0) == 0.0


def test_gf_predict_tests_where_the_vehicle_would_stop():
    fence = G.Fence((SQUARE,))
    at_rest_near_edge = ((9.0, 0.0, 5.0), (0.0, 0.0, 0.0))
    fast_to_edge = ((5.0, 0.0, 5.0), (5.0, 0.0, 0.0))
    off, on = FlightSettings(), FlightSettings(fence_predict=1)
    assert not G.breached(fence, *at_rest_near_edge, (0, 0, 0), off)
    assert not G.breached(fence, *fast_to_edge, (0, 0, 0), off)
    assert G.breached(fence, *fast_to_edge, (0, 0, 0), on)
    # PX4's model starts the stop at MPC_ACC_HOR_MAX still speeding up: 1 m/s stops 8.2 m (+ 0.2 m) further on.
    assert G.braking_distance_m(1.0, 5.0, 3.0, 4.0) == pytest.approx(8.237, abs=0.01)
    assert not G.breached(fence, (5.0, 0.0, 5.0), (-1.0, 0.0, 0.0), (0, 0, 0), on)  # away
    assert G.predicted_point((1.0, 2.0, 3.0), (0.0, 0.0, 0.0)) == (1.0, 2.0, 3.0)  # at rest: where it is
    x, y, z = G.predicted_point((0.0, 0.0, 5.0), (0.0, -4.0, 2.0))
    assert x == pytest.approx(0.0) and y < -4.0 * G.CHECK_INTERVAL_S and z > 5.0
    # The distance limits move to the predicted point too: 8 m from home, climbing towards a 10 m ceiling.
    assert G.breached(G.NO_FENCE, (0.0, 0.0, 8.0), (0.0, 0.0, 3.0), (0, 0, 0), FlightSettings(
        fence_predict=1, fence_height_m=10.0))
    # MPC_ACC_HOR is read: a harder brake (under MPC_ACC_HOR_MAX, where the stop starts) stops sooner.
    soft, hard = (G.predicted_point((0, 0, 0), (2.0, 0, 0), acc_hor=a)[0] for a in (2.0, 4.0))
    assert hard < soft


def test_a_target_outside_is_refused_while_gf_action_acts():
    fence = G.Fence((SQUARE,))
    assert G.target_problem(fence, (20.0, 0.0), 2) == "outside the geofence"
    assert G.target_problem(fence, (20.0, 0.0)) == "outside the geofence"  # a mission item: always
    assert G.target_problem(fence, (20.0, 0.0), 1) is None and G.target_problem(fence, (20.0, 0.0), 0) is None
    assert G.target_problem(fence, (0.0, 0.0), 2) is None and G.target_problem(G.NO_FENCE, (99.0, 0.0), 2) is None


HOME = (0.0, 0.0, 0.0)


@pytest.mark.parametrize("here,points,rtl_type,expected", [
    ((30.0, 0.0), ((40.0, 0.0, 5.0),), 0, (40.0, 0.0, 5.0)),  # the rally point is nearer
    ((30.0, 0.0), ((-40.0, 0.0, 5.0),), 0, HOME),  # home is nearer
    ((30.0, 0.0), ((6.0, 0.0, 5.0),), 0, HOME),  # within 10 m of home: no destination of its own
    ((5.0, 0.0), ((9.0, 0.0, 0.0), (12.0, 0.0, 0.0)), 0, HOME),  # 12 m out is 7 m away, home 5 m: home
    ((15.0, 0.0), ((16.0, 0.0, 0.0),), 0, (16.0, 0.0, 0.0)),
    ((14.0, 0.0), ((25.0, 0.0, 0.0),), 0, (25.0, 0.0, 0.0)),  # 11 m against home's 14 m: 2 m nearer
    ((13.0, 0.0), ((25.0, 0.0, 0.0),), 0, HOME),  # 12 m against 13 m: not 2 m nearer (PX4's MIN_DIST_THRESHOLD)
    ((30.0, 0.0), ((-40.0, 0.0, 5.0),), 1, (-40.0, 0.0, 5.0)),  # type 1: a rally point over home
    ((30.0, 0.0), (), 1, HOME),
    ((1.0, 0.0), ((3.0, 0.0, 2.0),), 5, (3.0, 0.0, 2.0)),  # type 5: rally points only, near home too
    ((30.0, 0.0), ((40.0, 0.0, 5.0),), 6, (40.0, 0.0, 5.0)),  # 6 without a battery estimate: as 0
])
def test_rtl_type_picks_the_destination(here, points, rtl_type, expected):
    assert rally.destination(here, HOME, points, rtl_type) == expected


def test_the_mission_landing_hook():
    landing = (50.0, 0.0, 0.0)
    assert rally.destination((45.0, 0.0), HOME, (), 3, landing) == landing
    assert rally.destination((45.0, 0.0), HOME, (), 0, landing) == HOME  # type 0 does not take it
