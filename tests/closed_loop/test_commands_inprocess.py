"""DO_REPOSITION in every state PX4 takes it, DO_ORBIT and the ORBIT mode, NAV_LOITER_UNLIM and DO_SET_HOME as
commands — a real pymavlink client on the in-process vehicle (tests/vehicle_harness.py), on simulated time.

PX4 files followed (docs/mavlink.md, "Orbit and reposition"): navigator_main.cpp and loiter.cpp (DO_REPOSITION),
Commander.cpp (DO_REPOSITION's CHANGE_MODE bit, DO_ORBIT, DO_SET_HOME), FlightTaskOrbit.cpp (the orbit),
streams/ORBIT_EXECUTION_STATUS.hpp and streams/HEARTBEAT.hpp (what a ground station sees)."""

import math

import pytest
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightmath.geo import ned_to_geodetic
from flightproto.modes import Mode, custom_mode

NAN = math.nan
ACCEPTED, DENIED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
AMSL = 488.0  # the harness's home altitude (flightmath.geo.DEFAULT_HOME)
ORBIT_CUSTOM = custom_mode(Mode.ORBIT)  # main 3 (POSCTL), sub 1 (ORBIT)


def geo(v, north_m, east_m):
    lat, lon, _ = ned_to_geodetic(v.home, north_m, east_m, 0.0)
    return lat, lon


def where(v):
    s = v.state
    return s.x_m, s.y_m, s.z_m


def take_off(v, api):
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    v.run_until(lambda: v.commander.status.mode is Mode.AUTO_LOITER and not v.commander.status.landed, 20,
                "the take-off")
    v.run(1.0)


def refused(api, cmd, *params, starts: str, result=DENIED):
    """The command is answered `result` and said (the text returned)."""
    ack = api.command(cmd, *params)
    assert ack.result == result, ack
    return api.text(lambda t: t.startswith(starts))


def command_int(api, v, cmd, p1, p2, p3, p4, lat, lon, z):
    """COMMAND_INT in MAV_FRAME_GLOBAL (lat/lon in degrees·1e7: COMMAND_LONG's float32 is ±0.4 m here) → its ACK."""
    api.mav.command_int_send(v.sysid, 1, M.MAV_FRAME_GLOBAL, cmd, 0, 0, p1, p2, p3, p4, int(round(lat * 1e7)),
                             int(round(lon * 1e7)), z)
    return api.expect("COMMAND_ACK", lambda m: m.command == cmd)


def mode(api) -> tuple[int, int]:
    """(custom_mode, base_mode) of the next HEARTBEAT sent from now on."""
    api.drain()
    hb = api.expect("HEARTBEAT")
    return hb.custom_mode, hb.base_mode


# --- DO_REPOSITION ---------------------------------------------------------------------------------------------


def test_a_reposition_during_the_take_off_switches_to_hold_and_goes_there():
    v = InProcessVehicle()
    api = v.client("api")
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    v.run_until(lambda: v.state.z_m > 1.0, 10, "half the climb")
    assert v.commander.status.mode is Mode.AUTO_TAKEOFF
    lat, lon = geo(v, 4.0, -3.0)
    assert command_int(api, v, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, AMSL + 4.0).result == ACCEPTED
    assert mode(api)[0] == custom_mode(Mode.AUTO_LOITER)
    v.run_until(lambda: math.dist(where(v), (4.0, 3.0, 4.0)) < 0.15, 20, "the target (4 m N, 3 m W, 4 m up)")


def test_armed_on_the_ground_a_reposition_takes_off_to_the_target_and_goes_there():
    v = InProcessVehicle()
    api = v.client("api")
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    # A target at the ground's height is no take-off (FlightTask::_checkTakeoff): held on the ground.
    lat, lon = geo(v, 6.0, 0.0)
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, NAN).result == ACCEPTED
    v.run(1.0)
    assert v.commander.status.landed and v.state.z_m < 0.05 and abs(v.state.x_m) < 0.05
    assert command_int(api, v, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, AMSL + 3.0).result == ACCEPTED
    assert "repositioning from the ground" in v.said
    api.expect("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_IN_AIR, timeout_s=5)
    v.run_until(lambda: math.dist(where(v), (6.0, 0.0, 3.0)) < 0.15, 20, "the target 6 m north, 3 m up")
    assert v.commander.status.armed and not v.commander.status.landed
    assert mode(api)[0] == custom_mode(Mode.AUTO_LOITER)
    # Landed again, and sent up before COM_DISARM_LAND (2 s) has passed: no disarm on the way up.
    assert api.command(M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    v.run_until(lambda: v.commander.status.landed, 20, "the landing")
    v.run(1.5)
    assert command_int(api, v, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, AMSL + 2.0).result == ACCEPTED
    v.run_until(lambda: math.dist(where(v), (6.0, 0.0, 2.0)) < 0.15, 20, "2 m up again")
    assert v.commander.status.armed and "disarmed after landing" not in v.said


def test_disarmed_a_reposition_only_switches_to_hold():
    v = InProcessVehicle()
    api = v.client("api")
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED  # POSCTL
    lat, lon = geo(v, 6.0, 0.0)
    assert api.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, AMSL + 3.0).result == ACCEPTED
    assert mode(api)[0] == custom_mode(Mode.AUTO_LOITER)
    assert v.said[-1] == "mode AUTO.LOITER (disarmed: the reposition target is dropped)"
    # Arming later does not fly the dropped target (PX4 #19776).
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    v.run(2.0)
    assert v.commander.status.landed and v.state.z_m < 0.05


def test_a_reposition_without_the_change_mode_flag_is_unsupported_as_in_px4():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED  # POSCTL
    lat, lon = geo(v, 5.0, 0.0)
    for flags in (0, 2, 3, -1, NAN):
        before = where(v)
        text = refused(api, M.MAV_CMD_DO_REPOSITION, -1, flags, 0, NAN, lat, lon, NAN, starts="reposition refused",
                       result=UNSUPPORTED)
        assert "MAV_DO_REPOSITION_FLAGS_CHANGE_MODE" in text
        v.run(0.5)
        assert math.dist(before, where(v)) < 0.05 and mode(api)[0] == custom_mode(Mode.POSCTL)


def test_in_hold_a_reposition_without_the_flag_is_flown_and_answered_unsupported_as_in_px4():
    """PX4's navigator takes the target of an armed vehicle already in Hold whatever param2 says
    (navigator_main.cpp), while its commander answers UNSUPPORTED: pymavlink scripts sending param2 0 rely on it."""
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    x0, y0, z0 = where(v)
    lat, lon = geo(v, 4.0, 0.0)  # 4 m north: NWU x + 4
    text = refused(api, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, lat, lon, NAN, starts="reposition flown in Hold",
                   result=UNSUPPORTED)
    assert "UNSUPPORTED" in text
    v.run_until(lambda: math.dist(where(v), (x0 + 4.0, y0, z0)) < 0.3, 15, "the reposition in Hold")
    assert mode(api)[0] == custom_mode(Mode.AUTO_LOITER)
    # A bad target in Hold is not flown either: UNSUPPORTED still, and said why.
    refused(api, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, NAN, 91.0, lon, NAN, starts="reposition refused",
            result=UNSUPPORTED)


# --- DO_ORBIT ---------------------------------------------------------------------------------------------------


def circling(v, api, center_ne, seconds):
    """(radius errors, NED bearing steps (rad), speeds, nose-to-centre errors (rad)) sampled from LOCAL_POSITION_NED
    and ATTITUDE over `seconds`."""
    radii, steps, speeds, nose = [], [], [], []
    last = None
    end = v.t_us + int(seconds * 1e6)
    while v.t_us < end:
        m = api.expect("LOCAL_POSITION_NED")
        dn, de = m.x - center_ne[0], m.y - center_ne[1]
        radii.append(math.hypot(dn, de))
        bearing = math.atan2(de, dn)
        if last is not None:
            steps.append(math.remainder(bearing - last, math.tau))
        last = bearing
        speeds.append(math.hypot(m.vx, m.vy))
        att = api.last.get("ATTITUDE")
        if att is not None:
            nose.append(abs(math.remainder(att.yaw - math.atan2(-de, -dn), math.tau)))
    return radii, steps, speeds, nose


def test_an_orbit_circles_the_centre_clockwise_nose_in_shows_orbit_and_streams_its_status():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    lat, lon = geo(v, 3.0, 0.0)  # the centre 3 m north; the vehicle 3 m off the 4 m circle, inside it
    assert api.command(M.MAV_CMD_DO_ORBIT, 4.0, 2.0, 0, NAN, lat, lon, AMSL + 3.0).result == ACCEPTED
    custom, base = mode(api)
    assert custom == ORBIT_CUSTOM  # PX4_CUSTOM_MAIN_MODE_POSCTL, PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT
    assert base == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED \
        | M.MAV_MODE_FLAG_SAFETY_ARMED  # PX4's HEARTBEAT.hpp: ORBIT is neither manual nor auto
    st = api.expect("ORBIT_EXECUTION_STATUS")
    assert (st.radius, st.frame) == (4.0, M.MAV_FRAME_GLOBAL)
    assert (st.x, st.y) == pytest.approx((lat * 1e7, lon * 1e7), abs=40)  # COMMAND_LONG's float32 degrees
    assert st.z == pytest.approx(AMSL + 3.0)
    v.run_until(lambda: v.t_us * 1e-6 > v.commander.orbit.circling_from_s + v.commander.orbit.ramp_s + 1.0, 20,
                "the approach and the speed blend-in")
    api.drain()
    radii, steps, speeds, nose = circling(v, api, (3.0, 0.0), 8.0)
    assert max(abs(r - 4.0) for r in radii) < 0.25, max(radii)
    assert all(s > 0 for s in steps)  # clockwise seen from above: the NED bearing grows
    assert sum(speeds) / len(speeds) == pytest.approx(2.0, abs=0.1)
    assert max(nose) < math.radians(8)  # ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER
    assert abs(v.state.z_m - 3.0) < 0.1
    # 2 Hz, as PX4 streams it; another mode ends the orbit and its status.
    kinds = [m.get_type() for m in api.drain()]
    v.run(5.0)
    kinds = [m.get_type() for m in api.drain()]
    assert 9 <= kinds.count("ORBIT_EXECUTION_STATUS") <= 11
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == ACCEPTED  # AUTO.LOITER
    api.drain()
    v.run(2.0)
    kinds = [m.get_type() for m in api.drain()]
    assert "ORBIT_EXECUTION_STATUS" not in kinds and mode(api)[0] == custom_mode(Mode.AUTO_LOITER)
    held = where(v)
    v.run(3.0)
    assert math.dist(held, where(v)) < 0.5


def test_an_orbit_with_nan_takes_px4s_start_and_a_new_one_is_counter_clockwise_nose_ahead_speed_limited():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    x0, y0, z0 = where(v)
    # All NaN: FlightTaskOrbit::activate's 1 m at 1 m/s, about where the vehicle is.
    assert api.command(M.MAV_CMD_DO_ORBIT, NAN, NAN, NAN, NAN, NAN, NAN, NAN).result == ACCEPTED
    st = api.expect("ORBIT_EXECUTION_STATUS")
    assert st.radius == 1.0
    o = v.commander.orbit
    assert math.hypot(o.center[0] - x0, o.center[1] - y0) < 0.05 and abs(o.velocity_mps - 1.0) < 1e-3
    # −3 m: counter-clockwise; 5 m/s is above √(2 m/s² · 3 m) = 2.45 m/s, lowered as PX4 lowers it, and said.
    # NaN centre: the orbit's own.
    assert api.command(M.MAV_CMD_DO_ORBIT, -3.0, 5.0, 3, NAN, NAN, NAN, NAN).result == ACCEPTED
    assert "lowered to 2.45 m/s" in api.text(lambda t: "lowered" in t)
    assert api.expect("ORBIT_EXECUTION_STATUS", lambda m: m.radius == -3.0, timeout_s=2)
    o = v.commander.orbit
    v.run_until(lambda: v.t_us * 1e-6 > o.circling_from_s + o.ramp_s + 1.0, 20, "the blend-in")
    api.drain()
    radii, steps, speeds, _ = circling(v, api, (o.center[0], -o.center[1]), 6.0)
    assert max(abs(r - 3.0) for r in radii) < 0.3 and all(s < 0 for s in steps)  # counter-clockwise
    assert sum(speeds) / len(speeds) == pytest.approx(math.sqrt(6.0), abs=0.12)
    api.drain()
    m = api.expect("LOCAL_POSITION_NED")
    att = api.expect("ATTITUDE")
    assert abs(math.remainder(att.yaw - math.atan2(m.vy, m.vx), math.tau)) < math.radians(8)  # nose ahead
    assert v.core.nonfinite == 0


@pytest.fixture(scope="module")
def orbiting():
    """One vehicle orbiting 5 m about where it took off, shared by the tests that only send what it must refuse."""
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    lat, lon = geo(v, 5.0, 0.0)
    assert api.command(M.MAV_CMD_DO_ORBIT, 5.0, 1.5, 0, NAN, lat, lon, NAN).result == ACCEPTED
    v.run(3.0)
    return v, api


@pytest.mark.parametrize("params, words", [
    ((0.0, 1, 0), "orbit refused: radius 0 m is outside [1, 1000] (MC_ORBIT_RAD_MAX; its sign is the direction)"),
    ((-0.5, 1, 0), "orbit refused: radius -0.5 m is outside [1, 1000]"),
    ((1500.0, 1, 0), "orbit refused: radius 1500 m is outside [1, 1000]"),
    ((math.inf, 1, 0), "orbit refused: radius inf m is outside [1, 1000]"),
    ((5.0, math.inf, 0), "orbit refused: velocity inf m/s is not a finite number"),
    ((5.0, 1, 7), "orbit refused: yaw behaviour 7 is not one of 0..5 (ORBIT_YAW_BEHAVIOUR)"),
    ((5.0, 1, 1.5), "orbit refused: yaw behaviour 1.5 is not one of 0..5"),
    ((5.0, 1, 0, NAN, 100.0, 8.0), "orbit refused: centre latitude 100 deg is outside [-90, 90]"),
    ((5.0, 1, 0, NAN, 47.0, 200.0), "orbit refused: centre longitude 200 deg is outside [-180, 180]"),
    ((5.0, 1, 0, NAN, "20 km", "here"), "orbit refused: centre 20000 m from home, beyond 10000 m"),
    ((5.0, 1, 0, NAN, NAN, NAN, AMSL - 5.0), "orbit refused: altitude -5.0 m above home is outside [0, 500]"),
    ((5.0, 1, 0, NAN, NAN, NAN, math.inf), "orbit refused: altitude inf m is not a finite number"),
])
def test_a_bad_orbit_is_denied_said_and_the_orbit_flown_goes_on(orbiting, params, words):
    v, api = orbiting
    p = list(params) + [NAN] * (7 - len(params))
    lat, lon = geo(v, 0.0, 0.0)
    p[4] = geo(v, -20_000.0, 0.0)[0] if p[4] == "20 km" else p[4]
    p[5] = lon if p[5] == "here" else p[5]
    before = v.commander.orbit
    assert refused(api, M.MAV_CMD_DO_ORBIT, *p, starts="orbit refused").startswith(words)
    assert v.commander.orbit is before and mode(api)[0] == ORBIT_CUSTOM
    assert api.expect("ORBIT_EXECUTION_STATUS").radius == 5.0


def test_an_orbit_on_the_ground_is_refused():
    v = InProcessVehicle()
    api = v.client("api")
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert refused(api, M.MAV_CMD_DO_ORBIT, 5.0, 1, 0, NAN, NAN, NAN, NAN,
                   starts="orbit refused") == "orbit refused: not flying"
    assert refused(api, M.MAV_CMD_DO_SET_MODE, 1, 3, 1, starts="orbit refused") == "orbit refused: not flying"
    assert mode(api)[0] == custom_mode(Mode.AUTO_LOITER) and v.commander.status.landed


def test_orbit_to_reposition_ends_the_orbit_and_loiter_unlim_holds_where_it_says(orbiting):
    v, api = orbiting
    lat, lon = geo(v, 0.0, 4.0)
    assert command_int(api, v, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, NAN).result == ACCEPTED
    assert mode(api)[0] == custom_mode(Mode.AUTO_LOITER)
    v.run_until(lambda: math.hypot(v.state.x_m, v.state.y_m + 4.0) < 0.15, 20, "the reposition 4 m east")
    # NAV_LOITER_UNLIM as a command: hold there (param4 the yaw in degrees; NaN keeps the height).
    lat, lon = geo(v, -3.0, 0.0)
    refused(api, M.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, 0, NAN, 100.0, lon, NAN, starts="loiter refused")
    assert command_int(api, v, M.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, 0, 90.0, lat, lon, NAN).result == ACCEPTED
    v.run_until(lambda: math.hypot(v.state.x_m + 3.0, v.state.y_m) < 0.15 and abs(v.state.vx_flu_mps) < 0.05
                and abs(v.state.r_radps) < 0.02, 20, "the loiter point 3 m south")
    api.drain()
    assert abs(api.expect("ATTITUDE").yaw - math.pi / 2) < 0.03  # 90° east, NED
    assert mode(api)[0] == custom_mode(Mode.AUTO_LOITER) and "ORBIT_EXECUTION_STATUS" not in \
        [m.get_type() for m in api.drain()]


# --- DO_SET_HOME ------------------------------------------------------------------------------------------------


def test_set_home_here_or_at_a_place_sends_home_position_at_once_and_bad_ones_are_denied():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    lat, lon = geo(v, 2.0, 0.0)
    assert command_int(api, v, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, lat, lon, NAN).result == ACCEPTED
    v.run_until(lambda: abs(v.state.x_m - 2.0) < 0.05, 10, "2 m north")
    # param1 1: here. HOME_POSITION within a service of the links (not its 0.5 Hz stream).
    assert api.command(M.MAV_CMD_DO_SET_HOME, 1, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    home = api.expect("HOME_POSITION", timeout_s=0.01)
    assert home.x == pytest.approx(2.0, abs=0.05) and home.z == pytest.approx(-2.5, abs=0.1)
    # A place: latitude, longitude, altitude AMSL (COMMAND_LONG's float32 degrees: within 0.5 m).
    lat, lon = geo(v, -10.0, 5.0)
    assert api.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, lat, lon, AMSL + 1.0).result == ACCEPTED
    home = api.expect("HOME_POSITION", timeout_s=0.01)
    assert (home.x, home.y, home.z) == pytest.approx((-10.0, 5.0, -1.0), abs=0.5)
    assert home.altitude == int(round((AMSL + 1.0) * 1000))
    assert command_int(api, v, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, lat, lon, AMSL + 1.0).result == ACCEPTED
    home = api.expect("HOME_POSITION", timeout_s=0.01)
    assert (home.x, home.y, home.z) == pytest.approx((-10.0, 5.0, -1.0), abs=0.01)
    for params, words in [((0, 0, 0, NAN, lat, lon, NAN), "set home refused: latitude, longitude and altitude"),
                          ((0, 0, 0, NAN, 95.0, lon, AMSL), "set home refused: latitude 95 deg is outside"),
                          ((0, 0, 0, NAN, *geo(v, 30_000.0, 0.0), AMSL), "set home refused: 30000 m from the")]:
        refused(api, M.MAV_CMD_DO_SET_HOME, *params, starts=words)
        assert v.commander.home == pytest.approx((-10.0, -5.0, 1.0), abs=0.01)  # NWU, as it was
    assert command_int(api, v, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, NAN, lat, lon, AMSL + 2.0).result == ACCEPTED
    assert api.expect("HOME_POSITION", timeout_s=0.01).z == pytest.approx(-2.0, abs=0.01)
    # RTL goes to the home set (RTL_MIN_DIST 10 m: 12 m away, it climbs first; RTL_RETURN_ALT 30 m).
    api.set_param("RTL_RETURN_ALT", 3.0)
    assert api.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == ACCEPTED
    v.run_until(lambda: math.hypot(v.state.x_m + 10.0, v.state.y_m + 5.0) < 0.3, 30, "the home set")
