"""Geofence and rally points against the in-process vehicle (tests/vehicle_harness.py), with pymavlink as a GCS
does it: the FENCE and RALLY lists uploaded, downloaded and cleared apart from the mission; every bad fence
refused with PX4's result and a STATUSTEXT, the stored lists left as they were; a mission and a reposition that
leave the fence refused; a flight that breaches a polygon fence and holds or returns as GF_ACTION says; a return
to the nearest rally point; AUTOPILOT_VERSION's capability bits."""

import math

import missionproto
import pytest
from missionproto import REL, fence_items, item, same
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from vehicle_harness import Client, InProcessVehicle

from flightmath.geo import Home, ned_to_geodetic

FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
NAN7 = (math.nan,) * 7
SQUARE = ("polygon", True, [(10.0, -10.0), (10.0, 10.0), (-10.0, 10.0), (-10.0, -10.0)])  # ±10 m around home


def home_of(c: Client) -> Home:
    h = c.expect("HOME_POSITION")
    return Home(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)


def upload(c: Client, items, mission_type=0):
    return missionproto.upload(c, items, 30.0, clock=c.clock, mission_type=mission_type)


def download(c: Client, mission_type=0):
    return missionproto.download(c, 30.0, clock=c.clock, mission_type=mission_type)


def rally_point(seq, home, n, e, z=0.0):
    return item(seq, M.MAV_CMD_NAV_RALLY_POINT, n, e, z, home)


@pytest.fixture
def vehicle():
    return InProcessVehicle()


def take_off(api):
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, *NAN7).result == M.MAV_RESULT_ACCEPTED
    api.expect("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 2300, timeout_s=20)


def reposition(api, home, north, east):
    lat, lon, _ = ned_to_geodetic(home, north, east, 0.0)
    return api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, math.nan)


def test_fence_and_rally_lists_are_kept_apart_downloaded_and_cleared(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    mission = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home), item(1, M.MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0, home)]
    fence = fence_items(home, [SQUARE, ("circle", False, (5.0, 5.0), 2.0), ("circle", True, (0.0, 0.0), 30.0)])
    rally = [rally_point(0, home, 30.0, 0.0), rally_point(1, home, -30.0, 0.0, 5.0)]
    assert upload(c, mission) == M.MAV_MISSION_ACCEPTED
    assert upload(c, fence, FENCE) == M.MAV_MISSION_ACCEPTED
    assert c.text(lambda t: t.startswith("fence of")) == "fence of 6 items accepted"
    assert upload(c, rally, RALLY) == M.MAV_MISSION_ACCEPTED
    for mission_type, sent in ((0, mission), (FENCE, fence), (RALLY, rally)):
        back = download(c, mission_type)
        assert len(back) == len(sent) and all(same(a, b) for a, b in zip(sent, back, strict=True)), back
    areas = vehicle.commander.fence.areas
    assert len(areas) == 3 and areas[0].inclusion and not areas[1].inclusion
    assert vehicle.commander.rally_points[1] == (pytest.approx(-30.0, abs=0.01), pytest.approx(0.0, abs=0.01), 5.0)
    # Clearing one type leaves the others; MAV_MISSION_TYPE_ALL clears all three.
    c.mav.mission_clear_all_send(c.target_system, 1, RALLY)
    ack = c.expect("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, RALLY)
    assert download(c, RALLY) == [] and vehicle.commander.rally_points == ()
    assert len(download(c, FENCE)) == 6 and len(download(c)) == 2
    c.mav.mission_clear_all_send(c.target_system, 1, M.MAV_MISSION_TYPE_ALL)
    assert c.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert download(c, FENCE) == [] and download(c) == [] and not vehicle.commander.fence
    # An empty upload of a type clears it too; a type the vehicle does not keep is INVALID, as PX4 answers.
    assert upload(c, rally, RALLY) == M.MAV_MISSION_ACCEPTED and upload(c, [], RALLY) == M.MAV_MISSION_ACCEPTED
    assert download(c, RALLY) == []
    c.mav.mission_count_send(c.target_system, 1, 2, 7)
    assert c.expect("MISSION_ACK").type == M.MAV_MISSION_INVALID


def test_every_bad_fence_is_refused_and_the_stored_lists_stay(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    good = fence_items(home, [SQUARE])
    rally = [rally_point(0, home, 30.0, 0.0)]
    assert upload(c, good, FENCE) == M.MAV_MISSION_ACCEPTED and upload(c, rally, RALLY) == M.MAV_MISSION_ACCEPTED
    flown = vehicle.commander.fence
    bowtie = ("polygon", True, [(10.0, -10.0), (-10.0, 10.0), (10.0, 10.0), (-10.0, -10.0)])
    cases = [
        (fence_items(home, [("polygon", True, [(10.0, 0.0), (-10.0, 0.0)])]), M.MAV_MISSION_ERROR, "at least 3"),
        (fence_items(home, [bowtie]), M.MAV_MISSION_ERROR, "cross"),
        (fence_items(home, [("circle", True, (0.0, 0.0), 0.0)]), M.MAV_MISSION_INVALID_PARAM1, "radius 0"),
        (fence_items(home, [("circle", False, (0.0, 0.0), -5.0)]), M.MAV_MISSION_INVALID_PARAM1, "radius -5"),
        (fence_items(home, [SQUARE])[:3] + [(3, *fence_items(home, [("polygon", True, SQUARE[2][:3])])[2][1:])],
         M.MAV_MISSION_ERROR, "has 4 vertices"),  # the last vertex says 3: inconsistent counts
        ([(0, REL, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 1, 5.0, 0, 0, 0, 91 * 10**7, 0, 0.0)],
         M.MAV_MISSION_INVALID_PARAM5_X, "latitude"),
    ]
    for items, result, words in cases:
        assert upload(c, items, FENCE) == result, words
        assert words in c.text(lambda t: t.startswith("fence refused")), words
        back = download(c, FENCE)
        assert len(back) == len(good) and all(same(a, b) for a, b in zip(good, back, strict=True))
        assert vehicle.commander.fence is flown
    # A rally list of a wrong item is refused the same way and leaves the old one.
    assert upload(c, [item(0, M.MAV_CMD_NAV_WAYPOINT, home=home)], RALLY) == M.MAV_MISSION_UNSUPPORTED
    assert "not a rally point" in c.text(lambda t: t.startswith("rally point list refused"))
    assert len(download(c, RALLY)) == 1 and len(vehicle.commander.rally_points) == 1


def test_an_area_that_does_not_hold_home_is_dropped_as_px4_does(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    away = ("polygon", True, [(50.0, -10.0), (50.0, 10.0), (30.0, 10.0), (30.0, -10.0)])
    assert upload(c, fence_items(home, [SQUARE, away]), FENCE) == M.MAV_MISSION_ACCEPTED
    assert c.text(lambda t: "Geofence invalid" in t) == "Geofence invalid, doesn't contain Home position"
    assert len(vehicle.commander.fence.areas) == 1 and len(download(c, FENCE)) == 8  # the list stays whole


def test_a_mission_and_a_reposition_that_leave_the_fence_are_refused(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    assert upload(c, fence_items(home, [SQUARE]), FENCE) == M.MAV_MISSION_ACCEPTED
    inside = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home), item(1, M.MAV_CMD_NAV_WAYPOINT, 5.0, 5.0, 3.0, home)]
    assert upload(c, inside) == M.MAV_MISSION_ACCEPTED
    # A region of interest outside is no place flown to: PX4's item_contains_position leaves it out.
    roi = item(2, M.MAV_CMD_DO_SET_ROI_LOCATION, 40.0, 0.0, 0.0, home)
    assert upload(c, inside + [roi]) == M.MAV_MISSION_ACCEPTED
    assert upload(c, inside) == M.MAV_MISSION_ACCEPTED
    leaves = inside + [item(2, M.MAV_CMD_NAV_WAYPOINT, 25.0, 0.0, 3.0, home)]
    assert upload(c, leaves) == M.MAV_MISSION_DENIED
    assert c.text(lambda t: "mission refused" in t) == "mission refused: Geofence violation for waypoint 3"
    assert len(download(c)) == 2 and len(vehicle.commander.mission.items) == 2
    take_off(c)
    assert reposition(c, home, 25.0, 0.0).result == M.MAV_RESULT_DENIED
    assert c.text(lambda t: "reposition" in t) == "reposition refused: outside the geofence"
    s = vehicle.state
    assert math.hypot(s.x_m, s.y_m) < 0.5  # still where it was
    assert reposition(c, home, 5.0, 0.0).result == M.MAV_RESULT_ACCEPTED  # inside: flown


def test_an_offboard_position_outside_the_fence_is_rejected(vehicle):
    api = vehicle.client("api")
    home = home_of(api)
    assert upload(api, fence_items(home, [SQUARE]), FENCE) == M.MAV_MISSION_ACCEPTED
    pos_only = 0b0000_1111_1111_1000
    setpoints = vehicle.face.setpoints

    def local(north, east):
        api.mav.set_position_target_local_ned_send(0, vehicle.sysid, 1, M.MAV_FRAME_LOCAL_NED, pos_only,
                                                   north, east, -3.0, 0, 0, 0, 0, 0, 0, 0, 0)
        vehicle.run(0.05)

    local(25.0, 0.0)  # GF_ACTION 2 (hold) acts: refused, said, not flown
    assert "outside the geofence" in api.text(lambda t: t.startswith("rejected"))
    assert setpoints.rejected == 1 and vehicle.commander.offboard_setpoint is None
    local(5.0, 0.0)  # inside: taken
    assert setpoints.rejected == 1 and vehicle.commander.offboard_setpoint is not None
    api.set_param("GF_ACTION", 1, int32=True)  # warning only: PX4's geofence_allows_position lets it through
    local(25.0, 0.0)
    assert setpoints.rejected == 1


@pytest.mark.parametrize("action,mode,text", [(2, "LOITER", "geofence breached: holding"),
                                              (3, "RTL", "geofence breached: returning")])
def test_a_polygon_breach_is_flown_as_gf_action_says(vehicle, action, mode, text):
    api = vehicle.client("api")
    home = home_of(api)
    api.set_param("RTL_RETURN_ALT", 3.0)
    assert upload(api, fence_items(home, [SQUARE]), FENCE) == M.MAV_MISSION_ACCEPTED
    take_off(api)
    # GF_ACTION 0 lets a target outside through (PX4's geofence_allows_position); the fence on again is breached.
    api.set_param("GF_ACTION", 0, int32=True)
    assert reposition(api, home, 25.0, 0.0).result == M.MAV_RESULT_ACCEPTED
    api.set_param("GF_ACTION", action, int32=True)
    assert api.text(lambda t: t.startswith("geofence"), timeout_s=15) == text
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == mode, timeout_s=2)
    assert not api.expect("SYS_STATUS").onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    if action == 2:  # held near the edge it crossed: braked, not flown on to the 25 m target
        vehicle.run(4.0)
        assert 9.5 < vehicle.state.x_m < 15.0
    else:  # back over home (it lands there: tests/closed_loop/test_mavlink_face_inprocess.py)
        api.expect("LOCAL_POSITION_NED", lambda m: math.hypot(m.x, m.y) < 0.5, timeout_s=30)


def test_a_fence_the_stored_mission_leaves_makes_it_unflyable_as_px4_does(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    mission = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home), item(1, M.MAV_CMD_NAV_WAYPOINT, 25.0, 0.0, 3.0, home)]
    assert upload(c, mission) == M.MAV_MISSION_ACCEPTED
    assert upload(c, fence_items(home, [SQUARE]), FENCE) == M.MAV_MISSION_ACCEPTED  # the fence itself is taken
    assert c.text(lambda t: "Geofence violation" in t) == "Geofence violation for waypoint 2"
    assert c.command(M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_DENIED
    assert "refused: Geofence violation for waypoint 2" in c.text(lambda t: "AUTO.MISSION refused" in t)
    assert len(download(c)) == 2  # kept, as PX4 keeps it
    c.mav.mission_clear_all_send(c.target_system, 1, FENCE)  # the fence gone, the mission may fly again
    assert c.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert not vehicle.commander.conditions.mission_invalid


def test_gf_predict_breaches_before_the_fence_is_reached(vehicle):
    """GF_PREDICT 1: PX4 tests where the vehicle would stop — with its braking model (from MPC_ACC_HOR_MAX, still
    speeding up) a vehicle at 2 m/s stops ~12 m on — so a reposition 6 m towards a 10 m edge is a breach on the way."""
    api = vehicle.client("api")
    home = home_of(api)
    assert upload(api, fence_items(home, [SQUARE]), FENCE) == M.MAV_MISSION_ACCEPTED
    api.set_param("GF_PREDICT", 1, int32=True)
    take_off(api)
    vehicle.run(2.0)
    assert reposition(api, home, 6.0, 0.0).result == M.MAV_RESULT_ACCEPTED  # the target is inside
    assert api.text(lambda t: t.startswith("geofence"), timeout_s=10) == "geofence breached: holding"
    assert vehicle.state.x_m < 6.0  # announced well inside the fence
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER", timeout_s=2)


def test_rtl_goes_to_the_nearest_rally_point(vehicle):
    api = vehicle.client("api")
    home = home_of(api)
    api.set_param("RTL_RETURN_ALT", 3.0)
    rally = [rally_point(0, home, 30.0, 0.0), rally_point(1, home, -30.0, 0.0)]
    assert upload(api, rally, RALLY) == M.MAV_MISSION_ACCEPTED
    take_off(api)
    assert reposition(api, home, 18.0, 0.0).result == M.MAV_RESULT_ACCEPTED
    vehicle.run_until(lambda: vehicle.state.x_m > 17.0, 15, "18 m north")
    assert api.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED  # RTL_TYPE 0
    api.expect("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND, timeout_s=40)
    s = vehicle.state
    assert math.hypot(s.x_m - 30.0, s.y_m) < 0.5  # landed on the rally point 12 m away, not at home 18 m away


def test_autopilot_version_advertises_fence_and_rally(vehicle):
    api = vehicle.client("api")
    assert api.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
    caps = api.last["AUTOPILOT_VERSION"].capabilities  # sent before the ACK
    assert caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE and caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY


def test_rtl_type_1_goes_to_the_missions_landing(vehicle):
    """RTL_TYPE 1: a rally point or the mission's landing (its NAV_LAND after DO_LAND_START) before home."""
    api = vehicle.client("api")
    home = home_of(api)
    api.set_param("RTL_RETURN_ALT", 3.0)
    api.set_param("RTL_TYPE", 1, int32=True)
    mission = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home),
               item(1, M.MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, 3.0, home),
               item(2, M.MAV_CMD_DO_LAND_START, home=home, frame=M.MAV_FRAME_MISSION),
               item(3, M.MAV_CMD_NAV_LAND, 0.0, 12.0, 0.0, home)]
    assert upload(api, mission) == M.MAV_MISSION_ACCEPTED
    take_off(api)
    assert api.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED  # home is nearer: not taken
    # Over the landing 12 m east (NED y 12), and down there (the rally test waits for the touchdown).
    api.expect("LOCAL_POSITION_NED", lambda m: math.hypot(m.x, m.y - 12.0) < 0.5 and m.vz > 0.3, timeout_s=30)
