"""Wind and the paper's disturbances changed in flight with PARAM_SET (ArduPilot's SIM_WIND_* convention,
flightproto/sim_settings.py), by a real pymavlink client on the in-process vehicle (tests/vehicle_harness.py): the
setting goes over the simulator link's codec (tests/sim_settings_wire.py) to the SimVehicle, which applies it at the
next tick. A wind pushes the hovering vehicle, which leans into it and holds; the wind stops and it comes back; a
NaN wind is refused as every bad parameter is, and nothing reaches the simulator."""

import math

from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightproto.modes import Mode

NAN = math.nan


def test_a_wind_set_while_hovering_pushes_the_vehicle_it_holds_and_recovers_and_a_nan_wind_is_refused():
    v = InProcessVehicle()
    api = v.client("api")
    assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert api.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN).result == M.MAV_RESULT_ACCEPTED
    v.run_until(lambda: v.commander.status.mode is Mode.AUTO_LOITER and not v.commander.status.landed, 20,
                "the take-off")
    v.run(1.0)
    hold = (v.state.x_m, v.state.y_m, v.state.z_m)
    wire = v.sim_settings
    assert wire.core_end.accepted  # the connect's handshake: this simulator speaks link version 2

    # 5 m/s from the south (SIM_WIND_DIR's default 180): from the next tick the vehicle is pushed north.
    assert api.set_param("SIM_WIND_SPD", 5.0).param_value == 5.0
    assert wire.core_end.confirmed["SIM_WIND_SPD"] == 5.0 and v.sim.air.active
    v.run(4.0)
    s = v.state
    north = s.x_m - hold[0]
    assert 0.8 < north < 1.5, north  # pushed downwind, and held there: PD position loop, offset ≈ a / POS_KP_XY
    assert abs(s.y_m - hold[1]) < 0.05 and abs(s.z_m - hold[2]) < 0.05
    tilt = math.degrees(math.acos(math.cos(s.roll_rad) * math.cos(s.pitch_rad)))
    assert abs(tilt - math.degrees(math.atan2(5.0, 9.81))) < 2.0  # leaning into a 5 m/s² push (K_DV/m = 1 /s)

    # A NaN wind: the store's refusal (the old value echoed, the reason said); nothing goes to the simulator.
    frames = wire.frames_to_sim
    assert api.set_param("SIM_WIND_SPD", NAN).param_value == 5.0
    assert "SIM_WIND_SPD: nan is not finite" in api.text(lambda t: "SIM_WIND_SPD" in t)
    assert wire.frames_to_sim == frames and wire.peer.values["SIM_WIND_SPD"] == 5.0

    # The paper's disturbance profile, half strength, in the same wind: flown through, still held.
    assert api.set_param("SIM_DIST_PROF", 1, int32=True).param_value != 0
    assert api.set_param("SIM_DIST_SCALE", 0.5).param_value == 0.5
    assert v.sim.disturbance.channels["tau_x"].amplitude == 0.5
    v.run(1.0)
    assert abs(v.state.z_m - hold[2]) < 0.1

    # Calm again: the vehicle flies back to where it held.
    api.set_param("SIM_DIST_PROF", 0, int32=True)
    assert api.set_param("SIM_WIND_SPD", 0.0).param_value == 0.0
    v.run_until(lambda: math.dist((v.state.x_m, v.state.y_m, v.state.z_m), hold) < 0.1, 8, "the return to the hold")
    assert not v.sim.air.active and v.commander.status.mode is Mode.AUTO_LOITER
    assert any("SIM_WIND_SPD = 0" in line for line in wire.said)
