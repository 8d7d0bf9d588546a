"""Sliding-mode altitude and attitude control with exact model inversion (docs/control.md, "NTSMC").

One controller class serves NTSMC, FOSMC and SOSMC (with or without HGA): they share the position
loop and the equivalent control, and differ only in their per-channel sliding law.

Equivalent control, exact:
    T = m·(g + z̈_d)/(cφ·cθ)                      (eqs 23–24 corrected)
    Ṗ_d = φ̈_d − ψ̈_d·sθ − ψ̇θ̇·cθ
    Q̇_d = θ̈_d·cφ + ψ̈_d·sφcθ − φ̇θ̇·sφ + φ̇ψ̇·cφcθ − θ̇ψ̇·sφsθ
    Ṙ_d = −θ̈_d·sφ + ψ̈_d·cφcθ − φ̇θ̇·cφ − φ̇ψ̇·sφcθ − θ̇ψ̇·cφsθ
    τx = Ixx·Ṗ_d − (Iyy − Izz)QR − Jr·Q·W_G,  τy = Iyy·Q̇_d − (Izz − Ixx)PR + Jr·P·W_G,
    τz = Izz·Ṙ_d − (Ixx − Iyy)PQ
then each channel's switching term is added (−c2·sgn σ for NTSMC), in N or N·m as the paper has it.
This replaces the paper's (32), (37), (38), which carry typos and couple the axes.

An AttitudeReference (an attitude target: OFFBOARD's SET_ATTITUDE_TARGET, STABILIZED, ALTCTL) is the attitude
laws' native input, the position loop skipped: φ_ref, θ_ref go through the position loop's own command filters
(so φ̇_ref, φ̈_ref, θ̇_ref, θ̈_ref are consistent, and a switch between the two paths is seamless); ψ_ref, ψ̇_ref,
ψ̈_ref are taken as given, as in the position path. Its thrust is flown as given, or, without one, the altitude
law holds its z reference (docs/control.md, "Attitude targets").
"""

from __future__ import annotations

from flightcore.control.controllers.gains import PositionGains
from flightcore.control.controllers.position import PositionLoop
from flightcore.control.types import AttitudeReference, Reference, Wrench
from flightmath.airframe import Airframe
from flightmath.frames import wrap_pi
from flightmath.ops import SCALAR, Ops
from flightmath.state import MeasuredState


class SlidingModeController:
    """Altitude + attitude sliding-mode control under a position outer loop.

    After each `update`, `sigma` holds (σz, σφ, σθ, σψ) and `attitude_sp` (φ_ref, θ_ref, ψ_ref).
    """

    has_sigma = True

    def __init__(self, name: str, laws, position: PositionGains, airframe: Airframe, ops: Ops = SCALAR):
        self.name = name
        self.z_law, self.roll_law, self.pitch_law, self.yaw_law = laws
        self.position = PositionLoop(position, airframe.gravity_mps2, ops)
        self.ops = ops
        a = airframe
        self.m, self.g = a.mass_kg, a.gravity_mps2
        self.ixx, self.iyy, self.izz, self.jr = a.ixx_kgm2, a.iyy_kgm2, a.izz_kgm2, a.rotor_inertia_kgm2
        self.sigma = (0.0, 0.0, 0.0, 0.0)
        self.attitude_sp = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        for law in (self.z_law, self.roll_law, self.pitch_law, self.yaw_law):
            law.reset()
        self.position.reset()

    def update(self, s: MeasuredState, ref: Reference, dt: float, saturated=False, rotor_gyro_radps=0.0) -> Wrench:
        o = self.ops
        sin, cos = o.sin, o.cos
        if type(ref) is AttitudeReference:  # the one check the position path pays
            acc_z, sig_z, sw_z, (phr, dphr, ddphr), (thr, dthr, ddthr) = self._attitude_target(s, ref, dt, saturated)
        else:
            acc_z, sig_z, sw_z = self.z_law.update(s.z_m - ref.z_m, s.vz_nwu_mps - ref.vz_mps, ref.az_mps2, dt,
                                                   saturated)
            (phr, dphr, ddphr), (thr, dthr, ddthr) = self.position.update(s, ref, dt)

        phi, theta = s.roll_rad, s.pitch_rad
        p, q, r = s.p_radps, s.q_radps, s.r_radps
        sf, cf, st, ct = sin(phi), cos(phi), sin(theta), cos(theta)
        # Euler rates from body rates, eqs (16)–(18) (the unmatched d_φ, d_θ are unknown to the core).
        qs_rc = q * sf + r * cf
        dphi = p + qs_rc * st / ct
        dtheta = q * cf - r * sf
        dpsi = qs_rc / ct

        e_psi = wrap_pi(s.yaw_rad - ref.yaw_rad)
        ddphi, sig_f, sw_f = self.roll_law.update(phi - phr, dphi - dphr, ddphr, dt, saturated)
        ddtheta, sig_t, sw_t = self.pitch_law.update(theta - thr, dtheta - dthr, ddthr, dt, saturated)
        ddpsi, sig_p, sw_p = self.yaw_law.update(e_psi, dpsi - ref.yaw_rate_radps, ref.yaw_acc_radps2, dt,
                                                 saturated)

        # Body accelerations that realise η̈_d exactly (derivative of the inverse of eqs 16–18).
        dp_d = ddphi - ddpsi * st - dpsi * dtheta * ct
        dq_d = (ddtheta * cf + ddpsi * sf * ct - dphi * dtheta * sf + dphi * dpsi * cf * ct
                - dtheta * dpsi * sf * st)
        dr_d = (-ddtheta * sf + ddpsi * cf * ct - dphi * dtheta * cf - dphi * dpsi * sf * ct
                - dtheta * dpsi * cf * st)
        w_g = rotor_gyro_radps
        ixx, iyy, izz, jr = self.ixx, self.iyy, self.izz, self.jr
        tilt = o.maximum(cf * ct, 0.1)  # beyond ~84° of tilt the thrust cannot hold altitude anyway
        thrust = self.m * (self.g + acc_z) / tilt + sw_z
        tau_x = ixx * dp_d - (iyy - izz) * q * r - jr * q * w_g + sw_f
        tau_y = iyy * dq_d - (izz - ixx) * p * r + jr * p * w_g + sw_t
        tau_z = izz * dr_d - (ixx - iyy) * p * q + sw_p

        self.sigma = (sig_z, sig_f, sig_t, sig_p)
        self.attitude_sp = (phr, thr, ref.yaw_rad)
        return Wrench(thrust, tau_x, tau_y, tau_z)

    def _attitude_target(self, s: MeasuredState, ref: AttitudeReference, dt: float, saturated):
        """The altitude channel's (acc_z, σz, switch) and the filtered roll and pitch references of an attitude
        target. A given thrust T comes out of `thrust = m·(g + acc_z)/tilt + switch` exactly as (−g, 0, T): the
        altitude law does not run and the thrust is not tilt-compensated (PX4 flies an attitude target's thrust
        along the body axis as it is)."""
        if ref.thrust_n is None:
            acc_z, sig_z, sw_z = self.z_law.update(s.z_m - ref.z_m, s.vz_nwu_mps - ref.vz_mps, ref.az_mps2, dt,
                                                   saturated)
        else:
            acc_z, sig_z, sw_z = -self.g, 0.0, ref.thrust_n
        pos = self.position
        return (acc_z, sig_z, sw_z, pos.roll_filter.update(ref.roll_rad, dt),
                pos.pitch_filter.update(ref.pitch_rad, dt))
