"""The simulated quadrotor as the simulator process runs it: model, rotors, disturbances and sensors,
advanced one tick at a time by four motor commands (flightmath.rotors' convention: Ω_i/Ω_max).

The in-process experiment (flightstack.experiment.runner) flies this same vehicle, so the lockstep pair and
the experiment integrate, add noise and spin rotors with one piece of code.
"""

from __future__ import annotations

import numpy as np

from flightmath.airframe import Airframe
from flightmath.frames import plant_to_measured
from flightmath.rotors import (
    RotorConstants,
    rotor_gyro,
    spinning_speeds,
    squared_speeds_of_commands,
    wrench_of_speeds,
    wrench_of_squared_speeds,
)
from flightmath.state import MeasuredState, PlantState
from sitl.model.config import PlantConfig
from sitl.model.disturbances import DisturbanceProfile
from sitl.model.dynamics import PlantConstants, ground_contact, hover_state, make_stepper
from sitl.model.rotors import RotorBank
from sitl.model.sensors import ImuSpec, RawSensors, StateNoise
from sitl.model.wind import Air

ON_GROUND = hover_state(0.0)


class SimVehicle:
    """State (PlantState, NWU/FLU) at time `t_us`; `step(commands)` advances it by `dt_us`."""

    __slots__ = ("airframe", "config", "dt_us", "_h", "t_us", "state", "_step", "_dist", "_rotor_consts", "_direct",
                 "rotors", "_noise", "_raw", "thrust_n", "wrench", "rotor_speeds_radps", "seed", "disturbance", "air",
                 "_rk4", "_sample")

    def __init__(self, airframe: Airframe, config: PlantConfig, disturbance: DisturbanceProfile, seed: int = 0,
                 dt_us: int = 1000, initial_state: PlantState = ON_GROUND):
        self.airframe, self.config = airframe, config
        self.dt_us = dt_us
        self._h = dt_us * 1e-6
        self.t_us = 0
        self.state = PlantState._make(float(v) for v in initial_state)
        self._rk4 = self._step = make_stepper(PlantConstants.of(airframe))
        self.seed, self.disturbance = seed, disturbance
        self._dist = disturbance.function()
        self.air = Air(airframe.mass_kg, self._h, seed)  # still until set_wind: the paper's drag-free model
        self._rotor_consts = RotorConstants.of(airframe)
        self._direct = config.direct_wrench
        self.rotors = RotorBank(airframe, self._h, lag=config.rotor_lag)
        self.rotors.reset(airframe.hover_omega_radps if self.state.z_m > 0 else airframe.omega_min_radps)
        # Separate streams: the estimate's noise must not shift when the raw sensors change.
        noise = config.noise
        self._noise = None if noise is None or noise.is_zero else StateNoise(noise, np.random.default_rng(seed))
        raw_spec = ImuSpec() if self._noise is not None else ImuSpec(0.0, 0.0, 0.0, 0.0)
        self._raw = RawSensors(raw_spec, np.random.default_rng([seed, 1]), airframe.gravity_mps2)
        self._sample = self._raw.sample  # in wind: with the drag the accelerometer feels (set_wind)
        self.thrust_n = 0.0
        self.wrench = (0.0, 0.0, 0.0, 0.0)  # what acted over the last step
        self.rotor_speeds_radps = self.rotors.speeds_radps

    def measured_state(self) -> MeasuredState:
        """The state as an estimator delivers it: world velocity, and noise where the config has it."""
        m = plant_to_measured(self.state)
        if self._noise is not None:
            m = self._noise.apply(m)
        return m

    def raw_sensors(self):
        """(accel_flu, gyro_flu, pressure_pa, mag_flu) of the current state; in wind, in the air, the accelerometer
        feels the drag of the last step too (specific force: every force but gravity)."""
        return self._sample(self.state, self.thrust_n, self.airframe.mass_kg)

    # The stepping methods are straight-line code with one return: flightstack.experiment.fastloop inlines them
    # into the in-process experiment's loop.

    def step(self, commands) -> None:
        """Integrate one tick with the four motor commands (floats) held over it."""
        wmax, c = self.airframe.omega_max_radps, self._rotor_consts
        u1, u2, u3, u4 = commands
        if self._direct:  # the wrench the commands stand for, applied as it is; rotor speeds only for W_G
            s1, s2, s3, s4 = squared_speeds_of_commands(u1, u2, u3, u4, wmax)
            wrench = wrench_of_squared_speeds(s1, s2, s3, s4, c)
            speeds = spinning_speeds(s1, s2, s3, s4)
        else:
            speeds = self.rotors.step((u1 * wmax, u2 * wmax, u3 * wmax, u4 * wmax))
            o1, o2, o3, o4 = speeds
            wrench = wrench_of_speeds(o1, o2, o3, o4, c)
        self._integrate(wrench, speeds)

    def step_wrench(self, wrench, rotor_speeds_radps) -> None:
        """The `paper` config without the wire: integrate one tick with the wrench exactly as the controller asked
        for it, and the rotor speeds that produce it (for W_G; flightcore.control.step allocates both). The
        commands' round trip would perturb a symmetric wrench by rounding, which hard-switching laws amplify;
        the lockstep pair cannot avoid it, the in-process experiment does."""
        if not self._direct:
            raise ValueError("step_wrench is for a plant that takes the wrench directly (the paper config)")
        self._integrate(wrench, rotor_speeds_radps)

    def _integrate(self, wrench, speeds) -> None:
        """One RK4 step with the wrench and the rotor speeds (for W_G) held over it; the ground stops a fall."""
        thrust, tau_x, tau_y, tau_z = wrench
        o1, o2, o3, o4 = speeds
        w_g = rotor_gyro(o1, o2, o3, o4)
        self.wrench, self.thrust_n, self.rotor_speeds_radps = wrench, thrust, speeds
        s = self._step(self.state, self.t_us * 1e-6, self._h, thrust, tau_x, tau_y, tau_z, w_g, self._dist)
        if s.z_m < 0.0:
            s = ground_contact(s)
        self.state = s
        self.t_us += self.dt_us


# Live settings (sitl.io.settings applies them between ticks): they take effect from the next step on, and cost the
# step nothing while off (the stepper is then the bare RK4, the disturbance function the profile's own). Functions,
# not methods, on purpose: flightstack.experiment.fastloop reads the attributes no method assigns (`_step`, `_dist`)
# once before its loop, which stays true there — an experiment never changes the world's settings during a run.


def set_wind(vehicle: SimVehicle, speed_mps: float, from_deg: float, dir_z_deg: float, turbulence_mps: float) -> None:
    """The wind (sitl.model.wind, ArduPilot's SIM_WIND_* meaning) from the next step on; no wind: no drag at all."""
    air = vehicle.air
    air.set(speed_mps, from_deg, dir_z_deg, turbulence_mps)
    vehicle._step = air.stepper(vehicle._rk4) if air.active else vehicle._rk4
    vehicle._sample = air.sampler(vehicle._raw.sample) if air.active else vehicle._raw.sample


def set_disturbance(vehicle: SimVehicle, profile: DisturbanceProfile) -> None:
    """The disturbance profile (sitl.model.disturbances) from the next step on, on the same clock."""
    vehicle.disturbance, vehicle._dist = profile, profile.function()
