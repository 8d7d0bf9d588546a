"""Exogenous disturbances as functions of time, one profile per channel.

Channels, as the model adds them (docs/control.md, "Disturbances"): thrust d_T [m/s², eq 12], tau_x, tau_y, tau_z
[rad/s², eqs 13–15] (matched), phi, theta [rad/s, eqs 16–17] (unmatched, through the kinematics).
Profiles: none, sine (the paper's sin(3t)), constant, step, and seeded random gusts (a sum of sines
with random frequencies and phases — smooth, bounded and exactly repeatable for a seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from flightmath.ops import SCALAR, Ops

CHANNELS = ("thrust", "tau_x", "tau_y", "tau_z", "phi", "theta")
KINDS = ("none", "sine", "constant", "step", "gusts")


@dataclass(frozen=True, slots=True)
class ChannelProfile:
    """One channel's disturbance. Amplitude and phase may be arrays for a batch of vehicles."""

    kind: str = "none"
    amplitude: float = 1.0
    omega_radps: float = 3.0
    phase_rad: float = 0.0
    start_s: float = 0.0  # for `step`
    seed: int = 0  # for `gusts`
    components: int = 6  # for `gusts`
    band_radps: tuple[float, float] = (0.5, 6.0)  # for `gusts`

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown disturbance kind {self.kind!r}; choose one of {', '.join(KINDS)}")


@dataclass(frozen=True, slots=True)
class DisturbanceProfile:
    """A profile per channel; channels not named are off."""

    channels: dict[str, ChannelProfile] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in self.channels:
            if name not in CHANNELS:
                raise ValueError(f"unknown disturbance channel {name!r}; channels are {', '.join(CHANNELS)}")

    def active(self) -> dict[str, ChannelProfile]:
        return {k: v for k, v in self.channels.items() if v.kind != "none"}

    def scaled(self, factor: float) -> DisturbanceProfile:
        """The same profile with every channel's amplitude × `factor` (SIM_DIST_SCALE); 1 is this very profile."""
        if factor == 1.0:
            return self
        return DisturbanceProfile({k: replace(v, amplitude=v.amplitude * factor) for k, v in self.channels.items()})

    def function(self, ops: Ops = SCALAR):
        """Returns d(t) → (d_T, d_τx, d_τy, d_τz, d_φ, d_θ) in the model's order.

        RK4 calls it three times a tick, so it is assembled once into straight-line code: identical
        channel profiles are evaluated once, and channels that are off cost nothing.
        """
        active = self.active()
        if not active:
            zero = (0.0,) * 6
            return lambda t: zero
        terms: list = []  # distinct callables
        keys: list = []
        slots = []
        for name in CHANNELS:
            p = active.get(name)
            if p is None:
                slots.append("0.0")
                continue
            key = _dedupe_key(p)
            if key is None or key not in keys:
                keys.append(key)
                terms.append(_channel_fn(p, ops))
                index = len(terms) - 1
            else:
                index = keys.index(key)
            slots.append(f"v{index}")
        body = "".join(f"    v{i} = f{i}(t)\n" for i in range(len(terms)))
        src = f"def at(t):\n{body}    return ({', '.join(slots)},)\n"
        namespace = {f"f{i}": f for i, f in enumerate(terms)}
        exec(src, namespace)  # noqa: S102 - code built above from fixed templates only
        return namespace["at"]


def _dedupe_key(p: ChannelProfile):
    """Profiles with equal scalar parameters give equal signals; array parameters are never merged."""
    values = (p.kind, p.amplitude, p.omega_radps, p.phase_rad, p.start_s, p.seed, p.components, p.band_radps)
    if any(isinstance(v, np.ndarray) for v in values):
        return None
    return values


def _channel_fn(p: ChannelProfile, ops: Ops):
    a, w, ph = p.amplitude, p.omega_radps, p.phase_rad
    sin = ops.sin
    if p.kind == "sine":
        return lambda t: a * sin(w * t + ph)
    if p.kind == "constant":
        return lambda t: a
    if p.kind == "step":
        t0 = p.start_s
        return lambda t: a if t >= t0 else 0.0 * a
    if p.kind == "gusts":
        rng = np.random.default_rng(p.seed)
        lo, hi = p.band_radps
        freqs = rng.uniform(lo, hi, p.components).tolist()
        phases = rng.uniform(0.0, 2.0 * math.pi, p.components).tolist()
        # Equal shares of the amplitude keep the sum within ±amplitude at every instant.
        share = a / p.components
        pairs = tuple(zip(freqs, phases, strict=True))
        return lambda t: share * sum(sin(f * t + q) for f, q in pairs)
    raise AssertionError(p.kind)


def paper_profile(channels=("tau_x", "tau_y", "tau_z", "phi", "theta"), amplitude=1.0, omega=3.0,
                  phase=0.0) -> DisturbanceProfile:
    """The paper's d(t) = sin(3t) on the given channels (§IV, S2 and S3)."""
    return DisturbanceProfile({c: ChannelProfile("sine", amplitude, omega, phase) for c in channels})


NAMED_PROFILES = {
    "none": lambda: DisturbanceProfile(),
    # S2: matched on the torques, unmatched on φ̇, θ̇ (the paper's text for S2 and S3).
    "paper": lambda: paper_profile(),
    # Everything the model can take, the thrust channel included.
    "paper-all": lambda: paper_profile(CHANNELS),
    "gusts": None,  # built in named_profile: it depends on the seed
}


def named_profile(name: str, seed: int = 0) -> DisturbanceProfile:
    """A profile by name; `gusts` draws its random components from `seed`."""
    if name not in NAMED_PROFILES:
        raise ValueError(f"unknown disturbance profile {name!r}; choose one of {', '.join(NAMED_PROFILES)}")
    if name == "gusts":
        return DisturbanceProfile({c: ChannelProfile("gusts", 0.5, seed=seed * 16 + i)
                                   for i, c in enumerate(CHANNELS)})
    return NAMED_PROFILES[name]()
