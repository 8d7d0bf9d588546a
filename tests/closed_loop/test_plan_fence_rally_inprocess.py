"""A .plan's geoFence and rallyPoints uploaded by `flightstack fly` (flightstack.fly.upload_plan, the mission client
with mission_type FENCE and RALLY) to the in-process vehicle, and downloaded back as they were sent; a plan without
them clears the vehicle's lists, as QGroundControl's plan upload does."""

import json

import missionproto
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightmath.geo import DEFAULT_HOME, ned_to_geodetic
from flightstack.fly import upload_plan
from groundtools import planfile


def ll(n, e):
    lat, lon, _ = ned_to_geodetic(DEFAULT_HOME, n, e, 0.0)
    return [lat, lon]


def plan_doc(with_fence=True):
    items = [{"type": "SimpleItem", "autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
              "params": [0, 0, 0, None, *ll(0, 0), 5]},
             {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
              "params": [0, 0, 0, None, *ll(20, 0), 5]}]
    doc = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
           "mission": {"version": 2, "items": items, "plannedHomePosition": [*ll(0, 0), DEFAULT_HOME.alt_m]}}
    if with_fence:
        doc["geoFence"] = {"version": 2, "polygons": [
            {"inclusion": True, "version": 1, "polygon": [ll(100, -100), ll(100, 100), ll(-100, 100), ll(-100, -100)]}],
            "circles": [{"circle": {"center": ll(50, 50), "radius": 10.0}, "inclusion": False, "version": 1}]}
        doc["rallyPoints"] = {"version": 2, "points": [[*ll(30, 30), 15.0], [*ll(-30, 10), 20.0]]}
    else:
        doc["geoFence"] = {"version": 2, "polygons": [], "circles": []}
        doc["rallyPoints"] = {"version": 2, "points": []}
    return planfile.parse_plan(json.dumps(doc))


def test_fly_uploads_the_plans_fence_and_rally_points_and_an_empty_plan_clears_them():
    v = InProcessVehicle()
    c = v.client("api")
    c.source_system = 250  # what the mission client reads off a mavutil connection
    plan = plan_doc()
    upload_plan(c, v.sysid, plan.items, plan)
    for mission_type, sent in ((M.MAV_MISSION_TYPE_FENCE, plan.fence), (M.MAV_MISSION_TYPE_RALLY, plan.rally)):
        got = missionproto.download(c, clock=c.clock, mission_type=mission_type)
        assert [(g[2], g[5], g[9], g[10]) for g in got] == [(s.command, s.param1, s.x, s.y) for s in sent]
    assert len(missionproto.download(c, clock=c.clock)) == 2
    empty = plan_doc(with_fence=False)
    upload_plan(c, v.sysid, empty.items, empty)
    assert missionproto.download(c, clock=c.clock, mission_type=M.MAV_MISSION_TYPE_FENCE) == []
    assert missionproto.download(c, clock=c.clock, mission_type=M.MAV_MISSION_TYPE_RALLY) == []
