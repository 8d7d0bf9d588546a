"""PX4's orbit (MAV_CMD_DO_ORBIT, mode ORBIT) as a reference trajectory: the circle a multicopter flies around a
centre, and the approach that brings it there from where it is.

PX4 flies it in src/modules/flight_mode_manager/tasks/Orbit/FlightTaskOrbit.cpp; what is kept from it:

- the radius's sign is the direction, > 0 clockwise seen from above (MAVLink's and PX4's convention), its size
  within [RADIUS_MIN_M, MC_ORBIT_RAD_MAX]; the speed along the circle within ±VELOCITY_MAX_MPS, lowered to
  √(ACCELERATION_MAX_MPS2 · r) when v²/r would pass the centripetal limit (PX4's `_sanitizeParams`: a small
  radius wins over a high speed);
- from off the circle the vehicle first flies to the circle's closest point at the cruise speed (PX4's circle
  approach, its PositionSmoothing line), then goes round with the centripetal acceleration −v²/r fed forward;
- the yaw per ORBIT_YAW_BEHAVIOUR: 0 nose to the centre, 1 the heading it had when the orbit was commanded,
  3 nose along the circle; 2 (uncontrolled) and 4 (yaw stick) hold the heading it had too — this vehicle has no
  sticks and always needs a yaw to track. The yaw rate fed forward is the circle's rate, v/r.

What is smoother here: the approach is a minimum-jerk line that starts and ends at rest, turning the nose to the
orbit's first heading on the way (PX4 points at the centre during the approach and slews the yaw at
MPC_YAWRAUTO_MAX); and the speed around the circle is blended in from rest (the quintic of
flightcore.control.trajectories) so that position, velocity and acceleration stay continuous — the NTSMC needs ÿ.
Frames: NWU inside (x North, y West, z Up); clockwise seen from above is a negative rate about +z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flightcore.control.trajectories import Transition
from flightcore.control.types import Reference
from flightcore.nav.braking import move_from
from flightmath.frames import wrap_pi

# ORBIT_YAW_BEHAVIOUR (MAVLink common.xml)
FRONT_TO_CENTER, HOLD_INITIAL_HEADING, UNCONTROLLED, FRONT_TANGENT, RC_CONTROLLED, UNCHANGED = range(6)
YAW_BEHAVIOURS = {FRONT_TO_CENTER: "front to centre", HOLD_INITIAL_HEADING: "initial heading",
                  UNCONTROLLED: "uncontrolled (heading held)", FRONT_TANGENT: "front along the circle",
                  RC_CONTROLLED: "yaw stick (heading held)"}
# FlightTaskOrbit.hpp's constants; the largest radius is the parameter MC_ORBIT_RAD_MAX.
RADIUS_MIN_M = 1.0
VELOCITY_MAX_MPS = 10.0
ACCELERATION_MAX_MPS2 = 2.0
DEFAULT_RADIUS_M = RADIUS_MIN_M  # what FlightTaskOrbit::activate starts with, kept where the command gives NaN
DEFAULT_VELOCITY_MPS = 1.0
ON_CIRCLE_M = 1.0  # FlightTaskOrbit's _horizontal_acceptance_radius: nearer the circle, no approach is flown
TANGENTIAL_ACC_MPS2 = 2.0  # the peak of the speed blend-in along the circle (PX4: MPC_ACC_HOR, 3 m/s²)
AUTO_ACC_MPS2 = 3.0  # PX4's MPC_ACC_HOR default: the largest acceleration of an approach line


def sanitize(radius_m: float, velocity_mps: float, radius_max_m: float) -> tuple[float, float]:
    """PX4's FlightTaskOrbit::_sanitizeParams: the radius clipped to [RADIUS_MIN_M, radius_max_m], the speed to
    ±VELOCITY_MAX_MPS, then lowered (its sign kept) until v² < ACCELERATION_MAX_MPS2 · r."""
    r = min(max(radius_m, RADIUS_MIN_M), radius_max_m)
    v = min(max(velocity_mps, -VELOCITY_MAX_MPS), VELOCITY_MAX_MPS)
    if v * v >= ACCELERATION_MAX_MPS2 * r:
        v = math.copysign(math.sqrt(ACCELERATION_MAX_MPS2 * r), v) * (1.0 - 1e-6)  # strictly below, as PX4's ≥
    return r, v


def line_speed(length_m: float, climb_m: float, speed_mps: float, climb_mps: float) -> float:
    """The peak speed of a minimum-jerk line of `length_m` (its height change `climb_m`) that keeps `speed_mps`,
    the vertical `climb_mps` and the acceleration AUTO_ACC_MPS2 (PX4's auto lines keep MPC_XY_CRUISE, the vertical
    speed limits and MPC_ACC_HOR; the quintic's peak acceleration is 5.77·L/T², its peak speed 1.875·L/T)."""
    v = speed_mps
    if climb_m > 1e-9:
        v = min(v, climb_mps * length_m / climb_m)
    if length_m > 1e-9:
        v = min(v, 1.875 * length_m / math.sqrt(10.0 / math.sqrt(3.0) * length_m / AUTO_ACC_MPS2))
    return v


def _blend(t: float, ramp_s: float) -> tuple[float, float, float]:
    """(s, ṡ, s̈) of the nominal time whose rate rises from 0 to 1 over ramp_s on the quintic smoothstep (as
    flightcore.control.trajectories' phase ramp)."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= ramp_s:
        return t - 0.5 * ramp_s, 1.0, 0.0
    u = t / ramp_s
    u2 = u * u
    return (ramp_s * u2 * u2 * (2.5 - 3.0 * u + u2), u2 * u * (10.0 - 15.0 * u + 6.0 * u2),
            30.0 * u2 * (1.0 - u) * (1.0 - u) / ramp_s)


@dataclass(frozen=True, slots=True)
class Orbit:
    """The orbit: `center` (NWU, m; its z the orbit's height), `radius_m` (> 0), `velocity_mps` (signed as PX4's:
    > 0 clockwise seen from above), `yaw_behaviour`, and how the vehicle gets there from where the command found
    it (`approach`, ending at angle `phi0_rad` about the centre at `t1`, where the circle begins with the rate
    `omega0_radps` about +z and blends into the orbit's own over `ramp_s`). Build it with `Orbit.start`."""

    center: tuple[float, float, float]
    radius_m: float
    velocity_mps: float
    yaw_behaviour: int
    approach: Transition
    phi0_rad: float
    held_yaw_rad: float
    ramp_s: float
    t1: float
    omega0_radps: float = 0.0

    @classmethod
    def start(cls, here: tuple[float, float, float], yaw_rad: float, t0: float, center: tuple[float, float, float],
              radius_m: float, velocity_mps: float, yaw_behaviour: int, cruise_mps: float,
              climb_mps: float, brake=None) -> Orbit:
        """The orbit about `center` flown from `here` (NWU, m, heading `yaw_rad`) from time t0 on: a line to the
        circle's closest point (at the cruise speed, its climb or descent within `climb_mps`), then round it.
        From the centre itself the circle is entered straight ahead. `brake` (flightcore.nav.braking.Braking from
        `here`): the approach starts from the motion flown then, not from rest."""
        cx, cy, cz = center
        dx, dy = here[0] - cx, here[1] - cy
        d = math.hypot(dx, dy)
        phi0 = math.atan2(dy, dx) if d > 1e-6 else yaw_rad
        if abs(d - radius_m) < 1e-6 and abs(here[2] - cz) < 1e-6:
            entry = tuple(here)
        else:
            entry = (cx + radius_m * math.cos(phi0), cy + radius_m * math.sin(phi0), cz)
        omega = -velocity_mps / radius_m
        held = yaw_rad
        entry_yaw = cls._yaw_at(yaw_behaviour, phi0, omega, held)
        speed = line_speed(math.dist(here, entry), abs(entry[2] - here[2]), cruise_mps, climb_mps)
        approach = Transition.at_speed(tuple(here), entry, t0, speed, yaw_rad, entry_yaw) if brake is None else \
            move_from(brake, entry, cruise_mps, climb_mps, entry_yaw)
        ramp = max(1.0, 1.875 * abs(velocity_mps) / TANGENTIAL_ACC_MPS2)  # the blend's peak s̈ is 1.875/T
        return cls(tuple(center), radius_m, velocity_mps, yaw_behaviour, approach, phi0, held, ramp,
                   approach.t0 + approach.duration)

    def changed(self, t0: float, velocity_mps: float, yaw_behaviour: int) -> Orbit | None:
        """The same circle flown on from t0 at another speed (same direction and yaw behaviour): no approach, the
        rate blended from the one flown now — a new DO_ORBIT that only changes the speed does not stop the vehicle.
        None when that is not this circle's case (still approaching, or the direction or yaw changes)."""
        if t0 < self.t1 or yaw_behaviour != self.yaw_behaviour or velocity_mps * self.velocity_mps <= 0.0:
            return None
        phi, w, _ = self._phase(t0)
        ramp = max(1.0, 1.875 * abs(velocity_mps - w * -self.radius_m) / TANGENTIAL_ACC_MPS2)
        return Orbit(self.center, self.radius_m, velocity_mps, yaw_behaviour, self.approach, phi, self.held_yaw_rad,
                     ramp, t0, w)

    def _phase(self, t: float) -> tuple[float, float, float]:
        """(φ, φ̇, φ̈) on the circle: φ0 + ω0·τ + (ω − ω0)·s(τ), τ = t − t1 (s the speed blend)."""
        s, sd, sdd = _blend(t - self.t1, self.ramp_s)
        omega, w0 = -self.velocity_mps / self.radius_m, self.omega0_radps
        tau = t - self.t1
        return (self.phi0_rad + w0 * tau + (omega - w0) * s, w0 + (omega - w0) * sd, (omega - w0) * sdd)

    @staticmethod
    def _yaw_at(behaviour: int, phi: float, omega: float, held: float) -> float:
        if behaviour == FRONT_TO_CENTER:
            return wrap_pi(phi + math.pi)
        if behaviour == FRONT_TANGENT:  # along the velocity: +90° from the radius counter-clockwise, −90° clockwise
            return wrap_pi(phi + math.copysign(0.5 * math.pi, omega if omega != 0.0 else 1.0))
        return held

    @property
    def circling_from_s(self) -> float:
        """When the approach ends and the circle begins (simulated time, s)."""
        return self.t1

    @property
    def signed_radius_m(self) -> float:
        """As ORBIT_EXECUTION_STATUS reports it: > 0 clockwise (PX4: signNoZero(v) · r)."""
        return math.copysign(self.radius_m, self.velocity_mps if self.velocity_mps != 0.0 else 1.0)

    def at(self, t: float) -> Reference:
        if t < self.t1:
            return self.approach.at(t)
        r = self.radius_m
        omega = -self.velocity_mps / r
        phi, w, wd = self._phase(t)  # φ, φ̇, φ̈
        c, sn = math.cos(phi), math.sin(phi)
        cx, cy, cz = self.center
        b = self.yaw_behaviour
        if b == FRONT_TO_CENTER or b == FRONT_TANGENT:
            yaw, yaw_rate, yaw_acc = self._yaw_at(b, phi, omega, self.held_yaw_rad), w, wd
        else:
            yaw, yaw_rate, yaw_acc = self.held_yaw_rad, 0.0, 0.0
        return Reference(cx + r * c, cy + r * sn, cz,
                         -r * sn * w, r * c * w, 0.0,
                         -r * c * w * w - r * sn * wd, -r * sn * w * w + r * c * wd, 0.0,
                         yaw, yaw_rate, yaw_acc)
