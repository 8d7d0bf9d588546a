"""Bounds on what a client may ask the vehicle to fly: the limits that commands (DO_REPOSITION, NAV_TAKEOFF) and
offboard setpoints are checked against, the same as a mission item's (flightcore.nav.mission holds the same numbers;
tests/unit/test_bounds.py keeps them equal). Pure: numbers in, and out either the value to fly or a reason a person
can read — in ASCII, since pymavlink decodes STATUSTEXT as ASCII ("°" would reach its users as "��"). Each caller
turns a reason into its protocol's refusal (a COMMAND_ACK result, a rejected setpoint, a MISSION_ACK error), and the
vehicle goes on flying what it flew.

What PX4 gives a meaning is kept: NaN in a command's position or yaw is "keep the current one", and COMMAND_INT's
x = y = INT32_MAX is "unset" (mavlink_receiver). Everything else must be a finite number in range:
- latitude in [−90, 90]°, longitude in [−180, 180]°;
- within MAX_DISTANCE_M of home horizontally, or within the geofence (GF_MAX_HOR_DIST) when one is set;
- between the ground and MAX_ALTITUDE_M above home, or the geofence's height (GF_MAX_VER_DIST) when one is set
  — PX4's navigator refuses a reposition outside its geofence in the same way ("Reposition is outside geofence");
- a yaw within ±2π (±360°, as a mission item's), flown wrapped to [−π, π) (flightmath.frames.wrap_pi, PX4's
  wrap_pi). A larger one is a unit mistake or garbage: 1e30 rad is finite, but no heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightmath.frames import wrap_pi

MAX_DISTANCE_M = 10_000.0  # from home: further is a mistake in the command, not a flight
MAX_ALTITUDE_M = 500.0  # above home
TAKEOFF_MIN_M = 0.5  # a take-off lower than this is no take-off (MIS_TAKEOFF_ALT's minimum too)
MAX_YAW_RAD = 2.0 * math.pi
INT32_UNSET = 2**31 - 1  # COMMAND_INT / MISSION_ITEM_INT x and y both this: unset (PX4)
NAN_AS_INT32 = 0x7FF80000  # a float NaN's bits sent in an int32 field: PX4 refuses it (DENIED)


@dataclass(frozen=True, slots=True)
class Limits:
    """The vehicle's limits now: home (NWU, m; where it last armed) and the geofence (0: none)."""

    home: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fence_hor_m: float = 0.0  # GF_MAX_HOR_DIST
    fence_ver_m: float = 0.0  # GF_MAX_VER_DIST

    @property
    def horizontal_m(self) -> float:
        return min(MAX_DISTANCE_M, self.fence_hor_m) if self.fence_hor_m > 0 else MAX_DISTANCE_M

    @property
    def ceiling_m(self) -> float:
        return min(MAX_ALTITUDE_M, self.fence_ver_m) if self.fence_ver_m > 0 else MAX_ALTITUDE_M


def latitude(lat_deg: float) -> str | None:
    """Why a latitude is none on Earth, or None."""
    if math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0:
        return None
    return f"latitude {lat_deg:g} deg is outside [-90, 90]"


def longitude(lon_deg: float) -> str | None:
    """Why a longitude is none on Earth, or None."""
    if math.isfinite(lon_deg) and -180.0 <= lon_deg <= 180.0:
        return None
    return f"longitude {lon_deg:g} deg is outside [-180, 180]"


def lat_lon(lat_deg: float, lon_deg: float) -> str | None:
    """Why a latitude/longitude is no place on Earth, or None."""
    return latitude(lat_deg) or longitude(lon_deg)


def unset_xy(x: int, y: int) -> bool:
    """COMMAND_INT's x and y both INT32_MAX: no position given (PX4 reads them as NaN)."""
    return x == INT32_UNSET and y == INT32_UNSET


def nan_as_int_xy(x: int, y: int) -> bool:
    """COMMAND_INT's x and y both a NaN's bit pattern: a client bug PX4 refuses before any handler."""
    return x == NAN_AS_INT32 and y == NAN_AS_INT32


def horizontal(xy: tuple[float, float], limits: Limits) -> str | None:
    """Why a point (NWU, m) is too far from home, or None."""
    hx, hy, _ = limits.home
    dist = math.hypot(xy[0] - hx, xy[1] - hy)
    if math.isfinite(dist) and dist <= limits.horizontal_m:
        return None
    fence = " (GF_MAX_HOR_DIST)" if 0 < limits.fence_hor_m < MAX_DISTANCE_M else ""
    return f"{dist:.0f} m from home, beyond {limits.horizontal_m:g} m{fence}"


def altitude(z_m: float, limits: Limits, low_m: float | None = 0.0) -> str | None:
    """Why a height (NWU z of the local frame, m) is not between `low_m` above home (None: no floor) and the
    ceiling, or None."""
    above = z_m - limits.home[2]
    top = limits.ceiling_m
    if math.isfinite(above) and (low_m is None or low_m <= above) and above <= top:
        return None
    fence = " (GF_MAX_VER_DIST)" if 0 < limits.fence_ver_m < MAX_ALTITUDE_M else ""
    if low_m is None:
        return f"altitude {above:.1f} m above home is above the ceiling of {top:g} m{fence}"
    return f"altitude {above:.1f} m above home is outside [{low_m:g}, {top:g}]{fence}"


def point(xyz: tuple[float, float, float], limits: Limits, low_m: float | None = 0.0) -> str | None:
    """Why a target point (NWU, m) is out of bounds — too far, too high or low — or None."""
    return horizontal((xyz[0], xyz[1]), limits) or altitude(xyz[2], limits, low_m)


def heading(yaw_rad: float) -> tuple[float | None, str | None]:
    """→ (the yaw wrapped to [−π, π), None) or (None, why not). NaN is the caller's to give a meaning first."""
    if not (math.isfinite(yaw_rad) and abs(yaw_rad) <= MAX_YAW_RAD):
        return None, f"yaw {yaw_rad:g} rad is outside [-6.283, 6.283]"  # ±2π; ASCII for every GCS
    return wrap_pi(yaw_rad), None


def finite(name: str, value: float, unit: str) -> str | None:
    """Why a value that has no NaN meaning is not a number to fly, or None."""
    return None if math.isfinite(value) else f"{name} {value} {unit} is not a finite number"
