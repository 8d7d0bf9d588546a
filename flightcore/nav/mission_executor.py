"""The mission executor: flies checked mission items (flightcore.nav.mission) one after another, as PX4's navigator
(src/modules/navigator/mission.cpp, mission_block.cpp) and its auto flight task fly them.

Waypoints are flown through (flightcore.nav.mission_path): a waypoint with no hold time followed by another
position item is passed inside its acceptance radius at the corner speed PX4 gives the turn, on a path whose
position, velocity and acceleration are continuous (the NTSMC needs ÿ_ref), with |a| ≤ MPC_ACC_HOR and
|jerk| ≤ MPC_JERK_AUTO on the straight parts. The vehicle stops where PX4 stops: a hold time, the last position
item, a loiter, a delay, a land, or a turn PX4's rule flies at (almost) no speed. A fly-through waypoint counts as
reached once the vehicle is within its acceptance radius (the item's or NAV_ACC_RAD, and NAV_MC_ALT_RAD) on the
turn, or when the turn ends; a stop when its leg has ended and the vehicle is within them.

Items without a position take effect as they come, as PX4's do: DO_CHANGE_SPEED, DO_SET_ROI_LOCATION /
DO_SET_ROI_NONE (the nose points at the ROI while flying), DO_SET_HOME (`home_request`, taken by the commander),
DO_LAND_START (a marker: `land_start_index()`), and DO_JUMP with PX4's counter (mission_base.cpp
getNonJumpItem: a jump whose count is below its repeat count adds one and goes to its target, else the mission
goes on after it; the counters start from 0 with each new mission or restart, and MISSION_CURRENT never shows
a DO_JUMP). NAV_LOITER_UNLIM holds for ever (it is never reached, as in PX4); NAV_DELAY holds for its time.

Started armed on the ground, a mission whose current item is not a take-off climbs to MIS_TAKEOFF_ALT
first (as PX4 does). A LAND item descends until the commander detects the touchdown; an RTL item hands
over to the RTL mode. The executor knows nothing of MAVLink: it reports reached items in `reached` and the
item it is on in `current`, and the MAVLink face turns them into MISSION_ITEM_REACHED and MISSION_CURRENT.
"""

from __future__ import annotations

import math
from collections import deque

from flightcore.control.trajectories import Hover, Transition
from flightcore.nav import mission_path as P
from flightmath.frames import wrap_pi
from flightmath.state import MeasuredState
from flightproto.mission_state import MissionState

LAND_BELOW_M = -0.3  # aim under the ground so the touchdown is firm; the land detector ends it
_INSTANT = ("speed", "roi", "roi_none", "set_home", "land_start", "jump")
_THROUGH_INTO = ("waypoint", "loiter", "loiter_unlim", "land")  # what a waypoint may be flown through toward
MAX_JUMP_ITERATION = 10  # PX4's MissionBase::MAX_JUMP_ITERATION: jumps read in a row before it gives up
_MAX_WALK = 11  # instant items walked per mission item, at most, between two items that fly


def leg(start, end, t0: float, h_speed: float, v_speed: float, yaw: float, yaw_end: float | None = None):
    """A rest-to-rest transition whose horizontal and vertical peak speeds stay within the two limits."""
    hd = math.hypot(end[0] - start[0], end[1] - start[1])
    vd = abs(end[2] - start[2])
    turn = 0.0 if yaw_end is None else abs(wrap_pi(yaw_end - yaw))
    duration = max(0.1, 1.875 * hd / h_speed, 1.875 * vd / v_speed, 1.875 * turn / 0.8)
    return Transition(tuple(start), tuple(end), t0, duration, yaw, yaw_end)


def _limits(s):
    """PX4's MPC_ACC_HOR, MPC_JERK_AUTO, MPC_XY_TRAJ_P from the settings when they carry them, else PX4's defaults."""
    return (getattr(s, "acc_hor_mps2", P.MPC_ACC_HOR), getattr(s, "jerk_auto_mps3", P.MPC_JERK_AUTO),
            getattr(s, "xy_traj_p", P.MPC_XY_TRAJ_P))


class MissionExecutor:
    def __init__(self):
        self.items: tuple = ()
        self.reached: deque[int] = deque()
        self.fly_through = True  # False: stop at every waypoint (the stop-and-go of bench/bench_mission_flythrough.py)
        self.load(())

    def load(self, items: tuple) -> None:
        """A new mission: it starts again from its first item, its jump counters at 0."""
        self.items = tuple(items)
        self.current = 0
        self.started = False
        self.complete = False
        self.landing = False
        self._phase: str | None = None
        self._speed: float | None = None
        self._until = 0.0
        self._jumps: dict[int, int] = {}  # DO_JUMP item → jumps done
        self._entry = None  # (Path, Corner, previous waypoint): the turn the next leg begins with
        self.roi: tuple | None = None
        self._roi_blend = None  # the RoiYaw of the turn toward it: the next leg goes on with it
        self.home_request: tuple | None = None  # DO_SET_HOME: where home is to be (NWU), for the commander

    def land_start_index(self) -> int | None:
        """The first DO_LAND_START item (where a mission landing begins, for RTL_TYPE), or None."""
        return next((i for i, it in enumerate(self.items) if it.kind == "land_start"), None)

    def mission_landing(self) -> tuple[float, float, float] | None:
        """Where the mission's landing after its DO_LAND_START touches down (NWU, on the ground), for
        flightcore.nav.rally's `mission_landing`; None without a DO_LAND_START or a positioned NAV_LAND after it."""
        start = self.land_start_index()
        if start is None:
            return None
        land = next((it for it in self.items[start:] if it.kind == "land"), None)
        return None if land is None or land.xy is None else (land.xy[0], land.xy[1], 0.0)

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        jumps = dict(self._jumps)
        for _ in range(MAX_JUMP_ITERATION):  # onto a DO_JUMP: taken now, as PX4's goToItem (getNonJumpItem) takes it
            item = self.items[seq] if seq < len(self.items) else None
            if item is None or item.kind != "jump":
                break
            done = jumps.get(seq, 0)
            jumps[seq], seq = (done + 1, item.jump_to) if done < item.repeat else (done, seq + 1)
        if seq >= len(self.items) or self.items[seq].kind == "jump":
            return False  # PX4: no item after the jumps (or too many in a row): refused
        self._jumps = jumps
        self.current, self.complete, self._phase, self.landing, self._entry = seq, False, None, False, None
        self._roi_blend = None  # the ROI turn begins again from the heading flown then
        return True

    def resume(self) -> None:
        """Mission mode entered: plan the current item again from where the vehicle is; a finished mission
        starts over."""
        if self.complete:
            self.load(self.items)
        self._phase, self.landing, self._entry = None, False, None
        self._roi_blend = None  # the nose turns to the ROI again from where it points now (it was held or orbited)

    def mission_state(self, in_mission_mode: bool) -> MissionState:
        if not self.items:
            return MissionState.NO_MISSION
        if self.complete:
            return MissionState.COMPLETE
        if not self.started:
            return MissionState.NOT_STARTED
        return MissionState.ACTIVE if in_mission_mode else MissionState.PAUSED

    def update(self, t: float, state: MeasuredState, ref_now, landed: bool, settings):
        """One commander step in mission mode → (new reference or None, "rtl" or None)."""
        if self.complete or not self.items:
            return None, None
        if self._phase is None:
            self.started = True
            return self._plan(t, state, ref_now, landed, settings)
        s = settings
        if self._phase == "climb":
            if t >= self._until and abs(state.z_m - self._target[2]) <= s.altitude_radius_m:
                self._phase = None
                return self._plan(t, state, self._leg.at(t), False, settings)
            return None, None
        if self._phase == "through":
            turn_start = self._path.start_of(self._corner)
            if t >= turn_start and self._near(state, self._target, self._radius, s) or t >= self._path.end_s:
                self.reached.append(self.current)
                self._entry = (self._path, self._corner, self._target)
                self.current += 1
                return self._plan(t, state, ref_now, False, settings)
            return None, None
        if self._phase == "fly":
            if t >= self._until and self._near(state, self._target, self._radius, s):
                if self.items[self.current].kind == "loiter_unlim":
                    self._phase, self._until = "hold", math.inf  # PX4: never reached
                    return None, None
                self.reached.append(self.current)
                self._phase, self._until = "hold", t + self._hold
            return None, None
        if self._phase in ("hold", "delay"):
            if t >= self._until:
                if self._phase == "delay":
                    self.reached.append(self.current)
                self.current += 1
                return self._plan(t, state, ref_now, landed, settings)
            return None, None
        if self._phase == "approach":
            if t >= self._until:
                self._phase, self.landing = "descend", True
                x, y, z = self._target
                return leg((x, y, z), (x, y, LAND_BELOW_M), t, 1.0, s.land_speed_mps, ref_now.yaw_rad), None
            return None, None
        if self._phase == "descend" and landed:
            self.reached.append(self.current)
            self.landing = False
            self._finish()
        return None, None

    # --- the items without a position -----------------------------------------------------------------

    def _walk(self, state) -> None:
        """Apply the instant items from `current` on, following DO_JUMPs with their counters, up to the next item
        that flies (or the end). Bounded as PX4's getNonJumpItem is (MAX_JUMP_ITERATION jumps in a row), and to
        _MAX_WALK instant items: a loop of jumps that flies nothing for thousands of repeats would otherwise run in
        one tick (PX4 takes one item per navigator cycle); past either bound the mission ends there."""
        in_a_row = 0
        for _ in range(_MAX_WALK * len(self.items) + 1):
            if self.current >= len(self.items) or self.items[self.current].kind not in _INSTANT:
                return
            i, item = self.current, self.items[self.current]
            if item.kind == "jump":
                in_a_row += 1
                if in_a_row > MAX_JUMP_ITERATION:
                    break
                done = self._jumps.get(i, 0)
                if done < item.repeat:
                    self._jumps[i] = done + 1
                    self.current = item.jump_to
                else:
                    self.current += 1
                continue  # PX4 reports no MISSION_ITEM_REACHED for a jump
            in_a_row = 0
            if item.kind == "speed":
                self._speed = item.speed_mps  # None: back to the cruise speed
            elif item.kind == "roi":
                self.roi = (item.xy[0], item.xy[1], item.z)
            elif item.kind == "roi_none":
                self.roi, self._roi_blend = None, None
            elif item.kind == "set_home":
                self.home_request = (state.x_m, state.y_m, 0.0) if item.use_current else (*item.xy, item.z)
            self.reached.append(i)
            self.current += 1
        self.current = len(self.items)  # a bound was hit: nothing flies from here

    def _peek(self, start: int):
        """The next item that flies from `start` on, as `_walk` would find it (counters read, not changed); None
        when the mission ends first."""
        i, jumps, in_a_row = start, dict(self._jumps), 0
        for _ in range(_MAX_WALK * len(self.items) + 1):
            if i >= len(self.items):
                return None
            item = self.items[i]
            if item.kind not in _INSTANT:
                return item
            in_a_row = in_a_row + 1 if item.kind == "jump" else 0
            if in_a_row > MAX_JUMP_ITERATION:
                return None
            if item.kind == "jump" and jumps.get(i, 0) < item.repeat:
                jumps[i] = jumps.get(i, 0) + 1
                i = item.jump_to
            else:
                i += 1
        return None

    # --- planning -------------------------------------------------------------------------------------

    def _plan(self, t, state, ref_now, landed, s):
        entry, self._entry = self._entry, None
        here = (ref_now.x_m, ref_now.y_m, ref_now.z_m) if not landed else (state.x_m, state.y_m, max(state.z_m, 0.0))
        yaw = ref_now.yaw_rad if not landed else state.yaw_rad
        self._walk(state)
        if self.current >= len(self.items):
            self._finish()
            return self._roi_yaw(Hover(*here, yaw), t, yaw) if entry is None else \
                self._stop_after(entry, t, s, yaw), None
        item = self.items[self.current]
        if landed and item.kind not in ("takeoff", "land", "rtl"):
            return self._climb(t, here, max(s.takeoff_alt_m, 0.5), yaw, s), None
        if item.kind == "takeoff":
            if landed or here[2] < item.z - s.altitude_radius_m:
                self._target = (here[0], here[1], item.z)
                self._leg = leg(here, self._target, t, 1.0, s.climb_speed_mps, yaw, item.yaw_rad)
                self._phase, self._until, self._radius, self._hold = "fly", self._leg.t0 + self._leg.duration, \
                    math.inf, 0.0
                return self._leg, None
            self.reached.append(self.current)  # already at or above its altitude: a take-off in the air is done
            self.current += 1
            return self._plan(t, state, ref_now, landed, s)
        if item.kind == "rtl":
            self.reached.append(self.current)
            self._finish()
            return None, "rtl"
        if item.kind == "delay":
            self._phase, self._until = "delay", t + item.hold_s
            return (self._roi_yaw(Hover(*here, yaw), t, yaw) if entry is None else
                    self._stop_after(entry, t, s, yaw)), None
        if item.kind == "land":
            if landed:
                self.reached.append(self.current)
                self._finish()
                return None, None
            start = entry[1].exit if entry else here
            xy = item.xy or start[:2]
            self._target = (xy[0], xy[1], start[2])
            path = self._leg_to(t, here, yaw, entry, self._target, item.yaw_rad, None, s)
            self._phase, self._until = "approach", path.end_s
            return path, None  # PX4 (MissionBase): no ROI heading on a LAND item
        # waypoint, loiter, loiter_unlim
        start = entry[1].exit if entry else here
        xy = item.xy or start[:2]
        z = start[2] if item.z is None else item.z
        self._target = (xy[0], xy[1], z)
        self._radius = item.radius_m if item.radius_m is not None else s.acceptance_radius_m
        self._hold = item.hold_s
        nxt = self._next_target(item) if item.kind == "waypoint" and item.hold_s == 0.0 else None
        path = self._leg_to(t, here, yaw, entry, self._target, item.yaw_rad, nxt, s)
        self._path = path
        if isinstance(path.segments[-1], P.Corner):
            self._phase, self._corner = "through", path.segments[-1]
        else:
            self._phase, self._until = "fly", path.end_s
        return self._roi_yaw(path, t, yaw), None

    def _next_target(self, item):
        """Where the vehicle goes after this waypoint, if it may fly through it toward there, with that item's yaw
        (None: toward it); else None."""
        if not self.fly_through:
            return None
        nxt = self._peek(self.current + 1)
        if nxt is None or nxt.kind not in _THROUGH_INTO:
            return None
        x, y, z = self._target
        xy = nxt.xy or (x, y)
        return (xy[0], xy[1], z if nxt.kind == "land" or nxt.z is None else nxt.z), nxt.yaw_rad

    def _leg_to(self, t, here, yaw, entry, target, yaw_end, nxt, s):
        """The Path from the entry turn (or from rest `here`) to `target`: ending in a turn toward `nxt` (a point and
        its item's yaw) when PX4 would fly through, else at rest on `target`. Yaw: the item's, or, when it has none,
        toward the waypoint (PX4's MPC_YAW_MODE 0, FlightTaskAuto: not inside the acceptance radius), and toward the
        next one from the turn on, where PX4's navigator switches to it."""
        acc, jerk, traj_p = _limits(s)
        cruise, climb = self._cruise(s), s.climb_speed_mps
        if entry is not None:
            old, corner, prev = entry
            t0, start, v0 = old.start_of(corner), corner.exit, math.sqrt(sum(c * c for c in corner.exit_velocity))
            segments, line_t0, prev_point = [corner], t0 + corner.duration, prev
            yaw_plan = old.yaw.since(t) if isinstance(old.yaw, P.YawPlan) else P.YawPlan.hold(t, yaw)
        else:
            t0, start, v0, segments, line_t0, prev_point = t, here, 0.0, [], t, here
            yaw_plan = P.YawPlan.hold(t, yaw)
        radius = self._radius if self.items[self.current].kind != "land" else s.acceptance_radius_m
        heading = yaw_end if yaw_end is not None else P.bearing(start, target, radius)
        yaw_plan = yaw_plan.then(line_t0, heading)
        if math.dist(start, target) < 1e-3:
            return P.Path.of(t0, segments + [_Still(target)], yaw_plan)
        u_in, _ = P._unit(start, target)
        corner = None
        if nxt is not None and math.dist(target, nxt[0]) > 1e-3:
            point, next_yaw = nxt
            u_out, n_out = P._unit(target, point)
            v_xy = P.corner_speed(prev_point, target, point, self._radius, cruise, acc, jerk, traj_p)
            v = min(P.line_speed_limit(u_in, v_xy, climb), P.line_speed_limit(u_out, v_xy, climb))
            d = min(self._radius, 0.45 * math.dist(start, target), 0.45 * n_out)
            v = P.reachable_speed(v0, v, math.dist(start, target) - d, acc, jerk)
            if v >= P.MIN_CORNER_SPEED_MPS and d > 0.05:
                corner = P.Corner.plan(target, u_in, u_out, d, v)
        vmax = P.line_speed_limit(u_in, cruise, climb)
        if corner is None:
            return P.Path.of(t0, segments + [P.Line.plan(start, target, v0, 0.0, vmax, acc, jerk)], yaw_plan)
        line = P.Line.plan(start, corner.entry, v0, math.sqrt(sum(c * c for c in corner.exit_velocity)), vmax, acc,
                           jerk)
        turn_t0 = line_t0 + line.duration
        yaw_plan = yaw_plan.then(turn_t0, next_yaw if next_yaw is not None else P.bearing(target, point))
        return P.Path.of(t0, segments + [line, corner], yaw_plan)

    def _stop_after(self, entry, t, s, yaw):
        """Hold still after an entry turn that leads nowhere now (the mission changed under it): brake on its line."""
        old, corner, _ = entry
        acc, jerk, _ = _limits(s)
        v0 = math.sqrt(sum(c * c for c in corner.exit_velocity))
        u = tuple(c / v0 for c in corner.exit_velocity)
        brake = P.ramp_distance(v0, 0.0, acc, jerk)
        end = tuple(p + brake * c for p, c in zip(corner.exit, u, strict=True))
        return P.Path.of(old.start_of(corner), [corner, P.Line.plan(corner.exit, end, v0, 0.0, v0, acc, jerk)],
                         old.yaw)

    def _roi_yaw(self, ref, t, yaw):
        """`ref` with the nose toward the ROI, if one is set; the turn toward it is begun once per ROI."""
        if self.roi is None:
            return ref
        if self._roi_blend is None or self._roi_blend.roi != self.roi:
            self._roi_blend = P.RoiYaw.start(ref, self.roi, t, yaw)
        else:
            self._roi_blend = self._roi_blend.over(ref)
        return self._roi_blend

    def _climb(self, t, here, alt, yaw, s):
        self._target = (here[0], here[1], alt)
        self._leg = leg(here, self._target, t, 1.0, s.climb_speed_mps, yaw)
        self._phase, self._until = "climb", self._leg.t0 + self._leg.duration
        return self._leg

    def _cruise(self, s) -> float:
        return self._speed or s.cruise_speed_mps

    @staticmethod
    def _near(state, target, radius, s) -> bool:
        return (math.hypot(state.x_m - target[0], state.y_m - target[1]) <= radius
                and abs(state.z_m - target[2]) <= s.altitude_radius_m)

    def _finish(self) -> None:
        self.complete, self._phase = True, "done"


class _Still:
    """A zero-length stop (the leg's target is where it starts)."""

    __slots__ = ("point",)
    duration = 0.0

    def __init__(self, point):
        self.point = tuple(point)

    def at(self, t):
        return self.point, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
