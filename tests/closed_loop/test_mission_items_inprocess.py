"""Missions as PX4 flies them, with pymavlink on the in-process vehicle (tests/vehicle_harness.py): waypoints flown
through inside their acceptance radius (not stopped at), and the items QGroundControl's plan editor offers a PX4
multicopter — NAV_LOITER_UNLIM, NAV_DELAY, DO_JUMP with its counter, DO_SET_ROI_LOCATION / DO_SET_ROI_NONE,
DO_SET_HOME, DO_LAND_START — and the refusals PX4 gives (NAV_LOITER_TURNS, CONDITION_YAW, a DO_JUMP to a missing
item or in a loop, out-of-range params), each leaving the old mission as it was."""

import math

import missionproto
import pytest
from missionproto import REL, item
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightmath.geo import DEFAULT_HOME, Home

H = DEFAULT_HOME  # the in-process vehicle's home

MISSION = M.MAV_FRAME_MISSION
WP = M.MAV_CMD_NAV_WAYPOINT


def home_of(c) -> Home:
    h = c.expect("HOME_POSITION")
    return Home(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)


def upload(c, items):
    return missionproto.upload(c, items, 30.0, clock=c.clock)


def start(c):
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED


def fly_recording(v, c, done, timeout_s=90.0):
    """Fly until `done(reached)`; → (reached seqs, MISSION_CURRENT seqs, horizontal speed at each reached); the
    yaw at each reached in `v.yaw_at`."""
    reached, current, speed_at = [], [], {}
    v.yaw_at = {}
    while not done(reached):
        m = c.expect(["MISSION_ITEM_REACHED", "MISSION_CURRENT"], timeout_s=timeout_s)
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
            s = v.commander._state
            speed_at[m.seq] = math.hypot(s.vx_nwu_mps, s.vy_nwu_mps)
            v.yaw_at[m.seq] = s.yaw_rad
        elif not current or current[-1] != m.seq:
            current.append(m.seq)
    return reached, current, speed_at


def test_waypoints_are_flown_through_and_the_last_one_is_stopped_at():
    v = InProcessVehicle()
    c = v.client("api")
    home = home_of(c)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=5.0, home=home),
            item(1, WP, 25.0, 0.0, 5.0, home),  # a right angle: PX4's corner speed √(0.5·3·2·tan 45°) = 1.7 m/s
            item(2, WP, 25.0, 25.0, 5.0, home),  # a 45° turn: faster
            item(3, WP, 45.0, 45.0, 5.0, home, p1=1.0)]  # a hold time: stop
    assert upload(c, plan) == M.MAV_MISSION_ACCEPTED
    start(c)
    reached, current, speed = fly_recording(v, c, lambda r: 3 in r)
    assert reached == [0, 1, 2, 3] and current == [0, 1, 2, 3]
    assert 1.0 < speed[1] < 2.5, speed  # flown through at the corner speed, not stopped at
    assert speed[2] > speed[1] + 0.5, speed  # a gentler turn is flown faster
    assert speed[3] < 0.5, speed  # a hold time stops it
    # the nose toward the waypoint it flies to (PX4's MPC_YAW_MODE 0): north, east, north-east (NWU yaw 0, −90°, −45°)
    for seq, bearing in ((1, 0.0), (2, -math.pi / 2), (3, -math.pi / 4)):
        assert abs(math.remainder(v.yaw_at[seq] - bearing, 2 * math.pi)) < math.radians(5), v.yaw_at


def test_do_jump_repeats_with_its_counter_and_mission_current_never_shows_it():
    v = InProcessVehicle()
    c = v.client("api")
    home = home_of(c)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home),
            item(1, WP, 6.0, 0.0, 3.0, home),
            item(2, WP, 6.0, 6.0, 3.0, home),
            item(3, M.MAV_CMD_DO_JUMP, home=home, frame=MISSION, p1=1, p2=2),  # two jumps: 1-2 flown three times
            item(4, M.MAV_CMD_DO_LAND_START, home=home, frame=MISSION),
            item(5, M.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, home)]
    assert upload(c, plan) == M.MAV_MISSION_ACCEPTED
    assert v.commander.mission.land_start_index() == 4  # for RTL_TYPE's mission landing
    start(c)
    reached, current, _ = fly_recording(v, c, lambda r: 5 in r, timeout_s=120)
    assert reached == [0, 1, 2, 1, 2, 1, 2, 4, 5], reached
    assert 3 not in current and current == [0, 1, 2, 1, 2, 1, 2, 5], current


def test_roi_points_the_nose_while_flying_then_delay_holds_and_loiter_unlim_stays():
    v = InProcessVehicle()
    c = v.client("api")
    home = home_of(c)
    roi_ne = (0.0, 30.0)  # 30 m east of home
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home),
            item(1, M.MAV_CMD_DO_SET_ROI_LOCATION, *roi_ne, 0.0, home),
            item(2, WP, 25.0, 0.0, 3.0, home),
            item(3, M.MAV_CMD_DO_SET_ROI_NONE, home=home, frame=MISSION),
            item(4, M.MAV_CMD_NAV_DELAY, home=home, frame=MISSION, p1=2.0),
            item(5, M.MAV_CMD_DO_SET_HOME, 15.0, 0.0, home.alt_m, home, frame=REL, p1=0),
            item(6, M.MAV_CMD_NAV_LOITER_UNLIM, 15.0, 5.0, 3.0, home)]
    assert upload(c, plan) == M.MAV_MISSION_ACCEPTED
    start(c)
    c.expect("MISSION_ITEM_REACHED", lambda m: m.seq == 1)
    errors = []
    while True:  # on the way to item 2, the nose points at the ROI (NWU: x north, y west)
        m = c.expect(["MISSION_ITEM_REACHED", "ATTITUDE"], timeout_s=60)
        if m.get_type() == "MISSION_ITEM_REACHED":
            break
        s = v.commander._state
        if s.x_m > 12.0:  # past the turn toward it (at most 0.8 rad/s, as PX4's MPC_YAWRAUTO_MAX)
            bearing = math.atan2(-roi_ne[1] - s.y_m, roi_ne[0] - s.x_m)
            errors.append(abs(math.remainder(s.yaw_rad - bearing, 2 * math.pi)))
    assert m.seq == 2 and errors and max(errors) < math.radians(10), max(errors, default=None)
    t_reached_3 = c.expect("MISSION_ITEM_REACHED", lambda m: m.seq == 3) and c.clock()
    c.expect("MISSION_ITEM_REACHED", lambda m: m.seq == 4, timeout_s=10)
    assert c.clock() - t_reached_3 == pytest.approx(2.0, abs=0.3)  # NAV_DELAY's 2 s
    c.expect("MISSION_ITEM_REACHED", lambda m: m.seq == 5)
    h = c.expect("HOME_POSITION", lambda m: m.x > 10.0)  # DO_SET_HOME moved home 15 m north
    assert h.x == pytest.approx(15.0, abs=0.1) and "home set by the mission" in v.said
    v.run(15.0)  # NAV_LOITER_UNLIM: there, holding, never reached
    s = v.commander._state
    assert math.hypot(s.x_m - 15.0, s.y_m + 5.0) < 0.5
    assert c.expect("MISSION_CURRENT").seq == 6 and v.commander.mission.current == 6
    assert not [m for m in c.drain() if m.get_type() == "MISSION_ITEM_REACHED"]


BAD = [
    (item(2, M.MAV_CMD_NAV_LOITER_TURNS, 5.0, 0.0, 3.0, H, p1=2.0), M.MAV_MISSION_UNSUPPORTED, "NAV_LOITER_TURNS"),
    (item(2, M.MAV_CMD_CONDITION_YAW, home=H, frame=MISSION, p1=90.0), M.MAV_MISSION_UNSUPPORTED, "CONDITION_YAW"),
    (item(2, M.MAV_CMD_DO_JUMP, home=H, frame=MISSION, p1=7, p2=1), M.MAV_MISSION_INVALID_PARAM1, "has 3 items"),
    (item(2, M.MAV_CMD_DO_JUMP, home=H, frame=MISSION, p1=2, p2=1), M.MAV_MISSION_INVALID, "loops"),
    (item(2, M.MAV_CMD_DO_JUMP, home=H, frame=MISSION, p1=1, p2=-1), M.MAV_MISSION_INVALID_PARAM2, "repeat count"),
    (item(2, M.MAV_CMD_DO_JUMP, home=H, frame=MISSION, p1=0.5, p2=1), M.MAV_MISSION_INVALID_PARAM1, "not an item"),
    (item(2, M.MAV_CMD_NAV_DELAY, home=H, frame=MISSION, p1=-1.0), M.MAV_MISSION_INVALID_PARAM1, "delay"),
]


def test_bad_items_are_refused_as_px4_refuses_them_and_the_old_mission_stays():
    v = InProcessVehicle()
    c = v.client("api")
    home = home_of(c)
    good = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home), item(1, WP, 5.0, 0.0, 3.0, home),
            item(2, WP, 5.0, 5.0, 3.0, home)]
    assert upload(c, good) == M.MAV_MISSION_ACCEPTED
    before = missionproto.download(c, clock=c.clock)
    watcher = v.client("gcs")  # keeps every STATUSTEXT, also the one said just before the MISSION_ACK
    for bad, result, words in BAD:
        assert upload(c, good[:2] + [bad]) == result, words
        watcher.text(lambda t, w=words: "mission refused" in t and w in t)
        after = missionproto.download(c, clock=c.clock)
        assert len(after) == 3 and all(missionproto.same(a, b) for a, b in zip(before, after, strict=True))
        assert len(v.commander.mission.items) == 3
