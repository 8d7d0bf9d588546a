"""The vehicle's bounds on what it is asked to fly (flightcore/nav/bounds.py): places on Earth, distance from home,
height, the geofence, headings — each refusal with its reason, each accepted value as it will be flown."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flightcore.nav import bounds
from flightcore.nav.bounds import Limits

NONE = Limits()


@pytest.mark.parametrize("lat, lon", [(90.0, 180.0), (-90.0, -180.0), (0.0, 0.0), (47.397742, 8.545594)])
def test_every_place_on_earth_is_a_place(lat, lon):
    assert bounds.lat_lon(lat, lon) is None


@pytest.mark.parametrize("lat, lon, reason", [
    (90.0000001, 0.0, "latitude 90 deg is outside [-90, 90]"),  # (:g rounds the number it says, not the check)
    (1000.0, 0.0, "latitude 1000 deg is outside [-90, 90]"),
    (math.nan, 0.0, "latitude nan deg is outside [-90, 90]"),
    (0.0, -180.5, "longitude -180.5 deg is outside [-180, 180]"),
    (0.0, math.inf, "longitude inf deg is outside [-180, 180]"),
    ((2**31 - 1) / 1e7, 8.5, "latitude 214.748 deg is outside [-90, 90]"),
])
def test_no_place_on_earth_is_refused_by_name(lat, lon, reason):
    assert bounds.lat_lon(lat, lon) == reason


def test_int32_max_in_both_x_and_y_is_unset_and_a_nans_bits_are_a_mistake():
    assert bounds.unset_xy(2**31 - 1, 2**31 - 1)
    assert not bounds.unset_xy(2**31 - 1, 85455940) and not bounds.unset_xy(0, 0)
    assert bounds.nan_as_int_xy(0x7FF80000, 0x7FF80000) and not bounds.nan_as_int_xy(0x7FF80000, 0)


def test_the_distance_is_from_home_and_the_geofence_narrows_it():
    assert bounds.horizontal((10_000.0, 0.0), NONE) is None
    assert bounds.horizontal((10_000.1, 0.0), NONE) == "10000 m from home, beyond 10000 m"
    assert bounds.horizontal((8_000.0, 8_000.0), NONE) == "11314 m from home, beyond 10000 m"
    away = Limits(home=(5_000.0, 0.0, 0.0))  # it armed 5 km north of the local origin
    assert bounds.horizontal((14_000.0, 0.0), away) is None
    assert bounds.horizontal((-5_001.0, 0.0), away) == "10001 m from home, beyond 10000 m"
    fenced = Limits(fence_hor_m=20.0)
    assert bounds.horizontal((12.0, 16.0), fenced) is None  # 20 m exactly
    assert bounds.horizontal((12.0, 16.1), fenced) == "20 m from home, beyond 20 m (GF_MAX_HOR_DIST)"
    wide = Limits(fence_hor_m=50_000.0)  # a fence wider than the distance limit: the limit holds
    assert bounds.horizontal((10_001.0, 0.0), wide) == "10001 m from home, beyond 10000 m"
    assert bounds.horizontal((math.inf, 0.0), NONE) == "inf m from home, beyond 10000 m"


def test_the_height_is_above_home_between_a_floor_and_the_ceiling():
    assert bounds.altitude(0.0, NONE) is None and bounds.altitude(500.0, NONE) is None
    assert bounds.altitude(500.5, NONE) == "altitude 500.5 m above home is outside [0, 500]"
    assert bounds.altitude(-0.1, NONE) == "altitude -0.1 m above home is outside [0, 500]"
    assert bounds.altitude(0.3, NONE, bounds.TAKEOFF_MIN_M) == "altitude 0.3 m above home is outside [0.5, 500]"
    assert bounds.altitude(math.nan, NONE) == "altitude nan m above home is outside [0, 500]"
    high_home = Limits(home=(0.0, 0.0, 3.0))
    assert bounds.altitude(2.0, high_home) == "altitude -1.0 m above home is outside [0, 500]"
    fenced = Limits(fence_ver_m=10.0)
    assert bounds.altitude(10.0, fenced) is None
    assert bounds.altitude(12.0, fenced) == "altitude 12.0 m above home is outside [0, 10] (GF_MAX_VER_DIST)"
    # No floor (an offboard landing aims a little under the ground): only the ceiling.
    assert bounds.altitude(-3.0, fenced, None) is None
    assert bounds.altitude(600.0, NONE, None) == "altitude 600.0 m above home is above the ceiling of 500 m"


def test_a_point_is_checked_for_distance_then_height():
    fenced = Limits(fence_hor_m=20.0, fence_ver_m=10.0)
    assert bounds.point((5.0, 5.0, 5.0), fenced) is None
    assert "beyond 20 m" in bounds.point((25.0, 0.0, 50.0), fenced)
    assert "outside [0, 10]" in bounds.point((5.0, 0.0, 50.0), fenced)


@pytest.mark.parametrize("yaw, flown", [(0.0, 0.0), (1.0, 1.0), (-1.0, -1.0), (math.pi, -math.pi),
                                        (-math.pi, -math.pi), (1.5 * math.pi, -0.5 * math.pi),
                                        (2 * math.pi, 0.0), (-2 * math.pi, 0.0)])
def test_a_heading_within_a_turn_either_way_is_flown_wrapped(yaw, flown):
    got, why = bounds.heading(yaw)
    assert why is None and got == pytest.approx(flown, abs=1e-12)


@pytest.mark.parametrize("yaw", [1e30, -7.0, 2 * math.pi + 1e-9, math.inf, -math.inf, math.nan, 90.0])
def test_a_heading_beyond_a_turn_is_refused(yaw):
    got, why = bounds.heading(yaw)
    assert got is None and why == f"yaw {yaw:g} rad is outside [-6.283, 6.283]"


@settings(max_examples=300, deadline=None)
@given(st.floats(-6.28125, 6.28125, width=32))  # (2π rounded in to a float32)
def test_a_wrapped_heading_is_the_same_heading_in_minus_pi_to_pi(yaw):
    got, why = bounds.heading(yaw)
    assert why is None and -math.pi <= got < math.pi
    assert (math.cos(got), math.sin(got)) == pytest.approx((math.cos(yaw), math.sin(yaw)), abs=1e-9)


def test_the_reasons_are_ascii_as_every_gcs_decodes_statustext():
    reasons = [bounds.lat_lon(100.0, 0.0), bounds.lat_lon(0.0, 200.0), bounds.horizontal((1e6, 0.0), NONE),
               bounds.altitude(1e9, Limits(fence_ver_m=5.0)), bounds.altitude(1e9, NONE, None),
               bounds.heading(1e30)[1], bounds.finite("speed", math.inf, "m/s")]
    assert all(r and r.isascii() for r in reasons), reasons


def test_a_mission_item_is_held_to_the_same_limits():
    from flightcore.nav import mission

    assert (mission.MAX_DISTANCE_M, mission.MAX_ALTITUDE_M) == (bounds.MAX_DISTANCE_M, bounds.MAX_ALTITUDE_M)
