"""PX4's environment variables (flightproto/px4_env.py) as `flightstack up`, `sitl` and `core` read them: each
fills only what its flag left unset, and a bad value is refused with the variable named."""

import pytest

from flightmath.geo import DEFAULT_HOME, Home
from flightproto.ports import MAX_INSTANCE
from flightproto.px4_env import apply_px4_env, env_home, env_instance, env_speed
from flightstack.cli import build_parser

PX4 = {"PX4_SIM_SPEED_FACTOR": "2.5", "PX4_HOME_LAT": "-35.363261", "PX4_HOME_LON": "149.165230",
       "PX4_HOME_ALT": "584", "PX4_INSTANCE": "3"}
HAS = {"sitl": dict(speed=True, home=True, instance=True), "core": dict(home=True, instance=True),
       "up": dict(speed=True, home=True, instance=True)}


def resolved(command: list[str], environ: dict[str, str]):
    args = build_parser().parse_args(command)
    err = apply_px4_env(args, environ, **HAS[command[0]])
    assert err is None, err
    return args


@pytest.mark.parametrize("sub", ["sitl", "up"])
def test_the_environment_sets_speed_home_and_instance_when_no_flag_does(sub):
    args = resolved([sub], PX4)
    assert args.speed == 2.5 and args.instance == 3
    assert Home.parse(args.home) == Home(-35.363261, 149.16523, 584.0)


def test_the_core_takes_home_and_instance_but_has_no_speed():
    args = resolved(["core"], PX4)
    assert args.instance == 3 and Home.parse(args.home) == Home(-35.363261, 149.16523, 584.0)
    assert not hasattr(args, "speed")
    bad_speed = {**PX4, "PX4_SIM_SPEED_FACTOR": "abc"}  # not the core's to read
    assert resolved(["core"], bad_speed).instance == 3


@pytest.mark.parametrize("sub", ["sitl", "up"])
def test_flags_win_over_the_environment(sub):
    args = resolved([sub, "--speed", "0", "--instance", "7", "--home", "10,20,30"], PX4)
    assert (args.speed, args.instance, args.home) == (0.0, 7, "10,20,30")
    core = resolved(["core", "--instance", "0", "--home", "1,2,3"], PX4)
    assert (core.instance, core.home) == (0, "1,2,3")


def test_a_flag_given_leaves_its_variable_unread_even_when_bad():
    bad = {"PX4_SIM_SPEED_FACTOR": "-1", "PX4_HOME_LAT": "abc", "PX4_INSTANCE": "999"}
    args = resolved(["sitl", "--speed", "1", "--home", "1,2,3", "--instance", "2"], bad)
    assert (args.speed, args.home, args.instance) == (1.0, "1,2,3", 2)


def test_nothing_set_keeps_the_defaults():
    for environ in ({}, {name: "" for name in PX4}, {name: "  " for name in PX4}):  # empty: unset, as rcS's -n
        args = resolved(["sitl"], environ)
        assert (args.speed, args.home, args.instance) == (1.0, None, 0)


def test_a_home_variable_left_unset_keeps_px4s_default_for_it():
    assert Home.parse(env_home({"PX4_HOME_LAT": "12.5"})) == Home(12.5, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m)
    assert Home.parse(env_home({"PX4_HOME_ALT": "-10"})) == DEFAULT_HOME._replace(alt_m=-10.0)
    assert env_home({}) is None


def test_the_full_range_is_accepted():
    assert env_speed({"PX4_SIM_SPEED_FACTOR": "0.5"}) == 0.5
    assert env_instance({"PX4_INSTANCE": str(MAX_INSTANCE)}) == MAX_INSTANCE
    assert env_instance({"PX4_INSTANCE": "0"}) == 0
    assert Home.parse(env_home({"PX4_HOME_LAT": "-89.9", "PX4_HOME_LON": "180", "PX4_HOME_ALT": "0"})) \
        == Home(-89.9, 180.0, 0.0)


BAD = [
    ("PX4_HOME_LAT", "abc", "not a number"),
    ("PX4_HOME_LAT", "47.3abc", "not a number"),
    ("PX4_HOME_LAT", "90", "latitude in (−90, 90)"),
    ("PX4_HOME_LAT", "-91", "latitude in (−90, 90)"),
    ("PX4_HOME_LAT", "nan", "latitude in (−90, 90)"),
    ("PX4_HOME_LON", "180.5", "longitude in [−180, 180]"),
    ("PX4_HOME_LON", "east", "not a number"),
    ("PX4_HOME_ALT", "inf", "finite altitude"),
    ("PX4_HOME_ALT", "1,2", "not a number"),
    ("PX4_SIM_SPEED_FACTOR", "0", "finite speed factor > 0"),
    ("PX4_SIM_SPEED_FACTOR", "-2", "finite speed factor > 0"),
    ("PX4_SIM_SPEED_FACTOR", "nan", "finite speed factor > 0"),
    ("PX4_SIM_SPEED_FACTOR", "inf", "finite speed factor > 0"),
    ("PX4_SIM_SPEED_FACTOR", "fast", "not a number"),
    ("PX4_INSTANCE", str(MAX_INSTANCE + 1), f"0 … {MAX_INSTANCE}"),
    ("PX4_INSTANCE", "-1", f"0 … {MAX_INSTANCE}"),
    ("PX4_INSTANCE", "1.5", "not a whole number"),
    ("PX4_INSTANCE", "one", "not a whole number"),
]


@pytest.mark.parametrize("sub, name, value, words", [
    (sub, *bad) for sub in HAS for bad in BAD
    if not (sub == "core" and bad[0] == "PX4_SIM_SPEED_FACTOR")  # the core has no speed (tested above)
])
def test_each_bad_value_is_refused_with_its_variable_named(sub, name, value, words):
    args = build_parser().parse_args([sub])
    err = apply_px4_env(args, {name: value}, **HAS[sub])
    assert err is not None and f"{name}={value!r}" in err and words in err, err
