"""The orbit trajectory (flightcore/nav/orbit.py): PX4's limits (FlightTaskOrbit::_sanitizeParams), a reference
continuous from where the vehicle is through the approach into the circle, derivatives that are the derivatives of
the position, the centripetal acceleration −v²/r, and the yaw of each ORBIT_YAW_BEHAVIOUR; and the commander's home
set by hand, kept through arming as PX4 keeps it."""

import math

import pytest

from flightcore.nav import orbit as orbits
from flightcore.nav.commander import Arm, Commander, Disarm, SetHome
from flightmath.frames import wrap_pi
from flightmath.state import MeasuredState


def test_sanitize_is_px4s_radius_clip_speed_clip_then_centripetal_limit():
    assert orbits.sanitize(0.2, 1.0, 1000.0) == (1.0, 1.0)
    assert orbits.sanitize(5000.0, 3.0, 1000.0) == (1000.0, 3.0)
    r, v = orbits.sanitize(100.0, -25.0, 1000.0)
    assert r == 100.0 and v == -10.0  # ±10 m/s
    r, v = orbits.sanitize(3.0, 5.0, 1000.0)
    assert v == pytest.approx(math.sqrt(6.0), rel=1e-5) and v * v < 2.0 * r  # v²/r below 2 m/s²


def numeric(o, t, h=1e-4):
    a, b = o.at(t - h), o.at(t + h)
    return [(bb - aa) / (2 * h) for aa, bb in zip(a, b, strict=True)]


@pytest.mark.parametrize("behaviour", [orbits.FRONT_TO_CENTER, orbits.FRONT_TANGENT, orbits.HOLD_INITIAL_HEADING])
@pytest.mark.parametrize("velocity", [2.0, -2.0])
def test_the_reference_is_continuous_and_its_derivatives_are_exact(behaviour, velocity):
    o = orbits.Orbit.start((0.0, 0.0, 2.5), 0.3, 10.0, (3.0, 1.0, 4.0), 4.0, velocity, behaviour, 5.0, 1.5)
    t1 = o.circling_from_s
    assert o.at(10.0)[:3] == pytest.approx((0.0, 0.0, 2.5)) and o.at(10.0).yaw_rad == pytest.approx(0.3)
    before, after = o.at(t1 - 1e-9), o.at(t1 + 1e-9)
    assert before[:9] == pytest.approx(after[:9], abs=1e-6)  # position, velocity, acceleration: no jump
    assert wrap_pi(before.yaw_rad - after.yaw_rad) == pytest.approx(0.0, abs=1e-6)
    for t in (10.5, t1 - 0.3, t1 + 0.5, t1 + o.ramp_s * 0.5, t1 + o.ramp_s + 3.0):
        ref, d = o.at(t), numeric(o, t)
        assert ref[3:6] == pytest.approx(d[0:3], abs=1e-4)  # velocity = d position / dt
        assert ref[6:9] == pytest.approx(d[3:6], abs=1e-3)  # acceleration = d velocity / dt
        assert ref.yaw_acc_radps2 == pytest.approx(d[10], abs=1e-3)
        if t > t1:
            assert ref.yaw_rate_radps == pytest.approx(d[9] if behaviour != orbits.HOLD_INITIAL_HEADING else 0.0,
                                                       abs=1e-4)
            assert math.hypot(ref.x_m - 3.0, ref.y_m - 1.0) == pytest.approx(4.0) and ref.z_m == 4.0
    ref = o.at(t1 + o.ramp_s + 3.0)  # at full speed
    dx, dy = ref.x_m - 3.0, ref.y_m - 1.0
    assert math.hypot(ref.vx_mps, ref.vy_mps) == pytest.approx(2.0)
    assert (ref.ax_mps2, ref.ay_mps2) == pytest.approx((-dx / 4.0 * 1.0, -dy / 4.0 * 1.0))  # −v²/r, inwards
    assert (dx * ref.vy_mps - dy * ref.vx_mps < 0) == (velocity > 0)  # > 0 clockwise seen from above
    yaw = {orbits.FRONT_TO_CENTER: math.atan2(-dy, -dx), orbits.FRONT_TANGENT: math.atan2(ref.vy_mps, ref.vx_mps),
           orbits.HOLD_INITIAL_HEADING: 0.3}[behaviour]
    assert wrap_pi(ref.yaw_rad - yaw) == pytest.approx(0.0, abs=1e-9)


def test_the_approach_keeps_px4s_acceleration_and_climb_limits():
    o = orbits.Orbit.start((0.0, 0.0, 2.0), 0.0, 0.0, (0.5, 0.0, 2.0), 3.0, 1.0, 0, 5.0, 1.5)
    peak_acc = max(math.hypot(*o.at(t / 100)[6:9]) for t in range(int(o.circling_from_s * 100)))
    assert peak_acc <= orbits.AUTO_ACC_MPS2 + 1e-6
    o = orbits.Orbit.start((0.0, 0.0, 2.0), 0.0, 0.0, (20.0, 0.0, 12.0), 5.0, 1.0, 0, 5.0, 1.5)
    assert max(abs(o.at(t / 10).vz_mps) for t in range(int(o.circling_from_s * 10))) <= 1.5 + 1e-6


def state(x=0.0, y=0.0, z=0.0):
    return MeasuredState(x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_a_home_set_by_hand_is_kept_through_arming_one_set_here_is_not():
    c = Commander()
    c.update(0.0, state(2.0, 1.0))
    assert c.handle(SetHome((10.0, -5.0, 0.0))).accepted and c.home == (10.0, -5.0, 0.0)
    assert c.handle(Arm()).accepted and c.home == (10.0, -5.0, 0.0)  # PX4: manual_home survives arming
    assert c.handle(Disarm()).accepted
    assert c.handle(SetHome(None)).accepted and c.home == (2.0, 1.0, 0.0)  # here
    c.update(0.02, state(4.0, 1.0))
    assert c.handle(Arm()).accepted and c.home == (4.0, 1.0, 0.0)  # set at arming again


def test_a_new_speed_on_the_same_circle_blends_from_the_speed_flown_without_stopping():
    o = orbits.Orbit.start((4.0, 0.0, 3.0), 0.0, 0.0, (0.0, 0.0, 3.0), 4.0, 1.0, 0, 5.0, 1.5)
    t = o.circling_from_s + o.ramp_s + 2.0
    assert o.changed(t, -1.0, 0) is None and o.changed(t, 2.0, 3) is None  # direction or yaw changed: start over
    n = o.changed(t, 2.0, 0)
    a, b = o.at(t), n.at(t)
    assert a[:12] == pytest.approx(b[:12], abs=1e-9)  # nothing jumps
    assert math.hypot(*n.at(t + 0.5 * n.ramp_s)[3:5]) == pytest.approx(1.5, abs=1e-6)  # half way through the blend
    later = n.at(t + n.ramp_s + 1.0)
    assert math.hypot(later.vx_mps, later.vy_mps) == pytest.approx(2.0)
    assert numeric(n, t + 0.3)[3:6] == pytest.approx(list(n.at(t + 0.3)[6:9]), abs=1e-3)
