"""The pure parts of sticks and follow-me: MANUAL_CONTROL's scaling and refusals, PX4's expo/dead zone, throttle
curve and tilt maps (flightcore/nav/sticks.py), the manual control loss row of the failsafe table and its
COM_RCL_EXCEPT modes (flightcore/nav/failsafes.py), and the follow-me geometry (flightcore/nav/follow.py)."""

import math

import pytest

from flightcore.nav import failsafes
from flightcore.nav.follow import FollowSettings, FollowTarget, TargetFix, TargetTrack
from flightcore.nav.settings import FlightSettings
from flightcore.nav.sticks import (
    AXIS_UNUSED,
    PositionSticks,
    StickLimits,
    Sticks,
    altitude_tilt,
    expo_deadzone,
    stabilized_tilt,
    sticks_from_wire,
    throttle_thrust,
)
from flightproto.modes import Mode


def test_manual_control_axes_are_scaled_as_px4_reads_them():
    s, why = sticks_from_wire(1000, -500, 1000, 250, 5)
    assert why == "" and s == Sticks(1.0, -0.5, 1.0, 0.25, 5)
    assert sticks_from_wire(0, 0, 500, 0)[0] == Sticks(0.0, 0.0, 0.0, 0.0)  # z 500: throttle centred
    assert sticks_from_wire(0, 0, 0, 0)[0].throttle == -1.0
    unused = sticks_from_wire(AXIS_UNUSED, AXIS_UNUSED, AXIS_UNUSED, AXIS_UNUSED)[0]
    assert unused == Sticks(0.0, 0.0, 0.0, 0.0)  # INT16_MAX: the axis is not used, read centred


@pytest.mark.parametrize("axes, words", [((1001, 0, 500, 0), "x = 1001 is outside [-1000, 1000]"),
                                         ((0, -1001, 500, 0), "y = -1001"), ((0, 0, -1, 0), "z = -1 is outside [0"),
                                         ((0, 0, 1001, 0), "z = 1001"), ((0, 0, 500, -32768), "r = -32768")])
def test_out_of_range_axes_are_refused_with_the_reason(axes, words):
    s, why = sticks_from_wire(*axes)
    assert s is None and words in why


def test_expo_and_dead_zone_are_px4s():
    assert expo_deadzone(0.09, 0.6, 0.1) == 0.0 and expo_deadzone(1.0, 0.6, 0.1) == pytest.approx(1.0)
    d = (0.55 - 0.1) / 0.9  # dead zone first, then (1 − e)·v + e·v³
    assert expo_deadzone(0.55, 0.6, 0.1) == pytest.approx(0.4 * d + 0.6 * d ** 3)
    assert expo_deadzone(-0.55, 0.6, 0.1) == pytest.approx(-(0.4 * d + 0.6 * d ** 3))


def test_stabilized_throttle_curve_and_tilts():
    w = 10.0  # the weight: MPC_THR_HOVER (0.5) holds it
    assert throttle_thrust(0.0, w) == pytest.approx(w)
    assert throttle_thrust(-1.0, w) == pytest.approx(w * 0.08 / 0.5) and throttle_thrust(1.0, w) == pytest.approx(2 * w)
    tilt = math.radians(35.0)
    roll, pitch, dyaw = stabilized_tilt(Sticks(1.0, 0.0, 0.0, 0.0), tilt)  # pitch forward: nose down (+θ FLU)
    assert (roll, pitch, dyaw) == pytest.approx((0.0, tilt, 0.0), abs=1e-12)
    roll, pitch, _ = stabilized_tilt(Sticks(0.0, 1.0, 0.0, 0.0), tilt)  # roll right: right wing down (+φ)
    assert (roll, pitch) == pytest.approx((tilt, 0.0), abs=1e-12)
    roll, pitch, _ = stabilized_tilt(Sticks(1.0, 1.0, 0.0, 0.0), tilt)  # a corner is limited to unit length
    assert math.acos(math.cos(roll) * math.cos(pitch)) == pytest.approx(tilt, abs=1e-9)
    assert altitude_tilt(Sticks(1.0, 0.0, 0.0, 0.0), tilt) == pytest.approx((0.0, tilt))


def test_position_sticks_accelerate_to_mpc_vel_manual_and_stop_when_centred():
    lim = StickLimits()
    p = PositionSticks((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), math.pi / 2)  # nose west (NWU +y)
    for _ in range(500):  # 10 s at 50 Hz, full forward
        pt = p.step(0.0, 0.02, Sticks(1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 5.0), lim)
    assert pt.vy == pytest.approx(lim.vel_manual_mps, abs=0.3) and abs(pt.vx) < 1e-9 and pt.z == 5.0
    for _ in range(500):
        pt = p.step(0.0, 0.02, Sticks(0.0, 0.0, 0.0, 0.0), (1.0, 2.0, 5.0), lim)
    assert (pt.vx, pt.vy, pt.x, pt.y) == (0.0, 0.0, 1.0, 2.0)  # stopped, the position locked where the vehicle is


def test_manual_control_loss_row_fires_nav_rcl_act_once_heard_in_flight_and_not_in_excepted_modes():
    base = dict(flying=True, offboard_mode=False, battery_remaining=1.0, battery_percent=100, from_home_m=0.0,
                above_home_m=5.0, gcs_silent_s=None, offboard_silent_s=None)
    s = FlightSettings()
    assert s.rc_loss_s == 0.5 and s.rc_loss_action == 2  # PX4's defaults: 0.5 s, return
    never = failsafes.Facts(**base, manual_silent_s=None)
    assert failsafes.evaluate(never, s, frozenset()) == (frozenset(), ())
    lost = failsafes.Facts(**base, manual_silent_s=0.6)
    latched, out = failsafes.evaluate(lost, s, frozenset())
    assert "manual control lost" in latched and out[0].mode is Mode.AUTO_RTL
    assert out[0].text == "manual control lost: failsafe, returning"
    excepted = failsafes.Facts(**base, manual_silent_s=0.6, manual_excepted=True)
    assert failsafes.evaluate(excepted, s, frozenset()) == (frozenset(), ())  # waits until it may act
    back = failsafes.Facts(**base, manual_silent_s=0.0)
    latched, out = failsafes.evaluate(back, s, latched)
    assert "manual control lost" not in latched and out[0].text == "manual control regained"
    for mask, mode, excepted_ in ((1, Mode.AUTO_MISSION, True), (1, Mode.AUTO_LOITER, False),
                                  (2, Mode.AUTO_LOITER, True), (2, Mode.AUTO_FOLLOW_TARGET, True),
                                  (4, Mode.OFFBOARD, True), (7, Mode.POSCTL, False), (0, Mode.AUTO_RTL, False)):
        assert failsafes.manual_loss_excepted(mode, mask) is excepted_, (mask, mode)


def test_follow_target_stands_at_the_distance_and_angle_from_the_targets_course():
    track = TargetTrack()
    f = FollowTarget(track, (0.0, -5.0, 8.0), 0.0, 0.0)
    fs = FollowSettings(distance_m=5.0, angle_deg=90.0)  # to its right
    t = 0.0
    for _ in range(1500):  # 30 s at 50 Hz, the target going north at 2 m/s (NWU +x), a fix each update
        track.take(TargetFix(t, (2.0 * t, 0.0, 0.0), (2.0, 0.0, 0.0)), fs.responsiveness)
        here = (2.0 * t, -5.0, 8.0)
        pt = f.step(t, 0.02, here, 0.0, fs)
        t += 0.02
    assert (pt.x - 2.0 * (t - 0.02), pt.y, pt.z) == pytest.approx((0.0, -5.0, 8.0), abs=0.05)  # east of it (−y)
    assert pt.vx == pytest.approx(2.0, abs=0.05) and pt.yaw == pytest.approx(math.pi / 2, abs=0.02)
    lost = f.step(t + 3.5, 0.02, (2.0 * t, -5.0, 8.0), 0.0, fs)  # no fix for 3 s: brake and hold
    assert lost.vx < pt.vx and lost.z == pytest.approx(8.0, abs=0.05)
