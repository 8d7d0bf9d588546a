"""MAVSDK-Python's own action plugin for what PX4 flies from a command, against a real vehicle (`flightstack up`, as
tests/compat/test_compat_mavsdk.py starts it, with its scenario script's helpers), all in one flight:
`action.goto_location` during the take-off (MAVSDK switches to Hold first, then sends DO_REPOSITION with
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) and in the air after `action.set_current_speed` (DO_CHANGE_SPEED: the line is
flown at that speed), `action.do_orbit` (COMMAND_INT DO_ORBIT: MAVSDK's telemetry shows PX4's ORBIT as POSCTL, its
main mode — MAVSDK has no orbit flight mode — and the vehicle circles at the radius, clockwise), and `action.hold`."""

import math

from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from test_compat_mavsdk import run_scenario

SCENARIO = r'''
async def action(drone, instance):
    from mavsdk_grpc.action import OrbitYawBehavior

    home = await first(drone.telemetry.home(), lambda h: True, 5, "home")
    amsl = home.absolute_altitude_m
    at = lambda n, e: offset(home.latitude_deg, home.longitude_deg, n, e)
    await drone.action.set_takeoff_altitude(4.0)
    await drone.action.arm()
    await first(drone.telemetry.armed(), bool, 5, "armed")
    await drone.action.takeoff()
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 1.0, 15, "a metre up, climbing")
    taking_off = await first(drone.telemetry.flight_mode(), lambda m: True, 5, "flight mode")
    await drone.action.goto_location(*at(4.0, 0.0), amsl + 4.0, 0.0)
    mode = await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5, "flight mode HOLD")
    out("goto_in_take_off", before=str(taking_off), after=str(mode))

    def near(n, e, d, tol):
        return lambda pv: math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), (n, e, d)) < tol

    pv = await first(drone.telemetry.position_velocity_ned(), near(4.0, 0.0, -4.0, 0.3), 20, "4 m north, 4 m up")
    out("reached", ned=[pv.position.north_m, pv.position.east_m, pv.position.down_m])
    await drone.action.set_current_speed(2.0)
    await drone.action.goto_location(*at(4.0, 6.0), amsl + 4.0, 90.0)
    peak = []

    def arrived(pv):
        peak.append(math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s))
        return near(4.0, 6.0, -4.0, 0.3)(pv)

    await first(drone.telemetry.position_velocity_ned(), arrived, 25, "6 m east")
    out("went", peak=max(peak))
    # The centre 3 m west of the vehicle: it is on the 3 m circle already.
    await drone.action.do_orbit(3.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, *at(4.0, 3.0), amsl + 4.0)
    mode = await first(drone.telemetry.flight_mode(), lambda m: m != FlightMode.HOLD, 5, "a mode other than HOLD")
    radii, turned, last = [], 0.0, None

    def circled(pv):
        nonlocal turned, last
        dn, de = pv.position.north_m - 4.0, pv.position.east_m - 3.0
        bearing = math.atan2(de, dn)
        if last is not None:
            turned += math.remainder(bearing - last, math.tau)
        last = bearing
        if turned > math.pi / 2:  # past the speed blend-in
            radii.append(math.hypot(dn, de))
        return turned > math.pi

    await first(drone.telemetry.position_velocity_ned(), circled, 30, "half a turn clockwise")
    out("orbited", mode=str(mode), turned=turned, radius_min=min(radii), radius_max=max(radii))
    await drone.action.hold()
    mode = await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5, "flight mode HOLD")
    out("held", mode=str(mode))


'''


def run(tmp_path, instance: int, vehicle, timeout: float) -> dict:
    """The scenario in a subprocess of its own session (mavsdk-grpc can hang at exit): each step it reached."""
    return run_scenario(tmp_path, "action", instance, vehicle, timeout, SCENARIO)


def test_mavsdk_goto_in_take_off_and_in_the_air_set_current_speed_do_orbit_and_hold(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    s = run(tmp_path, inst, vehicle, timeout=70)
    report = s["_report"]
    assert s["goto_in_take_off"] == {"t": s["goto_in_take_off"]["t"], "before": "TAKEOFF", "after": "HOLD"}, report
    n, e, d = s["reached"]["ned"]
    assert math.dist((n, e, d), (4.0, 0.0, -4.0)) < 0.3, report
    assert abs(s["went"]["peak"] - 2.0) < 0.15, report  # set_current_speed's 2 m/s, not MPC_XY_CRUISE's 5
    o = s["orbited"]
    assert o["mode"] == "POSCTL", report  # PX4's ORBIT is main mode POSCTL, sub mode ORBIT: MAVSDK shows POSCTL
    assert 2.75 < o["radius_min"] and o["radius_max"] < 3.25, report
    assert s["held"]["mode"] == "HOLD", report
