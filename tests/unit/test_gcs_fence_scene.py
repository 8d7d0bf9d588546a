"""The page draws a loaded plan's geofence and rally points (gcs.scene.plan_shapes → VehicleModel.fence): what the
scene is given, in the vehicle's local NWU frame, checked on a recording stand-in for viser's scene."""

import json
import math

import numpy as np
import pytest

from flightmath.geo import DEFAULT_HOME, ned_to_geodetic
from gcs.scene import EXCLUSION_COLOR, INCLUSION_COLOR, RALLY_COLOR, VehicleModel, plan_shapes
from groundtools import planfile


class Handle:
    def __init__(self, scene, name):
        self.scene, self.name, self.visible, self.position, self.wxyz, self.text = scene, name, True, None, None, ""

    def remove(self):
        self.scene.removed.append(self.name)


class RecordingScene:
    """The calls VehicleModel makes on viser's scene, recorded."""

    def __init__(self):
        self.calls, self.removed = [], []

    def __getattr__(self, kind):
        def add(name, *args, **kwargs):
            self.calls.append((kind, name, args, kwargs))
            return Handle(self, name)
        return add


def ll(n, e):
    lat, lon, _ = ned_to_geodetic(DEFAULT_HOME, n, e, 0.0)
    return [lat, lon]


PLAN = {"fileType": "Plan", "version": 1,
        "mission": {"version": 2, "items": [{"type": "SimpleItem", "command": 22, "frame": 3, "doJumpId": 1,
                                             "params": [0, 0, 0, None, *ll(0, 0), 5]}]},
        "geoFence": {"version": 2,
                     "polygons": [{"inclusion": True, "version": 1,
                                   "polygon": [ll(10, -10), ll(10, 10), ll(-10, 10), ll(-10, -10)]}],
                     "circles": [{"inclusion": False, "version": 1, "circle": {"center": ll(5, 5), "radius": 2.0}}]},
        "rallyPoints": {"version": 2, "points": [[*ll(3, -4), 12.0]]}}


def test_the_scene_gets_the_fence_loops_and_rally_points_in_local_nwu():
    plan = planfile.parse_plan(json.dumps(PLAN))
    origin = (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
    shapes = plan_shapes(plan.fence, plan.rally, origin)
    (inc, square), = shapes["polygons"]
    assert inc and len(square) == 5 and square[0] == square[-1]  # closed
    assert np.allclose(np.array(square)[:4, :2], [(10, 10), (10, -10), (-10, -10), (-10, 10)], atol=0.05)  # y west
    (inc, circle), = shapes["circles"]
    radii = np.hypot(np.array(circle)[:, 0] - 5.0, np.array(circle)[:, 1] + 5.0)
    assert not inc and np.allclose(radii, 2.0, atol=0.05)
    assert shapes["rally"] == [(pytest.approx(3.0, abs=0.05), pytest.approx(4.0, abs=0.05), 12.0)]
    assert plan_shapes(plan.fence, plan.rally, None) is None and plan_shapes([], [], origin) is None

    scene = RecordingScene()
    model = VehicleModel(scene, 1)
    scene.calls.clear()
    model.fence(shapes)
    lines = [c for c in scene.calls if c[0] == "add_line_segments"]
    assert [c[1] for c in lines] == ["/fleet/1/fence/area0", "/fleet/1/fence/area1"]
    assert lines[0][2][1] == INCLUSION_COLOR and lines[1][2][1] == EXCLUSION_COLOR
    assert lines[0][2][0].shape == (4, 2, 3) and lines[1][2][0].shape == (64, 2, 3)  # segments of each loop
    spheres = [c for c in scene.calls if c[0] == "add_icosphere"]
    assert len(spheres) == 1 and spheres[0][3]["color"] == RALLY_COLOR
    assert spheres[0][3]["position"][2] == 12.0 and math.isclose(spheres[0][3]["position"][0], 3.0, abs_tol=0.05)
    n = len(scene.calls)
    model.fence(shapes)  # unchanged: not drawn again
    assert len(scene.calls) == n
    model.fence(None)  # another plan without them: removed
    assert sorted(scene.removed) == ["/fleet/1/fence/area0", "/fleet/1/fence/area1", "/fleet/1/fence/rally0"]
