"""MAVSDK-Python's telemetry plugin asking for the streams PX4 serves on request: each `set_rate_*` is a
SET_MESSAGE_INTERVAL the vehicle accepts, and the plugin's own stream then yields the vehicle's values — through the
real core loop, whose IMU comes from the simulator's HIL_SENSOR (flightcore.io.loop wires SimLink.sensor). The
scenario runs in test_compat_mavsdk.py's harness (a script in a session of its own), on the ground."""

import pytest
import test_compat_mavsdk as harness
from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle

SCENARIO = r'''
async def streams(drone, instance):
    await drone.telemetry.set_rate_imu(200.0)  # HIGHRES_IMU at 200 Hz of simulated time
    stamps, imu = [], None
    async for imu in drone.telemetry.imu():
        stamps.append(imu.timestamp_us)
        if len(stamps) == 20:
            break
    a, g, m = imu.acceleration_frd, imu.angular_velocity_frd, imu.magnetic_field_frd
    out("imu", down=a.down_m_s2, forward=a.forward_m_s2, right=a.right_m_s2,
        gyro=max(abs(g.forward_rad_s), abs(g.right_rad_s), abs(g.down_rad_s)), mag_down=m.down_gauss,
        temperature=imu.temperature_degc, stamps=stamps)
    await drone.telemetry.set_rate_imu(1000.0)  # every tick: the face is then served every tick
    fast = []
    async for imu in drone.telemetry.imu():
        fast.append(imu.timestamp_us)
        if len(fast) == 50:
            break
    out("imu_1khz", steps=sorted({b - a for a, b in zip(fast[10:], fast[11:])}))  # after the old rate's last
    await drone.telemetry.set_rate_odometry(50.0)
    o = await first(drone.telemetry.odometry(), lambda o: True, 10, "odometry")
    out("odometry", down=o.position_body.z_m, qw=o.q.w, speed=abs(o.velocity_body.x_m_s))
    await drone.telemetry.set_rate_altitude(10.0)
    alt = await first(drone.telemetry.altitude(), lambda a: True, 10, "altitude")
    out("altitude", amsl=alt.altitude_amsl_m, local=alt.altitude_local_m, monotonic=alt.altitude_monotonic_m)
    await drone.telemetry.set_rate_actuator_output_status(10.0)
    s = await first(drone.telemetry.actuator_output_status(), lambda s: True, 10, "actuator_output_status")
    out("actuators", active=s.active, values=list(s.actuator[:4]))
'''


def test_mavsdk_set_rate_imu_odometry_altitude_actuators_then_their_streams(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    s = harness.run_scenario(tmp_path, "streams", inst, vehicle, timeout=40, code=SCENARIO)
    report = s["_report"]
    imu = s["imu"]
    assert imu["down"] == pytest.approx(-9.81, abs=0.3), report  # on the ground: the reaction, −g along FRD z
    assert abs(imu["forward"]) < 0.3 and abs(imu["right"]) < 0.3 and imu["gyro"] < 0.03, report
    assert imu["mag_down"] > 0.3 and imu["temperature"] == 20.0, report
    stamps = imu["stamps"]  # 200 Hz of simulated time on average; each on the face's 4 ms grid, as PX4's loop
    steps = {b - a for a, b in zip(stamps, stamps[1:], strict=False)}
    assert steps <= {4000, 8000} and abs((stamps[-1] - stamps[0]) / (len(stamps) - 1) - 5000) <= 4000 / 19, report
    assert s["imu_1khz"]["steps"] == [1000], report  # 1 kHz of simulated time through the real core loop
    # ODOMETRY's frames (LOCAL_NED, BODY_FRD, as PX4 sends them) are not in MAVSDK's Odometry.MavFrame: it shows
    # UNDEF for PX4 too; the frames are checked with pymavlink (tests/closed_loop/test_mavlink_streams_inprocess.py).
    assert abs(s["odometry"]["down"]) < 0.05 and s["odometry"]["qw"] > 0.99, report
    assert s["odometry"]["speed"] < 0.1, report
    alt = s["altitude"]
    assert alt["amsl"] == pytest.approx(488.0, abs=0.05) and abs(alt["local"]) < 0.05, report
    assert abs(alt["monotonic"] - 488.0) < 0.3, report  # the barometer's
    assert s["actuators"]["active"] == 4 and s["actuators"]["values"] == [900.0] * 4, report  # disarmed
