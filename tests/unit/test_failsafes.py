"""The failsafe table (flightcore/nav/failsafes.py) row by row without links or sockets, as PX4's
failsafe_test.cpp tests its own; then the commander flying each failsafe in closed loop with no MAVLink face at
all (what `flightstack core --no-mavlink` has)."""

import re
from dataclasses import replace

import pytest
from test_commander import fly

from flightcore.nav.commander import Arm, Commander, Reposition, SetMode, Takeoff
from flightcore.nav.failsafes import FAILSAFES, Facts, evaluate
from flightcore.nav.offboard import setpoint_from_ned
from flightcore.nav.settings import PARAM_FIELDS, FlightSettings
from flightcore.params.store import BY_NAME, ParamStore
from flightmath.state import MeasuredState
from flightproto.modes import Mode
from flightproto.statustext import Severity

HOLD, RETURN, LAND = Mode.AUTO_LOITER, Mode.AUTO_RTL, Mode.AUTO_LAND
CRIT, WARN, INFO = Severity.CRITICAL, Severity.WARNING, Severity.INFO
FLYING = Facts(flying=True, offboard_mode=False, battery_remaining=1.0, battery_percent=100, from_home_m=0.0,
               above_home_m=2.0, gcs_silent_s=None, offboard_silent_s=None)
GROUND = replace(FLYING, flying=False, above_home_m=0.0)
NONE: frozenset = frozenset()


def battery(share: float, facts: Facts = FLYING) -> Facts:
    return replace(facts, battery_remaining=share, battery_percent=int(round(100 * share)))


# (what, facts, settings changed, latched before) → (outcomes as (row, mode, text, severity, said), latched after)
ROWS = [
    ("full battery, nothing", FLYING, {}, NONE, [], NONE),
    ("low battery returns", battery(0.15), {}, NONE,
     [("battery low", RETURN, "battery low (15 %): returning", CRIT, True)], {"battery low"}),
    ("critical battery lands, standing in for low", battery(0.07), {}, NONE,
     [("battery critical", LAND, "battery critical (7 %): landing", CRIT, True)],
     {"battery critical", "battery low"}),
    ("critical after low", battery(0.05), {}, {"battery low"},
     [("battery critical", LAND, "battery critical (5 %): landing", CRIT, True)],
     {"battery critical", "battery low"}),
    ("low battery fires once", battery(0.10), {}, {"battery low"}, [], {"battery low"}),
    ("low battery on the ground waits", battery(0.10, GROUND), {}, NONE, [], NONE),
    ("thresholds are parameters", battery(0.30), {"battery_low": 0.35}, NONE,
     [("battery low", RETURN, "battery low (30 %): returning", CRIT, True)], {"battery low"}),
    ("no GCS heard yet: no data link to lose", replace(FLYING, gcs_silent_s=None), {}, NONE, [], NONE),
    ("GCS silent just COM_DL_LOSS_T", replace(FLYING, gcs_silent_s=10.0), {}, NONE, [], NONE),
    ("data link lost, NAV_DLL_ACT 0: announced", replace(FLYING, gcs_silent_s=10.1), {}, NONE,
     [("data link lost", None, "data link lost: failsafe", WARN, True)], {"data link lost"}),
    ("data link lost, NAV_DLL_ACT 1 holds", replace(FLYING, gcs_silent_s=10.1), {"data_link_action": 1}, NONE,
     [("data link lost", HOLD, "data link lost: failsafe, holding", CRIT, True)], {"data link lost"}),
    ("data link lost, NAV_DLL_ACT 2 returns", replace(FLYING, gcs_silent_s=3.0),
     {"data_link_action": 2, "data_link_loss_s": 2.0}, NONE,
     [("data link lost", RETURN, "data link lost: failsafe, returning", CRIT, True)], {"data link lost"}),
    ("data link lost, NAV_DLL_ACT 3 lands", replace(FLYING, gcs_silent_s=10.1), {"data_link_action": 3}, NONE,
     [("data link lost", LAND, "data link lost: failsafe, landing", CRIT, True)], {"data link lost"}),
    ("data link lost on the ground: only said", replace(GROUND, gcs_silent_s=11.0), {"data_link_action": 3}, NONE,
     [("data link lost", None, "data link lost: failsafe", WARN, True)], {"data link lost"}),
    ("data link still lost: said once", replace(FLYING, gcs_silent_s=30.0), {"data_link_action": 3},
     {"data link lost"}, [], {"data link lost"}),
    ("data link regained", replace(FLYING, gcs_silent_s=0.5), {}, {"data link lost"},
     [("data link lost", None, "data link regained", INFO, True)], NONE),
    ("offboard stream alive", replace(FLYING, offboard_mode=True, offboard_silent_s=0.9), {}, NONE, [], NONE),
    ("offboard lost in OFFBOARD, COM_OBL_RC_ACT 0 holds", replace(FLYING, offboard_mode=True, offboard_silent_s=1.1),
     {}, NONE, [("offboard lost", HOLD, "offboard setpoints lost: failsafe, holding", CRIT, True)],
     {"offboard lost"}),
    ("offboard lost, COM_OBL_RC_ACT 2 lands", replace(FLYING, offboard_mode=True, offboard_silent_s=1.1),
     {"offboard_loss_action": 2}, NONE,
     [("offboard lost", LAND, "offboard setpoints lost: failsafe, landing", CRIT, True)], {"offboard lost"}),
    ("offboard lost, COM_OBL_RC_ACT 3: only said", replace(FLYING, offboard_mode=True, offboard_silent_s=1.1),
     {"offboard_loss_action": 3}, NONE,
     [("offboard lost", None, "offboard setpoints lost: failsafe", WARN, True)], {"offboard lost"}),
    ("offboard stream ends outside OFFBOARD: silently", replace(FLYING, offboard_silent_s=5.0), {}, NONE,
     [("offboard lost", None, "offboard setpoints lost: failsafe", WARN, False)], {"offboard lost"}),
    ("offboard ended: ready for the next stream", FLYING, {}, {"offboard lost"}, [], NONE),
    ("no fence: anywhere", replace(FLYING, from_home_m=5000.0, above_home_m=400.0), {}, NONE, [], NONE),
    ("inside the fence", replace(FLYING, from_home_m=2.9), {"fence_radius_m": 3.0}, NONE, [], NONE),
    ("beyond GF_MAX_HOR_DIST, GF_ACTION 2 holds", replace(FLYING, from_home_m=3.1), {"fence_radius_m": 3.0}, NONE,
     [("geofence", HOLD, "geofence breached: holding", CRIT, True)], {"geofence"}),
    ("above GF_MAX_VER_DIST, GF_ACTION 3 returns", replace(FLYING, above_home_m=5.5),
     {"fence_height_m": 5.0, "fence_action": 3}, NONE,
     [("geofence", RETURN, "geofence breached: returning", CRIT, True)], {"geofence"}),
    ("breach, GF_ACTION 5 lands", replace(FLYING, from_home_m=9.0), {"fence_radius_m": 3.0, "fence_action": 5},
     NONE, [("geofence", LAND, "geofence breached: landing", CRIT, True)], {"geofence"}),
    ("breach, GF_ACTION 1: only said", replace(FLYING, from_home_m=9.0), {"fence_radius_m": 3.0, "fence_action": 1},
     NONE, [("geofence", None, "geofence breached", WARN, True)], {"geofence"}),
    ("breach, GF_ACTION 0: latched, nothing said (PX4's none)", replace(FLYING, outside_fence=True),
     {"fence_action": 0}, NONE, [("geofence", None, "geofence breached", WARN, False)], {"geofence"}),
    ("still outside: once", replace(FLYING, from_home_m=9.0), {"fence_radius_m": 3.0}, {"geofence"}, [],
     {"geofence"}),
    ("back inside: ready again, silently", FLYING, {"fence_radius_m": 3.0}, {"geofence"}, [], NONE),
    ("outside on the ground waits", replace(GROUND, from_home_m=9.0), {"fence_radius_m": 3.0}, NONE, [], NONE),
    ("two at once, in table order", replace(battery(0.1), from_home_m=9.0), {"fence_radius_m": 3.0}, NONE,
     [("battery low", RETURN, "battery low (10 %): returning", CRIT, True),
      ("geofence", HOLD, "geofence breached: holding", CRIT, True)], {"battery low", "geofence"}),
]


@pytest.mark.parametrize("what,facts,changed,before,outcomes,after", ROWS, ids=[r[0] for r in ROWS])
def test_each_row(what, facts, changed, before, outcomes, after):
    latched, out = evaluate(facts, replace(FlightSettings(), **changed), frozenset(before))
    assert [(o.failsafe, o.mode, o.text, o.severity, o.say) for o in out] == outcomes
    assert latched == frozenset(after)


def test_the_offboard_row_ends_the_stream_and_no_other_does():
    assert [r.name for r in FAILSAFES if r.ends_offboard] == ["offboard lost"]


def test_every_row_reads_declared_parameters_with_the_stores_defaults():
    for row in FAILSAFES:
        assert row.param is None or row.param in BY_NAME, row.name
        assert (row.param is None) == (row.fixed is not None), row.name
    assert set(PARAM_FIELDS) <= set(BY_NAME)
    assert FlightSettings.from_params(ParamStore().get) == FlightSettings()  # one set of defaults, not two


# --- the commander flies them, with no MAVLink face ------------------------------------------------------


def said(core):
    return [(e.text, e.severity) for e in core.events]


def test_low_then_critical_battery_return_then_land_without_any_link():
    c = Commander(FlightSettings(battery_drain_s=20.0, rtl_min_dist_m=0.0, rtl_alt_m=4.0),
                  start_requests=(Arm(), Takeoff(2.0)))
    v, core = fly(c, 3.0)
    assert 0.8 < c.battery.remaining < 0.9  # drained by the thrust of the ticks' motor commands
    v, core = fly(c, 22.0, v, core)
    texts = [t for t, _ in said(core)]
    low = next(i for i, t in enumerate(texts) if t.startswith("battery low"))
    assert re.fullmatch(r"battery low \(1[45] %\): returning", texts[low]) and said(core)[low][1] == CRIT
    assert texts[low - 1] == "returning to launch"  # the mode change, then why
    crit = next(i for i, t in enumerate(texts) if t.startswith("battery critical"))
    assert crit > low and re.fullmatch(r"battery critical \([67] %\): landing", texts[crit])
    assert c.failsafes >= {"battery low", "battery critical"} and c.status.mode in (Mode.AUTO_LAND, Mode.AUTO_LOITER)


def test_a_restart_gives_a_full_battery_and_forgets_the_latched_failsafes():
    c = Commander(FlightSettings(battery_drain_s=10.0), start_requests=(Arm(), Takeoff(2.0)))
    v, core = fly(c, 10.0)
    assert "battery low" in c.failsafes and c.battery.remaining < 0.15
    core.reset()
    assert c.failsafes == frozenset() and c.battery.remaining == 1.0 and c.gcs_heard_s is None


def test_the_data_link_failsafe_lands_and_regained_is_said():
    c = Commander(FlightSettings(data_link_action=3, data_link_loss_s=2.0), start_requests=(Arm(), Takeoff(2.0)))
    v, core = fly(c, 0.1)
    c.gcs_heartbeat(v.t_us)  # a GCS was heard: from now on its silence counts
    v, core = fly(c, 1.9, v, core)
    assert "data link lost" not in c.failsafes
    v, core = fly(c, 0.3, v, core)
    assert ("data link lost: failsafe, landing", CRIT) in said(core) and c.status.mode is Mode.AUTO_LAND
    c.gcs_heartbeat(v.t_us)
    v, core = fly(c, 0.1, v, core)
    assert ("data link regained", INFO) in said(core) and "data link lost" not in c.failsafes


def test_a_geofence_breach_returns_home():
    c = Commander(FlightSettings(fence_radius_m=3.0, fence_action=3, rtl_alt_m=3.0),
                  start_requests=(Arm(), Takeoff(2.0)))
    v, core = fly(c, 4.0)
    assert c.handle(Reposition((6.0, 0.0, 2.0))).accepted
    v, core = fly(c, 4.0, v, core)
    assert ("geofence breached: returning", CRIT) in said(core) and c.status.mode is Mode.AUTO_RTL
    v, core = fly(c, 20.0, v, core)
    assert abs(v.state.x_m) < 0.2 and c.status.landed
    assert "geofence" not in c.failsafes  # back inside: it would fire again


def test_losing_the_offboard_stream_holds_and_ends_it():
    c = Commander(start_requests=(Arm(), Takeoff(2.0)))
    v, core = fly(c, 4.0)
    sp, _ = setpoint_from_ned(v.t_us * 1e-6, 0b0000_1111_1111_1000, (1.0, 0.0, -2.0), (0, 0, 0), (0, 0, 0), 0, 0)
    c.offboard(sp)
    assert c.handle(SetMode(Mode.OFFBOARD)).accepted
    v, core = fly(c, 1.2, v, core)  # COM_OF_LOSS_T is 1 s
    assert ("offboard setpoints lost: failsafe, holding", CRIT) in said(core)
    assert c.status.mode is Mode.AUTO_LOITER and not c.conditions.offboard_ok
    assert not c.handle(SetMode(Mode.OFFBOARD)).accepted  # a new stream first


def test_a_refused_failsafe_action_says_why():
    c = Commander(FlightSettings(offboard_loss_action=1), start_requests=(Arm(),))
    c.update(0.0, MeasuredState(*(0.0,) * 12))
    sp, _ = setpoint_from_ned(0.0, 0b0000_1111_1111_1000, (0.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), 0, 0)
    c.offboard(sp)
    assert c.handle(SetMode(Mode.OFFBOARD)).accepted  # armed on the ground, in OFFBOARD
    events = []
    c.on_event = events.append
    c.update(1.5, MeasuredState(*(0.0,) * 12))  # the stream stopped; RTL is refused on the ground
    assert ("offboard setpoints lost: failsafe, refused (mode AUTO.RTL refused: not flying)", CRIT) in \
        [(e.text, e.severity) for e in events]
