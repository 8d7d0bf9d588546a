"""Sticks (MANUAL_CONTROL in POSCTL), manual control loss and follow-me (FOLLOW_TARGET in AUTO.FOLLOW_TARGET),
through a real pymavlink client on the in-process vehicle, in simulated time — each as PX4 flies it
(flightcore/nav/sticks.py, follow.py, failsafes.py; docs/mavlink.md "Sticks" and "Follow-me")."""

from __future__ import annotations

import math

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from flightmath.geo import ned_to_geodetic
from tests.vehicle_harness import InProcessVehicle

NAN = float("nan")
ACCEPTED = M.MAV_RESULT_ACCEPTED
CENTRE = (0, 0, 500, 0)


def airborne(alt_m: float = 5.0):
    v = InProcessVehicle()
    api = v.client("api")
    api.set_param("MIS_TAKEOFF_ALT", alt_m)
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == ACCEPTED
    v.run_until(lambda: "take-off altitude reached; holding" in v.said, 30, "the take-off")
    return v, api


def sticks(v, api, axes, seconds: float, rate_hz: float = 20.0) -> None:
    """MANUAL_CONTROL (x, y, z, r) streamed at rate_hz for `seconds` of flight."""
    for _ in range(int(round(seconds * rate_hz))):
        api.mav.manual_control_send(v.sysid, *axes, 0)
        v.run(1.0 / rate_hz)


def here(v):
    return v.sim.measured_state()


def heartbeat(api, mode: str):
    return api.expect("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == mode, 3.0)


def streamed_heartbeat(v, api, mode: str):
    """The last HEARTBEAT of a second of centred sticks (waiting without sticks would lose them)."""
    sticks(v, api, CENTRE, 1.1)
    hb = [m for m in api.drain() if m.get_type() == "HEARTBEAT"][-1]
    assert mavutil.mode_string_v10(hb) == mode
    return hb


def test_posctl_sticks_fly_velocity_climb_rate_and_yaw_rate_and_centred_sticks_hold():
    v, api = airborne()
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED  # POSCTL
    hb = heartbeat(api, "POSCTL")
    assert hb.base_mode & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_AUTO_ENABLED
    sticks(v, api, CENTRE, 0.5)
    s0 = here(v)
    sticks(v, api, (1000, 0, 500, 0), 5.0)  # full pitch forward, nose north: up to MPC_VEL_MANUAL (10 m/s)
    s = here(v)
    assert 8.0 < s.vx_nwu_mps <= 10.3 and abs(s.vy_nwu_mps) < 0.3 and abs(s.z_m - s0.z_m) < 0.3
    sticks(v, api, CENTRE, 4.0)  # centred: brake, stop, lock the position where it stopped
    stop = here(v)
    assert math.hypot(stop.vx_nwu_mps, stop.vy_nwu_mps) < 0.1
    sticks(v, api, CENTRE, 2.0)
    held = here(v)
    assert math.hypot(held.x_m - stop.x_m, held.y_m - stop.y_m) < 0.2 and abs(held.z_m - stop.z_m) < 0.1
    sticks(v, api, (0, 500, 1000, 0), 3.0)  # half roll right (east: −y in NWU), full throttle: MPC_Z_VEL_MAX_UP
    s = here(v)
    assert s.vy_nwu_mps < -1.0 and abs(s.vx_nwu_mps) < 0.3 and 2.7 < s.vz_nwu_mps <= 3.1
    sticks(v, api, (0, 0, 0, 0), 2.0)  # throttle down: MPC_Z_VEL_MAX_DN (1.5 m/s)
    assert -1.6 < here(v).vz_nwu_mps < -1.3
    yaw0 = here(v).yaw_rad
    sticks(v, api, (0, 0, 500, 1000), 0.5)  # full yaw right: clockwise (NWU yaw falls) at MPC_MAN_Y_MAX
    s = here(v)
    assert s.r_radps < -0.8 * math.radians(150) and s.yaw_rad < yaw0 - 0.5
    assert v.record.mode.name == "POSCTL" and not any("failsafe" in t for t in v.said)


def test_manual_control_loss_fires_nav_rcl_act_after_com_rc_loss_t_once_sticks_were_heard():
    v, api = airborne()
    v.run(2.0)  # no sticks ever: no manual control loss
    assert not any("manual control" in t for t in v.said)
    api.set_param("COM_RC_LOSS_T", 1.0)
    api.set_param("NAV_RCL_ACT", 3, int32=True)  # land
    api.set_param("COM_RCL_EXCEPT", 2, int32=True)  # auto modes (AUTO.LOITER among them) excepted
    sticks(v, api, CENTRE, 0.5)
    v.run(3.0)  # lost in AUTO.LOITER, excepted: nothing
    assert v.record.mode.name == "AUTO_LOITER" and not any("manual control lost" in t for t in v.said)
    api.set_param("COM_RCL_EXCEPT", 0, int32=True)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED  # POSCTL: not excepted
    text = api.text(lambda t: t.startswith("manual control lost"), 1.0)  # the loss is long past: at once
    assert text == "manual control lost: failsafe, landing"
    sticks(v, api, CENTRE, 0.5)  # heard again: regained (and may fire again)
    api.text(lambda t: t == "manual control regained", 1.0)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED
    sticks(v, api, CENTRE, 0.2)
    api.mav.manual_control_send(v.sysid, *CENTRE, 0)
    last_us = v.t_us  # the last MANUAL_CONTROL
    api.text(lambda t: t == "manual control lost: failsafe, landing", 3.0)
    assert 1.0 <= (v.t_us - last_us) * 1e-6 <= 1.03  # COM_RC_LOSS_T of simulated time (the commander: 50 Hz)
    heartbeat(api, "LAND")


def test_follow_target_follows_a_moving_target_at_the_set_distance_angle_and_height_then_holds_when_lost():
    v, api = airborne()
    api.set_param("FLW_TGT_DST", 5.0)
    api.set_param("FLW_TGT_FA", 90.0)  # to the target's right: east of a target going north
    api.set_param("FLW_TGT_HT", 10.0)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 8).result == ACCEPTED  # AUTO.FOLLOW_TARGET
    hb = heartbeat(api, "FOLLOWME")
    assert hb.base_mode & M.MAV_MODE_FLAG_AUTO_ENABLED
    t = 0.0
    for _ in range(140):  # 14 s, the target 10 m north-east of home going north at 2 m/s, fixes at 10 Hz
        north, east = 10.0 + 2.0 * t, 10.0
        lat, lon, alt = ned_to_geodetic(v.home, north, east, 0.0)
        api.mav.follow_target_send(int(t * 1000), 1 | 2, int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
                                   [2.0, 0.0, 0.0], [0.0] * 3, [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, 0)
        v.run(0.1)
        t += 0.1
    s = here(v)
    north, east = 10.0 + 2.0 * t, 10.0
    dn, de = s.x_m - north, -s.y_m - east
    assert abs(math.hypot(dn, de) - 5.0) < 0.6 and abs(dn) < 1.0 and de > 4.0  # 5 m to its right
    assert abs(s.z_m - 10.0) < 0.3 and abs(s.vx_nwu_mps - 2.0) < 0.2
    assert abs(math.degrees(s.yaw_rad) - 90.0) < 10.0  # nose at the target: west (NWU yaw +90°)
    assert "follow target: following" in v.said
    api.text(lambda x: x == "follow target: no target (none for 3 s): holding", 3.5)  # no fix for 3 s
    lost = here(v)
    v.run(2.5)  # it brakes (at 2 m/s) and stops
    stop = here(v)
    assert math.hypot(stop.x_m - lost.x_m, stop.y_m - lost.y_m) < 3.0
    v.run(1.5)
    s = here(v)
    assert math.hypot(s.x_m - stop.x_m, s.y_m - stop.y_m) < 0.2 and math.hypot(s.vx_nwu_mps, s.vy_nwu_mps) < 0.1
    assert v.record.mode.name == "AUTO_FOLLOW_TARGET"


def test_bad_sticks_and_targets_are_refused_said_and_change_nothing():
    v, api = airborne()
    api.set_param("COM_RC_LOSS_T", 5.0)  # refused sticks are no sticks: keep the loss failsafe out of this test
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == ACCEPTED
    sticks(v, api, CENTRE, 1.0)
    before = here(v)
    sticks(v, api, (1500, 0, 500, 0), 0.3)  # x out of range: refused, said (once a second), the last sticks flown
    api.text(lambda t: t == "rejected: manual control x = 1500 is outside [-1000, 1000]", 0.5)
    v.run(1.0)
    sticks(v, api, (0, 0, -10, 0), 0.3)  # throttle below 0
    api.text(lambda t: t == "rejected: manual control z = -10 is outside [0, 1000]", 0.5)
    sticks(v, api, (32767, 32767, 32767, 32767), 0.5)  # INT16_MAX: "axis not used", flown centred (PX4)
    api.mav.manual_control_send(v.sysid + 1, 1000, 0, 500, 0, 0)  # for another vehicle: not ours
    v.run(0.05)
    s = here(v)
    assert math.hypot(s.x_m - before.x_m, s.y_m - before.y_m) < 0.2 and abs(s.z_m - before.z_m) < 0.1
    api.set_param("COM_RC_IN_MODE", 4, int32=True)  # stick input off
    v.run(1.0)
    api.mav.manual_control_send(v.sysid, 1000, 0, 500, 0, 0)
    api.text(lambda t: t == "rejected: manual control ignored: COM_RC_IN_MODE is 4 (stick input off)", 0.5)
    api.set_param("COM_RC_IN_MODE", 3, int32=True)
    s = here(v)
    assert math.hypot(s.x_m - before.x_m, s.y_m - before.y_m) < 0.2 and abs(s.z_m - before.z_m) < 0.1
    lat, lon, alt = ned_to_geodetic(v.home, 5.0, 0.0, 0.0)
    for bad, why in (((91 * 10**7, int(lon * 1e7), alt, 1), "latitude 91 deg is outside [-90, 90]"),
                     ((int(lat * 1e7), int(lon * 1e7), NAN, 1), "follow target altitude nan m is not a finite"),
                     ((int(lat * 1e7), int(lon * 1e7), alt, 0), "without a position"),
                     ((int(lat * 1e7), int(lon * 1e7), alt, 3), "velocity (nan, 0.0, 0.0) m/s is not finite")):
        la, lo, al, caps = bad
        v.run(1.0)  # the refusals of a kind are said at most once a second
        api.mav.follow_target_send(0, caps, la, lo, al, [NAN, 0.0, 0.0], [0.0] * 3, [1.0, 0, 0, 0], [0.0] * 3,
                                   [0.0] * 3, 0)
        api.text(lambda t, why=why: t.startswith("rejected: follow target") and why in t, 0.5)
    assert v.commander.target.fix is None  # no fix taken
    v2 = InProcessVehicle()
    gcs = v2.client("api")
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 8).result == M.MAV_RESULT_DENIED  # on the ground
    gcs.text(lambda t: t == "mode AUTO.FOLLOW_TARGET refused: not flying (take off first)", 1.0)


def test_altctl_and_stabilized_fly_the_sticks_as_attitude_targets():
    v, api = airborne(3.0)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 2, 0).result == M.MAV_RESULT_DENIED  # no sticks yet (PX4 too)
    api.text(lambda t: t == "mode ALTCTL refused: no manual control input (MANUAL_CONTROL)", 1.0)
    sticks(v, api, CENTRE, 0.5)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 2, 0).result == ACCEPTED
    assert streamed_heartbeat(v, api, "ALTCTL").base_mode & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    z0 = here(v).z_m
    sticks(v, api, (1000, 0, 500, 0), 1.5)  # full pitch: MPC_MAN_TILT_MAX (35°) nose down, altitude held
    s = here(v)
    assert abs(math.degrees(s.pitch_rad) - 35.0) < 2.0 and abs(s.roll_rad) < 0.03 and s.vx_nwu_mps > 3.0
    assert abs(s.z_m - z0) < 0.3
    sticks(v, api, CENTRE, 1.5)  # centred: level, the altitude held, no position hold (it drifts on)
    s = here(v)
    assert abs(s.pitch_rad) < 0.03 and abs(s.roll_rad) < 0.03 and abs(s.z_m - z0) < 0.3 and s.vx_nwu_mps > 3.0
    sticks(v, api, (0, 0, 1000, 0), 2.0)  # full throttle: MPC_Z_VEL_MAX_UP
    assert 2.7 < here(v).vz_nwu_mps <= 3.1
    sticks(v, api, CENTRE, 1.0)
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 7, 0).result == ACCEPTED  # STABILIZED
    streamed_heartbeat(v, api, "STABILIZED")
    sticks(v, api, (0, 1000, 500, 0), 1.0)  # full roll right at hover thrust: 35°, and it sinks (thrust as given)
    s = here(v)
    assert abs(math.degrees(s.roll_rad) - 35.0) < 2.0 and s.vy_nwu_mps < -1.0 and s.vz_nwu_mps < -0.3
    sticks(v, api, CENTRE, 1.0)
    vz0 = here(v).vz_nwu_mps
    sticks(v, api, CENTRE, 1.0)  # level at MPC_THR_HOVER: the weight held, the climb rate kept
    assert abs(here(v).vz_nwu_mps - vz0) < 0.3
    sticks(v, api, (0, 0, 1000, 0), 0.5)  # MPC_THR_MAX: twice the weight, +g
    assert here(v).vz_nwu_mps - vz0 > 2.0
    assert api.command(M.MAV_CMD_DO_SET_MODE, 1, 2, 0).result == ACCEPTED
    sticks(v, api, (0, 0, 0, 0), 12.0)  # throttle down in ALTCTL: down at MPC_Z_VEL_MAX_DN to the ground, landed
    assert "landed" in v.said and v.record.mode.name == "ALTCTL"
    v.run(2.5)
    assert "disarmed after landing" in v.said
