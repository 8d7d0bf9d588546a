"""Random and mutated frames thrown at the GCS and API links of an in-process vehicle while it flies a mission:
every message the dialect knows, with every field random and the CRC right, reaches its handler — and no handler
fails, the mission goes on, and the vehicle still answers. Over real UDP at a high rate:
tests/process/test_fuzz_links.py."""

import math
import random

from fuzzframes import fuzz_frames
from pymavlink.dialects.v20 import common as M
from test_mavlink_missions_inprocess import home_of, item, upload
from vehicle_harness import InProcessVehicle


def test_a_flood_of_bad_frames_on_both_links_does_not_disturb_a_mission():
    v = InProcessVehicle()
    c = v.client("api")
    home = home_of(c)
    plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home),
            item(1, M.MAV_CMD_NAV_WAYPOINT, 6.0, 0.0, 3.0, home, p1=2.0, p2=0.5),
            item(2, M.MAV_CMD_NAV_WAYPOINT, 6.0, 6.0, 3.0, home, p1=2.0, p2=0.5),
            item(3, M.MAV_CMD_NAV_WAYPOINT, 0.0, 6.0, 3.0, home, p1=2.0, p2=0.5),
            item(4, M.MAV_CMD_NAV_LAND, 0.0, 6.0, 0.0, home)]
    assert upload(c, plan) == M.MAV_MISSION_ACCEPTED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    c.expect("MISSION_ITEM_REACHED", lambda m: m.seq == 0, timeout_s=30)

    rng = random.Random(7)
    good = [c.mav.command_long_encode(v.sysid, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0).pack(c.mav),
            c.mav.param_request_read_encode(v.sysid, 1, b"MPC_XY_CRUISE", -1).pack(c.mav),
            c.mav.mission_request_int_encode(v.sysid, 1, 2).pack(c.mav)]
    # From strangers (the vehicle's own sysid among them: those the links drop before the router, as PX4 does).
    frames = fuzz_frames(rng, good, [v.sysid, 200, 250], 6000, v.sysid)
    flooders = [v.client(name, default=False) for name in ("gcs", "api")]
    reached = []
    for i, f in enumerate(frames):  # ≈ 10 frames a tick on each link for 3 s of flight
        flooders[i % 2].raw(f, ("flood", i % 7))
        if i % 20 == 19:
            v.tick()
            c.heartbeat()  # the client keeps speaking, or its peer slot would expire
            reached += [m.seq for m in c.drain() if m.get_type() == "MISSION_ITEM_REACHED"]
    handled = sum(link.drained for link in v.links.values())
    assert handled >= len(frames) - 2 * 32  # all were read (at most a tick's worth still queued)
    assert v.face.router.errors == {}, v.face.router.errors  # no handler failed on any of it
    own = sum(link.own_sysid for link in v.links.values())  # dropped by the links: the vehicle's own sysid
    assert own > 50 and v.face.router.rejected > 50  # both kinds of refusal happened
    assert len(v.face.router.handled) >= 10  # and the good frames came through

    # The mission went on through it and finishes: every item reached, landed, disarmed by itself.
    while 4 not in reached:
        c.heartbeat()
        reached.append(c.expect("MISSION_ITEM_REACHED", timeout_s=60).seq)
    assert reached[-1] == 4 and reached == sorted(reached), (reached, v.said)
    done = c.expect("MISSION_CURRENT", lambda m: m.mission_state == M.MISSION_STATE_COMPLETE, timeout_s=10)
    assert (done.seq, done.total) == (4, 5)
    c.expect("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout_s=20)
    assert math.hypot(v.state.x_m, v.state.y_m + 6.0) < 0.5
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
    assert v.face.router.errors == {} and v.core.nonfinite == 0
