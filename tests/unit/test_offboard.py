"""Offboard setpoints (flightcore/offboard.py): masks, frames, checks, and the reference they make."""

import math

import pytest

from flightcore.nav.offboard import (
    IGNORE_ACC,
    IGNORE_POS,
    IGNORE_VEL,
    IGNORE_YAW_RATE,
    OffboardReference,
    setpoint_from_ned,
)

POS_YAW = IGNORE_VEL | IGNORE_ACC | IGNORE_YAW_RATE
VEL_ONLY = IGNORE_POS | IGNORE_ACC | IGNORE_YAW_RATE | (1 << 10)


def test_position_setpoint_in_ned_becomes_nwu():
    sp, why = setpoint_from_ned(1.0, POS_YAW, (1.0, 2.0, -3.0), (0, 0, 0), (0, 0, 0), 0.5, 0.0)
    assert why == "" and sp.position == (1.0, -2.0, 3.0) and sp.velocity is None and sp.yaw_rad == -0.5
    r = OffboardReference(sp, (0.0, 0.0, 1.0), 0.0).at(5.0)
    assert (r.x_m, r.y_m, r.z_m, r.vx_mps, r.yaw_rad) == (1.0, -2.0, 3.0, 0.0, -0.5)


def test_velocity_setpoint_moves_the_reference_from_where_the_vehicle_was():
    sp, _ = setpoint_from_ned(2.0, VEL_ONLY, (0, 0, 0), (1.0, 0.0, -0.5), (0, 0, 0), 0.0, 0.0)
    ref = OffboardReference(sp, (3.0, 4.0, 2.0), 0.25)
    r = ref.at(4.0)  # 2 s after the setpoint
    assert (r.x_m, r.y_m, r.z_m) == pytest.approx((5.0, 4.0, 3.0))
    assert (r.vx_mps, r.vz_mps, r.yaw_rad) == pytest.approx((1.0, 0.5, 0.25))


@pytest.mark.parametrize("pos,vel,words", [
    ((math.nan, 0, 0), (0, 0, 0), "position"),
    ((1e9, 0, 0), (0, 0, 0), "position"),
    ((0, 0, 0), (math.inf, 0, 0), "velocity"),
])
def test_bad_fields_reject_the_whole_setpoint(pos, vel, words):
    sp, why = setpoint_from_ned(0.0, IGNORE_ACC | IGNORE_YAW_RATE, pos, vel, (0, 0, 0), 0.0, 0.0)
    assert sp is None and words in why


def test_a_setpoint_that_ignores_everything_is_refused():
    sp, why = setpoint_from_ned(0.0, IGNORE_POS | IGNORE_VEL | IGNORE_ACC, (0, 0, 0), (0, 0, 0), (0, 0, 0), 0, 0)
    assert sp is None and "ignores" in why


def test_ignored_fields_are_not_checked():
    sp, why = setpoint_from_ned(0.0, POS_YAW, (1.0, 1.0, -1.0), (math.nan,) * 3, (math.nan,) * 3, 0.0, math.nan)
    assert sp is not None and why == ""


def test_an_attitude_target_in_ned_becomes_a_constant_nwu_attitude_reference():
    from flightcore.control.types import AttitudeReference
    from flightcore.nav.offboard import OffboardAttitudeReference, attitude_setpoint_from_frd
    from flightmath.frames import euler_to_quat

    q_ned = euler_to_quat(0.1, 0.2, 0.3)  # roll right, nose up, heading 0.3 rad east of north
    sp, why = attitude_setpoint_from_frd(1.0, 0b111, q_ned, 0, 0, 0, 0.25)
    assert why == "" and sp.body_rates_radps == (0.0, -0.0, -0.0)
    ref = OffboardAttitudeReference(sp, (1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0), hover_thrust_n=6.0)
    r = ref.at(9.0)
    assert type(r) is AttitudeReference and r is ref.at(10.0)  # made once
    assert (r.roll_rad, r.pitch_rad, r.yaw_rad) == pytest.approx((0.1, -0.2, -0.3))
    assert r.thrust_n == pytest.approx(3.0) and r.body_rates_radps is None and (r.x_m, r.z_m) == (1.0, 3.0)


def test_body_rate_targets_integrate_from_the_last_reference_without_a_seam():
    from flightcore.nav.offboard import attitude_setpoint_from_frd, offboard_reference
    from flightmath.state import measured_state_of

    def at_yaw(yaw):
        return measured_state_of((0, 0, 2, 0, 0, 0, 0, 0, yaw, 0, 0, 0))

    sp1, _ = attitude_setpoint_from_frd(0.0, 0b1000_0000, (1, 0, 0, 0), 0.0, 0.0, 0.5, 0.5)
    r1 = offboard_reference(sp1, None, (0, 0, 2), at_yaw(0.2), 6.0)
    assert r1.at(0.0).yaw_rad == pytest.approx(0.2) and r1.at(1.0).yaw_rad == pytest.approx(0.2 - 0.5)
    assert r1.at(1.0).yaw_rate_radps == pytest.approx(-0.5) and r1.at(1.0).body_rates_radps == (0.0, -0.0, -0.5)
    sp2, _ = attitude_setpoint_from_frd(1.0, 0b1000_0000, (1, 0, 0, 0), 0.0, 0.0, 0.5, 0.5)
    r2 = offboard_reference(sp2, r1, (0, 0, 2), at_yaw(9.9), 6.0)  # continues r1, not the vehicle's yaw
    assert r2.at(2.0).yaw_rad == pytest.approx(0.2 - 1.0)


@pytest.mark.parametrize("mask, q, rates, thrust, why", [
    (0b111, (1.01, 0, 0, 0), (0, 0, 0), 0.5, "quaternion norm"),
    (0b111, (0.9995, 0, 0, 0), (0, 0, 0), math.inf, "thrust"),
    (0b111, (1, 0, 0, 0), (0, 0, 0), -0.1, "thrust"),
    (0b1000_0000, (1, 0, 0, 0), (0, 0, 25.0), 0.5, "body rates"),
    (0b1010_0000, (1, 0, 0, 0), (0, 0, 0), 0.5, "thrust_body"),
])
def test_bad_attitude_targets_say_why(mask, q, rates, thrust, why):
    from flightcore.nav.offboard import attitude_setpoint_from_frd

    sp, reason = attitude_setpoint_from_frd(0.0, mask, q, *rates, thrust)
    assert sp is None and why in reason
