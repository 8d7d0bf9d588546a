"""Mission items checked against home and limits, and the executor flying them in closed loop (no sockets)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M
from test_commander import fly, said

from flightcore.nav.commander import Arm, Commander, SetMode
from flightcore.nav.mission import MissionItem, Rejection, WireItem, parse_item, parse_mission
from flightmath.geo import DEFAULT_HOME, ned_to_geodetic
from flightproto.mission_state import MissionState
from flightproto.modes import Mode

REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def wire(seq, command, n=0.0, e=0.0, z=5.0, frame=REL, p1=0.0, p2=0.0, p4=math.nan):
    if frame == M.MAV_FRAME_LOCAL_NED:
        x, y = int(round(n * 1e4)), int(round(e * 1e4))
    else:
        lat, lon, _ = ned_to_geodetic(DEFAULT_HOME, n, e, 0.0)
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    return WireItem(seq, frame, command, 0, 1, p1, p2, 0.0, p4, x, y, z)


def test_a_waypoint_in_each_frame_lands_on_the_same_local_point():
    rel = parse_item(wire(0, M.MAV_CMD_NAV_WAYPOINT, 30.0, 40.0, 5.0), DEFAULT_HOME)
    amsl = parse_item(wire(0, M.MAV_CMD_NAV_WAYPOINT, 30.0, 40.0, DEFAULT_HOME.alt_m + 5.0, M.MAV_FRAME_GLOBAL_INT),
                      DEFAULT_HOME)
    local = parse_item(wire(0, M.MAV_CMD_NAV_WAYPOINT, 30.0, 40.0, -5.0, M.MAV_FRAME_LOCAL_NED), DEFAULT_HOME)
    for item in (rel, amsl, local):
        assert item.kind == "waypoint"
        assert item.xy == pytest.approx((30.0, -40.0), abs=0.02)  # NED east 40 → NWU y −40
        assert item.z == pytest.approx(5.0, abs=1e-3)


def test_item_fields_hold_radius_yaw_and_speed():
    wp = parse_item(wire(0, M.MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, 3.0, p1=2.5, p2=0.5, p4=90.0), DEFAULT_HOME)
    assert (wp.hold_s, wp.radius_m) == (2.5, 0.5)
    assert wp.yaw_rad == pytest.approx(-math.pi / 2)  # heading east (NED 90°) is NWU yaw −π/2
    assert parse_item(wire(0, M.MAV_CMD_DO_CHANGE_SPEED, p2=3.0, frame=M.MAV_FRAME_MISSION), DEFAULT_HOME) == \
        MissionItem("speed", speed_mps=3.0)
    land = parse_item(WireItem(0, REL, M.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, math.nan, 0, 0, 0.0), DEFAULT_HOME)
    assert land.kind == "land" and land.xy is None  # lat/lon 0: land where the vehicle is
    takeoff = parse_item(WireItem(0, REL, M.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, 4.0), DEFAULT_HOME)
    assert takeoff == MissionItem("takeoff", None, 4.0)


@pytest.mark.parametrize("item, result, words", [
    (wire(0, M.MAV_CMD_DO_DIGICAM_CONTROL), M.MAV_MISSION_UNSUPPORTED, "command 203"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, frame=M.MAV_FRAME_BODY_FRD), M.MAV_MISSION_UNSUPPORTED_FRAME, "frame"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, p1=-1.0), M.MAV_MISSION_INVALID_PARAM1, "hold time"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, p1=math.nan), M.MAV_MISSION_INVALID_PARAM1, "hold time"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, p2=-3.0), M.MAV_MISSION_INVALID_PARAM2, "acceptance radius"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, p4=math.inf), M.MAV_MISSION_INVALID_PARAM4, "yaw"),
    (WireItem(0, REL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 95 * 10**7, 0, 5.0), M.MAV_MISSION_INVALID_PARAM5_X,
     "latitude"),
    (WireItem(0, REL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 47 * 10**7, 1900 * 10**6, 5.0),
     M.MAV_MISSION_INVALID_PARAM6_Y, "longitude"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, 20_000.0, 0.0), M.MAV_MISSION_DENIED, "from home"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, z=-4.0), M.MAV_MISSION_INVALID_PARAM7, "altitude"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, z=math.nan), M.MAV_MISSION_INVALID_PARAM7, "altitude"),
    (wire(0, M.MAV_CMD_NAV_WAYPOINT, z=900.0), M.MAV_MISSION_INVALID_PARAM7, "altitude"),
    (wire(0, M.MAV_CMD_NAV_TAKEOFF, z=math.nan), M.MAV_MISSION_INVALID_PARAM7, "take-off"),
    (wire(0, M.MAV_CMD_DO_CHANGE_SPEED, p2=50.0), M.MAV_MISSION_INVALID_PARAM2, "speed"),
    (wire(0, M.MAV_CMD_DO_CHANGE_SPEED, p2=math.nan), M.MAV_MISSION_INVALID_PARAM2, "speed"),
])
def test_bad_items_are_rejected_with_the_protocols_error_and_why(item, result, words):
    r = parse_item(item, DEFAULT_HOME)
    assert isinstance(r, Rejection) and r.result == result and words in r.reason, r


def test_the_geofence_limits_what_a_mission_may_ask():
    far = wire(0, M.MAV_CMD_NAV_WAYPOINT, 150.0, 0.0, 5.0)
    assert parse_item(far, DEFAULT_HOME).kind == "waypoint"
    assert parse_item(far, DEFAULT_HOME, fence_hor_m=100.0).result == M.MAV_MISSION_DENIED
    high = wire(0, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 60.0)
    assert parse_item(high, DEFAULT_HOME, fence_ver_m=50.0).result == M.MAV_MISSION_INVALID_PARAM7
    plan = [wire(0, M.MAV_CMD_NAV_WAYPOINT), wire(1, M.MAV_CMD_NAV_WAYPOINT, 150.0, 0.0, 5.0)]
    items, bad = parse_mission(plan, DEFAULT_HOME, fence_hor_m=100.0)
    assert items is None and "item 0" not in bad.reason and "item 1" in bad.reason


def square(side=4.0, alt=2.0):
    return (MissionItem("takeoff", None, alt), MissionItem("waypoint", (side, 0.0), alt),
            MissionItem("speed", speed_mps=1.5), MissionItem("waypoint", (side, side), alt, hold_s=1.0),
            MissionItem("waypoint", (0.0, side), alt, radius_m=0.3, yaw_rad=math.pi / 2),
            MissionItem("land"))


def test_a_square_mission_is_flown_item_by_item_and_lands():
    c = Commander(start_requests=(Arm(),))
    c.settings.cruise_speed_mps = 3.0
    c.load_mission(square())
    assert c.mission.mission_state(False) == MissionState.NOT_STARTED
    track, acc = [], []

    def watch(vehicle, core):
        track.append((vehicle.state.x_m, vehicle.state.y_m, vehicle.state.z_m))
        r = core.commander.reference.at(vehicle.t_us * 1e-6)
        acc.append((r.ax_mps2, r.ay_mps2, r.az_mps2))

    v, core = fly(c, 0.1)
    assert c.handle(SetMode(Mode.AUTO_MISSION)).accepted
    assert c.mission.mission_state(True) == MissionState.ACTIVE or c.mission.current == 0
    v, core = fly(c, 40.0, v, core, after=watch)
    assert list(c.mission.reached) == [0, 1, 2, 3, 4, 5]
    assert c.mission.complete and c.mission.mission_state(True) == MissionState.COMPLETE
    assert c.status.landed and not c.armed  # the LAND item touched down; then it disarmed by itself
    assert c.status.mode is Mode.AUTO_MISSION
    assert "mission complete" in said(core)
    x, y, z = v.state.x_m, v.state.y_m, v.state.z_m
    assert math.hypot(x - 0.0, y - 4.0) < 0.3 and z < 0.05
    track = np.array(track)
    assert track[:, 2].max() == pytest.approx(2.0, abs=0.3)
    near_corner = np.hypot(track[:, 0] - 4.0, track[:, 1] - 4.0).min()
    assert near_corner < 0.3  # it went through every corner, not around it
    assert np.abs(np.diff(np.array(acc), axis=0)).max() < 0.05  # the reference's acceleration is continuous


def test_started_on_the_ground_without_a_takeoff_item_it_climbs_first():
    c = Commander(start_requests=(Arm(),))
    c.settings.takeoff_alt_m = 3.0
    c.load_mission((MissionItem("waypoint", (2.0, 0.0), 1.5),))
    v, core = fly(c, 0.1)
    c.handle(SetMode(Mode.AUTO_MISSION))
    peak = []
    v, core = fly(c, 15.0, v, core, after=lambda veh, _: peak.append(veh.state.z_m))
    assert max(peak) == pytest.approx(3.0, abs=0.2)
    assert c.mission.complete and list(c.mission.reached) == [0]
    assert v.state.x_m == pytest.approx(2.0, abs=0.2) and v.state.z_m == pytest.approx(1.5, abs=0.2)
    assert c.status.mode is Mode.AUTO_MISSION and c.armed  # finished in the air: it holds there


def test_an_rtl_item_hands_over_to_return_and_a_paused_mission_resumes():
    c = Commander(start_requests=(Arm(),))
    c.settings.rtl_alt_m = 3.0
    c.load_mission((MissionItem("takeoff", None, 2.0), MissionItem("waypoint", (3.0, 0.0), 2.0),
                    MissionItem("rtl")))
    v, core = fly(c, 0.1)
    c.handle(SetMode(Mode.AUTO_MISSION))
    v, core = fly(c, 2.0, v, core)
    c.handle(SetMode(Mode.AUTO_LOITER))  # pause during the climb
    assert c.mission.mission_state(False) == MissionState.PAUSED
    v, core = fly(c, 2.0, v, core)
    c.handle(SetMode(Mode.AUTO_MISSION))
    v, core = fly(c, 30.0, v, core)
    assert list(c.mission.reached) == [0, 1, 2]
    assert c.status.landed and not c.armed and abs(v.state.x_m) < 0.2


def test_clearing_the_mission_in_flight_holds():
    c = Commander(start_requests=(Arm(),))
    c.load_mission(square())
    v, core = fly(c, 0.1)
    c.handle(SetMode(Mode.AUTO_MISSION))
    v, core = fly(c, 3.0, v, core)
    c.load_mission(())
    assert c.status.mode is Mode.AUTO_LOITER and c.mission.mission_state(False) == MissionState.NO_MISSION


class FakeLink:
    """A link that keeps what the transfer sends (the messages themselves, encoded with pymavlink)."""

    def __init__(self):
        from flightproto.simlink import new_mavlink

        self.mav = new_mavlink(1, 1)
        self.sent = []

    def send(self, msg):
        self.sent.append(msg)


def client_msg(kind: str, **fields):
    from flightproto.simlink import new_mavlink

    mav = new_mavlink(250, 190)
    msg = getattr(mav, f"{kind.lower()}_encode")(**fields)
    msg.pack(mav)  # sets the sender's ids and the frame, as a received message has them
    return _received(msg)


def _received(msg):
    from flightproto.simlink import new_mavlink

    return new_mavlink(1, 1).parse_buffer(msg.get_msgbuf())[0]


def test_a_lost_refusal_is_said_again_and_a_cancelled_upload_ends():
    from flightcore.io.mavlink.missions import MissionTransfer

    clock = [0.0]
    committed = []
    def check(w):
        parsed = parse_item(w, DEFAULT_HOME)
        return parsed if isinstance(parsed, Rejection) else None

    transfer = MissionTransfer(check, committed.append, lambda text, severity: None, clock=lambda: clock[0])
    link = FakeLink()
    bad = wire(1, M.MAV_CMD_NAV_WAYPOINT, z=-5.0)
    good = wire(0, M.MAV_CMD_NAV_WAYPOINT)

    def item_msg(w):
        return client_msg("MISSION_ITEM_INT", target_system=1, target_component=1, seq=w.seq, frame=w.frame,
                          command=w.command, current=0, autocontinue=1, param1=w.param1, param2=w.param2,
                          param3=0.0, param4=w.param4, x=w.x, y=w.y, z=w.z)

    transfer.handle(link, client_msg("MISSION_COUNT", target_system=1, target_component=1, count=3))
    transfer.handle(link, item_msg(good))
    transfer.handle(link, item_msg(bad))
    acks = [m for m in link.sent if m.get_type() == "MISSION_ACK"]
    assert [a.type for a in acks] == [M.MAV_MISSION_INVALID_PARAM7] and not committed
    transfer.handle(link, item_msg(bad))  # the client never heard it, and sends item 1 again
    acks = [m for m in link.sent if m.get_type() == "MISSION_ACK"]
    assert [a.type for a in acks] == [M.MAV_MISSION_INVALID_PARAM7] * 2
    # A client that gives up mid-upload (an error ACK) ends it at once: no more requests, the old mission stays.
    transfer.handle(link, client_msg("MISSION_COUNT", target_system=1, target_component=1, count=3))
    assert transfer.busy
    transfer.handle(link, client_msg("MISSION_ACK", target_system=1, target_component=1,
                                     type=M.MAV_MISSION_OPERATION_CANCELLED))
    assert not transfer.busy
    before = len(link.sent)
    clock[0] += 1.0
    transfer.service()
    assert len(link.sent) == before and not committed


def test_the_mission_numbers_are_mavlinks():
    """flightproto.mission_items, the numbers the pure mission parser reads, equal pymavlink's dialect."""
    from flightproto import mission_items

    names = [n for n in dir(mission_items) if n.startswith("MAV_")]
    assert len(names) >= 25
    for name in names:
        assert getattr(mission_items, name) == getattr(M, name), name


MIS = M.MAV_FRAME_MISSION


def test_the_items_qgc_offers_a_px4_multicopter_parse_to_what_is_flown():
    unlim = parse_item(wire(0, M.MAV_CMD_NAV_LOITER_UNLIM, 10.0, 0.0, 4.0, p4=90.0), DEFAULT_HOME)
    assert unlim.kind == "loiter_unlim" and unlim.xy == (pytest.approx(10.0, abs=0.01), pytest.approx(0.0, abs=0.01))
    assert unlim.yaw_rad == pytest.approx(-math.pi / 2)
    assert parse_item(wire(0, M.MAV_CMD_NAV_DELAY, frame=MIS, p1=3.0), DEFAULT_HOME) == MissionItem("delay", hold_s=3.0)
    assert parse_item(wire(0, M.MAV_CMD_DO_JUMP, frame=MIS, p1=1, p2=4), DEFAULT_HOME) == \
        MissionItem("jump", jump_to=1, repeat=4)
    roi = parse_item(wire(0, M.MAV_CMD_DO_SET_ROI_LOCATION, 0.0, 20.0, 1.0), DEFAULT_HOME)
    assert roi.kind == "roi" and roi.xy[1] == pytest.approx(-20.0, abs=0.01) and roi.z == 1.0
    assert parse_item(wire(0, M.MAV_CMD_DO_SET_ROI_NONE, frame=MIS), DEFAULT_HOME) == MissionItem("roi_none")
    assert parse_item(wire(0, M.MAV_CMD_DO_LAND_START, frame=MIS), DEFAULT_HOME) == MissionItem("land_start")
    assert parse_item(wire(0, M.MAV_CMD_DO_SET_HOME, frame=MIS, p1=1), DEFAULT_HOME) == \
        MissionItem("set_home", use_current=True)
    there = parse_item(wire(0, M.MAV_CMD_DO_SET_HOME, -5.0, 0.0, DEFAULT_HOME.alt_m + 1.0), DEFAULT_HOME)
    assert there.xy[0] == pytest.approx(-5.0, abs=0.01) and there.z == pytest.approx(1.0)


@pytest.mark.parametrize("item, result, words", [
    (wire(0, M.MAV_CMD_NAV_LOITER_TURNS, p1=2), M.MAV_MISSION_UNSUPPORTED, "NAV_LOITER_TURNS"),  # as PX4
    (wire(0, M.MAV_CMD_CONDITION_YAW, frame=MIS, p1=90), M.MAV_MISSION_UNSUPPORTED, "CONDITION_YAW"),  # as PX4
    (wire(0, M.MAV_CMD_NAV_DELAY, frame=MIS, p1=math.nan), M.MAV_MISSION_INVALID_PARAM1, "delay"),
    (wire(0, M.MAV_CMD_DO_JUMP, frame=MIS, p1=-1, p2=1), M.MAV_MISSION_INVALID_PARAM1, "DO_JUMP target"),
    (wire(0, M.MAV_CMD_DO_JUMP, frame=MIS, p1=1, p2=70000), M.MAV_MISSION_INVALID_PARAM2, "repeat count"),
    (wire(0, M.MAV_CMD_DO_SET_HOME, z=math.nan), M.MAV_MISSION_INVALID_PARAM7, "altitude"),
    (WireItem(0, REL, M.MAV_CMD_DO_SET_HOME, 0, 1, 0, 0, 0, 0, 95 * 10**7, 0, 5.0), M.MAV_MISSION_INVALID_PARAM5_X,
     "latitude"),
])
def test_bad_new_items_are_rejected_with_why(item, result, words):
    r = parse_item(item, DEFAULT_HOME)
    assert isinstance(r, Rejection) and r.result == result and words in r.reason, r


def test_jumps_are_checked_on_the_whole_mission():
    wp = wire(0, M.MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0)
    jump = lambda to, n=1: wire(0, M.MAV_CMD_DO_JUMP, frame=MIS, p1=to, p2=n)  # noqa: E731
    speed = wire(0, M.MAV_CMD_DO_CHANGE_SPEED, frame=MIS, p2=2.0)
    ok, refused = parse_mission([wp, speed, jump(0)], DEFAULT_HOME)
    assert refused is None and ok[2].jump_to == 0
    _, refused = parse_mission([wp, jump(5)], DEFAULT_HOME)
    assert refused.result == M.MAV_MISSION_INVALID_PARAM1 and "has 2 items" in refused.reason
    _, refused = parse_mission([wp, speed, jump(1)], DEFAULT_HOME)  # back to the speed item: nothing flies
    assert refused.result == M.MAV_MISSION_INVALID and "loops" in refused.reason
    _, refused = parse_mission([wp, jump(2), jump(1)], DEFAULT_HOME)  # two jumps to each other
    assert refused.result == M.MAV_MISSION_INVALID
    ok, refused = parse_mission([wp, jump(1, 0)], DEFAULT_HOME)  # repeat 0: it never jumps, so no loop
    assert refused is None


def test_the_mission_landing_after_do_land_start_is_there_for_rtl():
    from flightcore.nav.mission_executor import MissionExecutor

    ex = MissionExecutor()
    ex.load((MissionItem("takeoff", None, 3.0), MissionItem("waypoint", (5.0, 0.0), 3.0), MissionItem("land_start"),
             MissionItem("waypoint", (9.0, 1.0), 3.0), MissionItem("land", (10.0, 2.0))))
    assert ex.land_start_index() == 2 and ex.mission_landing() == (10.0, 2.0, 0.0)
    ex.load((MissionItem("takeoff", None, 3.0), MissionItem("land", (10.0, 2.0))))  # no marker: no mission landing
    assert ex.land_start_index() is None and ex.mission_landing() is None
