"""MAVSDK-Python's offboard plugin beyond position setpoints, in one flight of a real vehicle (`flightstack up`):
set_position_velocity_ned (LOCAL_NED position + velocity, yaw 90°), set_velocity_body (BODY_NED: forward with the
nose east flies east), set_attitude (SET_ATTITUDE_TARGET quaternion: 10° of roll tilts it and it accelerates to
the right), set_attitude_rate (body rates: it yaws at the rate asked). The scenario runs in test_compat_mavsdk.py's
harness (a script in a session of its own)."""

import pytest
import test_compat_mavsdk as harness
from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle

SCENARIO = r'''
from mavsdk_grpc.offboard import Attitude, AttitudeRate, VelocityBodyYawspeed, VelocityNedYaw


async def offboard_frames(drone, instance):
    await take_off(drone, 3.0)
    hold = (PositionNedYaw(0.0, 0.0, -3.0, 90.0), VelocityNedYaw(0.0, 0.0, 0.0, 90.0))
    await drone.offboard.set_position_velocity_ned(*hold)
    await drone.offboard.start()
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5, "flight mode OFFBOARD")
    att = await first(drone.telemetry.attitude_euler(), lambda a: abs(a.yaw_deg - 90.0) < 3.0, 20,
                      "yaw within 3 deg of 90")
    out("facing_east", yaw_deg=att.yaw_deg)

    await drone.offboard.set_velocity_body(VelocityBodyYawspeed(1.5, 0.0, 0.0, 0.0))
    pv = await first(drone.telemetry.position_velocity_ned(), lambda pv: pv.velocity.east_m_s > 1.3, 10,
                     "east velocity above 1.3 m/s")
    out("body_velocity", north=pv.velocity.north_m_s, east=pv.velocity.east_m_s, down=pv.velocity.down_m_s)

    await drone.offboard.set_attitude(Attitude(10.0, 0.0, 90.0, 0.5))  # right side down, nose east
    att = await first(drone.telemetry.attitude_euler(), lambda a: abs(a.roll_deg - 10.0) < 1.5, 5,
                      "roll within 1.5 deg of 10")
    out("tilted", roll_deg=att.roll_deg, pitch_deg=att.pitch_deg, yaw_deg=att.yaw_deg)
    pv = await first(drone.telemetry.position_velocity_ned(), lambda pv: pv.velocity.north_m_s < -1.0, 10,
                     "south velocity above 1 m/s")
    out("accelerated_right", north=pv.velocity.north_m_s, down=pv.velocity.down_m_s)

    await drone.offboard.set_attitude(Attitude(0.0, 0.0, 90.0, 0.5))
    await first(drone.telemetry.attitude_euler(), lambda a: abs(a.roll_deg) < 2.0, 5, "level again")
    await drone.offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 30.0, 0.5))
    w = await first(drone.telemetry.attitude_angular_velocity_body(),
                    lambda w: abs(w.yaw_rad_s - math.radians(30.0)) < 0.05, 10, "yaw rate within 3 deg/s of 30")
    out("yawing", yaw_rad_s=w.yaw_rad_s)

    await drone.offboard.set_position_velocity_ned(*hold)
    await drone.offboard.stop()
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5, "flight mode HOLD")
    out("offboard_stopped")
'''


def test_mavsdk_offboard_velocity_body_position_velocity_attitude_and_rates(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    s = harness.run_scenario(tmp_path, "offboard_frames", inst, vehicle, timeout=60, code=SCENARIO)
    report = s["_report"]
    v = s["body_velocity"]
    assert abs(v["north"]) < 0.3, report  # forward with the nose east is east
    # As in PX4, BODY_NED is rotated by the whole attitude: pitched forward to speed up, the vehicle's "forward" aims
    # a little down (1.5 m/s · sin θ) until it levels off at speed.
    assert -0.2 < v["down"] < 0.7, report
    assert abs(s["tilted"]["pitch_deg"]) < 2.0 and abs(s["tilted"]["yaw_deg"] - 90.0) < 3.0, report
    # Thrust 0.5 (MPC_THR_HOVER) is the weight, not tilt-compensated (as PX4): tilted 10° it sinks at
    # g·(1 − cos 10°) ≈ 0.15 m/s² from the hand-over's own vertical speed — ≈ 0.5 m/s by here, where a lost thrust
    # would be falling at ≈ 10 m/s.
    assert s["accelerated_right"]["down"] < 1.0, report
    assert s["yawing"]["yaw_rad_s"] == pytest.approx(0.524, abs=0.05), report
    assert "offboard_stopped" in s, report
