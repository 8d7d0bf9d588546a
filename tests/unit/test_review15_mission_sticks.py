"""Review of issue 15's missions and sticks: regressions for what a hostile mission or stick stream broke."""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as M

from flightcore.nav.mission import WireItem, parse_mission
from flightcore.nav.mission_executor import MissionExecutor
from flightmath.geo import DEFAULT_HOME

MIS, LOC = M.MAV_FRAME_MISSION, M.MAV_FRAME_LOCAL_NED


def _wp(seq, north_m):
    return WireItem(seq, LOC, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, math.nan, int(north_m * 1e4), 0, -3.0)


def _jump(seq, to, repeat):
    return WireItem(seq, MIS, M.MAV_CMD_DO_JUMP, 0, 1, to, repeat, 0, 0, 0, 0, 0.0)


class _Here:
    x_m = y_m = 0.0
    z_m = 3.0


def test_a_jump_loop_that_flies_nothing_for_65535_repeats_does_not_hang_a_tick():
    """Accepted at upload (each jump target leads to a waypoint while its jumps are taken), but once DO_JUMP 1 is
    spent, the jumps 2..11 bounce off it 65535 times each, all inside one tick: 4 s for 10 of them before the fix,
    minutes for 100. PX4's getNonJumpItem gives up after 10 jump reads in a row (MAX_JUMP_ITERATION)."""
    k = 10
    items = [_wp(0, 5), _jump(1, 2 + k, 1)] + [_jump(2 + i, 1, 65535) for i in range(k)] + \
        [_wp(2 + k, 10), _jump(3 + k, 2, 1)]
    ok, refused = parse_mission(items, DEFAULT_HOME)
    assert refused is None
    ex = MissionExecutor()
    ex.load(ok)
    ex.current = 1
    ex._walk(_Here)
    assert ex.current == 2 + k  # the first DO_JUMP flies on to the waypoint after the loop
    ex.current = 3 + k
    t0 = time.perf_counter()
    ex._walk(_Here)
    peeked = ex._peek(3 + k)
    assert time.perf_counter() - t0 < 0.05
    assert ex.current == len(ok) and peeked is None  # given up as PX4 gives up: the mission ends there


def test_nested_jumps_still_fly_their_repeats():
    """A loop of two waypoints repeated twice: the bound leaves ordinary DO_JUMPs alone."""
    ok, refused = parse_mission([_wp(0, 5), _wp(1, 10), _jump(2, 0, 2), _wp(3, 15)], DEFAULT_HOME)
    assert refused is None
    ex = MissionExecutor()
    ex.load(ok)
    order = []
    for _ in range(8):
        ex._walk(_Here)
        if ex.current >= len(ok):
            break
        order.append(ex.current)
        ex.current += 1
    assert order == [0, 1, 0, 1, 0, 1, 3]


def _fly(items, seconds, dt=0.001):
    """The executor with a vehicle that is always on its reference → the reference at every tick."""
    from flightcore.control.trajectories import Hover
    from flightcore.nav.settings import FlightSettings
    from flightmath.state import MeasuredState

    ex, s, ref, out, t = MissionExecutor(), FlightSettings(), Hover(0.0, 0.0, 3.0, 0.0), [], 0.0
    ex.load(tuple(items))
    while t < seconds and not ex.complete:
        r = ref.at(t)
        new, _ = ex.update(t, MeasuredState(r.x_m, r.y_m, r.z_m, r.vx_mps, r.vy_mps, r.vz_mps, 0, 0, r.yaw_rad, 0, 0,
                                            0), r, False, s)
        ref = new if new is not None else ref
        out.append(ref.at(t))
        t += dt
    return out


def test_a_turn_after_a_short_leg_from_rest_stays_within_mpc_acc_hor():
    """Wp 1 → wp 2 is 2 m from a stop, then a straight 26 m on: the turn's speed at wp 2 (PX4's corner speed, 4 m/s)
    cannot be reached in 2 m, and Line.plan's too-short case reached it anyway at 16 m/s² (MPC_ACC_HOR is 3)."""
    from flightcore.nav.mission import MissionItem as I

    refs = _fly([I("waypoint", (2.0, 0.0), 3.0), I("waypoint", (2.0, 0.5), 3.0), I("waypoint", (4.0, 0.5), 3.0),
                 I("waypoint", (30.0, 0.5), 3.0)], 20.0)
    assert max(math.hypot(r.ax_mps2, r.ay_mps2) for r in refs) <= 3.0 + 1e-6


def test_a_plan_fence_or_rally_value_beyond_float32_is_refused_by_name_not_crashing_the_upload():
    """A circle radius or rally altitude of 1e39 was read, then MISSION_ITEM_INT's float32 could not pack it:
    `flightstack fly` and the page died mid-upload with OverflowError instead of naming the field."""
    import json

    import pytest

    from groundtools.planfile import parse_plan

    def plan(geofence=None, rally=None):
        doc = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
               "mission": {"version": 2, "items": [], "plannedHomePosition": [47.397742, 8.545594, 488.0],
                           "firmwareType": 12, "vehicleType": 2},
               "geoFence": geofence or {"version": 2, "polygons": [], "circles": []},
               "rallyPoints": rally or {"version": 2, "points": []}}
        return json.dumps(doc)

    huge = {"version": 2, "circles": [{"version": 1, "inclusion": True,
                                       "circle": {"center": [47.3977, 8.5456], "radius": 1e39}}]}
    with pytest.raises(ValueError, match=r"geoFence.circles\[0\].circle.radius"):
        parse_plan(plan(geofence=huge))
    with pytest.raises(ValueError, match=r"rallyPoints.points\[0\]\[2\]"):
        parse_plan(plan(rally={"version": 2, "points": [[47.3977, 8.5456, 1e39]]}))
    ok = parse_plan(plan(geofence={"version": 2, "circles": [{"version": 1, "inclusion": True, "circle": {
        "center": [47.3977, 8.5456], "radius": 3.0e38}}]}))
    mav = M.MAVLink(None)
    for it in ok.fence:  # what is read packs
        M.MAVLink_mission_item_int_message(1, 1, 0, it.frame, it.command, 0, 1, it.param1, it.param2, it.param3,
                                           it.param4, it.x, it.y, it.z, 1).pack(mav)


def test_a_follow_target_jumping_1_km_is_chased_within_mpc_xy_vel_max_and_mpc_acc_hor():
    """The target filter's rate was fed to the controllers unbounded: a fix 1 km away asked 370 m/s of the
    reference, and the in-process vehicle flew 138 m/s and 1 km past the target. PX4's position control keeps
    FlightTaskAutoFollowTarget's setpoints within MPC_XY_VEL_MAX (12 m/s) and MPC_ACC_HOR."""
    from flightcore.nav.follow import FollowSettings, FollowTarget, TargetFix, TargetTrack

    track, fs, dt = TargetTrack(), FollowSettings(), 0.02
    track.take(TargetFix(0.0, (10.0, 0.0, 0.0), (0.0, 0.0, 0.0)), fs.responsiveness)
    follow = FollowTarget(track, (2.0, 0.0, 8.0), 0.0, 0.0)
    t, here, v_prev, worst_v, worst_a = 0.0, (2.0, 0.0, 8.0), None, 0.0, 0.0
    while t < 14.0:  # the chase (its arrival, the course turning over at the stop, is another matter)
        if t >= 2.0:
            track.take(TargetFix(t, (1000.0, 0.0, 0.0), (0.0, 0.0, 0.0)), fs.responsiveness)
        r = follow.step(t, dt, here, 0.0, fs).at(t)
        here = (r.x_m, r.y_m, r.z_m)  # a vehicle on its reference
        v = (r.vx_mps, r.vy_mps)
        worst_v = max(worst_v, math.hypot(*v))
        if v_prev is not None:
            worst_a = max(worst_a, math.hypot(v[0] - v_prev[0], v[1] - v_prev[1]) / dt)
        v_prev, t = v, t + dt
    assert worst_v <= 12.0 + 1e-6 and worst_a <= 3.0 + 1e-6, (worst_v, worst_a)


def test_a_mission_resumed_with_an_roi_turns_the_nose_from_where_it_points_not_in_one_step():
    """The ROI turn was begun once per ROI: after a pause (HOLD, an orbit) that turned the nose, the resumed
    mission's reference yaw jumped straight back to the ROI bearing in one tick."""
    from flightcore.control.trajectories import Hover
    from flightcore.nav.mission import MissionItem as I
    from flightcore.nav.settings import FlightSettings
    from flightmath.state import MeasuredState

    def state(r):
        return MeasuredState(r.x_m, r.y_m, r.z_m, r.vx_mps, r.vy_mps, r.vz_mps, 0, 0, r.yaw_rad, 0, 0, 0)

    ex, s, ref, t = MissionExecutor(), FlightSettings(), Hover(0.0, 0.0, 3.0, 0.0), 0.0
    ex.load((I("roi", (0.0, 50.0), 0.0), I("waypoint", (40.0, 0.0), 3.0), I("waypoint", (40.0, 40.0), 3.0)))
    while t < 8.0:
        r = ref.at(t)
        new, _ = ex.update(t, state(r), r, False, s)
        ref, t = new or ref, t + 0.001
    r = ref.at(t)
    held = Hover(r.x_m, r.y_m, r.z_m, r.yaw_rad + 1.5)  # paused, and the nose turned 1.5 rad meanwhile
    t += 10.0
    ex.resume()
    new, _ = ex.update(t, state(held.at(t)), held.at(t), False, s)
    assert abs(math.remainder(new.at(t).yaw_rad - held.at(t).yaw_rad, 2 * math.pi)) < 1e-6
    assert abs(math.remainder(new.at(t + 0.02).yaw_rad - held.at(t).yaw_rad, 2 * math.pi)) < 0.02


def test_the_page_draws_only_the_fence_and_rally_points_the_vehicle_accepted(monkeypatch):
    """The page drew a loaded .plan's fence before it was uploaded: one the vehicle refused (a self-crossing polygon,
    its old fence kept) was drawn as the vehicle's. Now the link records each list once its upload is accepted."""
    from gcs import commands
    from groundtools.missionclient import MissionError
    from groundtools.planfile import Mission
    from groundtools.planfile import MissionItem as Item

    fence = [Item(M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_FRAME_GLOBAL_INT, 50.0, x=473977000, y=85456000)]
    rally = [Item(M.MAV_CMD_NAV_RALLY_POINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x=473977000, y=85456000, z=10.0)]
    refused_type = []

    class Client:
        def __init__(self, conn, sysid, observer=None, mission_type=0):
            self.mission_type = mission_type

        def upload(self, items):
            if self.mission_type in refused_type:
                raise MissionError("refused: MAV_MISSION_ERROR")

    monkeypatch.setattr(commands, "MissionClient", Client)
    link = commands.VehicleLink.__new__(commands.VehicleLink)
    link.sysid, link.conn, link.plan_shown, link.said = 1, None, ((), ()), []
    link.say, link._observe = link.said.append, None
    plan = Mission([], fence=fence, rally=rally, has_fence_rally=True)
    link._do_mission([], "a.plan", plan)
    assert link.plan_shown == (fence, rally)
    refused_type.append(M.MAV_MISSION_TYPE_FENCE)
    link._do_mission([], "b.plan", Mission([], fence=fence[:0], rally=rally[:0], has_fence_rally=True))
    assert link.plan_shown == (fence, rally)  # refused: what the vehicle keeps is still drawn


def test_the_jump_check_of_a_2000_item_mission_is_linear_not_a_second_on_the_tick():
    """A chain of 1999 DO_JUMPs, each to the next, then a waypoint: check_jumps walked each jump's chain afresh
    (O(n²)), 1.05 s of the core loop's time for the upload's last ACK."""
    items = [_jump(i, i + 1, 1) for i in range(1999)] + [_wp(1999, 5)]
    t0 = time.perf_counter()
    ok, refused = parse_mission(items, DEFAULT_HOME)
    assert refused is None and time.perf_counter() - t0 < 0.2
    _, refused = parse_mission(items[:-1] + [_jump(1999, 1000, 1)], DEFAULT_HOME)  # closed into a loop: refused
    assert refused is not None and refused.result == M.MAV_MISSION_INVALID


def test_mission_set_current_onto_a_do_jump_lands_on_its_target_as_px4s_go_to_item():
    """MISSION_SET_CURRENT onto a DO_JUMP left `current` (and MISSION_CURRENT) on the jump, which PX4 never shows:
    PX4's goToItem takes the jump (its counter counts) and goes to its target."""
    ok, _ = parse_mission([_wp(0, 5), _wp(1, 10), _jump(2, 0, 1), _wp(3, 15)], DEFAULT_HOME)
    ex = MissionExecutor()
    ex.load(ok)
    assert ex.set_current(2) and ex.current == 0 and ex._jumps == {2: 1}
    assert ex.set_current(2) and ex.current == 3  # spent: on past it
    ok, _ = parse_mission([_wp(0, 5), _jump(1, 0, 0)], DEFAULT_HOME)
    ex.load(ok)
    assert not ex.set_current(1) and ex.current == 0  # nothing after it: refused, nothing changed
