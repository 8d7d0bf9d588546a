"""MAVSDK-Python's manual_control and follow_me plugins in one flight of a real vehicle (`flightstack up`):
set_manual_control_input streamed as a joystick would (25 Hz of wall clock), start_position_control (POSCTL: full
pitch flies north, centred sticks stop and hold), start_altitude_control (ALTCTL: full throttle climbs), then
follow_me.set_config / start / set_target_location with a target walking north (AUTO.FOLLOW_TARGET: the vehicle
ends FLW_TGT_DST behind it at FLW_TGT_HT). The scenario runs in test_compat_mavsdk.py's harness (a script in a
session of its own).

The vehicle runs at CLIENT_PACED_SPEED (5× real time) while MAVSDK is paced by the wall clock, so COM_RC_LOSS_T is
raised to 2.5 s of simulated time (0.5 s of wall clock): a joystick at 25 Hz keeps a wide margin however loaded
the machine is; the loss failsafe itself is tested on simulated time
(tests/closed_loop/test_sticks_follow_inprocess.py).
"""

import test_compat_mavsdk as harness
from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle

SCENARIO = r'''
from mavsdk_grpc.follow_me import Config, TargetLocation


async def manual_and_follow(drone, instance):
    await drone.param.set_param_float("COM_RC_LOSS_T", 2.5)
    home = await first(drone.telemetry.home(), lambda h: True, 5, "home")
    await take_off(drone, 3.0)
    axes = [0.0, 0.0, 0.5, 0.0]  # x pitch, y roll, z throttle (0 … 1), r yaw: MAVSDK's ranges

    async def joystick():
        while True:
            await drone.manual_control.set_manual_control_input(*axes)
            await asyncio.sleep(0.04)

    stick = asyncio.ensure_future(joystick())
    try:
        await asyncio.sleep(0.3)
        await drone.manual_control.start_position_control()
        await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.POSCTL, 5, "flight mode POSCTL")
        out("posctl")
        axes[0] = 1.0
        pv = await first(drone.telemetry.position_velocity_ned(), lambda pv: pv.velocity.north_m_s > 3.0, 10,
                         "north velocity above 3 m/s")
        out("pitched", north=pv.velocity.north_m_s, east=pv.velocity.east_m_s, down=pv.position.down_m)
        axes[0] = 0.0
        pv = await first(drone.telemetry.position_velocity_ned(),
                         lambda pv: math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s) < 0.2, 15,
                         "stopped (horizontal speed under 0.2 m/s)")
        await asyncio.sleep(0.6)  # 3 s of flight: held
        held = await first(drone.telemetry.position_velocity_ned(), lambda pv: True, 5, "position")
        out("held", moved=math.hypot(held.position.north_m - pv.position.north_m,
                                     held.position.east_m - pv.position.east_m))

        await drone.manual_control.start_altitude_control()
        await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.ALTCTL, 5, "flight mode ALTCTL")
        out("altctl")
        axes[2] = 1.0
        pv = await first(drone.telemetry.position_velocity_ned(), lambda pv: pv.velocity.down_m_s < -2.5, 10,
                         "climbing faster than 2.5 m/s")
        out("climbing", down=pv.velocity.down_m_s)
        axes[2] = 0.5

        await drone.follow_me.set_config(Config(8.0, 5.0, 0.1, Config.FollowAltitudeMode.CONSTANT, 5.0, 180.0))
        config = await drone.follow_me.get_config()
        out("config", height=config.follow_height_m, distance=config.follow_distance_m,
            angle=config.follow_angle_deg)
        start = await first(drone.telemetry.position_velocity_ned(), lambda pv: True, 5, "position")
        north0 = start.position.north_m + 5.0
        await drone.follow_me.start()
        await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.FOLLOW_ME, 5, "flight mode FOLLOW_ME")
        out("following")
        t0 = time.monotonic()
        since = None  # since when it has been where it should be
        while True:  # the target walks north at 7.5 m/s of wall clock (1.5 m/s of flight at 5×), a fix every 0.2 s
            north = north0 + 1.5 * 5 * (time.monotonic() - t0)
            lat, lon = offset(home.latitude_deg, home.longitude_deg, north, 0.0)
            await drone.follow_me.set_target_location(TargetLocation(lat, lon, home.absolute_altitude_m,
                                                                     0.0, 0.0, 0.0))
            pv = await first(drone.telemetry.position_velocity_ned(), lambda pv: True, 5, "position")
            p = pv.position
            behind, side = north - p.north_m, p.east_m
            placed = abs(behind - 5.0) < 1.0 and abs(side) < 1.0 and abs(-p.down_m - 8.0) < 0.5
            since = (since or time.monotonic()) if placed else None
            if since is not None and time.monotonic() - since > 0.6:  # 3 s of flight there
                break
            if time.monotonic() - t0 > 14.0:
                raise TimeoutError(f"not 5 m behind the target at 8 m for 3 s of flight within 14 s: "
                                   f"behind {behind:.2f} m, side {side:.2f} m, up {-p.down_m:.2f} m")
            await asyncio.sleep(0.2)
        out("followed", behind=behind, side=side, up=-p.down_m, north_speed=pv.velocity.north_m_s)
        await drone.follow_me.stop()
        await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5, "flight mode HOLD")
        out("stopped")
    finally:
        stick.cancel()
'''


def test_mavsdk_manual_control_position_altitude_and_follow_me(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    s = harness.run_scenario(tmp_path, "manual_and_follow", inst, vehicle, timeout=60, code=SCENARIO)
    report = s["_report"]
    assert abs(s["pitched"]["east"]) < 0.5 and abs(s["pitched"]["down"] + 3.0) < 0.4, report  # pitch is north
    assert s["held"]["moved"] < 0.3, report  # centred sticks hold the position
    assert s["config"] == {"t": s["config"]["t"], "height": 8.0, "distance": 5.0, "angle": 180.0}, report
    f = s["followed"]
    assert abs(f["behind"] - 5.0) < 1.0 and abs(f["side"]) < 1.0 and abs(f["up"] - 8.0) < 0.5, report
    # at the target's pace: 1.5 m/s of simulated time if the vehicle keeps 5× real time, more on a loaded machine
    assert f["north_speed"] > 1.0, report
