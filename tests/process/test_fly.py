"""`flightstack fly`, the mission client and the mission / offboard examples.

The client is first checked against a small fake vehicle over loopback UDP that drops packets both ways;
then `flightstack fly` and the examples fly a real vehicle (`flightstack up`, an instance per test so
concurrent runs never share a port). Missions fly on simulated time (`--speed 0`: the vehicle as fast as
it goes); the offboard example streams its setpoints on the wall clock, so its vehicle runs in real time."""

import json
import math
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from sim_instances import free_instance

from flightproto.ports import api_client_port
from groundtools.missionclient import MissionClient, MissionError, connect, same_items
from groundtools.planfile import MissionItem

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT_S = 30.0
EARTH_RADIUS_M = 6378137.0


# --- the client against a lossy fake vehicle ----------------------------------------------------------------

class FakeVehicle(threading.Thread):
    """The vehicle side of the mission protocol, just enough: it asks for items (re-asking after a silence),
    ACKs, serves downloads, clears and sets the current item; `loss` of packets are dropped each way."""

    def __init__(self, port, loss=0.0, reject=None, legacy=False, seed=1):
        super().__init__(daemon=True)
        self.conn = connect(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        self.loss, self.reject, self.legacy = loss, reject, legacy
        self.rng = random.Random(seed)
        self.items: list = []
        self.current = 0
        self.stop = threading.Event()
        self.requests_sent = 0

    def send(self, fn, *args):
        if self.rng.random() >= self.loss:
            fn(*args)

    def run(self):
        mav = self.conn.mav
        receiving, expect, pending, last_ask = None, 0, [], 0.0
        next_hb = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now > next_hb:
                mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0)  # opens the path
                next_hb = now + 0.2
            if receiving is not None and now - last_ask > 0.2:  # re-ask after a silence
                self.ask(expect)
                last_ask = now
            m = self.conn.recv_match(blocking=True, timeout=0.02)
            if m is None or self.rng.random() < self.loss:
                continue
            t = m.get_type()
            if t == "MISSION_COUNT":
                if self.reject is not None:
                    self.send(mav.mission_ack_send, 255, 0, self.reject, 0)
                    continue
                if receiving is None or m.count != receiving:
                    receiving, expect, pending = m.count, 0, []
                if receiving == 0:
                    self.items, receiving = [], None
                    self.send(mav.mission_ack_send, 255, 0, M.MAV_MISSION_ACCEPTED, 0)
                    continue
                self.ask(expect)
                last_ask = now
            elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and receiving is not None:
                if m.seq != expect:
                    continue
                pending.append(m)
                expect += 1
                if expect == receiving:
                    self.items, receiving = pending, None
                    self.send(mav.mission_ack_send, 255, 0, M.MAV_MISSION_ACCEPTED, 0)
                else:
                    self.ask(expect)
                    last_ask = now
            elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and m.seq == len(self.items) - 1:
                self.send(mav.mission_ack_send, 255, 0, M.MAV_MISSION_ACCEPTED, 0)  # our ACK was lost
            elif t == "MISSION_REQUEST_LIST":
                self.send(mav.mission_count_send, 255, 0, len(self.items), 0)
            elif t == "MISSION_REQUEST_INT" and 0 <= m.seq < len(self.items):
                it = self.items[m.seq]
                x, y = (it.x, it.y) if it.get_type() == "MISSION_ITEM_INT" else (round(it.x * 1e7), round(it.y * 1e7))
                self.send(mav.mission_item_int_send, 255, 0, m.seq, it.frame, it.command, 0, it.autocontinue,
                          it.param1, it.param2, it.param3, it.param4, x, y, it.z, 0)
            elif t == "MISSION_CLEAR_ALL":
                self.items = []
                self.send(mav.mission_ack_send, 255, 0, M.MAV_MISSION_ACCEPTED, 0)
            elif t == "MISSION_SET_CURRENT":
                self.current = m.seq
                self.send(mav.mission_current_send, m.seq, len(self.items), 3, 0)

    def ask(self, seq):
        self.requests_sent += 1
        fn = self.conn.mav.mission_request_send if self.legacy else self.conn.mav.mission_request_int_send
        self.send(fn, 255, 0, seq, 0)


def square(n=12):
    items = [MissionItem(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, param4=math.nan,
                         x=473977419, y=85455938, z=5.0)]
    for i in range(1, n - 1):
        items.append(MissionItem(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, param2=1.0,
                                 param4=math.nan, x=473977419 + 100 * i, y=85455938 - 37 * i, z=5.0 + i / 8))
    items.append(MissionItem(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_FRAME_MISSION))
    return items


@pytest.fixture
def fake(request):
    inst = free_instance()
    port = api_client_port(inst)
    client_conn = connect(f"udpin:127.0.0.1:{port}", source_system=255)
    vehicles = []

    def start(**kw):
        v = FakeVehicle(port, **kw)
        v.start()
        vehicles.append(v)
        assert client_conn.wait_heartbeat(timeout=5) is not None
        return v, MissionClient(client_conn, 1, 1, timeout_s=0.3, retries=8)

    yield start
    for v in vehicles:
        v.stop.set()
        v.join(2)
        v.conn.close()
    client_conn.close()


@pytest.mark.parametrize("loss", [0.0, 0.25])
def test_client_uploads_downloads_clears_over_a_lossy_link(fake, loss):
    vehicle, client = fake(loss=loss, seed=7)
    items = square(12)
    client.upload(items)
    assert same_items([MissionItem(m.command, m.frame, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z,
                                   bool(m.autocontinue)) for m in vehicle.items], items)
    assert same_items(client.download(), items)
    client.set_current(3)
    assert vehicle.current == 3
    client.clear()
    assert vehicle.items == [] and client.download() == []
    if loss:
        assert client.resent > 0  # the loss was real and was recovered from


def test_client_answers_legacy_requests_with_float_items(fake):
    vehicle, client = fake(legacy=True)
    items = square(4)
    client.upload(items)
    assert [m.get_type() for m in vehicle.items] == ["MISSION_ITEM"] * 4
    assert vehicle.items[1].x == pytest.approx(items[1].x / 1e7)
    back = client.download()  # float32 degrees: ~0.1 m lost, which is why MISSION_ITEM_INT exists
    assert [(b.command, b.frame) for b in back] == [(i.command, i.frame) for i in items]
    assert all(abs(b.x - i.x) < 100 and abs(b.y - i.y) < 100 for b, i in zip(back, items, strict=True))


def test_client_raises_with_the_ack_error_name(fake):
    vehicle, client = fake(reject=M.MAV_MISSION_NO_SPACE)
    with pytest.raises(MissionError, match="MAV_MISSION_NO_SPACE"):
        client.upload(square(3))


def test_client_gives_up_on_a_silent_vehicle(fake):
    vehicle, client = fake(loss=1.0)
    t0 = time.monotonic()
    with pytest.raises(MissionError, match="no answer from the vehicle"):
        client.upload(square(3))
    assert time.monotonic() - t0 < 5


# --- against a real vehicle ---------------------------------------------------------------------------------

def offset(lat, lon, north_m, east_m):
    return (lat + math.degrees(north_m / EARTH_RADIUS_M),
            lon + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat)))))


def distance_m(lat1, lon1, lat2, lon2):
    n = math.radians(lat2 - lat1) * EARTH_RADIUS_M
    e = math.radians(lon2 - lon1) * EARTH_RADIUS_M * math.cos(math.radians(lat1))
    return math.hypot(n, e)


class Vehicle:
    """`flightstack up` on a free instance; `listen()` opens the API port (only one client at a time).
    At `speed` 0 the pair takes no CPU of its own (placement none): the clients under test need some too."""

    def __init__(self, spawn, tmp_path, speed=0):
        self.instance = free_instance()
        self.proc = spawn(["up", "--no-gcs", "--speed", speed, "--placement", "none", "--instance", self.instance,
                           "--params", tmp_path / "params.json",
                           "--log-dir", tmp_path / "logs"])
        self.url = f"udpin:127.0.0.1:{api_client_port(self.instance)}"
        with self.listen() as mav:
            home = self.recv(mav, "HOME_POSITION")
            self.home = (home.latitude / 1e7, home.longitude / 1e7, home.altitude / 1000.0)

    def listen(self):
        mav = connect(self.url, source_system=250)
        assert mav.wait_heartbeat(timeout=TIMEOUT_S) is not None, self.proc.text()

        class Closing:
            def __enter__(s):
                return mav

            def __exit__(s, *exc):
                mav.close()

        return Closing()

    def recv(self, mav, types, predicate=lambda m: True, timeout=TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = mav.recv_match(type=types, blocking=True, timeout=0.5)
            if m is not None and predicate(m):
                return m
        raise AssertionError(f"no {types} within {timeout} s:\n{self.proc.text()}")

    def set_param(self, *names_and_values):
        """set_param(name, value, name, value, …) on one connection (each waits for a heartbeat)."""
        with self.listen() as mav:
            for name, value in zip(names_and_values[::2], names_and_values[1::2], strict=True):
                mav.mav.param_set_send(mav.target_system, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
                echo = self.recv(mav, "PARAM_VALUE", lambda m, name=name: m.param_id == name)
                assert echo.param_value == pytest.approx(value), echo

    def on_ground_disarmed_at(self, lat, lon, tolerance_m):
        with self.listen() as mav:
            hb = self.recv(mav, "HEARTBEAT", lambda m: m.get_srcComponent() == 1)
            assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            assert self.recv(mav, "EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
            pos = self.recv(mav, "GLOBAL_POSITION_INT")
            assert pos.relative_alt < 150, pos
            d = distance_m(lat, lon, pos.lat / 1e7, pos.lon / 1e7)
            assert d < tolerance_m, f"landed {d:.2f} m from ({lat}, {lon})"


@pytest.fixture
def vehicle(spawn, tmp_path):
    return Vehicle(spawn, tmp_path)


@pytest.fixture
def real_time_vehicle(spawn, tmp_path):
    return Vehicle(spawn, tmp_path, speed=1)


def plan_doc(items, home):
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
                        "globalPlanAltitudeMode": 1, "plannedHomePosition": list(home),
                        "items": [{"type": "SimpleItem", "autoContinue": True, "command": c, "doJumpId": i + 1,
                                   "frame": 3, "params": p} for i, (c, p) in enumerate(items)]}}


def run_fly(spawn, args, timeout=TIMEOUT_S * 2):
    p = spawn(["fly", *map(str, args)])
    code = p.wait(timeout)
    return code, p


def test_fly_a_plan_takeoff_two_waypoints_land(vehicle, spawn, tmp_path):
    lat, lon, alt = vehicle.home
    w1, w2 = offset(lat, lon, 8, 0), offset(lat, lon, 8, 8)
    plan = tmp_path / "m.plan"
    plan.write_text(json.dumps(plan_doc([
        (M.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, None, lat, lon, 4]),
        (M.MAV_CMD_NAV_WAYPOINT, [0, 1, 0, None, *w1, 4]),
        (M.MAV_CMD_NAV_WAYPOINT, [0, 1, 0, None, *w2, 4]),
        (M.MAV_CMD_NAV_LAND, [0, 0, 0, None, *w2, 0]),
    ], vehicle.home)))
    code, p = run_fly(spawn, [plan, "--instance", vehicle.instance])
    out = p.text()
    assert code == 0, out
    for n, name in ((1, "NAV_TAKEOFF"), (2, "NAV_WAYPOINT"), (3, "NAV_WAYPOINT"), (4, "NAV_LAND")):
        assert f"item {n}/4: {name}" in out, out
    assert "uploaded 4 items" in out and "landed and disarmed" in out, out
    vehicle.on_ground_disarmed_at(*w2, tolerance_m=1.0)


def test_fly_a_bad_file_sends_nothing_and_exits_2(spawn, tmp_path):
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": [{"type": '
                   '"ComplexItem", "complexItemType": "survey"}]}}')
    # A SimpleItem whose doJumpId is a list (once a traceback): the field is named, nothing else is said.
    jump = tmp_path / "plan.json"
    doc = plan_doc([(M.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, None, 47.3977, 8.5456, 4])] * 4, (47.3977, 8.5456, 488.0))
    doc["mission"]["items"][3]["doJumpId"] = []
    jump.write_text(json.dumps(doc))
    inst = free_instance()
    # We hold the port fly would listen on: had it tried to connect, it would say it cannot (exit 1).
    held = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api_client_port(inst)}")
    try:
        code, p = run_fly(spawn, [bad, "--instance", inst])
        assert code == 2 and "mission.items[0] (survey)" in p.text() and "unsupported" in p.text(), p.text()
        code, p = run_fly(spawn, [jump, "--instance", inst])
        assert code == 2 and p.lines["out"] == [], p.text()
        assert p.lines["err"] == [f"flightstack fly: {jump}: mission.items[3].doJumpId: expected an integer, "
                                  "got []"], p.text()
        code, p = run_fly(spawn, [tmp_path / "nope.plan", "--instance", inst])
        assert code == 2 and "cannot read" in p.text(), p.text()
        assert held.recv_match(blocking=True, timeout=0.2) is None
    finally:
        held.close()


def test_fly_reports_a_rejected_upload(spawn, tmp_path):
    f = tmp_path / "m.waypoints"
    f.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\t488\t1\n"
                 "1\t0\t3\t22\t0\t0\t0\t0\t47.3977\t8.5456\t3\t1\n")
    inst = free_instance()
    vehicle = FakeVehicle(api_client_port(inst), reject=M.MAV_MISSION_NO_SPACE)
    vehicle.start()
    try:
        code, p = run_fly(spawn, [f, "--connect", f"udpin:127.0.0.1:{api_client_port(inst)}"])
    finally:
        vehicle.stop.set()
        vehicle.join(2)
        vehicle.conn.close()
    assert code == 1, p.text()
    assert "line 0 (seq 0) is home" in p.text() and "MAV_MISSION_NO_SPACE" in p.text(), p.text()


def test_square_mission_example_reports_every_item(vehicle):
    vehicle.set_param("RTL_RETURN_ALT", 3.0)  # PX4's 30 m climb and descent would take a minute and a half
    script = ROOT / "examples" / "square_mission.py"
    proc = subprocess.run([sys.executable, str(script), "--instance", str(vehicle.instance), "--side", "6",
                           "--altitude", "3"], capture_output=True, text=True, timeout=55)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out + vehicle.proc.text()
    for seq in range(6):
        assert f"reached item {seq}:" in proc.stdout, out
    assert "landed and disarmed; all 6 items reached" in proc.stdout, out
    vehicle.on_ground_disarmed_at(*vehicle.home[:2], tolerance_m=1.5)


def test_offboard_figure_eight_example_flies_and_lands(real_time_vehicle):
    vehicle = real_time_vehicle
    # Real time, so the flight's length is the test's: the eight at 7 s a lap (≈ 2.2 m/s at the crossing), 1.5 m
    # up, a brisker descent and disarm than PX4's defaults (0.7 m/s, 2 s): the same eight, stream, switch to LAND
    # and landing, about 8 s sooner. (The example's feed-forward velocities are per wall-clock second, so the
    # vehicle cannot run faster than real time instead: at 2× it would be fed twice the speed it should fly.)
    vehicle.set_param("MPC_LAND_SPEED", 1.5, "COM_DISARM_LAND", 0.5)
    script = ROOT / "examples" / "offboard_figure_eight.py"
    proc = subprocess.run([sys.executable, str(script), "--instance", str(vehicle.instance), "--laps", "1",
                           "--period", "7", "--size", "2.5", "--altitude", "1.5"],
                          capture_output=True, text=True, timeout=55)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out + vehicle.proc.text()
    assert "OFFBOARD" in proc.stdout and "landed and disarmed" in proc.stdout, out
    worst = float(proc.stdout.split("largest distance from the setpoint ")[1].split(" m")[0])
    assert worst < 1.0, out
    vehicle.on_ground_disarmed_at(*vehicle.home[:2], tolerance_m=1.0)
