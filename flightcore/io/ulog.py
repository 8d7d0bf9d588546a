"""The vehicle's ULog: one `.ulg` per flight, in PX4's file format, with PX4's topic names and fields.

PX4 (SDLOG_MODE 0, its default) starts a log at arming and ends it at disarming; so does this writer. The files
go where PX4 SITL puts them when it knows the date: `<log dir>/YYYY-MM-DD/HH_MM_SS.ulg` (UTC; PX4's
src/modules/logger/logger.cpp, `get_log_file_name`), beside the run's .tlog and .corelog — the log download
(io/mavlink/logs.py) lists exactly these.

Format (docs.px4.io "ULog File Format", read by pyulog): the 16-byte header ("ULog" 01 12 35, version 1, the
start time in µs), a flag bits message ('B'), info ('I': sys_name, ver_sw, …), the formats ('F'), every parameter
('P'), then data: 'A' (subscribe) once per topic, 'D' records, 'L' for every STATUSTEXT the vehicle sends, 'P'
again for a parameter changed in flight. Timestamps are the simulator's clock (µs since its start), as PX4's are
its boot clock. Topics (PX4's msg/*.msg, the fields this vehicle can fill, in PX4's order and with PX4's types;
NED/FRD as PX4 has them): docs/mavlink.md, "Logs".

Cost on the tick (as flightcore.io.flightlog): messages are packed into a preallocated bytearray with
`struct.pack_into` and the buffer is written with one os.write when it is nearly full (CHUNK_BYTES, ≈ 0.7 s of
flight), so a crash loses at most that; the tick pays only the packing. While disarmed `record` returns at once.
"""

from __future__ import annotations

import math
import os
import struct
import sys
import time
from math import remainder
from math import tau as TAU
from pathlib import Path

from flightmath.frames import euler_nwu_to_ned, euler_to_quat, wrap_pi
from flightproto.modes import Mode

SUFFIX = ".ulg"
HEADER = b"ULog\x01\x12\x35"
VERSION = 1
CHUNK_BYTES = 64 * 1024
MAX_MSG = 1024  # no single message is longer: flush before the buffer has less than this left
# PX4's default logging profile (src/modules/logger/logged_topics.cpp, its intervals in ms), here in ticks of 1 ms:
# vehicle_angular_velocity 20, vehicle_attitude and vehicle_attitude_setpoint 50, vehicle_local_position and
# actuator_motors 100, battery_status and manual_control_setpoint 200; vehicle_status ("2 Hz or on change") and
# failsafe_flags at 500 and at a change of mode. The controller's own at every tick.
RATES_GCD_TICKS = 10
ANGULAR_VELOCITY_TICKS, ATTITUDE_TICKS, POSITION_TICKS, BATTERY_TICKS, STATUS_TICKS = 20, 50, 100, 200, 500

# PX4's vehicle_status.nav_state (msg/VehicleStatus.msg) for each mode.
NAV_STATE = {Mode.POSCTL: 2, Mode.AUTO_TAKEOFF: 17, Mode.AUTO_LOITER: 4, Mode.AUTO_MISSION: 3, Mode.AUTO_RTL: 5,
             Mode.AUTO_LAND: 18, Mode.OFFBOARD: 14, Mode.ORBIT: 21, Mode.ALTCTL: 1, Mode.STABILIZED: 15,
             Mode.AUTO_FOLLOW_TARGET: 19}
_TYPES = {"uint64_t": "Q", "int64_t": "q", "uint32_t": "I", "int32_t": "i", "uint16_t": "H", "int16_t": "h",
          "uint8_t": "B", "int8_t": "b", "bool": "?", "float": "f", "double": "d", "char": "c"}
NAN = math.nan


class Topic:
    """One logged topic: its 'F' format and the Struct of its whole 'D' message (header, msg_id, fields)."""

    def __init__(self, name: str, msg_id: int, fields: tuple[str, ...]):
        self.name, self.msg_id, self.fields = name, msg_id, fields
        code = "<HBH"
        for f in fields:
            ftype, _ = f.split(" ")
            base, _, n = ftype.partition("[")
            code += (n.rstrip("]") if n else "") + _TYPES[base]
        self.struct = struct.Struct(code)
        self.size = self.struct.size - 3  # msg_size: what follows the 3-byte message header

    def format_message(self) -> bytes:
        return _msg(b"F", f"{self.name}:{';'.join(self.fields)};".encode())


# PX4's msg definitions: msg/VehicleLocalPosition.msg, VehicleAttitude.msg, VehicleAngularVelocity.msg,
# VehicleAttitudeSetpoint.msg, ActuatorMotors.msg, BatteryStatus.msg, VehicleStatus.msg, ManualControlSetpoint.msg,
# FailsafeFlags.msg — a subset of each, 'timestamp' first.
LOCAL_POSITION = Topic("vehicle_local_position", 0, (
    "uint64_t timestamp", "uint64_t timestamp_sample", "bool xy_valid", "bool z_valid", "bool v_xy_valid",
    "bool v_z_valid", "float x", "float y", "float z", "float vx", "float vy", "float vz", "float heading",
    "bool xy_global", "bool z_global", "double ref_lat", "double ref_lon", "float ref_alt"))
ATTITUDE = Topic("vehicle_attitude", 1, ("uint64_t timestamp", "uint64_t timestamp_sample", "float[4] q"))
ANGULAR_VELOCITY = Topic("vehicle_angular_velocity", 2,
                         ("uint64_t timestamp", "uint64_t timestamp_sample", "float[3] xyz"))
ATTITUDE_SETPOINT = Topic("vehicle_attitude_setpoint", 3, (
    "uint64_t timestamp", "float roll_body", "float pitch_body", "float yaw_body", "float[4] q_d",
    "float[3] thrust_body"))
ACTUATOR_MOTORS = Topic("actuator_motors", 4, (
    "uint64_t timestamp", "uint64_t timestamp_sample", "uint16_t reversible_flags", "float[12] control"))
BATTERY = Topic("battery_status", 5, (
    "uint64_t timestamp", "bool connected", "float voltage_v", "float current_a", "float discharged_mah",
    "float remaining", "uint8_t cell_count", "uint16_t capacity", "uint8_t id", "uint8_t warning"))
VEHICLE_STATUS = Topic("vehicle_status", 6, (
    "uint64_t timestamp", "uint64_t armed_time", "uint8_t arming_state", "uint8_t nav_state", "bool failsafe",
    "bool gcs_connection_lost", "uint8_t vehicle_type", "uint8_t system_type", "uint8_t system_id",
    "uint8_t component_id"))
MANUAL_CONTROL = Topic("manual_control_setpoint", 7, (
    "uint64_t timestamp", "uint64_t timestamp_sample", "bool valid", "uint8_t data_source", "float roll",
    "float pitch", "float yaw", "float throttle"))
FAILSAFE_FLAGS = Topic("failsafe_flags", 8, (
    "uint64_t timestamp", "bool offboard_control_signal_lost", "bool manual_control_signal_lost",
    "bool gcs_connection_lost", "uint8_t battery_warning", "bool geofence_breached"))
# The controller's own (no PX4 counterpart), at every tick. NWU world, FLU body, as the controller works.
CONTROLLER = Topic("flightstack_controller", 9, (
    "uint64_t timestamp", "float sigma_z", "float sigma_phi", "float sigma_theta", "float sigma_psi",
    "float thrust_n", "float tau_x_nm", "float tau_y_nm", "float tau_z_nm", "float err_x_m", "float err_y_m",
    "float err_z_m", "float err_yaw_rad", "float ref_x_m", "float ref_y_m", "float ref_z_m", "float ref_yaw_rad",
    "uint8_t saturated", "uint8_t nonfinite"))
TOPICS = (LOCAL_POSITION, ATTITUDE, ANGULAR_VELOCITY, ATTITUDE_SETPOINT, ACTUATOR_MOTORS, BATTERY, VEHICLE_STATUS,
          MANUAL_CONTROL, FAILSAFE_FLAGS, CONTROLLER)
_NAN4 = (NAN, NAN, NAN, NAN)
_NAN8 = (NAN,) * 8
_FLOAT32_MAX = 3.4028234663852886e38


def _msg(kind: bytes, body: bytes) -> bytes:
    return struct.pack("<HB", len(body), kind[0]) + body


def _keyed(kind: bytes, key: str, value: bytes, flag: bytes = b"") -> bytes:
    k = key.encode()
    return _msg(kind, flag + bytes([len(k)]) + k + value)


def info_message(key: str, value) -> bytes:
    """'I': a string as char[n], an int as int32_t."""
    if isinstance(value, str):
        v = value.encode()
        return _keyed(b"I", f"char[{len(v)}] {key}", v)
    return _keyed(b"I", f"int32_t {key}", struct.pack("<i", int(value)))


def param_message(name: str, value: float, is_int: bool) -> bytes:
    if is_int:
        return _keyed(b"P", f"int32_t {name}", struct.pack("<i", int(value)))
    return _keyed(b"P", f"float {name}", struct.pack("<f", float(value)))


def _f32(v: float) -> float:
    return v if -_FLOAT32_MAX <= v <= _FLOAT32_MAX or v != v else math.copysign(math.inf, v)


def _version() -> str:
    """The installed flightstack's version (PX4 puts its git hash in ver_sw)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("flightstack")
    except PackageNotFoundError:
        return "unknown"


def new_ulog_path(log_dir: Path, when: float | None = None) -> Path:
    """PX4's dated name: <log_dir>/YYYY-MM-DD/HH_MM_SS.ulg (UTC), a suffix _n if that second is taken."""
    t = time.gmtime(when)
    day = Path(log_dir) / time.strftime("%Y-%m-%d", t)
    day.mkdir(parents=True, exist_ok=True)
    stem = time.strftime("%H_%M_%S", t)
    path, n = day / f"{stem}{SUFFIX}", 1
    while path.exists():
        path, n = day / f"{stem}_{n}{SUFFIX}", n + 1
    return path


class ULogFile:
    """One .ulg being written: the definitions at open, then `pack(topic, t_us, *values)` and `text`."""

    def __init__(self, path: Path, t_us: int, info: dict, params: list[tuple[str, float, bool]],
                 chunk_bytes: int = CHUNK_BYTES):
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        self._buf = bytearray(chunk_bytes)
        self._limit = chunk_bytes - MAX_MSG
        self._off = 0
        self.error: str | None = None
        head = bytearray(HEADER + bytes([VERSION]) + struct.pack("<Q", max(t_us, 0)))
        head += _msg(b"B", bytes(16) + bytes(24))  # no compat / incompat flags, nothing appended
        for key, value in info.items():
            head += info_message(key, value)
        for topic in TOPICS:
            head += topic.format_message()
        for name, value, is_int in params:
            head += param_message(name, value, is_int)
        for topic in TOPICS:  # 'A' ends the definitions: every topic subscribed, multi_id 0
            head += _msg(b"A", struct.pack("<BH", 0, topic.msg_id) + topic.name.encode())
        self._write(bytes(head))

    def pack(self, topic: Topic, *values) -> None:
        try:
            topic.struct.pack_into(self._buf, self._off, topic.size, 68, topic.msg_id, *values)
        except (struct.error, OverflowError):  # a finite value beyond float32 (a diverging controller): ±inf
            values = [_f32(v) if isinstance(v, float) else v for v in values]
            topic.struct.pack_into(self._buf, self._off, topic.size, 68, topic.msg_id, *values)
        self._off += topic.struct.size
        if self._off > self._limit:
            self.flush()

    def raw(self, data: bytes) -> None:
        if self._off + len(data) > len(self._buf):
            self.flush()
        if len(data) > len(self._buf):
            return
        self._buf[self._off:self._off + len(data)] = data
        self._off += len(data)

    def text(self, t_us: int, text: str, severity: int) -> None:
        """'L': a logged message, its level the kernel's ASCII '0'…'7' (MAV_SEVERITY has the same order)."""
        body = text.encode()[:MAX_MSG - 16]
        self.raw(_msg(b"L", struct.pack("<BQ", 48 + min(max(int(severity), 0), 7), max(t_us, 0)) + body))

    def param(self, name: str, value: float, is_int: bool) -> None:
        self.raw(param_message(name, value, is_int))

    def _write(self, data) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view):]

    def flush(self) -> None:
        if self._off and self.error is None:
            try:
                self._write(memoryview(self._buf)[:self._off])
            except OSError as e:
                self.error = str(e)
                print(f"core: ULog {self.path}: {e}; logging stopped", file=sys.stderr, flush=True)
        self._off = 0

    def close(self) -> None:
        self.flush()
        os.close(self._fd)


class FlightULog:
    """PX4's logger with SDLOG_MODE 0: a .ulg from each arming to the disarming. `record(rec)` after every tick
    (flightcore.io.loop), `text(...)` for every STATUSTEXT (the MAVLink face), `close()` at the stop."""

    def __init__(self, log_dir: Path, commander, params=None, sysid: int = 1, origin=None, info: dict | None = None,
                 max_thrust_n: float = 1.0, reversible: bool = False, err=None):
        self.log_dir, self.commander, self.params, self.sysid = Path(log_dir), commander, params, sysid
        self.origin = origin
        self.info = {"sys_name": "flightstack", "ver_hw": "SITL", "ver_sw": _version(), "sys_os_name": "Linux",
                     "sys_mcu": "python", "sys_uuid": f"flightstack-sysid-{sysid}", **(info or {})}
        self.max_thrust_n = max_thrust_n
        self.reversible = 0xF if reversible else 0
        self.file: ULogFile | None = None
        self.files: list[Path] = []  # written this run, oldest first
        self._err = err or sys.stderr
        self._n = 0
        self._armed_us = 0
        self._param_version = -1
        self._params_logged: dict[str, float] = {}
        self._last_mode = None

    # --- the loop's side ---------------------------------------------------------------------------------

    def record(self, rec) -> None:
        f = self.file
        if f is None:
            if not rec.armed:
                return
            f = self._open(rec.t_us)
            if f is None:
                return
        elif not rec.armed:  # the last of every topic, then the file ends
            self._slow(f, rec, 0)
            self.close()
            return
        t = rec.t_us
        r = rec.reference
        m, w, sg = rec.measured, rec.wrench, rec.sigma or _NAN4
        if r is not None:
            ref = (r.x_m, r.y_m, r.z_m, r.yaw_rad)
            err = (m.x_m - r.x_m, m.y_m - r.y_m, m.z_m - r.z_m, remainder(m.yaw_rad - r.yaw_rad, TAU))
        else:
            ref = err = _NAN4
        f.pack(CONTROLLER, t, *sg, *w, *err, *ref, rec.saturated, rec.nonfinite)
        n = self._n = self._n + 1
        if n % RATES_GCD_TICKS == 0:
            self._slow(f, rec, n)
        if rec.mode is not self._last_mode:
            self._status(f, rec)

    def text(self, t_us: int, text: str, severity: int) -> None:
        if self.file is not None:
            self.file.text(t_us, text, severity)

    def close(self) -> None:
        """End the flight's file (at disarming, or at the stop)."""
        if self.file is not None:
            self.file.close()
            self.file = None

    # --- the topics -----------------------------------------------------------------------------------------

    def _open(self, t_us: int) -> ULogFile | None:
        try:
            path = new_ulog_path(self.log_dir)
            f = self.file = ULogFile(path, t_us, self.info, self._param_list())
        except OSError as e:
            print(f"core: cannot write the ULog in {self.log_dir}: {e}", file=self._err, flush=True)
            return None
        self.files.append(path)
        self._n, self._armed_us, self._last_mode = 0, t_us, None
        return f

    def _param_list(self) -> list[tuple[str, float, bool]]:
        if self.params is None:
            return []
        self._param_version, values = self.params.snapshot()
        self._params_logged = dict(values)
        by_name = self.params.by_name
        return [(n, v, by_name[n].type == 6) for n, v in values.items()]

    def _slow(self, f: ULogFile, rec, n: int) -> None:
        """PX4's topics due at the n-th tick of the flight (n = 0: every one)."""
        t, m = rec.t_us, rec.measured
        if n % ANGULAR_VELOCITY_TICKS == 0:
            f.pack(ANGULAR_VELOCITY, t, t, m.p_radps, -m.q_radps, -m.r_radps)
        if n % ATTITUDE_TICKS == 0:
            roll, pitch, yaw = euler_nwu_to_ned(m.roll_rad, m.pitch_rad, m.yaw_rad)
            f.pack(ATTITUDE, t, t, *euler_to_quat(roll, pitch, yaw))
            sp = rec.attitude_sp
            if sp is not None:
                sr, spp, sy = euler_nwu_to_ned(*sp)
                share = rec.wrench.thrust_n / self.max_thrust_n
                f.pack(ATTITUDE_SETPOINT, t, sr, spp, sy, *euler_to_quat(sr, spp, sy), 0.0, 0.0, -share)
        if n % POSITION_TICKS == 0:
            f.pack(LOCAL_POSITION, t, t, True, True, True, True, m.x_m, -m.y_m, -m.z_m, m.vx_nwu_mps,
                   -m.vy_nwu_mps, -m.vz_nwu_mps, wrap_pi(-m.yaw_rad), self.origin is not None,
                   self.origin is not None, *(self._origin()))
            f.pack(ACTUATOR_MOTORS, t, t, self.reversible, *rec.commands, *_NAN8)
        if n % BATTERY_TICKS == 0:
            self._battery(f, rec)
        if n % STATUS_TICKS == 0:
            self._status(f, rec)

    def _origin(self) -> tuple:
        o = self.origin
        if o is None:
            return (NAN, NAN, NAN)
        return (o.lat_deg, o.lon_deg, o.alt_m)

    def _battery(self, f: ULogFile, rec) -> None:
        t, c = rec.t_us, self.commander
        fs, b = c.failsafes, c.battery
        warning = 2 if "battery critical" in fs else 1 if "battery low" in fs else 0
        f.pack(BATTERY, t, True, b.voltage_v, b.current_a, (1.0 - b.remaining) * b.capacity_mah, b.remaining,
               b.cells, int(b.capacity_mah), 1, warning)
        s = c.sticks
        if s is not None:  # PX4 publishes it only while there is manual input
            f.pack(MANUAL_CONTROL, t, t, True, 2, s.roll, s.pitch, s.yaw, s.throttle)

    def _status(self, f: ULogFile, rec) -> None:
        t, c = rec.t_us, self.commander
        self._last_mode = rec.mode
        fs = c.failsafes
        warning = 2 if "battery critical" in fs else 1 if "battery low" in fs else 0
        f.pack(VEHICLE_STATUS, t, self._armed_us if rec.armed else 0, 2 if rec.armed else 1,
               NAV_STATE.get(rec.mode, 4), bool(fs), "data link lost" in fs, 1, 2, self.sysid, 1)
        f.pack(FAILSAFE_FLAGS, t, "offboard lost" in fs, "manual control lost" in fs, "data link lost" in fs,
               warning, "geofence" in fs)
        p = self.params
        if p is not None and p.version != self._param_version:  # a parameter set in flight: 'P' again, as PX4
            self._param_version, values = p.snapshot()
            for name, value in values.items():
                if self._params_logged.get(name) != value:
                    f.param(name, value, p.by_name[name].type == 6)
            self._params_logged = dict(values)


def _bench(n: int = 200_000, repeats: int = 7) -> None:
    """µs a tick that `record` costs after a real FlightCore tick (NTSMC, armed, taking off; PX4's topics at
    their rates and the chunk writes included), against the tick itself; best of `repeats` (the machine is shared)."""
    import tempfile

    from flightcore.control.controllers.presets import GAIN_SETS
    from flightcore.nav.commander import Arm, Commander, Takeoff
    from flightcore.params.store import ParamStore
    from flightcore.tick import FlightCore
    from flightmath.airframe import Airframe
    from flightmath.geo import DEFAULT_HOME
    from flightmath.state import MeasuredState

    m = MeasuredState(0.01, -0.02, 0.5, 0.0, 0.0, 0.1, 0.01, -0.01, 0.0, 0.0, 0.0, 0.0)

    def core():
        return FlightCore("ntsmc", GAIN_SETS["realistic"], Airframe(),
                          Commander(start_requests=(Arm(), Takeoff(2.0))), thrust_reversible=False)

    def records() -> float:
        c = core()
        with tempfile.TemporaryDirectory() as d:
            log = FlightULog(Path(d), c.commander, ParamStore(None), 1, DEFAULT_HOME)
            tick = c.tick(1000, m)
            rec = log.record
            t0 = time.perf_counter()
            for _ in range(n):
                rec(tick)
            dt = (time.perf_counter() - t0) / n * 1e6
            log.close()
            return dt

    def ticks() -> float:
        c = core()
        t0 = time.perf_counter()
        for i in range(n // 10):
            c.tick(1000 * (i + 1), m)
        return (time.perf_counter() - t0) / (n // 10) * 1e6

    rec = min(records() for _ in range(repeats))
    tick = min(ticks() for _ in range(repeats))
    print(f"ULog record {rec:.2f} µs a tick (every topic, chunk writes included) against the tick's own "
          f"{tick:.1f} µs (+{100 * rec / tick:.1f} %); {n} calls, best of {repeats}")


if __name__ == "__main__":
    _bench()
