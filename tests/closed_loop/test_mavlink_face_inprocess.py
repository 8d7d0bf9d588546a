"""The vehicle's MAVLink face against an in-process vehicle (tests/vehicle_harness.py): the flight core, its
commander and the face on memory links, flown on simulated time against the simulator's vehicle, every frame
packed and parsed by pymavlink. The links' own UDP and a few whole-process flights are in
tests/process/test_mavlink_face.py."""

import math
import random

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.io.params_saver import ParamSaver
from flightcore.params.store import BY_NAME, PARAMS
from flightproto.params_wire import int_from_wire

NAN7 = (0, 0, 0, math.nan, math.nan, math.nan, math.nan)


@pytest.fixture
def vehicle():
    return InProcessVehicle()


def take_off(v, api, alt_mm=2300):
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, *NAN7).result == M.MAV_RESULT_ACCEPTED
    api.expect("GLOBAL_POSITION_INT", lambda m: m.relative_alt > alt_mm, timeout_s=20)


def test_identity_is_a_px4_quadrotor(vehicle):
    api = vehicle.client("api")
    hb = api.expect("HEARTBEAT")
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
    assert hb.get_srcSystem() == 1 + vehicle.instance and hb.get_srcComponent() == 1
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert mavutil.mode_string_v10(hb) == "LOITER"  # pymavlink reads PX4's custom_mode as PX4's
    ack = api.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = api.last["AUTOPILOT_VERSION"]  # sent before the ACK
    for cap in ("MISSION_INT", "COMMAND_INT", "SET_POSITION_TARGET_LOCAL_NED", "MAVLINK2", "PARAM_ENCODE_BYTEWISE"):
        assert av.capabilities & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{cap}"), cap
    status = api.expect("SYS_STATUS")
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE  # no breach
    assert api.expect("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_every_link_answers_and_only_the_onboard_link_carries_no_streams(vehicle):
    clients = {name: vehicle.client(name) for name in ("gcs", "api", "onboard")}
    vehicle.run(1.5)
    for name, c in clients.items():
        kinds = {m.get_type() for m in c.drain()}
        assert "HEARTBEAT" in kinds, name
        assert ("ATTITUDE" in kinds) is (name != "onboard"), (name, kinds)
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == \
            M.MAV_RESULT_ACCEPTED, name


def test_every_command_gets_an_ack(vehicle):
    api = vehicle.client("api")
    assert api.command(31999).result == M.MAV_RESULT_UNSUPPORTED  # no such command
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, *NAN7).result == M.MAV_RESULT_DENIED  # disarmed
    assert "arm first" in api.text(lambda t: "disarmed" in t)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == M.MAV_RESULT_DENIED  # no mission
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 2).result == M.MAV_RESULT_DENIED
    assert "param1 must be 0 or 1" in api.text(lambda t: "arm/disarm" in t)
    assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100_000).result \
        == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000).result == M.MAV_RESULT_FAILED  # as PX4
    # COMMAND_INT takes the same handlers.
    api.mav.command_int_send(vehicle.sysid, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0, 1, 4, 3, 0, 0, 0, 0)
    assert api.expect("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    # Another vehicle's command is not ours: no ACK, counted.
    api.mav.command_long_send(vehicle.sysid + 1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert api.recv("COMMAND_ACK", timeout_s=1.0) is None and vehicle.face.router.rejected == 1
    assert not vehicle.commander.armed


def test_arm_take_off_land_and_disarm(vehicle):
    api = vehicle.client("api")
    take_off(vehicle, api)  # MIS_TAKEOFF_ALT 2.5 m
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER", timeout_s=10)
    # Disarming in the air is refused, with the reason.
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_DENIED
    api.text(lambda t: "in the air" in t)
    api.mav.set_mode_send(vehicle.sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6 << 24 | 4 << 16)  # AUTO.LAND
    api.expect("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING, timeout_s=5)
    api.expect("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout_s=20)
    assert api.expect("GLOBAL_POSITION_INT").relative_alt < 100
    api.mav.set_mode_send(vehicle.sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0xF << 16)  # no such mode
    assert "not supported" in api.text(lambda t: "mode 0xf0000" in t)


def test_parameters_list_set_reject_read_and_fly(vehicle):
    api = vehicle.client("api")
    api.mav.param_request_list_send(vehicle.sysid, 1)
    seen = {}
    while len(seen) < len(PARAMS):
        m = api.expect("PARAM_VALUE", timeout_s=1.0)
        assert m.param_count == len(PARAMS)
        seen[m.param_index] = m.param_id
    assert [seen[i] for i in range(len(PARAMS))] == [p.name for p in PARAMS]
    assert api.set_param("MIS_TAKEOFF_ALT", 4.0).param_value == pytest.approx(4.0)
    assert api.set_param("MIS_TAKEOFF_ALT", 9999.0).param_value == pytest.approx(4.0)  # the value in force
    assert "outside" in api.text(lambda t: "MIS_TAKEOFF_ALT" in t)
    api.mav.param_request_read_send(vehicle.sysid, 1, b"NAV_DLL_ACT", -1)
    m = api.expect("PARAM_VALUE", lambda m: m.param_id == "NAV_DLL_ACT")
    assert m.param_type == M.MAV_PARAM_TYPE_INT32
    assert int_from_wire(m.param_value) == BY_NAME["NAV_DLL_ACT"].default  # bytewise, as PX4 sends it
    api.mav.param_request_read_send(vehicle.sysid, 1, b"", 0)  # by index
    assert api.expect("PARAM_VALUE").param_id == PARAMS[0].name
    assert int_from_wire(api.set_param("NAV_DLL_ACT", 2, int32=True).param_value) == 2
    assert vehicle.params.get("NAV_DLL_ACT") == 2
    # pymavlink's and MAVProxy's `param set` send REAL32 even for an integer: a plain cast
    api.mav.param_set_send(vehicle.sysid, 1, b"NAV_DLL_ACT", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert int_from_wire(api.expect("PARAM_VALUE", lambda m: m.param_id == "NAV_DLL_ACT").param_value) == 1
    api.mav.param_set_send(vehicle.sysid, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    api.text(lambda t: "unknown parameter NO_SUCH_PARAM" in t)
    # The commander flies by them from the next tick on: a take-off without an altitude climbs to 4 m.
    take_off(vehicle, api, alt_mm=3900)
    vehicle.run(3.0)
    assert vehicle.state.z_m == pytest.approx(4.0, abs=0.1)


def test_a_gain_parameter_rebuilds_the_controller_at_a_tick_boundary(vehicle):
    api = vehicle.client("api")
    before = vehicle.core.controller
    assert api.set_param("FS_CTRL", 4, int32=True).param_value  # px4pid
    vehicle.run(0.01)
    assert vehicle.core.controller is not before and vehicle.core.controller_name == vehicle.params.controller


def test_parameters_persist_through_the_saver_and_a_burst_is_one_write(tmp_path):
    path = tmp_path / "params.json"
    v = InProcessVehicle(params_path=path)
    saver = ParamSaver(v.params, delay_s=60.0)  # only close() writes here: nothing on the loop's thread
    api = v.client("api")
    for i in range(30):
        api.mav.param_set_send(v.sysid, 1, b"MPC_XY_CRUISE", 2.0 + 0.1 * i, M.MAV_PARAM_TYPE_REAL32)
    v.run(0.1)
    assert not path.exists() and saver.pending
    assert saver.close() and saver.writes == 1
    again = InProcessVehicle(params_path=path)
    assert again.params.get("MPC_XY_CRUISE") == pytest.approx(4.9)
    assert again.commander.settings.cruise_speed_mps == pytest.approx(4.9)  # flown by, from the start


def test_losing_the_gcs_heartbeat_flies_the_data_link_failsafe(vehicle):
    gcs = vehicle.client("gcs")
    gcs.set_param("COM_DL_LOSS_T", 2.0)
    gcs.set_param("NAV_DLL_ACT", 3, int32=True)
    gcs.heartbeat()
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    gcs.command(M.MAV_CMD_NAV_TAKEOFF, *NAN7)
    while gcs.expect("GLOBAL_POSITION_INT").relative_alt < 2000:  # the link alive while it climbs
        gcs.heartbeat()
    gcs.heartbeat()
    # Silence: after COM_DL_LOSS_T the vehicle says so and lands (NAV_DLL_ACT 3), on its own.
    t0 = vehicle.t_us
    gcs.text(lambda t: t == "data link lost: failsafe, landing", timeout_s=5)
    assert 2.0 < (vehicle.t_us - t0) * 1e-6 < 2.1
    assert gcs.last["STATUSTEXT"].severity == M.MAV_SEVERITY_CRITICAL
    gcs.expect("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING, timeout_s=2)
    gcs.heartbeat()
    gcs.text(lambda t: t == "data link regained", timeout_s=2)


def test_reposition_and_change_speed_for_this_flight_only(tmp_path):
    v = InProcessVehicle(params_path=tmp_path / "params.json")
    api = v.client("api")
    take_off(v, api)
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER", timeout_s=10)  # (a new mode resets it)
    assert api.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 500.0, -1).result == M.MAV_RESULT_DENIED
    assert "outside" in api.text(lambda t: "change speed" in t)
    # PX4's navigator: any param2 ≤ 0 (the spec's −1 and −2 too) is back to MPC_XY_CRUISE, accepted.
    assert api.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, -2.0, -1).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1).result == M.MAV_RESULT_ACCEPTED
    home = api.expect("HOME_POSITION")
    # 8 m east of home, 3 m up (param7 is AMSL).
    lat = home.latitude / 1e7
    lon = home.longitude / 1e7 + math.degrees(8.0 / (6371000.0 * math.cos(math.radians(lat))))
    ack = api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, home.altitude / 1000 + 3.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    peak = 0.0

    def arrived(m):
        nonlocal peak
        peak = max(peak, math.hypot(m.vx, m.vy))
        return abs(m.y - 8.0) < 0.15 and abs(m.z + 3.0) < 0.15 and abs(m.x) < 0.2

    api.expect("LOCAL_POSITION_NED", arrived, timeout_s=20)
    assert peak == pytest.approx(2.0, abs=0.15)  # the commanded speed, not MPC_XY_CRUISE's 5 m/s
    # Not a parameter: MPC_XY_CRUISE is as it was, and nothing was stored.
    api.mav.param_request_read_send(v.sysid, 1, b"MPC_XY_CRUISE", -1)
    assert api.expect("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_CRUISE").param_value == 5.0
    assert not (tmp_path / "params.json").exists() and v.params.version == 0
    # A new mode flies at the cruise speed again (PX4's navigator resets it): POSCTL, then back home.
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == M.MAV_RESULT_ACCEPTED
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "POSCTL")
    peak = 0.0
    lon0 = home.longitude / 1e7
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon0, math.nan).result == \
        M.MAV_RESULT_ACCEPTED
    api.expect("LOCAL_POSITION_NED", lambda m: (arrived(m), abs(m.y) < 0.15)[1], timeout_s=20)
    assert peak > 3.0  # faster than the 2 m/s of the earlier mode
    # All NaN: hold where it is (QGroundControl's Pause), as PX4's navigator reads it.
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, *(math.nan,) * 4).result == M.MAV_RESULT_ACCEPTED


def test_offboard_needs_a_stream_follows_it_and_fails_safe_when_it_stops(vehicle):
    api = vehicle.client("api")
    pos_only = 0b0000_1111_1111_1000  # use x, y, z and yaw

    def setpoint(x, y, z, yaw=0.0, mask=pos_only):
        api.mav.set_position_target_local_ned_send(0, vehicle.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask,
                                                   x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0)

    take_off(vehicle, api)
    # No stream yet: OFFBOARD is refused.
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_DENIED
    setpoint(math.nan, 0, -2.5)  # a NaN setpoint is rejected and said so
    api.text(lambda t: "rejected" in t and "position" in t)
    api.mav.set_position_target_local_ned_send(0, vehicle.sysid, 1, M.MAV_FRAME_BODY_NED, pos_only,
                                               1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    vehicle.run(0.01)
    assert vehicle.face.setpoints.rejected == 2  # said at most once a second, counted every time
    entered = False
    for _ in range(400):  # a 20 Hz stream of simulated time
        setpoint(2.0, 1.0, -3.0)
        if not entered:
            entered = api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
        m = api.recv("LOCAL_POSITION_NED", timeout_s=0.05) or api.last.get("LOCAL_POSITION_NED")
        if entered and m and abs(m.x - 2.0) < 0.15 and abs(m.y - 1.0) < 0.15 and abs(m.z + 3.0) < 0.15:
            break
    else:
        raise AssertionError(f"did not reach the offboard setpoint; the vehicle said {vehicle.said}")
    assert mavutil.mode_string_v10(api.expect("HEARTBEAT")) == "OFFBOARD"
    # The stream stops: after COM_OF_LOSS_T (1 s) the vehicle holds (COM_OBL_RC_ACT 0) and says why.
    api.text(lambda t: t == "offboard setpoints lost: failsafe, holding", timeout_s=1.5)
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER", timeout_s=2)


def test_a_global_offboard_setpoint_is_flown_too(vehicle):
    api = vehicle.client("api")
    take_off(vehicle, api)
    home = api.expect("HOME_POSITION")
    lat = home.latitude / 1e7 + math.degrees(2.0 / 6371000.0)  # 2 m north, 3 m above home
    for i in range(200):
        api.mav.set_position_target_global_int_send(0, vehicle.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                    0b0000_1111_1111_1000, int(lat * 1e7), home.longitude, 3.0,
                                                    0, 0, 0, 0, 0, 0, 0, 0)
        if i == 1:
            assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
        api.recv("LOCAL_POSITION_NED", timeout_s=0.05)
    assert vehicle.state.x_m == pytest.approx(2.0, abs=0.1) and vehicle.state.z_m == pytest.approx(3.0, abs=0.1)


def test_the_battery_drains_with_flight_and_low_battery_returns_home(vehicle):
    api = vehicle.client("api")
    api.set_param("SIM_BAT_DRAIN", 12.0)
    full = api.expect("BATTERY_STATUS")
    assert full.battery_remaining == 100 and full.voltages[0] == 4200
    take_off(vehicle, api, alt_mm=1000)
    api.expect("BATTERY_STATUS", lambda m: m.battery_remaining < 80, timeout_s=10)
    text = api.text(lambda t: "battery low" in t, timeout_s=20)
    assert text.endswith("returning") and api.last["STATUSTEXT"].severity == M.MAV_SEVERITY_CRITICAL
    assert api.expect("SYS_STATUS").battery_remaining <= 15
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) in ("RTL", "LAND"), timeout_s=2)


def test_geofence_breach_returns_home(vehicle):
    api = vehicle.client("api")
    api.set_param("GF_MAX_HOR_DIST", 3.0)
    api.set_param("GF_ACTION", 3, int32=True)  # PX4's numbers: 3 return
    api.set_param("RTL_RETURN_ALT", 3.0)
    take_off(vehicle, api)
    home = api.expect("HOME_POSITION")
    lat = home.latitude / 1e7 + math.degrees(6.0 / 6371000.0)  # 6 m north: through the 3 m fence
    reposition = (M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, home.longitude / 1e7, math.nan)
    assert api.command(*reposition).result == M.MAV_RESULT_DENIED  # a target outside the fence is refused
    # With the fence off the target is taken; the fence back on while the vehicle flies there is breached.
    api.set_param("GF_MAX_HOR_DIST", 0.0)
    assert api.command(*reposition).result == M.MAV_RESULT_ACCEPTED
    api.set_param("GF_MAX_HOR_DIST", 3.0)
    api.text(lambda t: t == "geofence breached: returning", timeout_s=15)
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "RTL", timeout_s=2)
    assert not api.expect("SYS_STATUS").onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    # It overshoots the fence while it brakes, then comes home (RTL_RETURN_ALT 3 m keeps it short).
    api.expect("LOCAL_POSITION_NED", lambda m: abs(m.x) < 0.5 and abs(m.y) < 0.5, timeout_s=25)
    assert api.expect("SYS_STATUS").onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE


def count(client, kind: str, seconds: float) -> int:
    """How many `kind` arrive in `seconds` of simulated time."""
    end = client.vehicle.t_us + int(seconds * 1e6)
    n = 0
    while client.vehicle.t_us < end:
        n += client.recv(kind, timeout_s=(end - client.vehicle.t_us) / 1e6) is not None
    return n


def test_stream_rates_follow_request_data_stream_and_set_message_interval(vehicle):
    api = vehicle.client("api")
    assert abs(count(api, "ATTITUDE", 2.0) - 40) <= 1  # 20 Hz by default
    api.mav.request_data_stream_send(vehicle.sysid, 1, M.MAV_DATA_STREAM_EXTRA1, 2, 1)
    vehicle.run(0.6)
    api.drain()
    assert abs(count(api, "ATTITUDE", 3.0) - 6) <= 1  # 2 Hz, in 3 s of simulated time
    api.mav.request_data_stream_send(vehicle.sysid, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0)
    vehicle.run(0.6)
    api.drain()
    assert count(api, "ATTITUDE", 2.0) == 0, "a stopped stream still sent"
    assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 250_000).result == \
        M.MAV_RESULT_ACCEPTED
    assert abs(count(api, "ATTITUDE", 2.0) - 8) <= 1  # every 250 ms
    for interval in (math.nan,):
        assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, interval).result == \
            M.MAV_RESULT_FAILED  # PX4's answer to an interval it does not set
    assert api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0).result == M.MAV_RESULT_ACCEPTED
    assert abs(count(api, "ATTITUDE", 1.0) - 20) <= 1  # 0: the default again


def test_garbage_and_absurd_fields_on_the_links_do_not_disturb_the_flight(vehicle):
    api = vehicle.client("api")
    take_off(vehicle, api)
    vehicle.run(2.0)
    rng = random.Random(4)
    good = api.mav.command_long_encode(vehicle.sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)
    frame = bytearray(good.pack(api.mav))
    for i in range(300):  # random bytes, mutated frames, and commands with infinite fields
        kind = rng.randrange(3)
        if kind == 0:
            api.raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
        elif kind == 1:
            mutated = bytearray(frame)
            mutated[rng.randrange(len(mutated))] ^= 1 << rng.randrange(8)
            api.raw(bytes(mutated))
        else:
            api.mav.command_long_send(vehicle.sysid, 1, rng.choice([176, 192, 511, 400, 22, 178, 224, 300, 512]), 0,
                                      math.inf, -math.inf, math.nan, 3e38, math.inf, math.nan, -3e38)
        if i % 20 == 0:
            vehicle.tick()
    vehicle.run(1.0)
    api.drain()  # the ACKs of the absurd commands
    # Still flying where it was, still answering, and no handler failed on any of it.
    assert vehicle.state.z_m == pytest.approx(2.5, abs=0.3)
    assert api.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.commander.armed and vehicle.face.router.errors == {}
    assert vehicle.links["api"].bad_frames > 0


def test_a_handler_that_raises_is_counted_said_once_per_type_and_the_flight_goes_on(vehicle):
    api = vehicle.client("api")
    take_off(vehicle, api)

    def broken(link, msg):
        raise ZeroDivisionError(f"param_index {msg.param_index}")

    vehicle.face.router.add("PARAM_REQUEST_READ", broken)
    vehicle.face.router.add("MISSION_REQUEST_LIST", lambda link, msg: [][msg.mission_type])
    for i in range(3):
        api.mav.param_request_read_send(vehicle.sysid, 1, b"", 7 + i)
    api.mav.mission_request_list_send(vehicle.sysid, 1)
    texts = [api.text(lambda t: "handler failed" in t, timeout_s=1.0) for _ in range(2)]
    assert texts == ["PARAM_REQUEST_READ handler failed: ZeroDivisionError: param_index 7",
                     "MISSION_REQUEST_LIST handler failed: IndexError: list index out of range"]
    assert api.last["STATUSTEXT"].severity == M.MAV_SEVERITY_ERROR
    vehicle.run(1.0)
    assert not [m for m in api.drain() if m.get_type() == "STATUSTEXT" and "handler failed" in m.text]  # once
    assert vehicle.face.router.errors == {"PARAM_REQUEST_READ": 3, "MISSION_REQUEST_LIST": 1}
    assert vehicle.face.rejected == 4
    # The other handlers answer, and the flight goes on.
    assert api.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.state.z_m == pytest.approx(2.5, abs=0.1) and vehicle.commander.armed


def test_ftp_opening_an_empty_path_is_answered_at_once_file_not_found(vehicle):
    """An FTP request always gets its answer in the same service (flightcore/io/mavlink/ftp.py): a client's
    OpenFileRO of no path is NAK FileNotFound, as PX4's mavlink_ftp answers it."""
    api = vehicle.client("api")
    payload = [0] * 251
    payload[3] = 4  # OpenFileRO
    api.mav.file_transfer_protocol_send(0, vehicle.sysid, 0, payload)
    reply = api.expect("FILE_TRANSFER_PROTOCOL")
    assert reply.payload[3] == 129 and reply.payload[5] == 4 and reply.payload[12] == 10  # NAK FileNotFound
