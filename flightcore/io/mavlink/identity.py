"""PROTOCOL_VERSION and the standard modes protocol (AVAILABLE_MODES, CURRENT_MODE), as PX4 answers them.

The installed pymavlink (2.4.50) has neither in common.xml: PROTOCOL_VERSION (id 300) is in none of its dialects,
and AVAILABLE_MODES (435), CURRENT_MODE (436), AVAILABLE_MODES_MONITOR (437) are only in development.xml. So
PROTOCOL_VERSION is defined here as MAVLink's C library defines it (22 bytes, CRC extra 217) and all four are
added to common's message map, so that the links (and any pymavlink parser of this process) decode them;
QGroundControl and MAVSDK carry them.

- PROTOCOL_VERSION (PX4: mavlink_main.cpp send_protocol_version): version 200 (the link speaks MAVLink 2), min 100,
  max 200, spec_version_hash zero (PX4's TODO), library_version_hash the first 8 bytes of the library's git hash
  (ours: of pymavlink's version string). Asked by MAV_CMD_REQUEST_PROTOCOL_VERSION or REQUEST_MESSAGE(300): ACCEPTED
  and sent. (A refused request makes QGroundControl 4.4 fall back to MAVLink 1.)
- AVAILABLE_MODES (PX4: streams/AVAILABLE_MODES.hpp request_message): REQUEST_MESSAGE(435, param2 index): 0 sends
  every mode, 1..N that one; an index past N is DENIED (PX4's request_message returns false). Modes in PX4's
  nav_state order, numbered from 1; standard_mode as PX4's mode_util::getStandardModeFromNavState maps a multicopter's
  (POSCTL position hold, ALTCTL altitude hold, ORBIT, RTL safe recovery, MISSION, LAND, TAKEOFF); a name only for
  the non-standard ones (PX4's ui.hpp nav_state_names); none is advanced, all user-selectable. The set never
  changes here, so AVAILABLE_MODES_MONITOR (sent by PX4 only after a dynamic change) is never sent.
- CURRENT_MODE (PX4: streams/CURRENT_MODE.hpp): the standard mode, custom_mode, and intended_custom_mode (the mode
  asked for last; here the mode flown: a refused change is not remembered).
"""

from __future__ import annotations

import struct
import zlib

import pymavlink
from pymavlink.dialects.v20 import common as M
from pymavlink.dialects.v20 import development as D

from flightproto.modes import Mode, custom_mode

PROTOCOL_VERSION_ID = 300
AVAILABLE_MODES_ID, CURRENT_MODE_ID = D.MAVLINK_MSG_ID_AVAILABLE_MODES, D.MAVLINK_MSG_ID_CURRENT_MODE


class MAVLink_protocol_version_message(M.MAVLink_message):  # noqa: N801 (pymavlink's naming)
    """PROTOCOL_VERSION, as mavgen would generate it (common.xml until 2025)."""

    id = PROTOCOL_VERSION_ID
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(self, version, min_version, max_version, spec_version_hash, library_version_hash):
        M.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field, self._instance_offset = self.instance_field, self.instance_offset
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash, self.library_version_hash = spec_version_hash, library_version_hash

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(
            self.version, self.min_version, self.max_version, *self.spec_version_hash, *self.library_version_hash),
            force_mavlink1=force_mavlink1)


for _cls in (MAVLink_protocol_version_message, D.MAVLink_available_modes_message, D.MAVLink_current_mode_message,
             D.MAVLink_available_modes_monitor_message):
    M.mavlink_map.setdefault(_cls.id, _cls)  # decoded by every parser of the process (pymavlink reads this map)

# The first 8 bytes of a hash of the library's version (PX4: of its mavlink library's git hash).
LIBRARY_HASH = list(zlib.crc32(pymavlink.__version__.encode()).to_bytes(4, "little") * 2)


def protocol_version():
    return MAVLink_protocol_version_message(200, 100, 200, [0] * 8, LIBRARY_HASH)


# Our modes in PX4's nav_state order (vehicle_status: ALTCTL 1, POSCTL 2, AUTO_MISSION 3, AUTO_LOITER 4, AUTO_RTL 5,
# OFFBOARD 14, STAB 15, AUTO_TAKEOFF 17, AUTO_LAND 18, AUTO_FOLLOW_TARGET 19, ORBIT 21): AVAILABLE_MODES' index 1..N.
MODES_IN_ORDER = (Mode.ALTCTL, Mode.POSCTL, Mode.AUTO_MISSION, Mode.AUTO_LOITER, Mode.AUTO_RTL, Mode.OFFBOARD,
                  Mode.STABILIZED, Mode.AUTO_TAKEOFF, Mode.AUTO_LAND, Mode.AUTO_FOLLOW_TARGET, Mode.ORBIT)
STANDARD_MODES = {Mode.POSCTL: D.MAV_STANDARD_MODE_POSITION_HOLD, Mode.ALTCTL: D.MAV_STANDARD_MODE_ALTITUDE_HOLD,
                  Mode.ORBIT: D.MAV_STANDARD_MODE_ORBIT, Mode.AUTO_RTL: D.MAV_STANDARD_MODE_SAFE_RECOVERY,
                  Mode.AUTO_MISSION: D.MAV_STANDARD_MODE_MISSION, Mode.AUTO_LAND: D.MAV_STANDARD_MODE_LAND,
                  Mode.AUTO_TAKEOFF: D.MAV_STANDARD_MODE_TAKEOFF}
NAMES = {Mode.AUTO_LOITER: "Hold", Mode.OFFBOARD: "Offboard", Mode.STABILIZED: "Stabilized",
         Mode.AUTO_FOLLOW_TARGET: "Follow Target"}  # PX4's nav_state_names, sent for the non-standard modes only


def available_modes(index: int) -> list:
    """AVAILABLE_MODES for REQUEST_MESSAGE's param2: 0 every mode, 1..N one; [] for an index past N."""
    n = len(MODES_IN_ORDER)
    picks = range(1, n + 1) if index == 0 else [index] if 1 <= index <= n else []
    out = []
    for i in picks:
        mode = MODES_IN_ORDER[i - 1]
        standard = STANDARD_MODES.get(mode, D.MAV_STANDARD_MODE_NON_STANDARD)
        name = b"" if standard else NAMES[mode].encode()
        out.append(D.MAVLink_available_modes_message(n, i, standard, custom_mode(mode), 0, name))
    return out


def current_mode(mode: Mode):
    return D.MAVLink_current_mode_message(STANDARD_MODES.get(mode, D.MAV_STANDARD_MODE_NON_STANDARD),
                                          custom_mode(mode), custom_mode(mode))
