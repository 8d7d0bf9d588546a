"""A mission-protocol client for tests, as MAVSDK and QGroundControl behave: the item tuples of MISSION_ITEM_INT,
upload and download with their retries. `mav` is a pymavlink connection (mavutil) or the in-process vehicle's
client (tests/vehicle_harness.py), whose `recv_match` flies simulated time; `clock` is the matching clock."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import common as M

from flightmath.geo import ned_to_geodetic

REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
TIMEOUT_S = 30.0


def item(seq, command, n=0.0, e=0.0, z=3.0, home=None, frame=REL, p1=0.0, p2=0.0, p4=math.nan):
    lat, lon, _ = ned_to_geodetic(home, n, e, 0.0)
    return (seq, frame, command, 0, 1, p1, p2, 0.0, p4, int(round(lat * 1e7)), int(round(lon * 1e7)), z)


def six_item_plan(home) -> list:
    """Every frame and kind of item the vehicle takes: take-off, a waypoint with hold, radius and yaw, a speed
    change, a timed loiter in GLOBAL_INT (altitude AMSL), a LOCAL_NED waypoint and a return."""
    return [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home),
            item(1, M.MAV_CMD_NAV_WAYPOINT, 10.0, 5.0, 4.0, home, p1=1.0, p2=0.5, p4=90.0),
            item(2, M.MAV_CMD_DO_CHANGE_SPEED, home=home, frame=M.MAV_FRAME_MISSION, p2=3.0),
            item(3, M.MAV_CMD_NAV_LOITER_TIME, -5.0, 0.0, 5.0, home, frame=M.MAV_FRAME_GLOBAL_INT, p1=2.0)
            [:11] + (home.alt_m + 5.0,),
            (4, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, math.nan, 20_000, -30_000, -2.0),
            item(5, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, home=home, frame=M.MAV_FRAME_MISSION)]


def upload(mav, items, timeout=TIMEOUT_S, legacy=False, clock=time.monotonic, mission_type=0):
    """A client as MAVSDK and QGC are: answer each request, resend the count when nothing comes → the ACK."""
    target = mav.target_system
    mav.mav.mission_count_send(target, 1, len(items), mission_type)
    deadline, last = clock() + timeout, clock()
    while clock() < deadline:
        m = mav.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True,
                           timeout=0.3)
        if m is None:
            if clock() - last > 1.5:  # nothing asked for a while: say the count again
                mav.mav.mission_count_send(target, 1, len(items), mission_type)
                last = clock()
            continue
        last = clock()
        if m.get_type() == "MISSION_ACK":
            return m.type
        it = items[m.seq]
        if legacy:  # the old float message: degrees, not degrees·1e7
            mav.mav.mission_item_send(target, 1, it[0], it[1], it[2], it[3], it[4], *it[5:9], it[9] / 1e7,
                                      it[10] / 1e7, it[11], mission_type)
        else:
            mav.mav.mission_item_int_send(target, 1, *it, mission_type)
    raise AssertionError("no MISSION_ACK")


def download(mav, timeout=TIMEOUT_S, legacy=False, clock=time.monotonic, mission_type=0):
    """The vehicle's mission (or fence, or rally points) as item tuples, asking again for what does not come."""
    target = mav.target_system
    mav.mav.mission_request_list_send(target, 1, mission_type)
    count, got = None, {}
    deadline, asked = clock() + timeout, clock()
    while clock() < deadline:
        if count is None and clock() - asked > 1.0:
            mav.mav.mission_request_list_send(target, 1, mission_type)
            asked = clock()
        elif count is not None and len(got) < count and clock() - asked > 0.3:
            seq = min(set(range(count)) - set(got))
            (mav.mav.mission_request_send if legacy else mav.mav.mission_request_int_send)(target, 1, seq,
                                                                                           mission_type)
            asked = clock()
        if count is not None and len(got) == count:
            mav.mav.mission_ack_send(target, 1, M.MAV_MISSION_ACCEPTED, mission_type)
            return [got[i] for i in range(count)]
        m = mav.recv_match(type=["MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM"], blocking=True, timeout=0.2)
        if m is None:
            continue
        if getattr(m, "mission_type", mission_type) != mission_type:
            continue
        if m.get_type() == "MISSION_COUNT" and count is None:
            count, asked = m.count, -math.inf
        elif m.get_type() == "MISSION_ITEM_INT":
            got[m.seq] = (m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3,
                          m.param4, m.x, m.y, m.z)
            asked = -math.inf
        elif m.get_type() == "MISSION_ITEM":
            raise AssertionError("the vehicle answered with the legacy MISSION_ITEM")
    raise AssertionError(f"download incomplete: count {count}, items {sorted(got)}")


def fence_items(home, areas, frame=M.MAV_FRAME_GLOBAL_INT) -> list:
    """FENCE items (MISSION_ITEM_INT tuples) for `areas`: ("polygon", inclusion, [(north, east), …]) or
    ("circle", inclusion, (north, east), radius_m), metres from `home`; param1 the vertex count or the radius."""
    out = []
    for area in areas:
        if area[0] == "polygon":
            _, inclusion, vertices = area
            cmd = (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if inclusion
                   else M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
            out += [item(len(out), cmd, n, e, 0.0, home, frame, p1=float(len(vertices))) for n, e in vertices]
        else:
            _, inclusion, (n, e), radius = area
            cmd = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if inclusion else M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
            out.append(item(len(out), cmd, n, e, 0.0, home, frame, p1=radius))
    return [(i, *it[1:]) for i, it in enumerate(out)]


def same(a, b):
    return all((x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) or
               (isinstance(x, float) and x == pytest.approx(y, rel=1e-6)) for x, y in zip(a, b, strict=True))
