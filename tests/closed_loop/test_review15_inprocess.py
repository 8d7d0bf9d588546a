"""Regressions found reviewing issue 15 (PX4 parity), each on the in-process vehicle (tests/vehicle_harness.py)
with a pymavlink client: what a hostile or careless client sent, and what the vehicle must do with it."""

import math

import pytest
from missionproto import fence_items
from pymavlink.dialects.v20 import common as M
from test_commands_inprocess import take_off
from test_geofence_rally_inprocess import FENCE, RALLY, SQUARE, download, home_of, rally_point, upload
from vehicle_harness import InProcessVehicle


@pytest.mark.parametrize("north_m, z_m, result, why", [
    (30.0, 1e9, M.MAV_MISSION_INVALID_PARAM7, "above the ceiling"),  # RTL would climb towards it for ever
    (20e3, 5.0, M.MAV_MISSION_INVALID_PARAM5_X, "from home, beyond"),  # RTL_TYPE 1/5 would fly 20 km
])
def test_a_rally_point_beyond_the_vehicles_bounds_is_refused_and_the_old_list_kept(north_m, z_m, result, why):
    v = InProcessVehicle()
    c = v.client("api")
    home = home_of(c)
    assert upload(c, [rally_point(0, home, 30.0, 0.0)], RALLY) == M.MAV_MISSION_ACCEPTED
    assert upload(c, [rally_point(0, home, 30.0, 0.0), rally_point(1, home, north_m, 0.0, z_m)], RALLY) == result
    assert why in c.text(lambda t: t.startswith("rally point list refused"))
    assert len(download(c, RALLY)) == 1 and len(v.commander.rally_points) == 1


def test_rtl_to_a_home_set_here_in_flight_lands_on_the_ground_under_it():
    """DO_SET_HOME param1 1 in the air puts home at the height flown (PX4's setHomePosition); PX4's RTL then lands
    with its land detector. The return used to aim 0.3 m under home's height and hover there for ever."""
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    assert api.command(M.MAV_CMD_DO_SET_HOME, 1).result == M.MAV_RESULT_ACCEPTED and v.commander.home[2] > 2.0
    assert api.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.commander.status.landed, 10.0, "the landing under home")
    assert v.state.z_m < 0.1


def test_the_longest_message_interval_is_answered_not_failed():
    """SET_MESSAGE_INTERVAL of 1e30 µs was kept as 2³¹ µs, one more than MESSAGE_INTERVAL's int32 holds: the
    GET_MESSAGE_INTERVAL after it could not be packed and was answered FAILED."""
    v = InProcessVehicle()
    api = v.client("api")
    assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ODOMETRY, 1e30).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ODOMETRY).result == M.MAV_RESULT_ACCEPTED
    mi = api.last["MESSAGE_INTERVAL"]
    assert (mi.message_id, mi.interval_us) == (M.MAVLINK_MSG_ID_ODOMETRY, 2**31 - 1) and v.face.commands.failed == 0


def test_offboard_x_y_position_with_z_by_velocity_climbs_as_px4_flies_it():
    """LOCAL_NED with the z position ignored and vz used (x, y held, climb at 0.5 m/s): PX4 leaves the ignored
    component NaN, uncontrolled. The whole position vector used to be flown, its ignored z 0: the ground."""
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    m = v.record.measured
    z0 = m.z_m
    mask = (1 << 2) | (1 << 3) | (1 << 4) | (7 << 6) | (1 << 11)  # z, vx, vy, accelerations, yaw rate ignored
    for i in range(100):
        api.mav.set_position_target_local_ned_send(0, v.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask, m.x_m, -m.y_m, 0.0,
                                                   9.0, 9.0, -0.5, 0, 0, 0, 0, 0)  # vx, vy ignored: not flown
        if i == 2:
            assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
        v.run(0.02)
    s = v.state
    assert v.commander.status.mode.name == "OFFBOARD" and s.z_m > z0 + 0.5
    assert math.hypot(s.x_m - m.x_m, s.y_m - m.y_m) < 0.2


def test_a_fence_polygon_closed_as_a_ring_is_taken():
    """A polygon whose last vertex repeats its first (a GeoJSON ring): PX4 takes it, and it is a simple polygon. The
    self-crossing check read the zero-length closing edge as two edges that touch ("edges 0-1 and 3-4 cross")."""
    v = InProcessVehicle()
    c = v.client("api")
    home = home_of(c)
    kind, inclusion, vertices = SQUARE
    assert upload(c, fence_items(home, [(kind, inclusion, vertices + vertices[:1])]), FENCE) == M.MAV_MISSION_ACCEPTED
    fence = v.commander.fence
    assert fence and fence.contains(0.0, 0.0) and not fence.contains(12.0, 0.0) and len(download(c, FENCE)) == 5


def test_the_geofence_is_tested_at_5_hz_not_every_tick(monkeypatch):
    """PX4's navigator tests its geofence every 0.2 s (GF_PREDICT's braking point allows for that interval); testing
    a 256-vertex fence at every 1 kHz tick cost ~40 us of a ~90 us core tick."""
    from flightcore.nav import geofence

    calls = []
    real = geofence.breached
    monkeypatch.setattr(geofence, "breached", lambda *a: calls.append(1) or real(*a))
    v = InProcessVehicle()
    c = v.client("api")
    assert upload(c, fence_items(home_of(c), [SQUARE]), FENCE) == M.MAV_MISSION_ACCEPTED
    calls.clear()
    v.run(1.0)
    assert 4 <= len(calls) <= 6
