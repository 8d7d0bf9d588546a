"""Review of issue 15's sticks on the in-process vehicle: what a pilot's stick stream must not be able to do."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as M
from test_sticks_follow_inprocess import here, sticks
from vehicle_harness import InProcessVehicle

ACCEPTED = M.MAV_RESULT_ACCEPTED


def test_arming_with_the_throttle_up_in_a_stick_mode_is_denied_as_px4_denies_it():
    """STABILIZED armed at full throttle was accepted and the vehicle shot up 20 m in 2 s. PX4's Commander::arm:
    'Arming denied: high throttle' (manual throttle, stick not below -0.8) and 'Arming denied: throttle above
    center' (climb-rate modes, above 0.2) while manual control is not lost."""
    for mode, text, low in ((7, "Arming denied: high throttle", 0), (2, "Arming denied: throttle above center", 500)):
        v = InProcessVehicle()
        api = v.client("api")
        sticks(v, api, (0, 0, 1000, 0), 0.2)
        assert api.command(M.MAV_CMD_DO_SET_MODE, 1, mode, 0).result == ACCEPTED
        api.mav.manual_control_send(v.sysid, 0, 0, 1000, 0, 0)
        assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result != ACCEPTED
        api.text(lambda t, text=text: t == text, 1.0)
        sticks(v, api, (0, 0, 1000, 0), 0.5)
        assert not v.commander.status.armed and here(v).z_m < 0.05
        sticks(v, api, (0, 0, low, 0), 0.2)  # throttle down (STABILIZED) or centred (ALTCTL): armed
        api.mav.manual_control_send(v.sysid, 0, 0, low, 0, 0)
        assert api.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
