"""Mission files: QGroundControl .plan and QGC WPL 110, read, written back and refused when bad."""

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from groundtools import planfile
from groundtools.planfile import Mission, MissionItem

HOME = (47.3977419, 8.5455938, 488.0)

# As QGroundControl 4.x saves a PX4 multicopter plan: yaw NaN written as null, DO_CHANGE_SPEED in frame
# MISSION, RTL with all-zero params.
PLAN = {
    "fileType": "Plan",
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "groundStation": "QGroundControl",
    "mission": {
        "cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1, "hoverSpeed": 5,
        "items": [
            {"AMSLAltAboveTerrain": None, "Altitude": 10, "AltitudeMode": 1, "autoContinue": True,
             "command": 22, "doJumpId": 1, "frame": 3, "params": [0, 0, 0, None, 47.3977419, 8.5455938, 10],
             "type": "SimpleItem"},
            {"AMSLAltAboveTerrain": None, "Altitude": 10, "AltitudeMode": 1, "autoContinue": True,
             "command": 16, "doJumpId": 2, "frame": 3, "params": [0, 0, 0, None, 47.3979, 8.5457, 10],
             "type": "SimpleItem"},
            {"autoContinue": True, "command": 178, "doJumpId": 3, "frame": 2,
             "params": [1, 3, -1, 0, 0, 0, 0], "type": "SimpleItem"},
            {"autoContinue": True, "command": 177, "doJumpId": 4, "frame": 2,
             "params": [2, 1, 0, 0, 0, 0, 0], "type": "SimpleItem"},
            {"autoContinue": True, "command": 20, "doJumpId": 5, "frame": 2,
             "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem"},
        ],
        "plannedHomePosition": list(HOME),
        "vehicleType": 2,
        "version": 2,
    },
    "rallyPoints": {"points": [], "version": 2},
    "version": 1,
}

# As Mission Planner / MAVProxy save one: line 0 is home, tab-separated, a DO_JUMP to file seq 2.
WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.000000\t1
1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t47.397742\t8.545594\t10.000000\t1
2\t0\t3\t16\t0.000000\t2.000000\t0.000000\tnan\t47.397900\t8.545700\t10.000000\t1
3\t0\t2\t177\t2.000000\t1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1
4\t0\t3\t21\t0.000000\t0.000000\t0.000000\t0.000000\t47.398000\t8.545800\t0.000000\t1
"""


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text if isinstance(text, str) else json.dumps(text))
    return p


def test_plan_file_reads_as_mission_item_int_fields(tmp_path):
    m = planfile.load(write(tmp_path, "m.plan", PLAN))
    assert m.home == HOME
    assert [it.command for it in m.items] == [22, 16, 178, 177, 20]
    take, wp, speed, jump, rtl = m.items
    assert (take.frame, take.x, take.y, take.z) == (3, 473977419, 85455938, 10.0)
    assert math.isnan(take.param4) and take.autocontinue
    assert (wp.x, wp.y) == (473979000, 85457000)
    assert (speed.frame, speed.param1, speed.param2, speed.param3, speed.x, speed.y) == (2, 1, 3, -1, 0, 0)
    assert jump.param1 == 1.0 and jump.param2 == 1  # doJumpId 2 → seq 1
    assert rtl.name == "NAV_RETURN_TO_LAUNCH"
    assert wp.params[4:6] == pytest.approx((47.3979, 8.5457), abs=1e-9)


def test_wpl_110_line_0_is_home_and_is_not_uploaded(tmp_path):
    m = planfile.load(write(tmp_path, "m.waypoints", WPL))
    assert m.home == (47.397742, 8.545594, 488.0)
    assert [it.command for it in m.items] == [22, 16, 177, 21]  # home dropped
    assert m.items[2].param1 == 1.0  # DO_JUMP to file seq 2 = mission item 1 once home is gone
    assert math.isnan(m.items[1].param4) and m.items[1].param2 == 2.0
    assert (m.items[3].x, m.items[3].y, m.items[3].z) == (473980000, 85458000, 0.0)
    assert any("home" in n for n in m.notes)
    # Space-separated (as some tools write) reads the same.
    spaced = planfile.parse_wpl(WPL.replace("\t", "  "), "spaced")
    assert repr(spaced.items) == repr(m.items)


def test_wpl_120_has_no_home_line(tmp_path):
    m = planfile.parse_wpl(WPL.replace("WPL 110", "WPL 120"), "old.txt")
    assert m.home is None and [it.command for it in m.items] == [16, 22, 16, 177, 21]


@pytest.mark.parametrize("name", ["a.plan", "b.waypoints"])
def test_round_trip_both_formats(tmp_path, name):
    src = planfile.load(write(tmp_path, "m.plan", PLAN))
    out = tmp_path / name
    planfile.save(out, src)
    again = planfile.load(out)
    assert again.home == pytest.approx(src.home)
    assert len(again.items) == len(src.items)
    for a, b in zip(src.items, again.items, strict=True):
        assert (a.command, a.frame, a.x, a.y, a.autocontinue) == (b.command, b.frame, b.x, b.y, b.autocontinue)
        for p, q in zip((a.param1, a.param2, a.param3, a.param4, a.z), (b.param1, b.param2, b.param3, b.param4,
                                                                     b.z), strict=True):
            assert (math.isnan(p) and math.isnan(q)) or p == q
    if name.endswith(".plan"):
        doc = json.loads(out.read_text())  # strict JSON: NaN written as null, as QGroundControl does
        assert doc["mission"]["items"][0]["params"][3] is None
    else:
        first = out.read_text().splitlines()[1].split("\t")
        assert first[0] == "0" and float(first[8]) == pytest.approx(HOME[0])  # home back on line 0


def test_written_from_items_alone():
    items = [MissionItem(M.MAV_CMD_NAV_TAKEOFF, 6, z=5.0, x=473977419, y=85455938),
             MissionItem(M.MAV_CMD_NAV_WAYPOINT, 1, x=12345, y=-20000, z=-5.0),  # LOCAL_NED: metres × 1e4
             MissionItem(M.MAV_CMD_NAV_LAND, 6, param4=math.nan, x=473977419, y=85455938)]
    for fmt, parse in ((planfile.format_plan, planfile.parse_plan), (planfile.format_wpl, planfile.parse_wpl)):
        back = parse(fmt(Mission(items)), "x")
        assert [(i.x, i.y, i.z, i.frame) for i in back.items] == [(i.x, i.y, i.z, i.frame) for i in items]
        assert back.home is None


def bad_plan(**changes):
    doc = json.loads(json.dumps(PLAN))
    for path, value in changes.items():
        *keys, last = path.split("__")
        d = doc
        for k in keys:
            d = d[int(k)] if k.isdigit() else d[k]
        if value is KeyError:
            del d[int(last) if last.isdigit() else last]
        else:
            d[int(last) if last.isdigit() else last] = value
    return doc


NAN_PLAN = json.dumps(PLAN).replace("47.3979, 8.5457", "NaN, 8.5457")


@pytest.mark.parametrize("content, expected", [
    ("{not json", "not a JSON .plan file: Expecting property name"),
    ("[1, 2]", "JSON object"),
    ("[" * 100_000 + "]" * 100_000, "JSON nested too deeply"),
    (bad_plan(fileType="GeoFence"), "fileType is 'GeoFence'"),
    (bad_plan(version=2), "plan version 2"),
    (bad_plan(mission__version=1), "mission version 1"),
    (bad_plan(mission=KeyError), 'missing "mission"'),
    (bad_plan(mission=[]), "mission: expected an object, got a list"),
    (bad_plan(mission__items=KeyError), 'mission: missing "items"'),
    (bad_plan(mission__items={}), "mission.items: expected a list, got an object"),
    (bad_plan(mission__items__1=3), "mission.items[1]: expected an object, got 3"),
    (bad_plan(mission__items__1__command=KeyError), 'mission.items[1]: missing "command"'),
    (bad_plan(mission__items__1__frame=KeyError), 'mission.items[1]: missing "frame"'),
    (bad_plan(mission__items__1__params=[0, 0, 0]),
     "mission.items[1].params: expected a list of 7 numbers, got [0, 0, 0]"),
    (bad_plan(mission__items__1__params=[0, 0, 0, 0, "47", 8, 10]),
     "mission.items[1].params[4]: expected a number or null, got '47'"),
    (NAN_PLAN, "mission.items[1].params[4]: expected a finite latitude, got nan"),
    (bad_plan(mission__items__1__params=[0, 0, 0, None, None, 8.5, 10]),
     "mission.items[1].params[4]: expected a finite latitude, got nan"),
    (bad_plan(mission__items__1__params=[0, 0, 0, 0, 47.3, 8.5, None]),
     "mission.items[1].params[6]: expected a finite altitude (z), got nan"),
    (bad_plan(mission__items__1__params=[0, 0, 0, 0, 91.0, 8.5, 10]),
     "mission.items[1].params[4]: latitude 91.0 is outside −90 … 90"),
    (bad_plan(mission__items__1__params=[0, 0, 0, 0, 47.0, 181.0, 10]),
     "mission.items[1].params[5]: longitude 181.0 is outside −180 … 180"),
    (bad_plan(mission__items__1__params=[0, 0, 0, 0, 1000.0, 8.5, 10]), "mission.items[1].params[4]: latitude 1000.0"),
    (bad_plan(mission__items__1__params=[0, 10**400, 0, 0, 47.0, 8.5, 10]),
     "mission.items[1].params[1]: expected a number, got an integer of 401 digits"),
    (bad_plan(mission__items__1__params=[0, 0, 1e39, 0, 47.0, 8.5, 10]),
     "mission.items[1].params[2]: 1e+39 is beyond what MISSION_ITEM_INT's float32 carries"),
    (bad_plan(mission__items__1__params=[0, 0, 0, 0, 47.0, 8.5, 1e300]), "mission.items[1].params[6]: 1e+300"),
    (bad_plan(mission__items__1__frame=1, mission__items__1__params=[0, 0, 0, 0, 3e5, 0, -5]),
     "mission.items[1].params[4]: param5 (x) = 300000.0 m is beyond ±214748 m"),
    (bad_plan(mission__items__1__command=-1),
     "mission.items[1].command: expected a MAV_CMD number (0 … 65535), got -1"),
    (bad_plan(mission__items__1__command=16.5), "mission.items[1].command: expected a MAV_CMD number"),
    (bad_plan(mission__items__1__command="16"), "mission.items[1].command: expected a MAV_CMD number"),
    (bad_plan(mission__items__1__frame=99), "mission.items[1].frame: expected a MAV_FRAME number, got 99"),
    (bad_plan(mission__items__1__frame=None), "mission.items[1].frame: expected a MAV_FRAME number, got None"),
    (bad_plan(mission__items__1__autoContinue="yes"), "mission.items[1].autoContinue: expected true or false"),
    (bad_plan(mission__items__2__params=[1, 3, -1, 0, 0.5, 0, 0]),
     "mission.items[2].params[4]: param5 (x) = 0.5 must be a whole number for frame MISSION"),
    (bad_plan(mission__items__3__doJumpId=[]), "mission.items[3].doJumpId: expected an integer, got []"),
    (bad_plan(mission__items__3__doJumpId={"a": 1}), "mission.items[3].doJumpId: expected an integer, got {'a': 1}"),
    (bad_plan(mission__items__3__doJumpId=2.5), "mission.items[3].doJumpId: expected an integer, got 2.5"),
    (bad_plan(mission__items__3__doJumpId=True), "mission.items[3].doJumpId: expected an integer, got True"),
    (bad_plan(mission__items__3__doJumpId=1), "mission.items[3].doJumpId: 1 is mission.items[0]'s too"),
    (bad_plan(mission__items__3__params=[9, 1, 0, 0, 0, 0, 0]),
     "mission.items[3].params[0]: DO_JUMP to doJumpId 9: no item has that doJumpId"),
    (bad_plan(mission__items__3__params=[None, 1, 0, 0, 0, 0, 0]),
     "mission.items[3].params[0]: DO_JUMP to doJumpId nan"),
    (bad_plan(mission__items__1__type="Weird"), "mission.items[1].type: expected \"SimpleItem\", got 'Weird'"),
    (bad_plan(mission__plannedHomePosition=[95.0, 8.5, 488]),
     "mission.plannedHomePosition[0]: latitude 95.0 is outside −90 … 90"),
    (bad_plan(mission__plannedHomePosition=[47.0, 8.5, None]),
     "mission.plannedHomePosition[2]: expected a finite altitude, got nan"),
    (bad_plan(mission__plannedHomePosition=[47.0, 8.5]),
     "mission.plannedHomePosition: expected [latitude, longitude, altitude], got [47.0, 8.5]"),
])
def test_bad_plan_files_name_file_item_and_fault(tmp_path, content, expected):
    path = write(tmp_path, "bad.plan", content)
    with pytest.raises(ValueError) as e:
        planfile.load(path)
    assert str(path) in str(e.value) and expected in str(e.value), str(e.value)


def test_complex_items_are_named_as_unsupported(tmp_path):
    doc = json.loads(json.dumps(PLAN))
    doc["mission"]["items"].insert(1, {"type": "ComplexItem", "complexItemType": "survey", "version": 5})
    doc["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "CorridorScan", "version": 3})
    with pytest.raises(ValueError) as e:
        planfile.load(write(tmp_path, "survey.plan", doc))
    msg = str(e.value)
    assert "unsupported ComplexItem" in msg and "mission.items[1] (survey)" in msg
    assert "mission.items[6] (CorridorScan)" in msg


def wpl_line(n, text):
    lines = WPL.splitlines()
    lines[n - 1] = text
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("content, expected", [
    ("QGC WPL 100\n", "line 1: header 'QGC WPL 100'"),
    ("", "neither a QGroundControl .plan"),
    ("hello\n1 2 3\n", "line 1: 'hello'"),
    (wpl_line(3, "1\t0\t3\t22\t0\t0\t0\t0\t47.39\t8.54\t10"), "line 3: 11 fields"),
    (wpl_line(3, "1\t0\t3\tTAKEOFF\t0\t0\t0\t0\t47.39\t8.54\t10\t1"), "line 3: seq, current, frame, command"),
    (wpl_line(3, "1\t0\t3\t22\t0\t0\t0\t0\tabc\t8.54\t10\t1"), "line 3: p1 … p4, x, y, z must be numbers"),
    (wpl_line(3, "1\t0\t3\t22\t0\t0\t0\t0\tnan\t8.54\t10\t1"), "line 3: expected a finite latitude, got nan"),
    (wpl_line(3, "1\t0\t3\t22\t0\t0\t0\t0\t47.39\t8.54\tnan\t1"), "line 3: expected a finite altitude (z)"),
    (wpl_line(3, "1\t0\t3\t22\t0\tinf\t0\t0\t47.39\t8.54\t10\t1"),
     "line 3: expected a finite number or NaN, got inf"),
    (wpl_line(3, "1\t0\t3\t22\t0\t0\t0\t0\t-90.5\t8.54\t10\t1"), "line 3: latitude -90.5"),
    (wpl_line(4, "5\t0\t3\t16\t0\t0\t0\t0\t47.39\t8.54\t10\t1"), "line 4: seq 5, expected 2"),
    (wpl_line(4, "2\t0\t77\t16\t0\t0\t0\t0\t47.39\t8.54\t10\t1"), "line 4: expected a MAV_FRAME number, got 77"),
    (wpl_line(4, "2\t0\t3\t16\t0\t0\t0\t0\t47.39\t8.54\t10\t7"), "line 4: current and autocontinue"),
    (wpl_line(2, "0\t1\t0\t16\t0\t0\t0\t0\t147.39\t8.54\t488\t1"), "line 2 (home): latitude 147.39"),
    (wpl_line(5, "3\t0\t2\t177\t9\t1\t0\t0\t0\t0\t0\t1"), "DO_JUMP (item 3) to seq 9"),
])
def test_bad_wpl_files_name_file_line_and_fault(tmp_path, content, expected):
    path = write(tmp_path, "bad.txt", content)
    with pytest.raises(ValueError) as e:
        planfile.load(path)
    assert str(path) in str(e.value) and expected in str(e.value), str(e.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        planfile.load(tmp_path / "missing.plan")
    p = tmp_path / "binary.plan"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="not a text file"):
        planfile.load(p)


def test_more_items_than_mission_count_carries_are_refused(monkeypatch):
    monkeypatch.setattr(planfile, "MAX_ITEMS", 4)  # (65535 on the wire; five items stand for 65536)
    with pytest.raises(ValueError, match=r"m\.plan: mission\.items: 5 items, more than MISSION_COUNT carries \(4\)"):
        planfile.parse_plan(json.dumps(PLAN), "m.plan")


JSON_VALUES = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                           lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner,
                                                                                      max_size=3), max_leaves=6)


def _paths(node, prefix=()):
    """Every path into a JSON document (keys and list indices)."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


PLAN_PATHS = [p for p in _paths(PLAN) if p]


@settings(max_examples=150, deadline=None, derandomize=True)
@given(changes=st.lists(st.tuples(st.sampled_from(PLAN_PATHS), JSON_VALUES), min_size=1, max_size=3))
def test_any_value_anywhere_in_a_plan_is_read_or_refused_by_name(changes):
    doc = json.loads(json.dumps(PLAN))
    for path, value in changes:
        node = doc
        try:
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = value
        except (KeyError, IndexError, TypeError):  # an earlier change took that path away
            continue
    try:
        text = json.dumps(doc)
    except ValueError:
        return
    try:
        planfile.parse(text, "fuzz.plan")
    except ValueError as e:
        assert str(e).startswith("fuzz.plan: ") and "cannot be read as a mission" not in str(e), str(e)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(line=st.integers(3, 6), field=st.integers(0, 11),
       value=st.sampled_from(["nan", "inf", "-inf", "1e39", "1e400", "99999999999", "-1", "0.5", "x", "", "3e5"]))
def test_any_field_of_a_wpl_line_is_read_or_refused_by_line(line, field, value):
    fields = WPL.splitlines()[line - 1].split("\t")
    fields[field] = value
    try:
        planfile.parse(wpl_line(line, "\t".join(fields)), "fuzz.txt")
    except ValueError as e:
        assert str(e).startswith("fuzz.txt: ") and "cannot be read as a mission" not in str(e), str(e)


# As QGroundControl's GeoFenceController / RallyPointController save them (docs: QGC dev guide, "Plan File Format").
FENCE_DOC = {
    "version": 2,
    "polygons": [
        {"inclusion": True, "version": 1,
         "polygon": [[47.3990, 8.5440], [47.3990, 8.5470], [47.3965, 8.5470], [47.3965, 8.5440]]},
        {"inclusion": False, "version": 1, "polygon": [[47.3978, 8.5450], [47.3978, 8.5455], [47.3975, 8.5452]]},
    ],
    "circles": [{"circle": {"center": [47.3977, 8.5456], "radius": 120.5}, "inclusion": True, "version": 1},
                {"circle": {"center": [47.3980, 8.5460], "radius": 5.0}, "inclusion": False, "version": 1}],
    "breachReturn": [47.3977, 8.5450, 15.0],
}
RALLY_DOC = {"version": 2, "points": [[47.3982, 8.5452, 20.0], [47.3970, 8.5462, 30.0]]}


def test_geofence_and_rally_points_read_as_fence_and_rally_items():
    m = planfile.parse_plan(json.dumps({**PLAN, "geoFence": FENCE_DOC, "rallyPoints": RALLY_DOC}))
    inc, exc = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    assert [(it.command, it.param1) for it in m.fence] == [(inc, 4.0)] * 4 + [(exc, 3.0)] * 3 + [
        (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 120.5), (M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 5.0),
        (M.MAV_CMD_NAV_FENCE_RETURN_POINT, 0.0)]
    assert (m.fence[0].x, m.fence[0].y, m.fence[0].frame) == (473990000, 85440000, M.MAV_FRAME_GLOBAL_INT)
    assert m.fence[-1].z == 15.0
    assert [(r.command, r.x, r.y, r.z, r.frame) for r in m.rally] == [
        (M.MAV_CMD_NAV_RALLY_POINT, 473982000, 85452000, 20.0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
        (M.MAV_CMD_NAV_RALLY_POINT, 473970000, 85462000, 30.0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)]
    areas = planfile.fence_areas(m.fence)
    assert [a[:2] for a in areas] == [("polygon", True), ("polygon", False), ("circle", True), ("circle", False)]
    assert areas[2][2:] == ((47.3977, 8.5456), 120.5)
    again = planfile.parse_plan(planfile.format_plan(m))  # written back as QGroundControl writes them
    assert again.fence == m.fence and again.rally == m.rally
    assert planfile.parse_plan(json.dumps(PLAN)).fence == [] and planfile.parse_plan(json.dumps(PLAN)).rally == []


@pytest.mark.parametrize("section, change, expected", [
    ("geoFence", {"version": 1}, "geoFence: version 1 is not supported"),
    ("geoFence", {"polygons": {}}, "geoFence.polygons: expected a list"),
    ("geoFence", {"polygons": [{"inclusion": "yes", "polygon": []}]}, "polygons[0].inclusion: expected true"),
    ("geoFence", {"polygons": [{"polygon": [[95.0, 8.0]]}]}, "polygons[0].polygon[0][0]: latitude 95.0"),
    ("geoFence", {"circles": [{"circle": {"center": [47.0, 8.0]}}]}, "circles[0].circle: missing \"radius\""),
    ("geoFence", {"circles": [{"circle": {"center": [47.0], "radius": 3}}]}, "circle.center: expected [latitude"),
    ("geoFence", {"breachReturn": [47.0, 8.0, None]}, "breachReturn[2]: expected a finite altitude"),
    ("rallyPoints", {"points": [[47.0, 8.0]]}, "rallyPoints.points[0]: expected [latitude, longitude, altitude]"),
    ("rallyPoints", {"points": [[47.0, 200.0, 5.0]]}, "points[0][1]: longitude 200.0"),
    ("rallyPoints", {"version": 3}, "rallyPoints: version 3"),
])
def test_bad_fence_and_rally_sections_are_named(section, change, expected):
    base = {"geoFence": FENCE_DOC, "rallyPoints": RALLY_DOC}[section]
    with pytest.raises(ValueError) as e:
        planfile.parse_plan(json.dumps({**PLAN, section: {**base, **change}}), "f.plan")
    assert expected in str(e.value) and str(e.value).startswith("f.plan: "), str(e.value)
