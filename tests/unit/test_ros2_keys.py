"""rmw_zenoh's wire facts (flightproto.ros2_keys) against its own documentation (rmw_zenoh's design document: the
examples there are copied here as they are written), rosbags' type hashes and zenoh's own serialiser."""

import argparse
import math

import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore
from zenoh.ext import Int64, z_deserialize, z_serialize

from flightcore.io.ros2 import nwu_to_enu, quat_nwu_to_enu
from flightmath.frames import euler_to_quat, quat_to_euler
from flightproto import ros2_keys as keys

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"  # std_msgs/String (documented)


def test_topic_keys_are_rmw_zenohs_documented_examples_on_jazzy():
    assert (keys.topic_key("jazzy", 0, "/chatter", "std_msgs/msg/String", rihs01=STRING_HASH)
            == "0/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)
    assert (keys.topic_key("jazzy", 0, keys.fully_qualified("/robot1", "chatter"), "std_msgs/msg/String",
                           rihs01=STRING_HASH)
            == "0/robot1/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)


def test_humble_keys_say_type_hash_not_supported():
    assert (keys.topic_key("humble", 0, "/uav1/odom", "nav_msgs/msg/Odometry")
            == "0/uav1/odom/nav_msgs::msg::dds_::Odometry_/TypeHashNotSupported")
    assert keys.topic_key("humble", 3, "/clock", "rosgraph_msgs/msg/Clock").startswith(
        "3/clock/rosgraph_msgs::msg::dds_::Clock_/TypeHashNotSupported")


def test_liveliness_tokens_are_rmw_zenohs_documented_examples():
    assert (keys.node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "", "listener")
            == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener")
    assert (keys.publisher_token("jazzy", 2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "", "talker", "/chatter",
                                 "std_msgs/msg/String", qos="::,7:,:,:,,", rihs01=STRING_HASH)
            == "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
               + STRING_HASH + "/::,7:,:,:,,")
    humble = keys.publisher_token("humble", 0, "ab", 0, 1, "/uav1", "flightcore", "/uav1/odom",
                                  "nav_msgs/msg/Odometry")
    assert humble == ("@ros2_lv/0/ab/0/1/MP/%/%uav1/flightcore/%uav1%odom/nav_msgs::msg::dds_::Odometry_/"
                      "TypeHashNotSupported/::,10:,:,:,,")


def test_the_jazzy_hashes_are_rosbags_rihs01_of_jazzys_types():
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    assert jazzy.hash_rihs01("std_msgs/msg/String") == STRING_HASH  # rosbags hashes as rosidl does
    assert {t: jazzy.hash_rihs01(t) for t in keys.JAZZY_HASHES} == keys.JAZZY_HASHES
    assert set(keys.JAZZY_HASHES) == {t.type for t in keys.TOPICS.values()}


def test_the_attachment_is_zenohs_serialisation_of_seq_stamp_and_gid():
    gid = keys.make_gid("jazzy", "@ros2_lv/0/x/0/1/MP/%/%/n/%t/a::msg::dds_::B_/h/q")
    assert len(gid) == 16 and len(keys.make_gid("humble", "t")) == 24
    data = keys.attachment(7, 1_700_000_000_123_456_789, gid)
    # the layout rmw_zenoh's design gives: int64 LE, int64 LE, the GID's length in one byte, the GID
    assert data[:8] == (7).to_bytes(8, "little") and data[16] == 16 and data[17:] == gid and len(data) == 33
    assert data == z_serialize((Int64(7), Int64(1_700_000_000_123_456_789), gid)).to_bytes()
    assert z_deserialize(tuple[Int64, Int64, bytes], zenoh.ZBytes(data)) == (7, 1_700_000_000_123_456_789, gid)
    assert keys.parse_attachment(data) == (7, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError):
        keys.parse_attachment(data[:-1])


@pytest.mark.parametrize("bad", ["rolling", "iron", "Jazzy", ""])
def test_an_unknown_distro_is_refused_by_name(bad):
    with pytest.raises(argparse.ArgumentTypeError, match="humble, jazzy"):
        keys.distro_arg(bad)
    assert keys.distro_arg("jazzy") == "jazzy"


def test_nwu_to_enu_is_a_quarter_turn_about_up():
    assert nwu_to_enu((1.0, 2.0, 3.0)) == (-2.0, 1.0, 3.0)  # north 1, west 2 → east −2, north 1
    for roll, pitch, yaw in [(0, 0, 0), (0.1, -0.2, 0.3), (0.3, 0.2, -2.5)]:
        r, p, y = quat_to_euler(quat_nwu_to_enu(euler_to_quat(roll, pitch, yaw)))
        assert (r, p) == pytest.approx((roll, pitch), abs=1e-12)  # the body (FLU) is the same
        assert math.remainder(y - (yaw + math.pi / 2), 2 * math.pi) == pytest.approx(0, abs=1e-12)


def test_stamps_split_into_sec_and_nanosec():
    assert keys.split_stamp(12_345_678) == (12, 345_678_000)
