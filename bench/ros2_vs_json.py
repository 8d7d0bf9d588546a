"""A decoded ROS 2 Odometry next to the JSON state record of the same tick: the in-process vehicle
(tests/vehicle_harness.py) takes off and hovers for 8 s of simulated time; its last tick record goes through the ROS 2
publisher's message (rosbags CDR, docs/ros2.md) and back, and through the zenoh telemetry's state record.

    python bench/ros2_vs_json.py
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from pymavlink.dialects.v20 import common as M  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from vehicle_harness import InProcessVehicle  # noqa: E402

from flightcore.io.ros2 import Ros2Publisher  # noqa: E402
from flightcore.io.telemetry import _records  # noqa: E402
from flightmath.geo import DEFAULT_HOME  # noqa: E402
from flightproto.zenoh_session import open_session  # noqa: E402


def rounded(value):
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, list):
        return [rounded(v) for v in value]
    return value


def main() -> int:
    v = InProcessVehicle()
    client = v.client("api")
    client.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    client.command(M.MAV_CMD_NAV_TAKEOFF, *(math.nan,) * 7)  # to MIS_TAKEOFF_ALT
    v.run(8.0)
    rec = v.core.last
    session = open_session(default=False)  # no endpoint: the message is built, not sent
    publisher = Ros2Publisher(session, "jazzy", v.sysid, DEFAULT_HOME, domain_id=0)
    store = get_typestore(Stores.ROS2_JAZZY)
    data = store.serialize_cdr(publisher.odometry(rec), "nav_msgs/msg/Odometry")
    odom = store.deserialize_cdr(data, "nav_msgs/msg/Odometry")
    p, o, tw = odom.pose.pose.position, odom.pose.pose.orientation, odom.twist.twist
    print(f"tick t = {rec.t_us / 1e6:.3f} s; {len(data)} bytes of CDR on {publisher.keys['odom']}")
    print(f"Odometry: stamp {odom.header.stamp.sec}.{odom.header.stamp.nanosec:09d} frame {odom.header.frame_id} "
          f"child {odom.child_frame_id}")
    print(f"  position ENU ({p.x:.4f}, {p.y:.4f}, {p.z:.4f}); orientation xyzw ({o.x:.4f}, {o.y:.4f}, {o.z:.4f}, "
          f"{o.w:.4f})")
    print(f"  twist body FLU linear ({tw.linear.x:.4f}, {tw.linear.y:.4f}, {tw.linear.z:.4f}) angular "
          f"({tw.angular.x:.4f}, {tw.angular.y:.4f}, {tw.angular.z:.4f})")
    state = _records(v.sysid, 0.0, rec)["state"]
    shown = {k: rounded(state[k]) for k in ("t", "pos", "vel", "att", "rates", "quat")}
    print("JSON state (NWU world, FLU body):", json.dumps(shown))
    publisher.close()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
