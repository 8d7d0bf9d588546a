"""ROS 2 over zenoh: rmw_zenoh's key expressions, liveliness tokens and sample attachment, per distro
(docs/ros2.md). Pure facts, standard library only; the publisher is flightcore/io/ros2.py.

From rmw_zenoh's design document ("Topic and Service name mapping to Zenoh key expressions", "Graph Cache",
"Publishers"):

- data:        <domain_id>/<fully_qualified_name without its leading />/<dds_type_name>/<type_hash>
- node token:  @ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node_name>
- publisher:   @ros2_lv/<domain_id>/<session_id>/<node_id>/<entity_id>/MP/<enclave>/<namespace>/<node_name>/
               <mangled_qualified_name>/<dds_type_name>/<type_hash>/<qos>
  where a mangled name has every / replaced by %, and an empty enclave or namespace is %.
- attachment:  int64 sequence number (LE), int64 source timestamp (ns since the UNIX epoch, LE), the GID's
  length (one byte: zenoh's serialisation of a fixed array of bytes) and the GID's bytes.

Humble has no type hashes: its keys carry `TypeHashNotSupported`; Jazzy carries the REP-2016 RIHS01 hash of
the type's description (tests/unit/test_ros2_keys.py checks the table below against rosbags' own hashes). The
GID is rmw's RMW_GID_STORAGE_SIZE bytes: 24 on Humble, 16 from Iron on.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import struct
from typing import NamedTuple

DISTROS = ("humble", "jazzy")
HASH_NOT_SUPPORTED = "TypeHashNotSupported"
LIVELINESS_PREFIX = "@ros2_lv"
GID_SIZE = {"humble": 24, "jazzy": 16}
# rmw_zenoh's qos_to_keyexpr: reliability:durability:history,depth:deadline:lifespan:liveliness, each field
# empty where it is the default (RELIABLE, VOLATILE, KEEP_LAST, no deadline, no lifespan, AUTOMATIC).
QOS_RELIABLE_KEEP_LAST_10 = "::,10:,:,:,,"

# RIHS01 hashes of the Jazzy type descriptions (Humble has none). NavSatStatus gained constants after Humble,
# so a type's hash is its distro's: these are Jazzy's.
JAZZY_HASHES = {
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "sensor_msgs/msg/Imu": "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    "sensor_msgs/msg/NavSatFix": "RIHS01_62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404",
    "sensor_msgs/msg/BatteryState": "RIHS01_4bee5dfce981c98faa6828b868307a0a73f992ed0789f374ee96c8f840e69741",
    "geometry_msgs/msg/WrenchStamped": "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
    "rosgraph_msgs/msg/Clock": "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
}


class Topic(NamedTuple):
    name: str  # relative to the vehicle's namespace, or absolute (/clock)
    type: str  # the ROS type, as rosbags and `ros2 topic` name it


# What the core publishes (docs/ros2.md, "Topics").
TOPICS = {
    "odom": Topic("odom", "nav_msgs/msg/Odometry"),
    "imu": Topic("imu", "sensor_msgs/msg/Imu"),
    "fix": Topic("gps/fix", "sensor_msgs/msg/NavSatFix"),
    "battery": Topic("battery", "sensor_msgs/msg/BatteryState"),
    "wrench": Topic("wrench", "geometry_msgs/msg/WrenchStamped"),
    "clock": Topic("/clock", "rosgraph_msgs/msg/Clock"),
}
NODE_NAME = "flightcore"


def vehicle_namespace(sysid: int) -> str:
    return f"/uav{sysid}"


def distro_error(distro) -> str | None:
    if distro not in DISTROS:
        return (f"--ros2 must be one of {', '.join(DISTROS)} (rmw_zenoh's key format differs per distro), "
                f"got {distro!r}")
    return None


def distro_arg(text: str) -> str:
    """argparse type of `--ros2`: a known distro, with rosbags installed (the `ros2` extra) to encode CDR."""
    err = distro_error(text)
    if err is None and importlib.util.find_spec("rosbags") is None:
        err = "--ros2 needs rosbags to encode the messages: pip install 'flightstack[ros2]'"
    if err:
        raise argparse.ArgumentTypeError(err)
    return text


def dds_type_name(ros_type: str) -> str:
    """nav_msgs/msg/Odometry → nav_msgs::msg::dds_::Odometry_ (the name rmw gives a CDR-encoded type)."""
    package, kind, name = ros_type.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def type_hash(distro: str, ros_type: str, rihs01: str | None = None) -> str:
    """The key's type-hash part: TypeHashNotSupported on Humble; on Jazzy `rihs01`, else the table's."""
    if distro == "humble":
        return HASH_NOT_SUPPORTED
    return rihs01 or JAZZY_HASHES[ros_type]


def fully_qualified(namespace: str, name: str) -> str:
    """The topic's fully qualified name: an absolute name stays, a relative one goes under the namespace."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}" if namespace not in ("", "/") else f"/{name}"


def mangle(name: str) -> str:
    return name.replace("/", "%") if name not in ("", "/") else "%"


def topic_key(distro: str, domain_id: int, fq_name: str, ros_type: str, rihs01: str | None = None) -> str:
    return f"{domain_id}/{fq_name.lstrip('/')}/{dds_type_name(ros_type)}/{type_hash(distro, ros_type, rihs01)}"


def node_token(domain_id: int, session_id: str, node_id: int, namespace: str, node_name: str,
               enclave: str = "") -> str:
    return (f"{LIVELINESS_PREFIX}/{domain_id}/{session_id}/{node_id}/{node_id}/NN/{mangle(enclave)}/"
            f"{mangle(namespace)}/{node_name}")


def publisher_token(distro: str, domain_id: int, session_id: str, node_id: int, entity_id: int, namespace: str,
                    node_name: str, fq_name: str, ros_type: str, qos: str = QOS_RELIABLE_KEEP_LAST_10,
                    enclave: str = "", rihs01: str | None = None) -> str:
    return (f"{LIVELINESS_PREFIX}/{domain_id}/{session_id}/{node_id}/{entity_id}/MP/{mangle(enclave)}/"
            f"{mangle(namespace)}/{node_name}/{mangle(fq_name)}/{dds_type_name(ros_type)}/"
            f"{type_hash(distro, ros_type, rihs01)}/{qos}")


def make_gid(distro: str, token: str) -> bytes:
    """A publisher's GID: unique per entity (a digest of its liveliness token, which holds the session id),
    RMW_GID_STORAGE_SIZE bytes long. rmw_zenoh hashes with xxHash3; subscribers only compare GIDs."""
    return hashlib.blake2b(token.encode(), digest_size=16).digest().ljust(GID_SIZE[distro], b"\0")


def attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    if len(gid) > 127:  # one LEB128 byte for the length
        raise ValueError("a GID is at most 127 bytes")
    return struct.pack("<qqB", sequence_number, source_timestamp_ns, len(gid)) + gid


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp [ns], GID) of an rmw_zenoh attachment; ValueError if it is not one."""
    if len(data) < 17 or len(data) != 17 + data[16]:
        raise ValueError(f"not an rmw_zenoh attachment ({len(data)} bytes)")
    seq, stamp, n = struct.unpack_from("<qqB", data)
    return seq, stamp, bytes(data[17:17 + n])


def split_stamp(t_us: int) -> tuple[int, int]:
    """builtin_interfaces/Time (sec, nanosec) of a simulated time in µs."""
    sec, us = divmod(int(t_us), 1_000_000)
    return sec, us * 1000
