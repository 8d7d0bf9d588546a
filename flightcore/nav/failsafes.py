"""The vehicle's failsafes as one table of pure rules, evaluated by the commander at its 50 Hz update on the
simulator's clock — with or without MAVLink links (the links only report what they hear: a GCS heartbeat, an
offboard setpoint).

The shape is PX4's (src/modules/commander/failsafe/failsafe.cpp): each row is a condition on what the vehicle
knows (`Facts`), the parameter that picks its action, the action (the mode to fly), the announcement, and when
the row may fire again. `evaluate(facts, settings, latched)` is a pure function of those three; the commander
applies its outcomes (flightcore.nav.commander). Actions: hold (AUTO.LOITER), return (AUTO.RTL), land
(AUTO.LAND). Rows are evaluated in table order; a row that fires while another is latched still flies its action.

The rows (the code below is the table; this is how it reads):
- battery critical: charge ≤ BAT_CRIT_THR in flight → land; stands in for "battery low" too; once per clock.
- battery low: charge ≤ BAT_LOW_THR in flight → return; once per clock.
- data link lost: no GCS heartbeat for COM_DL_LOSS_T, once one was heard → NAV_DLL_ACT (1 hold, 2 return,
  3 land, 0 only announce); on the ground only announced; again after "data link regained".
- manual control lost: no MANUAL_CONTROL for COM_RC_LOSS_T, once sticks were heard (since arming, as PX4's
  _manual_control_lost_at_arming) → NAV_RCL_ACT (1 hold, 2 return, 3 land; 5, 6 only announced); in flight and
  not in a mode COM_RCL_EXCEPT excepts (PX4's commander/failsafe/failsafe.cpp); again after "manual control
  regained".
- offboard lost: no offboard setpoint for COM_OF_LOSS_T ends the stream; in OFFBOARD → COM_OBL_RC_ACT (0 hold,
  1 return, 2 land, 3 only announce), elsewhere silently; again at the next stream.
- geofence: beyond GF_MAX_HOR_DIST from home or GF_MAX_VER_DIST above it (0: no limit), or outside the uploaded
  fence (flightcore.nav.geofence; with GF_PREDICT at the predicted stopping point), in flight → GF_ACTION as PX4
  numbers it (2 hold, 3 return, 5 land; 4 terminate lands here; 1 warning only announces; 0 none says nothing, as
  PX4's failsafe, but the breach still shows in SYS_STATUS); again once back inside.
- position lost: the estimate has no horizontal position (an injected GPS failure, flightcore.nav.failures), in
  flight → land (PX4's mode fallback ends in Descend, shown as AUTO.LAND); in POSCTL, COM_POSCTL_NAVL 0 (default)
  → ALTCTL instead (PX4's FallbackAltCtrl), 1 → land; again after "local position regained".
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import Enum

from flightcore.nav.settings import FlightSettings
from flightproto.modes import Mode
from flightproto.statustext import Severity

HOLD, RETURN, LAND = Mode.AUTO_LOITER, Mode.AUTO_RTL, Mode.AUTO_LAND
VERBS = {HOLD: "holding", RETURN: "returning", LAND: "landing", Mode.ALTCTL: "altitude mode"}


@dataclass(frozen=True, slots=True)
class Facts:
    """What the failsafes look at, at one commander update."""

    flying: bool  # armed and not landed
    offboard_mode: bool  # flying OFFBOARD
    battery_remaining: float  # share of the charge left, 0 … 1
    battery_percent: int
    from_home_m: float  # horizontal distance from home
    above_home_m: float
    gcs_silent_s: float | None  # since the last GCS heartbeat; None: no GCS heard yet
    offboard_silent_s: float | None  # since the last offboard setpoint; None: no stream
    manual_silent_s: float | None = None  # since the last MANUAL_CONTROL; None: no sticks heard (since arming)
    manual_excepted: bool = False  # the mode flown is one COM_RCL_EXCEPT excepts from the manual control loss
    outside_fence: bool = False  # outside the uploaded fence (flightcore.nav.geofence.breached)
    position_lost: bool = False  # the estimate has no horizontal position (an injected GPS failure)
    position_mode: bool = False  # flying POSCTL (the sticks' position mode)


class Idle(Enum):
    """What a row whose condition holds does while it cannot act (`acts_when` is false)."""

    WAIT = "wait"  # nothing: it fires once it can act
    ANNOUNCE = "announce"  # it fires, says so, flies nothing
    SILENT = "silent"  # it fires (and ends what it watches), says nothing


class Clear(Enum):
    """When a fired row may fire again (PX4's ClearCondition)."""

    NEVER = "never"  # until the clock restarts
    WHEN_CONDITION_CLEARS = "when the condition clears"


@dataclass(frozen=True, slots=True)
class Failsafe:
    name: str
    condition: Callable[[Facts, FlightSettings], bool]
    param: str | None  # the parameter whose value picks the action; None: the action is `fixed`
    actions: Mapping[int, Mode]  # parameter value → mode; any other value: only announce
    text: str  # the announcement, before the action's verb; {fields} of Facts
    acts_when: Callable[[Facts], bool]
    idle: Idle
    clears: Clear
    fixed: Mode | None = None
    recovered: str | None = None  # said when it clears
    also_latches: tuple[str, ...] = ()  # rows it stands in for once fired
    ends_offboard: bool = False  # firing ends the offboard stream
    silent: tuple[int, ...] = ()  # parameter values that fire the row without a word (PX4's "none")

    def action(self, settings: FlightSettings) -> Mode | None:
        return self.fixed if self.param is None else self.actions.get(int(settings.param(self.param)))


def _flying(f: Facts) -> bool:
    return f.flying


def _outside(f: Facts, s: FlightSettings) -> bool:
    return (f.outside_fence or (s.fence_radius_m > 0 and f.from_home_m > s.fence_radius_m)
            or (s.fence_height_m > 0 and f.above_home_m > s.fence_height_m))


FAILSAFES: tuple[Failsafe, ...] = (
    Failsafe("battery critical", lambda f, s: f.battery_remaining <= s.battery_critical, None, {},
             "battery critical ({battery_percent} %): ", _flying, Idle.WAIT, Clear.NEVER, fixed=LAND,
             also_latches=("battery low",)),
    Failsafe("battery low", lambda f, s: f.battery_remaining <= s.battery_low, None, {},
             "battery low ({battery_percent} %): ", _flying, Idle.WAIT, Clear.NEVER, fixed=RETURN),
    Failsafe("data link lost", lambda f, s: f.gcs_silent_s is not None and f.gcs_silent_s > s.data_link_loss_s,
             "NAV_DLL_ACT", {1: HOLD, 2: RETURN, 3: LAND}, "data link lost: failsafe, ", _flying, Idle.ANNOUNCE,
             Clear.WHEN_CONDITION_CLEARS, recovered="data link regained"),
    Failsafe("manual control lost",
             lambda f, s: f.manual_silent_s is not None and f.manual_silent_s > s.rc_loss_s,
             "NAV_RCL_ACT", {1: HOLD, 2: RETURN, 3: LAND}, "manual control lost: failsafe, ",
             lambda f: f.flying and not f.manual_excepted, Idle.WAIT, Clear.WHEN_CONDITION_CLEARS,
             recovered="manual control regained"),
    Failsafe("offboard lost",
             lambda f, s: f.offboard_silent_s is not None and f.offboard_silent_s > s.offboard_loss_s,
             "COM_OBL_RC_ACT", {0: HOLD, 1: RETURN, 2: LAND}, "offboard setpoints lost: failsafe, ",
             lambda f: f.offboard_mode, Idle.SILENT, Clear.WHEN_CONDITION_CLEARS, ends_offboard=True),
    # PX4's mode fallback (failsafe.cpp checkModeFallback): a mode that needs a position cannot run → RTL → Land →
    # Descend, which PX4 reports as AUTO.LAND; flown here as AUTO.LAND on the held position. No parameter picks it.
    # In POSCTL, COM_POSCTL_NAVL picks: 0 (PX4's default) altitude mode, the sticks fly on; 1 land (the next row).
    Failsafe("position lost in POSCTL", lambda f, s: f.position_lost and f.position_mode, "COM_POSCTL_NAVL",
             {0: Mode.ALTCTL, 1: LAND}, "no local position: failsafe, ", _flying, Idle.WAIT,
             Clear.WHEN_CONDITION_CLEARS, also_latches=("position lost",)),
    Failsafe("position lost", lambda f, s: f.position_lost, None, {}, "no local position: failsafe, ", _flying,
             Idle.WAIT, Clear.WHEN_CONDITION_CLEARS, fixed=LAND, recovered="local position regained"),
    Failsafe("geofence", _outside, "GF_ACTION", {2: HOLD, 3: RETURN, 4: LAND, 5: LAND}, "geofence breached: ",
             _flying, Idle.WAIT, Clear.WHEN_CONDITION_CLEARS, silent=(0,)),
)
BY_NAME = {row.name: row for row in FAILSAFES}

# COM_RCL_EXCEPT's bits and the modes each excepts (PX4's Failsafe::isFailsafeIgnored; "auto modes" are Hold,
# Takeoff, Land, RTL, Follow Target, Orbit).
_RCL_EXCEPT_BITS = ((1, (Mode.AUTO_MISSION,)),
                    (2, (Mode.AUTO_LOITER, Mode.AUTO_TAKEOFF, Mode.AUTO_LAND, Mode.AUTO_RTL,
                         Mode.AUTO_FOLLOW_TARGET, Mode.ORBIT)),
                    (4, (Mode.OFFBOARD,)))


def manual_loss_excepted(mode: Mode, mask: int) -> bool:
    """Does COM_RCL_EXCEPT = `mask` except `mode` from the manual control loss failsafe?"""
    return any(int(mask) & bit and mode in modes for bit, modes in _RCL_EXCEPT_BITS)


@dataclass(frozen=True, slots=True)
class Outcome:
    """One row firing (or clearing): what to fly, and what to say."""

    failsafe: str
    mode: Mode | None  # the mode to fly; None: nothing to fly
    what: str  # the announcement before the verb
    severity: Severity
    say: bool = True
    ends_offboard: bool = False

    @property
    def text(self) -> str:
        """As announced when the mode is accepted (the commander says "refused (why)" instead of the verb)."""
        return f"{self.what}{VERBS[self.mode]}" if self.mode is not None else self.what.rstrip(":, ")


def evaluate(facts: Facts, settings: FlightSettings,
             latched: frozenset[str]) -> tuple[frozenset[str], tuple[Outcome, ...]]:
    """→ (the rows latched now, what fired or cleared at this update, in table order)."""
    now = set(latched)
    out: list[Outcome] = []
    for row in FAILSAFES:
        holds = row.condition(facts, settings)
        if row.name in now:
            if not holds and row.clears is Clear.WHEN_CONDITION_CLEARS:
                now.discard(row.name)
                if row.recovered is not None:
                    out.append(Outcome(row.name, None, row.recovered, Severity.INFO))
            continue
        if not holds:
            continue
        what = row.text.format(battery_percent=facts.battery_percent)
        if row.acts_when(facts):
            mode = row.action(settings)
            quiet = row.param is not None and int(settings.param(row.param)) in row.silent
            out.append(Outcome(row.name, mode, what, Severity.CRITICAL if mode is not None else Severity.WARNING,
                               say=not quiet, ends_offboard=row.ends_offboard))
        elif row.idle is Idle.WAIT:
            continue
        else:
            out.append(Outcome(row.name, None, what, Severity.WARNING, say=row.idle is Idle.ANNOUNCE,
                               ends_offboard=row.ends_offboard))
        now.add(row.name)
        now.update(row.also_latches)
    return frozenset(now), tuple(out)
