"""SET_POSITION_TARGET_LOCAL_NED in every frame on the in-process vehicle (tests/vehicle_harness.py), with pymavlink:
BODY_NED as PX4 flies it (velocity and acceleration rotated by the attitude, no position), the frames PX4 refuses
flown as the MAVLink spec defines them and said so, acceleration alone, and the refusals."""

import math

import pytest
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.io.mavlink import setpoints

NAN7 = (0, 0, 0, math.nan, math.nan, math.nan, math.nan)
POS, VEL, ACC = 0b000_000_111, 0b000_111_000, 0b111_000_000  # the ignore bits of each vector
YAW, YAW_RATE, FORCE = 1 << 10, 1 << 11, 1 << 9
OFFBOARD = (M.MAV_CMD_DO_SET_MODE, 1, 6, 0)


def send(v, api, frame, mask, pos=(0, 0, 0), vel=(0, 0, 0), acc=(0, 0, 0), yaw=0.0, yaw_rate=0.0):
    api.mav.set_position_target_local_ned_send(0, v.sysid, 1, frame, mask, *pos, *vel, *acc, yaw, yaw_rate)


def stream(v, api, seconds, *args, **kw):
    """A 20 Hz stream of one setpoint."""
    for _ in range(int(seconds * 20)):
        send(v, api, *args, **kw)
        v.run(0.05)


def facing_east(controller="ntsmc"):
    """A vehicle in OFFBOARD, holding 3 m above home with its nose east (yaw 90° NED): it stood facing east (NTSMC's
    yaw reaching speed is capped at ≈ 0.14 rad/s, docs/control.md: a turn there would take 11 s)."""
    v = InProcessVehicle(controller=controller)
    v.sim.state = v.sim.state._replace(yaw_rad=-math.pi / 2)  # NWU
    api = v.client("api")
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, *NAN7).result == M.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.state.z_m > 2.0, what="take-off")
    hold = (M.MAV_FRAME_LOCAL_NED, VEL | ACC | YAW_RATE)
    send(v, api, *hold, pos=(0, 0, -3), yaw=math.pi / 2)
    assert api.command(*OFFBOARD).result == M.MAV_RESULT_ACCEPTED
    stream(v, api, 2.0, *hold, pos=(0, 0, -3), yaw=math.pi / 2)
    assert abs(math.remainder(v.state.yaw_rad + math.pi / 2, 2 * math.pi)) < 0.03  # NWU yaw −90°
    return v, api


def nwu_velocity(v):
    m = v.sim.measured_state()
    return m.vx_nwu_mps, m.vy_nwu_mps, m.vz_nwu_mps


@pytest.mark.parametrize("controller", ["ntsmc", "px4pid"])
def test_body_ned_velocity_forward_with_the_nose_east_flies_east(controller):
    v, api = facing_east(controller)
    # MAVSDK's offboard.set_velocity_body: BODY_NED, velocity and yaw rate.
    stream(v, api, 2.5, M.MAV_FRAME_BODY_NED, POS | ACC | YAW, vel=(1.5, 0, 0))
    vx, vy, vz = nwu_velocity(v)
    assert vy == pytest.approx(-1.5, abs=0.2) and abs(vx) < 0.2 and abs(vz) < 0.2  # east is −y in NWU
    assert abs(math.remainder(v.state.yaw_rad + math.pi / 2, 2 * math.pi)) < 0.05  # yaw rate 0: still east


def test_offset_frames_are_relative_to_where_the_vehicle_is_and_said_not_px4():
    v, api = facing_east()
    texts = []
    v.face.on_text = lambda t_us, text, severity: texts.append((text, severity))
    sp = lambda: v.commander.offboard_setpoint  # noqa: E731
    here = v.record.measured
    # LOCAL_OFFSET_NED: 2 m north, 1 m east, 1 m up of the vehicle, in NED axes.
    send(v, api, M.MAV_FRAME_LOCAL_OFFSET_NED, VEL | ACC | YAW_RATE, pos=(2, 1, -1), yaw=math.pi / 2)
    notice = api.text(lambda t: "LOCAL_OFFSET_NED" in t, timeout_s=0.2)
    assert notice == "offboard frame LOCAL_OFFSET_NED: flown as the MAVLink spec defines it (PX4 refuses it)"
    assert sp().position == pytest.approx((here.x_m + 2, here.y_m - 1, here.z_m + 1), abs=0.02)
    v.run(0.9)  # on its way up there (a stream would move the target with the vehicle: it is an offset)
    assert v.state.z_m - here.z_m > 0.3
    # BODY_OFFSET_NED and BODY_FRD: 2 m forward = 2 m east with the nose east; velocity too.
    for frame in (M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD):
        here = v.record.measured
        send(v, api, frame, ACC | YAW_RATE, pos=(2, 0, 0), vel=(1, 0, 0), yaw=math.pi / 2)
        v.run(0.05)
        assert sp().position == pytest.approx((here.x_m, here.y_m - 2, here.z_m), abs=0.1)
        assert sp().velocity == pytest.approx((0, -1, 0), abs=0.1)  # rotated by the whole attitude (tilted)
    # LOCAL_FRD: the forward axis the heading (east), the origin the local one.
    send(v, api, M.MAV_FRAME_LOCAL_FRD, VEL | ACC | YAW_RATE, pos=(2, 1, -3), yaw=math.pi / 2)
    v.run(0.05)
    assert sp().position == pytest.approx((-1, -2, 3), abs=0.1)  # 2 m east, 1 m south, 3 m up
    stream(v, api, 5.0, M.MAV_FRAME_LOCAL_FRD, VEL | ACC | YAW_RATE, pos=(2, 1, -3), yaw=math.pi / 2)
    assert (v.state.x_m, v.state.y_m, v.state.z_m) == pytest.approx((-1, -2, 3), abs=0.2)
    said = [t for t, severity in texts if "flown as the MAVLink spec" in t and severity == M.MAV_SEVERITY_NOTICE]
    assert len(said) == 4, said  # each frame said once, not at the stream's rate


def test_acceleration_alone_is_flown_as_an_acceleration():
    v, api = facing_east()
    vx0 = nwu_velocity(v)[0]
    # MAVSDK's offboard.set_acceleration_ned: LOCAL_NED, acceleration only. 1 m/s² north for 1.5 s.
    stream(v, api, 1.5, M.MAV_FRAME_LOCAL_NED, POS | VEL | YAW | YAW_RATE, acc=(1.0, 0, 0))
    vx, vy, vz = nwu_velocity(v)
    assert vx - vx0 == pytest.approx(1.5, abs=0.35) and abs(vy) < 0.2 and abs(vz) < 0.3


def test_bad_setpoints_in_body_frames_are_refused_said_and_the_last_good_one_flies_on(monkeypatch):
    monkeypatch.setattr(setpoints, "SAY_EVERY_US", 0)  # each said (the once-a-second limit: test_mavlink_face_…)
    v, api = facing_east()
    good = (M.MAV_FRAME_LOCAL_NED, VEL | ACC | YAW_RATE)
    bad = [((M.MAV_FRAME_BODY_NED, POS | ACC | YAW), {"vel": (math.nan, 0, 0)}, "velocity (nan"),
           ((M.MAV_FRAME_BODY_FRD, VEL | ACC | YAW_RATE), {"pos": (1, math.nan, 0)}, "position (nan"),
           ((M.MAV_FRAME_BODY_NED, VEL | ACC | YAW_RATE), {"pos": (1, 0, 0)}, "BODY_NED takes velocity or"),
           ((M.MAV_FRAME_LOCAL_ENU, VEL | ACC | YAW_RATE), {"pos": (1, 0, 0)}, "frame 4 is not supported"),
           ((M.MAV_FRAME_BODY_NED, POS | VEL | YAW | FORCE), {"acc": (1, 0, 0)}, "force setpoints are not")]
    for n, (args, fields, why) in enumerate(bad, start=1):
        before = v.commander.offboard_setpoint
        send(v, api, *args, **fields)
        assert why in api.text(lambda t: t.startswith("rejected: offboard"), timeout_s=0.5)
        assert v.face.setpoints.rejected == n and v.commander.offboard_setpoint is before  # not flown
        stream(v, api, 0.2, *good, pos=(0, 0, -3), yaw=math.pi / 2)  # the good stream goes on
    assert v.commander.status.mode.name == "OFFBOARD"
    assert (v.state.x_m, v.state.y_m, v.state.z_m) == pytest.approx((0, 0, 3), abs=0.1)
