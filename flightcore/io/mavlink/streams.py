"""The vehicle's telemetry streams: their rates (PX4-like defaults, SET_MESSAGE_INTERVAL, the older
REQUEST_DATA_STREAM) and the messages themselves, built from the tick's record (flightcore.tick.TickRecord) and
the commander's state; those PX4 streams that are off here until asked for are built in requested.py. Every
NWU → NED conversion comes from flightmath.frames (docs/frames.md).

Rates as PX4 serves them (src/modules/mavlink/mavlink_receiver.cpp set_message_interval, mavlink_stream.cpp
update): any interval > 0 is accepted; a stream is sent at most once per service of the face, so one faster than
the tick (1 ms of simulated time) goes out every tick; GET_MESSAGE_INTERVAL answers the interval that was set.
A stream shorter than the face's period makes the face `busy`, so the loop serves it every tick.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as M

from flightcore.io.mavlink.metadata import COMPONENT_INFORMATION_ID, COMPONENT_METADATA_ID
from flightcore.io.mavlink.requested import Requested
from flightcore.nav.failures import GPS as GPS_UNIT
from flightcore.nav.failures import OFF as FAILURE_OFF
from flightcore.nav.failures import OK as FAILURE_OK
from flightmath.frames import euler_nwu_to_ned, euler_to_quat, flu_to_frd, nwu_to_ned, quat_nwu_to_ned, wrap_pi
from flightmath.geo import Home, ned_to_geodetic
from flightproto.modes import Mode, custom_mode
from flightproto.simlink import new_mavlink

# PX4's base_mode per main mode: CUSTOM | STABILIZE | GUIDED | AUTO for auto modes, | MANUAL_INPUT for POSCTL.
_BASE_AUTO, _BASE_POSCTL = 29, 81
_BASE_ORBIT = 17  # CUSTOM | STABILIZE: PX4's HEARTBEAT.hpp from ORBIT's control mode (neither manual nor auto)
# PX4's HEARTBEAT.hpp: flag_control_manual_enabled → MANUAL_INPUT, flag_control_attitude_enabled → STABILIZE: 81 in
# each of its stick modes (POSCTL, ALTCTL, STABILIZED); AUTO.FOLLOW_TARGET is an auto mode (29).
_MANUAL_MODES = (Mode.POSCTL, Mode.ALTCTL, Mode.STABILIZED)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_GEOFENCE | M.MAV_SYS_STATUS_PREARM_CHECK)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | M.MAV_PROTOCOL_CAPABILITY_FTP)  # served (ftp.py), as PX4's send_autopilot_capabilities sets it
# Default stream rates (Hz), PX4-like for a GCS link.
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 2.0, "ATTITUDE": 20.0,
    "ATTITUDE_QUATERNION": 10.0, "LOCAL_POSITION_NED": 10.0, "GLOBAL_POSITION_INT": 10.0, "GPS_RAW_INT": 5.0,
    "VFR_HUD": 4.0, "HOME_POSITION": 0.5, "SYSTEM_TIME": 1.0, "BATTERY_STATUS": 1.0, "MISSION_CURRENT": 1.0,
    "ORBIT_EXECUTION_STATUS": 2.0,  # PX4's 2 Hz; sent only while the vehicle orbits
}
# PX4 streams this vehicle can fill, off until asked for (requested.py builds them; nothing runs while they are off).
ON_REQUEST = ("HIGHRES_IMU", "SCALED_IMU", "SCALED_PRESSURE", "ATTITUDE_TARGET", "POSITION_TARGET_LOCAL_NED",
              "POSITION_TARGET_GLOBAL_INT", "ODOMETRY", "ESTIMATOR_STATUS", "VIBRATION", "SERVO_OUTPUT_RAW",
              "ACTUATOR_OUTPUT_STATUS", "ALTITUDE", "GPS_GLOBAL_ORIGIN")
MSG_IDS = {name: getattr(M, f"MAVLINK_MSG_ID_{name}")
           for name in (*DEFAULT_RATES_HZ, *ON_REQUEST, "AUTOPILOT_VERSION")}
# Sent only when asked for (REQUEST_MESSAGE), never streamed, as PX4's; not in pymavlink's dialect (metadata.py).
ANSWER_ONLY = {"AUTOPILOT_VERSION": M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "COMPONENT_METADATA": COMPONENT_METADATA_ID,
               "COMPONENT_INFORMATION": COMPONENT_INFORMATION_ID}
MSG_IDS.update(ANSWER_ONLY)
NAMES_BY_ID = {v: k for k, v in MSG_IDS.items()}
# REQUEST_DATA_STREAM's groups (the old way MAVProxy and others ask for rates), as ArduPilot and PX4 map them.
DATA_STREAMS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "EXTENDED_SYS_STATE", "GPS_RAW_INT", "BATTERY_STATUS"),
    M.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    M.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE", "ATTITUDE_QUATERNION"),
    M.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    M.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "HOME_POSITION"),
}


def _default_us(name: str) -> int:
    """The default interval; -1 (off) for a stream that is off until asked for."""
    return int(1e6 / DEFAULT_RATES_HZ[name]) if name in DEFAULT_RATES_HZ else -1


class Streams:
    def __init__(self, sysid: int, commander, origin: Home, hover_thrust_n: float = math.inf):
        """`origin`: the geodetic point of the local frame's (0, 0, 0); `commander`: mode, home, battery,
        mission and failsafes come from it; `hover_thrust_n`: the airframe's weight m·g (ATTITUDE_TARGET's thrust
        scale).
        `sensor` (set by whoever has the simulator's link): a callable → the latest HIL_SENSOR, or None."""
        self.sysid, self.commander, self.origin = sysid, commander, origin
        self.mav = new_mavlink(sysid, 1)  # builds messages; each link packs and numbers them itself
        self.requested = Requested(self.mav, origin, lambda: commander.home, hover_thrust_n)
        self.metadata = None  # metadata.Metadata: COMPONENT_METADATA's files (the face sets it)
        self.interval_us = {name: _default_us(name) for name in DEFAULT_RATES_HZ}  # < 0: off
        self._due_us: dict[str, int] = {}
        self._active: dict[str, int] = {}  # the streams on, {name: interval µs}: all `due` looks at
        self.fastest_us = 0  # the shortest interval on (0: none)
        self._changed()

    @property
    def sensor(self):
        return self.requested.sensor

    @sensor.setter
    def sensor(self, source) -> None:
        self.requested.sensor = source

    # --- rates -----------------------------------------------------------------------------------------

    def restart(self) -> None:
        """A restarted clock: every stream is due again."""
        self._due_us.clear()

    def due(self, t_us: int) -> list[str]:
        """The streams due at t_us. Each is then due one interval after it was due (not after it went out), as
        PX4 schedules them, so a rate that is no multiple of the service period keeps its average; after a gap
        longer than an interval (or for one shorter than the service period) one interval after now."""
        out = []
        due_us = self._due_us
        for name, interval in self._active.items():
            due = due_us.get(name, 0)
            if t_us >= due:
                due_us[name] = due + interval if t_us - due < interval else t_us + interval
                out.append(name)
        return out

    def _changed(self) -> None:
        self._active = {name: us for name, us in self.interval_us.items() if us > 0}
        self.fastest_us = min(self._active.values(), default=0)

    def interval_of(self, msg_id: float) -> int:
        """GET_MESSAGE_INTERVAL's answer, as PX4 gives it (mavlink_receiver.cpp get_message_interval): the interval
        set (µs), or 0 for a stream that is off or unknown (the spec would say −1 for off: PX4 says 0)."""
        name = NAMES_BY_ID.get(int(round(msg_id))) if math.isfinite(msg_id) else None
        return max(self.interval_us.get(name, 0), 0) if name is not None else 0

    def set_interval(self, msg_id: float, interval_us: float) -> str | None:
        """SET_MESSAGE_INTERVAL: 0 the default rate, < 0 off, else every `interval_us` (at most 2³¹ µs, ≈ 36 min).
        → why not, or None. A NaN or infinite interval means nothing (PX4 reads NaN as the default and +inf as off,
        by accident of its comparisons); HEARTBEAT's 1 Hz is not the client's to change, as in PX4."""
        name = NAMES_BY_ID.get(int(round(msg_id))) if math.isfinite(msg_id) else None
        if name is None or name in ANSWER_ONLY:
            return f"message interval: message {msg_id:g} cannot be streamed"
        if name == "HEARTBEAT":
            return "message interval: HEARTBEAT's rate is fixed at 1 Hz"
        if not math.isfinite(interval_us):
            return f"message interval: {interval_us} us is not a finite number"  # ASCII: pymavlink reads it so
        self.interval_us[name] = (_default_us(name) if interval_us == 0 else -1 if interval_us < 0
                                  else max(1, int(min(interval_us, 2**31 - 1))))  # 0 < interval < 1 µs is not "off"
        # (at most int32's largest: MESSAGE_INTERVAL.interval_us is an int32, and GET_MESSAGE_INTERVAL says it)
        self._due_us.pop(name, None)  # a new rate starts now, as PX4's stream object restarts
        self._changed()
        return None

    def request_data_stream(self, stream_id: int, rate_hz: int, start: int) -> None:
        groups = list(DATA_STREAMS) if stream_id == M.MAV_DATA_STREAM_ALL else [stream_id]
        for g in groups:
            for name in DATA_STREAMS.get(g, ()):
                if not start:
                    self.interval_us[name] = -1
                elif rate_hz > 0:
                    self.interval_us[name] = int(1e6 / rate_hz)
                else:  # started at no rate: the default
                    self.interval_us[name] = _default_us(name)
        self._changed()

    # --- messages --------------------------------------------------------------------------------------

    def build(self, name: str, record):
        """Message `name` as of the tick `record` (None before the first tick), or None if it cannot be built
        yet; a value outside its field raises (struct.error) for the caller to count."""
        builder = self.requested.builders.get(name)
        if builder is not None:
            return None if record is None else builder(record)
        mav, c = self.mav, self.commander
        status = c.status
        t_us = 0 if record is None else record.t_us
        boot_ms = t_us // 1000
        if name == "HEARTBEAT":
            base = (_BASE_POSCTL if status.mode in _MANUAL_MODES else _BASE_AUTO)
            if status.mode is Mode.ORBIT:
                base = _BASE_ORBIT
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED if status.armed else 0
            state = M.MAV_STATE_ACTIVE if status.armed else M.MAV_STATE_STANDBY
            return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, custom_mode(status.mode),
                                        state, 3)
        if name in ("COMPONENT_METADATA", "COMPONENT_INFORMATION"):
            return None if self.metadata is None else self.metadata.message(name, boot_ms)
        if name == "AUTOPILOT_VERSION":
            return mav.autopilot_version_encode(CAPABILITIES, 1 << 24 | 14 << 16, 0, 0, 0, [0] * 8, [0] * 8,
                                                [0] * 8, 0, 0, self.sysid)
        if name == "ORBIT_EXECUTION_STATUS":  # PX4's streams/ORBIT_EXECUTION_STATUS.hpp: MAV_FRAME_GLOBAL, the
            o = getattr(c, "orbit", None)  # centre's lat/lon·1e7 and altitude AMSL, radius > 0 clockwise
            if status.mode is not Mode.ORBIT or o is None:
                return None
            lat, lon, alt = ned_to_geodetic(self.origin, *nwu_to_ned(o.center))
            return mav.orbit_execution_status_encode(t_us, o.signed_radius_m, M.MAV_FRAME_GLOBAL,
                                                     int(round(lat * 1e7)), int(round(lon * 1e7)), alt)
        b = c.battery
        current_ca = min(int(b.current_a * 100), 32767)  # int16 on the wire; a fast test drain exceeds it
        failures = getattr(c, "failures", None)
        percent = 0 if failures is not None and failures.battery_off else b.percent  # as the failsafes read it
        if name == "SYS_STATUS":
            health = SENSORS & ~M.MAV_SYS_STATUS_GEOFENCE if "geofence" in c.failsafes else SENSORS
            if failures is not None and failures.active:
                health &= ~_failed_sensors(failures)
            return mav.sys_status_encode(SENSORS, SENSORS, health, 0, int(b.voltage_v * 1000), current_ca,
                                         percent, 0, 0, 0, 0, 0, 0)
        if name == "BATTERY_STATUS":
            cells = [int(b.voltage_v / b.cells * 1000)] * b.cells + [65535] * (10 - b.cells)
            return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                             current_ca, -1, -1, percent)
        if name == "SYSTEM_TIME":
            return mav.system_time_encode(int(time.time() * 1e6), boot_ms)
        if name == "HOME_POSITION":  # where it last armed, as PX4 sets it; lat/lon through the local origin
            n, e, d = nwu_to_ned(c.home)
            lat, lon, alt = ned_to_geodetic(self.origin, n, e, d)
            return mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                                            n, e, d, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, t_us)
        if name == "MISSION_CURRENT":
            ex = c.mission
            in_mission = status.mode is Mode.AUTO_MISSION
            return mav.mission_current_encode(min(ex.current, max(len(ex.items) - 1, 0)), len(ex.items),
                                              ex.mission_state(in_mission), 1 if in_mission else 2)
        if record is None:
            return None
        return self._state_message(name, record, boot_ms)

    def _state_message(self, name: str, record, boot_ms: int):
        """The messages of where the vehicle is and how it moves (NED/FRD on the wire)."""
        mav, m, status = self.mav, record.measured, self.commander.status
        if name == "EXTENDED_SYS_STATE":
            landed = (M.MAV_LANDED_STATE_ON_GROUND if status.landed else
                      M.MAV_LANDED_STATE_TAKEOFF if status.mode is Mode.AUTO_TAKEOFF else
                      M.MAV_LANDED_STATE_LANDING if status.mode is Mode.AUTO_LAND else M.MAV_LANDED_STATE_IN_AIR)
            return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_MC, landed)
        n, e, d = nwu_to_ned((m.x_m, m.y_m, m.z_m))
        vn, ve, vd = nwu_to_ned((m.vx_nwu_mps, m.vy_nwu_mps, m.vz_nwu_mps))
        roll, pitch, yaw = euler_nwu_to_ned(m.roll_rad, m.pitch_rad, m.yaw_rad)
        p, q, r = flu_to_frd((m.p_radps, m.q_radps, m.r_radps))
        if name == "ATTITUDE":
            return mav.attitude_encode(boot_ms, roll, pitch, yaw, p, q, r)
        if name == "ATTITUDE_QUATERNION":
            qn = quat_nwu_to_ned(euler_to_quat(m.roll_rad, m.pitch_rad, m.yaw_rad))
            return mav.attitude_quaternion_encode(boot_ms, *qn, p, q, r)
        if name == "LOCAL_POSITION_NED":
            return mav.local_position_ned_encode(boot_ms, n, e, d, vn, ve, vd)
        lat, lon, alt = ned_to_geodetic(self.origin, n, e, d)
        heading = int(round(math.degrees(wrap_pi(yaw)) % 360.0 * 100)) % 36000
        if name == "GLOBAL_POSITION_INT":
            return mav.global_position_int_encode(boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                  int(round(alt * 1000)), int(round(m.z_m * 1000)),
                                                  int(round(vn * 100)), int(round(ve * 100)), int(round(vd * 100)),
                                                  heading)
        ground = math.hypot(vn, ve)
        if name == "GPS_RAW_INT":
            failures = getattr(self.commander, "failures", None)
            if failures is not None and failures.injected.get(GPS_UNIT) == FAILURE_OFF:
                return None  # PX4's GPS_RAW_INT goes out on a new receiver sample; an injected "off" blocks them
            cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) % 36000 if ground > 0.1 else 65535
            return mav.gps_raw_int_encode(record.t_us, 3, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          int(round(alt * 1000)), 80, 120, int(round(ground * 100)), cog, 12)
        if name == "VFR_HUD":
            throttle = int(round(100 * sum(u * u for u in record.commands) / 4)) if status.armed else 0
            return mav.vfr_hud_encode(ground, ground, heading // 100, throttle, alt, m.vz_nwu_mps)
        return None


# SYS_STATUS's health bit of each unit MAV_CMD_INJECT_FAILURE can fail (flightcore.nav.failures), cleared while it
# is failed, as PX4's health report clears a sensor it no longer receives: MAVSDK's health() and QGroundControl
# read these.
_HEALTH_OF_UNIT = {0: M.MAV_SYS_STATUS_SENSOR_3D_GYRO, 1: M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                   2: M.MAV_SYS_STATUS_SENSOR_3D_MAG, 3: M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
                   GPS_UNIT: M.MAV_SYS_STATUS_SENSOR_GPS}


def _failed_sensors(failures) -> int:
    bits = 0
    for unit, kind in failures.injected.items():
        if kind != FAILURE_OK:
            bits |= _HEALTH_OF_UNIT.get(unit, 0)
    if failures.position_lost:
        bits |= M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    if failures.motors_off:
        bits |= M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    return bits
