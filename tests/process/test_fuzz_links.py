"""Random and mutated frames thrown at both MAVLink links over real UDP at a high rate while the vehicle flies a
mission at `--speed 0`: no crash, the lockstep goes on, the mission goes on, and the vehicle still answers. The same
frames at an in-process vehicle, where every handler's outcome is checked:
tests/closed_loop/test_mavlink_fuzz_inprocess.py."""

import math
import random
import socket
import threading
import time

from fuzzframes import fuzz_frames
from netutil import zenoh_client
from pymavlink.dialects.v20 import common as M
from sim_instances import wait_for
from test_mavlink_face import Vehicle
from test_mission_protocol import home_of, item, upload

from flightproto import telemetry as schema
from flightproto.ports import api_port, gcs_port

FLOODED = ("gcs", "api")
BAD_FRAMES = 2000  # at least, counted by each flooded link: a flood, not a trickle


def test_a_flood_of_bad_frames_on_both_links_does_not_disturb_a_mission(spawn, tmp_path):
    v = Vehicle(spawn, tmp_path)
    mav, home = v.mav, home_of(v)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home),
            item(1, M.MAV_CMD_NAV_WAYPOINT, 6.0, 0.0, 3.0, home, p1=2.0, p2=0.5),
            item(2, M.MAV_CMD_NAV_WAYPOINT, 6.0, 6.0, 3.0, home, p1=2.0, p2=0.5),
            item(3, M.MAV_CMD_NAV_WAYPOINT, 0.0, 6.0, 3.0, home, p1=2.0, p2=0.5),
            item(4, M.MAV_CMD_NAV_LAND, 0.0, 6.0, 0.0, home)]
    assert upload(mav, plan) == M.MAV_MISSION_ACCEPTED
    mav.arducopter_arm()
    mav.motors_armed_wait()
    assert v.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    v.recv("MISSION_ITEM_REACHED", lambda m: m.seq == 0, timeout=30)

    # What the vehicle counts on its links, as its zenoh status record reports it.
    status, lock = {}, threading.Lock()

    def on_status(sample):
        with lock:
            status.update(schema.decode_json(sample.payload.to_bytes()))

    def counted() -> dict[str, tuple[int, int]]:
        with lock:
            links = dict(status.get("links", {}))
        return {name: (links[name]["received"], links[name]["bad_frames"]) for name in FLOODED if name in links}

    session = zenoh_client()
    sub = session.declare_subscriber(schema.key(mav.target_system, "status"), on_status)
    wait_for(lambda: len(counted()) == len(FLOODED), 30, "a status record with the links")
    before = counted()

    def flooded() -> bool:
        now = counted()
        return all(now[name][1] - before[name][1] >= BAD_FRAMES for name in FLOODED)

    rng = random.Random(7)
    good = [mav.mav.command_long_encode(mav.target_system, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav.mav),
            mav.mav.param_request_read_encode(mav.target_system, 1, b"MPC_XY_CRUISE", -1).pack(mav.mav),
            mav.mav.mission_request_int_encode(mav.target_system, 1, 2).pack(mav.mav)]
    frames = fuzz_frames(rng, good, [mav.target_system, 200, 250], 3000)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    links = [("127.0.0.1", gcs_port(v.instance)), ("127.0.0.1", api_port(v.instance))]
    sent, start = 0, time.monotonic()
    reached = []
    # On until the vehicle has counted the flood on both links and has reached a waypoint of the mission while
    # flooded, so the mission flew through it (a slow host sends slower: the waits, not a time, end it).
    while not (flooded() and any(seq >= 1 for seq in reached)) and time.monotonic() - start < 60:
        for f in frames[sent % len(frames):][:200]:
            raw.sendto(f, links[sent % 2])
            sent += 1
        # A valid frame from the flood makes its sender the link's peer, as on PX4: the client keeps
        # speaking (a GCS heartbeat) to be answered again.
        mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        while (m := mav.recv_match(type="MISSION_ITEM_REACHED", blocking=False)) is not None:
            reached.append(m.seq)
    raw.close()
    after = counted()
    sub.undeclare()
    session.close()
    # The vehicle took the flood in on both links: bad frames counted, and the random messages with a right CRC
    # received as messages.
    assert flooded(), (sent, before, after)
    assert all(after[name][0] - before[name][0] >= BAD_FRAMES // 4 for name in FLOODED), (sent, before, after)

    # The mission went on through it and finishes: every item reached, landed, disarmed by itself.
    deadline = time.monotonic() + 60
    while 4 not in reached and time.monotonic() < deadline:
        mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = mav.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=0.5)
        if m is not None:
            reached.append(m.seq)
    # (a MISSION_ITEM_REACHED sent while a flood frame had made its sender the peer went to the flood)
    assert reached and reached[-1] == 4 and reached == sorted(reached), (reached, v.proc.text())
    done = v.recv("MISSION_CURRENT", lambda m: m.mission_state == M.MISSION_STATE_COMPLETE, timeout=10)
    assert (done.seq, done.total) == (4, 5)
    v.recv("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout=20)
    pos = v.recv("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y - 6.0) < 0.5
    assert v.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
    assert v.proc.running() and "Traceback" not in v.proc.text()
