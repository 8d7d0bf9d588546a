"""Typed records passed between the layers of the flight core (NWU world, FLU body, SI units).

The controllers see the state as flightmath.state.MeasuredState (an estimate; the truth when noise is off), with
fields that may be floats (one vehicle) or numpy arrays (a batch of vehicles).
"""

from __future__ import annotations

from typing import NamedTuple


class Reference(NamedTuple):
    """A point of a reference trajectory: position, its first two derivatives, and yaw with its derivatives."""

    x_m: float
    y_m: float
    z_m: float
    vx_mps: float
    vy_mps: float
    vz_mps: float
    ax_mps2: float
    ay_mps2: float
    az_mps2: float
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    yaw_acc_radps2: float = 0.0


class AttitudeReference(NamedTuple):
    """An attitude target, flown by the attitude loop with no position loop (OFFBOARD's SET_ATTITUDE_TARGET; the
    sticks' STABILIZED and ALTCTL). NWU world, FLU body, ZYX Euler angles (docs/control.md, "Attitude targets").

    Its first twelve fields are Reference's, with the same meaning, so whatever reads a tick's reference (telemetry,
    the flight log) reads this too: x, y are where the target began (for the tracking errors only); z_m, vz_mps,
    az_mps2 are the altitude channel's reference when `thrust_n` is None; yaw_rad is the target yaw and
    yaw_rate_radps its rate (a feed-forward). The controllers tell the two apart with one `type(ref) is` check.
    """

    x_m: float
    y_m: float
    z_m: float
    vx_mps: float
    vy_mps: float
    vz_mps: float
    ax_mps2: float
    ay_mps2: float
    az_mps2: float
    yaw_rad: float
    yaw_rate_radps: float
    yaw_acc_radps2: float
    roll_rad: float  # target roll φ
    pitch_rad: float  # target pitch θ
    thrust_n: float | None  # collective thrust along +z body [N]; None: the altitude law tracks z_m, vz_mps, az_mps2
    body_rates_radps: tuple | None = None  # (P, Q, R) FLU: a rate target (roll/pitch/yaw above are its integral)


class Wrench(NamedTuple):
    """Collective thrust along +z body and body torques (eq 6)."""

    thrust_n: float
    tau_x_nm: float
    tau_y_nm: float
    tau_z_nm: float
