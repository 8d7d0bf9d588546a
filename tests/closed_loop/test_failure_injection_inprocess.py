"""Failure injection (MAV_CMD_INJECT_FAILURE, SYS_FAILURE_EN) — a real pymavlink client on the in-process vehicle
(tests/vehicle_harness.py), on simulated time. The harness hands the simulator's state straight to core.tick, as
the core loop hands it the state flightcore.io.simlink decoded: the failures sit in the tick (flightcore.nav.failures
via FlightCore.tick), which both paths pass, so these flights fail what the real core would.

PX4 files followed (docs/mavlink.md, "Failure injection"): src/modules/simulation/failure_injection/
failureInjection.cpp (the sensors), src/modules/commander/failure_detector/FailureInjector.cpp (the motors,
SYS_FAILURE_EN), src/modules/commander/failsafe/failsafe.cpp (checkModeFallback: no position → Descend)."""

import math

from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.nav.failures import DEAD_RECKONING_S
from flightproto.modes import Mode, custom_mode

NAN = math.nan
INJECT = M.MAV_CMD_INJECT_FAILURE
ACCEPTED, DENIED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
GYRO, GPS, OPTICAL_FLOW = M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_UNIT_SENSOR_OPTICAL_FLOW
BATTERY, MOTOR = M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_UNIT_SYSTEM_MOTOR
OK, OFF, STUCK, GARBAGE = M.FAILURE_TYPE_OK, M.FAILURE_TYPE_OFF, M.FAILURE_TYPE_STUCK, M.FAILURE_TYPE_GARBAGE


def hovering(enabled: bool = True):
    """A vehicle hovering at the take-off altitude (SYS_FAILURE_EN set first when `enabled`) and its client."""
    v = InProcessVehicle()
    api = v.client("api")
    if enabled:
        assert api.set_param("SYS_FAILURE_EN", 1, int32=True).param_id == "SYS_FAILURE_EN"
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    v.run_until(lambda: v.commander.status.mode is Mode.AUTO_LOITER and not v.commander.status.landed, 20,
                "the take-off")
    v.run(1.0)
    return v, api


def inject(api, unit, kind, instance=0):
    return api.command(INJECT, unit, kind, instance).result


def test_refused_while_disabled_and_bad_input_changes_nothing():
    v, api = hovering(enabled=False)
    # SYS_FAILURE_EN 0 (its default): DENIED, said, nothing injected
    assert inject(api, GPS, OFF) == DENIED
    assert "SYS_FAILURE_EN 0" in api.text(lambda t: t.startswith("failure injection refused"))
    assert not v.core.failures.active
    assert api.set_param("SYS_FAILURE_EN", 1, int32=True).param_id == "SYS_FAILURE_EN"
    # units and types PX4's simulator does not apply: UNSUPPORTED, said, nothing changed
    for unit, kind, said in ((OPTICAL_FLOW, OFF, "optical flow off"), (200, OFF, "unit 200 off"),
                             (GPS, GARBAGE, "GPS garbage"), (GYRO, 9, "gyro type 9"), (MOTOR, STUCK, "motor stuck")):
        assert inject(api, unit, kind) == UNSUPPORTED, (unit, kind)
        assert said in api.text(lambda t: t.startswith("failure injection refused"))
    # numbers that are no unit at all: DENIED (invalid parameters), said
    for p1, p2 in ((NAN, OFF), (GPS, math.inf), (-7.0, OFF)):
        assert inject(api, p1, p2) == DENIED
        assert "not numbers" in api.text(lambda t: t.startswith("failure injection refused"))
    # a motor the vehicle does not have: ACCEPTED as PX4 does, said, nothing changed
    assert inject(api, MOTOR, OFF, 7) == ACCEPTED
    assert "nothing changed" in api.text(lambda t: t.startswith("failure injection: no motor 7"))
    assert not v.core.failures.active and v.core.failures.describe() == "none"
    # and the flight goes on: still holding where it was, every motor turning
    v.run(1.0)
    assert v.commander.status.mode is Mode.AUTO_LOITER and v.commander.status.armed
    assert math.hypot(v.state.x_m, v.state.y_m) < 0.5 and abs(v.state.z_m - 2.5) < 0.5
    assert all(u > 0.2 for u in v.record.commands)


def test_gps_off_in_hold_loses_the_position_and_lands_as_px4_descends():
    """The failure-injection flight's timeline: injection → detection (after dead reckoning) → the failsafe's
    AUTO.LAND (PX4's Descend, as HEARTBEAT shows it) → landed → disarmed, in simulated seconds."""
    v, api = hovering()
    t0 = v.t_us * 1e-6
    assert inject(api, GPS, OFF) == ACCEPTED
    api.text(lambda t: t == "CMD_INJECT_FAILURE, GPS off")
    api.text(lambda t: t == "no local position: failsafe, landing", timeout_s=DEAD_RECKONING_S + 1.0)
    detected = v.t_us * 1e-6 - t0
    assert DEAD_RECKONING_S <= detected < DEAD_RECKONING_S + 0.2
    api.drain()
    assert api.expect("HEARTBEAT").custom_mode == custom_mode(Mode.AUTO_LAND)
    # the estimate's horizontal position is held: what the core sees no longer follows the vehicle
    seen = v.record.measured
    v.run(1.0)
    assert (v.record.measured.x_m, v.record.measured.y_m) == (seen.x_m, seen.y_m)
    assert v.record.measured.z_m < seen.z_m - 0.15  # the height (baro) still follows: it descends
    v.run_until(lambda: v.commander.status.landed, 20, "the landing")
    landed = v.t_us * 1e-6 - t0
    v.run_until(lambda: not v.commander.status.armed, 5, "the disarm")
    print(f"GPS off timeline: injected at t={t0:.2f} s; position lost +{detected:.2f} s; AUTO.LAND at once; "
          f"landed +{landed:.2f} s; disarmed +{v.t_us * 1e-6 - t0:.2f} s")
    assert landed < 15.0
    # the recovery: announced, the position is back, the row clears
    assert inject(api, GPS, OK) == ACCEPTED
    api.text(lambda t: t == "CMD_INJECT_FAILURE, GPS ok")
    api.text(lambda t: t == "local position regained")
    assert not v.core.failures.active


def test_motor_off_is_a_zero_command_on_the_wire_gyro_stuck_holds_the_rates_battery_off_lands():
    """In one hover, each failure injected and recovered in turn."""
    v, api = hovering()
    assert inject(api, MOTOR, OFF, 1) == ACCEPTED  # PX4 counts motors from 1: HIL_ACTUATOR_CONTROLS channel 1
    api.text(lambda t: t == "CMD_INJECT_FAILURE, motor 1 off")
    v.run(0.05)
    assert v.record.commands[0] == 0.0 and all(u > 0.0 for u in v.record.commands[1:])
    assert inject(api, MOTOR, OK, 0) == ACCEPTED
    api.text(lambda t: t == "CMD_INJECT_FAILURE, motors ok")
    v.run(0.05)
    assert v.record.commands[0] > 0.0 and not v.core.failures.active
    v.run(0.5)  # steady again
    # gyro stuck: the rates the core sees stay put, whatever the vehicle does
    assert inject(api, GYRO, STUCK) == ACCEPTED
    api.text(lambda t: t == "CMD_INJECT_FAILURE, gyro stuck")
    rates = {(v.record.measured.p_radps, v.record.measured.q_radps) for _ in range(50) if v.tick() is None}
    assert len(rates) == 1  # the rates the core sees stay put, whatever the vehicle does
    assert inject(api, GYRO, OK) == ACCEPTED
    api.text(lambda t: t == "CMD_INJECT_FAILURE, gyro ok")
    rates = {(v.record.measured.p_radps, v.record.measured.q_radps) for _ in range(50) if v.tick() is None}
    assert len(rates) > 1
    # battery off: the pack reads empty, the battery failsafe lands
    assert inject(api, BATTERY, OFF) == ACCEPTED
    api.text(lambda t: t == "CMD_INJECT_FAILURE, battery off")
    api.text(lambda t: t == "battery critical (0 %): landing", timeout_s=1.0)
    assert v.commander.status.mode is Mode.AUTO_LAND


def test_gps_off_in_posctl_falls_back_to_altitude_mode_as_com_posctl_navl_0_says():
    """PX4's FallbackAltCtrl (failsafe.cpp, COM_POSCTL_NAVL 0, its default): the sticks fly on in ALTCTL."""
    v, api = hovering()
    centre = (0, 0, 500, 0)

    def sticks(seconds):
        for _ in range(int(seconds * 20)):
            api.mav.manual_control_send(v.sysid, *centre, 0)
            v.run(0.05)

    sticks(0.3)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED  # POSCTL
    sticks(0.3)
    assert inject(api, GPS, OFF) == ACCEPTED
    sticks(DEAD_RECKONING_S + 0.2)
    assert v.commander.status.mode is Mode.ALTCTL and v.commander.status.armed
    assert "no local position: failsafe, altitude mode" in v.said
    assert not any("landing" in t for t in v.said)  # the general row is latched with it: no landing
    assert inject(api, GPS, OK) == ACCEPTED
    sticks(0.2)
    assert "local position regained" in v.said


def test_a_failed_sensor_is_unhealthy_in_sys_status_and_gps_off_stops_gps_raw_int():
    """What MAVSDK's health() and QGroundControl read: SYS_STATUS's health bit of an injected sensor is cleared
    while it is failed; with the GPS off no GPS_RAW_INT goes out (PX4's stream sends on a new receiver sample)."""
    v, api = hovering()
    gps_bit, gyro_bit = M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    api.drain()
    assert api.expect("SYS_STATUS").onboard_control_sensors_health & gps_bit
    api.expect("GPS_RAW_INT")
    assert inject(api, GPS, OFF) == ACCEPTED
    api.drain()
    assert not api.expect("SYS_STATUS").onboard_control_sensors_health & gps_bit
    v.run(1.0)
    assert not [m for m in api.drain() if m.get_type() == "GPS_RAW_INT"]  # 5 Hz stream, none in 1 s
    assert inject(api, GPS, OK) == ACCEPTED
    v.run(0.5)
    assert [m for m in api.drain() if m.get_type() == "GPS_RAW_INT"]
    assert inject(api, GYRO, STUCK) == ACCEPTED
    api.drain()
    health = api.expect("SYS_STATUS").onboard_control_sensors_health
    assert not health & gyro_bit and health & gps_bit
