"""The core's end of the simulator's live settings (flightproto/simlink.py, "Settings"): the parameters SIM_WIND_*
and SIM_DIST_* (declared from flightproto/sim_settings.py) go to the simulator when one is changed, and all of them,
after the version handshake, at every connect — a restarted simulator gets the current wind.

Nothing runs per tick. A change is sent from the parameter store's watcher, i.e. where the PARAM_SET is handled (on
the loop thread, between ticks: the MAVLink face's service); the simulator's PARAM_VALUE answers are read as they
arrive among its states. A refused value (NaN, ∞, out of range) is the store's refusal and never reaches the wire.
"""

from __future__ import annotations

from collections.abc import Callable

from flightproto.sim_settings import NAMES, SIMLINK_VERSION, VERSION_NAME
from flightproto.simlink import encode_handshake, encode_setting, setting_of
from flightproto.statustext import Severity


class SimSettings:
    def __init__(self, store, say: Callable[[str, Severity], None] = lambda text, severity: None):
        """`store`: the parameter store (flightcore.params.store.ParamStore); `say`: STATUSTEXT to every client."""
        self.store, self.say = store, say
        self.sim_version: float | None = None  # from the simulator's answer to the handshake
        self.confirmed: dict[str, float] = {}  # the values the simulator answered as in force
        self.sent = 0  # setting frames sent, handshakes included
        self._send: Callable[[bytes], None] | None = None
        self._mav = None
        self._sim_system = 0
        self._said: set[str] = set()
        store.watchers.append(self.changed)

    @property
    def accepted(self) -> bool:
        """The simulator answered the handshake with this core's version: its settings are live."""
        return self.sim_version == SIMLINK_VERSION

    def attach(self, send: Callable[[bytes], None], mav, sim_system: int) -> None:
        """A simulator connected: the handshake, then every setting, in one write."""
        self._send, self._mav, self._sim_system = send, mav, sim_system
        self.sim_version, self.confirmed = None, {}
        self._said.clear()
        frames = [encode_handshake(mav, sim_system)]
        frames += [encode_setting(mav, sim_system, n, self.store.get(n)) for n in sorted(NAMES)]
        self._write(b"".join(frames), len(frames))

    def detach(self) -> None:
        self._send = None

    def changed(self, name: str) -> None:
        """The store accepted a new value of `name`: a setting goes to the simulator now."""
        if name not in NAMES or self._send is None:
            return  # not a setting; or no simulator (the next connect sends every setting)
        if self.sim_version is not None and not self.accepted:
            self.say(f"{name} is not applied: the simulator speaks simulator link version {self.sim_version:g}, "
                     f"this core {SIMLINK_VERSION}", Severity.WARNING)
            return
        if self.sim_version is None:  # a simulator of link version 1 never answers the handshake
            self._say_once("silent", f"{name} may not be applied: the simulator has not answered the settings "
                           f"handshake (one older than simulator link version {SIMLINK_VERSION} ignores settings)")
        self._write(encode_setting(self._mav, self._sim_system, name, self.store.get(name)), 1)

    def answer(self, msg) -> None:
        """A PARAM_VALUE from the simulator: its version, or a setting's value now in force."""
        name, value = setting_of(msg)
        if name == VERSION_NAME:
            self.sim_version = value
            if value != SIMLINK_VERSION:
                self._say_once("version", f"the simulator speaks simulator link version {value:g}, this core "
                               f"{SIMLINK_VERSION}: SIM_WIND_* and SIM_DIST_* are not sent to it")
            return
        if name not in NAMES:
            return
        self.confirmed[name] = value
        mine = self.store.get(name)
        if abs(value - mine) > 1e-6 * max(1.0, abs(mine)):  # the wire's float32 is no disagreement
            self.say(f"the simulator holds {name} = {value:g}, not {mine:g}", Severity.WARNING)

    def _write(self, data: bytes, frames: int) -> None:
        try:
            self._send(data)
        except OSError:  # the link is going down: the loop finds out; the next connect sends every setting
            self._send = None
            return
        self.sent += frames

    def _say_once(self, key: str, text: str) -> None:
        if key not in self._said:
            self._said.add(key)
            self.say(text, Severity.WARNING)
