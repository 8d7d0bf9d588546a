"""The simulator's live settings: what the core may set in the world while it flies (wind, the paper's disturbance
profiles), declared once for both ends — the core's parameter store declares its parameters from this table, the
simulator validates what it receives against it. The wire format that carries them is flightproto/simlink.py
("Settings"); no pymavlink here, so the pure rooms may read the table.

Wind is ArduPilot's SITL convention (libraries/SITL/SITL.cpp, SIM_Aircraft.cpp `update_wind`), the one set of wind
parameters with both a mean and gusts that a ground station changes at run time: PX4's only run-time wind
parameters are SIH's SIH_WIND_N / SIH_WIND_E (a mean, no gusts; src/modules/simulation/simulator_sih), and PX4 with
Gazebo sets wind in the world file. SIM_WIND_DIR is where the wind comes FROM (true degrees, clockwise from north:
180 blows north), SIM_WIND_DIR_Z its vertical angle (90 = pure updraft), SIM_WIND_TURB the standard deviation of
the random variation. SIM_DIST_PROF / SIM_DIST_SCALE select the paper's disturbance profiles
(sitl/model/disturbances.py, docs/control.md "Disturbances") and scale their amplitude; they are ours.
"""

from __future__ import annotations

from typing import NamedTuple

# The simulator link's version: 1 was the link before settings (state, sensors, motor commands); 2 adds them.
SIMLINK_VERSION = 2
VERSION_NAME = "SIMLINK_VERSION"  # the handshake's PARAM_SET / PARAM_VALUE name (a wire name, not a parameter)

# SIM_DIST_PROF's values: −1 keeps the profile the simulator was started with (`flightstack sitl --disturbance`).
PROFILE_STARTUP = -1
PROFILE_NAMES = ("none", "paper", "paper-all", "gusts")  # SIM_DIST_PROF 0, 1, 2, 3 (sitl.model.disturbances)


class SimSetting(NamedTuple):
    name: str
    integer: bool
    default: float
    min: float
    max: float
    unit: str
    description: str


SETTINGS: tuple[SimSetting, ...] = (
    SimSetting("SIM_WIND_SPD", False, 0.0, 0.0, 30.0, "m/s", "simulated wind: mean speed (ArduPilot's SIM_WIND_SPD)"),
    SimSetting("SIM_WIND_DIR", False, 180.0, 0.0, 360.0, "deg",
               "simulated wind: direction it comes from, true, clockwise from north (180 blows north)"),
    SimSetting("SIM_WIND_DIR_Z", False, 0.0, -90.0, 90.0, "deg",
               "simulated wind: vertical angle (0 horizontal, 90 pure updraft)"),
    SimSetting("SIM_WIND_TURB", False, 0.0, 0.0, 10.0, "m/s", "simulated wind: random variation (standard deviation)"),
    SimSetting("SIM_DIST_PROF", True, PROFILE_STARTUP, PROFILE_STARTUP, len(PROFILE_NAMES) - 1, "",
               "paper's disturbance profile: -1 the simulator's --disturbance, "
               + ", ".join(f"{i} {n}" for i, n in enumerate(PROFILE_NAMES))),
    SimSetting("SIM_DIST_SCALE", False, 1.0, 0.0, 10.0, "", "scale of the disturbance profile's amplitudes"),
)
BY_NAME: dict[str, SimSetting] = {s.name: s for s in SETTINGS}
NAMES = frozenset(BY_NAME)


def refusal(name: str, value: float) -> str | None:
    """Why `value` cannot be setting `name` (unknown, not finite, fractional for an integer, out of range), or None."""
    s = BY_NAME.get(name)
    if s is None:
        return f"unknown simulator setting {name!r}"
    if not value == value or value in (float("inf"), float("-inf")):
        return f"{name}: {value} is not finite"
    if s.integer and value != int(value):
        return f"{name} takes whole numbers, got {value:g}"
    if not s.min <= value <= s.max:
        return f"{name} = {value:g} is outside [{s.min:g}, {s.max:g}] {s.unit}".rstrip()
    return None


def defaults() -> dict[str, float]:
    return {s.name: s.default for s in SETTINGS}
