"""Review of issue 15's sticks on the in-process vehicle: what a pilot's stick stream must not be able to do."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as M
from test_sticks_follow_inprocess import airborne, here, sticks
from vehicle_harness import InProcessVehicle

from flightmath.geo import ned_to_geodetic

ACCEPTED = M.MAV_RESULT_ACCEPTED


def test_arming_with_the_throttle_up_in_a_stick_mode_is_denied_as_px4_denies_it():
    """STABILIZED armed at full throttle was accepted and the vehicle shot up 20 m in 2 s. PX4's Commander::arm:
    'Arming denied: high throttle' (manual throttle, stick not below -0.8) and 'Arming denied: throttle above
    center' (climb-rate modes, above 0.2) while manual control is not lost."""
    for mode, text, low in ((7, "Arming denied: high throttle", 0), (2, "Arming denied: throttle above center", 500)):
        v = InProcessVehicle()
        api = v.client("api")
        sticks(v, api, (0, 0, 1000, 0), 0.2)
        assert api.command(M.MAV_CMD_DO_SET_MODE, 1, mode, 0).result == ACCEPTED
        api.mav.manual_control_send(v.sysid, 0, 0, 1000, 0, 0)
        assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result != ACCEPTED
        api.text(lambda t, text=text: t == text, 1.0)
        sticks(v, api, (0, 0, 1000, 0), 0.5)
        assert not v.commander.status.armed and here(v).z_m < 0.05
        sticks(v, api, (0, 0, low, 0), 0.2)  # throttle down (STABILIZED) or centred (ALTCTL): armed
        api.mav.manual_control_send(v.sysid, 0, 0, low, 0, 0)
        assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED


def test_follow_me_swings_round_a_target_that_turns_back_without_flying_off():
    """A target walking north at 2 m/s turns back: its bearing from the vehicle steps by up to 180°. Stepped into the
    reference, NTSMC's yaw lagged past 90° and its tilt (formed in the reference's yaw frame) pushed the wrong way:
    the vehicle flew off to 360 m at 62 m/s. The follow yaw now turns at no more than 0.8 rad/s."""
    v, api = airborne()
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 8).result == ACCEPTED  # AUTO.FOLLOW_TARGET
    t, north, worst_m, fastest = 0.0, 10.0, 0.0, 0.0
    while t < 16.0:
        vel = 2.0 if t < 6.0 else -2.0
        north += vel * 0.1
        lat, lon, alt = ned_to_geodetic(v.home, north, 0.0, 0.0)
        api.mav.follow_target_send(int(t * 1000), 1 | 2, int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
                                   [vel, 0.0, 0.0], [0.0] * 3, [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 0)
        v.run(0.1)
        t += 0.1
        s, r = here(v), v.commander.reference.at(v.commander._t)
        worst_m = max(worst_m, math.hypot(s.x_m - r.x_m, s.y_m - r.y_m))
        fastest = max(fastest, math.hypot(s.vx_nwu_mps, s.vy_nwu_mps))
    assert worst_m < 10.0 and fastest < 10.0, (worst_m, fastest)
    assert math.hypot(s.x_m - (north + 8.0), s.y_m) < 3.0  # behind it again: 8 m north of a target going south
