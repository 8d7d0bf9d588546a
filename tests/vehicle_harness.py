"""An in-process vehicle for MAVLink tests: the flight core, its commander and its MAVLink face on links in memory,
flown against the simulator's own vehicle (sitl.model.vehicle.SimVehicle) in the same process, tick by tick, as
fast as it goes. Every frame either way is really packed and parsed by pymavlink, and the face's links keep their
real framing (flightcore.io.mavlink.link.Link): only the UDP socket is replaced by a queue. Time is simulated
time throughout — the mission protocol's clock too — so nothing here waits on the wall clock.

    v = InProcessVehicle()
    gcs = v.client("api")                       # a pymavlink client on the API link
    gcs.mav.command_long_send(v.sysid, 1, ...)  # pymavlink's own *_send methods
    ack = gcs.expect("COMMAND_ACK")             # flies the vehicle until it comes (or fails after timeout_s)
"""

from __future__ import annotations

import tempfile
from collections import Counter, deque
from pathlib import Path

from pymavlink.dialects.v20 import common as M

from flightcore.control.controllers.presets import GAIN_SETS
from flightcore.io.loop import FACE_DIVISOR
from flightcore.io.mavlink.face import MavlinkFace
from flightcore.io.mavlink.link import MAX_DATAGRAMS, Link  # noqa: F401  (MAX_DATAGRAMS: for the tests)
from flightcore.nav.commander import Commander
from flightcore.nav.settings import FlightSettings
from flightcore.params.store import ParamStore
from flightcore.tick import FlightCore
from flightmath.airframe import Airframe
from flightmath.geo import DEFAULT_HOME
from flightproto.ports import mavlink_links, sysid
from flightproto.simlink import new_mavlink
from flightproto.statustext import Joiner
from sitl.model.config import plant_config
from sitl.model.disturbances import DisturbanceProfile
from sitl.model.vehicle import SimVehicle

TIMEOUT_S = 30.0  # of simulated time


PENDING_MAX = 4096  # datagrams waiting for one client, as a socket buffer holds them; more are dropped


class MemoryLink(Link):
    """A vehicle link whose datagrams go through queues: `inbox` (bytes, sender) in, `outbox` (bytes, to) out.
    Only datagrams for an address a client listens at (`listeners`) are queued, at most PENDING_MAX each: as with
    UDP, what is sent where nobody listens, or to a client that does not read, is lost."""

    def __init__(self, ports, system_id: int):
        super().__init__(ports.name, ("default", ports.remote), system_id, streams=ports.streams)
        self.inbox: deque[tuple[bytes, tuple]] = deque()
        self.outbox: deque[tuple[bytes, tuple]] = deque()
        self.listeners: set[tuple] = set()
        self.pending: Counter[tuple] = Counter()  # datagrams in the outbox per address
        self.drained = 0  # datagrams taken from the inbox
        self.lost = 0  # datagrams for a listener whose queue was full

    def _next_datagram(self):
        if not self.inbox:
            return None
        self.drained += 1
        return self.inbox.popleft()

    def _transmit(self, data: bytes, addr) -> None:
        if addr not in self.listeners:
            return
        if self.pending[addr] >= PENDING_MAX:
            self.lost += 1
            return
        self.pending[addr] += 1
        self.outbox.append((data, addr))


class _Wire:
    """What a client's pymavlink codec writes to: datagrams into the vehicle link's inbox, from the client."""

    def __init__(self, link: MemoryLink, addr: tuple):
        self.link, self.addr = link, addr

    def write(self, data: bytes) -> None:
        self.link.inbox.append((bytes(data), self.addr))


class Client:
    """A MAVLink client on one of the vehicle's links, as a pymavlink user has it: `mav` packs and sends
    (`mav.param_set_send(...)`), `recv` and `expect` read what the vehicle sent to this client's address."""

    def __init__(self, vehicle: InProcessVehicle, link: MemoryLink, source_system: int, addr: tuple):
        self.vehicle, self.link, self.addr = vehicle, link, addr
        link.listeners.add(addr)
        self.mav = M.MAVLink(_Wire(link, addr), srcSystem=source_system, srcComponent=190)
        self._parser = new_mavlink(source_system, 190)
        self.inbox: deque = deque()  # parsed, not yet read
        self.last: dict[str, object] = {}  # the latest message of each type, as mavutil's `messages`
        self._texts = Joiner()
        self.target_system = vehicle.sysid
        self.refused = 0  # frames whose signature this client's key does not verify

    def setup_signing(self, secret_key: bytes, sign_outgoing: bool = True, allow_unsigned_callback=None,
                      initial_timestamp: int | None = None, link_id: int = 0) -> None:
        """As mavutil's `setup_signing`: sign what this client sends, and check what it hears (the timestamp
        from the wall clock, as mavutil takes it)."""
        from flightcore.io.mavlink.signing import wall_timestamp

        stamp = wall_timestamp() if initial_timestamp is None else initial_timestamp
        for mav in (self.mav, self._parser):
            mav.signing.secret_key, mav.signing.link_id = bytes(secret_key), link_id
            mav.signing.timestamp, mav.signing.allow_unsigned_callback = stamp, allow_unsigned_callback
        self.mav.signing.sign_outgoing = sign_outgoing

    def disable_signing(self) -> None:
        """As mavutil's `disable_signing`."""
        for mav in (self.mav, self._parser):
            mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.allow_unsigned_callback = None, False, None

    def raw(self, data: bytes, addr: tuple | None = None) -> None:
        """A datagram of any bytes, from this client (or from `addr`)."""
        self.link.inbox.append((bytes(data), addr or self.addr))

    def _collect(self) -> None:
        """Take the datagrams sent to this client from the link (the others stay for their receivers)."""
        keep = deque()
        while self.link.outbox:
            data, to = self.link.outbox.popleft()
            if to != self.addr:
                keep.append((data, to))
                continue
            for msg in self._parser.parse_buffer(data) or ():
                if msg.get_type() == "BAD_DATA" and msg.reason == "Invalid signature":
                    self.refused += 1  # signed with a key this client does not hold (now): dropped, as mavutil does
                    continue
                assert msg.get_type() != "BAD_DATA", f"the vehicle sent a bad frame: {data!r} ({msg.reason})"
                self.inbox.append(msg)
        self.link.outbox.extend(keep)
        self.link.pending[self.addr] = 0

    def recv(self, types=None, predicate=lambda m: True, timeout_s: float = TIMEOUT_S):
        """The next message of `types` (a name or a list; None: any) that satisfies `predicate`, flying the vehicle
        up to `timeout_s` of simulated time for it; None if none came."""
        if isinstance(types, str):
            types = [types]
        deadline_us = self.vehicle.t_us + int(timeout_s * 1e6)
        while True:
            self._collect()
            while self.inbox:
                m = self.inbox.popleft()
                self.last[m.get_type()] = m
                if (types is None or m.get_type() in types) and predicate(m):
                    return m
            if self.vehicle.t_us >= deadline_us:
                return None
            self.vehicle.tick()

    def expect(self, types, predicate=lambda m: True, timeout_s: float = TIMEOUT_S):
        """As `recv`, but a test failure (with what the vehicle said) when nothing comes."""
        m = self.recv(types, predicate, timeout_s)
        assert m is not None, f"no {types} within {timeout_s} s of flight; the vehicle said {self.vehicle.said}"
        return m

    def text(self, predicate, timeout_s: float = TIMEOUT_S) -> str:
        """The next STATUSTEXT, its chunks joined (as a GCS shows it), that satisfies `predicate`."""
        deadline_us = self.vehicle.t_us + int(timeout_s * 1e6)
        while self.vehicle.t_us <= deadline_us:
            m = self.recv("STATUSTEXT", timeout_s=(deadline_us - self.vehicle.t_us) / 1e6)
            if m is None:
                break
            whole = self._texts.add(m.id, m.text)
            if whole is not None and predicate(whole):
                return whole
        raise AssertionError(f"no such STATUSTEXT within {timeout_s} s; the vehicle said {self.vehicle.said}")

    def recv_match(self, type=None, blocking: bool = True, timeout: float | None = None):
        """mavutil's recv_match, on simulated time (for helpers written for both, e.g. tests/missionproto.py)."""
        return self.recv(type, timeout_s=(timeout or 0.0) if blocking else 0.0)

    def clock(self) -> float:
        """Simulated seconds: the clock of this client's waits."""
        return self.vehicle.t_us * 1e-6

    def drain(self) -> list:
        """Everything sent to this client so far, read."""
        self._collect()
        out = list(self.inbox)
        self.inbox.clear()
        for m in out:
            self.last[m.get_type()] = m
        return out

    def command(self, cmd: int, *params: float, timeout_s: float = 5.0):
        """COMMAND_LONG → its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(self.target_system, 1, cmd, 0, *p)
        return self.expect("COMMAND_ACK", lambda m: m.command == cmd, timeout_s)

    def set_param(self, name: str, value: float, int32: bool = False):
        """PARAM_SET (INT32 bytewise, as QGroundControl sends it) → the PARAM_VALUE that answers it."""
        from flightproto.params_wire import int_to_wire

        wire, kind = (int_to_wire(value), M.MAV_PARAM_TYPE_INT32) if int32 else (value, M.MAV_PARAM_TYPE_REAL32)
        self.mav.param_set_send(self.target_system, 1, name.encode(), wire, kind)
        return self.expect("PARAM_VALUE", lambda m: m.param_id == name, 5.0)

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)


class InProcessVehicle:
    """FlightCore + Commander + MavlinkFace on MemoryLinks, against a SimVehicle; one `tick()` is what the core
    loop does for one simulator tick (flightcore.io.loop.CoreLoop): tick, answer, report events, serve the face."""

    def __init__(self, instance: int = 0, params_path=None, controller: str = "ntsmc", config: str = "realistic",
                 seed: int = 1, home=DEFAULT_HOME, signing_key=None, tlog_path=None, tlog_max_bytes=None):
        """`signing_key`: the signing key file (default: one of this vehicle's own, absent at first);
        `tlog_path`: a .tlog of the GCS link's traffic (at most `tlog_max_bytes`), or None for none."""
        self.instance, self.home = instance, home
        self.signing_key = Path(signing_key) if signing_key is not None else \
            Path(tempfile.mkdtemp(prefix="vehicle-")) / "signing.key"
        airframe = Airframe()
        self.params = ParamStore(params_path, config, defaults={"MAV_SYS_ID": sysid(instance)})  # as the core
        self.sysid = int(self.params.get("MAV_SYS_ID"))  # this boot's sysid (1 + instance unless the file says)
        self.commander = Commander(FlightSettings.from_params(self.params.get), airframe=airframe)
        self.core = FlightCore(controller, GAIN_SETS[config], airframe, self.commander,
                               thrust_reversible=config == "paper")
        self.links = {p.name: MemoryLink(p, self.sysid) for p in mavlink_links(instance)}
        if tlog_path is not None:
            from flightcore.io.mavlink.tlog import MAX_BYTES, Tlog

            self.links["gcs"].tlog = Tlog(tlog_path, tlog_max_bytes or MAX_BYTES)
        self.face = MavlinkFace(instance, self.core, self.params, home, links=list(self.links.values()),
                                clock=lambda: self.t_us * 1e-6, signing_key=self.signing_key)
        self.sim = SimVehicle(airframe, plant_config(config), DisturbanceProfile(), seed=seed)
        # The simulator's live settings (SIM_WIND_*, SIM_DIST_*) over the link's codec, in memory.
        from sim_settings_wire import MemorySettingsWire

        self.sim_settings = MemorySettingsWire(self.params, self.sim, self.core, sysid(instance))
        self.said: list[str] = []  # what the commander said, in order
        self.record = None
        self._clients = 0

    @property
    def t_us(self) -> int:
        return self.sim.t_us

    def client(self, link: str = "api", source_system: int = 250, default: bool = True) -> Client:
        """A client on `link`; `default`: at the address the link sends to until someone speaks (as a client
        listening on PX4's port), else at an address of its own (heard only once it has spoken)."""
        ml = self.links[link]
        self._clients += 1
        return Client(self, ml, source_system, ml.remote if default else ("client", self._clients))

    def tick(self) -> None:
        core, face = self.core, self.face
        rec = self.record = core.tick(self.sim.t_us, self.sim.measured_state())
        self.sim.step(rec.commands)
        while core.events:
            event = core.events.popleft()
            self.said.append(event.text)
            face.statustext(event.text, event.severity)
        if core.ticks % FACE_DIVISOR == 0 or face.busy:
            face.service(rec)

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds * 1000))):
            self.tick()

    def run_until(self, predicate, timeout_s: float = TIMEOUT_S, what: str = "the condition") -> None:
        end = self.t_us + int(timeout_s * 1e6)
        while not predicate():
            assert self.t_us < end, f"{what} not within {timeout_s} s of flight; the vehicle said {self.said}"
            self.tick()

    @property
    def state(self):
        """The simulator's true state (PlantState)."""
        return self.sim.state
