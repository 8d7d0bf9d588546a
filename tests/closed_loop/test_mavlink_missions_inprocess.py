"""The mission protocol against an in-process vehicle (tests/vehicle_harness.py): upload, download, clear,
set-current, bad items, a lossy link, and a whole mission flown from take-off to the touchdown after the RTL —
all on simulated time, the protocol's resend and drop timers too. The same over UDP, with its wall-clock timers,
is tests/process/test_mission_protocol.py."""

import math

import missionproto
import pytest
from missionproto import REL, item, same, six_item_plan
from pymavlink.dialects.v20 import common as M
from vehicle_harness import Client, InProcessVehicle

from flightcore.io.mavlink.missions import RETRY_S, TIMEOUT_S
from flightmath.geo import Home


def home_of(c: Client) -> Home:
    h = c.expect("HOME_POSITION")
    return Home(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)


def upload(c: Client, items, timeout_s=30.0, legacy=False):
    return missionproto.upload(c, items, timeout_s, legacy, clock=c.clock)


def download(c: Client, timeout_s=30.0, legacy=False):
    return missionproto.download(c, timeout_s, legacy, clock=c.clock)


@pytest.fixture
def vehicle():
    return InProcessVehicle()


def test_upload_download_clear_round_trip(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    plan = six_item_plan(home)
    assert upload(c, plan) == M.MAV_MISSION_ACCEPTED
    c.text(lambda t: t == "mission of 6 items accepted")
    current = c.expect("MISSION_CURRENT", lambda m: m.total == 6)
    assert (current.seq, current.mission_state) == (0, M.MISSION_STATE_NOT_STARTED)
    items = vehicle.commander.mission.items  # as flown: NWU metres from home
    assert items[1].xy == (pytest.approx(10.0, abs=0.01), pytest.approx(-5.0, abs=0.01))
    assert items[1].yaw_rad == pytest.approx(-math.pi / 2) and items[3].z == pytest.approx(5.0)
    assert items[4].xy == (pytest.approx(2.0), pytest.approx(3.0)) and items[4].z == pytest.approx(2.0)
    for legacy in (False, True):  # a legacy MISSION_REQUEST is answered with MISSION_ITEM_INT too
        back = download(c, legacy=legacy)
        assert len(back) == 6 and all(same(a, b) for a, b in zip(plan, back, strict=True)), back
    # A legacy uploader (MISSION_ITEM, float degrees) is understood too.
    assert upload(c, plan[:2], legacy=True) == M.MAV_MISSION_ACCEPTED
    back = download(c)
    # float32 degrees carry ~4e-6° (0.4 m) at this latitude: the very reason MISSION_ITEM_INT exists
    assert len(back) == 2 and abs(back[1][9] - plan[1][9]) <= 40 and abs(back[1][10] - plan[1][10]) <= 40
    c.mav.mission_clear_all_send(c.target_system, 1)
    assert c.expect("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert download(c) == []
    assert c.expect("MISSION_CURRENT").mission_state == M.MISSION_STATE_NO_MISSION
    # The fence list is apart and empty (QGC asks for it on connecting); more in test_geofence_rally_inprocess.py.
    c.mav.mission_request_list_send(c.target_system, 1, M.MAV_MISSION_TYPE_FENCE)
    assert c.expect("MISSION_COUNT", lambda m: m.mission_type == M.MAV_MISSION_TYPE_FENCE).count == 0


def test_a_bad_item_rejects_the_upload_and_keeps_the_old_mission(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    good = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home), item(1, M.MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0, home)]
    assert upload(c, good) == M.MAV_MISSION_ACCEPTED
    bad_cases = [
        (item(1, M.MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, -20.0, home), M.MAV_MISSION_INVALID_PARAM7, "altitude"),
        (item(1, M.MAV_CMD_NAV_WAYPOINT, 50_000.0, 0.0, 3.0, home), M.MAV_MISSION_DENIED, "from home"),
        (item(1, 31000, home=home), M.MAV_MISSION_UNSUPPORTED, "not supported"),
        (item(1, M.MAV_CMD_NAV_WAYPOINT, home=home, frame=M.MAV_FRAME_BODY_NED), M.MAV_MISSION_UNSUPPORTED_FRAME,
         "frame"),
        (item(1, M.MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0, home, p1=math.nan), M.MAV_MISSION_INVALID_PARAM1, "hold"),
        ((1, REL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan, 91 * 10**7, 0, 3.0), M.MAV_MISSION_INVALID_PARAM5_X,
         "latitude"),
    ]
    for bad, result, words in bad_cases:
        plan = [good[0], bad, (2,) + good[1][1:]]
        assert upload(c, plan) == result, words
        assert words in c.text(lambda t: "mission refused" in t)
        back = download(c)
        assert len(back) == 2 and all(same(a, b) for a, b in zip(good, back, strict=True))
    c.mav.mission_count_send(c.target_system, 1, 60_000, 0)
    assert c.expect("MISSION_ACK").type == M.MAV_MISSION_NO_SPACE
    assert len(download(c)) == 2


def test_the_geofence_bounds_what_a_mission_may_ask_for(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    c.set_param("GF_MAX_HOR_DIST", 20.0)
    c.set_param("GF_MAX_VER_DIST", 10.0)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home), item(1, M.MAV_CMD_NAV_WAYPOINT, 25.0, 0.0, 3.0, home)]
    assert upload(c, plan) == M.MAV_MISSION_DENIED
    assert "beyond 20 m" in c.text(lambda t: "mission refused" in t)
    assert upload(c, [plan[0], item(1, M.MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 12.0, home)]) == \
        M.MAV_MISSION_INVALID_PARAM7
    assert upload(c, [plan[0], item(1, M.MAV_CMD_NAV_WAYPOINT, 15.0, 0.0, 8.0, home)]) == M.MAV_MISSION_ACCEPTED


class LossyClient(Client):
    """A client behind a link that drops every third datagram, in each direction."""

    def __init__(self, vehicle, link):
        super().__init__(vehicle, link, 250, ("lossy", 1))
        self.passed = self.dropped = 0
        wire, self._n_out = self.mav.file, 0

        class Dropping:
            def write(inner, data):
                self._n_out += 1
                if self._n_out % 3 == 0:
                    self.dropped += 1
                else:
                    self.passed += 1
                    wire.write(data)

        self.mav.file = Dropping()
        self._n_in = 0

    def _collect(self):
        keep = type(self.link.outbox)()
        while self.link.outbox:
            data, to = self.link.outbox.popleft()
            if to == self.addr:
                self._n_in += 1
                if self._n_in % 3 == 0:
                    self.dropped += 1
                    continue
                self.passed += 1
            keep.append((data, to))
        self.link.outbox.extend(keep)
        super()._collect()


def test_upload_and_download_complete_over_a_link_that_drops_every_third_datagram(vehicle):
    c = LossyClient(vehicle, vehicle.links["api"])
    while c.recv("HEARTBEAT", timeout_s=0.5) is None:
        c.heartbeat()  # so the link answers us
    home = home_of(c)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home)] + [
        item(i, M.MAV_CMD_NAV_WAYPOINT, 3.0 * i, -2.0 * i, 3.0 + i % 3, home) for i in range(1, 12)]
    assert upload(c, plan, timeout_s=90) == M.MAV_MISSION_ACCEPTED
    assert vehicle.face.missions.transfer.retries > 0  # the vehicle asked again for what was lost
    back = download(c, timeout_s=90)
    assert len(back) == 12 and all(same(a, b) for a, b in zip(plan, back, strict=True))
    assert c.dropped > 30  # the loss was real


def test_an_upload_left_unanswered_is_asked_again_then_dropped_and_the_old_mission_stays(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    assert upload(c, [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home)]) == M.MAV_MISSION_ACCEPTED
    c.mav.mission_count_send(c.target_system, 1, 2, 0)
    first = c.expect("MISSION_REQUEST_INT")
    again = c.expect("MISSION_REQUEST_INT", timeout_s=2 * RETRY_S)
    assert first.seq == again.seq == 0  # resent after RETRY_S
    ack = c.expect("MISSION_ACK", timeout_s=TIMEOUT_S + 1)
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert "timed out" in c.text(lambda t: "mission upload" in t)
    assert len(download(c)) == 1


def test_set_current_jumps_and_mission_start_flies_from_there(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home), item(1, M.MAV_CMD_NAV_WAYPOINT, 5.0, 0.0, 3.0, home),
            item(2, M.MAV_CMD_NAV_WAYPOINT, 5.0, 5.0, 3.0, home)]
    assert upload(c, plan) == M.MAV_MISSION_ACCEPTED
    c.mav.mission_set_current_send(c.target_system, 1, 2)
    assert c.expect("MISSION_CURRENT", lambda m: m.seq == 2).total == 3
    c.mav.mission_set_current_send(c.target_system, 1, 7)  # no such item: unchanged, and said
    assert c.expect("MISSION_CURRENT").seq == 2
    c.text(lambda t: "no item 7" in t)
    assert c.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9).result == M.MAV_RESULT_DENIED
    assert c.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.expect("MISSION_CURRENT", lambda m: m.seq == 1).mission_state == M.MISSION_STATE_NOT_STARTED
    assert c.command(M.MAV_CMD_MISSION_START, 5, 0).result == M.MAV_RESULT_DENIED  # no item 5
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_MISSION_START, 2, 0).result == M.MAV_RESULT_ACCEPTED  # from item 2
    reached = c.expect("MISSION_ITEM_REACHED", timeout_s=30)
    assert reached.seq == 2  # it climbed first, then flew to item 2 straight away
    assert math.hypot(vehicle.state.x_m - 5.0, vehicle.state.y_m + 5.0) < 2.0


def test_take_off_mission_rtl_land_and_disarm_with_every_item_reached(vehicle):
    c = vehicle.client("api")
    home = home_of(c)
    c.set_param("RTL_RETURN_ALT", 4.0)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home),
            item(1, M.MAV_CMD_NAV_WAYPOINT, 8.0, 0.0, 3.0, home, p2=0.5),
            item(2, M.MAV_CMD_DO_CHANGE_SPEED, home=home, frame=M.MAV_FRAME_MISSION, p2=2.0),
            item(3, M.MAV_CMD_NAV_WAYPOINT, 8.0, 6.0, 4.0, home, p1=1.0),
            item(4, M.MAV_CMD_NAV_LOITER_TIME, 0.0, 6.0, 3.0, home, p1=1.0),
            item(5, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, home=home, frame=M.MAV_FRAME_MISSION)]
    assert upload(c, plan) == M.MAV_MISSION_ACCEPTED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    reached, states, seqs, peak = [], set(), [], {}
    while True:
        m = c.expect(["MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT", "LOCAL_POSITION_NED"], timeout_s=60)
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif m.get_type() == "MISSION_CURRENT":
            states.add(m.mission_state)
            seqs.append(m.seq)
        elif m.get_type() == "LOCAL_POSITION_NED":
            leg = len(reached)
            peak[leg] = max(peak.get(leg, 0.0), math.hypot(m.vx, m.vy))
        elif reached[-1:] == [5] and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    assert reached == [0, 1, 2, 3, 4, 5], (reached, vehicle.said)
    assert M.MISSION_STATE_ACTIVE in states and M.MISSION_STATE_COMPLETE in states
    assert seqs == sorted(seqs) and seqs[-1] == 5
    # Faster than DO_CHANGE_SPEED's 2 m/s before it (the 8 m leg is too short to reach MPC_XY_CRUISE's 5 m/s at
    # PX4's MPC_ACC_HOR and MPC_JERK_AUTO), then the mission's DO_CHANGE_SPEED; RTL flew home, landed, and disarmed
    assert 3.0 < peak[1] < 5.3 and peak[3] == pytest.approx(2.0, abs=0.2)
    pos = c.expect("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y) < 0.5 and pos.z > -0.1
    assert vehicle.params.get("MPC_XY_CRUISE") == 5.0  # the mission's speed was never a parameter
