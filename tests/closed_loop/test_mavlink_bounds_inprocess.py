"""Bounds on every command, against the in-process vehicle (tests/vehicle_harness.py) on simulated time: a
DO_REPOSITION, NAV_TAKEOFF or offboard setpoint outside the vehicle's bounds (flightcore/nav/bounds.py) is refused
with its ACK and a STATUSTEXT saying what and why, and the vehicle goes on doing what it did; NaN keeps the meaning
PX4 gives it; and every COMMAND_LONG / COMMAND_INT gets exactly one COMMAND_ACK, whatever its parameters."""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightmath.geo import ned_to_geodetic

NAN = math.nan
INT32_MAX = 2**31 - 1
NAN_AS_INT32 = 0x7FF80000
DENIED, ACCEPTED = M.MAV_RESULT_DENIED, M.MAV_RESULT_ACCEPTED


def take_off(v, api):
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER" and v.commander.status.mode.name
               == "AUTO_LOITER" and not v.commander.status.landed, timeout_s=20)
    v.run(1.0)  # settled at MIS_TAKEOFF_ALT (2.5 m)


@pytest.fixture(scope="module")
def flying():
    """One vehicle holding at 2.5 m, shared by the tests that only send what it must refuse."""
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    return v, api


def where(v) -> tuple[float, float, float]:
    s = v.state
    return s.x_m, s.y_m, s.z_m


def geo(v, north_m, east_m) -> tuple[float, float]:
    lat, lon, _ = ned_to_geodetic(v.home, north_m, east_m, 0.0)
    return lat, lon


def refused(api, cmd, *params, words: str, result=DENIED):
    """The command is answered `result` and said, with `words` in the text."""
    ack = api.command(cmd, *params)
    assert ack.result == result, ack
    text = api.text(lambda t: "refused" in t or "rejected" in t)
    assert words in text, text
    return text


def reposition_int(api, v, x, y, z, yaw=NAN, frame=M.MAV_FRAME_GLOBAL):
    api.mav.command_int_send(v.sysid, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, yaw, x, y, z)
    return api.expect("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION)


def test_a_reposition_with_yaw_1e30_is_refused_and_the_vehicle_does_not_drift(flying):
    v, api = flying
    before = where(v)
    lat, lon = geo(v, 0.0, 0.0)
    text = refused(api, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, 1e30, lat, lon, NAN, words="yaw 1e+30 rad")
    assert text == "reposition refused: yaw 1e+30 rad is outside [-6.283, 6.283]"
    v.run(6.0)  # where the unbounded vehicle had drifted 123 m
    assert math.dist(before, where(v)) < 0.1
    assert mavutil.mode_string_v10(api.expect("HEARTBEAT")) == "LOITER"


AMSL = 488.0  # the harness's home altitude (flightmath.geo.DEFAULT_HOME)


@pytest.mark.parametrize("params, words", [
    ((-1, 1, 0, NAN, "here", "here", 1e9), "altitude 999999512.0 m above home is outside [0, 500]"),
    ((-1, 1, 0, NAN, "here", "here", math.inf), "altitude inf m is not a finite number"),
    ((-1, 1, 0, NAN, "here", "here", AMSL - 5.0), "altitude -5.0 m above home is outside [0, 500]"),
    ((-1, 1, 0, NAN, 1000.0, "here", NAN), "latitude 1000 deg is outside [-90, 90]"),
    ((-1, 1, 0, NAN, "here", -200.0, NAN), "longitude -200 deg is outside [-180, 180]"),
    ((-1, 1, 0, NAN, -math.inf, "here", NAN), "latitude -inf deg is outside [-90, 90]"),
    ((-1, 1, 0, NAN, "10000 km", "here", NAN), "10000000 m from home, beyond 10000 m"),
    ((-1, 1, 0, NAN, "11 km", "here", NAN), "11000 m from home, beyond 10000 m"),
    ((-1, 1, 0, 7.0, "here", "here", NAN), "yaw 7 rad is outside [-6.283, 6.283]"),
    ((-1, 1, 0, math.inf, "here", "here", NAN), "yaw inf rad is outside [-6.283, 6.283]"),
    ((math.inf, 1, 0, NAN, "here", "here", NAN), "speed inf m/s is not a finite number"),
    ((-math.inf, 1, 0, NAN, "here", "here", NAN), "speed -inf m/s is not a finite number"),
])
def test_a_reposition_out_of_bounds_is_refused_said_and_not_flown(flying, params, words):
    v, api = flying
    lat, lon = geo(v, 0.0, 0.0)
    far = {"10000 km": geo(v, -10_000_000.0, 0.0)[0], "11 km": geo(v, -11_000.0, 0.0)[0]}  # south, same lon
    p = list(params)
    p[4] = lat if p[4] == "here" else far.get(p[4], p[4])
    p[5] = lon if p[5] == "here" else p[5]
    before = where(v)
    text = refused(api, M.MAV_CMD_DO_REPOSITION, *p, words=words)
    assert text.startswith("reposition refused: "), text
    v.run(0.5)
    assert math.dist(before, where(v)) < 0.05 and mavutil.mode_string_v10(api.expect("HEARTBEAT")) == "LOITER"


def test_command_int_int32_max_is_unset_only_in_both_x_and_y(flying):
    v, api = flying
    lat, lon = geo(v, 0.0, 0.0)
    lat_e7, lon_e7 = int(round(lat * 1e7)), int(round(lon * 1e7))
    # One of them INT32_MAX is a latitude of 214.7°, refused; a NaN's bits as ints are refused as PX4 does.
    assert reposition_int(api, v, INT32_MAX, lon_e7, NAN).result == DENIED
    assert "latitude 214.748 deg is outside [-90, 90]" in api.text(lambda t: "reposition refused" in t)
    assert reposition_int(api, v, NAN_AS_INT32, NAN_AS_INT32, NAN).result == DENIED
    assert "NaN's bits" in api.text(lambda t: "command 192" in t)
    assert reposition_int(api, v, lat_e7, INT32_MAX, NAN).result == DENIED
    # Both INT32_MAX: no position given, so the vehicle climbs where it is (altitude AMSL 4.5 m above home).
    before = where(v)
    assert reposition_int(api, v, INT32_MAX, INT32_MAX, AMSL + 4.5).result == ACCEPTED
    v.run_until(lambda: abs(v.state.z_m - 4.5) < 0.05 and abs(v.state.vz_flu_mps) < 0.05, 15, "the climb")
    assert math.hypot(v.state.x_m - before[0], v.state.y_m - before[1]) < 0.1
    assert reposition_int(api, v, INT32_MAX, INT32_MAX, AMSL + 2.5).result == ACCEPTED  # back down
    v.run_until(lambda: abs(v.state.z_m - 2.5) < 0.05, 15, "the descent")


def test_nan_keeps_what_px4_keeps_and_all_nan_holds_here():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    lat, lon = geo(v, 6.0, 0.0)
    assert api.command(M.MAV_CMD_DO_REPOSITION, 1.0, 1, 0, NAN, lat, lon, NAN).result == ACCEPTED  # at 1 m/s
    v.run_until(lambda: v.state.x_m > 3.0, 10, "half way north")
    # All NaN (QGroundControl's Pause): hold here — it brakes and comes back to where the command found it,
    # short of the 6 m, at its height.
    x_paused = v.state.x_m
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    peak = 0.0

    def stopped():
        nonlocal peak
        peak = max(peak, v.state.x_m)
        return abs(v.state.vx_flu_mps) < 0.03 and abs(v.state.x_m - x_paused) < 0.15

    v.run(1.0)
    v.run_until(stopped, 15, "the stop")
    assert peak < 5.0 and abs(v.state.z_m - 2.5) < 0.1
    # Altitude only (lat/lon NaN): up where it is.
    x0 = v.state.x_m
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, AMSL + 4.0).result == ACCEPTED
    v.run_until(lambda: abs(v.state.z_m - 4.0) < 0.05, 15, "the climb")
    assert abs(v.state.x_m - x0) < 0.1
    # A yaw given in range flies; NaN keeps the heading (ATTITUDE yaw, NED).
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, 1.0, NAN, NAN, NAN).result == ACCEPTED
    v.run_until(lambda: abs(v.state.yaw_rad + 1.0) < 0.01 and abs(v.state.r_radps) < 0.01, 10, "the turn")
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    v.run(2.0)
    assert abs(api.expect("ATTITUDE").yaw - 1.0) < 0.02


def test_the_geofence_bounds_a_reposition_and_a_take_off():
    v = InProcessVehicle()
    api = v.client("api")
    api.set_param("GF_MAX_HOR_DIST", 20.0)
    api.set_param("GF_MAX_VER_DIST", 2.0)
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    # MIS_TAKEOFF_ALT's 2.5 m is above the 2 m fence: refused, and the vehicle stays on the ground.
    refused(api, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN,
            words="take-off refused: altitude 2.5 m above home is outside [0.5, 2] (GF_MAX_VER_DIST)")
    assert v.commander.status.landed and mavutil.mode_string_v10(api.expect("HEARTBEAT")) == "LOITER"
    api.set_param("GF_MAX_VER_DIST", 10.0)
    take_off(v, api)
    before = where(v)
    lat, lon = geo(v, 25.0, 0.0)
    refused(api, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, NAN,
            words="25 m from home, beyond 20 m (GF_MAX_HOR_DIST)")
    lat, lon = geo(v, 15.0, 0.0)
    refused(api, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, AMSL + 12.0,
            words="altitude 12.0 m above home is outside [0, 10] (GF_MAX_VER_DIST)")
    v.run(1.0)
    assert math.dist(before, where(v)) < 0.05
    # Inside the fence it flies.
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, AMSL + 8.0).result == ACCEPTED
    v.run_until(lambda: math.dist(where(v), (15.0, 0.0, 8.0)) < 0.2, 20, "the target inside the fence")


@pytest.mark.parametrize("alt_amsl, words", [
    (math.inf, "take-off refused: altitude inf m is not a finite number"),
    (-math.inf, "take-off refused: altitude -inf m is not a finite number"),
    (1e9, "take-off refused: altitude 999999512.0 m above home is outside [0.5, 500]"),  # 1e9 as a float32
    (AMSL + 0.2, "take-off refused: altitude 0.2 m above home is outside [0.5, 500]"),
])
def test_a_take_off_out_of_bounds_is_refused_and_the_vehicle_stays_landed(alt_amsl, words):
    v = InProcessVehicle()
    api = v.client("api")
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert refused(api, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, alt_amsl, words=words) == words
    v.run(1.0)
    assert v.commander.status.landed and v.state.z_m < 0.05
    assert mavutil.mode_string_v10(api.expect("HEARTBEAT")) == "LOITER"


def test_an_offboard_setpoint_out_of_bounds_is_rejected_and_the_last_good_one_flown():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    pos_yaw = 0b0000_1001_1111_1000  # x, y, z and yaw

    def local(x, y, z, yaw=0.0):
        api.mav.set_position_target_local_ned_send(0, v.sysid, 1, M.MAV_FRAME_LOCAL_NED, pos_yaw,
                                                   x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0)

    def global_int(lat_e7, lon_e7, alt):
        api.mav.set_position_target_global_int_send(0, v.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, pos_yaw,
                                                    lat_e7, lon_e7, alt, 0, 0, 0, 0, 0, 0, 0, 0)

    for i in range(40):  # a good stream, then OFFBOARD: it holds 1 m north at 3 m
        local(1.0, 0.0, -3.0)
        if i == 2:
            assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == ACCEPTED
        v.run(0.05)
    v.run_until(lambda: math.dist(where(v), (1.0, 0.0, 3.0)) < 0.05, 10, "the offboard setpoint")
    lat, lon = geo(v, 0.0, 0.0)
    far_lat, far_lon = geo(v, 8_000.0, 8_000.0)  # each axis within offboard's 10 km, the distance not
    bad = [(lambda: local(math.inf, 0.0, -3.0), "offboard position"),
           (lambda: local(1.0, 0.0, -3.0, yaw=math.inf), "offboard yaw"),
           (lambda: local(1.0, 0.0, -3.0, yaw=1e30), "offboard yaw"),
           (lambda: local(1.0, 0.0, -3.0, yaw=7.0), "offboard yaw 7 rad is outside [-6.283, 6.283]"),
           (lambda: local(1.0, 0.0, -600.0), "offboard position: altitude 600.0 m above home is above the ceiling"),
           (lambda: global_int(INT32_MAX, int(lon * 1e7), 3.0), "offboard position: latitude 214.748 deg"),
           (lambda: global_int(int(far_lat * 1e7), int(far_lon * 1e7), 3.0),
            "offboard position: 11314 m from home, beyond 10000 m")]

    def stream(seconds):  # the good setpoint at 20 Hz: the stream stays alive (COM_OF_LOSS_T is 1 s)
        for _ in range(int(seconds / 0.05)):
            local(1.0, 0.0, -3.0)
            v.run(0.05)

    for send, words in bad:
        rejected = v.face.setpoints.rejected
        stream(1.1)  # a rejection is said at most once a second
        send()
        assert words in api.text(lambda t: t.startswith("rejected: offboard"), timeout_s=0.05), words
        assert v.face.setpoints.rejected == rejected + 1
        stream(0.5)
        assert math.dist(where(v), (1.0, 0.0, 3.0)) < 0.15, words
    assert mavutil.mode_string_v10(api.expect("HEARTBEAT")) == "OFFBOARD"


def test_set_message_interval_refuses_nan_inf_and_heartbeat_and_keeps_the_rate(flying):
    v, api = flying
    for msg_id, interval in ((M.MAVLINK_MSG_ID_ATTITUDE, NAN), (M.MAVLINK_MSG_ID_ATTITUDE, math.inf),
                             (M.MAVLINK_MSG_ID_ATTITUDE, -math.inf), (NAN, 1000.0), (math.inf, 1000.0),
                             (M.MAVLINK_MSG_ID_HEARTBEAT, -1)):
        assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval).result == M.MAV_RESULT_FAILED, \
            (msg_id, interval)  # PX4's answer to a rate it will not set
        text = api.text(lambda t: "message interval" in t)
        assert text.isascii(), text  # as pymavlink decodes it
    api.drain()
    v.run(2.0)
    kinds = [m.get_type() for m in api.drain()]
    assert 39 <= kinds.count("ATTITUDE") <= 41 and kinds.count("HEARTBEAT") == 2  # the rates as they were


# --- every command, any parameters: exactly one ACK ------------------------------------------------------------

# Each handled command with parameters it would take (then one parameter at a time made absurd), in an order that
# keeps the vehicle flying as long as possible: landing, returning and disarming come last.
HOME_LAT, HOME_LON = 47.397742, 8.545594
BASELINE = {
    M.MAV_CMD_DO_REPOSITION: (-1, 1, 0, NAN, HOME_LAT, HOME_LON, NAN),
    M.MAV_CMD_NAV_TAKEOFF: (0, 0, 0, NAN, NAN, NAN, NAN),
    M.MAV_CMD_DO_CHANGE_SPEED: (1, 3, -1, 0, 0, 0, 0),
    M.MAV_CMD_DO_SET_MODE: (1, 4, 3, 0, 0, 0, 0),
    M.MAV_CMD_SET_MESSAGE_INTERVAL: (M.MAVLINK_MSG_ID_ATTITUDE, 50_000, 0, 0, 0, 0, 0),
    M.MAV_CMD_REQUEST_MESSAGE: (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0),
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: (1, 0, 0, 0, 0, 0, 0),
    M.MAV_CMD_DO_SET_MISSION_CURRENT: (0, 0, 0, 0, 0, 0, 0),
    M.MAV_CMD_MISSION_START: (0, 0, 0, 0, 0, 0, 0),
    M.MAV_CMD_DO_ORBIT: (5, 1, 0, NAN, NAN, NAN, NAN),
    31999: (0, 0, 0, 0, 0, 0, 0),
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: (0, 0, 0, 0, 0, 0, 0),
    M.MAV_CMD_NAV_LAND: (0, 0, 0, NAN, NAN, NAN, NAN),
    M.MAV_CMD_COMPONENT_ARM_DISARM: (1, 0, 0, 0, 0, 0, 0),
}
ABSURD = (NAN, math.inf, -math.inf, 1e30, -3.4e38, -1.0)
ABSURD_INT = (INT32_MAX, -2**31, NAN_AS_INT32, 0)


def exactly_one_ack(v, api, cmd, p, xy=None):
    """Send COMMAND_LONG (or COMMAND_INT with x, y = xy) → its one ACK; no second one follows."""
    if xy is None:
        api.mav.command_long_send(v.sysid, 1, cmd, 0, *p)
    else:
        api.mav.command_int_send(v.sysid, 1, M.MAV_FRAME_GLOBAL, cmd, 0, 0, *p[:4], *xy, p[6])
    ack = api.expect("COMMAND_ACK", timeout_s=0.1)
    assert ack.command == cmd, (ack, cmd, p, xy)
    assert v.face.commands.failed == 0, (cmd, p, xy, v.said[-3:])  # a handler raised (it answered FAILED)
    v.run(0.008)  # two more services of the links (every 4th tick): no second ACK
    assert [m for m in api.drain() if m.get_type() == "COMMAND_ACK"] == [], (cmd, p, xy)
    return ack


def test_every_command_with_each_parameter_absurd_gets_exactly_one_ack():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)  # in flight, so the commands reach their in-flight rules too
    sends = 0
    for cmd, base in BASELINE.items():
        for k in range(7):
            for value in ABSURD:
                p = list(base)
                p[k] = value
                exactly_one_ack(v, api, cmd, p)
                sends += 1
                if k not in (4, 5):
                    exactly_one_ack(v, api, cmd, p, xy=(int(HOME_LAT * 1e7), int(HOME_LON * 1e7)))
                    sends += 1
        for xy in [(a, b) for a in ABSURD_INT for b in ABSURD_INT]:
            exactly_one_ack(v, api, cmd, base, xy=xy)
            sends += 1
    assert sends == len(BASELINE) * (7 * len(ABSURD) * 2 - 2 * len(ABSURD) + len(ABSURD_INT) ** 2)
    assert v.face.commands.failed == 0 and v.face.router.errors == {}
    assert v.core.nonfinite == 0  # nothing it accepted made the controllers compute a NaN


SPECIAL = (*ABSURD, 3.4e38, 2.0**31, 0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 21196.0, float(M.MAVLINK_MSG_ID_ATTITUDE),
           float(M.MAVLINK_MSG_ID_HEARTBEAT), HOME_LAT, HOME_LON, 488.0)
FLOATS = st.one_of(st.sampled_from(SPECIAL), st.floats(width=32))  # the wire's float32: any of its values
INTS = st.one_of(st.sampled_from((*ABSURD_INT, int(HOME_LAT * 1e7), int(HOME_LON * 1e7))),
                 st.integers(-2**31, 2**31 - 1))


def test_every_command_with_any_parameters_gets_exactly_one_ack():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    sent = []

    @settings(max_examples=100, deadline=None, database=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(cmd=st.sampled_from(tuple(BASELINE)), p=st.lists(FLOATS, min_size=7, max_size=7),
           as_int=st.booleans(), xy=st.tuples(INTS, INTS))
    def one(cmd, p, as_int, xy):
        exactly_one_ack(v, api, cmd, p, xy if as_int else None)
        sent.append(cmd)

    one()
    assert len(sent) == 100
    assert v.face.commands.failed == 0 and v.face.router.errors == {}
    assert v.core.nonfinite == 0
