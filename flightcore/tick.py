"""The flight core's 1 kHz tick, in one fixed order (no I/O here; the loop around it does that):

    read state → commander → setpoint → control step (position loop → altitude/attitude → mixer) → motor commands

The commander runs at 50 Hz (every COMMANDER_DIVISOR ticks) on the simulator's clock. Changes asked for
from outside the tick (parameters, gains, commands) are queued and applied only at a tick boundary.
A non-finite output is never sent: the control step (flightcore.control.step) counts on the tick to report it,
falls back to the last good commands and resets the controller.

Each tick produces one frozen `TickRecord`; the loop sends its commands, and the flight log, the telemetry and
the MAVLink streams read it (`core.last`) — nothing outside reads the core's own fields.
"""

from __future__ import annotations

from collections import deque
from functools import partial
from typing import NamedTuple

from flightcore.control.controllers import make_controller
from flightcore.control.controllers.gains import GainSet
from flightcore.control.step import STOPPED, ControlStep
from flightcore.control.types import Reference, Wrench
from flightcore.nav.failures import Failures
from flightmath.airframe import Airframe
from flightmath.state import MeasuredState

COMMANDER_DIVISOR = 20  # 1 kHz / 20 = 50 Hz
NOMINAL_DT_US = 1000
MAX_DT_US = 50_000  # a longer gap is a restart or a jump, not a tick
ZERO_WRENCH = Wrench(0.0, 0.0, 0.0, 0.0)


class TickRecord(NamedTuple):
    """What one tick saw and did. Disarmed: no reference or set-point, zero wrench, motors stopped."""

    t_us: int
    measured: MeasuredState  # the state the tick ran on
    armed: bool
    mode: object  # the commander's mode (flightproto.modes.Mode) after this tick's update
    reference: Reference | None  # the point tracked
    attitude_sp: tuple | None  # (roll, pitch, yaw) [rad] the controller asked for
    wrench: Wrench  # demanded of the mixer (before it clips)
    commands: tuple  # Ω_i/Ω_max sent to the simulator
    rotor_speeds_radps: tuple  # commanded Ω_i (signed in the `paper` config)
    saturated: bool  # the mixer clipped a rotor
    sigma: tuple | None  # the sliding variables (σz, σφ, σθ, σψ); None for controllers without
    nonfinite: bool  # the controller's output was not finite; the last good commands were sent


_record = partial(tuple.__new__, TickRecord)  # without the NamedTuple's Python-level __new__ (≈ 0.2 µs a tick)


class FlightCore:
    def __init__(self, controller: str, gains: GainSet, airframe: Airframe, commander, thrust_reversible: bool):
        self.controller_name, self.gains, self.airframe = controller, gains, airframe
        self.step = ControlStep(make_controller(controller, gains, airframe), airframe, thrust_reversible)
        self.commander = commander
        # Injected failures (flightcore.nav.failures): the commander's, so that its failsafes see them too.
        self.failures = getattr(commander, "failures", None) or Failures()
        self.events: deque = deque()  # what the commander said (nav.commander.Event), reported between ticks
        if hasattr(commander, "on_event"):
            commander.on_event = self.events.append
        self.thrust_reversible = thrust_reversible
        self.pending: deque = deque()  # callables(core) applied at the next tick boundary
        self.ticks = 0
        self.nonfinite = 0  # ticks whose output was not finite, since start
        self.last_t_us: int | None = None
        self.last: TickRecord | None = None  # the latest tick's record

    @property
    def controller(self):
        return self.step.controller

    def request(self, change) -> None:
        """Queue `change(core)` to run between two ticks (thread-safe: deque.append is atomic)."""
        self.pending.append(change)

    def reset(self) -> None:
        """Forget the past (a new simulator, a time jump): controller memory, commander, clock."""
        self.step.reset()
        self.commander.reset()
        self.last_t_us = None
        self.ticks = 0  # ticks since the clock (re)started: the slow loops run on its divisors

    def set_controller(self, name: str, gains: GainSet | None = None) -> None:
        self.controller_name, self.gains = name, gains or self.gains
        self.step.controller = make_controller(name, self.gains, self.airframe)

    def tick(self, t_us: int, measured: MeasuredState) -> TickRecord:
        """One tick for the state measured at t_us → its record (the four motor commands among it)."""
        while self.pending:
            self.pending.popleft()(self)
        if self.last_t_us is None or not 0 < t_us - self.last_t_us <= MAX_DT_US:
            if self.last_t_us is not None:
                self.reset()
            dt = NOMINAL_DT_US * 1e-6
        else:
            dt = (t_us - self.last_t_us) * 1e-6
        self.last_t_us = t_us
        t = t_us * 1e-6
        failures = self.failures
        if failures.active:  # an injected sensor failure: the state as the core's failed sensors give it
            measured = failures.sensed(t, measured)

        commander = self.commander
        if self.ticks % COMMANDER_DIVISOR == 0:
            # the last tick's motor commands drain the battery
            commander.update(t, measured, STOPPED if self.last is None else self.last.commands)
        self.ticks += 1
        status = commander.status
        if not status.armed:  # disarmed means motors stopped
            self.step.reset()
            rec = self.last = _record((t_us, measured, False, status.mode, None, None, ZERO_WRENCH, STOPPED, STOPPED,
                                       False, self.step.controller.sigma, False))
            return rec

        ref = commander.reference.at(t)
        out = self.step(measured, ref, dt)
        if out.nonfinite:
            self.nonfinite += 1
        ctl = self.step.controller
        commands = failures.rotor_commands(out.commands) if failures.active else out.commands  # a motor off: 0
        rec = self.last = _record((t_us, measured, True, status.mode, ref, ctl.attitude_sp, out.wrench, commands,
                                   out.rotor_speeds_radps, out.saturated, ctl.sigma, out.nonfinite))
        return rec
