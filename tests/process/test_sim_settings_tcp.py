"""The live settings over the real lockstep TCP link, both ends in this process (no child process: the simulator's
LockstepServer on a thread, the core's SimLink answering its ticks here): the connect's version handshake, a
setting changed after the answer to tick k reaching the simulator in the stream and applied from step k + 1 on —
the step the core asked it for, whatever way the bytes were cut — and a restarted simulator handed the current wind
at the reconnect."""

import threading

import pytest
from sim_instances import INSTANCES, free_instance, wait_for

from flightcore.io.simlink import SimLink
from flightcore.io.simsettings import SimSettings
from flightcore.params.store import ParamStore
from flightmath.airframe import Airframe
from flightmath.rotors import commands_of_squared_speeds
from sitl.io.lockstep import LockstepServer
from sitl.model.config import plant_config
from sitl.model.disturbances import DisturbanceProfile
from sitl.model.dynamics import hover_state
from sitl.model.vehicle import SimVehicle

IO_S = 5.0


class Lines:
    def __init__(self):
        self.lines: list[str] = []

    def write(self, s: str) -> int:
        self.lines.append(s)
        return len(s)

    def flush(self) -> None:
        pass


@pytest.fixture
def server():
    out = Lines()
    for _ in range(len(INSTANCES)):
        vehicle = SimVehicle(Airframe(), plant_config("paper"), DisturbanceProfile(), initial_state=hover_state(5.0))
        srv = LockstepServer(vehicle, free_instance(), speed=0.0, stall_timeout_s=60.0, out=out)
        try:
            srv.listen()
            break
        except OSError:
            continue
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    yield srv, out
    srv.stop()
    thread.join(IO_S)


def test_a_setting_sent_after_answering_tick_k_is_applied_by_the_simulator_from_step_k_plus_one(server):
    srv, out = server
    store, said = ParamStore(None), []
    link = SimLink(srv.instance)
    link.settings = SimSettings(store, lambda text, severity: said.append(text))
    wait_for(lambda: link.connect(1.0), IO_S, "the connect")
    a = Airframe()
    s = a.hover_omega_radps ** 2
    hover = commands_of_squared_speeds(s, s, s, s, a.omega_max_radps)
    answered = []

    def serve(until, timeout=IO_S):
        def step():
            for t_us, _ in link.states(0.5):
                link.send(t_us, hover, True)
                answered.append(t_us)
            return until()
        wait_for(step, timeout, "the simulator's ticks")

    serve(lambda: link.settings.accepted and len(answered) >= 20)  # the handshake answered: version 2 both ends
    assert srv.settings.unchanged == 6 and srv.settings.applied == 0  # the connect's defaults rebuilt nothing
    vehicle = srv.vehicle
    k = answered[-1]
    assert store.set("SIM_WIND_SPD", 3.0).accepted  # as a PARAM_SET does, between ticks, after answering tick k
    serve(lambda: "SIM_WIND_SPD" in link.settings.confirmed)
    assert link.settings.confirmed["SIM_WIND_SPD"] == 3.0 and vehicle.air.active
    line = next(text for text in out.lines if "SIM_WIND_SPD = 3" in text)
    applied_at_s = float(line.split("from t = ")[1].split(" s")[0])
    assert applied_at_s == pytest.approx((k + 1000) / 1e6)  # after step k: step k + 1 is the first in wind
    assert srv.counters.settings == 8 and srv.counters.other_messages == 0 and not said

    # A restarted simulator: the core's next connect hands it the current wind before the first answer.
    srv.stop()
    wait_for(lambda: srv._closed, IO_S, "the first simulator's stop")
    link.close()
    again = LockstepServer(SimVehicle(Airframe(), plant_config("paper"), DisturbanceProfile(),
                                      initial_state=hover_state(5.0)), srv.instance, speed=0.0, out=out)
    again.listen()
    thread = threading.Thread(target=again.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: link.connect(1.0), IO_S, "the connect to the restarted simulator")
        answered.clear()
        serve(lambda: "SIM_WIND_SPD" in link.settings.confirmed)
        assert again.vehicle.air.active and again.settings.values["SIM_WIND_SPD"] == 3.0 and again.settings.applied == 1
        assert answered[0] == 0  # the wind was in force before the new simulator's first step
    finally:
        link.close()
        again.stop()
        thread.join(IO_S)
