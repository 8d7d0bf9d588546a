"""The air around the simulated vehicle: a mean wind and its random variation (ArduPilot's SIM_WIND_* meaning:
flightproto/sim_settings.py), acting on the vehicle as first-order drag on its velocity relative to the air.

The paper's model has no aerodynamic drag. While wind blows (SIM_WIND_SPD or SIM_WIND_TURB above zero) the air acts
as PX4's SIH applies it (src/modules/simulation/simulator_sih/sih.cpp: F = −K_DV·(v − v_wind), one coefficient for
every axis), with K_DV = DRAG_PER_KG_NS_PER_M × mass: SIH_KDV's default, 1 N/(m/s) on SIH's 1 kg quad, i.e. a
time constant m/K_DV = 1 s (0.65 N/(m/s) on our 0.65 kg airframe: a 5 m/s wind pushes a hovering vehicle with
5 m/s², ≈ 27° of tilt to hold against it). With no wind the air model is off and the model is the paper's exactly —
no drag at all — so the paper's experiments and the lockstep-against-experiment comparisons are untouched; the
price is that the vehicle's own drag comes and goes with the wind (documented in docs/control.md, "Wind").

The drag is applied once per tick after the RK4 step (operator splitting: its 1 s time constant is a thousand steps),
exactly for the air velocity held over the step: v_rel ← v_rel·exp(−h/τ), in the body frame (the same in every
frame: the drag is isotropic). Position takes the change from the next step on.

Turbulence is ArduPilot's filter (libraries/SITL/SIM_Aircraft.cpp, `update_wind`): each step x ← 0.98·x +
0.02·10·TURB·N(0, 1), whose standard deviation is ≈ TURB, and none on the ground. ArduPilot filters one horizontal
magnitude and draws its direction anew every step, which at 1 kHz averages the horizontal gust to almost nothing
over the drag's 1 s; here north, west and up each have a filter of their own. Seeded: the same seed, the same gusts.
"""

from __future__ import annotations

import math
import random

from flightmath.frames import euler_to_matrix, ned_to_nwu, rotate_transposed
from flightmath.state import PlantState

DRAG_PER_KG_NS_PER_M = 1.0  # K_DV per kilogram of airframe [N/(m/s)/kg]: PX4 SIH's SIH_KDV default on its 1 kg quad
TURB_FILTER = 0.98  # ArduPilot's per-step filter coefficient …
TURB_INPUT_GAIN = 10.0  # … and its input scale, which make the filtered variation's standard deviation ≈ TURB


def wind_ned(speed_mps: float, from_deg: float, dir_z_deg: float) -> tuple[float, float, float]:
    """The air's velocity (NED) for a wind of `speed_mps` coming from `from_deg` (true, clockwise from north) at
    `dir_z_deg` above the horizontal (90: an updraft): it blows away from where it comes from."""
    d, z = math.radians(from_deg), math.radians(dir_z_deg)
    return (-speed_mps * math.cos(d) * math.cos(z), -speed_mps * math.sin(d) * math.cos(z),
            -speed_mps * math.sin(z))


class Air:
    """The wind the vehicle flies in; `drag(state)` is one tick of its force on the vehicle."""

    __slots__ = ("mass_kg", "h_s", "tau_s", "_decay", "_rng", "mean_nwu", "turbulence_mps", "gust_nwu", "active",
                 "accel_flu")

    def __init__(self, mass_kg: float, h_s: float, seed: int = 0):
        self.mass_kg, self.h_s = mass_kg, h_s
        self.tau_s = 1.0 / DRAG_PER_KG_NS_PER_M  # m / K_DV with K_DV = DRAG_PER_KG · m
        self._decay = math.exp(-h_s / self.tau_s)
        self._rng = random.Random(f"wind-{seed}")  # a stream of its own: the sensors' noise must not shift
        self.mean_nwu = (0.0, 0.0, 0.0)
        self.turbulence_mps = 0.0
        self.gust_nwu = (0.0, 0.0, 0.0)
        self.active = False
        self.accel_flu = (0.0, 0.0, 0.0)  # the drag's acceleration over the last step (what an accelerometer feels)

    @property
    def drag_n_per_mps(self) -> float:
        return DRAG_PER_KG_NS_PER_M * self.mass_kg

    def set(self, speed_mps: float, from_deg: float, dir_z_deg: float, turbulence_mps: float) -> None:
        """The wind from the next tick on (values already checked against flightproto.sim_settings)."""
        self.mean_nwu = ned_to_nwu(wind_ned(speed_mps, from_deg, dir_z_deg))
        self.turbulence_mps = turbulence_mps
        if turbulence_mps == 0.0:
            self.gust_nwu = (0.0, 0.0, 0.0)
        self.active = speed_mps > 0.0 or turbulence_mps > 0.0

    def velocity_nwu(self, airborne: bool) -> tuple[float, float, float]:
        """This tick's air velocity: the mean plus the gust, whose filters advance one step while airborne."""
        mx, my, mz = self.mean_nwu
        if self.turbulence_mps > 0.0 and airborne:
            a, gain, gauss = TURB_FILTER, (1.0 - TURB_FILTER) * TURB_INPUT_GAIN * self.turbulence_mps, self._rng.gauss
            gx, gy, gz = self.gust_nwu
            self.gust_nwu = (a * gx + gain * gauss(0.0, 1.0), a * gy + gain * gauss(0.0, 1.0),
                             a * gz + gain * gauss(0.0, 1.0))
        gx, gy, gz = self.gust_nwu
        return mx + gx, my + gy, mz + gz

    def drag(self, s: PlantState) -> PlantState:
        """One tick of drag on the velocity relative to the air, exact for the air held over the step."""
        ax, ay, az = rotate_transposed(euler_to_matrix(s.roll_rad, s.pitch_rad, s.yaw_rad),
                                       self.velocity_nwu(s.z_m > 0.0))
        k, u, v, w = self._decay, s.vx_flu_mps, s.vy_flu_mps, s.vz_flu_mps
        u1, v1, w1 = ax + (u - ax) * k, ay + (v - ay) * k, az + (w - az) * k
        inv_h = 1.0 / self.h_s
        self.accel_flu = ((u1 - u) * inv_h, (v1 - v) * inv_h, (w1 - w) * inv_h)
        return s._replace(vx_flu_mps=u1, vy_flu_mps=v1, vz_flu_mps=w1)

    def stepper(self, rk4):
        """`rk4` (dynamics.make_stepper's step) followed by this tick's drag: what a vehicle in wind steps with."""
        drag = self.drag

        def step_in_air(s, t, h, thrust, tau_x, tau_y, tau_z, w_g, disturbance):
            return drag(rk4(s, t, h, thrust, tau_x, tau_y, tau_z, w_g, disturbance))

        return step_in_air

    def sampler(self, sample):
        """`sample` (sitl.model.sensors.RawSensors.sample) with the last step's drag in the accelerometer, in the
        air (on the ground the ground's reaction is what it feels)."""
        def sample_in_air(state, thrust_n, mass_kg):
            out = sample(state, thrust_n, mass_kg)
            if state.z_m <= 0.0:
                return out
            (ax, ay, az), (dx, dy, dz) = out[0], self.accel_flu
            return ((ax + dx, ay + dy, az + dz), *out[1:])

        return sample_in_air
