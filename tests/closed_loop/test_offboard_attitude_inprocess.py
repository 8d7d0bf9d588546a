"""SET_ATTITUDE_TARGET in OFFBOARD on the in-process vehicle (tests/vehicle_harness.py), with pymavlink: an attitude
target tilts the vehicle and it accelerates that way, body rates turn it, bad targets are refused and said —
for the sliding-mode controller (its native input) and the PX4-style PID."""

import math

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.io.mavlink import setpoints
from flightmath.frames import euler_to_quat

NAN7 = (0, 0, 0, math.nan, math.nan, math.nan, math.nan)
RATES_IGNORED = 0b0000_0111  # ATTITUDE_TARGET_TYPEMASK_BODY_*_RATE_IGNORE: fly the quaternion
ATTITUDE_IGNORED = 0b1000_0000  # fly the body rates
OFFBOARD = (M.MAV_CMD_DO_SET_MODE, 1, 6, 0)


def take_off(v, api):
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, *NAN7).result == M.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.commander.status.mode.name == "AUTO_LOITER" and v.state.z_m > 2.0, what="take-off")


def stream(v, api, seconds, mask, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), thrust=0.5, enter=True):
    """A 50 Hz stream of one attitude target (FRD/NED as on the wire), OFFBOARD entered after the first."""
    for i in range(int(seconds * 50)):
        api.mav.set_attitude_target_send(0, v.sysid, 1, mask, q, *rates, thrust)
        if i == 1 and enter:
            assert api.command(*OFFBOARD).result == M.MAV_RESULT_ACCEPTED
        v.run(0.02)


@pytest.mark.parametrize("controller", ["ntsmc", "px4pid"])
def test_a_10_degree_roll_target_tilts_the_vehicle_and_it_accelerates_sideways(controller):
    v = InProcessVehicle(controller=controller)
    api = v.client("api")
    take_off(v, api)
    q_ned = euler_to_quat(math.radians(10.0), 0.0, 0.0)  # right side down, nose north (NED and FRD)
    stream(v, api, 2.0, RATES_IGNORED, q_ned, thrust=0.5)
    api.drain()  # the latest of each stream, as the stream of targets ends
    assert mavutil.mode_string_v10(api.last["HEARTBEAT"]) == "OFFBOARD"
    att, pos = api.last["ATTITUDE"], api.last["LOCAL_POSITION_NED"]
    assert math.degrees(att.roll) == pytest.approx(10.0, abs=1.0) and abs(math.degrees(att.pitch)) < 1.0
    # g·tan 10° ≈ 1.7 m/s² to the right (east), less the drag; thrust 0.5 (MPC_THR_HOVER) holds ≈ the altitude.
    assert pos.vy > 2.5 and abs(pos.vx) < 0.5 and pos.z > -2.6 and pos.z < -1.5


@pytest.mark.parametrize("controller", ["ntsmc", "px4pid"])
def test_body_rate_targets_turn_the_vehicle_at_that_rate(controller):
    v = InProcessVehicle(controller=controller)
    api = v.client("api")
    take_off(v, api)
    yaw0 = v.state.yaw_rad
    stream(v, api, 1.2, ATTITUDE_IGNORED, rates=(0.0, 0.0, 0.5))  # 0.5 rad/s about FRD z: clockwise from above
    turned = -math.remainder(v.state.yaw_rad - yaw0, 2 * math.pi)  # NWU yaw is counter-clockwise
    assert v.state.r_radps == pytest.approx(-0.5, abs=0.05) and 0.4 < turned < 0.7  # FLU z: −0.5 rad/s
    assert abs(v.state.roll_rad) < 0.05 and abs(v.state.pitch_rad) < 0.05 and v.state.z_m > 1.5


def test_bad_attitude_targets_are_refused_said_and_the_last_good_one_flies_on(monkeypatch):
    monkeypatch.setattr(setpoints, "SAY_EVERY_US", 0)  # each said (the once-a-second limit: test_mavlink_face_…)
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    level = (1.0, 0.0, 0.0, 0.0)
    stream(v, api, 0.5, RATES_IGNORED, level)
    bad = [(RATES_IGNORED, (1.1, 0.0, 0.0, 0.0), (0, 0, 0), 0.5, "quaternion norm 1.1 is not 1"),
           (RATES_IGNORED, (math.nan, 0.0, 0.0, 0.0), (0, 0, 0), 0.5, "quaternion norm nan"),
           (RATES_IGNORED, level, (0, 0, 0), 1.5, "thrust 1.5 is not in [0, 1]"),
           (RATES_IGNORED, level, (0, 0, 0), math.nan, "thrust nan is not in [0, 1]"),
           (ATTITUDE_IGNORED, level, (math.nan, 0, 0), 0.5, "body rates"),
           (RATES_IGNORED | 0b0100_0000, level, (0, 0, 0), 0.5, "thrust is ignored"),
           (ATTITUDE_IGNORED | 0b0000_0011, level, (0, 0, 0), 0.5, "ignores the attitude and the roll/pitch")]
    for n, (mask, q, rates, thrust, why) in enumerate(bad, start=1):
        before = v.commander.offboard_setpoint
        api.mav.set_attitude_target_send(0, v.sysid, 1, mask, q, *rates, thrust)
        assert why in api.text(lambda t: t.startswith("rejected: offboard attitude"), timeout_s=0.5)
        assert v.face.setpoints.rejected == n and v.commander.offboard_setpoint is before  # not flown
        stream(v, api, 0.2, RATES_IGNORED, level, enter=False)  # the good stream goes on
    assert v.commander.status.mode.name == "OFFBOARD"
    assert abs(v.state.roll_rad) < 0.02 and abs(v.state.pitch_rad) < 0.02


def test_px4pid_back_from_an_attitude_target_to_a_position_asks_no_derivative_kick():
    """Its velocity derivative runs on during the attitude target: no stale difference spikes the first tick back."""
    v = InProcessVehicle(controller="px4pid")
    api = v.client("api")
    take_off(v, api)
    stream(v, api, 2.0, RATES_IGNORED, euler_to_quat(math.radians(10.0), 0.0, 0.0), thrust=0.5)  # 3 m/s east
    m = v.record.measured
    api.mav.set_position_target_local_ned_send(0, v.sysid, 1, M.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1000,
                                               m.x_m, -m.y_m, -m.z_m, 0, 0, 0, 0, 0, 0, 0, 0)
    asked = []
    for _ in range(30):
        v.tick()
        asked.append(max(abs(a) for a in v.record.attitude_sp[:2]))
    assert v.commander.reference.sp.position is not None  # the position setpoint is flown
    assert math.degrees(max(asked)) < 40.0  # the velocity error's own ask; a stale derivative saturates at 45°
