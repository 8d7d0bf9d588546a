"""`--ros2`: what a ROS 2 node on rmw_zenoh would receive. The publisher (flightcore.io.ros2) runs in-process on a
real flight core's tick records and a real zenoh peer; a second zenoh session (multicast off, explicit loopback
endpoint) subscribes to rmw_zenoh's keys as rmw_zenoh_cpp does, decodes every sample back with rosbags, parses its
attachment and finds the node's and the publishers' liveliness tokens."""

import math
import threading
import time

import pytest
from netutil import free_tcp_port
from rosbags.typesys import Stores, get_typestore
from sim_instances import free_instance

from flightcore.control.controllers.presets import GAIN_SETS
from flightcore.io.ros2 import Ros2Publisher
from flightcore.nav.commander import Commander
from flightcore.tick import FlightCore
from flightmath.airframe import Airframe
from flightmath.geo import DEFAULT_HOME, ned_to_geodetic
from flightmath.state import MeasuredState
from flightproto import ros2_keys as keys
from flightproto.zenoh_session import close_session, open_session

# Flying at (1, 2, 3) m NWU, nose west (ψ = 90° in NWU), moving north at 0.5 m/s, rates (0.1, 0.2, 0.3) rad/s.
STATE = MeasuredState(1.0, 2.0, 3.0, 0.5, 0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.1, 0.2, 0.3)


@pytest.fixture
def sessions():
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    pub = open_session(listen=[endpoint], default=False)
    sub = open_session(connect=[endpoint], default=False)
    yield pub, sub
    close_session(sub)
    close_session(pub)


def ticks_of_a_core_in_the_air(n: int):
    """A flight core found flying at STATE takes over in the air: armed, holding, a real wrench."""
    airframe = Airframe()
    core = FlightCore("ntsmc", GAIN_SETS["realistic"], airframe, Commander(airframe=airframe),
                      thrust_reversible=False)
    return core, [core.tick(k * 1000 + 1000, STATE) for k in range(n)]


@pytest.mark.parametrize("distro", ["jazzy", "humble"])
def test_a_ros2_subscriber_on_rmw_zenohs_keys_gets_the_vehicles_messages(sessions, distro):
    pub_session, sub_session = sessions
    got: dict[str, list] = {}
    lock = threading.Lock()

    def on_sample(sample):
        with lock:
            got.setdefault(str(sample.key_expr), []).append(
                (sample.payload.to_bytes(), sample.attachment.to_bytes() if sample.attachment else None))

    subscriber = sub_session.declare_subscriber("0/**", on_sample)
    core, records = ticks_of_a_core_in_the_air(200)
    rec = records[-1]
    assert rec.armed and rec.wrench.thrust_n > 1.0  # the core really flies: the wrench is the controller's
    ros2 = Ros2Publisher(pub_session, distro, 1, DEFAULT_HOME, domain_id=0)
    try:
        expected = {name: keys.topic_key(distro, 0, keys.fully_qualified("/uav1", t.name), t.type)
                    for name, t in keys.TOPICS.items()}
        assert ros2.keys == expected
        deadline = time.monotonic() + 5.0
        t_us = rec.t_us
        while time.monotonic() < deadline:  # until every topic has come (the sessions mesh meanwhile)
            with lock:
                if all(len(got.get(k, ())) >= 2 for k in expected.values()):
                    break
            ros2._next_record = ros2._next_slow = 0.0  # every call publishes (wall-clock rates aside)
            ros2.tick(rec._replace(t_us=t_us), core)
            t_us += 10_000
            time.sleep(0.02)
        with lock:
            missing = [k for k in expected.values() if len(got.get(k, ())) < 2]
            samples = {name: list(got[k]) for name, k in expected.items() if k in got}
        assert not missing, f"nothing (or once only) on {missing}; got {sorted(got)}"

        ts = get_typestore(Stores.ROS2_HUMBLE if distro == "humble" else Stores.ROS2_JAZZY)
        decode = {name: [ts.deserialize_cdr(p, keys.TOPICS[name].type) for p, _ in s] for name, s in samples.items()}

        odom = decode["odom"][-1]
        assert odom.header.frame_id == "uav1/odom" and odom.child_frame_id == "uav1/base_link"
        p = odom.pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx((-2.0, 1.0, 3.0))  # ENU: east −2 (west 2), north 1, up 3
        q = odom.pose.pose.orientation  # nose west: ENU yaw 180°
        assert (abs(q.w), abs(q.z), q.x, q.y) == pytest.approx((0.0, 1.0, 0.0, 0.0), abs=1e-9)
        v, w = odom.twist.twist.linear, odom.twist.twist.angular
        assert (v.x, v.y, v.z) == pytest.approx((0.0, -0.5, 0.0), abs=1e-9)  # north, nose west: to the right
        assert (w.x, w.y, w.z) == pytest.approx((0.1, 0.2, 0.3))

        imu = decode["imu"][-1]
        a = imu.linear_acceleration  # steady: the accelerometer reads gravity's reaction, up
        assert (a.x, a.y, a.z) == pytest.approx((0.0, 0.0, 9.80665), abs=1e-6)
        assert imu.angular_velocity.z == pytest.approx(0.3) and abs(imu.orientation.z) == pytest.approx(1.0)

        wrench = decode["wrench"][-1].wrench
        assert (wrench.force.x, wrench.force.y, wrench.force.z) == pytest.approx((0.0, 0.0, rec.wrench.thrust_n))
        assert (wrench.torque.x, wrench.torque.y, wrench.torque.z) == pytest.approx(tuple(rec.wrench[1:]))

        fix = decode["fix"][-1]
        assert (fix.latitude, fix.longitude, fix.altitude) == pytest.approx(ned_to_geodetic(DEFAULT_HOME, 1, -2, -3))
        battery = decode["battery"][-1]
        assert battery.percentage == pytest.approx(core.commander.battery.remaining)
        assert battery.voltage == pytest.approx(core.commander.battery.voltage_v) and battery.present

        # simulated time: the ticks' own (each call above is 10 ms of it on from the last; the first samples
        # may have gone before the subscription reached the publisher)
        clocks = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in decode["clock"]]
        stamps = [o.header.stamp.sec * 1_000_000_000 + o.header.stamp.nanosec for o in decode["odom"]]
        for ns in (clocks, stamps):
            assert ns == sorted(set(ns)) and all((n - rec.t_us * 1000) % 10_000_000 == 0 for n in ns)
            assert rec.t_us * 1000 <= ns[0] < t_us * 1000

        for name, s in samples.items():  # rmw_zenoh's attachment on every sample
            parsed = [keys.parse_attachment(att) for _, att in s]
            seqs = [seq for seq, _, _ in parsed]
            assert seqs == list(range(1, len(seqs) + 1)), name
            assert all(abs(stamp - time.time_ns()) < 30e9 for _, stamp, _ in parsed)
            gids = {gid for _, _, gid in parsed}
            assert len(gids) == 1 and len(gids.pop()) == keys.GID_SIZE[distro]

        tokens = {str(r.ok.key_expr) for r in sub_session.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok}
        zid = str(pub_session.zid())
        assert f"@ros2_lv/0/{zid}/0/0/NN/%/%uav1/flightcore" in tokens
        for entity_id, (name, t) in enumerate(keys.TOPICS.items(), start=1):
            assert keys.publisher_token(distro, 0, zid, 0, entity_id, "/uav1", "flightcore",
                                        keys.fully_qualified("/uav1", t.name), t.type) in tokens, name
    finally:
        ros2.close()
        subscriber.undeclare()
    assert ros2.errors == 0
    # the node leaves the ROS graph with the publisher (the undeclarations travel as the declarations did)
    deadline = time.monotonic() + 3.0
    while True:
        left = {str(r.ok.key_expr) for r in sub_session.liveliness().get("@ros2_lv/0/**", timeout=1.0) if r.ok}
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert not left


def test_the_loop_side_only_queues_at_its_rates(sessions):
    """A second of simulated time in a few milliseconds of wall clock (a fast simulation): /clock 100 times (100 Hz
    of simulated time), the records once (≤ 50 Hz of wall clock); nothing is encoded or put on the loop's side."""
    core, records = ticks_of_a_core_in_the_air(1000)
    ros2 = Ros2Publisher(sessions[0], "jazzy", 1, DEFAULT_HOME)
    queued = []
    ros2._push = queued.append
    try:
        started = time.perf_counter()
        for rec in records:
            ros2.tick(rec, core)
        wall = time.perf_counter() - started
    finally:
        ros2.close()
    assert wall < 0.2, f"1000 ticks took {wall * 1e3:.1f} ms"  # ≈ 1 µs a tick, unloaded
    assert [item[1] for item in queued if item[0] == "clock"] == [r.t_us for r in records[::10]]
    assert 1 <= len([item for item in queued if item[0] == "records"]) <= 2 + int(wall / 0.02)


def test_up_with_ros2_publishes_odometry_and_sim_time_and_a_bad_distro_is_refused(spawn, tmp_path):
    """The real processes: `up --ros2 jazzy` (which hands it to its core); a ROS-side session on the core's own
    endpoint sees the node, the vehicle on the ground in ENU and /clock advancing with the simulator. `--ros2
    rolling`: exit 2."""
    bad = spawn(["core", "--ros2", "rolling", "--no-mavlink"])
    assert bad.wait(5.0) == 2 and "--ros2 must be one of humble, jazzy" in bad.text()
    n = free_instance()
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    core = spawn(["up", "--no-gcs", "--instance", n, "--speed", "1", "--ros2", "jazzy", "--zenoh-listen", endpoint,
                  "--params", tmp_path / "params.json", "--log-dir", tmp_path / "logs"])
    sysid = n + 1
    ns = keys.vehicle_namespace(sysid)
    odom_key = keys.topic_key("jazzy", 0, f"{ns}/odom", "nav_msgs/msg/Odometry")
    clock_key = keys.topic_key("jazzy", 0, "/clock", "rosgraph_msgs/msg/Clock")
    got: dict[str, list] = {odom_key: [], clock_key: []}
    ros = open_session(connect=[endpoint], default=False)
    try:
        subs = [ros.declare_subscriber(k, lambda s, k=k: got[k].append(s.payload.to_bytes())) for k in got]
        core.wait_line(r"^core: ROS 2 \(jazzy, rmw_zenoh\) as node")
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline and (len(got[odom_key]) < 3 or len(got[clock_key]) < 20):
            time.sleep(0.05)
        ts = get_typestore(Stores.ROS2_JAZZY)
        odoms = [ts.deserialize_cdr(p, "nav_msgs/msg/Odometry") for p in list(got[odom_key])]
        clocks = [ts.deserialize_cdr(p, "rosgraph_msgs/msg/Clock").clock for p in list(got[clock_key])]
        assert len(odoms) >= 3 and len(clocks) >= 20, core.text()
        ns_clock = [c.sec * 1_000_000_000 + c.nanosec for c in clocks]
        assert ns_clock == sorted(ns_clock) and ns_clock[-1] - ns_clock[0] >= 100_000_000  # ≥ 0.1 s of sim time
        assert odoms[-1].pose.pose.position.z == pytest.approx(0.0, abs=0.05)  # on the ground, disarmed
        tokens = {str(r.ok.key_expr) for r in ros.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok}
        assert any(t.endswith(f"/NN/%/%uav{sysid}/flightcore") for t in tokens), tokens
        for sub in subs:
            sub.undeclare()
    finally:
        close_session(ros)
    core.signal(2)
    assert core.wait(3.0) == 0
