"""Several vehicles at once, and services that meet only through a zenoh router.

- `up --vehicles 3`: three missions flown at once, each finished, each on its own sysid, MAVLink ports and
  zenoh keys, all three seen by the one ground station;
- a core and a ground station in separate processes, zenoh clients of a router the test opens: the
  ground station sees the vehicle through it;
- a fleet whose ports are taken, or a router that cannot be reached: a clear message, exit 2, nothing started.
"""

import json
import math
import socket
import subprocess
import sys
import time

import zenoh
from cli_process import START_S
from netutil import free_tcp_port, zenoh_client
from pymavlink.dialects.v20 import common as M
from sim_instances import free_instance, free_instances
from test_mission_protocol import item, upload

from flightmath.geo import Home
from flightproto import telemetry as schema
from flightproto.ports import api_port, sysid
from flightproto.zenoh_session import DEFAULT_ENDPOINT
from groundtools.missionclient import connect

TIMEOUT_S = 120.0


class Client:
    """A pymavlink client that speaks first to one vehicle's API link (past instance 9 every API link sends to
    14549, as PX4's do, so a client of one vehicle among many says hello to its own port)."""

    def __init__(self, instance: int):
        self.instance, self.sysid = instance, sysid(instance)
        self.mav = connect(f"udpout:127.0.0.1:{api_port(instance)}", source_system=250)
        deadline = time.monotonic() + START_S
        while True:
            self.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = self.mav.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.get_srcSystem() == self.sysid:
                break
            assert time.monotonic() < deadline, f"no heartbeat from sysid {self.sysid}"
        self.mav.target_system = self.sysid
        self.recv = lambda t, **kw: self.mav.recv_match(type=t, blocking=True, **kw)


def missions(homes):
    """Three different missions, one per vehicle (north, east in m; altitudes above home)."""
    a, b, c = homes
    return [
        [item(0, M.MAV_CMD_NAV_TAKEOFF, z=2.0, home=a), item(1, M.MAV_CMD_NAV_WAYPOINT, 4.0, 0.0, 2.0, a),
         item(2, M.MAV_CMD_NAV_LAND, 4.0, 0.0, 0.0, a)],
        [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=b), item(1, M.MAV_CMD_NAV_LOITER_TIME, 0.0, 3.0, 3.0, b, p1=1.0),
         item(2, M.MAV_CMD_NAV_LAND, 0.0, 3.0, 0.0, b)],
        [item(0, M.MAV_CMD_NAV_TAKEOFF, z=1.5, home=c), item(1, M.MAV_CMD_NAV_WAYPOINT, -3.0, -2.0, 2.5, c),
         item(2, M.MAV_CMD_NAV_WAYPOINT, -3.0, 2.0, 2.5, c), item(3, M.MAV_CMD_NAV_LAND, -3.0, 2.0, 0.0, c)],
    ]


def test_a_fleet_of_three_flies_three_missions_at_once(spawn, tmp_path):
    first = free_instances(3)
    instances = [first, first + 1, first + 2]
    port = free_tcp_port()
    # Simulated time is all that matters here: the three fly as fast as the machine lets them.
    up = spawn(["up", "--vehicles", 3, "--instance", first, "--speed", 0, "--gcs-port", port,
                "--params", tmp_path / "p.json", "--log-dir", tmp_path / "logs"])
    clients = [Client(i) for i in instances]
    records: dict[int, dict] = {}
    session = zenoh_client()
    sub = session.declare_subscriber("flightstack/*/mission", lambda s: records.__setitem__(
        schema.parse_key(s.key_expr)[0], schema.decode_json(s.payload.to_bytes())))
    homes = []
    for c in clients:
        h = c.recv("HOME_POSITION", timeout=START_S)
        homes.append(Home(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0))
    # Homes are spread apart (5 m eastwards), each vehicle's own.
    east = [(h.lon_deg - homes[0].lon_deg) * math.pi / 180 * 6_378_137 * math.cos(math.radians(h.lat_deg))
            for h in homes]
    assert [round(e) for e in east] == [0, 5, 10]
    plans = missions(homes)
    for c, plan in zip(clients, plans, strict=True):
        # Each lands at 1.5 m/s and disarms 0.5 s after (not PX4's 0.7 m/s and 2 s): the same missions, sooner.
        for name, value in (("MPC_LAND_SPEED", 1.5), ("COM_DISARM_LAND", 0.5)):
            c.mav.mav.param_set_send(c.sysid, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
            echo = c.recv("PARAM_VALUE", condition=f"PARAM_VALUE.param_id == '{name}'", timeout=START_S)
            assert echo is not None and echo.param_value == value, (name, echo)
        assert upload(c.mav, plan) == M.MAV_MISSION_ACCEPTED
        c.mav.arducopter_arm()
    for c in clients:
        c.mav.mav.command_long_send(c.sysid, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    done: dict[int, set] = {c.sysid: set() for c in clients}
    finished = set()
    deadline = time.monotonic() + TIMEOUT_S
    while len(finished) < 3:
        assert time.monotonic() < deadline, (done, finished, up.text()[-3000:])
        for c, plan in zip(clients, plans, strict=True):
            c.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            while (m := c.mav.recv_match(type=["MISSION_ITEM_REACHED", "HEARTBEAT"], blocking=False)) is not None:
                assert m.get_srcSystem() == c.sysid  # each link carries its own vehicle only
                if m.get_type() == "MISSION_ITEM_REACHED":
                    done[c.sysid].add(m.seq)
                elif len(done[c.sysid]) == len(plan) and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
                    finished.add(c.sysid)
        time.sleep(0.05)
    for c, plan in zip(clients, plans, strict=True):
        assert done[c.sysid] == set(range(len(plan)))
        pos = c.recv("LOCAL_POSITION_NED", timeout=5)
        last = plan[-1]
        target = Home(last[9] / 1e7, last[10] / 1e7, 0.0)
        north = (target.lat_deg - homes[clients.index(c)].lat_deg) * math.pi / 180 * 6_378_137
        assert abs(pos.x - north) < 0.5 and pos.z > -0.15  # landed where its own mission ends
    # Each on its own zenoh keys, each mission complete.
    deadline = time.monotonic() + 10
    while not all(records.get(c.sysid, {}).get("state") == 5 for c in clients):
        assert time.monotonic() < deadline, {k: (v["state"], v["total"]) for k, v in records.items()}
        time.sleep(0.2)
    assert {c.sysid: records[c.sysid]["total"] for c in clients} == {c.sysid: len(p) for c, p in
                                                                       zip(clients, plans, strict=True)}
    for c in clients:  # and the one ground station shows every one of them
        up.wait_line(f"gcs: vehicle {c.sysid} seen", timeout=10)
    sub.undeclare()
    session.close()


def test_core_and_ground_station_meet_only_through_a_zenoh_router(spawn, tmp_path):
    port = free_tcp_port()
    router_conf = zenoh.Config()
    router_conf.insert_json5("mode", '"router"')
    router_conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    router_conf.insert_json5("scouting/multicast/enabled", "false")
    router = zenoh.open(router_conf)
    try:
        instance = free_instance()
        vehicle = sysid(instance)
        via = ["--zenoh-mode", "client", "--zenoh-connect", f"tcp/127.0.0.1:{port}"]
        spawn(["sitl", "--instance", instance, "--speed", "1"])
        core = spawn(["core", "--instance", instance, "--hover", "1", "--params", tmp_path / "p.json",
                      "--log-dir", tmp_path / "logs", *via])
        gcs = spawn(["gcs", "--port", free_tcp_port(), "--select", vehicle, *via])
        core.wait_line(f"telemetry on zenoh as flightstack/{vehicle}/… \\(client; ")
        gcs.wait_line(f"gcs: vehicle {vehicle} seen", timeout=TIMEOUT_S)
        # The router carries it: its own subscriber sees the vehicle, and the vehicle listens on nothing.
        seen = []
        sub = router.declare_subscriber(schema.key(vehicle, "state"), lambda s: seen.append(s))
        deadline = time.monotonic() + 10
        while not seen:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        sub.undeclare()
        assert DEFAULT_ENDPOINT not in core.text().split("telemetry on zenoh", 1)[1].splitlines()[0]
    finally:
        router.close()


def run_up(*argv):
    return subprocess.run([sys.executable, "-m", "flightstack.cli", "up", *map(str, argv)], capture_output=True,
                          text=True, timeout=START_S)


def test_a_fleet_on_taken_ports_or_an_unreachable_router_starts_nothing():
    first = free_instances(2)
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", api_port(first + 1)))  # as if another vehicle had instance first + 1
    try:
        r = run_up("--vehicles", 2, "--instance", first, "--no-gcs")
    finally:
        blocker.close()
    assert r.returncode == 2 and f"udp {api_port(first + 1)} (instance {first + 1})" in r.stderr, r.stderr
    assert "pid" not in r.stdout
    dead = free_tcp_port()  # nobody listens there
    r = run_up("--instance", first, "--no-gcs", "--zenoh-connect", f"tcp/127.0.0.1:{dead}")
    assert r.returncode == 2 and f"cannot reach the zenoh endpoint tcp/127.0.0.1:{dead}" in r.stderr, r.stderr
    assert "pid" not in r.stdout
    r = run_up("--vehicles", 0, "--no-gcs")
    assert r.returncode == 2 and "--vehicles" in r.stderr


def test_a_fleet_that_finishes_its_run_exits_0_and_leaves_no_process():
    first = free_instances(2)
    r = subprocess.run([sys.executable, "-m", "flightstack.cli", "up", "--vehicles", "2", "--instance", str(first),
                        "--speed", "0", "--hover", "1", "--duration", "2", "--no-gcs"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "the simulator finished its run" in r.stdout
    assert r.stderr.count("stopped at t = 2.000 s") == 2  # both simulators ran their whole run
