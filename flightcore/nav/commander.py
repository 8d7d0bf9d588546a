"""The commander: arming, modes and what each mode flies, as a table of pure rules plus a thin stateful shell.

`decide(status, request, conditions) -> Decision` is the table (a state machine is a table): one rule per
request, each a pure function that accepts or refuses with a reason a person can read. `Commander` applies
decisions, turns modes into reference trajectories, runs the events of flight itself (take-off reached,
touchdown, auto-disarm), drains the battery and evaluates the failsafes (flightcore.nav.failsafes), all on the
simulator's clock. What it says goes out as `Event`s (text and MAVLink severity) through `on_event`.

A core that (re)starts while the vehicle is flying — its first state after a (re)start of the clock is airborne
(`airborne_at_start`: higher than LANDED_Z_M above the ground, or faster than LANDED_VZ_MPS) — takes over in the
air instead of cutting the motors: armed, flying, holding where it is (AUTO.LOITER), announced; then it holds or
lands as COM_TAKEOVER_ACT says. PX4 once had this (ARMING_STATE_IN_AIR_RESTORE: its IO co-processor kept the
motors running through a main-processor reboot and re-armed it); today's PX4 boots disarmed whatever it finds.

Rules follow PX4 where clients depend on them: arming and disarming are idempotent (MAVSDK retries); arming
needs the vehicle landed and its pre-arm checks passing unless forced; disarming in the air needs force;
take-off needs an armed, landed vehicle; a mode a vehicle cannot fly now is refused, not half entered.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import NamedTuple

from flightcore.control.trajectories import Hover, Transition
from flightcore.nav import failsafes, geofence, rally
from flightcore.nav import orbit as orbits
from flightcore.nav.battery import Battery
from flightcore.nav.braking import Braking, brake_from, move_from
from flightcore.nav.failures import Failures
from flightcore.nav.follow import FollowTarget, TargetFix, TargetTrack, follow_settings
from flightcore.nav.mission_executor import MissionExecutor
from flightcore.nav.offboard import offboard_reference
from flightcore.nav.settings import FlightSettings
from flightcore.nav.sticks import CENTRED, AttitudeSticks, PositionSticks, Sticks, stick_limits
from flightmath.airframe import Airframe
from flightmath.state import MeasuredState
from flightproto.modes import PX4_NAMES, Mode
from flightproto.statustext import Severity

LANDED_Z_M = 0.10  # the ground plane is z = 0 of the local frame (home)
LANDED_VZ_MPS = 0.15
LANDED_HOLD_S = 0.5  # that long still on the ground → landed
# Any other mode (PX4's MulticopterLandDetector): landed after LNDMC_TRIG_TIME on the ground slower than
# LNDMC_XY_VEL_MAX with the thrust under this share of hover's. PX4's low thrust is 30 % of the way from
# MPC_THR_MIN to the hover thrust; its integrator winds the thrust down there, ours stay at 0.4-0.7 of hover
# pressed on the ground (NTSMC 0.69, px4pid 0.4), and hovering reads 1.0 ± 0.3 (never 1 s below 0.85).
LNDMC_TRIG_TIME_S = 1.0
LNDMC_XY_VEL_MAX_MPS = 1.5
LOW_THRUST_SHARE = 0.85
AIRBORNE_Z_M = 0.30
TAKEOFF_REACHED_M = 0.15
MAX_CHANGE_SPEED_MPS = 20.0
STILL_MPS, STILL_MPS2 = 0.2, 0.5  # slower than this, a mode holds where it is without a braking reference
STOPPED = (0.0, 0.0, 0.0, 0.0)
TAKEOVER_HOLD, TAKEOVER_LAND = 0, 1  # COM_TAKEOVER_ACT
STICK_MODES = (Mode.POSCTL, Mode.ALTCTL, Mode.STABILIZED)  # flown by MANUAL_CONTROL (flightcore.nav.sticks)


class Event(NamedTuple):
    """Something the commander says: a STATUSTEXT on MAVLink, an event record on zenoh, a line on stderr."""

    text: str
    severity: Severity = Severity.INFO


@dataclass(frozen=True, slots=True)
class Status:
    armed: bool = False
    mode: Mode = Mode.AUTO_LOITER
    landed: bool = True


@dataclass(frozen=True, slots=True)
class Conditions:
    prearm_errors: tuple[str, ...] = ()
    has_mission: bool = False
    mission_invalid: str = ""  # why the stored mission may not be flown: PX4's feasibility check failing on it
    offboard_ok: bool = False
    manual_ok: bool = False  # MANUAL_CONTROL heard within COM_RC_LOSS_T (ALTCTL and STABILIZED need it, as PX4)
    throttle: float = 0.0  # the last MANUAL_CONTROL's throttle stick [-1, 1] (arming checks it while manual_ok)


# --- requests -----------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Arm:
    force: bool = False


@dataclass(frozen=True, slots=True)
class Disarm:
    force: bool = False


@dataclass(frozen=True, slots=True)
class Takeoff:
    altitude_m: float | None = None  # None: the MIS_TAKEOFF_ALT default


@dataclass(frozen=True, slots=True)
class SetMode:
    mode: Mode


@dataclass(frozen=True, slots=True)
class Reposition:
    """Fly to a point (NWU, m) and hold there (DO_REPOSITION); speed None: the cruise speed."""

    point: tuple[float, float, float]
    yaw_rad: float | None = None
    speed_mps: float | None = None


@dataclass(frozen=True, slots=True)
class Orbit:
    """DO_ORBIT (and mode ORBIT entered by DO_SET_MODE, all None): circle a centre (flightcore.nav.orbit). None
    keeps what the orbit flies now, or, entering it, PX4's start (1 m clockwise at 1 m/s about where the vehicle
    is, MC_ORBIT_YAW_MOD's yaw). `radius_m` is signed as MAVLink's: > 0 clockwise seen from above."""

    radius_m: float | None = None
    velocity_mps: float | None = None
    yaw_behaviour: int | None = None  # ORBIT_YAW_BEHAVIOUR; 5 (UNCHANGED) as None
    center_xy: tuple[float, float] | None = None  # NWU, m
    center_z: float | None = None


@dataclass(frozen=True, slots=True)
class SetHome:
    """DO_SET_HOME: home at `point` (NWU, m), kept through the next arming as PX4 keeps a home set by hand; None:
    where the vehicle is now (and set again at arming, as usual)."""

    point: tuple[float, float, float] | None = None


@dataclass(frozen=True, slots=True)
class ChangeSpeed:
    """DO_CHANGE_SPEED: the cruise speed of this flight until the mode changes (PX4's navigator resets it when a
    mode is entered); None: back to MPC_XY_CRUISE. The stored parameter is left alone."""

    speed_mps: float | None


@dataclass(frozen=True, slots=True)
class Decision:
    status: Status
    accepted: bool
    reason: str = ""
    action: str | None = None  # what the new mode must fly: "takeoff", "hold", "land", "rtl"


def _arm(s: Status, r: Arm, c: Conditions) -> Decision:
    if s.armed:
        return Decision(s, True, "already armed")
    if not r.force and not s.landed:
        return Decision(s, False, "arming refused: not landed")
    if not r.force and c.prearm_errors:
        return Decision(s, False, "arming refused: pre-arm check failed: " + "; ".join(c.prearm_errors))
    if not r.force and c.manual_ok and s.mode in STICK_MODES:  # PX4's Commander::arm (throttle > 0.2, < -0.8)
        if s.mode is Mode.STABILIZED and c.throttle >= -0.8:
            return Decision(s, False, "Arming denied: high throttle")
        if s.mode is not Mode.STABILIZED and c.throttle > 0.2:
            return Decision(s, False, "Arming denied: throttle above center")
    mode = Mode.AUTO_LOITER if s.mode in (Mode.AUTO_LAND, Mode.AUTO_RTL, Mode.AUTO_TAKEOFF) else s.mode
    action = "mission" if mode is Mode.AUTO_MISSION else "hold"
    return Decision(replace(s, armed=True, mode=mode), True, "armed", action)


def _disarm(s: Status, r: Disarm, c: Conditions) -> Decision:
    if not s.armed:
        return Decision(s, True, "already disarmed")
    if not r.force and not s.landed:
        return Decision(s, False, "disarming refused: in the air (land first, or force it)")
    return Decision(replace(s, armed=False), True, "disarmed")


def _takeoff(s: Status, r: Takeoff, c: Conditions) -> Decision:
    if not s.armed:
        return Decision(s, False, "take-off refused: disarmed (arm first)")
    if not s.landed:
        return Decision(s, False, "take-off refused: already flying")
    if r.altitude_m is not None and not (math.isfinite(r.altitude_m) and 0.0 < r.altitude_m <= 500.0):
        return Decision(s, False, f"take-off refused: altitude {r.altitude_m} m is outside (0, 500]")
    return Decision(replace(s, mode=Mode.AUTO_TAKEOFF), True, "taking off", "takeoff")


def _set_mode(s: Status, r: SetMode, c: Conditions) -> Decision:
    m = r.mode
    name = PX4_NAMES[m]
    if m is Mode.AUTO_TAKEOFF:
        return _takeoff(s, Takeoff(None), c)
    if m in (Mode.AUTO_LOITER, Mode.POSCTL):
        return Decision(replace(s, mode=m), True, f"mode {name}", "hold")
    if m is Mode.AUTO_LAND:
        if not s.armed or s.landed:
            return Decision(replace(s, mode=m), True, f"mode {name} (on the ground)", None)
        return Decision(replace(s, mode=m), True, "landing", "land")
    if m is Mode.AUTO_RTL:
        if not s.armed or s.landed:
            return Decision(s, False, f"mode {name} refused: not flying")
        return Decision(replace(s, mode=m), True, "returning to launch", "rtl")
    if m is Mode.AUTO_MISSION:
        if not c.has_mission:
            return Decision(s, False, f"mode {name} refused: no mission uploaded")
        if c.mission_invalid:  # e.g. a fence uploaded after it that it leaves (PX4 re-checks it then)
            return Decision(s, False, f"mode {name} refused: {c.mission_invalid}")
        return Decision(replace(s, mode=m), True, f"mode {name}", "mission")
    if m is Mode.OFFBOARD:
        if not c.offboard_ok:
            return Decision(s, False, f"mode {name} refused: no offboard setpoints streaming")
        return Decision(replace(s, mode=m), True, f"mode {name}", "offboard")
    if m in (Mode.ALTCTL, Mode.STABILIZED):  # PX4's mode_req_manual_control: no sticks, no stick mode
        if not c.manual_ok:
            return Decision(s, False, f"mode {name} refused: no manual control input (MANUAL_CONTROL)")
        return Decision(replace(s, mode=m), True, f"mode {name}", "sticks")
    if m is Mode.AUTO_FOLLOW_TARGET:  # PX4's follow-target flight task flies from the air (take off first)
        if not s.armed or s.landed:
            return Decision(s, False, f"mode {name} refused: not flying (take off first)")
        return Decision(replace(s, mode=m), True, f"mode {name}", "follow")
    if m is Mode.ORBIT:
        return _orbit(s, Orbit(), c)
    return Decision(s, False, f"mode {name} refused: not flown by this vehicle")


def _reposition(s: Status, r: Reposition, c: Conditions) -> Decision:
    """As PX4 takes DO_REPOSITION (with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE: commander switches to AUTO.LOITER,
    navigator_main.cpp hands the target to Loiter::reposition): from any state, in any mode. Disarmed, only the
    mode changes (Loiter::reposition drops a target while disarmed); armed on the ground, the vehicle takes off
    to the target's height and goes there (FlightTask::_checkTakeoff: a setpoint above the ground is a take-off);
    in the air — during AUTO.TAKEOFF too — it flies there and holds."""
    if not all(math.isfinite(v) for v in r.point) or r.point[2] < 0.0:
        return Decision(s, False, f"reposition refused: target {r.point} is not a point above the ground")
    if r.speed_mps is not None and not (math.isfinite(r.speed_mps) and 0.0 < r.speed_mps <= 30.0):
        return Decision(s, False, f"reposition refused: speed {r.speed_mps} m/s is outside (0, 30]")
    held = replace(s, mode=Mode.AUTO_LOITER)
    if not s.armed:
        return Decision(held, True, "mode AUTO.LOITER (disarmed: the reposition target is dropped)", "hold")
    return Decision(held, True, "repositioning from the ground" if s.landed else "repositioning", "goto")


def _orbit(s: Status, r: Orbit, c: Conditions) -> Decision:
    """PX4's commander switches to ORBIT (NAVIGATION_STATE_ORBIT) for DO_ORBIT; a multicopter flies it in the air."""
    if not s.armed or s.landed:
        return Decision(s, False, "orbit refused: not flying")
    return Decision(replace(s, mode=Mode.ORBIT), True, "orbiting", "orbit")


def _set_home(s: Status, r: SetHome, c: Conditions) -> Decision:
    return Decision(s, True, "home set here" if r.point is None else "home set", "home")


def _change_speed(s: Status, r: ChangeSpeed, c: Conditions) -> Decision:
    v = r.speed_mps
    if v is None:
        return Decision(s, True, "cruise speed back to MPC_XY_CRUISE", "speed")
    if not (math.isfinite(v) and 0.0 < v <= MAX_CHANGE_SPEED_MPS):
        return Decision(s, False, f"change speed: {v} m/s is outside (0, {MAX_CHANGE_SPEED_MPS:g}]")
    return Decision(s, True, f"cruise speed {v:g} m/s until the mode changes", "speed")


RULES: dict[type, Callable[[Status, object, Conditions], Decision]] = {
    Arm: _arm,
    Disarm: _disarm,
    Takeoff: _takeoff,
    SetMode: _set_mode,
    Reposition: _reposition,
    ChangeSpeed: _change_speed,
    Orbit: _orbit,
    SetHome: _set_home,
}


def decide(status: Status, request, conditions: Conditions = Conditions()) -> Decision:
    return RULES[type(request)](status, request, conditions)


# --- the stateful shell -------------------------------------------------------------------------------


class Commander:
    """Applies decisions; `reference` is what the controllers track, `armed` whether the motors may run."""

    def __init__(self, settings: FlightSettings | None = None, on_event: Callable[[Event], None] | None = None,
                 start_requests: tuple = (), airframe: Airframe | None = None,
                 takeover_action: Callable[[], int] | None = None):
        """`start_requests` are asked for at the first update after every (re)start of the clock — `--hover`
        is (Arm(), Takeoff(ALT)), so a restarted simulator gets its take-off again; not when the vehicle is found
        flying then (it is taken over in the air). `settings`: the parameters it flies by
        (FlightSettings.from_params of the vehicle's store); `airframe`: what the battery carries;
        `takeover_action()`: what a take-over in the air does next, TAKEOVER_HOLD or TAKEOVER_LAND (the vehicle's
        COM_TAKEOVER_ACT, read at that moment; default hold)."""
        self.settings = settings or FlightSettings()
        self.on_event = on_event or (lambda event: None)
        self.start_requests = tuple(start_requests)
        self.takeover_action = takeover_action or (lambda: TAKEOVER_HOLD)
        self.airframe = airframe or Airframe()
        self.mission = MissionExecutor()
        self.fence = geofence.NO_FENCE  # the uploaded geofence as flown (set by the mission protocol)
        self.rally_points: tuple = ()  # NWU (x, y, z above home) of the uploaded rally points
        self.failures = Failures()  # injected failures (flightcore.nav.failures); kept over a restart, as PX4's
        self.reset()

    def reset(self) -> None:
        """A (re)started clock: on the ground, disarmed, a full battery, no failsafe latched, no link heard; the
        mission is kept and starts from its first item."""
        self.status = Status()
        self.reference = Hover(0.0, 0.0, 0.0)
        self.home = (0.0, 0.0, 0.0)  # NWU; where the vehicle last armed on the ground (PX4 sets home there)
        self._home_manual = False  # DO_SET_HOME gave it: arming keeps it (PX4's home_position.manual_home)
        self.orbit = None  # what ORBIT flies (flightcore.nav.orbit.Orbit), while the mode is ORBIT
        self.mission.load(self.mission.items)
        self.conditions = Conditions(has_mission=bool(self.mission.items),
                                     mission_invalid=getattr(self, "conditions", Conditions()).mission_invalid)
        self.offboard_setpoint = None  # the latest accepted offboard setpoint (flightcore.nav.offboard)
        self.battery = Battery(drain_s=self.settings.battery_drain_s, airframe=self.airframe)
        self.failsafes: frozenset[str] = frozenset()  # the rows of flightcore.nav.failsafes latched now
        self.gcs_heard_s: float | None = None  # simulated time of the last GCS heartbeat
        self.speed_override_mps: float | None = None  # DO_CHANGE_SPEED, for as long as `_speed_mode` lasts
        self._speed_mode: Mode | None = None
        self._offboard_heard_s: float | None = None  # of the last offboard setpoint; None: no stream
        self._t = 0.0
        self._state: MeasuredState | None = None
        self._still_since: float | None = None
        self._fence_checked_s, self._outside_fence = -math.inf, False  # the last geofence test (5 Hz) and its answer
        self._fence_checked = None  # the fence it tested: a new one is tested at once
        self._landed_at: float | None = None
        self._hold_here = False  # a hold now holds where the vehicle is, not braked to a stop (a fence breach)
        self._pending: list = list(self.start_requests)
        self.sticks: Sticks | None = None  # the latest MANUAL_CONTROL (flightcore.nav.sticks); None: none heard
        self._sticks_heard_s: float | None = None
        self._pos_sticks: PositionSticks | None = None  # POSCTL flying the sticks (made at the first update)
        self._att_sticks: AttitudeSticks | None = None  # ALTCTL or STABILIZED (made at the first update)
        self.target = TargetTrack()  # FOLLOW_TARGET's fixes (flightcore.nav.follow)
        self._follow: FollowTarget | None = None
        self._target_said: bool | None = None  # in AUTO.FOLLOW_TARGET: whether "target …" was said valid

    @property
    def armed(self) -> bool:
        return self.status.armed

    def configure(self, settings: FlightSettings) -> None:
        """New parameters (applied by the core at a tick boundary); they fly from the next decision on."""
        self.settings = settings

    def _say(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.on_event(Event(text, severity))

    def handle(self, request) -> Decision:
        """Decide now (between ticks) and fly the result from the next update on."""
        if self._state is None:
            d = Decision(self.status, False, "refused: no state estimate yet")
            self._say(d.reason, Severity.WARNING)
            return d
        was_armed = self.status.armed
        d = decide(self.status, request, self.conditions)
        if d.accepted:
            if d.status.armed and not was_armed and (self._manual_silent_s() or 0.0) > self.settings.rc_loss_s:
                self._sticks_heard_s = self.sticks = None  # lost at arming: optional until heard again (PX4)
            if d.status.armed and not was_armed and self.status.landed and not self._home_manual:
                s = self._state
                self.home = (s.x_m, s.y_m, max(s.z_m, 0.0))
            if d.status.mode is not self.status.mode:  # PX4's navigator: a mode entered flies MPC_XY_CRUISE
                self.speed_override_mps = None
            if self.status.mode is not Mode.ORBIT:  # a new orbit starts from PX4's defaults, not an old one's
                self.orbit = None
            self.status = d.status
            self._act(d.action, request)
        self._say(d.reason, Severity.INFO if d.accepted else Severity.WARNING)
        return d

    # --- facts the links report -------------------------------------------------------------------------

    def gcs_heartbeat(self, t_us: int) -> None:
        """A ground station's HEARTBEAT arrived at simulated time t_us (the data-link failsafe watches these)."""
        self.gcs_heard_s = t_us * 1e-6

    def offboard(self, setpoint) -> None:
        """A new offboard setpoint: it is what OFFBOARD flies from now on (and makes OFFBOARD enterable)."""
        self.offboard_setpoint = setpoint
        self._offboard_heard_s = setpoint.t_s
        self.conditions = replace(self.conditions, offboard_ok=True)
        if self.status.mode is Mode.OFFBOARD:
            self._act("offboard", None)

    def manual(self, sticks: Sticks, t_s: float) -> None:
        """A MANUAL_CONTROL (checked by flightcore.io.mavlink.manual) heard at simulated time t_s: POSCTL flies it
        from the next update; its silence is the manual control loss failsafe's."""
        self.sticks, self._sticks_heard_s = sticks, t_s
        if not self.conditions.manual_ok or self.conditions.throttle != sticks.throttle:
            self.conditions = replace(self.conditions, manual_ok=True, throttle=sticks.throttle)

    def _manual_silent_s(self) -> float | None:
        return None if self._sticks_heard_s is None else self._t - self._sticks_heard_s

    def follow_target(self, fix: TargetFix) -> None:
        """A FOLLOW_TARGET (checked by flightcore.io.mavlink.manual), in NWU from home: the target estimate takes
        it whatever the mode (AUTO.FOLLOW_TARGET flies it)."""
        self.target.take(fix, self.settings.follow_responsiveness)

    def offboard_lost(self) -> None:
        """The offboard stream has ended: OFFBOARD cannot be entered until setpoints stream again."""
        self._offboard_heard_s = None
        self.conditions = replace(self.conditions, offboard_ok=False)

    @property
    def cruise_speed_mps(self) -> float:
        """The horizontal speed flown now: DO_CHANGE_SPEED's for this mode, else MPC_XY_CRUISE."""
        return self.speed_override_mps or self.settings.cruise_speed_mps

    def load_mission(self, items: tuple) -> None:
        """A new (checked) mission. Flying one, the vehicle starts the new one from its first item; an empty
        mission there means hold."""
        self.mission.load(items)
        self.conditions = replace(self.conditions, has_mission=bool(items))
        if self.status.mode is Mode.AUTO_MISSION and self._state is not None:
            if items:
                self._act("mission", None)
            else:
                self.handle(SetMode(Mode.AUTO_LOITER))

    def set_mission_current(self, seq: int) -> bool:
        """Go on from item `seq` (MISSION_SET_CURRENT); in mission mode the vehicle flies there now."""
        if not self.mission.set_current(seq):
            return False
        if self.status.mode is Mode.AUTO_MISSION and self._state is not None:
            self._act("mission", None)
        return True

    def update(self, t_s: float, state: MeasuredState, commands: tuple = STOPPED) -> None:
        """Called at the commander's rate with the measured state and the motor commands of the tick before
        (they drain the battery)."""
        first = self._state is None
        dt = 0.0 if first else t_s - self._t
        self._t, self._state = t_s, state
        if first and airborne_at_start(state):
            self._take_over(state)
        while self._pending:
            self.handle(self._pending.pop(0))
        self._detect(t_s, state, commands)
        if self.status.mode is Mode.AUTO_MISSION and self.status.armed:
            self._fly_mission(t_s, state)
        elif self.status.mode is Mode.POSCTL and self.sticks is not None and self.status.armed:
            self._fly_sticks(t_s, dt, state)
        elif self.status.mode is Mode.AUTO_FOLLOW_TARGET and self._follow is not None and self.status.armed:
            self._fly_follow(t_s, dt, state)
        elif self.status.mode in (Mode.ALTCTL, Mode.STABILIZED) and self.status.armed:
            self._fly_attitude_sticks(t_s, dt, state)
        elif self._sticks_heard_s is not None:
            self._flown_sticks()  # keeps `manual_ok` (may ALTCTL or STABILIZED be entered?) up to date
        self.battery.drain_s = self.settings.battery_drain_s
        self.battery.drain(dt, commands, self.status.armed)
        self._watch(t_s, state)
        if self.speed_override_mps is not None and self.status.mode is not self._speed_mode:
            self.speed_override_mps = None  # a new mode flies at MPC_XY_CRUISE again, as PX4's navigator does

    def _watch(self, t: float, s: MeasuredState) -> None:
        """The failsafe table (flightcore.nav.failsafes) on what the vehicle knows now; its outcomes applied."""
        st, b = self.status, self.battery
        hx, hy, hz = self.home
        outside = False
        if self.fence or self.settings.fence_predict:  # tested at PX4's navigator rate (5 Hz), not every tick
            if not t - self._fence_checked_s < geofence.CHECK_INTERVAL_S or self._fence_checked is not self.fence:
                self._fence_checked_s, self._fence_checked = t, self.fence  # (a 256-vertex fence: ~40 us a test)
                self._outside_fence = geofence.breached(
                    self.fence, (s.x_m, s.y_m, s.z_m), (s.vx_nwu_mps, s.vy_nwu_mps, s.vz_nwu_mps), self.home,
                    self.settings)
            outside = self._outside_fence
        facts = failsafes.Facts(
            flying=st.armed and not st.landed, offboard_mode=st.mode is Mode.OFFBOARD,
            battery_remaining=0.0 if self.failures.battery_off else b.remaining,
            battery_percent=0 if self.failures.battery_off else b.percent,
            from_home_m=math.hypot(s.x_m - hx, s.y_m - hy), above_home_m=s.z_m - hz,
            gcs_silent_s=None if self.gcs_heard_s is None else t - self.gcs_heard_s,
            offboard_silent_s=None if self._offboard_heard_s is None else t - self._offboard_heard_s,
            manual_silent_s=self._manual_silent_s(),
            manual_excepted=self._sticks_heard_s is not None and failsafes.manual_loss_excepted(
                st.mode, self.settings.rc_loss_except),
            outside_fence=outside, position_lost=self.failures.position_lost, position_mode=st.mode is Mode.POSCTL)
        self.failsafes, outcomes = failsafes.evaluate(facts, self.settings, self.failsafes)
        for o in outcomes:
            if o.ends_offboard:
                self.offboard_lost()
            text = o.text
            if o.mode is not None:
                # a fence breach holds where it was found, not braked on outside (PX4's loiter point for a breach:
                # geofence_breach_avoidance.cpp generateLoiterPointForMultirotor, inside the fence)
                self._hold_here = outside
                d = self.handle(SetMode(o.mode))
                self._hold_here = False
                if not d.accepted:
                    text = f"{o.what}refused ({d.reason})"
            if o.say:
                self._say(text, o.severity)

    def _fly_sticks(self, t: float, dt: float, s: MeasuredState) -> None:
        """POSCTL with sticks (flightcore.nav.sticks): the last sticks until COM_RC_LOSS_T, then centred (PX4's
        Sticks on a lost signal); on the ground the roll/pitch sticks wait for the take-off."""
        if self._pos_sticks is None:  # from where the reference is: no jump
            sticks, dz = self._flown_sticks(), self.settings.hold_dz
            if isinstance(self.reference, Braking) and t < self.reference.end_s and \
                    max(abs(sticks.pitch), abs(sticks.roll), abs(sticks.throttle), abs(sticks.yaw)) <= dz:
                return  # sticks centred: the stop flies on (PositionSticks would start at its drag's full brake)
            r = self.reference.at(t)
            self._pos_sticks = PositionSticks((r.x_m, r.y_m, r.z_m), (r.vx_mps, r.vy_mps, r.vz_mps), r.yaw_rad)
        sticks = self._flown_sticks()
        if self.status.landed:
            sticks = sticks._replace(pitch=0.0, roll=0.0)
        self.reference = self._pos_sticks.step(t, dt, sticks, (s.x_m, s.y_m, s.z_m), stick_limits(self.settings))

    def _flown_sticks(self) -> Sticks:
        """The last sticks until COM_RC_LOSS_T, then centred (PX4's Sticks on a lost signal)."""
        silent = self._manual_silent_s()
        ok = silent is not None and silent <= self.settings.rc_loss_s
        if ok is not self.conditions.manual_ok:
            self.conditions = replace(self.conditions, manual_ok=ok)
        return self.sticks if ok else CENTRED

    def _fly_attitude_sticks(self, t: float, dt: float, s: MeasuredState) -> None:
        """ALTCTL or STABILIZED (flightcore.nav.sticks): an attitude target from the sticks (docs/control.md)."""
        if self._att_sticks is None:
            r = self.reference.at(t)
            self._att_sticks = AttitudeSticks((s.x_m, s.y_m, r.z_m), (0.0, 0.0, r.vz_mps), r.yaw_rad,
                                              self.status.mode is Mode.ALTCTL)
        af = self.airframe
        self.reference = self._att_sticks.step(t, dt, self._flown_sticks(), (s.x_m, s.y_m, s.z_m),
                                               stick_limits(self.settings), self.settings.man_tilt_max_deg,
                                               af.mass_kg * af.gravity_mps2)

    def _fly_follow(self, t: float, dt: float, s: MeasuredState) -> None:
        valid = self.target.valid(t)
        if valid is not self._target_said:
            self._say("follow target: following" if valid else "follow target: no target (none for 3 s): holding",
                      Severity.INFO if valid else Severity.WARNING)
            self._target_said = valid
        self.reference = self._follow.step(t, dt, (s.x_m, s.y_m, s.z_m), s.yaw_rad, follow_settings(self.settings))

    def _fly_mission(self, t: float, state: MeasuredState) -> None:
        was_complete = self.mission.complete
        flown = self.settings if self.speed_override_mps is None else \
            replace(self.settings, cruise_speed_mps=self.speed_override_mps)
        ref, request = self.mission.update(t, state, self.reference.at(t), self.status.landed, flown)
        if ref is not None:
            self.reference = ref
        if self.mission.home_request is not None:  # a DO_SET_HOME item: PX4's navigator hands it to the commander
            self.home, self.mission.home_request = self.mission.home_request, None
            self._say("home set by the mission")
        if self.mission.complete and not was_complete:
            self._say("mission complete" + ("; returning" if request == "rtl" else ""))
        if request == "rtl":
            self.handle(SetMode(Mode.AUTO_RTL))

    def _take_over(self, s: MeasuredState) -> None:
        """The first state after a (re)start is a flying vehicle (a core restarted in the air, or reconnected to its
        simulator): armed and flying from this very tick, holding where it is, or landing (COM_TAKEOVER_ACT). The
        start requests (--hover's arm and take-off) are for a vehicle on the ground: dropped. Home stays the local
        origin: where the vehicle last armed on the ground is not known here."""
        land = self.takeover_action() == TAKEOVER_LAND
        self.status = Status(armed=True, mode=Mode.AUTO_LAND if land else Mode.AUTO_LOITER, landed=False)
        self._act("land" if land else "hold", None)
        self._pending = [r for r in self._pending if not any(r is q for q in self.start_requests)]
        self._say(f"taking over in the air at {s.z_m:.1f} m: {'landing' if land else 'holding'}", Severity.WARNING)

    def queue(self, request) -> None:
        """Ask for `request` at the next update (for callers that come before the first state)."""
        self._pending.append(request)

    # --- what modes fly ------------------------------------------------------------------------------

    def _here(self) -> tuple:
        s = self._state
        return (s.x_m, s.y_m, max(s.z_m, 0.0)), s.yaw_rad

    def _act(self, action: str | None, request) -> None:
        st = self.settings
        (x, y, z), yaw = self._here()
        if action not in ("speed", "home"):  # what the mode flies changes: sticks and follow start again
            self._pos_sticks = self._att_sticks = None
            self._follow = None if action != "follow" else self._follow
        if action == "takeoff":
            alt = getattr(request, "altitude_m", None) or st.takeoff_alt_m
            self.reference = Transition.at_speed((x, y, z), (x, y, alt), self._t, st.climb_speed_mps, yaw)
        elif action == "follow":
            self._follow, self._target_said = FollowTarget(self.target, (x, y, z), yaw, self.home[2]), None
        elif action == "hold":  # brake from the motion flown and hold where it stops (PX4's stop point)
            brake = None if self.status.landed or self._hold_here else self._brake((x, y, z), yaw)
            self.reference = Hover(x, y, z, yaw) if brake is None else brake
        elif action == "mission":
            self.reference = Hover(x, y, z, yaw) if self.status.landed else self._hold_reference()
            self.mission.resume()
        elif action == "offboard":
            af = self.airframe
            self.reference = offboard_reference(self.offboard_setpoint, self.reference, (x, y, z), self._state,
                                                af.mass_kg * af.gravity_mps2)
        elif action == "goto":
            self._goto(request, (x, y, z), yaw)
        elif action == "orbit":
            self._orbit(request)
        elif action == "home":
            self.home = (x, y, z) if request.point is None else tuple(request.point)
            self._home_manual = request.point is not None
        elif action == "speed":
            self.speed_override_mps, self._speed_mode = request.speed_mps, self.status.mode
        elif action == "land":
            # Aim a little under the ground so the touchdown is firm; the land detector ends it.
            self.reference = Transition.at_speed((x, y, z), (x, y, -0.3), self._t, st.land_speed_mps, yaw)
        elif action == "rtl":  # to home or a rally point, as RTL_TYPE says (flightcore.nav.rally)
            hz = self.home[2]
            landing = None if self.conditions.mission_invalid else self.mission.mission_landing()
            dx, dy, dz = rally.destination((x, y), self.home, self.rally_points, st.rtl_type, landing)
            near = math.hypot(x - dx, y - dy) < st.rtl_min_dist_m
            top = z if near else max(z, dz + st.rtl_alt_m)
            # down to the ground (z 0, as a landing), not to home's height: a home set in the air (DO_SET_HOME
            # here, in flight) is landed under, as PX4's RTL lands with its land detector
            self.reference = _route([(x, y, z), (x, y, top), (dx, dy, top), (dx, dy, min(hz, 0.0) - 0.3)], self._t,
                                    [st.climb_speed_mps, self.cruise_speed_mps, st.land_speed_mps], yaw)

    def _goto(self, request: Reposition, here: tuple, yaw: float) -> None:
        """A straight line to the target at the cruise speed, its climb or descent within the climb speed and its
        acceleration within PX4's MPC_ACC_HOR default (flightcore.nav.orbit.line_speed), the nose turning to the
        yaw asked for on the way. On the ground, a target more than 0.2 m up is a take-off along that line (PX4's
        FlightTask::_checkTakeoff); a lower one holds on the ground."""
        st = self.settings
        if self.status.landed and request.point[2] <= here[2] + 0.2:
            self.reference = Hover(*here, yaw)
            return
        if self.status.landed:
            self._landed_at = None  # taking off: no auto-disarm on the way up (PX4's land detector lets go)
        elif (brake := self._brake(here, yaw)) is not None:  # from the motion flown, as PX4's reposition
            self.reference = move_from(brake, request.point, request.speed_mps or self.cruise_speed_mps,
                                       st.climb_speed_mps, request.yaw_rad)
            return
        length, climb = math.dist(here, request.point), abs(request.point[2] - here[2])
        speed = orbits.line_speed(length, climb, request.speed_mps or self.cruise_speed_mps, st.climb_speed_mps)
        self.reference = Transition.at_speed(here, request.point, self._t, speed, yaw, request.yaw_rad)  # turning

    def _orbit(self, request) -> None:
        """ORBIT from where the reference is now (no jump), with what the request leaves unset kept from the orbit
        flown now or, entering, PX4's start (FlightTaskOrbit::activate / applyCommandParameters)."""
        st, prev = self.settings, self.orbit
        r = request if isinstance(request, Orbit) else Orbit()
        ref = self.reference.at(self._t)
        here = (ref.x_m, ref.y_m, ref.z_m)
        radius = r.radius_m if r.radius_m is not None else \
            (prev.signed_radius_m if prev else orbits.DEFAULT_RADIUS_M)
        speed = r.velocity_mps if r.velocity_mps is not None else \
            (abs(prev.velocity_mps) if prev else orbits.DEFAULT_VELOCITY_MPS)
        asked = math.copysign(1.0, radius) * speed
        radius_m, velocity = orbits.sanitize(abs(radius), asked, st.orbit_radius_max_m)
        yb = r.yaw_behaviour if r.yaw_behaviour is not None else \
            (prev.yaw_behaviour if prev else int(st.orbit_yaw_mode))
        cx, cy = r.center_xy if r.center_xy is not None else (prev.center[:2] if prev else here[:2])
        cz = r.center_z if r.center_z is not None else (prev.center[2] if prev else here[2])
        same = prev is not None and prev.center == (cx, cy, cz) and prev.radius_m == radius_m
        self.orbit = (same and prev.changed(self._t, velocity, yb)) or \
            orbits.Orbit.start(here, ref.yaw_rad, self._t, (cx, cy, cz), radius_m, velocity, yb,
                               st.cruise_speed_mps, st.climb_speed_mps, self._brake(here, ref.yaw_rad))
        self.reference = self.orbit
        turn = "clockwise" if velocity > 0 else "counter-clockwise"
        if abs(velocity) < abs(asked) - 1e-3:  # PX4 lowers it without a word; we say it
            self._say(f"orbit: {abs(asked):g} m/s lowered to {abs(velocity):.2f} m/s (at most "
                      f"{orbits.VELOCITY_MAX_MPS:g} m/s, v^2/r below {orbits.ACCELERATION_MAX_MPS2:g} m/s^2)",
                      Severity.NOTICE)
        self._say(f"orbit: {radius_m:g} m {turn} at {abs(velocity):.2f} m/s, yaw "
                  f"{orbits.YAW_BEHAVIOURS.get(yb, orbits.YAW_BEHAVIOURS[0])}")

    def _brake(self, here: tuple, yaw: float):
        """The stop from where the vehicle is, at its velocity and the reference's acceleration (ÿ_ref continuous),
        within MPC_ACC_HOR / MPC_JERK_AUTO (flightcore.nav.braking; PX4's FlightTaskAuto::activate); None when
        there is nothing to brake (a stop of under 1 cm)."""
        s = self._state
        r = self.reference.at(self._t)
        acc = (r.ax_mps2, r.ay_mps2, r.az_mps2) if hasattr(r, "ax_mps2") else (0.0, 0.0, 0.0)
        if math.hypot(s.vx_nwu_mps, s.vy_nwu_mps, s.vz_nwu_mps) < STILL_MPS and math.hypot(*acc) < STILL_MPS2:
            return None
        return brake_from(here, (s.vx_nwu_mps, s.vy_nwu_mps, s.vz_nwu_mps), acc, self._t, yaw, self.settings)

    def _hold_reference(self):
        """Hold where the reference is now (not where the vehicle is): no jump in what the controllers see."""
        r = self.reference.at(self._t)
        return Hover(r.x_m, r.y_m, r.z_m, r.yaw_rad)

    # --- events of flight ----------------------------------------------------------------------------

    def _pushing_down(self, s: MeasuredState, commands: tuple) -> bool:
        """PX4's ground contact in any mode (MulticopterLandDetector.cpp): not moving horizontally
        (LNDMC_XY_VEL_MAX) and the thrust low — below LOW_THRUST_SHARE of the hover thrust, the ground holding the
        rest of the weight. `commands` STOPPED: not known (the first tick)."""
        if commands is STOPPED or math.hypot(s.vx_nwu_mps, s.vy_nwu_mps) >= LNDMC_XY_VEL_MAX_MPS:
            return False
        return sum(u * u for u in commands) < LOW_THRUST_SHARE * 4.0 * self.battery.hover_u2  # thrust ∝ u²

    def _detect(self, t: float, s: MeasuredState, commands: tuple = STOPPED) -> None:
        st, status = self.settings, self.status
        on_ground = s.z_m < LANDED_Z_M and abs(s.vz_nwu_mps) < LANDED_VZ_MPS
        if status.landed:
            if s.z_m > AIRBORNE_Z_M:
                self.status = replace(status, landed=False)
                self._still_since = None
        elif on_ground and ((landing := status.mode in (Mode.AUTO_LAND, Mode.AUTO_RTL)
                             or status.mode is Mode.AUTO_MISSION and self.mission.landing
                             or status.mode in STICK_MODES and self.sticks is not None and self.sticks.throttle < 0)
                            or status.armed and self._pushing_down(s, commands)):  # any other mode: PX4's shape
            self._still_since = t if self._still_since is None else self._still_since
            if t - self._still_since >= (LANDED_HOLD_S if landing else LNDMC_TRIG_TIME_S):
                mode = status.mode if status.mode in (Mode.AUTO_MISSION, *STICK_MODES) or not landing \
                    else Mode.AUTO_LOITER
                self.status = replace(status, landed=True, mode=mode)
                self._landed_at = t
                self._say("landed")
        else:
            self._still_since = None
        status = self.status
        ref = self.reference
        if status.mode is Mode.AUTO_TAKEOFF and isinstance(ref, Transition) and t >= ref.t0 + ref.duration:
            end = ref.at(t)  # the transition's own end point, to the last bit: the hand-over is seamless
            if abs(s.z_m - end.z_m) < TAKEOFF_REACHED_M:
                self.status = replace(status, mode=Mode.AUTO_LOITER)
                self.reference = Hover(end.x_m, end.y_m, end.z_m, end.yaw_rad)
                self._say("take-off altitude reached; holding")
        if status.armed and status.landed and self._landed_at is not None and st.disarm_after_land_s >= 0 \
                and t - self._landed_at >= st.disarm_after_land_s:
            self.status = replace(self.status, armed=False)
            self._landed_at = None
            self._say("disarmed after landing")


def airborne_at_start(s: MeasuredState) -> bool:
    """Is a vehicle first seen in this state flying? Higher above the ground (z = 0 of the local frame) than the
    land detector's LANDED_Z_M, or moving faster than its LANDED_VZ_MPS in any direction: a vehicle resting on the
    ground reads neither (its estimate's noise is ≈ 1 cm and 2 cm/s), one held in the air by its rotors, or falling,
    reads one of them. Whether the rotors spin is not in the state the simulator sends (ODOMETRY)."""
    speed = math.sqrt(s.vx_nwu_mps ** 2 + s.vy_nwu_mps ** 2 + s.vz_nwu_mps ** 2)
    return s.z_m > LANDED_Z_M or speed > LANDED_VZ_MPS


def _route(points: list, t0: float, speeds: list, yaw: float):
    """Legs flown one after the other, each a minimum-jerk transition at its own peak speed."""
    legs = []
    t = t0
    for a, b, v in zip(points[:-1], points[1:], speeds, strict=True):
        leg = Transition.at_speed(a, b, t, v, yaw)
        legs.append(leg)
        t += leg.duration
    return Route(tuple(legs))


@dataclass(frozen=True, slots=True)
class Route:
    """Transitions in sequence; each holds its end until the next begins."""

    legs: tuple

    def at(self, t: float):
        for leg in self.legs:
            if t < leg.t0 + leg.duration:
                return leg.at(t)
        return self.legs[-1].at(t)
