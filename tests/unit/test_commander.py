"""The commander (flightcore/nav/commander.py): its rule table, and the events of a real flight through it."""

import math

import pytest

from flightcore.control.controllers.presets import GAIN_SETS
from flightcore.nav.commander import (
    TAKEOVER_HOLD,
    TAKEOVER_LAND,
    Arm,
    Commander,
    Conditions,
    Disarm,
    Orbit,
    Reposition,
    SetHome,
    SetMode,
    Status,
    Takeoff,
    airborne_at_start,
    decide,
)
from flightcore.tick import FlightCore
from flightmath.airframe import Airframe
from flightmath.state import MeasuredState
from flightproto.modes import Mode, custom_mode, mode_from_custom, mode_from_px4
from sitl.model.config import plant_config
from sitl.model.disturbances import DisturbanceProfile
from sitl.model.vehicle import SimVehicle

GROUND = Status(armed=False, mode=Mode.AUTO_LOITER, landed=True)
FLYING = Status(armed=True, mode=Mode.AUTO_LOITER, landed=False)


def test_px4_custom_mode_encoding_round_trips():
    assert custom_mode(Mode.AUTO_MISSION) == 4 << 24 | 4 << 16
    assert custom_mode(Mode.OFFBOARD) == 6 << 16
    for m in Mode:
        assert mode_from_custom(custom_mode(m)) is m
    assert mode_from_px4(4, 0) is Mode.AUTO_LOITER  # PX4's "AUTO" alone
    assert mode_from_px4(1, 0) is None  # MANUAL: not flown here


@pytest.mark.parametrize("status,request_,accepted,words", [
    (GROUND, Arm(), True, "armed"),
    (GROUND, Arm(), True, ""),
    (FLYING, Arm(), True, "already armed"),  # idempotent: MAVSDK retries
    (Status(False, Mode.AUTO_LOITER, landed=False), Arm(), False, "not landed"),
    (Status(False, Mode.AUTO_LOITER, landed=False), Arm(force=True), True, "armed"),
    (FLYING, Disarm(), False, "in the air"),
    (FLYING, Disarm(force=True), True, "disarmed"),
    (GROUND, Disarm(), True, "already disarmed"),
    (GROUND, Takeoff(3.0), False, "disarmed"),
    (FLYING, Takeoff(3.0), False, "already flying"),
    (Status(True, Mode.AUTO_LOITER, True), Takeoff(float("nan")), False, "outside"),
    (Status(True, Mode.AUTO_LOITER, True), Takeoff(3.0), True, "taking off"),
    (FLYING, SetMode(Mode.AUTO_MISSION), False, "no mission"),
    (FLYING, SetMode(Mode.OFFBOARD), False, "no offboard setpoints"),
    (GROUND, SetMode(Mode.AUTO_RTL), False, "not flying"),
    (FLYING, SetMode(Mode.AUTO_RTL), True, "returning"),
    (FLYING, SetMode(Mode.AUTO_LAND), True, "landing"),
    (FLYING, SetMode(Mode.POSCTL), True, "POSCTL"),
    (FLYING, Reposition((1.0, 2.0, 3.0)), True, "repositioning"),
    (FLYING, Reposition((1.0, 2.0, -1.0)), False, "above the ground"),
    (FLYING, Reposition((1.0, 2.0, 3.0), speed_mps=99.0), False, "speed"),
    (GROUND, Reposition((1.0, 2.0, 3.0)), True, "target is dropped"),  # PX4: Hold, the target not kept
    (Status(True, Mode.AUTO_LOITER, True), Reposition((1.0, 2.0, 3.0)), True, "from the ground"),
    (Status(True, Mode.AUTO_TAKEOFF, False), Reposition((1.0, 2.0, 3.0)), True, "repositioning"),
    (Status(True, Mode.ORBIT, False), Reposition((1.0, 2.0, 3.0)), True, "repositioning"),
    (FLYING, Orbit(5.0), True, "orbiting"),
    (FLYING, SetMode(Mode.ORBIT), True, "orbiting"),
    (Status(True, Mode.AUTO_LOITER, True), Orbit(5.0), False, "not flying"),
    (GROUND, SetHome(None), True, "home set here"),
    (FLYING, SetHome((1.0, 2.0, 0.0)), True, "home set"),
])
def test_rules(status, request_, accepted, words):
    d = decide(status, request_)
    assert d.accepted is accepted and words in d.reason
    if not accepted:
        assert d.status == status  # a refused request changes nothing


def test_prearm_failures_say_why_and_force_overrides():
    cond = Conditions(prearm_errors=("no position estimate",))
    d = decide(GROUND, Arm(), cond)
    assert not d.accepted and "no position estimate" in d.reason
    assert decide(GROUND, Arm(force=True), cond).accepted


def test_mission_and_offboard_enter_when_their_conditions_hold():
    assert decide(FLYING, SetMode(Mode.AUTO_MISSION), Conditions(has_mission=True)).status.mode is Mode.AUTO_MISSION
    assert decide(FLYING, SetMode(Mode.OFFBOARD), Conditions(offboard_ok=True)).status.mode is Mode.OFFBOARD


def fly(commander: Commander, seconds: float, vehicle=None, core=None, after=None):
    """Closed loop without sockets: the simulator's vehicle and the flight core, tick by tick."""
    a = Airframe()
    vehicle = vehicle or SimVehicle(a, plant_config("realistic"), DisturbanceProfile(), seed=1)
    core = core or FlightCore("ntsmc", GAIN_SETS["realistic"], a, commander, thrust_reversible=False)
    for _ in range(int(seconds * 1000)):
        vehicle.step(core.tick(vehicle.t_us, vehicle.measured_state()).commands)
        if after:
            after(vehicle, core)
    return vehicle, core


def said(core) -> list[str]:
    """The texts of what the commander said (its events)."""
    return [e.text for e in core.events]


def test_take_off_hold_land_and_disarm_by_itself():
    c = Commander(start_requests=(Arm(), Takeoff(3.0)))
    v, core = fly(c, 6.0)
    assert c.status.mode is Mode.AUTO_LOITER and c.armed and not c.status.landed
    assert v.state.z_m == pytest.approx(3.0, abs=0.05)
    assert "take-off altitude reached; holding" in said(core)
    assert c.handle(SetMode(Mode.AUTO_LAND)).accepted
    v, core = fly(c, 12.0, v, core)
    assert v.state.z_m < 0.05
    assert c.status.landed and not c.armed, c.status  # touched down, then COM_DISARM_LAND disarmed it
    assert "landed" in said(core) and "disarmed after landing" in said(core)
    assert core.tick(v.t_us, v.measured_state()).commands == (0.0, 0.0, 0.0, 0.0)  # disarmed: motors stopped


def test_return_to_launch_flies_home_and_lands():
    c = Commander(start_requests=(Arm(), Takeoff(2.0)))
    c.settings.rtl_alt_m = 4.0
    c.settings.rtl_min_dist_m = 1.0
    c.settings.cruise_speed_mps = 2.0
    v, core = fly(c, 5.0)
    c.handle(SetMode(Mode.POSCTL))
    # Push the vehicle 3 m north by moving its hold point, then ask for RTL.
    c.reference = type(c.reference)(3.0, 0.0, 2.0, 0.0)
    v, core = fly(c, 6.0, v, core)
    assert v.state.x_m == pytest.approx(3.0, abs=0.1)
    peak = []
    assert c.handle(SetMode(Mode.AUTO_RTL)).accepted
    v, core = fly(c, 20.0, v, core, after=lambda veh, _: peak.append(veh.state.z_m))
    assert max(peak) == pytest.approx(4.0, abs=0.2)  # climbed to the return altitude first
    assert abs(v.state.x_m) < 0.1 and abs(v.state.y_m) < 0.1 and c.status.landed and not c.armed


def test_requests_before_any_state_are_refused_not_lost():
    c = Commander()
    assert not c.handle(Arm()).accepted
    c.queue(Arm())
    c.update(0.0, MeasuredState(*(0.0,) * 12))
    assert c.armed


def test_return_from_near_home_comes_back_at_the_altitude_flown():
    c = Commander(start_requests=(Arm(), Takeoff(2.0)))
    c.settings.rtl_alt_m = 30.0  # PX4's default; within RTL_MIN_DIST (10 m) there is no climb to it
    v, core = fly(c, 5.0)
    peak = []
    assert c.handle(SetMode(Mode.AUTO_RTL)).accepted
    v, core = fly(c, 10.0, v, core, after=lambda veh, _: peak.append(veh.state.z_m))
    assert max(peak) < 2.2 and c.status.landed


def test_home_is_where_it_last_armed_and_the_return_goes_there():
    c = Commander(start_requests=(Arm(), Takeoff(2.0)))
    c.settings.cruise_speed_mps = 2.0
    v, core = fly(c, 4.0)
    assert c.home == (pytest.approx(0.0, abs=0.02), pytest.approx(0.0, abs=0.02), pytest.approx(0.0, abs=0.05))
    c.handle(Reposition((3.0, 1.0, 2.0)))
    v, core = fly(c, 6.0, v, core)
    c.handle(SetMode(Mode.AUTO_LAND))
    v, core = fly(c, 8.0, v, core)
    assert c.status.landed and not c.armed
    c.handle(Arm())  # armed again on the ground here: this is home now
    assert c.home[:2] == (pytest.approx(3.0, abs=0.1), pytest.approx(1.0, abs=0.1))
    c.handle(Takeoff(2.0))
    v, core = fly(c, 4.0, v, core)
    c.handle(Reposition((0.0, 0.0, 2.0)))
    v, core = fly(c, 6.0, v, core)
    c.handle(SetMode(Mode.AUTO_RTL))
    v, core = fly(c, 12.0, v, core)
    assert c.status.landed and math.hypot(v.state.x_m - 3.0, v.state.y_m - 1.0) < 0.15


# --- a core (re)started while the vehicle flies takes over in the air ------------------------------------


def flying_at(alt: float):
    """A vehicle its first core took off to `alt` and held there (the core then dies: the vehicle is left as is)."""
    v, _ = fly(Commander(start_requests=(Arm(), Takeoff(alt))), alt / 1.5 + 3.0)
    assert v.state.z_m == pytest.approx(alt, abs=0.05)
    return v


@pytest.mark.parametrize("action,mode,words", [(TAKEOVER_HOLD, Mode.AUTO_LOITER, "holding"),
                                               (TAKEOVER_LAND, Mode.AUTO_LAND, "landing")])
def test_a_core_started_with_the_vehicle_flying_takes_over_in_the_air(action, mode, words):
    v = flying_at(5.0)
    c = Commander(takeover_action=lambda: action)  # a new core: nothing of the first one's state
    core = FlightCore("ntsmc", GAIN_SETS["realistic"], Airframe(), c, thrust_reversible=False)
    rec = core.tick(v.t_us, v.measured_state())
    assert rec.armed and rec.commands != (0.0, 0.0, 0.0, 0.0), "the motors were cut at the first tick"
    assert c.status == Status(armed=True, mode=mode, landed=False)
    assert said(core) == [f"taking over in the air at 5.0 m: {words}"]
    lowest = []
    v, core = fly(c, 4.0, v, core, after=lambda veh, _: lowest.append(veh.state.z_m))
    if action == TAKEOVER_HOLD:
        assert max(abs(z - 5.0) for z in lowest) < 0.1, f"the hold strays to {min(lowest):.2f} … {max(lowest):.2f} m"
        assert c.armed and c.status.mode is Mode.AUTO_LOITER
    else:
        v, core = fly(c, 14.0, v, core)  # 5 m down at MPC_LAND_SPEED's peak (a minimum-jerk descent), then 2 s
        assert v.state.z_m < 0.05 and c.status.landed and not c.armed, c.status  # landed, then disarmed
        assert "landed" in said(core) and "disarmed after landing" in said(core)


def test_a_take_over_drops_the_start_requests_of_a_vehicle_on_the_ground():
    v = flying_at(3.0)
    c = Commander(start_requests=(Arm(), Takeoff(8.0)))  # --hover 8, restarted while the vehicle flies at 3 m
    v, core = fly(c, 2.0, v)
    assert said(core) == ["taking over in the air at 3.0 m: holding"]  # no "already armed", no refused take-off
    assert c.status.mode is Mode.AUTO_LOITER and v.state.z_m == pytest.approx(3.0, abs=0.1)
    c.reset()  # a restart of the clock with the vehicle on the ground again: the start requests are back
    c.update(0.0, MeasuredState(*(0.0,) * 12))
    assert c.status.mode is Mode.AUTO_TAKEOFF and c.armed


@pytest.mark.parametrize("z,vz,vx,airborne", [
    (0.0, 0.0, 0.0, False),  # resting on the ground
    (0.01, 0.02, -0.02, False),  # … as a noisy estimate reads it (≈ 1 cm, 2 cm/s)
    (0.2, 0.0, 0.0, True),  # held 20 cm up
    (0.05, -0.5, 0.0, True),  # falling, about to hit the ground
    (0.0, 0.0, 0.3, True),  # sliding along it
])
def test_airborne_at_start_is_height_or_speed(z, vz, vx, airborne):
    s = MeasuredState(0.0, 0.0, z, vx, 0.0, vz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert airborne_at_start(s) is airborne
    c = Commander()
    c.update(0.0, s)
    assert c.armed is airborne
