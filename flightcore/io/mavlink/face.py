"""The vehicle's MAVLink face, as PX4 shows it: a router of small handlers over three links, and the streams.

Three UDP links as PX4 has them (flightproto.ports.mavlink_links; docs/mavlink.md): GCS, API and onboard (no
telemetry streams there: the web ground station commands the vehicle on it), each answering whoever speaks to
it; sysid 1 + I, compid 1. The core loop calls `service` between ticks (never inside one) with the tick's
record; every period and timestamp is on the simulator's clock, except the mission protocol's timeouts
(flightcore.io.mavlink.missions says why).

The face only reports and relays: the commander decides, flies and runs the failsafes; the face tells it what
the links heard (a GCS heartbeat, an offboard setpoint, a command) and sends what it says as STATUSTEXT.

    router.py      {message type: handler}, target checks, handler failures counted and said once
    commands.py    {MAV_CMD: handler} → commander requests, COMMAND_ACK
    parameters.py  PARAM_REQUEST_LIST / _READ / PARAM_SET
    missions.py    the mission transfer protocol, MISSION_SET_CURRENT, MISSION_ITEM_REACHED / _CURRENT
    manual.py      MANUAL_CONTROL (sticks), FOLLOW_TARGET → the commander
    setpoints.py   SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET → offboard setpoints
    streams.py     rates and the telemetry messages; requested.py those sent only when asked for
    link.py        framing, who may speak, UDP; peers.py the peers each link serves
    signing.py     MAVLink 2 signing (the key: flightproto.signing), SETUP_SIGNING
    textlimit.py   the STATUSTEXT rate limit; tlog.py the .tlog, capped
    ftp.py         MAVLink FTP, read-only; metadata.py COMPONENT_METADATA's files, parampck.py @PARAM/param.pck
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from flightcore.io.loop import FACE_DIVISOR
from flightcore.io.mavlink import parampck
from flightcore.io.mavlink.commands import Commands
from flightcore.io.mavlink.ftp import FtpServer
from flightcore.io.mavlink.link import Link, UdpLink
from flightcore.io.mavlink.logs import LogDownload
from flightcore.io.mavlink.manual import PilotInputs
from flightcore.io.mavlink.metadata import Metadata
from flightcore.io.mavlink.missions import Missions
from flightcore.io.mavlink.parameters import Parameters
from flightcore.io.mavlink.router import Router, Target
from flightcore.io.mavlink.setpoints import Setpoints
from flightcore.io.mavlink.shell import Shell, ShellContext
from flightcore.io.mavlink.signing import MAV_SIGN_CFG_DEFAULT, Signing
from flightcore.io.mavlink.streams import Streams
from flightcore.io.mavlink.textlimit import TextLimiter
from flightcore.io.mavlink.tlog import MAX_BYTES, Tlog
from flightcore.nav.commander import SetMode
from flightcore.params.store import ParamStore
from flightcore.tick import NOMINAL_DT_US
from flightmath.geo import Home
from flightproto import statustext
from flightproto.modes import mode_from_custom
from flightproto.paths import data_dir
from flightproto.ports import mavlink_links, sysid
from flightproto.signing import key_path
from flightproto.statustext import Severity

FACE_PERIOD_US = FACE_DIVISOR * NOMINAL_DT_US  # between two services of the face, when not busy
DATA_LINK_LINKS = ("gcs", "api")  # where a GCS heartbeat keeps the data link alive (not onboard: docs/mavlink.md)
MISSION_KINDS = ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST", "MISSION_REQUEST",
                 "MISSION_REQUEST_INT", "MISSION_ACK", "MISSION_CLEAR_ALL")


def boot_sysid(params: ParamStore, instance: int) -> int:
    """The sysid this boot: MAV_SYS_ID (default 1 + instance: flightcore.main gives the store that default, as PX4's
    rcS sets it), or 1 + instance where the store does not declare it."""
    try:
        return int(params.get("MAV_SYS_ID"))
    except KeyError:
        return sysid(instance)


class MavlinkFace:
    def __init__(self, instance: int, core, params: ParamStore, home: Home, host: str = "127.0.0.1",
                 tlog_path=None, remote: str = "127.0.0.1", links: list[Link] | None = None,
                 clock: Callable[[], float] = time.monotonic, signing_key=None, tlog_max_bytes: int = MAX_BYTES,
                 log_dir=None):
        """`host`: the address the links bind to; `remote`: where they always send (and to whoever speaks);
        `tlog_path`: where the GCS link's traffic is logged (.tlog, at most `tlog_max_bytes`), or None for no log;
        `links`: links of one's own instead of PX4's three UDP ones; `clock`: the mission protocol's and the peer
        tables' (tests); `signing_key`: the key file (default flightproto.signing.key_path(instance)).
        A key file that cannot be used raises flightproto.signing.SigningKeyError, an OSError.
        `log_dir`: the vehicle's log directory, whose .ulg files LOG_REQUEST_LIST lists (logs.py); None: none."""
        self.sysid = boot_sysid(params, instance)  # MAV_SYS_ID as the store has it at boot, as PX4 reads it
        self.core, self.commander, self.params, self.origin = core, core.commander, params, home
        self.signing = Signing(key_path(instance) if signing_key is None else signing_key, self._sign_cfg)
        if links is None:
            tlog = Tlog(tlog_path, tlog_max_bytes) if tlog_path is not None else None
            links = []
            try:
                for ports in mavlink_links(instance):
                    links.append(UdpLink(ports, self.sysid, host, remote, tlog if ports.name == "gcs" else None))
            except OSError:
                for link in links:
                    link.close()
                raise
        self.links = links
        for link_id, link in enumerate(links):
            link.clock = clock
            self.signing.attach(link, link_id)
        self._first_link = 0  # where the next service starts reading (round robin)
        self.texts = TextLimiter()
        self._tlog_full_said = False
        self.record = None  # the last tick's record (flightcore.tick.TickRecord)
        self._t_us = 0
        self._text_id = 0
        self._home_said = (0.0, 0.0, 0.0)
        self.telemetry_errors = 0  # messages that could not be built or packed
        self.on_text = None  # on_text(t_us, text, severity): every STATUSTEXT, also for the telemetry
        self.ulog = None  # flightcore.io.ulog.FlightULog: every STATUSTEXT logged ('L'), the log being written kept
        c = self.commander
        self.streams = Streams(self.sysid, c, home, core.airframe.mass_kg * core.airframe.gravity_mps2)
        self.router = r = Router(self.sysid, self.statustext)
        self.missions = Missions(c, home, self.statustext, self.send_all, self.broadcast, clock)
        self.parameters = p = Parameters(self.sysid, params, core, self.statustext, lambda: self.signing.active)
        self.setpoints = Setpoints(c, home, lambda: self._t_us, self.statustext,
                                   lambda: None if self.record is None else self.record.measured)
        self.commands = Commands(c, home, lambda: params.get("MIS_TAKEOFF_ALT"), lambda: self.record,
                                 self.streams, self.missions, self.broadcast, self.statustext)
        r.add("HEARTBEAT", self._heartbeat, Target.NONE)
        self.pilot = pilot = PilotInputs(self.sysid, c, home, lambda: self._t_us,
                                         lambda: int(params.get("COM_RC_IN_MODE")), self.statustext)
        r.add("MANUAL_CONTROL", pilot.manual_control, Target.NONE)  # its `target` is checked there, as PX4 does
        r.add("FOLLOW_TARGET", pilot.follow_target, Target.NONE)  # addressed to no one
        r.add(("COMMAND_LONG", "COMMAND_INT"), self.commands.handle)
        r.add(("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"), self.setpoints.handle)
        r.add("SET_ATTITUDE_TARGET", self.setpoints.handle_attitude)
        r.add("REQUEST_DATA_STREAM", self._request_data_stream)
        r.add("SET_MODE", self._set_mode, Target.SYSTEM)
        r.add("PARAM_REQUEST_LIST", p.request_list)
        r.add("PARAM_REQUEST_READ", p.request_read)
        r.add("PARAM_SET", self._param_set)
        r.add("MISSION_SET_CURRENT", self.missions.set_current_msg)
        r.add(MISSION_KINDS, self.missions.handle)
        # MAVLink FTP, read-only: the data directory (never its signing key), the logs, the component metadata
        self.streams.metadata = metadata = Metadata(params)
        self.ftp = FtpServer(data_dir(instance), log_dir or data_dir(instance) / "logs", metadata.files(),
                             (key_path(instance), signing_key or key_path(instance)),
                             lambda path: parampck.pack(params, path), self.statustext, clock)
        r.add("FILE_TRANSFER_PROTOCOL", self.ftp.handle, Target.SYSTEM)
        r.add("SETUP_SIGNING", self._setup_signing)
        self.shell = Shell(ShellContext(params, self._shell_set_param, self._shell_command, lambda: self.record, c))
        r.add("SERIAL_CONTROL", self.shell.handle, Target.NONE)  # clients send it unaddressed (MAVProxy, PX4's tool)
        self.logs = LogDownload(log_dir, self.statustext, self._ulog_writing)
        r.add(("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE"), self.logs.handle)

    def close(self) -> None:
        self.logs.close()
        for link in self.links:
            link.close()

    # --- between ticks ----------------------------------------------------------------------------

    def service(self, record, deadline_ns: int | None = None) -> None:
        """Between two ticks: hear the links, answer, and send what is due, as of the tick `record`.
        `deadline_ns` (time.perf_counter_ns): no link takes a further datagram once it has passed (each takes at
        least one); the links are read starting with the next one each service (round robin), so a flooded
        link takes the budget from no other for good. What is left waits in the sockets for the next service."""
        t_us = record.t_us
        if t_us < self._t_us:  # a restarted simulator: the streams start again (the commander restarted too)
            self.streams.restart()
        self._t_us, self.record = t_us, record
        links = self.links
        n = len(links)
        first, self._first_link = self._first_link, (self._first_link + 1) % n if n else 0
        for i in range(n):
            link = links[(first + i) % n]
            for msg in link.receive(deadline_ns):
                self.router.dispatch(link, msg)
        self.parameters.service()
        self.shell.service()
        self.missions.service()
        if self.ftp.busy:  # bursts, a CRC, the idle close: within this service's budget
            self.ftp.service(deadline_ns)
        if self.logs.busy:  # LOG_ENTRY / LOG_DATA within this service's budget
            self.logs.service(deadline_ns)
        self._say_tlog_full()
        if self.commander.home != self._home_said:  # a new home is told at once, as PX4 does
            self._home_said = self.commander.home
            self.broadcast("HOME_POSITION")
        for name in self.streams.due(t_us):
            self.broadcast(name)

    @property
    def busy(self) -> bool:
        """A mission transfer is going on (serve the links at every tick, so each round trip is one tick), or a
        stream is asked for faster than the loop's FACE_DIVISOR ticks (it is then served at every tick)."""
        return self.missions.busy or self.logs.busy or 0 < self.streams.fastest_us < FACE_PERIOD_US

    def send_all(self, msg) -> None:
        for link in self.links:
            link.send(msg)

    def broadcast(self, name: str) -> bool:
        """Build and send one telemetry message (on the streaming links; a HEARTBEAT on all); a message that
        cannot be built or packed (a value outside its field) is counted and skipped — telemetry never takes
        the vehicle down."""
        try:
            built = self.streams.build(name, self.record)
            if built is None:
                return False
            for link in self.links:
                if link.streams or name == "HEARTBEAT":
                    link.send(built)
            return True
        except (struct.error, ValueError, OverflowError):
            self.telemetry_errors += 1
            return False

    def statustext(self, text: str, severity: int = Severity.INFO) -> None:
        """A text longer than STATUSTEXT's 50 bytes goes in chunks with one id, as MAVLink 2 defines them
        (QGroundControl and MAVSDK join them again). At most a burst of 20 texts and then 10 a second of simulated
        time (textlimit.py); EMERGENCY, ALERT and CRITICAL always go. What was held back is counted and said once,
        before the next text that goes out while the bucket has room for both."""
        if severity > Severity.CRITICAL and not self.texts.allow(self._t_us):
            return
        held = self.texts.take_pending()
        if held:
            self._text(f"{held} status text{'s' if held > 1 else ''} suppressed", Severity.WARNING)
        self._text(text, severity)

    def _text(self, text: str, severity: int) -> None:
        if self.on_text is not None:
            self.on_text(self._t_us, text, int(severity))
        if self.ulog is not None:
            self.ulog.text(self._t_us, text, int(severity))
        pieces = statustext.chunks(text)
        ident = 0
        if len(pieces) > 1:
            ident = self._text_id = statustext.next_id(self._text_id)
        mav = self.streams.mav
        for n, piece in enumerate(pieces):
            self.send_all(mav.statustext_encode(int(severity), piece, ident, n))

    # --- the face's own handlers ---------------------------------------------------------------------

    def _heartbeat(self, link, msg) -> None:
        """Only a ground station's heartbeat on the GCS and API links keeps the data link alive (PX4 counts a
        MAV_TYPE_GCS heartbeat on any of its links); where signing is required, only a signed one."""
        if (msg.type == M.MAV_TYPE_GCS and link.name in DATA_LINK_LINKS
                and (msg.get_signed() or not self.signing.required(link))):
            self.commander.gcs_heartbeat(self._t_us)

    def _param_set(self, link, msg) -> None:
        """PARAM_SET (parameters.py); a new MAV_SYS_ID is said to apply at the next boot, as PX4 reads it only then."""
        self.parameters.set(link, msg)
        if msg.param_id.rstrip("\0") == "MAV_SYS_ID":
            self._say_sysid()

    def _say_sysid(self) -> str:
        new = int(self.params.get("MAV_SYS_ID"))
        text = "" if new == self.sysid else f"MAV_SYS_ID {new} applies at the next boot (sysid {self.sysid} until then)"
        if text:
            self.statustext(text, Severity.NOTICE)
        return text

    def _shell_set_param(self, name: str, value: float, signed: bool):
        """The shell's `param set`: PARAM_SET's path (its signing rule, the store, applied at the next tick) and
        the PARAM_VALUE every link hears, so a ground station's copy follows. → (accepted, text)."""
        from flightcore.io.mavlink.parameters import SIGNED_ONLY

        if name in SIGNED_ONLY and self.signing.active and not signed:
            return False, f"{name} changes only in a signed message while signing is on"
        result = self.params.set(name, value)
        if not result.accepted:
            return False, result.reason
        self.parameters.apply(name)
        self.send_all(self.parameters.value(self.params.index(name)))
        return True, self._say_sysid() if name == "MAV_SYS_ID" else ""

    def _shell_command(self, cmd: int, *params: float):
        """The shell's commands as a COMMAND_LONG through the command table: → (MAV_RESULT, reason, what the
        commander said while deciding), the reason said as the table says it."""
        events = self.core.events
        before = len(events)
        p = (list(params) + [0.0] * 7)[:7]
        msg = M.MAVLink_command_long_message(self.sysid, 1, cmd, 0, *p)
        self.commands.asking = self.links[0] if self.links else None
        try:
            result, reason = self.commands.result_of(msg)
        except Exception as e:  # as Commands.handle: a handler's bug is FAILED, said, and the flight goes on
            self.commands.failed += 1
            result, reason = M.MAV_RESULT_FAILED, f"command {cmd} failed: {type(e).__name__}: {e}"
        said = [events[i].text for i in range(before, len(events))]
        if reason and result != M.MAV_RESULT_ACCEPTED:
            self.statustext(reason, Severity.WARNING)
        return result, reason, said

    def _setup_signing(self, link, msg) -> None:
        accepted, text = self.signing.setup(link, msg, self.commander.armed)
        self.statustext(text, Severity.WARNING if not accepted or "still obeyed" in text else Severity.NOTICE)

    def _ulog_writing(self):
        """The .ulg being written now (LOG_ERASE keeps it), or None."""
        return self.ulog.file.path if self.ulog is not None and self.ulog.file is not None else None

    def _sign_cfg(self) -> int:
        """MAV_SIGN_CFG (docs/mavlink.md, "Signing"), or its default where the store does not declare it."""
        try:
            return int(self.params.get("MAV_SIGN_CFG"))
        except KeyError:
            return MAV_SIGN_CFG_DEFAULT

    def _say_tlog_full(self) -> None:
        tlog = next((link.tlog for link in self.links if link.tlog is not None), None)
        if tlog is not None and tlog.full and not self._tlog_full_said:
            self._tlog_full_said = True
            self.statustext(f".tlog full at {tlog.max_bytes / 2**20:.0f} MiB: GCS traffic no longer logged",
                            Severity.WARNING)

    def _request_data_stream(self, link, msg) -> None:
        self.streams.request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)

    def _set_mode(self, link, msg) -> None:
        mode = mode_from_custom(msg.custom_mode)
        if mode is None:
            self.statustext(f"mode {msg.custom_mode:#x} not supported", Severity.WARNING)
        else:
            self.commander.handle(SetMode(mode))

    # --- for the telemetry ---------------------------------------------------------------------------

    @property
    def rejected(self) -> int:
        """Messages refused: addressed to another vehicle or component, or whose handler failed."""
        return self.router.rejected + sum(self.router.errors.values())

    def link_status(self) -> dict:
        """What the zenoh status record says of the links (the vehicle's own part: flightcore.io.telemetry's
        vehicle_status, which needs no MAVLink)."""
        c = self.commander
        gcs_age = None if c.gcs_heard_s is None else self._t_us * 1e-6 - c.gcs_heard_s
        tlog = next((link.tlog for link in self.links if link.tlog is not None), None)
        return {"links": {link.name: link.status() for link in self.links},
                "gcs_heartbeat_age_s": gcs_age, "data_link_lost": "data link lost" in c.failsafes,
                "texts_suppressed": self.texts.suppressed, "tlog_dropped": tlog.dropped if tlog else 0}
