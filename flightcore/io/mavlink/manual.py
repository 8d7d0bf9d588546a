"""The pilot's inputs: MANUAL_CONTROL (sticks) and FOLLOW_TARGET (the target of follow-me), checked and handed to the
commander (flightcore.nav.sticks and flightcore.nav.follow say what the modes make of them).

PX4 (src/modules/mavlink/mavlink_receiver.cpp): handle_message_manual_control drops a MANUAL_CONTROL addressed to
another system (`target` not 0 and not this vehicle), scales x, y, r by 1/1000 and z (0 … 1000) to [−1, 1], leaves an
out-of-range axis at zero, and does nothing with it while COM_RC_IN_MODE says RC only (0) or no sticks (4);
handle_message_follow_target passes lat/lon (degE7), alt (m AMSL) and vel on to the target estimator. Here a message
with an axis out of range (other than INT16_MAX, the spec's "axis not used", read centred) or a FOLLOW_TARGET
that is no place on Earth, too far from home, or with a non-finite or absurd velocity is refused, said (at most
once a second of simulated time per kind) and not flown: the vehicle goes on with the last good one — and a stream
of only refused sticks ends in the manual control loss failsafe.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from flightcore.nav import bounds
from flightcore.nav.follow import TargetFix
from flightcore.nav.sticks import sticks_from_wire
from flightmath.frames import ned_to_nwu
from flightmath.geo import Home, geodetic_to_ned
from flightproto.statustext import Severity

SAY_EVERY_US = 1_000_000
RC_IN_RC_ONLY, RC_IN_DISABLED = 0, 4  # COM_RC_IN_MODE values under which MANUAL_CONTROL is not flown
FT_POS, FT_VEL = 1, 2  # FOLLOW_TARGET est_capabilities bits
MAX_TARGET_SPEED_MPS = 30.0


class PilotInputs:
    def __init__(self, sysid: int, commander, origin: Home, now_us: Callable[[], int],
                 rc_in_mode: Callable[[], int], say: Callable[[str, Severity], None]):
        self.sysid, self.commander, self.origin, self.now_us = sysid, commander, origin, now_us
        self.rc_in_mode, self.say = rc_in_mode, say
        self.rejected = 0
        self._said_us: dict[str, int] = {}

    def manual_control(self, link, msg) -> None:
        if msg.target not in (0, self.sysid):  # for another vehicle: not ours to refuse (PX4 drops it too)
            return
        t_us = self.now_us()
        mode = self.rc_in_mode()
        if mode in (RC_IN_RC_ONLY, RC_IN_DISABLED):
            return self._reject(t_us, "manual", f"manual control ignored: COM_RC_IN_MODE is {mode} "
                                               f"({'RC only' if mode == RC_IN_RC_ONLY else 'stick input off'})")
        sticks, why = sticks_from_wire(msg.x, msg.y, msg.z, msg.r, msg.buttons)
        if sticks is None:
            return self._reject(t_us, "manual", why)
        self.commander.manual(sticks, t_us * 1e-6)

    def follow_target(self, link, msg) -> None:
        t_us = self.now_us()
        if not msg.est_capabilities & FT_POS:
            return self._reject(t_us, "follow", "follow target without a position (est_capabilities bit 0)")
        lat, lon = msg.lat / 1e7, msg.lon / 1e7
        problem = bounds.lat_lon(lat, lon) or bounds.finite("follow target altitude", msg.alt, "m")
        if problem:
            return self._reject(t_us, "follow", f"follow target: {problem}")
        pos = ned_to_nwu(geodetic_to_ned(self.origin, lat, lon, msg.alt))
        c = self.commander
        problem = bounds.point(pos, bounds.Limits(c.home), low_m=None)
        if problem:
            return self._reject(t_us, "follow", f"follow target: {problem}")
        vel = None
        if msg.est_capabilities & FT_VEL:
            v = tuple(float(x) for x in msg.vel)
            if not all(math.isfinite(x) and abs(x) <= MAX_TARGET_SPEED_MPS for x in v):
                return self._reject(t_us, "follow", f"follow target velocity {v} m/s is not finite or beyond "
                                                    f"{MAX_TARGET_SPEED_MPS:g}")
            vel = ned_to_nwu(v)
        c.follow_target(TargetFix(t_us * 1e-6, pos, vel))

    def _reject(self, t_us: int, kind: str, reason: str) -> None:
        self.rejected += 1
        if t_us - self._said_us.get(kind, -10**12) > SAY_EVERY_US:  # said, but not at the stream's rate
            self._said_us[kind] = t_us
            self.say(f"rejected: {reason}", Severity.WARNING)
