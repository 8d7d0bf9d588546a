"""A fly-through mission's total time against the same mission flown stop-and-go, with the same speed limits
(MPC_XY_CRUISE, MPC_ACC_HOR, MPC_JERK_AUTO, NAV_ACC_RAD): the in-process vehicle (tests/vehicle_harness.py,
NTSMC against the simulator's model, simulated time) flies it once as PX4 does — through every waypoint without a
hold time, at PX4's corner speed — and once stopping at every waypoint (the executor's `fly_through` off).

    python bench/bench_mission_flythrough.py

Prints the simulated seconds from MISSION_START to the last item reached, side by side, and the speed at each
waypoint as MISSION_ITEM_REACHED came. It is short (two flights of about a minute of simulated time).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from missionproto import item, upload  # noqa: E402
from pymavlink.dialects.v20 import common as M  # noqa: E402
from vehicle_harness import InProcessVehicle  # noqa: E402

from flightmath.geo import DEFAULT_HOME  # noqa: E402

# A survey-like tour, 5 m up: right angles, a 45° turn, an acute one, a straight-on waypoint; the last one stops.
TOUR_NE = [(30.0, 0.0), (30.0, 30.0), (60.0, 60.0), (60.0, 90.0), (30.0, 60.0), (0.0, 60.0), (-30.0, 60.0),
           (-30.0, 0.0)]
ALT_M = 5.0


def plan():
    items = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=ALT_M, home=DEFAULT_HOME)]
    items += [item(k, M.MAV_CMD_NAV_WAYPOINT, n, e, ALT_M, DEFAULT_HOME) for k, (n, e) in enumerate(TOUR_NE, 1)]
    return items


def fly(fly_through: bool) -> tuple[float, list[float], float]:
    """→ (simulated s from the first waypoint leg to the last item, speed at each waypoint, wall s)."""
    wall = time.perf_counter()
    v = InProcessVehicle()
    v.commander.mission.fly_through = fly_through
    c = v.client("api")
    c.expect("HOME_POSITION")
    items = plan()
    assert upload(c, items, clock=c.clock) == M.MAV_MISSION_ACCEPTED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    speeds, t_takeoff = [], None
    last = len(items) - 1
    while True:
        m = c.expect("MISSION_ITEM_REACHED", timeout_s=300)
        s = v.commander._state
        if m.seq == 0:
            t_takeoff = c.clock()
        else:
            speeds.append(math.hypot(s.vx_nwu_mps, s.vy_nwu_mps))
        if m.seq == last:
            return c.clock() - t_takeoff, speeds, time.perf_counter() - wall


def main() -> int:
    legs = sum(math.dist(a, b) for a, b in zip([(0.0, 0.0), *TOUR_NE[:-1]], TOUR_NE, strict=True))
    print(f"mission: take-off to {ALT_M:g} m, then {len(TOUR_NE)} waypoints, {legs:.0f} m of legs; "
          "MPC_XY_CRUISE 5 m/s, MPC_ACC_HOR 3 m/s², MPC_JERK_AUTO 4 m/s³, NAV_ACC_RAD 2 m (PX4's defaults)")
    through, v_through, w1 = fly(True)
    stop, v_stop, w2 = fly(False)
    print(f"{'':24s}{'fly-through':>14s}{'stop-and-go':>14s}")
    print(f"{'time after take-off, s':24s}{through:14.1f}{stop:14.1f}")
    print(f"{'  saved':24s}{stop - through:14.1f} s ({100 * (stop - through) / stop:.0f} %)")
    for k, (a, b) in enumerate(zip(v_through, v_stop, strict=True), 1):
        print(f"{f'speed at waypoint {k}, m/s':24s}{a:14.2f}{b:14.2f}")
    print(f"(wall time {w1:.1f} s and {w2:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
