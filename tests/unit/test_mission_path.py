"""The fly-through path (flightcore.nav.mission_path): PX4's corner speed, and a leg-turn-leg path whose position,
velocity and acceleration are continuous and whose derivatives are exact, within MPC_ACC_HOR and MPC_JERK_AUTO."""

import math

import numpy as np
import pytest

from flightcore.nav.mission_path import (
    MIN_CORNER_SPEED_MPS,
    MPC_ACC_HOR,
    MPC_JERK_AUTO,
    Corner,
    Line,
    Path,
    RoiYaw,
    YawBlend,
    corner_speed,
    stop_speed,
)


def test_corner_speed_is_px4s_turn_rule():
    a = (0.0, 0.0, 3.0)
    w = (30.0, 0.0, 3.0)
    # PX4: √(MPC_XY_TRAJ_P·MPC_ACC_HOR·r·tan(α/2)), α = π straight on, π/2 a right angle, 0 a reversal
    assert corner_speed(a, w, (30.0, 30.0, 3.0), 2.0, 5.0) == pytest.approx(math.sqrt(0.5 * 3.0 * 2.0))
    assert corner_speed(a, w, (60.0, 0.0, 3.0), 2.0, 5.0) == pytest.approx(5.0)  # straight on: the cruise speed
    assert corner_speed(a, w, (0.0, 1.0, 3.0), 2.0, 5.0) < MIN_CORNER_SPEED_MPS  # almost back: the executor stops
    assert corner_speed(a, w, (31.0, 0.5, 3.0), 2.0, 5.0) == 0.0  # next inside the acceptance radius: stop
    assert corner_speed(a, w, (34.0, 0.0, 3.0), 2.0, 5.0) < 1.5  # it must still stop at the next one
    # computeMaxSpeedFromDistance: from the speed it gives, the braking distance is the one asked for
    v = stop_speed(MPC_JERK_AUTO, MPC_ACC_HOR, 10.0)
    assert v ** 2 / (2 * MPC_ACC_HOR) + 2 * MPC_ACC_HOR * v / MPC_JERK_AUTO == pytest.approx(10.0)


def _sample(path, dt=1e-3):
    ts = np.arange(path.t0, path.end_s + 0.5, dt)
    refs = [path.at(float(t)) for t in ts]
    p = np.array([[r.x_m, r.y_m, r.z_m] for r in refs])
    v = np.array([[r.vx_mps, r.vy_mps, r.vz_mps] for r in refs])
    a = np.array([[r.ax_mps2, r.ay_mps2, r.az_mps2] for r in refs])
    return ts, p, v, a


def test_a_turn_between_two_lines_is_smooth_exact_and_within_the_limits():
    w0, w1, w2 = (0.0, 0.0, 3.0), (20.0, 0.0, 3.0), (20.0, 20.0, 5.0)  # a right turn that also climbs
    vc = corner_speed(w0, w1, w2, 2.0, 5.0)
    u_out = np.subtract(w2, w1) / np.linalg.norm(np.subtract(w2, w1))
    corner = Corner.plan(w1, (1.0, 0.0, 0.0), tuple(u_out), 2.0, vc)
    lines = (Line.plan(w0, corner.entry, 0.0, vc, 5.0, MPC_ACC_HOR, MPC_JERK_AUTO),
             Line.plan(corner.exit, w2, vc, 0.0, 5.0, MPC_ACC_HOR, MPC_JERK_AUTO))
    path = Path.of(10.0, (lines[0], corner, lines[1]), YawBlend.between(10.0, 0.0, 1.0))
    dt = 1e-3
    ts, p, v, a = _sample(path, dt)
    # continuous: no step in position, velocity or acceleration from one millisecond to the next
    assert np.abs(np.diff(p, axis=0)).max() < 5.1 * dt and np.abs(np.diff(v, axis=0)).max() < 3.1 * dt
    assert np.abs(np.diff(a, axis=0)).max() < 4.1 * dt
    # exact derivatives: they match the numerical ones
    assert np.abs(np.gradient(p, dt, axis=0) - v)[2:-2].max() < 1e-3
    assert np.abs(np.gradient(v, dt, axis=0) - a)[2:-2].max() < 2e-3
    assert np.linalg.norm(a, axis=1).max() <= MPC_ACC_HOR + 1e-6  # within MPC_ACC_HOR, MPC_JERK_AUTO
    assert (np.abs(np.diff(a, axis=0)) / dt).max() <= MPC_JERK_AUTO + 1e-3
    near = np.linalg.norm(p - np.array(w1), axis=1)
    assert near.min() < 2.0 and np.linalg.norm(v[near.argmin()]) > 1.0  # inside the radius, not stopped
    assert np.allclose(p[-1], w2) and np.allclose(v[-1], 0.0)  # the last one is stopped at
    assert path.at(10.0).yaw_rad == 0.0 and path.at(path.end_s).yaw_rad == pytest.approx(1.0)


def test_a_straight_through_corner_is_the_line_itself():
    c = Corner.plan((10.0, 0.0, 2.0), (1.0, 0.0, 0.0), (1.0, 0.0, 0.0), 2.0, 4.0)
    for t in np.linspace(0.0, c.duration, 7):
        p, v, a = c.at(float(t))
        assert p == pytest.approx((8.0 + 4.0 * t, 0.0, 2.0)) and v == pytest.approx((4.0, 0, 0)) and \
            a == pytest.approx((0, 0, 0), abs=1e-9)


def test_roi_yaw_points_at_the_roi_with_its_exact_rate():
    line = Line.plan((0.0, 0.0, 3.0), (20.0, 0.0, 3.0), 3.0, 3.0, 3.0, MPC_ACC_HOR, MPC_JERK_AUTO)
    path = Path.of(0.0, (line,), YawBlend.between(0.0, 0.0, None))
    roi = RoiYaw.start(path, (10.0, -10.0, 0.0), 0.0, 0.0)
    dt = 1e-4
    for t in (1.0, 2.5, 3.0, 5.0):
        r = roi.at(t)
        if t > roi.duration:
            assert r.yaw_rad == pytest.approx(math.atan2(-10.0 - r.y_m, 10.0 - r.x_m))
        assert r.yaw_rate_radps == pytest.approx((roi.at(t + dt).yaw_rad - roi.at(t - dt).yaw_rad) / (2 * dt), rel=1e-3)
        assert r.yaw_acc_radps2 == pytest.approx(
            (roi.at(t + dt).yaw_rate_radps - roi.at(t - dt).yaw_rate_radps) / (2 * dt), rel=1e-3, abs=1e-6)


def test_a_half_turn_toward_the_roi_keeps_its_direction_and_the_yaw_rate_limit():
    line = Line.plan((0.0, 0.0, 3.0), (0.0, 20.0, 3.0), 2.0, 2.0, 2.0, MPC_ACC_HOR, MPC_JERK_AUTO)
    path = Path.of(0.0, (line,), YawBlend.between(0.0, 0.0, None))
    roi = RoiYaw.start(path, (-30.0, 0.0, 0.0), 0.0, 0.0)  # right behind: the bearing drifts through ±π as it flies
    rates = np.array([roi.at(float(t)).yaw_rate_radps for t in np.arange(0.0, 10.0, 1e-3)])
    # continuous, and the turn at ~0.8 rad/s plus the bearing's own rate as it flies past
    assert np.abs(np.diff(rates)).max() < 1e-2 and np.abs(rates).max() <= 0.95
