"""Offboard setpoints from SET_POSITION_TARGET_LOCAL_NED (in every local and body frame, converted to NWU on
arrival), SET_POSITION_TARGET_GLOBAL_INT and SET_ATTITUDE_TARGET, handed to the commander (flightcore.nav.offboard
checks their fields; the commander flies them in OFFBOARD and watches the stream for its loss). A position is also
held to the vehicle's bounds (flightcore.nav.bounds): a latitude/longitude on Earth, within home's distance limit
or the geofence, under the ceiling; a yaw within ±2π, flown wrapped. A rejected setpoint is counted and said, at
most once a second of simulated time, and is not flown: the vehicle goes on with the last good one (and a stream
of only rejected ones ends in the offboard-loss failsafe).

PX4's mavlink_receiver drops a non-finite setpoint silently and leaves positions to its geofence failsafe; we say
why, and refuse a position outside the fence before it is flown.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from pymavlink.dialects.v20 import common as M

from flightcore.nav import bounds, geofence
from flightcore.nav.offboard import (
    FRAME_NAMES,
    IGNORE_POS,
    IGNORE_YAW,
    NOT_PX4_FRAMES,
    attitude_setpoint_from_frd,
    setpoint_from_ned,
    setpoint_in_frame,
)
from flightmath.frames import wrap_pi
from flightmath.geo import Home, geodetic_to_ned
from flightmath.state import MeasuredState
from flightproto.statustext import Severity

_GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
SAY_EVERY_US = 1_000_000


class Setpoints:
    def __init__(self, commander, origin: Home, now_us: Callable[[], int], say: Callable[[str, Severity], None],
                 state: Callable[[], MeasuredState | None] = lambda: None):
        """`state()`: the vehicle's latest MeasuredState (None before the first), for the frames that move or turn
        with the vehicle."""
        self.commander, self.origin, self.now_us, self.say, self.state = commander, origin, now_us, say, state
        self.rejected = 0
        self._said_us = -10**12
        self._not_px4_said: set[int] = set()  # frames PX4 refuses, flown by the spec: said once each

    def handle(self, link, msg) -> None:
        t_us = self.now_us()
        uses_position = msg.type_mask & IGNORE_POS != IGNORE_POS
        pos_ned = (0.0, 0.0, 0.0)
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            if msg.coordinate_frame not in _GLOBAL_FRAMES:
                return self._reject(t_us, f"offboard frame {msg.coordinate_frame} is not supported")
            if uses_position:
                lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
                problem = bounds.lat_lon(lat, lon)
                if problem:
                    return self._reject(t_us, f"offboard position: {problem}")
                rel = msg.coordinate_frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                pos_ned = geodetic_to_ned(self.origin, lat, lon, msg.alt + (self.origin.alt_m if rel else 0.0))
        if not msg.type_mask & IGNORE_YAW and math.isfinite(msg.yaw):  # (offboard.py refuses a non-finite one)
            _, problem = bounds.heading(msg.yaw)  # said as the client sent it (NED)
            if problem:
                return self._reject(t_us, f"offboard {problem}")
        vel, acc = (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz)
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            sp, reason = setpoint_from_ned(t_us * 1e-6, msg.type_mask, pos_ned, vel, acc, msg.yaw, msg.yaw_rate,
                                           self.state())
        else:  # every frame converted to NWU here, once (flightcore.nav.offboard)
            sp, reason = setpoint_in_frame(t_us * 1e-6, msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z),
                                           vel, acc, msg.yaw, msg.yaw_rate, self.state())
        if sp is None:
            return self._reject(t_us, reason)
        sp, problem = self._bounded(sp)
        if sp is None:
            return self._reject(t_us, problem)
        frame = msg.coordinate_frame
        if frame in NOT_PX4_FRAMES and frame not in self._not_px4_said and msg.get_type().endswith("LOCAL_NED"):
            self._not_px4_said.add(frame)
            self.say(f"offboard frame {FRAME_NAMES[frame]}: flown as the MAVLink spec defines it (PX4 refuses it)",
                     Severity.NOTICE)
        self.commander.offboard(sp)

    def handle_attitude(self, link, msg) -> None:
        """SET_ATTITUDE_TARGET: an attitude or body-rate target with thrust (flightcore.nav.offboard)."""
        t_us = self.now_us()
        sp, reason = attitude_setpoint_from_frd(t_us * 1e-6, msg.type_mask, tuple(msg.q), msg.body_roll_rate,
                                                msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust)
        if sp is None:
            return self._reject(t_us, reason)
        self.commander.offboard(sp)

    def _bounded(self, sp):
        """→ (the setpoint with its yaw wrapped to [−π, π), "") or (None, why not)."""
        c = self.commander
        limits = bounds.Limits(c.home, c.settings.fence_radius_m, c.settings.fence_height_m)
        if sp.position is not None:
            # No floor: an offboard landing may aim a little under the ground, as the vehicle's own does.
            problem = bounds.point(sp.position, limits, low_m=None) or geofence.target_problem(
                c.fence, sp.position[:2], c.settings.fence_action)
            if problem:
                return None, f"offboard position: {problem}"
        if sp.yaw_rad is not None:
            sp = replace(sp, yaw_rad=wrap_pi(sp.yaw_rad))
        return sp, ""

    def _reject(self, t_us: int, reason: str) -> None:
        self.rejected += 1
        if t_us - self._said_us > SAY_EVERY_US:  # say it, but not at the stream's rate
            self._said_us = t_us
            self.say(f"rejected: {reason}", Severity.WARNING)
