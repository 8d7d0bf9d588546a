"""N closed-loop runs of one controller at once: the same model and control code on numpy arrays.

Every vehicle of a batch flies the same reference from the same start; each has its own airframe
(mass, inertia), disturbance amplitudes and phases, and noise. The tick order is the single-run
runner's (reference → measurement → controller → plant input → record → RK4 → ground → divergence).
Only what the metrics need is recorded, in float32: six tracking errors, four inputs, four σ.

Noise: with `noise_seeds` (one numpy seed per vehicle) each vehicle draws its own noise from its own stream,
so a vehicle's run is the same in a batch of any size (Monte-Carlo chunks on a cluster); without, one stream
is drawn for the whole batch, (12, N) a tick, as before.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from flightcore.control.controllers import make_controller
from flightcore.control.controllers.gains import GainSet
from flightcore.control.step import ControlStep
from flightmath.airframe import Airframe
from flightmath.frames import plant_to_measured, wrap_pi
from flightmath.ops import ARRAY
from flightmath.rotors import RotorConstants, rotor_gyro, wrench_of_speeds
from flightmath.state import MeasuredState, PlantState
from flightstack.experiment.runner import DIVERGENCE_POS_M, DIVERGENCE_TILT_RAD
from sitl.model.config import PlantConfig
from sitl.model.disturbances import DisturbanceProfile
from sitl.model.dynamics import PlantConstants, ground_contact_array, make_stepper
from sitl.model.rotors import RotorBank

NOISE_BLOCK_TICKS = 250  # per-vehicle noise is drawn this many ticks at a time (the stream is the same for any block)
ERROR_CHANNELS = ("x", "y", "z", "phi", "theta", "psi")
INPUT_CHANNELS = ("thrust", "tau_x", "tau_y", "tau_z")
SIGMA_CHANNELS = ("z", "phi", "theta", "psi")


@dataclass(frozen=True)
class BatchTruth:
    """Per-vehicle airframe factors (arrays of length N) applied to the nominal airframe."""

    mass_factor: np.ndarray
    inertia_factor: np.ndarray

    @property
    def size(self) -> int:
        return len(self.mass_factor)


@dataclass
class BatchResult:
    controller: str
    t: np.ndarray  # (n,)
    errors: np.ndarray  # (n, 6, N) float32
    inputs: np.ndarray  # (n, 4, N) float32
    sigma: np.ndarray | None  # (n, 4, N) float32, None for controllers without σ
    diverged_at: np.ndarray  # (N,) first tick of divergence, −1 if none
    wall_s: float


def simulate_batch(controller: str, gains: GainSet, nominal: Airframe, truth: BatchTruth, reference,
                   initial_state: PlantState, disturbance: DisturbanceProfile, plant: PlantConfig, duration_s: float,
                   dt: float = 1e-3, seed: int = 0, noise_seeds=None) -> BatchResult:
    N = truth.size
    ctl = make_controller(controller, gains, nominal, ARRAY)
    control = ControlStep(ctl, nominal, thrust_reversible=plant.direct_wrench, wire=not plant.direct_wrench)
    rotors = RotorBank(nominal, dt, lag=plant.rotor_lag)
    rotor_consts = RotorConstants.of(nominal)
    mass = nominal.mass_kg * truth.mass_factor
    inertia = truth.inertia_factor
    step = make_stepper(PlantConstants.from_values(nominal.gravity_mps2, mass, nominal.ixx_kgm2 * inertia,
                                                   nominal.iyy_kgm2 * inertia, nominal.izz_kgm2 * inertia,
                                                   nominal.rotor_inertia_kgm2), ARRAY)
    dist = disturbance.function(ARRAY)
    ones = np.ones(N)
    s = PlantState._make(float(v) * ones for v in initial_state)
    hover = np.sqrt(mass * nominal.gravity_mps2 / (4 * nominal.thrust_coeff))  # each vehicle's own hover speed
    start = hover if s.z_m[0] > 0 else np.full(N, nominal.omega_min_radps)
    rotors.speeds_radps = (start.copy(), start.copy(), start.copy(), start.copy())
    noise_rng = np.random.default_rng([seed, 7]) if noise_seeds is None else None
    noise_gens = None if noise_seeds is None else [np.random.default_rng(s) for s in noise_seeds]
    if noise_gens is not None and len(noise_gens) != N:
        raise ValueError(f"noise_seeds has {len(noise_gens)} seeds for {N} vehicles")
    block = None
    noise = plant.noise if plant.noise is not None and not plant.noise.is_zero else None
    if noise is not None:  # StateNoise's model (white, per field group), drawn for all vehicles at once
        scale = np.array([noise.position_m] * 3 + [noise.velocity_mps] * 3 + [noise.attitude_rad] * 3
                         + [noise.rate_radps] * 3)[:, None]

    n = int(round(duration_s / dt))
    errors = np.empty((n, 6, N), dtype=np.float32)
    inputs = np.empty((n, 4, N), dtype=np.float32)
    sigma = np.empty((n, 4, N), dtype=np.float32) if ctl.has_sigma else None
    diverged_at = np.full(N, -1, dtype=np.int64)
    direct = plant.direct_wrench

    t0 = time.perf_counter()
    with np.errstate(all="ignore"):  # diverged vehicles may go to inf/NaN; they are cut at diverged_at
        for k in range(n):
            t = k * dt
            ref = reference.at(t)
            meas = plant_to_measured(s, ARRAY)
            if noise is not None:
                if noise_gens is None:
                    z = noise_rng.standard_normal((12, N))
                else:
                    j = k % NOISE_BLOCK_TICKS
                    if j == 0:  # (ticks, 12, N): vehicle i's column is its own stream, 12 values a tick
                        block = np.stack([g.standard_normal((NOISE_BLOCK_TICKS, 12)) for g in noise_gens], axis=-1)
                    z = block[j]
                meas = MeasuredState._make(np.asarray(meas) + scale * z)
            out = control.batch(meas, ref, dt)
            if direct:  # the wrench as it is; the rotors only for W_G
                thrust, tx, ty, tz = out.wrench
                w_g = rotor_gyro(*out.rotor_speeds_radps)
            else:
                o1, o2, o3, o4 = rotors.step_batch(out.rotor_speeds_radps)
                thrust, tx, ty, tz = wrench_of_speeds(o1, o2, o3, o4, rotor_consts)
                w_g = rotor_gyro(o1, o2, o3, o4)
            att = ctl.attitude_sp
            errors[k] = (s.x_m - ref.x_m, s.y_m - ref.y_m, s.z_m - ref.z_m, s.roll_rad - att[0],
                         s.pitch_rad - att[1], wrap_pi(s.yaw_rad - ref.yaw_rad))
            inputs[k] = (thrust, tx, ty, tz)
            if sigma is not None:
                sigma[k] = ctl.sigma
            s = ground_contact_array(step(s, t, dt, thrust, tx, ty, tz, w_g, dist), ARRAY)
            err = np.abs(s.x_m - ref.x_m) + np.abs(s.y_m - ref.y_m) + np.abs(s.z_m - ref.z_m)
            bad = ~((err < DIVERGENCE_POS_M) & (np.abs(s.roll_rad) < DIVERGENCE_TILT_RAD)
                    & (np.abs(s.pitch_rad) < DIVERGENCE_TILT_RAD))
            fresh = bad & (diverged_at < 0)
            if fresh.any():
                diverged_at[fresh] = k + 1
    wall = time.perf_counter() - t0
    return BatchResult(controller, np.arange(n) * dt, errors, inputs, sigma, diverged_at, wall)
