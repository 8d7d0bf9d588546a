"""The simulator link's live settings in memory, for the in-process vehicle (tests/vehicle_harness.py): the core's
end (flightcore.io.simsettings.SimSettings) and the simulator's (sitl.io.settings.SettingsPeer) joined through the
link's codec (flightproto.simlink), every frame packed and parsed as it is on TCP; the simulator's lines are kept in
`said`. A PARAM_SET of SIM_WIND_* from a client thus reaches the SimVehicle between ticks, as in the lockstep pair."""

from __future__ import annotations

from flightcore.io.simsettings import SimSettings
from flightcore.nav.commander import Event
from flightproto.simlink import for_simulator, new_mavlink
from sitl.io.settings import SettingsPeer


class MemorySettingsWire:
    def __init__(self, params, sim, core, sim_system: int):
        self.sim_system = sim_system
        self.core_mav, self.sim_mav = new_mavlink(sim_system, 1), new_mavlink(sim_system, 51)
        self.said: list[str] = []  # what the simulator said
        self.peer = SettingsPeer(sim, self.said.append)
        self.core_end = SimSettings(params, lambda text, severity: core.events.append(Event(text, severity)))
        self.frames_to_sim = 0
        self.core_end.attach(self.to_sim, self.core_mav, sim_system)  # the connect: handshake and every setting

    def to_sim(self, data: bytes) -> None:
        for msg in self.sim_mav.parse_buffer(data) or ():
            self.frames_to_sim += 1
            if msg.get_type() == "PARAM_SET" and for_simulator(msg, self.sim_system):
                reply = self.peer.handle(self.sim_mav, msg)
                for answer in (self.core_mav.parse_buffer(reply) or ()) if reply else ():
                    self.core_end.answer(answer)
