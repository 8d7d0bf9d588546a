"""The vehicle's MAVLink face in the real processes, a few smoke tests per link over loopback UDP with real pymavlink
clients, at `--speed 0` (what they check runs on simulated time). What the face does is tested against an
in-process vehicle in tests/closed_loop/test_mavlink_face_inprocess.py; here: PX4's ports and links, a real mavutil
client, the .tlog, the parameter file across a clean stop and a kill -9, and the failsafes of a core without MAVLink."""

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from sim_instances import free_instance, wait_for

from flightcore.params.store import PARAMS
from flightproto.ports import mavlink_links

TIMEOUT_S = 30.0


class Vehicle:
    """`flightstack up --no-gcs` on a free instance, and a pymavlink client listening on its API link's port."""

    def __init__(self, spawn, tmp_path, instance=None, params=None, speed=0):
        self.instance = free_instance() if instance is None else instance
        self.params = params or tmp_path / "params.json"
        self.log_dir = tmp_path / "logs"
        self.proc = spawn(["up", "--no-gcs", "--speed", speed, "--instance", self.instance, "--params", self.params,
                           "--log-dir", self.log_dir])
        self.gcs, self.api, self.onboard = mavlink_links(self.instance)
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.api.remote}", source_system=250)
        hb = self.mav.wait_heartbeat(timeout=TIMEOUT_S)
        assert hb is not None, self.proc.text()
        self.heartbeat = hb

    def recv(self, types, predicate=lambda m: True, timeout=TIMEOUT_S, mav=None):
        mav = mav or self.mav
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = mav.recv_match(type=types, blocking=True, timeout=0.5)
            if m is not None and predicate(m):
                return m
        raise AssertionError(f"no {types} within {timeout} s:\n{self.proc.text()}")

    def text(self, predicate, timeout=TIMEOUT_S) -> str:
        """The next STATUSTEXT, its MAVLink 2 chunks joined (as a GCS shows it), that satisfies `predicate`."""
        from flightproto.statustext import Joiner

        joiner, deadline = Joiner(), time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.mav.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
            whole = None if m is None else joiner.add(m.id, m.text)
            if whole is not None and predicate(whole):
                return whole
        raise AssertionError(f"no such STATUSTEXT within {timeout} s:\n{self.proc.text()}")

    def command(self, cmd, *params, mav=None):
        mav = mav or self.mav
        p = list(params) + [0.0] * (7 - len(params))
        mav.mav.command_long_send(1 + self.instance, 1, cmd, 0, *p)
        return self.recv("COMMAND_ACK", lambda m: m.command == cmd, mav=mav)

    def param(self, name: str) -> float:
        self.mav.mav.param_request_read_send(1 + self.instance, 1, name.encode(), -1)
        return self.recv("PARAM_VALUE", lambda m: m.param_id == name).param_value

    def close(self) -> None:
        self.mav.close()

    def stop(self, sig=signal.SIGINT) -> int:
        self.proc.signal(sig)
        code = self.proc.wait(TIMEOUT_S)
        self.mav.close()
        return code


@pytest.fixture
def up_vehicle(spawn, tmp_path):
    v = Vehicle(spawn, tmp_path)
    yield v
    v.close()


def test_api_link_a_mavutil_client_flies_take_off_land_and_disarm(up_vehicle):
    vehicle = up_vehicle
    mav, hb = vehicle.mav, vehicle.heartbeat
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
    assert mav.target_system == 1 + vehicle.instance and not mav.motors_armed()
    assert {"POSCTL", "LOITER", "MISSION", "RTL", "LAND", "OFFBOARD", "TAKEOFF"} <= set(mav.mode_mapping())
    assert mav.flightmode == "LOITER"
    assert vehicle.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == \
        M.MAV_RESULT_ACCEPTED
    mav.arducopter_arm()
    mav.motors_armed_wait()
    ack = vehicle.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    vehicle.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 2300)  # MIS_TAKEOFF_ALT 2.5 m
    vehicle.recv("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == "LOITER")
    mav.set_mode("LAND")  # mavutil's own PX4 mode mapping
    vehicle.recv("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_LANDING)
    vehicle.recv("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert vehicle.recv("GLOBAL_POSITION_INT").relative_alt < 100


def test_gcs_and_onboard_links_answer_their_speaker_and_the_gcs_link_is_logged(spawn, tmp_path):
    v = Vehicle(spawn, tmp_path)
    # PX4's GCS link sends to 14550 until someone speaks: a client that speaks first is answered wherever it is.
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{v.gcs.local}", source_system=251)
    onboard = mavutil.mavlink_connection(f"udpout:127.0.0.1:{v.onboard.local}", source_system=252)
    for link in (gcs, onboard):
        link.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    v.recv("ATTITUDE", mav=gcs)
    assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, mav=gcs).result == M.MAV_RESULT_ACCEPTED
    v.recv("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, mav=onboard)
    assert v.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mav=onboard).result == \
        M.MAV_RESULT_ACCEPTED
    kinds, beats = set(), 0
    deadline = time.monotonic() + TIMEOUT_S
    while beats < 3:  # 2 s of simulated time: the onboard link carries answers and heartbeats, no streams
        assert time.monotonic() < deadline, v.proc.text()
        m = onboard.recv_match(blocking=True, timeout=0.5)
        if m is not None:
            kinds.add(m.get_type())
            beats += m.get_type() == "HEARTBEAT"
    assert not kinds & {"ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS"}, kinds
    assert v.stop() == 0
    gcs.close()
    onboard.close()
    (tlog,) = list(v.log_dir.glob("*.tlog"))
    log = mavutil.mavlink_connection(str(tlog))  # the reader mavlogdump uses
    kinds, armed, texts, stamps = set(), False, [], []
    while (m := log.recv_match()) is not None:
        kinds.add(m.get_type())
        stamps.append(m._timestamp)
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 + v.instance \
                and m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            armed = True
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
    assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS", "COMMAND_LONG", "COMMAND_ACK"} <= kinds
    assert armed and "armed" in texts
    assert stamps == sorted(stamps) and abs(stamps[-1] - time.time()) < 120  # wall-clock stamps, in order


def test_parameters_persist_across_a_clean_stop_and_a_kill_9(spawn, tmp_path):
    v = Vehicle(spawn, tmp_path)
    v.mav.mav.param_request_list_send(v.mav.target_system, 1)
    seen = set()
    while len(seen) < len(PARAMS):
        seen.add(v.recv("PARAM_VALUE", lambda m: m.param_count == len(PARAMS)).param_index)
    v.mav.mav.param_set_send(v.mav.target_system, 1, b"MIS_TAKEOFF_ALT", 4.0, M.MAV_PARAM_TYPE_REAL32)
    assert v.recv("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == pytest.approx(4.0)
    assert v.stop() == 0  # a clean stop writes what is unsaved
    v = Vehicle(spawn, tmp_path, params=v.params)
    assert v.param("MIS_TAKEOFF_ALT") == pytest.approx(4.0)
    v.mav.mav.param_set_send(v.mav.target_system, 1, b"MIS_TAKEOFF_ALT", 6.0, M.MAV_PARAM_TYPE_REAL32)
    v.recv("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")

    def saved() -> bool:  # the saver's thread writes it on its own, soon
        try:
            return json.loads(Path(v.params).read_text())["values"].get("MIS_TAKEOFF_ALT") == 6.0
        except (OSError, ValueError):
            return False

    wait_for(saved, 10.0, "the parameter file to hold MIS_TAKEOFF_ALT 6", poll_s=0.05)
    v.proc.kill()  # kill -9 of the whole process group: nothing is flushed on the way out
    v.mav.close()
    v = Vehicle(spawn, tmp_path, params=v.params)
    assert v.param("MIS_TAKEOFF_ALT") == pytest.approx(6.0)
    v.mav.close()


def test_a_core_without_mavlink_still_flies_its_failsafes(spawn, tmp_path):
    instance = free_instance()
    params = tmp_path / "params.json"
    params.write_text(json.dumps({"format": "flightstack-params-1", "values": {"SIM_BAT_DRAIN": 15.0}}))
    spawn(["sitl", "--instance", instance, "--speed", 0])
    core = spawn(["core", "--instance", instance, "--no-mavlink", "--no-telemetry", "--hover", 2.0,
                  "--params", params, "--log-dir", tmp_path / "logs"])
    low = core.wait_line(r"core: battery low \(\d+ %\): returning")
    assert int(low.split("(")[1].split(" ")[0]) <= 15
    core.wait_line(r"core: landed")
    core.wait_line(r"core: disarmed after landing")
    assert "MAVLink on udp" not in core.text()


def test_the_take_off_and_land_example_flies(vehicle):
    """Under the users' plugin's own `vehicle` fixture (flightstack.testing), as a user's CI would run it."""
    vehicle.close()  # the example opens its own connection on the same port
    script = Path(__file__).resolve().parents[2] / "examples" / "takeoff_and_land.py"
    proc = subprocess.run([sys.executable, str(script), "--instance", str(vehicle.instance), "--altitude", "2"],
                          capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "MAV_RESULT_ACCEPTED" in proc.stdout and "landed and disarmed" in proc.stdout, proc.stdout
