"""A PX4-style cascaded PID baseline: position P → velocity PID → thrust vector → attitude P → rate PID.

Follows PX4's multicopter controllers (PositionControl, AttitudeControl, RateControl) and their default
gains (docs/control.md, "Baselines"), in the paper's NWU/FLU frames:
- velocity setpoint v_sp = v_ref + K_p·(p_ref − p), limited to MPC_XY_VEL_MAX and MPC_Z_VEL_MAX_UP/DN;
- acceleration a_sp = a_ref + P·e_v + I·∫e_v − D·v̇ (derivative on the measurement, low-passed);
- thrust direction z_sp ∥ a_sp + g·ẑ, tilt-limited to MPC_TILTMAX_AIR; collective thrust
  T = m·(a_sp,z + g)/z_sp,z (PX4 projects the vertical demand onto the planned body axis);
- attitude: rate_sp = 2·K·sgn(q_e,w)·q_e,xyz with q_e = q⁻¹ ⊗ q_sp, plus yaw-rate feed-forward;
- rates: normalised torque u = P·e_ω + I·∫e_ω − D·ω̇, integrators clamped to MC_RR_INT_LIM, scaled to
  N·m by the largest torque the rotors can give: l·b·Ω_max² (roll, pitch) and 2·d·Ω_max² (yaw).
Integrators stop while the mixer reports saturation (PX4's anti-windup does the same).
Written against an `Ops` backend so it runs in batches too.

An AttitudeReference (an attitude target) skips the position and velocity loops, as PX4's mc_att_control flies
vehicle_attitude_setpoint in OFFBOARD attitude control and STABILIZED: its attitude through the attitude P (its yaw
rate as the feed-forward), or its body rates straight into the rate loop (vehicle_rates_setpoint); its thrust as
given, or without one the vertical position/velocity loop holds its z reference (ALTCTL), tilt-compensated.
"""

from __future__ import annotations

import math

from flightcore.control.controllers.gains import Px4PidGains
from flightcore.control.types import AttitudeReference, Reference, Wrench
from flightmath.airframe import Airframe
from flightmath.frames import euler_to_quat
from flightmath.ops import SCALAR, Ops
from flightmath.state import MeasuredState

_D_CUTOFF_HZ = 30.0  # low-pass on derivative terms, as PX4's IMU_DGYRO_CUTOFF


class Px4PidController:
    has_sigma = False
    sigma = None

    def __init__(self, gains: Px4PidGains, airframe: Airframe, ops: Ops = SCALAR, name: str = "px4pid"):
        self.name = name
        self.k = gains
        self.ops = ops
        a = airframe
        self.m, self.g = a.mass_kg, a.gravity_mps2
        self.scale_xy, self.scale_z = a.max_roll_torque_nm, a.max_yaw_torque_nm
        self.tan_tilt = math.tan(gains.mpc_tiltmax_air_rad)
        self.attitude_sp = (0.0, 0.0, 0.0)
        self.reset()

    def reset(self) -> None:
        self.vel_int = [0.0, 0.0, 0.0]
        self.rate_int = [0.0, 0.0, 0.0]
        self.prev_vel = None
        self.prev_rate = None
        self.dvel = [0.0, 0.0, 0.0]
        self.drate = [0.0, 0.0, 0.0]

    def _lowpass(self, dt: float) -> float:
        return 1.0 - math.exp(-2.0 * math.pi * _D_CUTOFF_HZ * dt)

    def update(self, s: MeasuredState, ref: Reference, dt: float, saturated=False, rotor_gyro_radps=0.0) -> Wrench:
        """(W_G is not used: PX4's rate loop does not model the rotors' gyroscopic torque.)"""
        o, k = self.ops, self.k
        run = 1.0 - saturated  # 0 freezes the integrators (saturated may be a per-vehicle array)
        alpha = self._lowpass(dt)
        if type(ref) is AttitudeReference:  # the one check the position path pays
            thrust, rp, rq, rr = self._attitude_target(s, ref, dt, run, alpha)
        else:
            # Position P → velocity setpoint, limited.
            vx = ref.vx_mps + k.mpc_xy_p * (ref.x_m - s.x_m)
            vy = ref.vy_mps + k.mpc_xy_p * (ref.y_m - s.y_m)
            vz = ref.vz_mps + k.mpc_z_p * (ref.z_m - s.z_m)
            vh = o.sqrt(vx * vx + vy * vy)
            lim = o.minimum(1.0, k.mpc_xy_vel_max / o.maximum(vh, 1e-9))
            vx, vy = vx * lim, vy * lim
            vz = o.minimum(o.maximum(vz, -k.mpc_z_vel_max_dn), k.mpc_z_vel_max_up)

            # Velocity PID → acceleration setpoint.
            vel = self._velocity_derivative(s, dt, alpha)
            ex, ey, ez = vx - vel[0], vy - vel[1], vz - vel[2]
            iv = self.vel_int
            iv[0] = iv[0] + ex * dt * run
            iv[1] = iv[1] + ey * dt * run
            iv[2] = iv[2] + ez * dt * run
            ax = ref.ax_mps2 + k.mpc_xy_vel_p * ex + k.mpc_xy_vel_i * iv[0] - k.mpc_xy_vel_d * self.dvel[0]
            ay = ref.ay_mps2 + k.mpc_xy_vel_p * ey + k.mpc_xy_vel_i * iv[1] - k.mpc_xy_vel_d * self.dvel[1]
            az = ref.az_mps2 + k.mpc_z_vel_p * ez + k.mpc_z_vel_i * iv[2] - k.mpc_z_vel_d * self.dvel[2]

            # Thrust vector with tilt limit (z part floored so the vehicle never asks to fly inverted).
            fz = o.maximum(az + self.g, 0.1 * self.g)
            fh = o.sqrt(ax * ax + ay * ay)
            lim = o.minimum(1.0, fz * self.tan_tilt / o.maximum(fh, 1e-9))
            fx, fy = ax * lim, ay * lim
            fn = o.sqrt(fx * fx + fy * fy + fz * fz)
            zx, zy, zz = fx / fn, fy / fn, fz / fn
            thrust = self.m * fz / zz

            # Attitude setpoint from body z and yaw (PX4 bodyzToAttitude): x_c ⟂ z in the yaw direction.
            psi = ref.yaw_rad
            ycx, ycy = -o.sin(psi), o.cos(psi)
            bx_x, bx_y, bx_z = ycy * zz, -ycx * zz, ycx * zy - ycy * zx  # y_c × z
            n = o.sqrt(bx_x * bx_x + bx_y * bx_y + bx_z * bx_z)
            bx_x, bx_y, bx_z = bx_x / n, bx_y / n, bx_z / n
            by_z = zx * bx_y - zy * bx_x  # (z × x)_z
            # ZYX angles of R_sp = [x y z]: φ = atan2(R21, R22), θ = −asin(R20), ψ by construction.
            roll_sp = o.atan2(by_z, zz)
            pitch_sp = o.asin(o.minimum(o.maximum(-bx_z, -1.0), 1.0))
            self.attitude_sp = (roll_sp, pitch_sp, psi)
            qsp = euler_to_quat(roll_sp, pitch_sp, psi, o)

            # Attitude P: q_e = q⁻¹ ⊗ q_sp → body-rate setpoint.
            qw, qx, qy, qz = euler_to_quat(s.roll_rad, s.pitch_rad, s.yaw_rad, o)
            sw, sx, sy, sz = qsp
            ew = qw * sw + qx * sx + qy * sy + qz * sz
            exq = qw * sx - qx * sw - qy * sz + qz * sy
            eyq = qw * sy + qx * sz - qy * sw - qz * sx
            ezq = qw * sz - qx * sy + qy * sx - qz * sw
            sgn = o.where(ew < 0.0, -1.0, 1.0)
            rmax, ymax = k.mc_rollrate_max_rad, k.mc_yawrate_max_rad
            # Yaw-rate feed-forward from the reference, expressed in the body frame (z component).
            ff = ref.yaw_rate_radps
            cf, sf = o.cos(s.roll_rad), o.sin(s.roll_rad)
            ct, st = o.cos(s.pitch_rad), o.sin(s.pitch_rad)
            rp = _clip(o, 2.0 * k.mc_roll_p * sgn * exq - ff * st, rmax)
            rq = _clip(o, 2.0 * k.mc_pitch_p * sgn * eyq + ff * sf * ct, rmax)
            rr = _clip(o, 2.0 * k.mc_yaw_p * sgn * ezq + ff * cf * ct, ymax)

        # Rate PID → normalised torque → N·m.
        rate = (s.p_radps, s.q_radps, s.r_radps)
        if self.prev_rate is None:
            self.prev_rate = rate
        for i in range(3):
            self.drate[i] = self.drate[i] + alpha * ((rate[i] - self.prev_rate[i]) / dt - self.drate[i])
        self.prev_rate = rate
        e0, e1, e2 = rp - rate[0], rq - rate[1], rr - rate[2]
        ir, lim_i = self.rate_int, k.mc_rr_int_lim
        ir[0] = _clip(o, ir[0] + k.mc_rollrate_i * e0 * dt * run, lim_i)
        ir[1] = _clip(o, ir[1] + k.mc_pitchrate_i * e1 * dt * run, lim_i)
        ir[2] = _clip(o, ir[2] + k.mc_yawrate_i * e2 * dt * run, lim_i)
        ux = k.mc_rollrate_p * e0 + ir[0] - k.mc_rollrate_d * self.drate[0]
        uy = k.mc_pitchrate_p * e1 + ir[1] - k.mc_pitchrate_d * self.drate[1]
        uz = k.mc_yawrate_p * e2 + ir[2]
        return Wrench(thrust, ux * self.scale_xy, uy * self.scale_xy, uz * self.scale_z)

    def _velocity_derivative(self, s: MeasuredState, dt: float, alpha):
        """Steps the low-passed velocity derivative (the D term's measurement, `dvel`) → the velocity (NWU)."""
        vel = (s.vx_nwu_mps, s.vy_nwu_mps, s.vz_nwu_mps)
        if self.prev_vel is None:
            self.prev_vel = vel
        for i in range(3):
            self.dvel[i] = self.dvel[i] + alpha * ((vel[i] - self.prev_vel[i]) / dt - self.dvel[i])
        self.prev_vel = vel
        return vel

    def _attitude_target(self, s: MeasuredState, ref: AttitudeReference, dt: float, run, alpha):
        """→ (thrust, rate setpoint P, Q, R) of an attitude target (scalar: one vehicle)."""
        o, k = self.ops, self.k
        roll_sp, pitch_sp, psi = ref.roll_rad, ref.pitch_rad, ref.yaw_rad
        self.attitude_sp = (roll_sp, pitch_sp, psi)
        cf, sf = math.cos(s.roll_rad), math.sin(s.roll_rad)
        ct, st = math.cos(s.pitch_rad), math.sin(s.pitch_rad)
        self._velocity_derivative(s, dt, alpha)  # runs on, so that a return to the position path finds it current
        if ref.thrust_n is not None:
            thrust = ref.thrust_n
        else:  # the vertical loops alone, as in update (PX4's ALTCTL), with the thrust projected on the body axis
            vz = ref.vz_mps + k.mpc_z_p * (ref.z_m - s.z_m)
            vz = min(max(vz, -k.mpc_z_vel_max_dn), k.mpc_z_vel_max_up)
            ez = vz - s.vz_nwu_mps
            self.vel_int[2] = self.vel_int[2] + ez * dt * run
            az = ref.az_mps2 + k.mpc_z_vel_p * ez + k.mpc_z_vel_i * self.vel_int[2] - k.mpc_z_vel_d * self.dvel[2]
            thrust = self.m * max(az + self.g, 0.1 * self.g) / max(cf * ct, 0.1)
        rmax, ymax = k.mc_rollrate_max_rad, k.mc_yawrate_max_rad
        rates = ref.body_rates_radps
        if rates is not None:  # a rate target: straight into the rate loop
            return thrust, _clip(o, rates[0], rmax), _clip(o, rates[1], rmax), _clip(o, rates[2], ymax)
        # Attitude P on q_e = q⁻¹ ⊗ q_sp, as in update.
        qw, qx, qy, qz = euler_to_quat(s.roll_rad, s.pitch_rad, s.yaw_rad, o)
        sw, sx, sy, sz = euler_to_quat(roll_sp, pitch_sp, psi, o)
        ew = qw * sw + qx * sx + qy * sy + qz * sz
        exq = qw * sx - qx * sw - qy * sz + qz * sy
        eyq = qw * sy + qx * sz - qy * sw - qz * sx
        ezq = qw * sz - qx * sy + qy * sx - qz * sw
        sgn = -1.0 if ew < 0.0 else 1.0
        ff = ref.yaw_rate_radps
        return (thrust, _clip(o, 2.0 * k.mc_roll_p * sgn * exq - ff * st, rmax),
                _clip(o, 2.0 * k.mc_pitch_p * sgn * eyq + ff * sf * ct, rmax),
                _clip(o, 2.0 * k.mc_yaw_p * sgn * ezq + ff * cf * ct, ymax))


def _clip(o: Ops, x, lim: float):
    return o.minimum(o.maximum(x, -lim), lim)
