"""MAVSDK-Python's own failure plugin against a real vehicle (`flightstack up`, started as
tests/compat/test_compat_mavsdk.py starts it), in one flight. MAVSDK reads SYS_FAILURE_EN itself when it finds the
vehicle (failure_impl.cpp: 0 → Result DISABLED without sending anything), so the vehicle starts with it set, as
PX4's CI sets it before its failure tests (the DENIED a client gets while it is 0 is tested with pymavlink,
tests/closed_loop/test_failure_injection_inprocess.py). `failure.inject` sends MAV_CMD_INJECT_FAILURE: a unit PX4's
simulator does not fail is UNSUPPORTED; GPS off in Hold loses the position after the dead reckoning and the vehicle
lands (PX4's Descend, AUTO.LAND to MAVSDK); GPS ok recovers (the landing to the ground and the disarm are timed in
tests/closed_loop/test_failure_injection_inprocess.py, on simulated time)."""

import json

from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from test_compat_mavsdk import run_scenario

SCENARIO = r'''
from mavsdk_grpc.failure import FailureError, FailureType, FailureUnit


async def refused(call):
    try:
        await call
    except FailureError as e:
        return str(e._result.result)
    return "SUCCESS"


async def failure(drone, instance):
    out("enabled", value=await drone.param.get_param_int("SYS_FAILURE_EN"))
    out("unsupported",
        result=await refused(drone.failure.inject(FailureUnit.SENSOR_OPTICAL_FLOW, FailureType.OFF, 0)))
    await take_off(drone, 2.5)
    await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
    out("injected")
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.LAND, 10, "flight mode LAND")
    out("landing")
    await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
    out("recovered")


'''


def run(tmp_path, instance: int, vehicle, timeout: float) -> dict:
    """The scenario in a subprocess of its own session (mavsdk-grpc can hang at exit): each step it reached."""
    return run_scenario(tmp_path, "failure", instance, vehicle, timeout, SCENARIO)


def test_mavsdk_failure_inject_unsupported_gps_off_lands_ok(spawn, tmp_path):
    (tmp_path / "params.json").write_text(json.dumps({"format": "flightstack-params-1",
                                                      "values": {"SYS_FAILURE_EN": 1}}))
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    s = run(tmp_path, inst, vehicle, timeout=60)
    report = s["_report"]
    assert s["enabled"]["value"] == 1, report
    assert s["unsupported"]["result"] == "UNSUPPORTED", report
    vehicle.wait_line("core: CMD_INJECT_FAILURE, GPS ok", timeout=5.0)  # said after the ACK, at the next tick
    text = vehicle.text()
    assert "CMD_INJECT_FAILURE, GPS off" in text and "no local position: failsafe, landing" in text, report
    # the timeline on the wall clock at CLIENT_PACED_SPEED: ≥ the 5 s of dead reckoning, / the speed
    assert s["landing"]["t"] - s["injected"]["t"] > 5.0 / CLIENT_PACED_SPEED * 0.8, report
