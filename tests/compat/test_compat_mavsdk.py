"""Compatibility with the real MAVSDK-Python (the `mavsdk-grpc` package, its classic asyncio API and the
`mavsdk_server` it bundles) against a real vehicle: `flightstack up` on a free instance, faster than real time
as far as MAVSDK's wall-clock pacing allows (tests/compat/compat_vehicle.py), MAVSDK on udpin://0.0.0.0:14540 + I
as against PX4 SITL.

mavsdk-grpc can hang at interpreter exit (an atexit hook kills mavsdk_server), so every scenario runs as a
script in a subprocess of its own session, with a timeout: it prints one JSON line per step it has done,
and the test asserts on them. A failed wait names what it waited for; the vehicle's output is in the message.
"""

import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
from cli_process import Proc
from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle

from flightcore.params.store import BY_NAME, PARAMS

# Runs in the subprocess: scenario name and instance on the command line.
SCRIPT = r'''
import asyncio, json, math, os, socket, sys, time

import mavsdk_grpc as mavsdk
from mavsdk_grpc.mission import MissionItem, MissionPlan
from mavsdk_grpc.offboard import PositionNedYaw
from mavsdk_grpc.telemetry import FlightMode, LandedState

T0 = time.monotonic()


def out(step, **values):
    print(json.dumps({"step": step, "t": round(time.monotonic() - T0, 2), **values}), flush=True)


async def first(stream, predicate, timeout, what):
    """The first value of a telemetry stream that satisfies the predicate, or TimeoutError naming it."""
    last = []

    async def scan():
        async for value in stream:
            last[:] = [value]
            if predicate(value):
                return value

    try:
        return await asyncio.wait_for(scan(), timeout)
    except asyncio.TimeoutError:
        raise TimeoutError(f"{what} not within {timeout} s; last value {last[0] if last else None}") from None


def health_dict(h):
    return {k: getattr(h, k) for k in ("is_gyrometer_calibration_ok", "is_accelerometer_calibration_ok",
                                        "is_magnetometer_calibration_ok", "is_local_position_ok",
                                        "is_global_position_ok", "is_home_position_ok", "is_armable")}


def offset(lat, lon, north_m, east_m):
    return (lat + math.degrees(north_m / 6371000.0),
            lon + math.degrees(east_m / (6371000.0 * math.cos(math.radians(lat)))))


async def connect(instance):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))  # a free gRPC port: concurrent runs must not share mavsdk_server's 50051
    port = s.getsockname()[1]
    s.close()
    drone = mavsdk.System(port=port)
    await drone.connect(system_address=f"udpin://0.0.0.0:{14540 + instance}")
    out("connected")
    await first(drone.core.connection_state(), lambda c: c.is_connected, 10, "connection_state connected")
    h = await first(drone.telemetry.health(), lambda h: all(health_dict(h).values()), 20, "health all ok")
    out("health", health=health_dict(h))
    return drone


async def take_off(drone, alt):
    await drone.action.set_takeoff_altitude(alt)
    out("takeoff_altitude", value=await drone.action.get_takeoff_altitude())
    await drone.action.arm()
    await first(drone.telemetry.armed(), bool, 5, "armed")
    out("armed")
    await drone.action.takeoff()
    await first(drone.telemetry.in_air(), bool, 10, "in_air")
    p = await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > alt - 0.3, 20,
                    f"relative altitude above {alt - 0.3} m")
    out("climbed", relative_alt=p.relative_altitude_m)
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 10, "flight mode HOLD")
    out("holding")


async def flight(drone, instance):
    await drone.param.set_param_float("RTL_RETURN_ALT", 5.0)
    out("rtl_return_alt", value=await drone.param.get_param_float("RTL_RETURN_ALT"))
    await take_off(drone, 3.0)

    target = (2.0, 1.0, -3.5)
    await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
    await drone.offboard.start()
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5, "flight mode OFFBOARD")
    out("offboard_started")
    await drone.offboard.set_position_ned(PositionNedYaw(*target, 90.0))
    def settled(pv):
        p, v = pv.position, pv.velocity
        return (math.dist((p.north_m, p.east_m, p.down_m), target) < 0.2
                and math.hypot(v.north_m_s, v.east_m_s, v.down_m_s) < 0.3)

    pv = await first(drone.telemetry.position_velocity_ned(), settled, 25,
                     f"NED position within 0.2 m of {target}, at rest")
    out("offboard_reached", ned=[pv.position.north_m, pv.position.east_m, pv.position.down_m])
    att = await first(drone.telemetry.attitude_euler(), lambda a: abs(a.yaw_deg - 90.0) < 5.0, 10,
                      "yaw within 5 deg of 90")
    out("attitude", yaw_deg=att.yaw_deg)
    await drone.offboard.stop()
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5, "flight mode HOLD")
    out("offboard_stopped")

    await drone.action.return_to_launch()
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH, 5,
                "flight mode RETURN_TO_LAUNCH")
    out("returning")
    pv = await first(drone.telemetry.position_velocity_ned(),
                     lambda pv: math.hypot(pv.position.north_m, pv.position.east_m) < 0.6, 25,
                     "horizontal distance to home under 0.6 m")
    out("home_reached", ned=[pv.position.north_m, pv.position.east_m, pv.position.down_m])

    await drone.action.land()
    await first(drone.telemetry.landed_state(), lambda s: s in (LandedState.LANDING, LandedState.ON_GROUND), 5,
                "landed state LANDING")
    out("landing")
    await first(drone.telemetry.armed(), lambda a: not a, 30, "disarmed after landing")
    p = await first(drone.telemetry.position(), lambda p: True, 5, "position")
    ls = await first(drone.telemetry.landed_state(), lambda s: True, 5, "landed state")
    out("disarmed", relative_alt=p.relative_altitude_m, landed_state=str(ls))


async def mission(drone, instance):
    home = await first(drone.telemetry.home(), lambda h: True, 5, "home")
    legs = [(4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]
    items = []
    for north, east in legs:
        lat, lon = offset(home.latitude_deg, home.longitude_deg, north, east)
        items.append(MissionItem(lat, lon, 3.0, 2.0, True, float("nan"), float("nan"),
                                 MissionItem.CameraAction.NONE, float("nan"), float("nan"), 0.5, float("nan"),
                                 float("nan"), MissionItem.VehicleAction.NONE))
    await drone.mission.set_return_to_launch_after_mission(False)
    await drone.mission.upload_mission(MissionPlan(items))
    out("uploaded", count=len(items))
    downloaded = await drone.mission.download_mission()
    out("downloaded", count=len(downloaded.mission_items),
        positions=[[i.latitude_deg, i.longitude_deg, i.relative_altitude_m] for i in downloaded.mission_items])
    await drone.action.arm()
    await first(drone.telemetry.armed(), bool, 5, "armed")
    await drone.mission.start_mission()
    out("started")
    seen = []

    def record(progress):
        if not seen or seen[-1] != [progress.current, progress.total]:
            seen.append([progress.current, progress.total])
        return progress.total > 0 and progress.current == progress.total

    await first(drone.mission.mission_progress(), record, 45, "mission_progress current == total")
    out("progress", seen=seen)
    deadline = time.monotonic() + 10
    while not await drone.mission.is_mission_finished():
        if time.monotonic() > deadline:
            raise TimeoutError("is_mission_finished still False 10 s after the last item")
        await asyncio.sleep(0.2)
    p = await first(drone.telemetry.position_velocity_ned(), lambda pv: True, 5, "NED position")
    out("finished", ned=[p.position.north_m, p.position.east_m, p.position.down_m])


async def params(drone, instance):
    everything = await drone.param.get_all_params()
    ints = {p.name: p.value for p in everything.int_params}
    out("all", count=len(everything.int_params) + len(everything.float_params) + len(everything.custom_params),
        NAV_DLL_ACT=ints.get("NAV_DLL_ACT"))
    out("read", MIS_TAKEOFF_ALT=await drone.param.get_param_float("MIS_TAKEOFF_ALT"),
        NAV_DLL_ACT=await drone.param.get_param_int("NAV_DLL_ACT"))
    await drone.param.set_param_float("MIS_TAKEOFF_ALT", 4.0)
    await drone.param.set_param_int("NAV_DLL_ACT", 2)
    out("set", MIS_TAKEOFF_ALT=await drone.param.get_param_float("MIS_TAKEOFF_ALT"),
        NAV_DLL_ACT=await drone.param.get_param_int("NAV_DLL_ACT"))


async def mission_then_params(drone, instance):
    await mission(drone, instance)  # it sets no parameter: params still finds every default
    await params(drone, instance)


async def main(scenario, instance):
    drone = await connect(instance)
    try:
        await globals()[scenario](drone, instance)
    finally:
        drone._stop_mavsdk_server()


scenario, instance = sys.argv[1], int(sys.argv[2])
try:
    asyncio.run(main(scenario, instance))
    out("done")
except BaseException as e:
    out("error", error=f"{type(e).__name__}: {e}")
finally:
    sys.stdout.flush()
    os._exit(0)  # never the atexit hooks: they can hang
'''


def run_scenario(tmp_path, scenario: str, instance: int, vehicle, timeout: float, code: str = "",
                 env: dict | None = None) -> dict:
    """Each step the script reached, by name (values and time since the script started). `code`: the caller's own
    scenarios, put into the script before its main; `env`: more environment for the script."""
    script = tmp_path / f"mavsdk_{scenario}.py"
    script.write_text(SCRIPT.replace("async def main(", code + "\n\nasync def main(", 1) if code else SCRIPT)
    t0 = time.monotonic()
    p = subprocess.Popen([sys.executable, str(script), scenario, str(instance)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True, env={**os.environ, **(env or {})})
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)  # mavsdk_server too: it is in the script's session
        out, err = p.communicate()
        err += f"\n(killed after {timeout:g} s)"
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    steps = {}
    for line in out.splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        steps[record.pop("step")] = record
    report = (f"scenario {scenario} ({time.monotonic() - t0:.1f} s) steps:\n{out}\n--- script stderr (tail):\n"
              f"{err[-3000:]}\n--- vehicle:\n{vehicle.text()[-6000:]}")
    assert "error" not in steps and "done" in steps, report
    steps["_report"] = report
    return steps


def test_mavsdk_connect_health_takeoff_offboard_rtl_land(spawn, tmp_path):
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    s = run_scenario(tmp_path, "flight", inst, vehicle, timeout=75)
    report = s["_report"]
    assert all(s["health"]["health"].values()), report
    assert s["rtl_return_alt"]["value"] == 5.0, report
    assert s["takeoff_altitude"]["value"] == 3.0, report  # MIS_TAKEOFF_ALT, set and read back through MAVSDK
    assert 2.7 < s["climbed"]["relative_alt"] < 3.5, report
    n, e, d = s["offboard_reached"]["ned"]
    assert abs(n - 2.0) < 0.2 and abs(e - 1.0) < 0.2 and abs(d + 3.5) < 0.2, report
    assert abs(s["attitude"]["yaw_deg"] - 90.0) < 5.0, report
    assert math.hypot(*s["home_reached"]["ned"][:2]) < 0.6, report
    assert abs(s["disarmed"]["relative_alt"]) < 0.15, report
    assert s["disarmed"]["landed_state"] == "ON_GROUND", report


@pytest.fixture(scope="module")
def mission_then_params(tmp_path_factory):
    """The mission and the parameter scenarios, one after the other on one vehicle and one MAVSDK (a vehicle and a
    mavsdk_server less to start): the mission writes no parameter, so the parameters are still the defaults the
    parameter test reads first. The vehicle is gone before the first test runs."""
    d = tmp_path_factory.mktemp("mavsdk-mission-params")
    procs = []

    def spawn(args):
        procs.append(Proc([str(a) for a in args], d))
        return procs[-1]

    try:
        inst, vehicle = start_vehicle(spawn, d, CLIENT_PACED_SPEED)
        return run_scenario(d, "mission_then_params", inst, vehicle, timeout=100)
    finally:
        for p in procs:
            p.kill()


def test_mavsdk_mission_upload_start_progress_finished(mission_then_params):
    s = mission_then_params
    report = s["_report"]
    assert s["downloaded"]["count"] == 3, report
    seen = s["progress"]["seen"]
    assert seen[-1] == [3, 3] and [c for c, _ in seen] == sorted(c for c, _ in seen), report
    n, e, d = s["finished"]["ned"]
    assert math.hypot(n - 0.0, e - 4.0) < 1.0 and abs(d + 3.0) < 0.5, report  # at the last waypoint


def test_mavsdk_reads_and_sets_parameters_as_from_a_px4(mission_then_params):
    """MAVSDK's param plugin: the whole list, a float, and an INT32 (bytewise in the float field, as PX4)."""
    s = mission_then_params
    report = s["_report"]
    assert s["all"]["count"] == len(PARAMS), report
    assert s["all"]["NAV_DLL_ACT"] == BY_NAME["NAV_DLL_ACT"].default, report
    assert s["read"]["MIS_TAKEOFF_ALT"] == BY_NAME["MIS_TAKEOFF_ALT"].default, report
    assert s["read"]["NAV_DLL_ACT"] == BY_NAME["NAV_DLL_ACT"].default, report
    assert s["set"] == {"t": s["set"]["t"], "MIS_TAKEOFF_ALT": 4.0, "NAV_DLL_ACT": 2}, report
