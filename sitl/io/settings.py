"""The simulator's end of the live settings (flightproto/simlink.py, "Settings"; their table:
flightproto/sim_settings.py): the version handshake, each PARAM_SET checked against the table, applied to the vehicle
at once — between ticks, so the next step integrates with it — and answered with the PARAM_VALUE in force.

A core whose handshake names another link version, or none, gets nothing applied: each such PARAM_SET is counted
and the reason said once per connection, never guessed at.
"""

from __future__ import annotations

from collections.abc import Callable

from flightproto.sim_settings import PROFILE_NAMES, PROFILE_STARTUP, SIMLINK_VERSION, VERSION_NAME, defaults, refusal
from flightproto.simlink import encode_setting_value, setting_of
from sitl.model.disturbances import DisturbanceProfile, named_profile
from sitl.model.vehicle import SimVehicle, set_disturbance, set_wind

_WIND = ("SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_DIR_Z", "SIM_WIND_TURB")


class SettingsPeer:
    def __init__(self, vehicle: SimVehicle, say: Callable[[str], None] = lambda text: None):
        self.vehicle, self.say = vehicle, say
        self.startup_profile: DisturbanceProfile = vehicle.disturbance  # SIM_DIST_PROF −1: `--disturbance`
        self.values = defaults()  # in force; the defaults are the world as the simulator starts
        self.core_version: float | None = None  # the connected core's, from its handshake
        self.applied = self.unchanged = self.refused = self.ignored = 0
        self._said: set[str] = set()

    def reset(self) -> None:
        """A new core: it must handshake again. The world keeps its settings until that core sends its own."""
        self.core_version = None
        self._said.clear()

    def handle(self, mav, msg) -> bytes | None:
        """One PARAM_SET addressed to the simulator → the PARAM_VALUE to answer with (None: no answer)."""
        name, value = setting_of(msg)
        if name == VERSION_NAME:
            self.core_version = value
            if value != SIMLINK_VERSION:
                self._say_once("version", f"the core speaks simulator link version {value:g}, this simulator "
                               f"{SIMLINK_VERSION}: its settings are ignored (wind and disturbances stay as they are)")
            return encode_setting_value(mav, VERSION_NAME, SIMLINK_VERSION)
        if self.core_version != SIMLINK_VERSION:
            self.ignored += 1
            self._say_once("handshake", f"setting {name} from a core without a matching version handshake "
                           f"(simulator link version {SIMLINK_VERSION}): ignored")
            return None
        why = refusal(name, value)
        if why is not None:
            self.refused += 1
            self.say(f"setting refused: {why}")
            return None if name not in self.values else encode_setting_value(mav, name, self.values[name])
        if self.values[name] == value:
            self.unchanged += 1  # a connect re-sends every setting: unchanged ones rebuild nothing
            return encode_setting_value(mav, name, value)
        self.values[name] = value
        self._apply(name)
        self.applied += 1
        self.say(f"{name} = {value:g} from t = {self.vehicle.t_us / 1e6:.3f} s")
        return encode_setting_value(mav, name, value)

    def _apply(self, name: str) -> None:
        v = self.values
        if name in _WIND:
            set_wind(self.vehicle, *(v[n] for n in _WIND))
        else:
            set_disturbance(self.vehicle, self.profile())

    def profile(self) -> DisturbanceProfile:
        """The profile SIM_DIST_PROF and SIM_DIST_SCALE select (`gusts` drawn from the vehicle's seed)."""
        k = int(self.values["SIM_DIST_PROF"])
        base = self.startup_profile if k == PROFILE_STARTUP else named_profile(PROFILE_NAMES[k], self.vehicle.seed)
        return base.scaled(self.values["SIM_DIST_SCALE"])

    def _say_once(self, key: str, text: str) -> None:
        if key not in self._said:
            self._said.add(key)
            self.say(text)
