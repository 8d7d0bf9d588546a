"""The streams PX4 serves on request (SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE), against the
in-process vehicle (tests/vehicle_harness.py) on simulated time, with a real pymavlink client: each arrives at the
rate asked with what the vehicle did in it, up to every tick (1 kHz), and what cannot be served is refused as the
vehicle says (docs/mavlink.md, "Streams")."""

import math

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.io.mavlink.face import FACE_PERIOD_US
from flightcore.io.mavlink.streams import DEFAULT_RATES_HZ, ON_REQUEST
from flightcore.nav.offboard import MPC_THR_HOVER
from flightmath.frames import (
    euler_nwu_to_ned,
    euler_to_matrix,
    euler_to_quat,
    flu_to_frd,
    frd_to_flu,
    nwu_to_ned,
    quat_nwu_to_ned,
    quat_to_euler,
    rotate,
)
from flightmath.geo import ned_to_geodetic
from flightproto.simlink import encode_sensor, new_mavlink

NAN = math.nan
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
G = 9.81
IDS = {name: getattr(M, f"MAVLINK_MSG_ID_{name}") for name in ON_REQUEST}


def with_sensors(v: InProcessVehicle) -> InProcessVehicle:
    """Give the face the simulator's HIL_SENSOR as the core loop does (flightcore.io.loop: SimLink.sensor): the
    sample of the latest tick, packed and parsed by pymavlink as on the simulator's link."""
    codec, kept = new_mavlink(1, 51), {}

    def sensor():
        if kept.get("t") != v.t_us:
            accel, gyro, pressure, mag = v.sim.raw_sensors()
            frame = encode_sensor(codec, v.t_us, accel, gyro, pressure, mag, v.home.alt_m + v.sim.state.z_m)
            kept.update(t=v.t_us, msg=codec.decode(bytearray(frame)))
        return kept["msg"]

    v.face.streams.sensor = sensor
    return v


@pytest.fixture(scope="module")
def flying():
    """One vehicle holding at MIS_TAKEOFF_ALT (2.5 m), its sensors wired, shared by the tests below."""
    v = with_sensors(InProcessVehicle())
    api = v.client("api")
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER"
               and v.commander.status.mode.name == "AUTO_LOITER" and not v.commander.status.landed, timeout_s=20)
    v.run(1.0)
    return v, api


def set_interval(api, name_or_id, interval_us):
    msg_id = IDS.get(name_or_id, name_or_id)
    return api.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us).result


def collect(v, api, seconds):
    """{type: [(message, the record it was built from)]} of what came in `seconds` of flight."""
    api.drain()
    out = {}
    for _ in range(int(round(seconds * 1000))):
        v.tick()
        for m in api.drain():
            out.setdefault(m.get_type(), []).append((m, v.record))
    return out


def test_each_stream_asked_for_comes_at_its_rate_with_what_the_vehicle_did(flying):
    v, api = flying
    assert not set(ON_REQUEST) & {m.get_type() for m in api.drain()}  # none of them before they are asked for
    for name in ON_REQUEST:
        assert set_interval(api, name, 20_000) == ACCEPTED, name  # 50 Hz
    got = collect(v, api, 1.0)
    for name in ON_REQUEST:
        assert 49 <= len(got.get(name, ())) <= 51, (name, len(got.get(name, ())))
    assert 19 <= len(got["ATTITUDE"]) <= 21  # the default streams keep their rates
    z = v.record.measured.z_m
    assert 2.3 < z < 2.7
    home = v.home

    imu = [m for m, _ in got["HIGHRES_IMU"]]  # at hover: specific force −g along FRD z (the thrust's, per tick)
    assert abs(sum(m.zacc for m in imu) / len(imu) + G) < 0.1
    for m, rec in got["HIGHRES_IMU"]:
        assert abs(m.zacc + G) < 1.5 and abs(m.xacc) < 0.3 and abs(m.yacc) < 0.3, m
        s = rec.measured  # the gyro reads the body rates (FRD), within both noises
        assert (m.xgyro, m.ygyro, m.zgyro) == pytest.approx(flu_to_frd((s.p_radps, s.q_radps, s.r_radps)),
                                                            abs=0.05)
        assert m.zmag > 0.3 and abs(m.pressure_alt - (home.alt_m + z)) < 0.2, m  # field down; baro AMSL
        assert 1.01e5 < m.abs_pressure < 1.014e5 and m.fields_updated == 0x1BFF, m  # Pa, as PX4 sends it
    scaled = [m for m, _ in got["SCALED_IMU"]]  # mG, cdegC
    assert abs(sum(m.zacc for m in scaled) / len(scaled) + 1000) < 12
    assert all(abs(m.xacc) < 40 and m.temperature == 2000 for m in scaled)
    for m, _ in got["SCALED_PRESSURE"]:
        assert 1010 < m.press_abs < 1014 and m.temperature == 2000, m  # hPa
    for m, rec in got["ATTITUDE_TARGET"]:  # the controller's attitude set-point and collective thrust
        assert m.time_boot_ms == rec.t_us // 1000
        assert m.q == pytest.approx(quat_nwu_to_ned(euler_to_quat(*rec.attitude_sp)), abs=1e-6)
        roll, pitch, _ = quat_to_euler(m.q)  # the same roll and pitch, as NED/FRD has them
        assert (roll, pitch) == pytest.approx(euler_nwu_to_ned(*rec.attitude_sp)[:2], abs=1e-5)
        weight_n = v.core.airframe.mass_kg * v.core.airframe.gravity_mps2
        assert abs(m.thrust - rec.wrench.thrust_n * MPC_THR_HOVER / weight_n) < 1e-6  # as SET_ATTITUDE_TARGET reads
    # Hovering reads MPC_THR_HOVER: the thrust a client would send to hold the weight (flightcore.nav.offboard).
    assert abs(sum(m.thrust for m, _ in got["ATTITUDE_TARGET"]) / len(got["ATTITUDE_TARGET"]) - MPC_THR_HOVER) < 0.03
    for m, rec in got["SERVO_OUTPUT_RAW"]:  # the motor commands, as PWM µs
        assert [m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw] == \
            [round(1000 + 1000 * u) for u in rec.commands] and m.servo5_raw == 0, (m, rec.commands)
    for m, rec in got["ACTUATOR_OUTPUT_STATUS"]:
        assert m.active == 4 and m.actuator[:4] == pytest.approx([round(1000 + 1000 * u) for u in rec.commands])
    for m, rec in got["POSITION_TARGET_LOCAL_NED"]:  # the reference point, NED
        ref = rec.reference
        assert m.coordinate_frame == M.MAV_FRAME_LOCAL_NED and m.type_mask == 0
        assert (m.x, m.y, m.z) == pytest.approx(nwu_to_ned((ref.x_m, ref.y_m, ref.z_m)), abs=1e-5)
        assert abs(m.z + 2.5) < 0.05 and m.yaw == pytest.approx(-ref.yaw_rad, abs=1e-6)
    for m, rec in got["POSITION_TARGET_GLOBAL_INT"]:
        ref = rec.reference
        lat, lon, alt = ned_to_geodetic(home, *nwu_to_ned((ref.x_m, ref.y_m, ref.z_m)))
        assert (m.lat_int, m.lon_int) == (round(lat * 1e7), round(lon * 1e7)) and abs(m.alt - alt) < 1e-3
        assert m.coordinate_frame == M.MAV_FRAME_GLOBAL
    for m, rec in got["ODOMETRY"]:  # the estimate: pose NED, velocity in FRD body
        s = rec.measured
        assert (m.frame_id, m.child_frame_id) == (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD)
        assert (m.x, m.y, m.z) == pytest.approx(nwu_to_ned((s.x_m, s.y_m, s.z_m)), abs=1e-5)
        assert m.q == pytest.approx(quat_nwu_to_ned(euler_to_quat(s.roll_rad, s.pitch_rad, s.yaw_rad)), abs=1e-6)
        body_to_world = euler_to_matrix(s.roll_rad, s.pitch_rad, s.yaw_rad)  # the body velocity, turned back
        v_world = rotate(body_to_world, frd_to_flu((m.vx, m.vy, m.vz)))
        assert v_world == pytest.approx((s.vx_nwu_mps, s.vy_nwu_mps, s.vz_nwu_mps), abs=1e-5)
        assert math.isnan(m.pose_covariance[0]) and m.estimator_type == M.MAV_ESTIMATOR_TYPE_AUTOPILOT
    for m, _ in got["ESTIMATOR_STATUS"]:
        assert m.flags & M.ESTIMATOR_POS_HORIZ_ABS and not m.flags & M.ESTIMATOR_CONST_POS_MODE
    for m, _ in got["VIBRATION"]:
        assert max(m.vibration_x, m.vibration_y, m.vibration_z) < 1.0 and m.clipping_0 == 0, m
    assert got["VIBRATION"][-1][0].vibration_z > 0.0  # the accelerometer's noise, filtered
    for m, rec in got["ALTITUDE"]:
        s = rec.measured
        assert m.altitude_local == pytest.approx(s.z_m, abs=1e-4)
        assert m.altitude_amsl == pytest.approx(home.alt_m + s.z_m, abs=1e-3)
        assert m.altitude_relative == pytest.approx(s.z_m - v.commander.home[2], abs=1e-4)
        assert abs(m.altitude_monotonic - m.altitude_amsl) < 0.2 and math.isnan(m.bottom_clearance)
    for name in ON_REQUEST:
        assert set_interval(api, name, -1) == ACCEPTED, name
    assert not set(ON_REQUEST) & set(collect(v, api, 0.2)), "a stopped stream still sent"
    assert v.face.streams.fastest_us == min(int(1e6 / hz) for hz in DEFAULT_RATES_HZ.values())


def test_a_stream_at_the_tick_rate_is_served_every_tick_and_get_message_interval_answers(flying):
    v, api = flying
    assert not v.face.busy
    for name, interval, per_s in (("HIGHRES_IMU", 1000, 1000), ("SERVO_OUTPUT_RAW", 250, 1000),
                                  ("ATTITUDE_TARGET", 2500, 400), ("ALTITUDE", 5000, 200)):
        assert set_interval(api, name, interval) == ACCEPTED  # faster than the tick: accepted, as PX4
        assert v.face.busy is (interval < FACE_PERIOD_US)
        got = collect(v, api, 0.5)
        stamps = [m.time_usec if hasattr(m, "time_usec") else m.time_boot_ms * 1000 for m, _ in got[name]]
        assert abs(len(stamps) - per_s / 2) <= 1, (name, len(stamps))
        assert len(set(stamps)) == len(stamps)  # one per tick at most, each a new tick's
        assert 9 <= len(got["ATTITUDE"]) <= 11  # 20 Hz still
        api.mav.command_long_send(v.sysid, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, IDS[name], 0, 0, 0, 0, 0, 0)
        answer = api.expect("MESSAGE_INTERVAL", timeout_s=0.1)
        assert (answer.message_id, answer.interval_us) == (IDS[name], interval)  # as set, as PX4 answers
        assert api.expect("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_GET_MESSAGE_INTERVAL,
                          timeout_s=0.1).result == ACCEPTED
        assert set_interval(api, name, -1) == ACCEPTED
    assert not v.face.busy
    for msg_id, interval in ((M.MAVLINK_MSG_ID_ATTITUDE, 50_000), (IDS["HIGHRES_IMU"], 0), (9999, 0)):
        assert api.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id).result == ACCEPTED
        assert api.last["MESSAGE_INTERVAL"].message_id == msg_id  # sent before its ACK
        assert api.last["MESSAGE_INTERVAL"].interval_us == interval, msg_id  # off or unknown: 0, as PX4
    assert set_interval(api, "VIBRATION", 0) == ACCEPTED  # 0: the default, here off
    assert api.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, IDS["VIBRATION"]).result == ACCEPTED
    assert api.last["MESSAGE_INTERVAL"].interval_us == 0 and "VIBRATION" not in collect(v, api, 0.2)


def test_request_message_sends_one_and_what_cannot_be_served_is_refused_with_why(flying):
    v, api = flying
    for name in ("HIGHRES_IMU", "ODOMETRY", "ATTITUDE_TARGET", "ALTITUDE", "GPS_GLOBAL_ORIGIN"):
        api.last.pop(name, None)
        assert api.command(M.MAV_CMD_REQUEST_MESSAGE, IDS[name]).result == ACCEPTED, name
        assert name in api.last, name  # sent before the ACK
    origin = api.last["GPS_GLOBAL_ORIGIN"]  # the local frame's (0, 0, 0): home's point at boot
    assert (origin.latitude, origin.longitude, origin.altitude) == \
        (round(v.home.lat_deg * 1e7), round(v.home.lon_deg * 1e7), round(v.home.alt_m * 1000))
    rates = dict(v.face.streams.interval_us)
    for msg_id, why in ((M.MAVLINK_MSG_ID_RC_CHANNELS, "cannot be streamed"), (9999, "cannot be streamed"),
                        (M.MAVLINK_MSG_ID_HEARTBEAT, "fixed at 1 Hz")):
        assert set_interval(api, msg_id, 10_000) == M.MAV_RESULT_FAILED, msg_id  # PX4's answer
        assert why in api.text(lambda t: t.startswith("message interval")), msg_id
    assert api.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_MESSAGE_INTERVAL, IDS["ODOMETRY"]).result \
        == DENIED  # PX4 has no MESSAGE_INTERVAL stream: only GET_MESSAGE_INTERVAL answers one
    assert "not available" in api.text(lambda t: t.startswith("message "))
    assert v.face.streams.interval_us == rates and not v.face.busy  # the refusals changed nothing


def test_without_a_sensor_sample_or_a_set_point_nothing_is_made_up():
    v = InProcessVehicle()  # its face has no simulator link: no HIL_SENSOR; and it is disarmed: no set-points
    api = v.client("api")
    for name in ("HIGHRES_IMU", "SCALED_IMU", "ATTITUDE_TARGET", "POSITION_TARGET_LOCAL_NED"):
        assert api.command(M.MAV_CMD_REQUEST_MESSAGE, IDS[name]).result == DENIED, name
        assert "not available" in api.text(lambda t: "not available" in t)
        assert set_interval(api, name, 10_000) == ACCEPTED  # PX4 accepts it too, and sends when it has data
    got = collect(v, api, 0.3)
    assert not {"HIGHRES_IMU", "SCALED_IMU", "ATTITUDE_TARGET", "POSITION_TARGET_LOCAL_NED"} & set(got)
    assert v.face.telemetry_errors == 0
    assert api.command(M.MAV_CMD_REQUEST_MESSAGE, IDS["SERVO_OUTPUT_RAW"]).result == ACCEPTED
    assert api.last["SERVO_OUTPUT_RAW"].servo1_raw == 900  # disarmed
