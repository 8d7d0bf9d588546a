"""The messages PX4 streams that this vehicle sends only when asked (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE): built
from the tick's record (flightcore.tick.TickRecord) and the latest HIL_SENSOR the simulator sent. Each builder
follows the PX4 stream of the same name (src/modules/mavlink/streams/<NAME>.hpp) field by field; docs/mavlink.md
("Streams") has the table of where every field comes from. NWU/FLU inside, NED/FRD on the wire (flightmath.frames).

A builder returns None when the vehicle has nothing to fill the message with (no sensor sample yet; no position
set-point while disarmed or flying an attitude target), as PX4's stream sends nothing while its topic is silent.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from flightcore.control.types import Reference
from flightcore.nav.offboard import MPC_THR_HOVER
from flightmath.frames import (
    euler_to_matrix,
    euler_to_quat,
    flu_to_frd,
    nwu_to_ned,
    quat_nwu_to_ned,
    rotate_transposed,
    wrap_pi,
)
from flightmath.geo import Home, ned_to_geodetic

G_MPS2 = 9.80665  # CONSTANTS_ONE_G, SCALED_IMU's milli-g
# HIGHRES_IMU.fields_updated as PX4 sets it for a sample with accel, gyro, mag and baro: bits 0-9, 11, 12
# (bit 10, differential pressure, only with an airspeed sensor).
HIGHRES_FIELDS = 0x1FFF & ~(1 << 10)
# ESTIMATOR_STATUS.flags of a healthy EKF2 solution with GPS: attitude, velocity (horizontal, vertical), position
# (horizontal relative and absolute, vertical absolute) and the predicted horizontal positions.
ESTIMATOR_OK = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_VELOCITY_VERT
                | M.ESTIMATOR_POS_HORIZ_REL | M.ESTIMATOR_POS_HORIZ_ABS | M.ESTIMATOR_POS_VERT_ABS
                | M.ESTIMATOR_PRED_POS_HORIZ_REL | M.ESTIMATOR_PRED_POS_HORIZ_ABS)
RATES_IGNORED = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                 | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
PWM_MIN_US, PWM_MAX_US, PWM_DISARMED_US = 1000, 2000, 900  # the outputs as a PWM ESC reads them
MOTORS = 4
VIBRATION_ALPHA = 0.1  # the vibration metrics' low-pass, per message (PX4: 0.01 per IMU sample)
_NAN21 = [math.nan] * 21  # ODOMETRY covariances: NaN first element = unknown (the core has no EKF covariance)
_ZEROS32 = [0.0] * 32


class Requested:
    def __init__(self, mav, origin: Home, home: Callable[[], tuple], hover_thrust_n: float,
                 sensor: Callable[[], object] = lambda: None):
        """`mav` builds the messages; `home()`: home as the commander has it (NWU); `hover_thrust_n`: the
        airframe's weight m·g (ATTITUDE_TARGET's thrust scale); `sensor()`: the latest HIL_SENSOR (pymavlink
        message) the simulator sent, or None (flightcore.io.simlink.SimLink.sensor keeps it as bytes, decoded
        when read)."""
        self.mav, self.origin, self.home, self.hover_thrust_n, self.sensor = mav, origin, home, hover_thrust_n, sensor
        self._vibration = [0.0, 0.0, 0.0]  # coning, gyro, accel metrics (VIBRATION's x, y, z)
        self._last_imu = None  # (gyro, accel) FRD of the sample VIBRATION last saw
        self.builders: dict[str, Callable] = {
            "HIGHRES_IMU": self.highres_imu, "SCALED_IMU": self.scaled_imu, "SCALED_PRESSURE": self.scaled_pressure,
            "ATTITUDE_TARGET": self.attitude_target, "POSITION_TARGET_LOCAL_NED": self.position_target_local_ned,
            "POSITION_TARGET_GLOBAL_INT": self.position_target_global_int, "ODOMETRY": self.odometry,
            "ESTIMATOR_STATUS": self.estimator_status, "VIBRATION": self.vibration,
            "SERVO_OUTPUT_RAW": self.servo_output_raw, "ACTUATOR_OUTPUT_STATUS": self.actuator_output_status,
            "ALTITUDE": self.altitude, "GPS_GLOBAL_ORIGIN": self.gps_global_origin,
        }

    # --- from the simulator's sensors (HIL_SENSOR: FRD, m/s², rad/s, gauss, hPa, °C) --------------------------

    def highres_imu(self, record):
        s = self.sensor()
        if s is None:
            return None
        # PX4 (HIGHRES_IMU.hpp) sends abs_pressure in Pa, vehicle_air_data's unit, where the spec says hPa.
        return self.mav.highres_imu_encode(record.t_us, s.xacc, s.yacc, s.zacc, s.xgyro, s.ygyro, s.zgyro,
                                           s.xmag, s.ymag, s.zmag, s.abs_pressure * 100.0, 0.0, s.pressure_alt,
                                           s.temperature, HIGHRES_FIELDS)

    def scaled_imu(self, record):
        s = self.sensor()
        if s is None:
            return None
        k = 1000.0 / G_MPS2
        temp_cdeg = int(round(s.temperature * 100)) or 1  # PX4: an IMU at 0 °C sends 1 (0 means "no temperature")
        return self.mav.scaled_imu_encode(record.t_us // 1000, _i16(s.xacc * k), _i16(s.yacc * k), _i16(s.zacc * k),
                                          _i16(s.xgyro * 1000), _i16(s.ygyro * 1000), _i16(s.zgyro * 1000),
                                          _i16(s.xmag * 1000), _i16(s.ymag * 1000), _i16(s.zmag * 1000),
                                          _i16(temp_cdeg))

    def scaled_pressure(self, record):
        s = self.sensor()
        if s is None:
            return None
        return self.mav.scaled_pressure_encode(record.t_us // 1000, s.abs_pressure, 0.0,
                                               _i16(round(s.temperature * 100)), 0)

    def vibration(self, record):
        """PX4's metrics (VIBRATION.hpp, "not to mavlink spec"): x the gyro coning metric, y the gyro's and z the
        accelerometer's high-frequency vibration, each the filtered length of the change between samples — here
        between the samples of successive messages. The simulated IMU has no range, so it never clips."""
        s = self.sensor()
        if s is None:
            return None
        gyro, accel = (s.xgyro, s.ygyro, s.zgyro), (s.xacc, s.yacc, s.zacc)
        last, self._last_imu = self._last_imu, (gyro, accel)
        if last is not None:
            g0, a0 = last
            dt = 1e-3  # one IMU sample (the tick)
            coning = _norm(_cross(g0, gyro)) * dt * dt
            for i, x in enumerate((coning, math.dist(gyro, g0), math.dist(accel, a0))):
                self._vibration[i] += VIBRATION_ALPHA * (x - self._vibration[i])
        vx, vy, vz = self._vibration
        return self.mav.vibration_encode(record.t_us, vx, vy, vz, 0, 0, 0)

    # --- from the tick's record --------------------------------------------------------------------------------

    def attitude_target(self, record):
        """q from the attitude the controller asked for (attitude_sp), thrust its collective thrust normalised
        as SET_ATTITUDE_TARGET's is read (flightcore.nav.offboard: MPC_THR_HOVER holds the weight), so a client
        reads back the thrust it sent (PX4: |thrust_body|, hover at MPC_THR_HOVER); body rates only where the
        target is a rate target."""
        sp = record.attitude_sp
        if sp is None:
            return None
        q = quat_nwu_to_ned(euler_to_quat(*sp))
        rates = getattr(record.reference, "body_rates_radps", None)
        thrust = min(max(record.wrench.thrust_n * MPC_THR_HOVER / self.hover_thrust_n, 0.0), 1.0)
        if rates is None:
            return self.mav.attitude_target_encode(record.t_us // 1000, RATES_IGNORED, q, 0.0, 0.0, 0.0, thrust)
        return self.mav.attitude_target_encode(record.t_us // 1000, 0, q, *flu_to_frd(rates), thrust)

    def _position_reference(self, record):
        ref = record.reference
        return ref if record.armed and type(ref) is Reference else None  # an attitude target has no position

    def position_target_local_ned(self, record):
        ref = self._position_reference(record)
        if ref is None:
            return None
        (x, y, z), (vx, vy, vz), (ax, ay, az) = _ref_ned(ref)
        return self.mav.position_target_local_ned_encode(record.t_us // 1000, M.MAV_FRAME_LOCAL_NED, 0, x, y, z,
                                                         vx, vy, vz, ax, ay, az, wrap_pi(-ref.yaw_rad),
                                                         -ref.yaw_rate_radps)

    def position_target_global_int(self, record):
        """The reference point as latitude, longitude and AMSL altitude (PX4 sends the navigator's current
        triplet point here; this vehicle's reference is the point its trajectory is at now)."""
        ref = self._position_reference(record)
        if ref is None:
            return None
        (n, e, d), (vx, vy, vz), (ax, ay, az) = _ref_ned(ref)
        lat, lon, alt = ned_to_geodetic(self.origin, n, e, d)
        return self.mav.position_target_global_int_encode(record.t_us // 1000, M.MAV_FRAME_GLOBAL, 0,
                                                          int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
                                                          vx, vy, vz, ax, ay, az, wrap_pi(-ref.yaw_rad),
                                                          -ref.yaw_rate_radps)

    def odometry(self, record):
        """As PX4 sends its estimate (ODOMETRY.hpp): pose in LOCAL_NED, velocity in BODY_FRD (rotated from the
        world), body rates FRD; covariances unknown."""
        m = record.measured
        body_to_world = euler_to_matrix(m.roll_rad, m.pitch_rad, m.yaw_rad)
        v_body = flu_to_frd(rotate_transposed(body_to_world, (m.vx_nwu_mps, m.vy_nwu_mps, m.vz_nwu_mps)))
        q = quat_nwu_to_ned(euler_to_quat(m.roll_rad, m.pitch_rad, m.yaw_rad))
        return self.mav.odometry_encode(record.t_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                                        *nwu_to_ned((m.x_m, m.y_m, m.z_m)), q, *v_body,
                                        *flu_to_frd((m.p_radps, m.q_radps, m.r_radps)), _NAN21, _NAN21, 0,
                                        M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)

    def estimator_status(self, record):
        """The core's state comes as an estimator delivers it (the simulator's link): a healthy solution, no
        innovation test failing (ratios 0); its accuracy is not known to the core (NaN)."""
        return self.mav.estimator_status_encode(record.t_us, ESTIMATOR_OK, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                                math.nan, math.nan)

    def _pwm(self, record) -> list[int]:
        """The motor commands Ω_i/Ω_max as PWM µs (1000-2000; signed `paper` commands below 1000 are clamped)."""
        if not record.armed:
            return [PWM_DISARMED_US] * MOTORS
        return [min(max(int(round(PWM_MIN_US + (PWM_MAX_US - PWM_MIN_US) * u)), 0), 65535)
                for u in record.commands]

    def servo_output_raw(self, record):
        return self.mav.servo_output_raw_encode(record.t_us, 0, *self._pwm(record), 0, 0, 0, 0)

    def actuator_output_status(self, record):
        outputs = _ZEROS32.copy()
        outputs[:MOTORS] = self._pwm(record)
        return self.mav.actuator_output_status_encode(record.t_us, MOTORS, outputs)

    def altitude(self, record):
        """ALTITUDE.hpp: monotonic from the barometer, AMSL, local (up), relative to home; no range sensor, so
        terrain and bottom clearance are NaN."""
        z = record.measured.z_m
        s = self.sensor()
        baro = s.pressure_alt if s is not None else math.nan
        return self.mav.altitude_encode(record.t_us, baro, self.origin.alt_m + z, z, z - self.home()[2],
                                        math.nan, math.nan)

    def gps_global_origin(self, record):
        """GPS_GLOBAL_ORIGIN.hpp: the local frame's origin (lat/lon degE7, altitude mm AMSL); time_usec when it was
        set, at boot here (the origin never moves)."""
        o = self.origin
        return self.mav.gps_global_origin_encode(int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)),
                                                 int(round(o.alt_m * 1000)), 0)


def _ref_ned(ref: Reference):
    return (nwu_to_ned((ref.x_m, ref.y_m, ref.z_m)), nwu_to_ned((ref.vx_mps, ref.vy_mps, ref.vz_mps)),
            nwu_to_ned((ref.ax_mps2, ref.ay_mps2, ref.az_mps2)))


def _i16(x: float) -> int:
    """An int16 field: rounded toward zero as PX4's casts, clamped (a NaN raises, counted by the face)."""
    return int(min(max(x, -32768.0), 32767.0))


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(v) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])

