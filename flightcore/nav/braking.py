"""Braking to a stop from where the vehicle is and how it moves: the reference a mode switched to at speed flies
first (Hold, POSCTL, the start of a reposition or an orbit's approach), as PX4 does.

PX4 (navigator_main.cpp `preproject_stop_point`, loiter.cpp) puts a Hold's point where the vehicle can stop —
computeBrakingDistanceFromVelocity(v, MPC_JERK_AUTO, MPC_ACC_HOR, 0.6·MPC_JERK_AUTO) ahead along its course — and
FlightTaskAuto::activate resets its PositionSmoothing (a jerk-limited VelocitySmoothing per axis) with the last
setpoint's position, velocity and acceleration, so the setpoints brake from the motion flown, never from rest.

Here: per axis, a stop from (p0, v0, a0) to rest in constant-jerk pieces (|j| ≤ MPC_JERK_AUTO, |a| within
MPC_ACC_HOR horizontally, MPC_ACC_DOWN_MAX / MPC_ACC_UP_MAX vertically): position, velocity and acceleration
continuous (the NTSMC takes ÿ_ref), then it holds the stop point. The horizontal limits are shared between x and
y in proportion to the velocity, so both axes stop together on the course line (the norm stays within
MPC_ACC_HOR); an acceleration across the course (a turn's) is let go at a jerk in proportion to it, each axis
within its own limit (as PX4's per-axis smoothing). From v = 10 m/s the stop takes 4.1 s and 20.4 m:
v²/(2a) + v·a/(2j). A reposition's or an orbit's move (`Moving`) adds the stop to a line to the target.
Frames: NWU (x North, y West, z Up), SI units.
"""

from __future__ import annotations

import math

from flightcore.control.types import Reference
from flightcore.nav.mission_path import MPC_JERK_AUTO

__all__ = ["Braking", "Moving", "stop_pieces"]

_FLOOR = 1e-3  # a limit never reaches zero (an axis with nothing to stop keeps a finite, trivial profile)


def stop_pieces(v0: float, a0: float, acc: float, jerk: float) -> list[tuple[float, float]]:
    """(duration s, jerk m/s³) pieces that take velocity v0 and acceleration a0 to rest, |a| ≤ max(acc, |a0|) and
    |j| ≤ jerk: the jerk-limited S-curve (down to the peak deceleration, held, back to zero). A vehicle already
    decelerating harder than that can stop from, first lets go of it (a small reversal follows, as PX4's)."""
    if v0 < 0.0 or (v0 == 0.0 and a0 > 0.0):
        return [(d, -j) for d, j in stop_pieces(-v0, -a0, acc, jerk)]
    pieces = []
    if a0 < 0.0 and a0 * a0 > 2.0 * jerk * v0:  # decelerating too hard to stop with this jerk: let go first
        t = -a0 / jerk
        pieces.append((t, jerk))
        v0, a0 = v0 + a0 * t + 0.5 * jerk * t * t, 0.0  # ≤ 0 now
        return pieces + [(d, -j) for d, j in stop_pieces(-v0, 0.0, acc, jerk)] if v0 < -1e-9 else pieces
    peak = math.sqrt(jerk * v0 + 0.5 * a0 * a0)  # the deceleration peak of the two-piece stop
    hold = 0.0
    if peak > acc:
        peak = acc
        hold = (v0 + (a0 * a0 - 2.0 * acc * acc) / (2.0 * jerk)) / acc
    for d, j in (((a0 + peak) / jerk, -jerk), (max(hold, 0.0), 0.0), (peak / jerk, jerk)):
        if d > 1e-9:
            pieces.append((d, j))
    return pieces


def _knots(p: float, v: float, a: float, t0: float, pieces) -> tuple:
    """(t_start, p, v, a, j) at the start of each piece, and the rest state (p) after the last."""
    out = []
    t = t0
    for d, j in pieces:
        out.append((t, p, v, a, j))
        p, v, a = p + v * d + 0.5 * a * d * d + j * d * d * d / 6.0, v + a * d + 0.5 * j * d * d, a + j * d
        t += d
    return tuple(out), p, t


class Braking:
    """Stop from `here` (NWU m) moving at `velocity` (m/s) with acceleration `acceleration` (m/s²) at time t0, then
    hold the stop point with heading `yaw_rad`. `end_s`: when it is at rest; `stop_point`: where."""

    __slots__ = ("t0", "end_s", "stop_point", "yaw_rad", "_axes", "_rest")

    def __init__(self, here, velocity, acceleration, t0: float, yaw_rad: float, acc_hor_mps2: float = 3.0,
                 acc_up_mps2: float = 4.0, acc_down_mps2: float = 3.0, jerk_mps3: float = MPC_JERK_AUTO):
        vx, vy, vz = velocity
        ax, ay, az = acceleration
        speed = math.hypot(vx, vy)
        shares = (abs(vx) / speed, abs(vy) / speed) if speed > 1e-6 else (0.7071, 0.7071)
        # an acceleration across the course (a turn's centripetal one) is let go at a jerk in proportion to it
        limits = [(max(acc_hor_mps2 * s, abs(a), _FLOOR), jerk_mps3 * max(s, min(abs(a) / acc_hor_mps2, 1.0), 0.1))
                  for s, a in zip(shares, (ax, ay), strict=True)]
        limits.append((acc_down_mps2 if vz > 0.0 else acc_up_mps2, jerk_mps3))  # braking a climb is easing off
        axes, stop, end = [], [], t0
        for p, v, a, (acc, jerk) in zip(here, velocity, (ax, ay, az), limits, strict=True):
            knots, p_end, t_end = _knots(p, v, a, t0, stop_pieces(v, a, acc, jerk))
            axes.append((knots, p_end, t_end))
            stop.append(p_end)
            end = max(end, t_end)
        self.t0, self.end_s, self.yaw_rad = t0, end, yaw_rad
        self.stop_point = tuple(stop)
        self._axes = tuple(axes)
        self._rest = Reference(*stop, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rad, 0.0, 0.0)

    def at(self, t: float) -> Reference:
        if t >= self.end_s:
            return self._rest
        pva = []
        for knots, p_end, t_end in self._axes:
            if t >= t_end or not knots:  # this axis has stopped (another may still be braking)
                pva += (p_end, 0.0, 0.0)
                continue
            ts, p, v, a, j = knots[0]
            for k in knots[1:]:  # at most four pieces
                if t < k[0]:
                    break
                ts, p, v, a, j = k
            d = max(t - ts, 0.0)
            pva += (p + v * d + 0.5 * a * d * d + j * d * d * d / 6.0, v + a * d + 0.5 * j * d * d, a + j * d)
        x, vx, ax, y, vy, ay, z, vz, az = pva
        return Reference(x, y, z, vx, vy, vz, ax, ay, az, self.yaw_rad, 0.0, 0.0)


class Moving:
    """A move to a point that starts from the motion flown now (PX4's reposition from the current velocity): the
    stop `brake` and a minimum-jerk `line` (flightcore.control.trajectories.Transition) from the brake's start to
    the target shifted back by the stop's run, added up — it starts at the vehicle's position, velocity and
    acceleration and ends at rest at the target. A target behind the motion is flown to once stopped (the line
    begins as the brake ends), as PX4 cannot turn round without stopping. Yaw is the line's."""

    __slots__ = ("brake", "line", "t0", "duration", "_origin")

    def __init__(self, brake: Braking, line):
        self.brake, self.line = brake, line
        self.t0 = brake.t0
        self.duration = max(brake.end_s, line.t0 + line.duration) - self.t0
        self._origin = brake.at(brake.t0)[:3]

    def at(self, t: float) -> Reference:
        b, ln = self.brake.at(t), self.line.at(t)
        ox, oy, oz = self._origin
        return Reference(b.x_m + ln.x_m - ox, b.y_m + ln.y_m - oy, b.z_m + ln.z_m - oz,
                         b.vx_mps + ln.vx_mps, b.vy_mps + ln.vy_mps, b.vz_mps + ln.vz_mps,
                         b.ax_mps2 + ln.ax_mps2, b.ay_mps2 + ln.ay_mps2, b.az_mps2 + ln.az_mps2,
                         ln.yaw_rad, ln.yaw_rate_radps, ln.yaw_acc_radps2)


def brake_from(here, velocity, acceleration, t0: float, yaw_rad: float, settings) -> Braking:
    """The stop within the limits of `settings` (FlightSettings: MPC_ACC_HOR, MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX,
    MPC_JERK_AUTO)."""
    return Braking(here, velocity, acceleration, t0, yaw_rad, settings.acc_hor_mps2, settings.acc_up_mps2,
                   settings.acc_down_mps2, settings.jerk_auto_mps3)


def move_from(brake: Braking, target, speed_mps: float, climb_mps: float, yaw_end_rad: float | None = None):
    """The move from the brake's start (its motion) to `target` (NWU m), ending at rest there (see `Moving`): the
    line at `speed_mps` within the climb speed and MPC_ACC_HOR (flightcore.nav.orbit.line_speed)."""
    from flightcore.control.trajectories import Transition  # (kept local: the orbit imports this module)
    from flightcore.nav.orbit import line_speed

    start = brake.at(brake.t0)
    p0, v0 = (start.x_m, start.y_m, start.z_m), (start.vx_mps, start.vy_mps, start.vz_mps)
    shifted = tuple(g - (s - p) for g, s, p in zip(target, brake.stop_point, p0, strict=True))
    ahead = sum((g - p) * v for g, p, v in zip(target, p0, v0, strict=True)) > 0.0
    length, climb = math.dist(p0, shifted), abs(shifted[2] - p0[2])
    speed = line_speed(length, climb, speed_mps, climb_mps)
    line = Transition.at_speed(p0, shifted, brake.t0 if ahead else brake.end_s, speed, brake.yaw_rad, yaw_end_rad)
    return Moving(brake, line)
