"""Sticks: MANUAL_CONTROL's axes as PX4 reads them, and what POSCTL, ALTCTL and STABILIZED make of them — pure, on
the commander's clock.

PX4 (src/modules/mavlink/mavlink_receiver.cpp, handle_message_manual_control) reads x → pitch, y → roll, r → yaw as
axis/1000 in [−1, 1] and z → throttle as z/500 − 1 (z in 0 … 1000, the MAVLink spec's "positive thrust" range); an
axis outside its range is not written (PX4 leaves it at its zero: centred). INT16_MAX is the spec's "axis not used"
and is read the same way. Any other out-of-range axis is refused here (`sticks_from_wire`), see docs/mavlink.md.

POSCTL is PX4's default position mode, MPC_POS_MODE 4 "acceleration based"
(flight_mode_manager/tasks/ManualAcceleration, Utility/StickAccelerationXY.cpp, Sticks.cpp, StickYaw.cpp;
ManualAltitude for the vertical axis):
- each stick goes through expo and dead zone (`expo_deadzone`: MPC_XY_MAN_EXPO, MPC_Z_MAN_EXPO, MPC_YAW_EXPO;
  MPC_HOLD_DZ);
- pitch/roll, limited to unit length and turned into the heading frame, command an acceleration of up to
  2·MPC_ACC_HOR, slew-limited by MPC_JERK_MAX, against a drag that makes MPC_VEL_MANUAL the top speed and, with the
  sticks centred, brakes harder (the brake boost); the velocity is that acceleration integrated. Once the
  velocity is zero the position locks where the vehicle is: centred sticks hold;
- throttle commands a climb rate up to MPC_Z_VEL_MAX_UP (down to MPC_Z_VEL_MAX_DN), reached at MPC_ACC_UP_MAX /
  MPC_ACC_DOWN_MAX; centred, the altitude locks;
- yaw commands a yaw rate up to MPC_MAN_Y_MAX (clockwise positive, as PX4's), through a first-order filter of
  MPC_MAN_Y_TAU.
ALTCTL and STABILIZED are attitude targets (docs/control.md, "Attitude targets"; the section at the end): ALTCTL's
roll/pitch sticks ask a horizontal acceleration of up to tan(MPC_MAN_TILT_MAX)·g (PX4's StickTiltXY) with POSCTL's
vertical and yaw laws; STABILIZED's an axis-angle tilt of up to MPC_MAN_TILT_MAX, its throttle a collective thrust
through PX4's throttle curve, its yaw stick a raw yaw rate (mc_att_control).
Inside, everything is NWU (x North, y West, z Up); stick "forward" is the reference heading, "right" is to its
right, yaw positive clockwise on the stick is a negative NWU yaw rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from flightcore.control.types import AttitudeReference, Reference
from flightcore.nav.offboard import MPC_THR_HOVER
from flightmath.frames import quat_to_euler, wrap_pi

AXIS_UNUSED = 32767  # INT16_MAX: "this axis is invalid" (MAVLink MANUAL_CONTROL)
G_MPS2 = 9.80665
_EPS = 1.1920929e-07  # FLT_EPSILON, as PX4 compares squared norms with it
LOCK_FLOOR_M = -0.3  # the altitude reference never aims lower under the ground than a landing does


class Sticks(NamedTuple):
    """One MANUAL_CONTROL as PX4's manual_control_setpoint: each in [−1, 1], centred 0."""

    pitch: float  # forward +
    roll: float  # right +
    throttle: float  # up +
    yaw: float  # clockwise + (seen from above)
    buttons: int = 0


CENTRED = Sticks(0.0, 0.0, 0.0, 0.0)


def sticks_from_wire(x: int, y: int, z: int, r: int, buttons: int = 0) -> tuple[Sticks | None, str]:
    """MANUAL_CONTROL's int16 axes → (Sticks, "") or (None, why not). INT16_MAX: that axis centred."""
    axes = []
    for name, v, lo in (("x", x, -1000), ("y", y, -1000), ("z", z, 0), ("r", r, -1000)):
        if v == AXIS_UNUSED:
            axes.append(None)
        elif not lo <= v <= 1000:
            return None, f"manual control {name} = {v} is outside [{lo}, 1000]"
        else:
            axes.append(v)
    px, py, pz, pr = axes
    return Sticks(0.0 if px is None else px / 1000.0, 0.0 if py is None else py / 1000.0,
                  0.0 if pz is None else pz / 500.0 - 1.0, 0.0 if pr is None else pr / 1000.0, int(buttons)), ""


def deadzone(v: float, dz: float) -> float:
    """PX4's math::deadzone: 0 inside ±dz, then linear to ±1 at ±1."""
    v = max(-1.0, min(1.0, v))
    if abs(v) <= dz:
        return 0.0
    return (v - math.copysign(dz, v)) / (1.0 - dz)


def expo(v: float, e: float) -> float:
    """PX4's math::expo: (1 − e)·v + e·v³ on v clamped to [−1, 1]."""
    v = max(-1.0, min(1.0, v))
    return (1.0 - e) * v + e * v * v * v


def expo_deadzone(v: float, e: float, dz: float) -> float:
    return expo(deadzone(v, dz), e)


@dataclass(frozen=True, slots=True)
class StickLimits:
    """The parameters the sticks are flown by (PX4's names and defaults; FlightSettings carries the values)."""

    vel_manual_mps: float = 10.0  # MPC_VEL_MANUAL
    acc_hor_mps2: float = 3.0  # MPC_ACC_HOR
    jerk_max_mps3: float = 8.0  # MPC_JERK_MAX
    tilt_max_air_deg: float = 45.0  # MPC_TILTMAX_AIR
    hold_dz: float = 0.1  # MPC_HOLD_DZ
    xy_expo: float = 0.6  # MPC_XY_MAN_EXPO
    z_expo: float = 0.6  # MPC_Z_MAN_EXPO
    yaw_expo: float = 0.6  # MPC_YAW_EXPO
    z_vel_up_mps: float = 3.0  # MPC_Z_VEL_MAX_UP
    z_vel_down_mps: float = 1.5  # MPC_Z_VEL_MAX_DN
    acc_up_mps2: float = 4.0  # MPC_ACC_UP_MAX
    acc_down_mps2: float = 3.0  # MPC_ACC_DOWN_MAX
    yaw_rate_max_dps: float = 150.0  # MPC_MAN_Y_MAX
    yaw_tau_s: float = 0.08  # MPC_MAN_Y_TAU


class StickPoint(NamedTuple):
    """What the sticks asked for at t0 (NWU); `at(t)` carries it on at constant acceleration until the next."""

    t0: float
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    ax: float
    ay: float
    az: float
    yaw: float
    yaw_rate: float

    def at(self, t: float) -> Reference:
        dt = min(max(t - self.t0, 0.0), 0.1)  # between two commander updates (20 ms); never far beyond
        h = 0.5 * dt * dt
        return Reference(self.x + self.vx * dt + self.ax * h, self.y + self.vy * dt + self.ay * h,
                         self.z + self.vz * dt + self.az * h, self.vx + self.ax * dt, self.vy + self.ay * dt,
                         self.vz + self.az * dt, self.ax, self.ay, self.az,
                         wrap_pi(self.yaw + self.yaw_rate * dt), self.yaw_rate, 0.0)


def _slew(value: float, target: float, rate: float, dt: float) -> float:
    step = rate * dt
    return min(max(target, value - step), value + step)


def _sqrt_linear(v: float) -> float:
    """PX4's math::sqrt_linear: √v below 1, v above (more drag at low speed, so the vehicle stops)."""
    return math.sqrt(v) if v < 1.0 else v


class PositionSticks:
    """POSCTL's reference from the sticks (PX4's ManualAcceleration), stepped at the commander's rate."""

    def __init__(self, here: tuple, velocity: tuple, yaw_rad: float):
        x, y, z = here
        self.pos = [x, y]  # the horizontal position reference (integrated while moving, locked when still)
        self.locked = True
        self.vel = [velocity[0], velocity[1]]
        self.acc_cmd = [0.0, 0.0]  # the jerk-limited stick acceleration (before drag)
        self.acc = [0.0, 0.0]
        self.brake_boost = 1.0
        self.z, self.vz, self.az = z, velocity[2], 0.0
        self.z_locked = True
        self.yaw, self.yaw_rate = yaw_rad, 0.0

    def step(self, t: float, dt: float, s: Sticks, here: tuple, lim: StickLimits) -> StickPoint:
        """Advance by dt with sticks `s`; `here` is the vehicle's position (NWU) for the locks."""
        self._horizontal(dt, s, here, lim)
        self._vertical(dt, s, here, lim)
        self._yaw(dt, s, lim)
        (x, y), (vx, vy), (ax, ay) = self.pos, self.vel, self.acc
        return StickPoint(t, x, y, self.z, vx, vy, self.vz, ax, ay, self.az, self.yaw, self.yaw_rate)

    def _yaw(self, dt: float, s: Sticks, lim: StickLimits) -> None:
        """PX4's StickYaw: expo and dead zone, MPC_MAN_Y_MAX, a first-order filter of MPC_MAN_Y_TAU."""
        rate_cmd = -math.radians(lim.yaw_rate_max_dps) * expo_deadzone(s.yaw, lim.yaw_expo, lim.hold_dz)
        a = dt / (lim.yaw_tau_s + dt) if lim.yaw_tau_s > 0 else 1.0
        self.yaw_rate += a * (rate_cmd - self.yaw_rate)
        self.yaw = wrap_pi(self.yaw + self.yaw_rate * dt)

    def _horizontal(self, dt: float, s: Sticks, here: tuple, lim: StickLimits) -> None:
        acc_scale = 2.0 * lim.acc_hor_mps2  # "because of drag the average acceleration is half"
        fwd = expo_deadzone(s.pitch, lim.xy_expo, lim.hold_dz)
        right = expo_deadzone(s.roll, lim.xy_expo, lim.hold_dz)
        n = math.hypot(fwd, right)
        if n > 1.0:
            fwd, right = fwd / n, right / n
        c, sn = math.cos(self.yaw), math.sin(self.yaw)
        stick = (fwd * c + right * sn, fwd * sn - right * c)  # heading frame → NWU (right is −left)
        jerk = lim.jerk_max_mps3
        self.acc_cmd = [_slew(self.acc_cmd[i], stick[i] * acc_scale, jerk, dt) for i in (0, 1)]
        # Drag: top speed MPC_VEL_MANUAL; sticks centred, a brake boost filtered in over 0.8 s.
        boost_target = max(2.0, math.sqrt(lim.vel_manual_mps)) if stick[0] ** 2 + stick[1] ** 2 < _EPS else 1.0
        self.brake_boost += dt / (0.8 + dt) * (boost_target - self.brake_boost)
        vx, vy = self.vel
        speed = math.hypot(vx, vy)
        k = acc_scale / lim.vel_manual_mps * self.brake_boost
        drag = (0.0, 0.0) if speed == 0.0 else (k * vx / speed * _sqrt_linear(speed), k * vy / speed *
                                                   _sqrt_linear(speed))
        ax, ay = self.acc_cmd
        if ax * ax + ay * ay < _EPS and speed * speed < (drag[0] ** 2 + drag[1] ** 2) * dt * dt:
            drag, vx, vy = (0.0, 0.0), 0.0, 0.0  # the drag must not turn the velocity round
        ax, ay = ax - drag[0], ay - drag[1]
        a_max = math.tan(math.radians(lim.tilt_max_air_deg)) * G_MPS2
        a = math.hypot(ax, ay)
        if a > a_max:
            ax, ay = ax * a_max / a, ay * a_max / a
        moving = (vx + ax * dt) ** 2 + (vy + ay * dt) ** 2 > _EPS
        if moving:
            self.locked = False
            self.pos = [self.pos[0] + vx * dt + 0.5 * ax * dt * dt, self.pos[1] + vy * dt + 0.5 * ay * dt * dt]
            self.vel, self.acc = [vx + ax * dt, vy + ay * dt], [ax, ay]
        else:
            if not self.locked:  # PX4 locks the position where the vehicle is once it stops
                self.pos, self.locked = [here[0], here[1]], True
            self.vel, self.acc = [0.0, 0.0], [0.0, 0.0]

    def _vertical(self, dt: float, s: Sticks, here: tuple, lim: StickLimits) -> None:
        up = expo_deadzone(s.throttle, lim.z_expo, lim.hold_dz)
        target = up * (lim.z_vel_up_mps if up > 0 else lim.z_vel_down_mps)
        rising = target > self.vz
        rate = lim.acc_up_mps2 if (rising and self.vz >= 0) or (not rising and self.vz > 0) else lim.acc_down_mps2
        vz = _slew(self.vz, target, rate, dt)
        az = (vz - self.vz) / dt if dt > 0 else 0.0
        if vz == 0.0 and target == 0.0:
            if not self.z_locked:
                self.z, self.z_locked = max(here[2], LOCK_FLOOR_M), True
            self.vz, self.az = 0.0, 0.0
            return
        self.z_locked = False
        z = self.z + self.vz * dt + 0.5 * az * dt * dt
        if z <= LOCK_FLOOR_M and vz < 0:  # on the ground: pushing the throttle down aims no lower
            z, vz, az = LOCK_FLOOR_M, 0.0, 0.0
        self.z, self.vz, self.az = z, vz, az


def stick_limits(s) -> StickLimits:
    """The limits a FlightSettings record (flightcore.nav.settings) flies the sticks by."""
    return StickLimits(s.vel_manual_mps, s.acc_hor_mps2, s.jerk_max_mps3, s.tilt_max_air_deg, s.hold_dz,
                       s.xy_man_expo, s.z_man_expo, s.yaw_expo, s.z_vel_up_mps, s.z_vel_down_mps, s.acc_up_mps2,
                       s.acc_down_mps2, s.man_yaw_max_dps, s.man_yaw_tau_s)


# --- ALTCTL and STABILIZED: attitude targets (docs/control.md, "Attitude targets") -------------------------------

MANTHR_MIN, THR_MAX = 0.08, 1.0  # PX4's MPC_MANTHR_MIN and MPC_THR_MAX defaults (the throttle curve's ends)


class AttitudePoint(NamedTuple):
    """An attitude target from the sticks at t0; `at(t)` carries the altitude and yaw on at their rates."""

    t0: float
    x: float
    y: float
    z: float
    vz: float
    az: float
    yaw: float
    yaw_rate: float
    roll: float
    pitch: float
    thrust_n: float | None  # STABILIZED: the throttle's collective thrust; ALTCTL: None (the altitude law holds z)

    def at(self, t: float) -> AttitudeReference:
        dt = min(max(t - self.t0, 0.0), 0.1)
        return AttitudeReference(self.x, self.y, self.z + self.vz * dt + 0.5 * self.az * dt * dt,
                                 0.0, 0.0, self.vz + self.az * dt, 0.0, 0.0, self.az,
                                 wrap_pi(self.yaw + self.yaw_rate * dt), self.yaw_rate, 0.0,
                                 self.roll, self.pitch, self.thrust_n, None)


def throttle_thrust(throttle: float, hover_thrust_n: float) -> float:
    """PX4's stabilized throttle curve (mc_att_control, MPC_THR_CURVE 0): [−1, 0, 1] → [MPC_MANTHR_MIN,
    MPC_THR_HOVER, MPC_THR_MAX] piecewise linear, then newtons as the offboard attitude target maps them."""
    u = max(-1.0, min(1.0, throttle))
    t = MPC_THR_HOVER + u * ((MPC_THR_HOVER - MANTHR_MIN) if u < 0 else (THR_MAX - MPC_THR_HOVER))
    return hover_thrust_n * t / MPC_THR_HOVER


def stabilized_tilt(s: Sticks, tilt_max_rad: float) -> tuple[float, float, float]:
    """PX4's mc_att_control (generate_attitude_setpoint): the roll/pitch sticks, limited to unit length, as an
    axis-angle tilt of up to MPC_MAN_TILT_MAX → (roll, pitch, yaw offset) in FLU/NWU (pitch forward: nose down,
    +θ in FLU; the axis angle's own yaw is added to the yaw target, as PX4 adds it)."""
    vx, vy = s.roll, -s.pitch  # FRD axis-angle about x (roll) and y (pitch)
    n = math.hypot(vx, vy)
    if n > 1.0:
        vx, vy = vx / n, vy / n
    vx, vy = vx * tilt_max_rad, vy * tilt_max_rad
    angle = math.hypot(vx, vy)
    if angle == 0.0:
        return 0.0, 0.0, 0.0
    k = math.sin(0.5 * angle) / angle
    roll, pitch_frd, yaw_frd = quat_to_euler((math.cos(0.5 * angle), vx * k, vy * k, 0.0))
    return roll, -pitch_frd, -yaw_frd


def altitude_tilt(s: Sticks, tilt_max_rad: float) -> tuple[float, float]:
    """PX4's ALTCTL (StickTiltXY): the sticks, limited to unit length, ask a horizontal acceleration of up to
    tan(MPC_MAN_TILT_MAX)·g in the heading frame, flown as the tilt of the thrust vector that gives it → (roll,
    pitch) in FLU/NWU."""
    fwd, right = s.pitch, s.roll
    n = math.hypot(fwd, right)
    if n > 1.0:
        fwd, right = fwd / n, right / n
    k = math.tan(tilt_max_rad)
    f, r = fwd * k, right * k  # accelerations over g
    norm = math.sqrt(f * f + r * r + 1.0)
    return math.asin(r / norm), math.atan2(f, 1.0)


class AttitudeSticks:
    """ALTCTL (`hold_altitude`: throttle → climb rate, the altitude law holds it) or STABILIZED (throttle →
    collective thrust); roll/pitch → tilt; yaw → yaw rate. Stepped at the commander's rate."""

    def __init__(self, here: tuple, velocity: tuple, yaw_rad: float, hold_altitude: bool):
        self.axes = PositionSticks(here, velocity, yaw_rad)  # its vertical and yaw laws are ALTCTL's too
        self.hold_altitude = hold_altitude

    def step(self, t: float, dt: float, s: Sticks, here: tuple, lim: StickLimits, tilt_max_deg: float,
             hover_thrust_n: float) -> AttitudePoint:
        a = self.axes
        tilt = math.radians(tilt_max_deg)
        if self.hold_altitude:
            a._vertical(dt, s, here, lim)
            a._yaw(dt, s, lim)
            roll, pitch = altitude_tilt(s, tilt)
            return AttitudePoint(t, here[0], here[1], a.z, a.vz, a.az, a.yaw, a.yaw_rate, roll, pitch, None)
        # STABILIZED: the raw yaw stick at MPC_MAN_Y_MAX (mc_att_control), the thrust from the throttle
        a.yaw_rate = -math.radians(lim.yaw_rate_max_dps) * max(-1.0, min(1.0, s.yaw))
        a.yaw = wrap_pi(a.yaw + a.yaw_rate * dt)
        roll, pitch, dyaw = stabilized_tilt(s, tilt)
        return AttitudePoint(t, here[0], here[1], here[2], 0.0, 0.0, wrap_pi(a.yaw + dyaw), a.yaw_rate, roll, pitch,
                             throttle_thrust(s.throttle, hover_thrust_n))
