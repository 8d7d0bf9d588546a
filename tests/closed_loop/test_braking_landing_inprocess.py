"""A mode switched at speed brakes and holds where it stops, and the land detector works in every mode: a real
pymavlink client on the in-process vehicle (tests/vehicle_harness.py), on simulated time.

PX4 files followed (docs/control.md, "Braking"; docs/mavlink.md, "Land detection"): navigator_main.cpp
`preproject_stop_point` and FlightTaskAuto::activate (Hold brakes from the motion flown to its stop point);
land_detector/MulticopterLandDetector.cpp (ground contact from low thrust and no movement, in every mode, then
COM_DISARM_LAND)."""

import math

from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightproto.modes import Mode

NAN = math.nan
ACCEPTED = M.MAV_RESULT_ACCEPTED
NAN7 = (0, 0, 0, NAN, NAN, NAN, NAN)
MPC_ACC_HOR = 3.0
POSITION_ONLY = 0b000_111_111_000 | (1 << 11)  # SET_POSITION_TARGET_LOCAL_NED: position and yaw
VELOCITY_ONLY = 0b000_111_000_111 | (1 << 11)  # velocity and yaw


def take_off(v, api):
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, *NAN7).result == ACCEPTED
    v.run_until(lambda: v.commander.status.mode is Mode.AUTO_LOITER and not v.commander.status.landed, 20,
                "the take-off")


def test_hold_at_10_mps_brakes_within_the_stopping_distance_and_holds_there_without_coming_back():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    for _ in range(100):  # OFFBOARD at 10.5 m/s north (a velocity setpoint), for 5 s: cruising, not accelerating
        api.mav.set_position_target_local_ned_send(0, v.sysid, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY,
                                                   0, 0, 0, 10.5, 0, 0, 0, 0, 0, 0, 0)
        v.run(0.05)
        if _ == 0:
            assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == ACCEPTED
    assert v.commander._state.vx_nwu_mps > 10.0
    speed, x0, z0 = v.commander._state.vx_nwu_mps, v.state.x_m, v.state.z_m
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == ACCEPTED  # AUTO.LOITER (Hold)
    xs, zs, slowest = [], [], math.inf
    for _ in range(6000):
        v.tick()
        xs.append(v.state.x_m - x0)
        zs.append(v.state.z_m - z0)
        slowest = min(slowest, v.commander._state.vx_nwu_mps)
    overshoot = max(xs)
    v2a = speed * speed / (2 * MPC_ACC_HOR)
    # PX4's stop point: v·(v/(2a) + 0.6 s) ahead (computeBrakingDistanceFromVelocity); no harder than MPC_ACC_HOR
    assert v2a - 1.0 < overshoot < v2a + 0.6 * speed + 1.0, (speed, overshoot, v2a)
    assert slowest > -0.3, f"it came back ({slowest:.2f} m/s)"  # before: back to the switch point at 12 m/s
    assert overshoot - xs[-1] < 0.3 and abs(v.commander._state.vx_nwu_mps) < 0.2  # held where it stopped
    assert max(abs(z) for z in zs) < 0.5, (min(zs), max(zs))


def test_posctl_entered_from_altctl_at_10_mps_with_the_sticks_centred_brakes_and_holds_its_height():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    c = v.commander

    def sticks(pitch):  # MANUAL_CONTROL at 20 Hz, throttle centred (500)
        api.mav.manual_control_send(v.sysid, pitch, 0, 500, 0, 0)
        v.run(0.05)

    sticks(0)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 2, 0).result == ACCEPTED  # ALTCTL
    for _ in range(200):
        sticks(500)  # half forward: tilted, speeding up
        if c._state.vx_nwu_mps > 10.0:
            break
    speed, x0, z0 = c._state.vx_nwu_mps, v.state.x_m, v.state.z_m
    assert speed > 10.0
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED  # POSCTL, sticks centred
    xs, zs, slowest = [], [], math.inf
    for _ in range(120):
        sticks(0)
        xs.append(v.state.x_m - x0)
        zs.append(v.state.z_m - z0)
        slowest = min(slowest, c._state.vx_nwu_mps)
    v2a = speed * speed / (2 * MPC_ACC_HOR)
    assert v2a - 1.0 < max(xs) < v2a + 0.6 * speed + 1.0, (speed, max(xs))  # before: 74 m on, into the ground
    assert slowest > -0.3 and max(abs(z) for z in zs) < 0.5, (slowest, min(zs))
    assert c.status.mode is Mode.POSCTL and abs(c._state.vx_nwu_mps) < 0.2


def test_offboard_pushing_into_the_ground_lands_and_disarms_and_a_low_hold_does_not():
    v = InProcessVehicle()
    api = v.client("api")
    take_off(v, api)
    c = v.commander

    def stream(z_ned, seconds):
        for _ in range(int(seconds * 20)):
            api.mav.set_position_target_local_ned_send(0, v.sysid, 1, M.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
                                                       0, 0, z_ned, 0, 0, 0, 0, 0, 0, 0, 0)
            v.run(0.05)

    stream(-0.09, 0.1)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == ACCEPTED  # OFFBOARD
    stream(-0.09, 4.0)  # hovering 9 cm up: thrust at hover, not landed (nor in PX4)
    assert v.state.z_m < 0.2 and not c.status.landed
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == ACCEPTED  # a Hold there: not landed either
    stream(-0.09, 1.5)  # (the stream kept up, so OFFBOARD can be entered again)
    assert not c.status.landed and c.status.armed
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == ACCEPTED
    stream(0.3, 0.5)  # 0.3 m under the ground: pressed on it
    t_down = v.t_us
    stream(0.3, 1.5)
    assert c.status.landed and c.status.mode is Mode.OFFBOARD and c.status.armed  # PX4 stays in OFFBOARD
    api.drain()
    assert api.expect("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
    stream(0.3, 2.5)  # COM_DISARM_LAND 2 s
    assert not c.status.armed
    api.drain()
    assert api.expect("HEARTBEAT").base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED == 0
    said = v.said[v.said.index("mode OFFBOARD", -3):] if "mode OFFBOARD" in v.said else v.said
    assert "landed" in said and "disarmed after landing" in said
    assert v.t_us - t_down < 5e6
