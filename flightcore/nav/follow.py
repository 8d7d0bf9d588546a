"""Follow-me: PX4's follow-target mode (AUTO.FOLLOW_TARGET) as a reference, pure, on the commander's clock.

PX4: src/modules/flight_mode_manager/tasks/AutoFollowTarget/FlightTaskAutoFollowTarget.cpp, its TargetEstimator
and follow_target_params.yaml. FOLLOW_TARGET messages give the target's position (and, when est_capabilities says
so, its velocity); the vehicle
- estimates the target (`TargetTrack`: each fix blended into the prediction with FLW_TGT_RS, PX4's
  "responsiveness": 0 takes the fix as it is, towards 1 trusts the prediction more) and smooths it with PX4's
  second-order reference model (ω = 1 rad/s, ζ = 0.7071) into a kinematically feasible target;
- takes the target's course from its smoothed velocity (frozen below 1 m/s) and stands at FLW_TGT_DST metres from
  it at FLW_TGT_FA degrees from that course (0 in front, 90 to its right, 180 behind, clockwise as PX4), the orbit
  angle turned there at no more than FLW_TGT_MAX_VEL / FLW_TGT_DST rad/s;
- at FLW_TGT_HT above home (FLW_TGT_ALT_M 0 and 1: the ground is flat here) or above the target (2: 3-D);
  horizontally only once within 3 m of that height (PX4's ALT_ACCEPTANCE_THRESHOLD), climbing first;
- flies the target's velocity as feed-forward and points its nose at the target (farther than 1 m).
Target lost (no fix for 3 s, PX4's GNSS_MESSAGE_STALE_TIMEOUT_MS) or never seen: it stops and holds where it is,
still in AUTO.FOLLOW_TARGET, and follows again at the next fix — as PX4's flight task does.
Everything is NWU inside: FLW_TGT_FA's clockwise angle is a negative NWU angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from flightcore.nav.sticks import CENTRED, PositionSticks, StickLimits, StickPoint
from flightmath.frames import wrap_pi

STALE_S = 3.0  # TargetEstimator: GNSS_MESSAGE_STALE_TIMEOUT_MS
POSE_FILTER_OMEGA = 1.0  # rad/s, TARGET_POSE_FILTER_NATURAL_FREQUENCY
POSE_FILTER_ZETA = 0.7071
POSE_FILTER_RESET_S = 1.5  # TARGET_ESTIMATOR_TIMEOUT_US: a gap this long restarts the smoothing at the fix
COURSE_MIN_SPEED_MPS = 1.0  # TARGET_VELOCITY_DEADZONE_FOR_ORIENTATION_TRACKING
ALT_ACCEPTANCE_M = 3.0  # ALT_ACCEPTANCE_THRESHOLD
YAW_MIN_DISTANCE_M = 1.0  # MINIMUM_DISTANCE_TO_TARGET_FOR_YAW_CONTROL
YAW_RATE_MAX = 0.8  # rad/s, as the mission's ROI turn (MPC_YAWRAUTO_MAX-like)


class TargetFix(NamedTuple):
    """One FOLLOW_TARGET, in NWU metres from home: when it was heard, where, and its velocity if it gave one."""

    t_s: float
    position: tuple
    velocity: tuple | None


@dataclass(frozen=True, slots=True)
class FollowSettings:
    height_m: float = 8.0  # FLW_TGT_HT
    distance_m: float = 8.0  # FLW_TGT_DST
    angle_deg: float = 180.0  # FLW_TGT_FA
    responsiveness: float = 0.1  # FLW_TGT_RS
    altitude_mode: int = 0  # FLW_TGT_ALT_M: 0 2-D, 1 2-D + terrain, 2 3-D
    max_tangential_mps: float = 5.0  # FLW_TGT_MAX_VEL
    max_speed_mps: float = 12.0  # MPC_XY_VEL_MAX, PX4's position control limit
    acc_hor_mps2: float = 3.0  # MPC_ACC_HOR


class TargetTrack:
    """The target estimate: fixes blended into a constant-velocity prediction (FLW_TGT_RS)."""

    def __init__(self):
        self.fix: TargetFix | None = None  # the last one taken
        self.pos: list | None = None
        self.vel = [0.0, 0.0, 0.0]
        self.t = 0.0

    def take(self, fix: TargetFix, rs: float) -> None:
        if self.pos is None or fix.t_s - self.t > STALE_S:
            self.pos, self.vel = list(fix.position), list(fix.velocity or (0.0, 0.0, 0.0))
        else:
            dt = max(fix.t_s - self.t, 1e-3)
            pred = [p + v * dt for p, v in zip(self.pos, self.vel, strict=True)]
            new = [rs * q + (1.0 - rs) * m for q, m in zip(pred, fix.position, strict=True)]
            if fix.velocity is not None:
                vel = [rs * v + (1.0 - rs) * m for v, m in zip(self.vel, fix.velocity, strict=True)]
            else:  # PX4's estimator differentiates the fixes when no velocity comes
                vel = [rs * v + (1.0 - rs) * (n - p) / dt for v, n, p in zip(self.vel, new, self.pos, strict=True)]
            self.pos, self.vel = new, vel
        self.fix, self.t = fix, fix.t_s

    def valid(self, t: float) -> bool:
        return self.fix is not None and t - self.fix.t_s <= STALE_S

    def predicted(self, t: float) -> tuple:
        dt = max(0.0, t - self.t)
        return tuple(p + v * dt for p, v in zip(self.pos, self.vel, strict=True))


class FollowTarget:
    """AUTO.FOLLOW_TARGET's reference, stepped at the commander's rate."""

    def __init__(self, track: TargetTrack, here: tuple, yaw_rad: float, home_z_m: float):
        self.track = track  # the commander's: fixes heard before the mode was entered count too
        self.home_z = home_z_m
        self.last = StickPoint(0.0, here[0], here[1], here[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rad, 0.0)
        self.brake: PositionSticks | None = PositionSticks(here, (0.0, 0.0, 0.0), yaw_rad)  # no target: hold
        self.filt_p: list | None = None  # the second-order reference model of the target
        self.filt_v = [0.0, 0.0, 0.0]
        self.course = 0.0  # the target's course (NWU), frozen below COURSE_MIN_SPEED_MPS
        self.orbit: float | None = None  # the orbit angle now (NWU, from the target to the vehicle)
        self.yaw = yaw_rad
        self._last_fix_t: float | None = None

    def step(self, t: float, dt: float, here: tuple, yaw_now: float, fs: FollowSettings) -> StickPoint:
        """The reference from t on (carried on at its velocity until the next step); `here`: the vehicle (NWU)."""
        tr = self.track
        if not tr.valid(t):  # no target (yet, or for 3 s): brake and hold, as PX4's centred sticks do
            if self.brake is None:
                r = self.last.at(t)
                self.brake = PositionSticks((r.x_m, r.y_m, r.z_m), (r.vx_mps, r.vy_mps, r.vz_mps), r.yaw_rad)
                self.filt_p = None
            return self.brake.step(t, dt, CENTRED, here, StickLimits())
        self.brake = None
        meas = tr.predicted(t)
        gap = 0.0 if self._last_fix_t is None else tr.fix.t_s - self._last_fix_t
        if self.filt_p is None or gap > POSE_FILTER_RESET_S:
            self.filt_p, self.filt_v = list(meas), list(tr.vel)
        self._last_fix_t = tr.fix.t_s
        w, z = POSE_FILTER_OMEGA, POSE_FILTER_ZETA
        acc = [w * w * (meas[i] - self.filt_p[i]) + 2.0 * z * w * (tr.vel[i] - self.filt_v[i]) for i in range(3)]
        # PX4's SecondOrderReferenceModel, rate fed forward; its output goes through PX4's position control, which
        # keeps the flight within MPC_ACC_HOR and MPC_XY_VEL_MAX: here the reference itself is kept within them (else
        # a target fix 1 km away was chased at 140 m/s and overflown by a kilometre).
        _clip_xy(acc, fs.acc_hor_mps2)
        for i in range(3):
            self.filt_v[i] += acc[i] * dt
        _clip_xy(self.filt_v, fs.max_speed_mps)
        for i in range(3):
            self.filt_p[i] += self.filt_v[i] * dt
        tp, tv = self.filt_p, self.filt_v
        if math.hypot(tv[0], tv[1]) >= COURSE_MIN_SPEED_MPS:
            self.course = math.atan2(tv[1], tv[0])
        want = wrap_pi(self.course - math.radians(fs.angle_deg))  # FLW_TGT_FA is clockwise
        if self.orbit is None:
            self.orbit = math.atan2(here[1] - tp[1], here[0] - tp[0])
        err = wrap_pi(want - self.orbit)
        max_step = fs.max_tangential_mps / max(fs.distance_m, 1e-3) * dt
        orbit_rate = 0.0
        if abs(err) <= max_step:
            self.orbit = want
        else:
            self.orbit = wrap_pi(self.orbit + math.copysign(max_step, err))
            orbit_rate = math.copysign(max_step, err) / dt
        d = fs.distance_m
        c, s = math.cos(self.orbit), math.sin(self.orbit)
        x, y = tp[0] + d * c, tp[1] + d * s
        vx, vy = tv[0] - d * s * orbit_rate, tv[1] + d * c * orbit_rate
        if fs.altitude_mode == 2:
            z_sp, vz = tp[2] + fs.height_m, tv[2]
        else:
            z_sp, vz = self.home_z + fs.height_m, 0.0
        if abs(z_sp - here[2]) >= ALT_ACCEPTANCE_M:  # climb (or sink) to the follow height first
            x, y, vx, vy, vz = here[0], here[1], 0.0, 0.0, 0.0
        yaw_rate = 0.0
        if math.hypot(tp[0] - here[0], tp[1] - here[1]) > YAW_MIN_DISTANCE_M:
            # Turned toward the target at no more than YAW_RATE_MAX, its rate fed forward: a bearing stepped by up to
            # 180° (the target turning back) let NTSMC's yaw lag past 90°, where its tilt (formed in the reference's
            # yaw frame) pushes the wrong way: it flew off at 60 m/s. PX4's attitude control puts tilt before yaw.
            err = wrap_pi(math.atan2(tp[1] - here[1], tp[0] - here[0]) - self.yaw)
            step = max(-YAW_RATE_MAX * dt, min(YAW_RATE_MAX * dt, err))
            self.yaw, yaw_rate = wrap_pi(self.yaw + step), step / dt
        self.last = StickPoint(t, x, y, z_sp, vx, vy, vz, 0.0, 0.0, 0.0, self.yaw, yaw_rate)
        return self.last


def _clip_xy(v: list, limit: float) -> None:
    n = math.hypot(v[0], v[1])
    if n > limit:
        v[0], v[1] = v[0] * limit / n, v[1] * limit / n


def follow_settings(s) -> FollowSettings:
    """The FLW_TGT_* values of a FlightSettings record (flightcore.nav.settings)."""
    return FollowSettings(s.follow_height_m, s.follow_distance_m, s.follow_angle_deg, s.follow_responsiveness,
                          int(s.follow_altitude_mode), s.follow_max_vel_mps, acc_hor_mps2=s.acc_hor_mps2)
