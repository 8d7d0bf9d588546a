"""The path a mission flies between waypoints, as PX4 flies it: straight legs joined by smooth turns inside the
acceptance radius, at a corner speed that depends on the turn angle (docs/control.md, "Mission paths").

PX4 (src/lib/motion_planning/TrajectoryConstraints.hpp, computeStartXYSpeedFromWaypoints, used by
flight_mode_manager/tasks/Auto/FlightTaskAuto.cpp `_getMaxXYSpeed`) joins the two legs at a waypoint with a circle
tangent to both lines where they cross the acceptance radius r, flown at the centripetal acceleration
MPC_XY_TRAJ_P·MPC_ACC_HOR: with α the angle between (waypoint − previous) and (waypoint − next) — π straight on,
0 a full reversal — the speed in the turn is √(a·r·tan(α/2)), and no more than what still lets the vehicle stop at
the next waypoint (computeMaxSpeedFromDistance with MPC_JERK_AUTO, MPC_ACC_HOR) and MPC_XY_CRUISE.

Here a leg is a sequence of segments, each exact in position, velocity and acceleration (the NTSMC takes ÿ_ref):

* `Line`: along a straight line from speed v0 to a peak and down to v1. Each speed change is the quintic
  smoothstep v = v0 + Δv·h(u), h = 10u³ − 15u⁴ + 6u⁵, over T = max(1.875·|Δv|/a_max, √(5.774·|Δv|/j_max)), so
  |acceleration| ≤ MPC_ACC_HOR and |jerk| ≤ MPC_JERK_AUTO, and acceleration is 0 at both ends.
* `Corner`: the quintic Hermite curve from (W − d·u_in, v_c·u_in, 0) to (W + d·u_out, v_c·u_out, 0) over
  T = 2d/v_c, d ≤ r: position, velocity and acceleration meet the lines on either side (C²), it passes
  0.19·d·|u_out − u_in| from W (inside the acceptance radius), and on a straight line it is the line itself.

`Path` strings the segments in time; after its last one it holds still (a stop) or keeps the last velocity (a
corner, until the next leg — which begins with that same corner — takes over).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightcore.control.types import Reference

# PX4's defaults (src/modules/mc_pos_control/multicopter_autonomous_params.c): FlightSettings may carry others.
MPC_ACC_HOR = 3.0  # m/s²
MPC_JERK_AUTO = 4.0  # m/s³
MPC_XY_TRAJ_P = 0.5  # share of MPC_ACC_HOR a turn may use
_H1_PEAK = 1.875  # max h'(u)
_H2_PEAK = 10.0 / math.sqrt(3.0)  # max |h''(u)|
MIN_CORNER_SPEED_MPS = 0.3  # slower than this, stopping at the waypoint is the better turn


def turn_speed(alpha_rad: float, accel: float, radius_m: float) -> float:
    """PX4's computeMaxSpeedInWaypoint: the speed on the circle tangent to both legs at distance r."""
    alpha = min(max(alpha_rad, 0.0), math.pi - 1e-6)
    return math.sqrt(accel * radius_m * math.tan(alpha / 2.0))


def stop_speed(jerk: float, accel: float, distance_m: float, final_mps: float = 0.0) -> float:
    """PX4's computeMaxSpeedFromDistance: the fastest speed from which the vehicle still gets down to `final_mps`
    within `distance_m`."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * max(distance_m, 0.0) - final_mps * final_mps
    return 0.5 * (-b + math.sqrt(b * b - 4.0 * c))


def ramp_time(dv: float, accel: float, jerk: float) -> float:
    """Duration of a smoothstep speed change of |dv| within the acceleration and jerk limits."""
    dv = abs(dv)
    return 0.0 if dv < 1e-9 else max(_H1_PEAK * dv / accel, math.sqrt(_H2_PEAK * dv / jerk))


def ramp_distance(v0: float, v1: float, accel: float, jerk: float) -> float:
    return 0.5 * (v0 + v1) * ramp_time(v1 - v0, accel, jerk)


def own_stop_speed(distance_m: float, accel: float, jerk: float) -> float:
    """The fastest speed this module's ramp brings to rest within `distance_m` (bisection: it is monotonic)."""
    lo, hi = 0.0, 50.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ramp_distance(mid, 0.0, accel, jerk) <= distance_m else (lo, mid)
    return lo


def reachable_speed(v0: float, v_want: float, distance_m: float, accel: float, jerk: float) -> float:
    """The highest speed up to `v_want` that this module's ramp reaches from v0 within `distance_m` (a turn's speed
    after a short leg from rest: else Line.plan's too-short case would ask beyond MPC_ACC_HOR/MPC_JERK_AUTO)."""
    if v_want <= v0 or ramp_distance(v0, v_want, accel, jerk) <= distance_m:
        return v_want
    lo, hi = v0, v_want
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ramp_distance(v0, mid, accel, jerk) <= distance_m else (lo, mid)
    return lo


def corner_speed(prev, target, nxt, radius_m: float, cruise_mps: float, accel: float = MPC_ACC_HOR,
                 jerk: float = MPC_JERK_AUTO, traj_p: float = MPC_XY_TRAJ_P) -> float:
    """The horizontal speed at `target` flying from `prev` on to `nxt` (PX4's computeStartXYSpeedFromWaypoints
    for the triplet previous-current-next); 0: stop there."""
    ix, iy = target[0] - prev[0], target[1] - prev[1]
    ox, oy = target[0] - nxt[0], target[1] - nxt[1]
    n_in, n_out = math.hypot(ix, iy), math.hypot(ox, oy)
    if n_out < max(radius_m, 0.001) or n_in < 1e-3:  # PX4: next inside the acceptance radius, or the same point
        return 0.0
    cos_a = max(-1.0, min(1.0, (ix * ox + iy * oy) / (n_in * n_out)))
    turn = turn_speed(math.acos(cos_a), traj_p * accel, radius_m)
    room = max(n_out - 2.0 * radius_m, 0.0)  # the line after the turn, whatever the turn's length
    exit_limit = min(stop_speed(jerk, accel, room), own_stop_speed(room, accel, jerk))
    return min(turn, exit_limit, cruise_mps)


def _unit(a, b):
    d = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    n = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    return (d[0] / n, d[1] / n, d[2] / n), n


def line_speed_limit(u, h_speed: float, v_speed: float) -> float:
    """Speed along direction u within the horizontal and vertical limits."""
    h, v = math.hypot(u[0], u[1]), abs(u[2])
    return min(h_speed / h if h > 1e-9 else math.inf, v_speed / v if v > 1e-9 else math.inf)


# --- segments: at(t) → (position, velocity, acceleration), each a 3-tuple, t relative to the segment start ----


@dataclass(frozen=True, slots=True)
class Line:
    start: tuple
    direction: tuple  # unit
    length_m: float
    v0: float
    vpeak: float
    v1: float
    t_up: float
    t_cruise: float
    t_down: float

    @classmethod
    def plan(cls, start, end, v0: float, v1: float, vmax: float, accel: float, jerk: float) -> Line:
        u, length = _unit(start, end)
        lo = max(v0, v1)
        if ramp_distance(v0, vmax, accel, jerk) + ramp_distance(vmax, v1, accel, jerk) <= length:
            vp = vmax
        elif ramp_distance(v0, lo, accel, jerk) + ramp_distance(lo, v1, accel, jerk) > length:
            # Too short to change speed within the limits: one smoothstep from v0 to v1 over exactly this length.
            t = 2.0 * length / max(v0 + v1, 1e-6)
            return cls(tuple(start), u, length, v0, v1, v1, t, 0.0, 0.0)
        else:
            a, b = lo, vmax
            for _ in range(40):
                mid = 0.5 * (a + b)
                if ramp_distance(v0, mid, accel, jerk) + ramp_distance(mid, v1, accel, jerk) <= length:
                    a = mid
                else:
                    b = mid
            vp = a
        t_up, t_down = ramp_time(vp - v0, accel, jerk), ramp_time(v1 - vp, accel, jerk)
        cruise = length - ramp_distance(v0, vp, accel, jerk) - ramp_distance(vp, v1, accel, jerk)
        return cls(tuple(start), u, length, v0, vp, v1, t_up, max(cruise, 0.0) / vp if vp > 0 else 0.0, t_down)

    @property
    def duration(self) -> float:
        return self.t_up + self.t_cruise + self.t_down

    def _along(self, t: float) -> tuple[float, float, float]:
        """(distance, speed, acceleration) along the line."""
        if t <= self.t_up:
            return _ramp(t, self.t_up, self.v0, self.vpeak)
        s_up = 0.5 * (self.v0 + self.vpeak) * self.t_up
        t -= self.t_up
        if t <= self.t_cruise:
            return s_up + self.vpeak * t, self.vpeak, 0.0
        s = s_up + self.vpeak * self.t_cruise
        t = min(t - self.t_cruise, self.t_down)
        ds, v, a = _ramp(t, self.t_down, self.vpeak, self.v1)
        return s + ds, v, a

    def at(self, t: float):
        s, v, a = self._along(t)
        p0, u = self.start, self.direction
        return ((p0[0] + s * u[0], p0[1] + s * u[1], p0[2] + s * u[2]), (v * u[0], v * u[1], v * u[2]),
                (a * u[0], a * u[1], a * u[2]))


def _ramp(t: float, T: float, v0: float, v1: float):
    """(distance, speed, acceleration) t into a smoothstep speed change from v0 to v1 over T."""
    if T <= 0.0:
        return v1 * t, v1, 0.0
    u = min(max(t / T, 0.0), 1.0)
    u2 = u * u
    dv = v1 - v0
    h = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
    big_h = u2 * u2 * (2.5 - 3.0 * u + u2)
    dh = 30.0 * u2 * (1.0 - u) * (1.0 - u)
    return v0 * u * T + dv * T * big_h, v0 + dv * h, dv * dh / T


@dataclass(frozen=True, slots=True)
class Corner:
    """The quintic Hermite turn at `waypoint` (see the module docstring); coefficients per axis of s = t/T."""

    waypoint: tuple
    entry: tuple
    exit: tuple
    exit_velocity: tuple
    duration: float
    coeffs: tuple  # ((c0, c1, c3, c4, c5) for x, y, z)

    @classmethod
    def plan(cls, waypoint, u_in, u_out, d: float, speed: float) -> Corner:
        T = 2.0 * d / speed
        p0 = tuple(w - d * a for w, a in zip(waypoint, u_in, strict=True))
        p1 = tuple(w + d * b for w, b in zip(waypoint, u_out, strict=True))
        cs = []
        for i in range(3):
            a0, vt0, vt1, a1 = p0[i], speed * u_in[i] * T, speed * u_out[i] * T, p1[i]
            cs.append((a0, vt0, 10.0 * (a1 - a0) - 6.0 * vt0 - 4.0 * vt1, -15.0 * (a1 - a0) + 8.0 * vt0 + 7.0 * vt1,
                       6.0 * (a1 - a0) - 3.0 * vt0 - 3.0 * vt1))
        return cls(tuple(waypoint), p0, p1, tuple(speed * b for b in u_out), T, tuple(cs))

    def at(self, t: float):
        T = self.duration
        s = min(max(t / T, 0.0), 1.0)
        s2 = s * s
        p, v, a = [], [], []
        for c0, c1, c3, c4, c5 in self.coeffs:
            p.append(c0 + c1 * s + s2 * s * (c3 + c4 * s + c5 * s2))
            v.append((c1 + s2 * (3.0 * c3 + 4.0 * c4 * s + 5.0 * c5 * s2)) / T)
            a.append(s * (6.0 * c3 + 12.0 * c4 * s + 20.0 * c5 * s2) / (T * T))
        return tuple(p), tuple(v), tuple(a)


@dataclass(frozen=True, slots=True)
class YawBlend:
    """Yaw from yaw0 to yaw1 (shortest way) by the quintic smoothstep over [t0, t0 + T]."""

    t0: float
    duration: float
    yaw0: float
    turn: float

    @classmethod
    def between(cls, t0: float, yaw0: float, yaw1: float | None, rate: float = 0.8) -> YawBlend:
        turn = 0.0 if yaw1 is None else math.remainder(yaw1 - yaw0, 2.0 * math.pi)
        return cls(t0, max(0.1, _H1_PEAK * abs(turn) / rate), yaw0, turn)

    def at(self, t: float) -> tuple[float, float, float]:
        if self.turn == 0.0 or t <= self.t0:
            return self.yaw0, 0.0, 0.0
        u = min((t - self.t0) / self.duration, 1.0)
        u2 = u * u
        h = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
        dh = 30.0 * u2 * (1.0 - u) * (1.0 - u) / self.duration
        ddh = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (self.duration * self.duration)
        return math.remainder(self.yaw0 + self.turn * h, 2.0 * math.pi), self.turn * dh, self.turn * ddh


@dataclass(frozen=True, slots=True)
class YawPlan:
    """Yaw turns one after the other: each begins where the one before ended (in time and angle), so yaw, its rate
    and its acceleration stay continuous however the turns are asked for."""

    blends: tuple

    @classmethod
    def hold(cls, t0: float, yaw: float) -> YawPlan:
        return cls((YawBlend.between(t0, yaw, None),))

    @property
    def final(self) -> float:
        last = self.blends[-1]
        return math.remainder(last.yaw0 + last.turn, 2.0 * math.pi)

    def then(self, t0: float, yaw1: float | None, rate: float = 0.8) -> YawPlan:
        """And then turn to yaw1 (None: no turn), from t0 or from the end of the last turn, whichever is later."""
        if yaw1 is None:
            return self
        last = self.blends[-1]
        start = max(t0, last.t0 + last.duration) if last.turn else t0
        nxt = YawBlend.between(start, self.final, yaw1, rate)
        return self if nxt.turn == 0.0 else YawPlan(self.blends + (nxt,))

    def since(self, t: float) -> YawPlan:
        """The same plan without the turns that were over before t (the last of them stays: it holds its end)."""
        keep = 0
        for i, b in enumerate(self.blends):
            if b.t0 + b.duration <= t:
                keep = i
        return YawPlan(self.blends[keep:])

    def at(self, t: float) -> tuple[float, float, float]:
        blend = self.blends[0]
        for b in self.blends[1:]:
            if t < b.t0:
                break
            blend = b
        return blend.at(t)


def bearing(a, b, min_m: float = 0.0) -> float | None:
    """The NWU yaw pointing from a to b horizontally; None closer than min_m (PX4 locks the heading there)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    return None if math.hypot(dx, dy) <= max(min_m, 1e-6) else math.atan2(dy, dx)


@dataclass(frozen=True, slots=True)
class Path:
    """Segments flown one after the other from t0; `starts` are their start times."""

    t0: float
    segments: tuple
    starts: tuple
    yaw: YawBlend | YawPlan

    @classmethod
    def of(cls, t0: float, segments, yaw) -> Path:
        starts, t = [], t0
        for seg in segments:
            starts.append(t)
            t += seg.duration
        return cls(t0, tuple(segments), tuple(starts), yaw)

    @property
    def end_s(self) -> float:
        return self.starts[-1] + self.segments[-1].duration

    def start_of(self, segment) -> float:
        return self.starts[self.segments.index(segment)]

    def at(self, t: float) -> Reference:
        i = len(self.segments) - 1
        while i > 0 and t < self.starts[i]:
            i -= 1
        seg, ts = self.segments[i], self.starts[i]
        if t - ts <= seg.duration:
            p, v, a = seg.at(t - ts)
        else:  # after the end: a stop holds still, a corner keeps its exit velocity
            p, v, _ = seg.at(seg.duration)
            dt = t - ts - seg.duration
            p = (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)
            a = (0.0, 0.0, 0.0)
        y, yd, ydd = self.yaw.at(t)
        return Reference(p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2], y, yd, ydd)


@dataclass(frozen=True, slots=True)
class RoiYaw:
    """`inner` with its nose toward a region of interest (DO_SET_ROI_LOCATION): yaw blended from yaw0 at t0 into
    ψ = atan2(y_roi − y, x_roi − x) over `duration`, with the exact derivatives of that bearing along the path.
    The turn's size e0 is fixed at its start (ψ0 the bearing then) and followed by the bearing's change since, so a
    turn of about 180° does not flip its direction halfway."""

    inner: object
    roi: tuple
    t0: float
    yaw0: float
    psi0: float
    e0: float
    duration: float

    @classmethod
    def start(cls, inner, roi, t0: float, yaw0: float, rate: float = 0.8) -> RoiYaw:
        """Begin the turn toward `roi` now, no faster than `rate` (rad/s) at its peak (MPC_YAWRAUTO_MAX-like)."""
        r = inner.at(t0)
        psi0 = math.atan2(roi[1] - r.y_m, roi[0] - r.x_m)
        e0 = math.remainder(psi0 - yaw0, 2.0 * math.pi)
        return cls(inner, tuple(roi), t0, yaw0, psi0, e0, max(1.0, _H1_PEAK * abs(e0) / rate))

    def over(self, inner) -> RoiYaw:
        """The same turn on another path (the next leg): it goes on where it was."""
        return RoiYaw(inner, self.roi, self.t0, self.yaw0, self.psi0, self.e0, self.duration)

    def at(self, t: float) -> Reference:
        r = self.inner.at(t)
        dx, dy = self.roi[0] - r.x_m, self.roi[1] - r.y_m
        d2 = dx * dx + dy * dy
        if d2 < 1.0:  # over the ROI the bearing is undefined: keep the heading
            return r._replace(yaw_rad=self.yaw0 if t <= self.t0 else r.yaw_rad, yaw_rate_radps=0.0,
                              yaw_acc_radps2=0.0)
        psi = math.atan2(dy, dx)
        ddx, ddy = -r.vx_mps, -r.vy_mps
        n = dx * ddy - dy * ddx
        rate = n / d2
        acc = (dx * -r.ay_mps2 - dy * -r.ax_mps2) / d2 - n * 2.0 * (dx * ddx + dy * ddy) / (d2 * d2)
        if t >= self.t0 + self.duration:
            return r._replace(yaw_rad=psi, yaw_rate_radps=rate, yaw_acc_radps2=acc)
        T = self.duration
        u = max((t - self.t0) / T, 0.0)
        u2 = u * u
        h = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
        dh = 30.0 * u2 * (1.0 - u) * (1.0 - u) / T
        ddh = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
        e = self.e0 + math.remainder(psi - self.psi0, 2.0 * math.pi)
        return r._replace(yaw_rad=math.remainder(self.yaw0 + h * e, 2.0 * math.pi), yaw_rate_radps=dh * e + h * rate,
                          yaw_acc_radps2=ddh * e + 2.0 * dh * rate + h * acc)
