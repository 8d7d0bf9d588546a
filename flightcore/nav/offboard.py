"""Offboard setpoints (SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SET_ATTITUDE_TARGET) as a reference the
controllers track.

PX4's rules: setpoints must already be streaming before OFFBOARD is entered, and a stream that stops for
COM_OF_LOSS_T is a failsafe. Position, velocity, acceleration, yaw and yaw rate are each used or ignored by
the type_mask; velocity without position integrates the position reference from where the vehicle was.
A non-finite or out-of-range field rejects the whole setpoint.

An attitude target (SET_ATTITUDE_TARGET) is an `AttitudeSetpoint`, flown as an AttitudeReference straight by the
attitude loop (docs/control.md, "Attitude targets"): a quaternion, or body rates integrated into the attitude
they turn the vehicle to, with a normalised thrust mapped to newtons as PX4's position controller maps it
(thrust MPC_THR_HOVER holds the weight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightcore.control.types import AttitudeReference, Reference
from flightmath.frames import (
    body_rates_to_euler_rates,
    euler_to_quat,
    frd_to_flu,
    ned_to_nwu,
    quat_multiply,
    quat_ned_to_nwu,
    quat_to_euler,
    yaw_ned_to_nwu,
)

IGNORE_POS, IGNORE_VEL, IGNORE_ACC = 0b111, 0b111 << 3, 0b111 << 6
FORCE = 1 << 9
IGNORE_YAW, IGNORE_YAW_RATE = 1 << 10, 1 << 11
MAX_DISTANCE_M = 10_000.0
MAX_SPEED_MPS = 30.0
MAX_ACC_MPS2 = 30.0
# SET_ATTITUDE_TARGET's type_mask (ATTITUDE_TARGET_TYPEMASK_*)
IGNORE_ROLL_RATE, IGNORE_PITCH_RATE, IGNORE_YAW_RATE_BODY = 1, 2, 4
THRUST_BODY_SET, IGNORE_THRUST, IGNORE_ATTITUDE = 1 << 5, 1 << 6, 1 << 7
QUAT_NORM_TOLERANCE = 1e-3  # |‖q‖ − 1| beyond this is refused (float32 on the wire rounds at ~1e-7)
MAX_BODY_RATE_RADPS = 20.0  # beyond any multicopter's MC_*RATE_MAX (PX4: at most 1800°/s ≈ 31 rad/s)
MPC_THR_HOVER = 0.5  # PX4's default hover thrust: the normalised thrust that holds the vehicle's weight


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One setpoint in NWU; None where the type_mask says ignore."""

    t_s: float
    position: tuple | None
    velocity: tuple | None
    acceleration: tuple | None
    yaw_rad: float | None
    yaw_rate_radps: float | None


def setpoint_from_ned(t_s: float, type_mask: int, pos_ned, vel_ned, acc_ned, yaw_ned, yaw_rate_ned):
    """→ (Setpoint, "") or (None, reason). Only the fields the mask keeps are checked."""
    def used(mask):
        return not (type_mask & mask) == mask

    pos = ned_to_nwu(pos_ned) if used(IGNORE_POS) else None
    vel = ned_to_nwu(vel_ned) if used(IGNORE_VEL) else None
    acc = ned_to_nwu(acc_ned) if used(IGNORE_ACC) and not type_mask & FORCE else None
    yaw = yaw_ned_to_nwu(yaw_ned) if not type_mask & IGNORE_YAW else None
    rate = yaw_ned_to_nwu(yaw_rate_ned) if not type_mask & IGNORE_YAW_RATE else None
    if pos is None and vel is None and acc is None:
        return None, "offboard setpoint ignores position, velocity and acceleration"
    for name, v, limit in (("position", pos, MAX_DISTANCE_M), ("velocity", vel, MAX_SPEED_MPS),
                           ("acceleration", acc, MAX_ACC_MPS2)):
        if v is not None and not all(math.isfinite(c) and abs(c) <= limit for c in v):
            return None, f"offboard {name} {v} is not finite or beyond {limit:g}"
    for name, v in (("yaw", yaw), ("yaw rate", rate)):
        if v is not None and not (math.isfinite(v) and abs(v) <= 100.0):
            return None, f"offboard {name} {v} is not finite"
    return Setpoint(t_s, pos, vel, acc, yaw, rate), ""


class OffboardReference:
    """The latest setpoint as a Reference at time t (a trajectory object for the commander)."""

    def __init__(self, sp: Setpoint, here: tuple, yaw_now: float):
        self.sp = sp
        self.origin = here if sp.position is None else sp.position
        self.yaw0 = yaw_now if sp.yaw_rad is None else sp.yaw_rad

    def at(self, t: float) -> Reference:
        sp = self.sp
        dt = max(0.0, t - sp.t_s)
        vel = sp.velocity or (0.0, 0.0, 0.0)
        acc = sp.acceleration or (0.0, 0.0, 0.0)
        if sp.position is None:  # velocity control: the position reference moves with it
            pos = tuple(o + v * dt for o, v in zip(self.origin, vel, strict=True))
        else:
            pos = sp.position
        rate = sp.yaw_rate_radps or 0.0
        yaw = self.yaw0 + (rate * dt if sp.yaw_rad is None else 0.0)
        return Reference(*pos, *vel, *acc, yaw, rate if sp.yaw_rad is None else 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """One SET_ATTITUDE_TARGET in NWU/FLU: an attitude (unit quaternion body→world) or, with `quat` None, body
    rates; `thrust` normalised in [0, 1]."""

    t_s: float
    quat: tuple | None
    body_rates_radps: tuple  # (P, Q, R) FLU: the target without `quat`; with it, only R is used (feed-forward)
    thrust: float


def attitude_setpoint_from_frd(t_s: float, type_mask: int, q_ned, roll_rate, pitch_rate, yaw_rate, thrust):
    """→ (AttitudeSetpoint, "") or (None, reason), by PX4's reading of the type_mask (mavlink_receiver.cpp,
    handle_message_set_attitude_target): the attitude unless ignored; else body rates when roll and pitch rates
    are both used (an ignored yaw rate is 0); else nothing to fly. Refused where PX4 would fly something odd:
    a thrust it ignores (PX4 flies zero thrust), thrust_body (the message's extension; this vehicle reads only
    `thrust`), a quaternion off unit length (PX4 normalises any), a value not finite or out of range."""
    if type_mask & THRUST_BODY_SET:
        return None, "offboard attitude: thrust_body is not supported (send thrust)"
    if type_mask & IGNORE_THRUST:
        return None, "offboard attitude: the thrust is ignored (PX4 would fly zero thrust)"
    if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        return None, f"offboard attitude: thrust {thrust} is not in [0, 1]"
    use_attitude = not type_mask & IGNORE_ATTITUDE
    if not use_attitude and type_mask & (IGNORE_ROLL_RATE | IGNORE_PITCH_RATE):
        return None, "offboard attitude: ignores the attitude and the roll/pitch rates"
    rates = (0.0 if type_mask & IGNORE_ROLL_RATE else roll_rate, 0.0 if type_mask & IGNORE_PITCH_RATE else pitch_rate,
             0.0 if type_mask & IGNORE_YAW_RATE_BODY else yaw_rate)
    if not all(math.isfinite(r) and abs(r) <= MAX_BODY_RATE_RADPS for r in rates):
        return None, f"offboard attitude: body rates {rates} are not finite or beyond {MAX_BODY_RATE_RADPS:g} rad/s"
    quat = None
    if use_attitude:
        norm = math.sqrt(sum(c * c for c in q_ned)) if all(math.isfinite(c) for c in q_ned) else math.nan
        if not abs(norm - 1.0) <= QUAT_NORM_TOLERANCE:
            return None, f"offboard attitude: quaternion norm {norm:.4g} is not 1 (±{QUAT_NORM_TOLERANCE:g})"
        quat = quat_ned_to_nwu(tuple(c / norm for c in q_ned))
    return AttitudeSetpoint(t_s, quat, frd_to_flu(rates), thrust), ""


class OffboardAttitudeReference:
    """An attitude setpoint as an AttitudeReference at time t. A quaternion is one constant reference (made once:
    no work per tick); body rates turn the attitude from `q0_nwu` (where the last reference had it, so a stream of
    rate setpoints integrates without a seam) at the constant body rates: q(t) = q0 ⊗ exp(½·ω·(t − t0))."""

    def __init__(self, sp: AttitudeSetpoint, here: tuple, q0_nwu: tuple, hover_thrust_n: float):
        self.sp = sp
        self.q0 = q0_nwu
        x, y, z = here
        self._head = (x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.thrust_n = hover_thrust_n * sp.thrust / MPC_THR_HOVER
        self._fixed = None
        if sp.quat is not None:
            roll, pitch, yaw = quat_to_euler(sp.quat)
            self._fixed = AttitudeReference(*self._head, yaw, sp.body_rates_radps[2], 0.0, roll, pitch,
                                            self.thrust_n, None)

    def quat_at(self, t: float) -> tuple:
        if self.sp.quat is not None:
            return self.sp.quat
        p, q, r = self.sp.body_rates_radps
        w = math.sqrt(p * p + q * q + r * r)
        if w == 0.0:
            return self.q0
        half = 0.5 * w * max(0.0, t - self.sp.t_s)
        k = math.sin(half) / w
        return quat_multiply(self.q0, (math.cos(half), p * k, q * k, r * k))

    def at(self, t: float) -> AttitudeReference:
        if self._fixed is not None:
            return self._fixed
        roll, pitch, yaw = quat_to_euler(self.quat_at(t))
        rates = self.sp.body_rates_radps
        yaw_rate = body_rates_to_euler_rates(roll, pitch, *rates)[2]
        return AttitudeReference(*self._head, yaw, yaw_rate, 0.0, roll, pitch, self.thrust_n, rates)


def offboard_reference(sp, previous, here: tuple, attitude_now: tuple, hover_thrust_n: float):
    """The reference a new offboard setpoint flies: OffboardReference for a position/velocity/acceleration one,
    OffboardAttitudeReference for an attitude target (body rates continue the attitude of the `previous`
    reference where it was one, at the new setpoint's time, else start at the vehicle's `attitude_now`
    (roll, pitch, yaw))."""
    if type(sp) is not AttitudeSetpoint:
        return OffboardReference(sp, here, attitude_now[2])
    if isinstance(previous, OffboardAttitudeReference):
        q0 = previous.quat_at(sp.t_s)
    else:
        q0 = euler_to_quat(*attitude_now)
    return OffboardAttitudeReference(sp, here, q0, hover_thrust_n)
