"""`flightstack core --hover ALT`: arm, take off and hold ALT — a check that needs no ground station.

Arms as soon as the first state arrives, climbs from where it stands along a smooth transition at
CLIMB_SPEED_MPS (continuous acceleration, as the NTSMC needs ÿ_ref), then holds the point.
"""

from __future__ import annotations

from flightcore.trajectories import Hover, Transition

CLIMB_SPEED_MPS = 1.5


class HoverCommander:
    def __init__(self, altitude_m: float):
        if not altitude_m > 0.0:
            raise ValueError(f"--hover altitude must be > 0 m, got {altitude_m}")
        self.altitude_m = altitude_m
        self.armed = False
        self.reference = Hover(0.0, 0.0, 0.0)

    def update(self, t_s: float, state: tuple) -> None:
        if not self.armed:
            x, y, z, yaw = state[0], state[1], state[2], state[8]
            self.reference = Transition.at_speed((x, y, z), (x, y, self.altitude_m), t_s, CLIMB_SPEED_MPS, yaw)
            self.armed = True

    def reset(self) -> None:
        self.armed = False


class IdleCommander:
    """Disarmed until told otherwise (the MAVLink face arms a vehicle; without it, motors stay stopped)."""

    armed = False
    reference = Hover(0.0, 0.0, 0.0)

    def update(self, t_s: float, state: tuple) -> None:
        pass

    def reset(self) -> None:
        pass
