"""Regressions found reviewing issue 15 (PX4 parity), each on the in-process vehicle (tests/vehicle_harness.py)
with a pymavlink client: what a hostile or careless client sent, and what the vehicle must do with it."""

import math

import pytest
from pymavlink.dialects.v20 import common as M
from test_commands_inprocess import take_off
from test_geofence_rally_inprocess import RALLY, download, home_of, rally_point, upload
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
