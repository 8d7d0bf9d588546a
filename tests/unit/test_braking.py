"""flightcore.nav.braking: the stop from the motion flown (PX4's stop point, FlightTaskAuto's smoothing reset with
the current velocity and acceleration) — exact at its start, continuous to the acceleration, within MPC_ACC_HOR and
MPC_JERK_AUTO, at rest where v²/(2a) + v·a/(2j) puts it; and the move that starts from that motion."""

import math

import numpy as np
import pytest

from flightcore.nav.braking import Braking, move_from, stop_pieces

ACC, JERK, DT = 3.0, 4.0, 1e-3


def _sample(traj, t0, t1, dt=DT):
    ts = np.arange(t0, t1, dt)
    return ts, np.array([traj.at(t)[:9] for t in ts])


@pytest.mark.parametrize("v0,a0", [(10.0, 0.0), (10.0, 2.5), (3.0, -5.0), (0.0, -2.0), (-4.0, 1.0), (0.02, 0.0),
                                   (5.0, -3.0), (14.0, -1.0)])
def test_a_stop_ends_at_rest_within_the_jerk_and_the_acceleration(v0, a0):
    v, a = v0, a0
    for d, j in stop_pieces(v0, a0, ACC, JERK):
        assert d > 0 and abs(j) <= JERK + 1e-12
        for u in np.linspace(0.0, d, 5):
            assert abs(a + j * u) <= max(ACC, abs(a0)) + 1e-9
        v, a = v + a * d + 0.5 * j * d * d, a + j * d
    assert abs(v) < 1e-9 and abs(a) < 1e-9


def test_braking_at_10_mps_stops_on_the_course_where_px4_predicts_and_holds():
    b = Braking((5.0, -2.0, 10.0), (6.0, -8.0, 0.0), (0.0, 0.0, 0.0), 3.0, 0.4)
    dist = 10.0 ** 2 / (2 * ACC) + 10.0 * ACC / (2 * JERK)  # the S-curve's run: 20.4 m
    assert math.dist(b.stop_point, (5.0 + 0.6 * dist, -2.0 - 0.8 * dist, 10.0)) < 1e-6
    # PX4's preproject_stop_point puts it at v·(v/(2a) + 0.6 s) = 22.7 m: within it
    assert dist < 10.0 * (10.0 / (2 * ACC) + 0.6)
    ts, r = _sample(b, 2.99, b.end_s + 0.5)
    first = b.at(3.0)
    assert first[:9] == pytest.approx((5.0, -2.0, 10.0, 6.0, -8.0, 0.0, 0.0, 0.0, 0.0))
    assert np.hypot(r[:, 6], r[:, 7]).max() <= ACC + 1e-9
    assert np.abs(np.diff(r[:, 6:9], axis=0)).max() <= JERK * DT + 1e-9  # acceleration continuous
    assert np.abs(np.diff(r[:, 3:6], axis=0)).max() <= ACC * DT + 1e-9
    assert (r[:, 3] >= -1e-9).all() and (r[:, 4] <= 1e-9).all()  # never turns round
    assert b.at(b.end_s + 1.0)[:9] == pytest.approx((*b.stop_point, 0, 0, 0, 0, 0, 0))


def test_braking_carries_the_acceleration_flown_and_eases_off_a_climb_within_mpc_acc_down_max():
    b = Braking((0.0, 0.0, 5.0), (0.0, 3.0, 2.0), (0.0, 2.0, 1.0), 0.0, 0.0, acc_down_mps2=1.0)
    ts, r = _sample(b, 0.0, b.end_s + 0.1)
    assert r[0, 7] == pytest.approx(2.0) and r[0, 8] == pytest.approx(1.0)
    assert r[:, 8].min() >= -1.0 - 1e-9  # braking the climb: never pulling down harder than MPC_ACC_DOWN_MAX
    assert np.abs(np.diff(r[:, 6:9], axis=0)).max() <= JERK * DT + 1e-9
    assert r[-1, 3:9] == pytest.approx(np.zeros(6))


def test_braking_in_a_turn_lets_go_of_the_centripetal_acceleration_and_stops_close_to_the_course():
    b = Braking((0.0, 0.0, 10.0), (10.0, 0.0, 0.0), (0.0, 2.0, 0.0), 0.0, 0.0)  # an orbit's −v²/r across the course
    ts, r = _sample(b, 0.0, b.end_s + 0.1)
    assert b.end_s < 5.0 and 0.0 < b.stop_point[1] < 1.5  # on round the turn a little, not off sideways
    assert np.abs(np.diff(r[:, 6:9], axis=0)).max() <= JERK * DT + 1e-9
    assert np.abs(r[:, 6]).max() <= ACC + 1e-9 and np.abs(r[:, 7]).max() <= 2.0 + 1e-9  # per axis, as PX4's


@pytest.mark.parametrize("target", [(100.0, 0.0, 10.0), (-40.0, 20.0, 14.0), (0.0, 30.0, 10.0)])
def test_a_move_starts_from_the_motion_and_ends_at_rest_at_the_target(target):
    brake = Braking((0.0, 0.0, 10.0), (10.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, 0.0)
    m = move_from(brake, target, 5.0, 1.5, 1.0)
    ts, r = _sample(m, 1.0, 1.0 + m.duration + 0.5, 0.01)
    assert r[0, :6] == pytest.approx((0.0, 0.0, 10.0, 10.0, 0.0, 0.0))
    assert r[-1, :6] == pytest.approx((*target, 0.0, 0.0, 0.0), abs=1e-6)
    assert np.abs(np.diff(r[:, 6:9], axis=0)).max() < 0.1  # continuous (jerk within 2·MPC_JERK_AUTO)
    if target[0] < 0.0:  # behind: it stops before it turns round (no reversal while still braking)
        braking = ts < brake.end_s
        assert (r[braking, 3] >= -1e-9).all()
