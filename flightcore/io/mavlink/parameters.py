"""The PARAM_* protocol over the vehicle's parameter store (flightcore.params.store), values encoded as PX4 does
(bytewise INT32, flightproto.params_wire). An accepted PARAM_SET is applied at the next tick boundary — gains by
rebuilding the controller, the rest as the commander's new FlightSettings, one rebuild however many sets came
in between — and saved off the loop thread by the store's saver (flightcore.io.params_saver). Every PARAM_SET is
answered with the value now in force.

PARAM_REQUEST_LIST as PX4 does it (src/modules/mavlink/mavlink_parameters.cpp, `_send_all_index`): a request
(re)starts the link's one listing, and `service` sends it a few parameters at a time, so a repeated request
restarts the listing rather than adding one, and a flood of requests costs no more than one listing.
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from flightcore.nav.settings import FlightSettings
from flightcore.params.store import GAIN_PARAMS, ParamStore, ParamType
from flightproto.params_wire import from_param_set, to_wire
from flightproto.simlink import new_mavlink
from flightproto.statustext import Severity


def _name(param_id) -> str:
    name = param_id.decode(errors="replace") if isinstance(param_id, bytes) else str(param_id)
    return name.rstrip("\x00")


# PARAM_VALUEs of a listing sent per link and service: PX4 sends up to 20 per pass of its MAVLink loop over UDP
# (3 on a radio). At 250 services/s that is 5000 a second, the whole list in a few services.
PARAMS_PER_SERVICE = 20
SIGNED_ONLY = frozenset({"MAV_SIGN_CFG"})  # parameters that weaken the links' defences: set only signed


class Parameters:
    def __init__(self, sysid: int, store: ParamStore, core, say: Callable[[str, Severity], None],
                 signing_active: Callable[[], bool] = lambda: False):
        """`signing_active()`: whether the vehicle has a signing key (then MAV_SIGN_CFG changes only signed)."""
        self.store, self.core, self.say = store, core, say
        self.signing_active = signing_active
        self.mav = new_mavlink(sysid, 1)
        self._listing: dict[object, int] = {}  # link → the next index of its listing (PX4's _send_all_index)
        self._pending: set[str] = set()  # changes queued for the next tick boundary: "gains", "settings"

    def value(self, i: int):
        """PARAM_VALUE of parameter index i."""
        d = self.store.by_index(i)
        is_int = d.type is ParamType.INT32
        wire_type = M.MAV_PARAM_TYPE_INT32 if is_int else M.MAV_PARAM_TYPE_REAL32
        return self.mav.param_value_encode(d.name.encode(), to_wire(self.store.get(d.name), is_int), wire_type,
                                           len(self.store), i)

    def _index(self, param_id) -> int | None:
        name = _name(param_id)
        return self.store.index(name) if name in self.store.by_name else None

    # --- the router's handlers -------------------------------------------------------------------------

    def request_list(self, link, msg) -> None:
        """Start the link's listing, or start it again from the first parameter (as PX4 does)."""
        self._listing[link] = 0

    def service(self, per_link: int = PARAMS_PER_SERVICE) -> None:
        """Between ticks: the next few parameters of every listing going on."""
        for link, start in list(self._listing.items()):
            end = min(start + per_link, len(self.store))
            for i in range(start, end):
                link.send(self.value(i))
            if end >= len(self.store):
                del self._listing[link]
            else:
                self._listing[link] = end

    def request_read(self, link, msg) -> None:
        i = msg.param_index if msg.param_index >= 0 else self._index(msg.param_id)
        if i is not None and 0 <= i < len(self.store):
            link.send(self.value(i))

    def set(self, link, msg) -> None:
        i = self._index(msg.param_id)
        if i is None:
            self.say(f"unknown parameter {_name(msg.param_id)}", Severity.WARNING)
            return
        d = self.store.by_index(i)
        if d.name in SIGNED_ONLY and self.signing_active() and not msg.get_signed():
            # MAV_SIGN_CFG 1 lets unsigned frames in on the onboard link: they must not lift signing everywhere
            link.send(self.value(i))
            self.say(f"{d.name} changes only in a signed PARAM_SET while signing is on", Severity.WARNING)
            return
        result = self.store.set(d.name, from_param_set(msg.param_value, msg.param_type, d.type is ParamType.INT32))
        link.send(self.value(i))  # the value now in force, accepted or not
        if not result.accepted:
            self.say(result.reason, Severity.WARNING)
        else:
            self.apply(d.name)

    def apply(self, name: str) -> None:
        """Parameter `name` changed: fly by it from the next tick boundary on. The change is read from the store
        when applied, so one request stands for every set before it (a PARAM_SET storm rebuilds once a tick)."""
        store = self.store
        kind = "gains" if name in GAIN_PARAMS else "settings"
        if kind in self._pending:
            return
        self._pending.add(kind)

        def change(core) -> None:
            self._pending.discard(kind)
            if kind == "gains":
                core.set_controller(store.controller, store.gains())
            else:
                core.commander.configure(FlightSettings.from_params(store.get))

        self.core.request(change)
