"""Flight modes and their PX4 encoding (custom_mode = sub_mode << 24 | main_mode << 16), as MAVLink clients
(QGroundControl, MAVSDK, pymavlink's mode_mapping) expect from a PX4 vehicle."""

from __future__ import annotations

from enum import IntEnum


class Mode(IntEnum):
    POSCTL = 1  # position hold: hold where the mode was entered
    AUTO_TAKEOFF = 2
    AUTO_LOITER = 3
    AUTO_MISSION = 4
    AUTO_RTL = 5
    AUTO_LAND = 6
    OFFBOARD = 7
    ORBIT = 8  # MAV_CMD_DO_ORBIT: PX4 flies it as a POSCTL sub-mode
    ALTCTL = 9  # sticks: roll/pitch angles, climb rate; holds altitude
    STABILIZED = 10  # sticks: roll/pitch angles, collective thrust
    AUTO_FOLLOW_TARGET = 11  # FOLLOW_TARGET messages followed


# (main mode, sub mode) of PX4's px4_custom_mode.
PX4_MODES: dict[Mode, tuple[int, int]] = {
    Mode.POSCTL: (3, 0),
    Mode.AUTO_TAKEOFF: (4, 2),
    Mode.AUTO_LOITER: (4, 3),
    Mode.AUTO_MISSION: (4, 4),
    Mode.AUTO_RTL: (4, 5),
    Mode.AUTO_LAND: (4, 6),
    Mode.OFFBOARD: (6, 0),
    Mode.ORBIT: (3, 1),  # PX4_CUSTOM_MAIN_MODE_POSCTL, PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT
    Mode.ALTCTL: (2, 0),
    Mode.STABILIZED: (7, 0),
    Mode.AUTO_FOLLOW_TARGET: (4, 8),
}
_BY_PX4 = {v: k for k, v in PX4_MODES.items()}
PX4_NAMES = {Mode.POSCTL: "POSCTL", Mode.AUTO_TAKEOFF: "AUTO.TAKEOFF", Mode.AUTO_LOITER: "AUTO.LOITER",
             Mode.AUTO_MISSION: "AUTO.MISSION", Mode.AUTO_RTL: "AUTO.RTL", Mode.AUTO_LAND: "AUTO.LAND",
             Mode.OFFBOARD: "OFFBOARD", Mode.ORBIT: "ORBIT", Mode.ALTCTL: "ALTCTL", Mode.STABILIZED: "STABILIZED",
             Mode.AUTO_FOLLOW_TARGET: "AUTO.FOLLOW_TARGET"}


def custom_mode(mode: Mode) -> int:
    main, sub = PX4_MODES[mode]
    return sub << 24 | main << 16


def mode_from_custom(custom: int) -> Mode | None:
    """The mode a HEARTBEAT's or SET_MODE's custom_mode names; None if we do not fly it."""
    return mode_from_px4((custom >> 16) & 0xFF, (custom >> 24) & 0xFF)


def mode_from_px4(main: int, sub: int) -> Mode | None:
    """As DO_SET_MODE gives it (param2 main, param3 sub). AUTO with sub 0 means PX4's AUTO.LOITER."""
    if main == 4 and sub == 0:
        return Mode.AUTO_LOITER
    return _BY_PX4.get((main, sub))


# The short names a ground station's mode buttons use (QGroundControl's words), each a mode we fly; DO_SET_MODE
# takes PX4_MODES[...] of it as param2 (main) and param3 (sub).
SHORT_NAMES: dict[str, Mode] = {"HOLD": Mode.AUTO_LOITER, "MISSION": Mode.AUTO_MISSION, "RTL": Mode.AUTO_RTL,
                                "LAND": Mode.AUTO_LAND, "POSCTL": Mode.POSCTL, "OFFBOARD": Mode.OFFBOARD}
