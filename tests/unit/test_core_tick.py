"""The flight core's tick (flightcore/tick.py) on its own: order, guards, its record, and what it never sends."""

import dataclasses
import math

import pytest

from flightcore.control.controllers.presets import GAIN_SETS
from flightcore.control.mixer import Mixer
from flightcore.control.step import ControlStep
from flightcore.control.types import Reference, Wrench
from flightcore.nav.commander import Arm, Commander, Takeoff
from flightcore.tick import COMMANDER_DIVISOR, FlightCore, TickRecord
from flightmath.airframe import Airframe
from flightmath.rotors import squared_speeds_of_commands
from flightmath.state import MeasuredState
from flightproto.modes import Mode

AF = Airframe()
AT_REST = MeasuredState(*(0.0,) * 12)


def hover(alt=2.0):
    return Commander(start_requests=(Arm(), Takeoff(alt)))


def core(commander=None, config="realistic", controller="ntsmc"):
    return FlightCore(controller, GAIN_SETS[config], AF, commander or hover(),
                      thrust_reversible=config == "paper")


def test_disarmed_means_motors_stopped():
    c = core(Commander())
    for k in range(50):
        rec = c.tick(k * 1000, AT_REST)
        assert rec.commands == (0.0, 0.0, 0.0, 0.0) and rec.rotor_speeds_radps == (0.0, 0.0, 0.0, 0.0)
        assert not rec.armed and rec.reference is None and rec.attitude_sp is None and rec.wrench == (0, 0, 0, 0)
    assert not c.commander.armed and c.last is rec


def test_the_tick_record_holds_what_the_tick_saw_and_did():
    c = core()
    c.tick(6000, AT_REST)  # the first state on the ground (a first state in the air would be taken over)
    m = AT_REST._replace(z_m=0.3, vz_nwu_mps=0.1)
    rec = c.tick(7000, m)
    assert isinstance(rec, TickRecord) and c.last is rec
    assert rec.t_us == 7000 and rec.measured is m and rec.armed and rec.mode is Mode.AUTO_TAKEOFF
    assert isinstance(rec.reference, Reference) and rec.reference == c.commander.reference.at(7000 * 1e-6)
    assert isinstance(rec.wrench, Wrench) and rec.wrench.thrust_n > 0.0
    assert rec.attitude_sp == c.controller.attitude_sp and len(rec.sigma) == 4
    assert rec.rotor_speeds_radps == pytest.approx([u * AF.omega_max_radps for u in rec.commands], rel=1e-12)
    assert not rec.saturated and not rec.nonfinite
    with pytest.raises(AttributeError):  # frozen: a reader on another thread sees the tick as it was
        rec.armed = False
    later = c.tick(8000, m)
    assert later is not rec and rec.t_us == 7000  # a new record each tick; the old one unchanged
    assert not dataclasses.is_dataclass(rec)


def test_hover_commander_arms_and_climbs():
    c = core()
    rec = c.tick(0, AT_REST)
    u = rec.commands
    assert rec.armed and all(0.0 < x <= 1.0 for x in u)
    thrust = sum(AF.thrust_coeff * (x * AF.omega_max_radps) ** 2 for x in u)
    assert thrust > 0.5 * AF.mass_kg * AF.gravity_mps2  # it pushes up from the first tick


def test_changes_apply_only_at_a_tick_boundary():
    c = core()
    c.tick(0, AT_REST)
    seen = []
    c.request(lambda core_: seen.append(core_.ticks))
    c.request(lambda core_: core_.set_controller("fosmc"))
    assert seen == [] and c.controller_name == "ntsmc"  # nothing happens between ticks by itself
    c.tick(1000, AT_REST)
    assert seen == [1] and c.controller_name == "fosmc"  # applied before tick 1 ran


def test_non_finite_output_is_never_sent():
    c = core()
    good = c.tick(0, AT_REST)
    nan_state = AT_REST._replace(x_m=float("nan"))
    bad = c.tick(1000, nan_state)
    assert all(math.isfinite(x) for x in bad.commands)
    assert bad.commands == good.commands and bad.nonfinite and c.nonfinite == 1
    for k in range(2, 50):  # and it recovers: the next ticks compute finite commands of their own
        rec = c.tick(k * 1000, AT_REST)
        assert all(math.isfinite(x) for x in rec.commands) and not rec.nonfinite
    assert c.nonfinite == 1


ELSEWHERE = MeasuredState(1.0, -0.5, 0.4, 0.2, 0.1, -0.3, 0.02, -0.01, 0.3, 0.05, -0.02, 0.01)


@pytest.mark.parametrize("t_after_us", [5000, 30_000 + 60_000])  # time going back; a jump past MAX_DT_US
def test_a_clock_restart_resets_the_core(t_after_us):
    """A restarted simulator: the core forgets its past (controller memory, commander, clock) and answers as a
    core that never flew would."""
    c, fresh = core(), core()
    for k in range(30):
        c.tick(k * 1000, AT_REST)
    for k in range(40):  # the same reference (a take-off from the new place), wrench and commands, tick by tick
        t_us = t_after_us + 1000 * k
        assert c.tick(t_us, ELSEWHERE) == fresh.tick(t_us, ELSEWHERE), k
    assert c.ticks == fresh.ticks == 40 and c.last.armed  # the commander's divisor restarted too


def test_commander_runs_on_integer_divisor():
    calls = []

    class Counting(Commander):
        def update(self, t_s, state, *rest):
            calls.append(t_s)
            super().update(t_s, state, *rest)

    c = core(Counting())
    for k in range(100):
        c.tick(k * 1000, AT_REST)
    assert len(calls) == 100 // COMMANDER_DIVISOR
    assert calls[1] - calls[0] == pytest.approx(COMMANDER_DIVISOR * 1e-3)


def test_paper_config_commands_carry_any_wrench_exactly():
    """Signed commands: a wrench that needs a negative Ω² on one rotor round-trips through the wire format."""
    wrench = Wrench(1.0, 0.3, -0.2, 0.01)  # needs negative squared speeds

    class Fixed:
        has_sigma, sigma, attitude_sp = False, None, (0.0, 0.0, 0.0)

        def update(self, state, ref, dt, saturated=False, rotor_gyro_radps=0.0):
            return wrench

        def reset(self):
            pass

    out = ControlStep(Fixed(), AF, thrust_reversible=True)(AT_REST, Reference(*(0.0,) * 9), 1e-3)
    sq = squared_speeds_of_commands(*out.commands, AF.omega_max_radps)
    assert min(sq) < 0.0 and not out.saturated
    assert sq == pytest.approx(list(Mixer(AF).squared_speeds(*wrench)), rel=1e-12)
