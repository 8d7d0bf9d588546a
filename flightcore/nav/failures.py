"""Failure injection (MAV_CMD_INJECT_FAILURE, PX4's SYS_FAILURE_EN): what the core receives, made to fail.

PX4 applies a simulated failure where the data enters the flight stack, never in the world: its simulator bridge
blocks, freezes or falsifies the sensor samples it publishes (src/modules/simulation/failure_injection/
failureInjection.cpp), and a motor's output is stopped before the mixer's output goes out
(src/modules/commander/failure_detector/FailureInjector.cpp, _motor_stop_mask). The same here: `Failures.sensed`
turns the state the simulator sent (its ODOMETRY: the estimate the core flies on) into what the core sees, and
`Failures.rotor_commands` forces a stopped motor's command to 0 before it goes on the wire. The simulator goes on
being the world. While nothing is injected, the tick tests one attribute (`active`) and does nothing else.

What each failure does to the core (docs/mavlink.md, "Failure injection"):
- gyro off / stuck: the body rates the core receives stay at their last value (the controller loses its rate
  feedback, as PX4's rate loop does without a gyro: the vehicle may well crash).
- GPS off / stuck / wrong: the estimate gets no usable fix (a wrong one, PX4's +1° / +100 m, is far outside any
  innovation gate, a stuck one is a repeated old sample). It dead-reckons for DEAD_RECKONING_S (PX4's
  EKF2_NOAID_TOUT, 5 s) — the core still flies on the simulator's state then — and after that its horizontal
  position and velocity are lost: held at their last values, and `position_lost` is true (the commander's
  "position lost" failsafe: PX4's mode fallback, failsafe.cpp checkModeFallback → Descend).
- accel, mag, baro off / stuck: the IMU and baro streams relay the values the sensor had when it failed
  (`Failures.sensor`, on the HIL_SENSOR the core keeps); the core's estimate (ODOMETRY) carries no accelerometer,
  magnetometer or barometer term, and PX4's EKF2 flies on without one of them (GPS height, GPS yaw), so the flight
  goes on unchanged. The gyro's HIL_SENSOR fields are held too.
- battery off: the pack reads empty (0 %): the battery failsafe (BAT_CRIT_THR) lands.
- motor N off (N as PX4 counts, 1…4 = HIL_ACTUATOR_CONTROLS channel N; 0 = all): its command is 0.
FAILURE_TYPE_OK clears a unit (every type of it).
"""

from __future__ import annotations

import copy

from flightmath.state import MeasuredState

# MAVLink's FAILURE_UNIT and FAILURE_TYPE (common.xml), as PX4's vehicle_command.msg numbers them.
GYRO, ACCEL, MAG, BARO, GPS = 0, 1, 2, 3, 4
BATTERY, MOTOR = 100, 101
OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT = range(8)
UNIT_NAMES = {GYRO: "gyro", ACCEL: "accel", MAG: "mag", BARO: "baro", GPS: "GPS", 5: "optical flow", 6: "vio",
              7: "distance sensor", 8: "airspeed", BATTERY: "battery", MOTOR: "motor", 102: "servo",
              103: "avoidance", 104: "RC signal", 105: "MAVLink signal"}
TYPE_NAMES = {OK: "ok", OFF: "off", STUCK: "stuck", GARBAGE: "garbage", WRONG: "wrong", SLOW: "slow",
              DELAYED: "delayed", INTERMITTENT: "intermittent"}
# The (unit → types) this vehicle applies: PX4's simulator's own (failureInjection.cpp: sensors off/stuck, GPS
# off/stuck/wrong; FailureInjector.cpp: motor off), battery off as PX4's failure-injection catalogue has it.
SUPPORTED: dict[int, frozenset[int]] = {
    GYRO: frozenset({OK, OFF, STUCK}), ACCEL: frozenset({OK, OFF, STUCK}), MAG: frozenset({OK, OFF, STUCK}),
    BARO: frozenset({OK, OFF, STUCK}), GPS: frozenset({OK, OFF, STUCK, WRONG}),
    BATTERY: frozenset({OK, OFF}), MOTOR: frozenset({OK, OFF}),
}
MOTORS = 4
# HIL_SENSOR's fields of each sensor unit: what the IMU and baro streams (SCALED_IMU, HIGHRES_IMU, SCALED_PRESSURE,
# VIBRATION, ALTITUDE) relay of the simulator's sensors.
SENSOR_FIELDS = {GYRO: ("xgyro", "ygyro", "zgyro"), ACCEL: ("xacc", "yacc", "zacc"), MAG: ("xmag", "ymag", "zmag"),
                 BARO: ("abs_pressure", "pressure_alt")}
DEAD_RECKONING_S = 5.0  # PX4's EKF2_NOAID_TOUT default: inertial dead reckoning without aiding, then lost


class Failures:
    """The failures injected now. Changed only between ticks (the MAVLink face's command handler)."""

    def __init__(self):
        self.injected: dict[int, int] = {}  # sensor or battery unit → its failure type (motors: motors_off)
        self.motors_off: frozenset[int] = frozenset()  # 0-based channels whose command is forced to 0
        self.active = False  # anything injected: the tick's one test
        self.position_lost = False  # the estimate has lost its horizontal position (GPS, after dead reckoning)
        self.battery_off = False
        self._gps_since_s: float | None = None  # simulated time the GPS failed at
        self._held: MeasuredState | None = None  # the last good state (what a lost quantity stays at)
        self._rates_held: tuple | None = None
        self._samples_held: dict[int, tuple] = {}  # sensor unit → its HIL_SENSOR fields when it failed

    def inject(self, unit: int, kind: int, instance: int) -> str:
        """Apply one supported (unit, type, instance) → what to announce (PX4's "CMD_INJECT_FAILURE, …")."""
        name = UNIT_NAMES[unit]
        if unit == MOTOR:
            chosen = range(MOTORS) if instance == 0 else (instance - 1,)
            if kind == OK:
                self.motors_off = self.motors_off.difference(chosen)
            else:
                self.motors_off = self.motors_off.union(chosen)
            which = "motors" if instance == 0 else f"motor {instance}"
        else:
            newly = unit not in self.injected  # a change of type (stuck → off) keeps what was held and when
            if kind == OK:
                self.injected.pop(unit, None)
            else:
                self.injected[unit] = kind
            which = name
            if kind == OK or newly:
                self._samples_held.pop(unit, None)
                if unit == GPS:
                    self._gps_since_s = None  # set at the next tick: the time it failed
                    self.position_lost = False
                elif unit == GYRO:
                    self._rates_held = None
        self.battery_off = self.injected.get(BATTERY) == OFF
        self.active = bool(self.injected or self.motors_off)
        return f"CMD_INJECT_FAILURE, {which} {TYPE_NAMES[kind]}"

    def sensed(self, t_s: float, m: MeasuredState) -> MeasuredState:
        """The state the simulator sent → the state the core's failed sensors let it see."""
        injected = self.injected
        if GPS in injected:
            if self._gps_since_s is None or t_s < self._gps_since_s:  # failed now, or the clock restarted
                self._gps_since_s = t_s
            if t_s - self._gps_since_s >= DEAD_RECKONING_S:
                self.position_lost = True
                h = self._held if self._held is not None else m
                m = m._replace(x_m=h.x_m, y_m=h.y_m, vx_nwu_mps=h.vx_nwu_mps, vy_nwu_mps=h.vy_nwu_mps)
            else:
                self._held = m
        if GYRO in injected:
            if self._rates_held is None:
                self._rates_held = (m.p_radps, m.q_radps, m.r_radps)
            p, q, r = self._rates_held
            m = m._replace(p_radps=p, q_radps=q, r_radps=r)
        return m

    def sensor(self, msg):
        """The simulator's latest HIL_SENSOR → as the failed sensors give it to the streams: a sensor off sends no
        new sample and a stuck one repeats its last, so either shows the values it had when it failed."""
        if msg is None or not any(u in SENSOR_FIELDS for u in self.injected):
            return msg
        out = copy.copy(msg)
        for unit in self.injected:
            names = SENSOR_FIELDS.get(unit)
            if names is not None:
                held = self._samples_held.setdefault(unit, tuple(getattr(msg, n) for n in names))
                for name, value in zip(names, held, strict=True):
                    setattr(out, name, value)
        return out

    def rotor_commands(self, commands: tuple) -> tuple:
        """The commands for the wire: a stopped motor's is 0."""
        off = self.motors_off
        if not off:
            return commands
        return tuple(0.0 if i in off else u for i, u in enumerate(commands))

    def describe(self) -> str:
        """What is injected now, for a status line ("none" when nothing)."""
        parts = [f"{UNIT_NAMES[u]} {TYPE_NAMES[k]}" for u, k in sorted(self.injected.items())]
        parts += [f"motor {i + 1} off" for i in sorted(self.motors_off)]
        return ", ".join(parts) or "none"
