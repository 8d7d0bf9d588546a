"""Component metadata, as PX4 publishes it (MAVLink's component information protocol): COMPONENT_METADATA (and the
older COMPONENT_INFORMATION) on REQUEST_MESSAGE point at a general metadata file, which lists the parameter
metadata file; both are served over MAVLink FTP (flightcore.io.mavlink.ftp), xz-compressed, at PX4's paths.

PX4's sources followed: src/modules/mavlink/streams/COMPONENT_METADATA.hpp and COMPONENT_INFORMATION.hpp (the
URI `mftp://etc/extras/component_general.json.xz` and its CRC; sent only when asked for), and
src/lib/component_information/ (generate_component_general.py: `{"version": 1, "metadataTypes": [{"type",
"uri", "fileCrc"}]}`, each `fileCrc` over the file as served, the .xz; the general file's CRC over its
uncompressed JSON; MAVLink's CRC-32: zlib's without its initial and final inversion).

The parameter file follows MAVLink's parameter.schema.json (the keys QGroundControl reads: name, type, default,
min, max, units, shortDesc, longDesc, group, decimalPlaces), made from the declarations
(flightcore.params.store.ParamDef): it never changes while the vehicle runs, so both files are built once, on
the first request.

pymavlink's dialects no longer define messages 395 and 397, so they are packed here (`_Message`); their CRC
extras (182, 0) are those of MAVLink's C headers.
"""

from __future__ import annotations

import json
import lzma
import struct
import zlib

from pymavlink.dialects.v20 import common as M

from flightcore.params.store import ParamStore, ParamType

COMPONENT_INFORMATION_ID, COMPONENT_METADATA_ID = 395, 397
COMP_METADATA_TYPE_GENERAL, COMP_METADATA_TYPE_PARAMETER = 0, 1
GENERAL_PATH = ("etc", "extras", "component_general.json.xz")
PARAMETERS_PATH = ("etc", "extras", "parameters.json.xz")
GENERAL_URI = "mftp://" + "/".join(GENERAL_PATH)
PARAMETERS_URI = "mftp://" + "/".join(PARAMETERS_PATH)
# QGroundControl's parameter groups by name prefix (PX4's @group names where PX4 has the prefix).
GROUPS = {
    "MPC": "Multicopter Position Control", "MC": "Multicopter Attitude Control", "MIS": "Mission",
    "NAV": "Mission", "RTL": "Return Mode", "COM": "Commander", "GF": "Geofence", "BAT": "Battery Calibration",
    "MAV": "MAVLink", "SYS": "System", "CAL": "Sensor Calibration", "RC": "Radio Calibration",
    "SIM": "Simulator", "FLW": "Follow target", "SENS": "Sensors", "LNDMC": "Land Detector",
    "FS": "flightstack Controller",
    "NTS": "flightstack NTSMC", "FOS": "flightstack First-Order SMC", "SOS": "flightstack Super-Twisting SMC",
    "HGA": "flightstack High-Gain Adaptive", "POS": "flightstack Position Loop",
}


# xz as PX4's generator writes it (LZMA2), but at preset 0 with a 64 KiB dictionary: PX4's preset 9 costs ≈ 200 ms
# on the loop thread (15 ms even with the small dictionary) for a file of 4 kB, preset 0 ≈ 0.7 ms and 15 % more bytes.
XZ_FILTERS = [{"id": lzma.FILTER_LZMA2, "preset": 0, "dict_size": 1 << 16}]


def xz(data: bytes) -> bytes:
    return lzma.compress(data, format=lzma.FORMAT_XZ, filters=XZ_FILTERS)


def mavlink_crc32(data: bytes, crc: int = 0) -> int:
    """MAVLink's (and PX4's crc32part) CRC-32: the reflected 0xEDB88320 polynomial from `crc`, no inversion."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def group_of(name: str) -> str:
    prefix = name.split("_", 1)[0]
    return GROUPS.get(prefix, prefix)


def _number(x: float, is_int: bool):
    if is_int:
        return int(x)
    return float(x)


def parameter_entry(d) -> dict:
    """One parameter as the schema has it; an infinite bound is left out (the type's own limit, by the schema)."""
    is_int = d.type is ParamType.INT32
    entry = {"name": d.name, "type": "Int32" if is_int else "Float", "default": _number(d.default, is_int),
             "shortDesc": d.description, "longDesc": d.description, "group": group_of(d.name)}
    if d.unit:
        entry["units"] = d.unit
    for key, bound in (("min", d.min), ("max", d.max)):
        if abs(bound) != float("inf"):
            entry[key] = _number(bound, is_int)
    if is_int:
        entry["decimalPlaces"] = 0
    return entry


class Metadata:
    def __init__(self, store: ParamStore):
        self.store = store
        self._files: dict[tuple, bytes] | None = None
        self._general_crc = 0

    def _build(self) -> dict[tuple, bytes]:
        if self._files is None:
            params = {"version": 1, "parameters": [parameter_entry(d) for d in self.store.defs]}
            params_xz = xz(json.dumps(params).encode())
            general = {"version": 1, "metadataTypes": [
                {"type": COMP_METADATA_TYPE_PARAMETER, "uri": PARAMETERS_URI, "fileCrc": mavlink_crc32(params_xz)}]}
            general_json = json.dumps(general).encode()
            self._general_crc = mavlink_crc32(general_json)
            self._files = {GENERAL_PATH: xz(general_json), PARAMETERS_PATH: params_xz}
        return self._files

    def files(self) -> dict[tuple, object]:
        """The virtual files FTP serves: {path parts: a callable returning the bytes}."""
        return {path: (lambda p=path: self._build()[p]) for path in (GENERAL_PATH, PARAMETERS_PATH)}

    def general_crc(self) -> int:
        self._build()
        return self._general_crc

    def message(self, name: str, boot_ms: int):
        """COMPONENT_METADATA or COMPONENT_INFORMATION (the general file only, as PX4 fills it)."""
        crc = self.general_crc()
        uri = GENERAL_URI.encode()
        if name == "COMPONENT_METADATA":
            return _Message(COMPONENT_METADATA_ID, name, 182, struct.pack("<II100s", boot_ms, crc, uri))
        return _Message(COMPONENT_INFORMATION_ID, name, 0,
                        struct.pack("<III100s100s", boot_ms, crc, 0, uri, b""))


class _Message(M.MAVLink_message):
    """A message pymavlink's dialect lacks, packed from its payload (a link packs, numbers and signs it)."""

    def __init__(self, msg_id: int, name: str, crc_extra: int, payload: bytes):
        M.MAVLink_message.__init__(self, msg_id, name)
        self._fieldnames = []
        self._instance_field, self._instance_offset = None, -1
        self._crc_extra, self._payload_bytes = crc_extra, payload

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self._crc_extra, self._payload_bytes, force_mavlink1=force_mavlink1)


def decode(msg_id: int, payload: bytes) -> dict:
    """A received COMPONENT_METADATA / COMPONENT_INFORMATION payload (MAVLink 2 trims trailing zeros) as a dict."""
    if msg_id == COMPONENT_METADATA_ID:
        t, crc, uri = struct.unpack("<II100s", payload.ljust(108, b"\0"))
        return {"time_boot_ms": t, "file_crc": crc, "uri": uri.rstrip(b"\0").decode()}
    t, crc, pcrc, uri, puri = struct.unpack("<III100s100s", payload.ljust(212, b"\0"))
    return {"time_boot_ms": t, "general_metadata_file_crc": crc, "general_metadata_uri": uri.rstrip(b"\0").decode(),
            "peripherals_metadata_file_crc": pcrc, "peripherals_metadata_uri": puri.rstrip(b"\0").decode()}
