"""The vehicle's parameters, declared once: name (≤ 16 characters, MAVLink's param_id), type, default, range,
unit and description — and a store that validates, persists and turns them into controller gains.

PX4's names are used where PX4 has the parameter (MIS_TAKEOFF_ALT, MPC_XY_CRUISE, MC_ROLLRATE_P, …); the
sliding-mode gains are ours (NTS_*, FOS_*, SOS_*, HGA_*, POS_*). Gain defaults come from the `realistic` gain
set (flightcore.control.controllers.presets), the one a vehicle with rotor limits flies. A set that is out of range,
of the wrong type, or that makes no controller (p/q outside (1, 2), an even p) keeps the old value and says
why. The store is written atomically (temporary file + fsync + rename) so a crash never leaves half a file;
`set` itself never writes: it tells `on_change`, and the core's saver (flightcore.io.params_saver) writes
the latest values off the loop thread. The PARAM_* protocol that serves it is flightcore.io.mavlink.parameters.
The temporary files are named `.params-<file name>.<random>` beside the file; those a killed save left behind are
removed when a store of that file is opened.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import IntEnum
from pathlib import Path

from flightcore.control.controllers import CONTROLLER_NAMES
from flightcore.control.controllers.gains import (
    GainSet,
    HgaGains,
    InvalidGains,
    LinearSmcGains,
    NtsmcGains,
    PositionGains,
    Px4PidGains,
    SuperTwistingGains,
)
from flightcore.control.controllers.presets import GAIN_SETS
from flightproto.sim_settings import SETTINGS as SIM_SETTINGS

PARAM_ID_LEN = 16
_AXES = ("Z", "ROLL", "PITCH", "YAW")  # the (z, φ, θ, ψ) channels of the sliding-mode gains


class ParamType(IntEnum):
    """MAV_PARAM_TYPE values."""

    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamDef:
    name: str
    type: ParamType
    default: float
    min: float
    max: float
    unit: str
    description: str

    def __post_init__(self) -> None:
        if not (0 < len(self.name) <= PARAM_ID_LEN and self.name.replace("_", "").isalnum()
                and self.name == self.name.upper()):
            raise ValueError(f"parameter name {self.name!r}: 1–{PARAM_ID_LEN} characters of A–Z, 0–9, _")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{self.name}: default {self.default} outside [{self.min}, {self.max}]")


def _real(name, default, lo, hi, unit, text) -> ParamDef:
    return ParamDef(name, ParamType.REAL32, float(default), lo, hi, unit, text)


def _int(name, default, lo, hi, text, unit="") -> ParamDef:
    return ParamDef(name, ParamType.INT32, int(default), lo, hi, unit, text)


_PX4 = (  # (PX4 name, Px4PidGains field, unit, max, description)
    ("MPC_XY_P", "mpc_xy_p", "1/s", 10, "horizontal position gain"),
    ("MPC_Z_P", "mpc_z_p", "1/s", 10, "vertical position gain"),
    ("MPC_XY_VEL_P_ACC", "mpc_xy_vel_p", "1/s", 20, "horizontal velocity P"),
    ("MPC_XY_VEL_I_ACC", "mpc_xy_vel_i", "1/s²", 20, "horizontal velocity I"),
    ("MPC_XY_VEL_D_ACC", "mpc_xy_vel_d", "", 5, "horizontal velocity D"),
    ("MPC_Z_VEL_P_ACC", "mpc_z_vel_p", "1/s", 20, "vertical velocity P"),
    ("MPC_Z_VEL_I_ACC", "mpc_z_vel_i", "1/s²", 20, "vertical velocity I"),
    ("MPC_Z_VEL_D_ACC", "mpc_z_vel_d", "", 5, "vertical velocity D"),
    ("MPC_XY_VEL_MAX", "mpc_xy_vel_max", "m/s", 30, "largest horizontal speed"),
    ("MPC_Z_VEL_MAX_UP", "mpc_z_vel_max_up", "m/s", 10, "largest climb speed"),
    ("MPC_Z_VEL_MAX_DN", "mpc_z_vel_max_dn", "m/s", 10, "largest descent speed"),
    ("MC_ROLL_P", "mc_roll_p", "1/s", 20, "roll attitude gain"),
    ("MC_PITCH_P", "mc_pitch_p", "1/s", 20, "pitch attitude gain"),
    ("MC_YAW_P", "mc_yaw_p", "1/s", 10, "yaw attitude gain"),
    ("MC_ROLLRATE_P", "mc_rollrate_p", "", 1, "roll rate P"),
    ("MC_ROLLRATE_I", "mc_rollrate_i", "", 1, "roll rate I"),
    ("MC_ROLLRATE_D", "mc_rollrate_d", "", 0.1, "roll rate D"),
    ("MC_PITCHRATE_P", "mc_pitchrate_p", "", 1, "pitch rate P"),
    ("MC_PITCHRATE_I", "mc_pitchrate_i", "", 1, "pitch rate I"),
    ("MC_PITCHRATE_D", "mc_pitchrate_d", "", 0.1, "pitch rate D"),
    ("MC_YAWRATE_P", "mc_yawrate_p", "", 1, "yaw rate P"),
    ("MC_YAWRATE_I", "mc_yawrate_i", "", 1, "yaw rate I"),
    ("MC_RR_INT_LIM", "mc_rr_int_lim", "", 1, "rate integrator limit"),
)
_PX4_DEGREES = (("MPC_TILTMAX_AIR", "mpc_tiltmax_air_rad"), ("MC_ROLLRATE_MAX", "mc_rollrate_max_rad"),
                ("MC_YAWRATE_MAX", "mc_yawrate_max_rad"))  # degrees in the parameter, radians in the gains


# Identity and setup parameters ground stations read on PX4 (docs/mavlink.md, "Identity and standard parameters").
# MAV_SYS_ID is the HEARTBEAT's sysid from the next boot (its default is 1 + instance: ParamStore(defaults=...), as
# PX4's init.d-posix/rcS sets it); the others are fixed (min = max) at what this vehicle is: PX4 SITL's quad on the
# simulator's MAVLink API (airframe 10015, gazebo-classic iris), its simulated sensors' device ids as PX4 SITL's rcS
# sets them (so QGroundControl's sensor setup shows them calibrated), no RC (RC_MAP_* unassigned, PX4's default).
_IDENTITY = (
    _int("MAV_SYS_ID", 1, 1, 255, "MAVLink system id (the HEARTBEAT's sysid): applies at the next boot"),
    _int("MAV_COMP_ID", 1, 1, 1, "MAVLink component id: the autopilot, 1 (fixed here)"),
    _int("SYS_AUTOSTART", 10015, 10015, 10015, "airframe: PX4 SITL's quadrotor on the simulator MAVLink API "
         "(10015 gazebo-classic iris; fixed)"),
    _int("SYS_HITL", 0, 0, 0, "hardware in the loop: 0, this is software in the loop (fixed)"),
    _int("CAL_GYRO0_ID", 1310988, 1310988, 1310988, "gyro 0 device id: PX4 SITL's simulated IMU (fixed)"),
    _int("CAL_ACC0_ID", 1310988, 1310988, 1310988, "accelerometer 0 device id: PX4 SITL's simulated IMU (fixed)"),
    _int("CAL_MAG0_ID", 197388, 197388, 197388, "magnetometer 0 device id: PX4 SITL's simulated mag (fixed)"),
    *(_int(f"RC_MAP_{axis}", 0, 0, 0, f"RC channel of {axis.lower()}: 0 unassigned (no RC here; fixed)")
      for axis in ("ROLL", "PITCH", "YAW", "THROTTLE", "FLTMODE")),
)


def _declare(g: GainSet) -> tuple[ParamDef, ...]:
    """Every parameter, with the gain defaults of gain set `g`."""
    defs: list[ParamDef] = [
        _int("FS_CTRL", 0, 0, len(CONTROLLER_NAMES) - 1,
             "controller: " + ", ".join(f"{i} {n}" for i, n in enumerate(CONTROLLER_NAMES))),
    ]
    for i, axis in enumerate(_AXES):
        defs += [
            _real(f"NTS_C1_{axis}", g.ntsmc.c1[i], 1e-3, 1e3, "", f"NTSMC surface gain c1 ({axis.lower()})"),
            _real(f"NTS_C2_{axis}", g.ntsmc.c2[i], 0.0, 1e3, "N" if i == 0 else "N·m",
                  f"NTSMC switching gain c2 ({axis.lower()})"),
            _real(f"FOS_LAM_{axis}", g.fosmc.lam[i], 1e-3, 1e3, "1/s", f"FOSMC surface slope λ ({axis.lower()})"),
            _real(f"FOS_K_{axis}", g.fosmc.k[i], 0.0, 1e3, "N" if i == 0 else "N·m",
                  f"FOSMC switching gain k ({axis.lower()})"),
            _real(f"SOS_LAM_{axis}", g.sosmc.lam[i], 1e-3, 1e3, "1/s", f"SOSMC surface slope λ ({axis.lower()})"),
            _real(f"SOS_K1_{axis}", g.sosmc.k1[i], 0.0, 1e3, "", f"super-twisting k1 ({axis.lower()})"),
            _real(f"SOS_K2_{axis}", g.sosmc.k2[i], 0.0, 1e4, "", f"super-twisting k2 ({axis.lower()})"),
            _real(f"HGA_EPS_{axis}", g.hga.epsilon[i], 1e-6, 10.0, "", f"HGA boundary ε on σ ({axis.lower()})"),
        ]
    defs += [
        _int("NTS_P", g.ntsmc.p, 1, 99, "NTSMC exponent numerator p (odd, 1 < p/q < 2)"),
        _int("NTS_Q", g.ntsmc.q, 1, 99, "NTSMC exponent denominator q (odd)"),
        _real("HGA_K", g.hga.gain, 1e-3, 10.0, "", "HGA filter gain K"),
        _real("HGA_T", g.hga.time_constant_s, 1e-4, 1.0, "s", "HGA filter time constant T"),
        _real("POS_KP_XY", g.position.kp_xy, 1e-3, 100.0, "1/s²", "position loop proportional gain"),
        _real("POS_KD_XY", g.position.kd_xy, 1e-3, 100.0, "1/s", "position loop derivative gain"),
        _real("POS_TILT_MAX", math.degrees(g.position.tilt_max_rad), 1.0, 80.0, "deg", "largest tilt asked for"),
        _real("POS_FILT_W", g.position.filter_omega_radps, 1.0, 400.0, "rad/s",
              "attitude-reference command filter natural frequency"),
    ]
    k = g.px4pid
    defs += [_real(name, getattr(k, field), 0.0, hi, unit, "PX4-style " + text) for name, field, unit, hi, text in _PX4]
    defs += [
        _real("MPC_TILTMAX_AIR", math.degrees(k.mpc_tiltmax_air_rad), 1.0, 80.0, "deg", "PX4-style largest tilt"),
        _real("MC_ROLLRATE_MAX", math.degrees(k.mc_rollrate_max_rad), 1.0, 1800.0, "deg/s", "largest roll rate"),
        _real("MC_YAWRATE_MAX", math.degrees(k.mc_yawrate_max_rad), 1.0, 1800.0, "deg/s", "largest yaw rate"),
        # Mission, navigation and failsafes (PX4's names and defaults).
        _real("MIS_TAKEOFF_ALT", 2.5, 0.5, 100.0, "m", "take-off altitude when the command gives none"),
        _real("MPC_XY_CRUISE", 5.0, 0.5, 20.0, "m/s", "cruise speed between waypoints"),
        _real("MPC_LAND_SPEED", 0.7, 0.2, 3.0, "m/s", "landing descent speed"),
        _real("RTL_RETURN_ALT", 30.0, 2.0, 150.0, "m", "altitude above home for the return"),
        _real("RTL_MIN_DIST", 10.0, 0.0, 1000.0, "m", "closer to home than this, return at the altitude flown"),
        _real("NAV_ACC_RAD", 2.0, 0.05, 50.0, "m", "waypoint acceptance radius"),
        _real("NAV_MC_ALT_RAD", 0.8, 0.05, 10.0, "m", "waypoint acceptance altitude (vertical radius)"),
        _real("COM_DL_LOSS_T", 10.0, 1.0, 300.0, "s", "GCS heartbeat loss before the data-link failsafe"),
        _int("NAV_DLL_ACT", 0, 0, 3, "data-link loss action: 0 off, 1 hold, 2 return, 3 land"),
        _int("MAV_SIGN_CFG", 2, 0, 2, "MAVLink signing once a key is set: 0 sign only what the vehicle sends, "
             "1 require it except on the onboard link, 2 require it on every link"),
        _real("COM_OF_LOSS_T", 1.0, 0.1, 60.0, "s", "offboard setpoint loss before its failsafe"),
        _int("COM_OBL_RC_ACT", 0, 0, 3, "offboard loss action: 0 hold, 1 return, 2 land, 3 off"),
        _int("GF_ACTION", 2, 0, 5, "geofence breach action (PX4's): 0 none, 1 warning, 2 hold, 3 return, "
             "4 terminate (lands here), 5 land"),
        _int("GF_PREDICT", 0, 0, 1, "1: test the geofence at the predicted stopping point"),
        _int("RTL_TYPE", 0, 0, 6, "return destination: 0 closest of home and rally points, 1 rally point "
             "(or mission landing) first, 3 closest of all, 5 rally points only; 2, 4, 6 fly as 0"),
        _real("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m", "geofence radius around home (0 = none)"),
        _real("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m", "geofence height above home (0 = none)"),
        _real("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s", "disarm this long after landing (−1 = never)"),
        _real("BAT_LOW_THR", 0.15, 0.05, 0.5, "", "battery share that triggers the low-battery return"),
        _real("SIM_BAT_DRAIN", 600.0, 5.0, 86400.0, "s", "simulated battery: seconds to drain at hover"),
        _real("BAT_CRIT_THR", 0.07, 0.02, 0.4, "", "battery share that triggers the critical landing"),
        _int("SYS_FAILURE_EN", 0, 0, 1, "failure injection: 1 accepts MAV_CMD_INJECT_FAILURE (0: DENIED)"),
        _int("COM_POSCTL_NAVL", 0, 0, 1, "position lost in POSCTL: 0 altitude mode (ALTCTL), 1 land"),
        # Orbit (DO_ORBIT, mode ORBIT: flightcore.nav.orbit); PX4's flight_task_orbit_params.yaml.
        _real("MC_ORBIT_RAD_MAX", 1000.0, 1.0, 10000.0, "m", "largest orbit radius"),
        _int("MC_ORBIT_YAW_MOD", 0, 0, 4, "orbit yaw when DO_ORBIT leaves it: 0 front to the centre, 1 initial "
             "heading, 2 uncontrolled, 3 front along the circle, 4 yaw stick (2 and 4 hold the heading here)"),
        # Manual control (MANUAL_CONTROL sticks, flightcore.nav.sticks) and its loss; PX4's names and defaults.
        _real("COM_RC_LOSS_T", 0.5, 0.0, 35.0, "s", "manual control (sticks) silent this long is lost"),
        _int("NAV_RCL_ACT", 2, 1, 6, "manual control loss action: 1 hold, 2 return, 3 land (5, 6: only announced)"),
        _int("COM_RCL_EXCEPT", 0, 0, 31, "modes without the manual control loss failsafe: bit 0 mission, "
             "1 auto modes, 2 offboard"),
        _int("COM_RC_IN_MODE", 3, 0, 6, "stick input: MANUAL_CONTROL flown unless 4 (stick input ignored) "
             "or 0 (RC only: there is no RC here)"),
        _real("MPC_VEL_MANUAL", 10.0, 1.0, 20.0, "m/s", "POSCTL: horizontal speed at full stick"),
        _real("MPC_ACC_HOR", 3.0, 2.0, 15.0, "m/s²", "POSCTL: horizontal acceleration"),
        _real("MPC_JERK_MAX", 8.0, 0.5, 500.0, "m/s³", "POSCTL: horizontal jerk limit"),
        _real("MPC_JERK_AUTO", 4.0, 1.0, 80.0, "m/s³", "auto modes (missions, braking): jerk limit"),
        _real("MPC_XY_TRAJ_P", 0.5, 0.1, 1.0, "", "missions: share of MPC_ACC_HOR a corner may use"),
        _real("MPC_MAN_TILT_MAX", 35.0, 1.0, 90.0, "deg", "ALTCTL/STABILIZED: tilt at full stick"),
        _real("MPC_HOLD_DZ", 0.1, 0.0, 1.0, "", "stick dead zone"),
        _real("MPC_XY_MAN_EXPO", 0.6, 0.0, 1.0, "", "roll/pitch stick expo"),
        _real("MPC_Z_MAN_EXPO", 0.6, 0.0, 1.0, "", "throttle stick expo"),
        _real("MPC_YAW_EXPO", 0.6, 0.0, 1.0, "", "yaw stick expo"),
        _real("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, "m/s²", "largest upward acceleration"),
        _real("MPC_ACC_DOWN_MAX", 3.0, 2.0, 15.0, "m/s²", "largest downward acceleration"),
        _real("MPC_MAN_Y_MAX", 150.0, 0.0, 400.0, "deg/s", "yaw rate at full stick"),
        _real("MPC_MAN_Y_TAU", 0.08, 0.0, 5.0, "s", "yaw stick filter time constant"),
        # Follow-me (FOLLOW_TARGET, AUTO.FOLLOW_TARGET: flightcore.nav.follow); PX4's names, ranges and defaults.
        _real("FLW_TGT_HT", 8.0, 8.0, 1000.0, "m", "follow height above home (or the target, FLW_TGT_ALT_M 2)"),
        _real("FLW_TGT_DST", 8.0, 1.0, 1000.0, "m", "follow distance from the target"),
        _real("FLW_TGT_FA", 180.0, -180.0, 180.0, "deg", "follow angle from the target's course, clockwise "
              "(0 front, 90 right, 180 behind)"),
        _real("FLW_TGT_RS", 0.1, 0.0, 1.0, "", "target estimate: lower follows new fixes more closely"),
        _int("FLW_TGT_ALT_M", 0, 0, 2, "follow altitude: 0 above home, 1 above the terrain (flat here), "
             "2 above the target"),
        _real("FLW_TGT_MAX_VEL", 5.0, 0.0, 20.0, "m/s", "largest tangential speed around the target"),
        # Ours: PX4 has no in-air take-over today (flightcore.nav.commander says what it once had).
        _int("COM_TAKEOVER_ACT", 0, 0, 1, "a core that starts with the vehicle flying takes it over, then: "
             "0 holds, 1 lands"),
    ]
    # The simulator's live settings (wind: ArduPilot's SIM_WIND_*; the paper's disturbance profiles), declared from
    # their one table, flightproto/sim_settings.py; flightcore.io.simsettings sends them over the simulator link.
    defs += [_int(s.name, s.default, s.min, s.max, s.description, s.unit) if s.integer
             else _real(s.name, s.default, s.min, s.max, s.unit, s.description) for s in SIM_SETTINGS]
    defs += _IDENTITY
    return tuple(defs)


# One declaration per gain set: the same names, types and ranges; the gain defaults of that config.
DECLARATIONS: dict[str, tuple[ParamDef, ...]] = {name: _declare(g) for name, g in GAIN_SETS.items()}
PARAMS: tuple[ParamDef, ...] = DECLARATIONS["realistic"]
BY_NAME: dict[str, ParamDef] = {p.name: p for p in PARAMS}
if len(BY_NAME) != len(PARAMS):  # pragma: no cover - a declaration mistake
    raise AssertionError("a parameter is declared twice")
# Parameters that change the controller (applied by rebuilding it at a tick boundary).
GAIN_PARAMS = frozenset(n for n in BY_NAME if n == "FS_CTRL" or n.startswith(("NTS_", "FOS_", "SOS_", "HGA_", "POS_"))
                        ) | {name for name, *_ in _PX4} | {name for name, _ in _PX4_DEGREES}


@dataclass(frozen=True, slots=True)
class SetResult:
    accepted: bool
    value: float  # the value now in force (the old one when refused)
    reason: str = ""


class ParamStore:
    """Current values by name, in declaration order (the PARAM_VALUE index)."""

    def __init__(self, path: Path | None = None, config: str = "realistic", defaults: dict | None = None):
        """`defaults`: {name: value} replacing declared defaults in this store, as PX4's `param set-default`
        (MAV_SYS_ID 1 + instance); a value still unchanged is not written to the file."""
        if config not in DECLARATIONS:
            raise ValueError(f"unknown config {config!r}; choose one of {', '.join(DECLARATIONS)}")
        self.path = Path(path) if path is not None else None
        self.defs = DECLARATIONS[config]
        if defaults:
            self.defs = tuple(replace(d, default=defaults[d.name]) if d.name in defaults else d for d in self.defs)
        self.by_name = {p.name: p for p in self.defs}
        self.values: dict[str, float] = {p.name: p.default for p in self.defs}
        self.load_warnings: list[str] = []
        self.version = 0  # accepted sets since start: a saver writes when it has not written this one
        self.on_change: Callable[[], None] | None = None  # told after every accepted set
        self.watchers: list[Callable[[str], None]] = []  # told the name after every accepted set (the saver's aside)
        self.removed_temps: list[Path] = []  # what a killed save had left, removed at opening
        if self.path is not None:
            self._remove_stale_temps()
        if self.path is not None and self.path.exists():
            self._load()

    def __len__(self) -> int:
        return len(self.defs)

    def index(self, name: str) -> int:
        return list(self.by_name).index(name)

    def by_index(self, i: int) -> ParamDef:
        return self.defs[i]

    def get(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value) -> SetResult:
        """Validate and apply one value; refused values leave the store as it was."""
        d = self.by_name.get(name)
        if d is None:
            return SetResult(False, math.nan, f"unknown parameter {name!r}")
        old = self.values[name]
        try:
            v = float(value)
        except (TypeError, ValueError):
            return SetResult(False, old, f"{name}: {value!r} is not a number")
        if not math.isfinite(v):
            return SetResult(False, old, f"{name}: {v} is not finite")
        if d.type is ParamType.INT32:
            if v != int(v):
                return SetResult(False, old, f"{name} takes whole numbers, got {v:g}")
            v = int(v)
        if not d.min <= v <= d.max:
            return SetResult(False, old, f"{name} = {v:g} is outside [{d.min:g}, {d.max:g}] {d.unit}".rstrip())
        if name in GAIN_PARAMS:  # only these make the gain set (a non-gain set is 3x cheaper without the check)
            try:  # checked on a copy: the saver thread's snapshot must never see a value that is then refused
                self.gains({**self.values, name: v})
            except InvalidGains as e:
                return SetResult(False, old, f"{name} = {v:g} refused: {e}")
        self.values[name] = v
        self.version += 1
        if self.on_change is not None:
            self.on_change()
        for watch in self.watchers:
            watch(name)
        return SetResult(True, v)

    @property
    def controller(self) -> str:
        return CONTROLLER_NAMES[int(self.values["FS_CTRL"])]

    def gains(self, values: dict[str, float] | None = None) -> GainSet:
        """The gain set the store's values (or `values`) describe (raises InvalidGains when they make no
        controller)."""
        v = self.values if values is None else values

        def axes(prefix: str) -> tuple:
            return tuple(float(v[f"{prefix}_{a}"]) for a in _AXES)

        pid = Px4PidGains(**{field: float(v[name]) for name, field, *_ in _PX4},
                          **{field: math.radians(v[name]) for name, field in _PX4_DEGREES})
        return GainSet(
            name="params",
            ntsmc=NtsmcGains(axes("NTS_C1"), axes("NTS_C2"), int(v["NTS_P"]), int(v["NTS_Q"])),
            fosmc=LinearSmcGains(axes("FOS_LAM"), axes("FOS_K")),
            sosmc=SuperTwistingGains(axes("SOS_LAM"), axes("SOS_K1"), axes("SOS_K2")),
            hga=HgaGains(axes("HGA_EPS"), float(v["HGA_K"]), float(v["HGA_T"])),
            position=PositionGains(float(v["POS_KP_XY"]), float(v["POS_KD_XY"]), math.radians(v["POS_TILT_MAX"]),
                                   float(v["POS_FILT_W"])),
            px4pid=pid,
        )

    # --- persistence ---------------------------------------------------------------------------------

    def snapshot(self) -> tuple[int, dict[str, float]]:
        """(version, a copy of the values): what a saver on another thread writes (one dict copy, atomic under
        the GIL, so never half of a set)."""
        return self.version, dict(self.values)

    def save(self, values: dict[str, float] | None = None) -> None:
        """Write every value (of `values`, a snapshot, or the store's own) that differs from its default,
        atomically: a temporary file, fsynced, renamed over the old one — whole after a crash or a kill -9."""
        values = self.values if values is None else values
        changed = {n: v for n, v in values.items() if v != self.by_name[n].default}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=self._temp_prefix(), dir=self.path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                json.dump({"format": "flightstack-params-1", "values": changed}, f, indent=1, sort_keys=True)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            os.unlink(tmp)
            raise

    def _temp_prefix(self) -> str:
        """The temporary files of this store's saves: named after its file, so that the stores of other files in
        the same directory (a fleet's NAME-k.json) never take them for their own."""
        return f".params-{self.path.name}."

    def _remove_stale_temps(self) -> None:
        """Temporary files of saves that never finished (a kill -9 between the write and the rename): this
        file's own, and those of the earlier naming (`.params-` + tempfile's 8 characters, no file name), which
        named no file."""
        try:
            found = list(self.path.parent.glob(".params-*"))
        except OSError:
            return
        prefix = self._temp_prefix()
        for temp in found:
            rest = temp.name[len(".params-"):]
            if temp.name.startswith(prefix) or (len(rest) == 8 and "." not in rest):
                try:
                    temp.unlink()
                    self.removed_temps.append(temp)
                except OSError:
                    pass
        if self.removed_temps:
            self.load_warnings.append(f"removed {len(self.removed_temps)} temporary file(s) of an interrupted save "
                                      f"beside {self.path.name}")

    def _load(self) -> None:
        """Values from the file, each validated like a SET; what is refused is reported and skipped."""
        try:
            data = json.loads(self.path.read_text())
            values = data["values"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            self.load_warnings.append(f"{self.path}: unreadable ({e}); defaults kept")
            return
        if not isinstance(values, dict):
            self.load_warnings.append(f"{self.path}: no table of values; defaults kept")
            return
        for name, value in values.items():
            r = self.set(name, value)
            if not r.accepted:
                self.load_warnings.append(f"{self.path}: {r.reason}")
        self.version = 0  # what was loaded is what the file holds
