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
    euler_to_matrix,
    euler_to_quat,
    frd_to_flu,
    ned_to_nwu,
    quat_multiply,
    quat_ned_to_nwu,
    quat_to_euler,
    rotate,
    yaw_ned_to_nwu,
)
from flightmath.state import MeasuredState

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
    free_axes: tuple = ()  # position axes (0 x, 1 y, 2 z) the mask ignores: there `position` is where the vehicle
    # was, and the axis flies the velocity from it (PX4 sets the component NaN: not position-controlled)


def setpoint_from_ned(t_s: float, type_mask: int, pos_ned, vel_ned, acc_ned, yaw_ned, yaw_rate_ned, here=None):
    """A setpoint in MAV_FRAME_LOCAL_NED (or a global one made local) → (Setpoint, "") or (None, reason). A vector
    is used unless all three of its components are ignored; as PX4's mavlink_receiver reads LOCAL_NED, each ignored
    component of a used vector is left uncontrolled: a position axis flies the velocity from where the vehicle is
    (`here`, its MeasuredState: e.g. x, y held with z by vz), an ignored velocity or acceleration component is no
    feed-forward (0). Only the fields the mask keeps are checked."""
    def used(mask):
        return not (type_mask & mask) == mask

    pos = ned_to_nwu(pos_ned) if used(IGNORE_POS) else None
    free = tuple(i for i in range(3) if type_mask & (1 << i)) if pos is not None else ()
    if free:
        if here is None:
            return None, "offboard position with ignored components: no state estimate yet"
        now = (here.x_m, here.y_m, here.z_m)
        pos = tuple(now[i] if i in free else pos[i] for i in range(3))
    return _checked(t_s, type_mask, pos, _masked(vel_ned, type_mask >> 3) if used(IGNORE_VEL) else None,
                    _masked(acc_ned, type_mask >> 6) if used(IGNORE_ACC) else None, yaw_ned, yaw_rate_ned, free)


def _masked(v_ned, bits: int) -> tuple:
    """A NED vector in NWU with the components its three mask bits ignore set to 0."""
    return ned_to_nwu(tuple(0.0 if bits & (1 << i) else c for i, c in enumerate(v_ned)))


# SET_POSITION_TARGET_LOCAL_NED's frames (MAV_FRAME_*). PX4 flies LOCAL_NED and BODY_NED only; the others are
# flown as the MAVLink spec defines them (docs/mavlink.md, "Offboard").
LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED, BODY_FRD, LOCAL_FRD = 1, 7, 8, 9, 12, 20
FRAME_NAMES = {LOCAL_NED: "LOCAL_NED", LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED", BODY_NED: "BODY_NED",
               BODY_OFFSET_NED: "BODY_OFFSET_NED", BODY_FRD: "BODY_FRD", LOCAL_FRD: "LOCAL_FRD"}
NOT_PX4_FRAMES = (LOCAL_OFFSET_NED, BODY_OFFSET_NED, BODY_FRD, LOCAL_FRD)


def setpoint_in_frame(t_s: float, frame: int, type_mask: int, pos, vel, acc, yaw_ned, yaw_rate_ned, here):
    """A SET_POSITION_TARGET_LOCAL_NED in any frame → (Setpoint in NWU, "") or (None, reason), converted once, on
    arrival, with `here` (the vehicle's MeasuredState then; None before the first estimate) for the frames that
    move or turn with the vehicle. Yaw and yaw rate are always a heading and a rate about NED's down axis, as
    PX4 reads them in BODY_NED.

    - LOCAL_NED: as is.
    - BODY_NED (PX4, mavlink_receiver.cpp handle_message_set_position_target_local_ned): velocity and
      acceleration are FRD, rotated by the vehicle's whole attitude; a vector is used only if none of its three
      components is ignored; the position is not used (PX4 sets it NaN: a position-only BODY_NED is invalid).
    - LOCAL_OFFSET_NED (spec): NED axes, the position an offset from where the vehicle is.
    - BODY_OFFSET_NED = BODY_FRD (spec): FRD axes of the vehicle's attitude, the position an offset from where the
      vehicle is.
    - LOCAL_FRD (spec): the forward axis the vehicle's heading in the horizontal plane, the origin the local one.
    """
    if frame == LOCAL_NED:
        return setpoint_from_ned(t_s, type_mask, pos, vel, acc, yaw_ned, yaw_rate_ned, here)
    name = FRAME_NAMES.get(frame)
    if name is None:
        return None, f"offboard frame {frame} is not supported"
    if here is None:
        return None, f"offboard frame {name}: no state estimate yet"
    if frame == LOCAL_OFFSET_NED:
        rot = None
    elif frame == LOCAL_FRD:
        rot = euler_to_matrix(0.0, 0.0, here.yaw_rad)
    else:
        rot = euler_to_matrix(here.roll_rad, here.pitch_rad, here.yaw_rad)

    def world(v):  # NED or FRD axes → NWU
        return ned_to_nwu(v) if rot is None else rotate(rot, frd_to_flu(v))

    if frame == BODY_NED:
        def used(mask):
            return not type_mask & mask
        p = None
        if not (used(IGNORE_VEL) or used(IGNORE_ACC)):
            return None, "offboard frame BODY_NED takes velocity or acceleration (PX4 does not use its position)"
    else:
        def used(mask):
            return not (type_mask & mask) == mask
        p = world(pos) if used(IGNORE_POS) else None
        if p is not None and frame != LOCAL_FRD:  # an offset from where the vehicle is
            p = (here.x_m + p[0], here.y_m + p[1], here.z_m + p[2])
    return _checked(t_s, type_mask, p, world(vel) if used(IGNORE_VEL) else None,
                    world(acc) if used(IGNORE_ACC) else None, yaw_ned, yaw_rate_ned)


def _checked(t_s: float, type_mask: int, pos, vel, acc, yaw_ned, yaw_rate_ned, free_axes: tuple = ()):
    """NWU vectors (None: ignored) and the mask's yaw fields → (Setpoint, "") or (None, reason)."""
    yaw = yaw_ned_to_nwu(yaw_ned) if not type_mask & IGNORE_YAW else None
    rate = yaw_ned_to_nwu(yaw_rate_ned) if not type_mask & IGNORE_YAW_RATE else None
    if pos is None and vel is None and acc is None:
        return None, "offboard setpoint ignores position, velocity and acceleration"
    if acc is not None and type_mask & FORCE:  # PX4: "SET_POSITION_TARGET_LOCAL_NED force not supported"
        return None, "offboard force setpoints are not supported"
    for name, v, limit in (("position", pos, MAX_DISTANCE_M), ("velocity", vel, MAX_SPEED_MPS),
                           ("acceleration", acc, MAX_ACC_MPS2)):
        if v is not None and not all(math.isfinite(c) and abs(c) <= limit for c in v):
            return None, f"offboard {name} {v} is not finite or beyond {limit:g}"
    for name, v in (("yaw", yaw), ("yaw rate", rate)):
        if v is not None and not (math.isfinite(v) and abs(v) <= 100.0):
            return None, f"offboard {name} {v} is not finite"
    return Setpoint(t_s, pos, vel, acc, yaw, rate, free_axes), ""


class OffboardReference:
    """The latest setpoint as a Reference at time t (a trajectory object for the commander)."""

    def __init__(self, sp: Setpoint, here: tuple, yaw_now: float, velocity_now: tuple = (0.0, 0.0, 0.0)):
        self.sp = sp
        self.origin = here if sp.position is None else sp.position
        self.yaw0 = yaw_now if sp.yaw_rad is None else sp.yaw_rad
        # Acceleration alone (PX4 then controls neither position nor velocity): both integrate it from the
        # vehicle's, so the reference is the trajectory that acceleration flies.
        self.v0 = velocity_now if sp.position is None and sp.velocity is None else None

    def at(self, t: float) -> Reference:
        sp = self.sp
        dt = max(0.0, t - sp.t_s)
        vel = sp.velocity or (0.0, 0.0, 0.0)
        acc = sp.acceleration or (0.0, 0.0, 0.0)
        if self.v0 is not None:
            vel = tuple(v + a * dt for v, a in zip(self.v0, acc, strict=True))
            pos = tuple(o + (v + 0.5 * a * dt) * dt for o, v, a in zip(self.origin, self.v0, acc, strict=True))
        elif sp.position is None:  # velocity control: the position reference moves with it
            pos = tuple(o + v * dt for o, v in zip(self.origin, vel, strict=True))
        elif sp.free_axes:  # those axes fly the velocity from where the vehicle was
            pos = tuple(p + v * dt if i in sp.free_axes else p
                        for i, (p, v) in enumerate(zip(sp.position, vel, strict=True)))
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


def offboard_reference(sp, previous, here: tuple, state: MeasuredState, hover_thrust_n: float):
    """The reference a new offboard setpoint flies from `here` (NWU, on or above the ground) and the vehicle's
    `state`: OffboardReference for a position/velocity/acceleration one, OffboardAttitudeReference for an attitude
    target (body rates continue the attitude of the `previous` reference where it was one, at the new setpoint's
    time, else start at the vehicle's attitude)."""
    if type(sp) is not AttitudeSetpoint:
        return OffboardReference(sp, here, state.yaw_rad, (state.vx_nwu_mps, state.vy_nwu_mps, state.vz_nwu_mps))
    if isinstance(previous, OffboardAttitudeReference):
        q0 = previous.quat_at(sp.t_s)
    else:
        q0 = euler_to_quat(state.roll_rad, state.pitch_rad, state.yaw_rad)
    return OffboardAttitudeReference(sp, here, q0, hover_thrust_n)
