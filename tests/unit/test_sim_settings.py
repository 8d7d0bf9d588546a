"""The simulator link's live settings (flightproto/simlink.py "Settings", link version 2), both ends without sockets:
the codec's round trip through pymavlink's own parser, the version handshake (a mismatch refused clearly), a setting
applied at the next tick and not before, bad values refused by both ends, and the wind model itself (ArduPilot's
SIM_WIND_* directions, its turbulence's size, no wind = the paper's drag-free model exactly)."""

import math

import pytest
from pymavlink.dialects.v20 import common as M

from flightcore.io.simsettings import SimSettings
from flightcore.params.store import ParamStore
from flightmath.airframe import Airframe
from flightmath.frames import body_to_world_velocity
from flightmath.rotors import commands_of_squared_speeds
from flightproto.sim_settings import BY_NAME, SETTINGS, SIMLINK_VERSION, VERSION_NAME, refusal
from flightproto.simlink import (
    SIM_COMPONENT,
    encode_handshake,
    encode_setting,
    encode_setting_value,
    for_simulator,
    new_mavlink,
    setting_of,
)
from sitl.io.settings import SettingsPeer
from sitl.model.config import plant_config
from sitl.model.disturbances import DisturbanceProfile, named_profile
from sitl.model.dynamics import hover_state
from sitl.model.vehicle import SimVehicle
from sitl.model.wind import Air, wind_ned

SIM_SYSTEM = 1


def parsed(data: bytes, mav=None) -> list:
    return list((mav or new_mavlink(SIM_SYSTEM, 51)).parse_buffer(data) or ())


def one(data: bytes):
    (msg,) = parsed(data)
    return msg


def hovering(config: str = "paper") -> SimVehicle:
    return SimVehicle(Airframe(), plant_config(config), DisturbanceProfile(), seed=3, initial_state=hover_state(5.0))


def hover_commands(v: SimVehicle) -> tuple:
    a = v.airframe
    s = a.hover_omega_radps ** 2
    return commands_of_squared_speeds(s, s, s, s, a.omega_max_radps)


def set_msg(name: str, value: float, core_mav=None):
    return one(encode_setting(core_mav or new_mavlink(SIM_SYSTEM, 1), SIM_SYSTEM, name, value))


def handshake(version: int = SIMLINK_VERSION):
    return one(encode_handshake(new_mavlink(SIM_SYSTEM, 1), SIM_SYSTEM, version))


# --- the codec -----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("setting", SETTINGS, ids=lambda s: s.name)
def test_every_setting_round_trips_as_a_param_set_to_the_simulator_and_its_param_value_back(setting):
    value = setting.max if setting.integer else (setting.min + setting.max) / 3.0
    msg = set_msg(setting.name, value)
    assert msg.get_type() == "PARAM_SET" and msg.target_component == SIM_COMPONENT
    assert for_simulator(msg, SIM_SYSTEM) and not for_simulator(msg, SIM_SYSTEM + 1)
    name, got = setting_of(msg)
    assert name == setting.name and got == pytest.approx(value, rel=1e-7)  # float32 on the wire
    answer = one(encode_setting_value(new_mavlink(SIM_SYSTEM, 51), setting.name, value))
    assert answer.get_type() == "PARAM_VALUE" and answer.param_count == len(SETTINGS)
    assert setting_of(answer) == (setting.name, pytest.approx(value, rel=1e-7))


def test_the_handshake_carries_the_link_version_and_an_unknown_setting_is_not_encoded():
    msg = handshake()
    assert setting_of(msg) == (VERSION_NAME, float(SIMLINK_VERSION)) and msg.param_type == M.MAV_PARAM_TYPE_REAL32
    with pytest.raises(ValueError, match="unknown simulator setting"):
        encode_setting(new_mavlink(SIM_SYSTEM, 1), SIM_SYSTEM, "SIM_WIND_SPEED", 1.0)


@pytest.mark.parametrize("name, value, words", [
    ("SIM_WIND_SPD", math.nan, "not finite"), ("SIM_WIND_SPD", math.inf, "not finite"),
    ("SIM_WIND_SPD", -1.0, "outside"), ("SIM_WIND_DIR_Z", 91.0, "outside"), ("SIM_DIST_PROF", 1.5, "whole"),
    ("SIM_DIST_PROF", 4.0, "outside"), ("SIM_GUST", 1.0, "unknown"),
])
def test_the_table_refuses_what_no_setting_takes(name, value, words):
    assert words in refusal(name, value)


# --- the simulator's end -------------------------------------------------------------------------------------------


def test_a_setting_is_applied_at_the_next_tick_not_before_and_answered_with_the_value_in_force():
    v, twin = hovering(), hovering()
    peer = SettingsPeer(v)
    mav = new_mavlink(SIM_SYSTEM, 51)
    u = hover_commands(v)
    for _ in range(10):
        v.step(u), twin.step(u)
    assert setting_of(one(peer.handle(mav, handshake()))) == (VERSION_NAME, float(SIMLINK_VERSION))
    before = v.state
    answer = one(peer.handle(mav, set_msg("SIM_WIND_SPD", 4.0)))
    assert setting_of(answer) == ("SIM_WIND_SPD", 4.0) and peer.applied == 1
    assert v.state == before == twin.state  # nothing happens between ticks …
    v.step(u), twin.step(u)
    # … the next step integrates in a 4 m/s wind from the south (ArduPilot's default SIM_WIND_DIR 180): pushed north
    dv_north = body_to_world_velocity(v.state)[0] - body_to_world_velocity(twin.state)[0]
    tau_s = v.air.tau_s
    assert dv_north == pytest.approx(4.0 * (1.0 - math.exp(-1e-3 / tau_s)), rel=1e-3)


def test_a_mismatched_or_missing_handshake_is_refused_clearly_and_nothing_is_applied():
    v, said = hovering(), []
    peer = SettingsPeer(v, said.append)
    mav = new_mavlink(SIM_SYSTEM, 51)
    assert peer.handle(mav, set_msg("SIM_WIND_SPD", 4.0)) is None  # no handshake: a core that does not speak v2
    assert peer.ignored == 1 and "without a matching version handshake" in said[-1]
    reply = one(peer.handle(mav, handshake(SIMLINK_VERSION + 1)))  # a newer core: told this simulator's version
    assert setting_of(reply) == (VERSION_NAME, float(SIMLINK_VERSION))
    assert "speaks simulator link version 3, this simulator 2" in said[-1]
    assert peer.handle(mav, set_msg("SIM_WIND_SPD", 4.0)) is None
    assert peer.ignored == 2 and not v.air.active and peer.values["SIM_WIND_SPD"] == 0.0


def test_the_simulator_refuses_a_bad_value_from_the_wire_and_answers_the_value_in_force():
    v = hovering()
    peer = SettingsPeer(v)
    mav = new_mavlink(SIM_SYSTEM, 51)
    peer.handle(mav, handshake())
    peer.handle(mav, set_msg("SIM_WIND_SPD", 3.0))
    for bad in (math.nan, math.inf, 99.0):
        assert setting_of(one(peer.handle(mav, set_msg("SIM_WIND_SPD", bad)))) == ("SIM_WIND_SPD", 3.0)
    assert peer.refused == 3 and v.air.mean_nwu == pytest.approx((3.0, 0.0, 0.0))


def test_the_profile_and_its_scale_select_the_papers_disturbances_and_minus_one_is_the_startup_profile():
    start = named_profile("paper")
    v = SimVehicle(Airframe(), plant_config("paper"), start, seed=2)
    peer = SettingsPeer(v)
    mav = new_mavlink(SIM_SYSTEM, 51)
    peer.handle(mav, handshake())
    peer.handle(mav, set_msg("SIM_DIST_SCALE", 0.5))
    assert v.disturbance.channels["tau_x"].amplitude == 0.5 and v._dist(0.5)[1] == pytest.approx(0.5 * math.sin(1.5))
    peer.handle(mav, set_msg("SIM_DIST_PROF", 2))  # paper-all: the thrust channel too
    assert v._dist(0.5)[0] == pytest.approx(0.5 * math.sin(1.5))
    peer.handle(mav, set_msg("SIM_DIST_PROF", 0))
    assert v._dist(0.5) == (0.0,) * 6
    peer.handle(mav, set_msg("SIM_DIST_PROF", -1))
    peer.handle(mav, set_msg("SIM_DIST_SCALE", 1.0))
    assert v.disturbance is start


# --- the core's end ------------------------------------------------------------------------------------------------


class Wire:
    def __init__(self):
        self.frames: list = []

    def __call__(self, data: bytes) -> None:
        self.frames += parsed(data)


def core_end():
    store, said, wire = ParamStore(None), [], Wire()
    end = SimSettings(store, lambda text, severity: said.append(text))
    end.attach(wire, new_mavlink(SIM_SYSTEM, 1), SIM_SYSTEM)
    return store, end, wire, said


def test_the_core_sends_the_handshake_and_every_setting_at_connect_then_only_what_changes():
    store, end, wire, said = core_end()
    names = [setting_of(m)[0] for m in wire.frames]
    assert names[0] == VERSION_NAME and sorted(names[1:]) == sorted(BY_NAME) and end.sent == 7
    end.answer(one(encode_setting_value(new_mavlink(SIM_SYSTEM, 51), VERSION_NAME, SIMLINK_VERSION)))
    assert end.accepted
    wire.frames.clear()
    store.set("MPC_XY_CRUISE", 3.0)  # not a setting: nothing on the simulator link
    assert store.set("SIM_WIND_TURB", 1.5).accepted
    assert [setting_of(m) for m in wire.frames] == [("SIM_WIND_TURB", 1.5)]
    for bad in (math.nan, math.inf, -math.inf, 31.0, -0.1):  # the store's refusal: nothing is sent
        result = store.set("SIM_WIND_SPD", bad)
        assert not result.accepted and result.value == 0.0
    assert len(wire.frames) == 1 and end.sent == 8 and not said


def test_the_core_stops_sending_to_a_simulator_of_another_version_and_says_so_for_a_silent_one():
    store, end, wire, said = core_end()
    end.answer(one(encode_setting_value(new_mavlink(SIM_SYSTEM, 51), VERSION_NAME, SIMLINK_VERSION + 1)))
    assert "simulator speaks simulator link version 3, this core 2" in said[-1]
    sent = end.sent
    store.set("SIM_WIND_SPD", 2.0)
    assert end.sent == sent and "SIM_WIND_SPD is not applied" in said[-1]
    store, end, wire, said = core_end()  # a simulator of link version 1: never answers
    store.set("SIM_WIND_SPD", 2.0)
    assert end.sent == 8 and "has not answered the settings handshake" in said[-1]


# --- the wind model --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("from_deg, dir_z, ned", [(0.0, 0.0, (-1, 0, 0)), (90.0, 0.0, (0, -1, 0)),
                                                 (180.0, 0.0, (1, 0, 0)), (0.0, 90.0, (0, 0, -1))])
def test_the_wind_blows_away_from_where_it_comes_from_as_ardupilots_sim_wind_dir(from_deg, dir_z, ned):
    assert wind_ned(1.0, from_deg, dir_z) == pytest.approx(ned, abs=1e-12)  # 90 from the east blows west; DIR_Z 90 up


def test_the_turbulence_varies_by_about_sim_wind_turb_and_not_on_the_ground():
    air = Air(0.65, 1e-3, seed=5)
    air.set(0.0, 180.0, 0.0, 2.0)
    assert air.velocity_nwu(False) == (0.0, 0.0, 0.0)
    samples = [air.velocity_nwu(True) for _ in range(30000)]
    for axis in range(3):
        xs = [s[axis] for s in samples[1000:]]
        mean = sum(xs) / len(xs)
        std = math.sqrt(sum((x - mean) ** 2 for x in xs) / len(xs))
        assert 1.6 < std < 2.4, (axis, std)


def test_no_wind_is_the_papers_model_exactly_and_a_wind_set_back_to_zero_restores_it():
    v, twin = hovering("realistic"), hovering("realistic")
    u = hover_commands(v)
    peer = SettingsPeer(v)
    mav = new_mavlink(SIM_SYSTEM, 51)
    peer.handle(mav, handshake())
    for name in BY_NAME:  # a connect re-sends the defaults: nothing is rebuilt, nothing changes
        peer.handle(mav, set_msg(name, BY_NAME[name].default))
    assert peer.applied == 0 and peer.unchanged == len(BY_NAME)
    for _ in range(50):
        v.step(u), twin.step(u)
    assert v.state == twin.state
    peer.handle(mav, set_msg("SIM_WIND_SPD", 2.0))
    peer.handle(mav, set_msg("SIM_WIND_SPD", 0.0))
    assert v._step is v._rk4 and v._sample == v._raw.sample and not v.air.active  # nothing left per step


def test_in_wind_the_accelerometer_feels_the_drag():
    v, twin = hovering(), hovering()
    peer = SettingsPeer(v)
    mav = new_mavlink(SIM_SYSTEM, 51)
    peer.handle(mav, handshake())
    peer.handle(mav, set_msg("SIM_WIND_SPD", 5.0))  # from the south: the air pushes the level vehicle north (+x)
    u = hover_commands(v)
    v.step(u), twin.step(u)
    dx = v.raw_sensors()[0][0] - twin.raw_sensors()[0][0]
    assert dx == pytest.approx(5.0 / v.air.tau_s, rel=0.01)  # ≈ K_DV·5 m/s / m
