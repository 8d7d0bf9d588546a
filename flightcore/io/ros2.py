"""ROS 2 messages over zenoh, as rmw_zenoh puts them (`flightstack core --ros2 humble|jazzy`, docs/ros2.md).

Standard messages (nav_msgs/Odometry, sensor_msgs/Imu, NavSatFix, BatteryState, geometry_msgs/WrenchStamped
and /clock), CDR-encoded by rosbags, on rmw_zenoh's key expressions with its attachment and liveliness tokens
(flightproto.ros2_keys), so that ROS 2 nodes running rmw_zenoh_cpp see a node `flightcore` publishing them.

Off the tick as the JSON telemetry is (flightcore.io.telemetry): the loop's `tick` only hands the immutable
TickRecord to a bounded queue — the records at most every RECORD_PERIOD_S of wall clock, /clock every
CLOCK_PERIOD_US of simulated time — and a thread of its own encodes and puts them. Stamps are simulated time
(lockstep), so ROS nodes run with use_sim_time on /clock.

Frames (REP 103/105): world ENU, body FLU. Ours are world NWU, body FLU: ENU is NWU turned by +90° about z
(x_enu = −y_nwu, y_enu = x_nwu, z the same; the axes themselves turned by −90°), and the body frame is FLU on
both sides, so q_enu = q_z(+90°) ⊗ q_nwu and body-frame quantities (rates, the body twist, the wrench) pass
unchanged.
"""

from __future__ import annotations

import math
import os
import time

from flightcore.io.outbox import QueuedPublisher
from flightmath.frames import euler_to_matrix, euler_to_quat, nwu_to_ned, quat_multiply, rotate_transposed
from flightmath.geo import Home, ned_to_geodetic
from flightproto import ros2_keys as keys

RECORD_PERIOD_S = 0.02  # odometry, imu, wrench at most 50 Hz (wall clock), as the JSON records
SLOW_PERIOD_S = 0.2  # battery and the fix at 5 Hz (wall clock)
CLOCK_PERIOD_US = 10_000  # /clock at 100 Hz of simulated time
QUEUE_MAX = 256
GRAVITY_MPS2 = 9.80665
_Q_NWU_TO_ENU = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # +90° about z


def nwu_to_enu(v) -> tuple[float, float, float]:
    return (-v[1], v[0], v[2])


def quat_nwu_to_enu(q) -> tuple[float, float, float, float]:
    """An FLU body's attitude (w, x, y, z; body→world) in NWU → the same body's in ENU."""
    return quat_multiply(_Q_NWU_TO_ENU, q)


def typestore(distro: str):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if distro == "humble" else Stores.ROS2_JAZZY)


class Ros2Publisher(QueuedPublisher):
    def __init__(self, session, distro: str, sysid: int, origin: Home, domain_id: int | None = None,
                 namespace: str | None = None, queue_max: int = QUEUE_MAX):
        """`session`: an open zenoh session, shared (not closed here). `origin`: the local frame's geodetic
        origin (the fix). `domain_id`: $ROS_DOMAIN_ID, else 0."""
        err = keys.distro_error(distro)
        if err:
            raise ValueError(err)
        if domain_id is None:
            domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        self.session, self.distro, self.sysid, self.origin, self.domain_id = session, distro, sysid, origin, domain_id
        self.namespace = namespace or keys.vehicle_namespace(sysid)
        self.frame_prefix = self.namespace.strip("/").replace("/", "_")
        self.ts = typestore(distro)
        self._t = self.ts.types
        import numpy as np

        self._np = np
        self.published = 0
        self.session_id = str(session.zid())
        lv = session.liveliness()
        self._tokens = [lv.declare_token(keys.node_token(domain_id, self.session_id, 0, self.namespace,
                                                         keys.NODE_NAME))]
        self.keys: dict[str, str] = {}
        self._pubs: dict[str, object] = {}
        self._gids: dict[str, bytes] = {}
        self._seq: dict[str, int] = {}
        for entity_id, (name, topic) in enumerate(keys.TOPICS.items(), start=1):
            fq = keys.fully_qualified(self.namespace, topic.name)
            self.keys[name] = key = keys.topic_key(distro, domain_id, fq, topic.type)
            token = keys.publisher_token(distro, domain_id, self.session_id, 0, entity_id, self.namespace,
                                         keys.NODE_NAME, fq, topic.type)
            self._gids[name], self._seq[name] = keys.make_gid(distro, token), 0
            self._pubs[name] = session.declare_publisher(key)
            self._tokens.append(lv.declare_token(token))
        self._next_record = self._next_slow = time.perf_counter()
        self._next_clock_us = -1
        self._last_t_us = -1
        self._prev_vel: tuple | None = None  # (t_us, v_nwu) of the last odometry: the acceleration
        self._start_outbox("ros2", queue_max)

    # --- the loop's side (between ticks; cheap) --------------------------------------------------------

    def tick(self, rec, core) -> None:
        t_us = rec.t_us
        if t_us < self._last_t_us:  # the clock restarted (a new simulator)
            self._next_clock_us, self._prev_vel = -1, None
        self._last_t_us = t_us
        if t_us >= self._next_clock_us:
            self._next_clock_us = t_us + CLOCK_PERIOD_US
            self._push(("clock", t_us))
        now = time.perf_counter()
        if now < self._next_record:
            return
        self._next_record = now + RECORD_PERIOD_S
        battery = None
        if now >= self._next_slow:
            self._next_slow = now + SLOW_PERIOD_S
            b = core.commander.battery
            battery = (b.voltage_v, b.current_a, b.remaining, b.cells, b.capacity_mah)
        self._push(("records", rec, battery))

    def event(self, t_us: int, text: str, severity: int = 6) -> None:  # no ROS topic for events (yet)
        pass

    def close(self) -> None:
        """Stop the thread, undeclare the publishers and the liveliness tokens (ROS sees the node leave). The
        session stays open: it is the telemetry's."""
        self._stop_outbox()
        for entity in [*self._tokens, *self._pubs.values()]:  # the tokens first: ROS sees the node leave
            try:
                entity.undeclare()
            except Exception:  # a session whose peers are gone must not stop the shutdown
                pass

    # --- the thread -----------------------------------------------------------------------------------

    def _publish(self, item) -> None:
        if item[0] == "clock":
            self._put("clock", self.clock(item[1]))
            return
        rec, battery = item[1], item[2]
        self._put("odom", self.odometry(rec))
        self._put("imu", self.imu(rec))
        self._put("wrench", self.wrench(rec))
        if battery is not None:
            self._put("battery", self.battery(rec.t_us, *battery))
            self._put("fix", self.fix(rec))

    def _put(self, name: str, msg) -> None:
        payload = self.ts.serialize_cdr(msg, keys.TOPICS[name].type)
        self._seq[name] += 1
        att = keys.attachment(self._seq[name], time.time_ns(), self._gids[name])
        self._pubs[name].put(bytes(payload), attachment=att)
        self.published += 1

    # --- the messages (rosbags' classes) ---------------------------------------------------------------

    def _header(self, t_us: int, frame: str):
        T = self._t
        sec, nsec = keys.split_stamp(t_us)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                        frame_id=frame)

    def frame(self, name: str) -> str:
        return f"{self.frame_prefix}/{name}"

    def clock(self, t_us: int):
        T = self._t
        sec, nsec = keys.split_stamp(t_us)
        return T["rosgraph_msgs/msg/Clock"](clock=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec))

    def _attitude(self, m):
        q = quat_nwu_to_enu(euler_to_quat(m.roll_rad, m.pitch_rad, m.yaw_rad))
        return self._t["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0])

    def odometry(self, rec):
        """Pose in ENU (`<ns>/odom`), twist in the body FLU frame (`<ns>/base_link`), as nav_msgs/Odometry says."""
        T, np, m = self._t, self._np, rec.measured
        v3 = T["geometry_msgs/msg/Vector3"]
        R = euler_to_matrix(m.roll_rad, m.pitch_rad, m.yaw_rad)
        v_body = rotate_transposed(R, (m.vx_nwu_mps, m.vy_nwu_mps, m.vz_nwu_mps))
        pos = nwu_to_enu((m.x_m, m.y_m, m.z_m))
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=pos[0], y=pos[1], z=pos[2]),
                                           orientation=self._attitude(m))
        twist = T["geometry_msgs/msg/Twist"](linear=v3(x=v_body[0], y=v_body[1], z=v_body[2]),
                                             angular=v3(x=m.p_radps, y=m.q_radps, z=m.r_radps))
        zero36 = np.zeros(36, dtype=np.float64)
        return T["nav_msgs/msg/Odometry"](
            header=self._header(rec.t_us, self.frame("odom")), child_frame_id=self.frame("base_link"),
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zero36),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zero36.copy()))

    def imu(self, rec):
        """Orientation (ENU), rates and specific force in FLU. The specific force is an ideal accelerometer's:
        the world acceleration (the velocity's change since the last sample, simulated time) less gravity,
        in the body frame; +9.81 m/s² up at rest."""
        T, np, m = self._t, self._np, rec.measured
        v = (m.vx_nwu_mps, m.vy_nwu_mps, m.vz_nwu_mps)
        a = (0.0, 0.0, 0.0)
        prev = self._prev_vel
        if prev is not None and 0 < rec.t_us - prev[0] <= 500_000:
            dt = (rec.t_us - prev[0]) * 1e-6
            a = tuple((v[i] - prev[1][i]) / dt for i in range(3))
        self._prev_vel = (rec.t_us, v)
        R = euler_to_matrix(m.roll_rad, m.pitch_rad, m.yaw_rad)
        f = rotate_transposed(R, (a[0], a[1], a[2] + GRAVITY_MPS2))
        v3 = T["geometry_msgs/msg/Vector3"]
        zero9 = np.zeros(9, dtype=np.float64)
        return T["sensor_msgs/msg/Imu"](
            header=self._header(rec.t_us, self.frame("base_link")), orientation=self._attitude(m),
            orientation_covariance=zero9, angular_velocity=v3(x=m.p_radps, y=m.q_radps, z=m.r_radps),
            angular_velocity_covariance=zero9.copy(), linear_acceleration=v3(x=f[0], y=f[1], z=f[2]),
            linear_acceleration_covariance=zero9.copy())

    def wrench(self, rec):
        """The controller's demanded wrench (before the mixer clips) in the body FLU frame: thrust along +z."""
        T, w = self._t, rec.wrench
        v3 = T["geometry_msgs/msg/Vector3"]
        return T["geometry_msgs/msg/WrenchStamped"](
            header=self._header(rec.t_us, self.frame("base_link")),
            wrench=T["geometry_msgs/msg/Wrench"](force=v3(x=0.0, y=0.0, z=w[0]), torque=v3(x=w[1], y=w[2], z=w[3])))

    def fix(self, rec):
        """The vehicle's true position as a fix (altitude above mean sea level: no geoid model here)."""
        T, np, m = self._t, self._np, rec.measured
        lat, lon, alt = ned_to_geodetic(self.origin, *nwu_to_ned((m.x_m, m.y_m, m.z_m)))
        status = T["sensor_msgs/msg/NavSatStatus"](status=0, service=1)  # STATUS_FIX, SERVICE_GPS
        return T["sensor_msgs/msg/NavSatFix"](
            header=self._header(rec.t_us, self.frame("base_link")), status=status, latitude=lat, longitude=lon,
            altitude=alt, position_covariance=np.zeros(9, dtype=np.float64), position_covariance_type=0)

    def battery(self, t_us: int, voltage_v: float, current_a: float, remaining: float, cells: int,
                capacity_mah: float):
        T, np = self._t, self._np
        capacity_ah = capacity_mah / 1000.0
        nan = math.nan
        return T["sensor_msgs/msg/BatteryState"](
            header=self._header(t_us, self.frame("base_link")), voltage=voltage_v, temperature=nan,
            current=-current_a, charge=remaining * capacity_ah, capacity=capacity_ah, design_capacity=capacity_ah,
            percentage=remaining, power_supply_status=2, power_supply_health=1,  # DISCHARGING, GOOD
            power_supply_technology=3, present=True,  # LIPO
            cell_voltage=np.full(cells, voltage_v / cells, dtype=np.float32),
            cell_temperature=np.full(cells, nan, dtype=np.float32), location="", serial_number="")


class WithRos2:
    """The loop's telemetry slot holding both: the JSON telemetry and the ROS 2 publisher. The ROS side closes
    first (its tokens go while the session is still open), then the telemetry, which closes the session."""

    def __init__(self, telemetry, ros2: Ros2Publisher):
        self.telemetry, self.ros2 = telemetry, ros2

    def tick(self, rec, core) -> None:
        self.telemetry.tick(rec, core)
        self.ros2.tick(rec, core)

    def event(self, t_us: int, text: str, severity: int = 6) -> None:
        self.telemetry.event(t_us, text, severity)

    def close(self):
        try:
            self.ros2.close()
        except Exception:  # the telemetry (and the session) must close whatever the ROS side did
            pass
        return self.telemetry.close()

    def __getattr__(self, name):
        return getattr(self.telemetry, name)


def with_ros2(telemetry, distro: str, session, sysid: int, origin: Home) -> WithRos2:
    """`flightstack core --ros2 DISTRO`: a ROS 2 publisher beside the telemetry, on its session."""
    import sys

    ros2 = Ros2Publisher(session, distro, sysid, origin)
    print(f"core: ROS 2 ({distro}, rmw_zenoh) as node {ros2.namespace}/{keys.NODE_NAME} on domain "
          f"{ros2.domain_id}: {', '.join(keys.fully_qualified(ros2.namespace, t.name) for t in keys.TOPICS.values())}",
          file=sys.stderr)
    return WithRos2(telemetry, ros2)
