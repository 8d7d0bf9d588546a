"""The simulator link's wire format, written once for both ends (PX4's simulator MAVLink API, made exact).

Each 1 ms tick the simulator sends, in one TCP write: HIL_GPS (every GPS_PERIOD_TICKS), HIL_SENSOR, and
last the state as ODOMETRY, all with the tick's `time_usec`. The core answers with one
HIL_ACTUATOR_CONTROLS carrying the same `time_usec`; only then does the simulator integrate.

The state travels as ODOMETRY, not HIL_STATE_QUATERNION: ODOMETRY carries position, velocity and body
rates as float32 (velocity resolution ≈ 1e-7 relative), while HIL_STATE_QUATERNION quantises velocity
to whole cm/s and position to 1e-7° (≈ 1 cm). NTSMC's sig(ė)^(1/3) turns a 1 cm/s step into metres per
second squared of command jitter (docs/control.md), so the quantised message would inject noise the
controller amplifies. ODOMETRY: frame LOCAL_NED for pose and twist, body rates FRD.

Motor commands: controls[0:4] = Ω_i/Ω_max for rotors 1–4 (eq 5's numbering), in [0, 1] for a real
vehicle; flightmath.rotors holds the convention (signed commands in the `paper` config).

Settings (link version 2), core → simulator: the world's live settings (wind, the paper's disturbance profiles;
the table is flightproto/sim_settings.py) travel as MAVLink's own parameter protocol, addressed to the simulator's
component (system 1 + I, component SIM_COMPONENT): one PARAM_SET per setting (REAL32, the number itself, integers
too), which the simulator answers with the PARAM_VALUE now in force. Nothing else on the link changes: no field of
the per-tick messages is touched, and nothing is sent while no setting changes (the lockstep's speed is measured).
- At every connect the core first sends PARAM_SET SIMLINK_VERSION = its link version, then every setting: a
  restarted simulator gets the core's current wind, a restarted core finds the world set as its parameters say.
- The simulator answers the handshake with PARAM_VALUE SIMLINK_VERSION = its own version. Equal versions: the
  settings that follow are applied (each answered). Different: the simulator applies none of them (said once,
  counted), and the core, seeing another version, sends no more (said once). No answer at all is a simulator of
  link version 1 (older than settings): it counts the PARAM_SETs as other messages and ignores them; the core
  says so when a setting is changed.
- A setting is read by the simulator between ticks, while it waits for the answer to the tick it sent, and applied
  in the stream's order: before the step of an answer it precedes, after the step of one it follows. The core sends
  a setting after answering the tick in which it was set (a PARAM_SET is handled between ticks), so a setting set
  in tick k is in force from step k + 1, however the bytes were cut. A value outside the table's range, not finite,
  or of an unknown name is refused: the PARAM_VALUE answers the value still in force.
- The core refuses such values before anything is sent (its parameter store's usual refusal, PARAM_VALUE and
  STATUSTEXT to the client that asked), so they reach the wire only from a broken or hostile peer.
Why PARAM_SET: it is the standard message whose meaning is exactly "set this named value on that component",
with a standard answer (PARAM_VALUE) that both confirms the value in force and lets a version be handshaken
without a message of our own; COMMAND_LONG has no standard command for wind, and PARAM_EXT_SET (string values)
would add text parsing for numbers.
"""

from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import common as mavlink

from flightmath.frames import flu_to_frd, measured_from_ned, measured_to_ned, nwu_to_ned
from flightmath.state import MeasuredState
from flightproto.sim_settings import BY_NAME as SETTINGS_BY_NAME
from flightproto.sim_settings import SETTINGS, SIMLINK_VERSION, VERSION_NAME

GPS_PERIOD_TICKS = 100  # 10 Hz, a GPS receiver's rate
MOTORS = 4
LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0: lockstep, as PX4 sets it
_NAN21 = [float("nan")] * 21
_LOCAL_NED, _NAIVE = mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_ESTIMATOR_TYPE_NAIVE
_ZERO12 = [0.0] * 12


def _pack(mav, msg) -> bytes:
    """Pack with the codec's sequence number and advance it (pack() alone leaves every frame at seq 0,
    and a receiver could then not count lost frames)."""
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def new_mavlink(system_id: int, component_id: int) -> mavlink.MAVLink:
    """A MAVLink 2 codec with no file behind it: we pack and parse bytes ourselves."""
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True  # garbage yields MAVLink_bad_data instead of an exception
    return mav


def encode_state(mav, t_us: int, m: MeasuredState) -> bytes:
    """ODOMETRY from a measured state (NWU/FLU; flightmath.frames turns it into NED/FRD)."""
    (x, y, z), (vx, vy, vz), q, (p, q_frd, r) = measured_to_ned(m)
    return _pack(mav, mav.odometry_encode(
        t_us, _LOCAL_NED, _LOCAL_NED, x, y, z, q, vx, vy, vz, p, q_frd, r, _NAN21, _NAN21, 0, _NAIVE, 100))


_ODOMETRY = mavlink.MAVLink_odometry_message
_ODOMETRY_SIZE = _ODOMETRY.unpacker.size
_ODOMETRY_HEAD = struct.Struct("<Q13f").unpack_from  # the leading fields the state needs, nothing after
assert _ODOMETRY.unpacker.format.startswith("<Qfff4fffffff")  # the same leading layout
_ODOMETRY_CRC_EXTRA = bytes([_ODOMETRY.crc_extra])


class BadFrame(ValueError):
    pass


def decode_state_frame(frame: bytes) -> tuple[int, tuple]:
    """One whole MAVLink 2 ODOMETRY frame → (time_usec, measured state), as `decode_state` gives it.

    The 1 kHz critical path: pymavlink's decode() builds a message object with two 21-float covariance lists,
    ≈ 10 µs; this checks the same CRC (with the dialect's CRC_EXTRA) and unpacks with the dialect's own
    struct layout, ≈ 1.5 µs. Payloads trimmed of trailing zeros (MAVLink 2) are padded back. Tests hold it
    equal to pymavlink's decode.
    """
    n = frame[1]
    crc = mavlink.x25crc(frame[1:10 + n])
    crc.accumulate(_ODOMETRY_CRC_EXTRA)
    if crc.crc != frame[10 + n] | frame[11 + n] << 8:
        raise BadFrame("ODOMETRY frame fails its CRC")
    payload = frame[10:10 + n]
    if n < _ODOMETRY_SIZE:
        payload = payload + bytes(_ODOMETRY_SIZE - n)
    # Wire order (by size): time_usec, x, y, z, q[4], vx, vy, vz, rollspeed, pitchspeed, yawspeed, covariances …
    t_us, x, y, z, qw, qx, qy, qz, vx, vy, vz, p, q, r = _ODOMETRY_HEAD(payload)
    return t_us, measured_from_ned(x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r)


_ACTUATORS = mavlink.MAVLink_hil_actuator_controls_message
_ACTUATORS_ID = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
_ACTUATORS_SIZE = _ACTUATORS.unpacker.size
_ACTUATORS_UNPACK = _ACTUATORS.unpacker.unpack
_ACTUATORS_CRC_EXTRA = bytes([_ACTUATORS.crc_extra])


def single_actuators_frame(data: bytes) -> tuple[int, tuple] | None:
    """(time_usec, controls[0:4]) when `data` is exactly one valid, unsigned HIL_ACTUATOR_CONTROLS frame — the
    simulator's common case each tick (≈ 1.5 µs against pymavlink's ≈ 8 µs); None for anything else, which
    then takes pymavlink's full, resynchronising parser."""
    if len(data) < 12 or data[0] != 0xFD or data[2] & 1:
        return None
    n = data[1]
    if len(data) != 12 + n or (data[7] | data[8] << 8 | data[9] << 16) != _ACTUATORS_ID:
        return None
    crc = mavlink.x25crc(data[1:10 + n])
    crc.accumulate(_ACTUATORS_CRC_EXTRA)
    if crc.crc != data[10 + n] | data[11 + n] << 8:
        return None
    payload = data[10:10 + n]
    if n < _ACTUATORS_SIZE:
        payload = payload + bytes(_ACTUATORS_SIZE - n)
    f = _ACTUATORS_UNPACK(payload)
    return f[0], f[2:2 + MOTORS]  # wire order: time_usec, flags, controls[16], mode


def decode_state(msg) -> MeasuredState:
    """ODOMETRY (pymavlink's message) → the measured state in NWU/FLU."""
    qn = msg.q
    return measured_from_ned(msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, qn[0], qn[1], qn[2], qn[3],
                             msg.rollspeed, msg.pitchspeed, msg.yawspeed)


def encode_sensor(mav, t_us: int, accel_flu, gyro_flu, pressure_pa: float, mag_flu, altitude_m: float,
                  temperature_c: float = 20.0) -> bytes:
    """HIL_SENSOR in FRD: specific force m/s², rates rad/s, field gauss, pressure hPa."""
    return _pack(mav, mav.hil_sensor_encode(
        t_us, *flu_to_frd(accel_flu), *flu_to_frd(gyro_flu), *flu_to_frd(mag_flu), pressure_pa / 100.0, 0.0,
        altitude_m, temperature_c, 0x1FFF))


def encode_gps(mav, t_us: int, lat_deg: float, lon_deg: float, alt_m: float, vel_nwu: tuple) -> bytes:
    """HIL_GPS: a 3D fix at the given place, with the world velocity (NWU) sent as NED cm/s."""
    vn, ve, vd = nwu_to_ned(vel_nwu)
    ground = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0)) % 36000 if ground > 0.1 else 65535
    return _pack(mav, mav.hil_gps_encode(
        t_us, 3, int(round(lat_deg * 1e7)), int(round(lon_deg * 1e7)), int(round(alt_m * 1000.0)), 80, 120,
        min(int(round(ground * 100.0)), 65534), int(round(vn * 100.0)), int(round(ve * 100.0)),
        int(round(vd * 100.0)), cog, 12))


def encode_actuators(mav, t_us: int, commands: tuple, armed: bool) -> bytes:
    controls = list(commands) + _ZERO12
    mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    return _pack(mav, mav.hil_actuator_controls_encode(t_us, controls, mode, LOCKSTEP_FLAG))


# --- Settings (link version 2): core → simulator, PARAM_SET; simulator → core, PARAM_VALUE -----------------------

SIM_COMPONENT = 51  # the simulator's component id on the link (its frames go out as system 1 + I, component 51)
_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
_SETTING_INDEX = {s.name: i for i, s in enumerate(SETTINGS)}


def _param_id(name: str) -> bytes:
    return name.encode("ascii")


def encode_handshake(mav, sim_system: int, version: int = SIMLINK_VERSION) -> bytes:
    """PARAM_SET SIMLINK_VERSION = the core's link version: the first thing a core of version ≥ 2 sends."""
    return _pack(mav, mav.param_set_encode(sim_system, SIM_COMPONENT, _param_id(VERSION_NAME), float(version), _REAL32))


def encode_setting(mav, sim_system: int, name: str, value: float) -> bytes:
    """PARAM_SET of one setting (flightproto.sim_settings), the value as the number itself."""
    if name not in SETTINGS_BY_NAME:
        raise ValueError(f"unknown simulator setting {name!r}")
    return _pack(mav, mav.param_set_encode(sim_system, SIM_COMPONENT, _param_id(name), float(value), _REAL32))


def encode_setting_value(mav, name: str, value: float) -> bytes:
    """The simulator's answer: PARAM_VALUE with the value now in force (for the handshake: its link version)."""
    index = _SETTING_INDEX.get(name, 65535)  # the handshake is no setting: an index outside the table
    return _pack(mav, mav.param_value_encode(_param_id(name), float(value), _REAL32, len(SETTINGS), index))


def setting_of(msg) -> tuple[str, float]:
    """(name, value) of a PARAM_SET or PARAM_VALUE (pymavlink's message); the name as the wire has it."""
    name = msg.param_id
    if isinstance(name, bytes):
        name = name.decode("ascii", "replace")
    return name.rstrip("\x00"), float(msg.param_value)


def for_simulator(msg, sim_system: int) -> bool:
    """A PARAM_SET addressed to this simulator (or broadcast)."""
    return msg.target_system in (0, sim_system) and msg.target_component in (0, SIM_COMPONENT)
