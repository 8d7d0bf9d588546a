"""The ground station's MAVLink side: one link per vehicle, to its onboard port (UDP 14280 + I, sysid 1 + I;
flightproto.ports), so that the GCS and API links (14550, 14540 + I) stay with QGroundControl and MAVSDK.

A worker thread owns each connection: it sends a GCS heartbeat every second, runs the page's requests one
after another (a command and its COMMAND_ACK, a parameter and its PARAM_VALUE, a mission upload with the
protocol's retries) and keeps what the vehicle answered in `log`, which the page shows (as plain text: the page
escapes it). The page never blocks on the network.

The page opens a vehicle's link as soon as it shows the vehicle, so that it can say whether the vehicle also
answers on MAVLink (`heard_s`): a vehicle on zenoh alone is unverified (anyone on the machine can publish
zenoh records under any sysid). Its socket is connected to the vehicle's port, so the kernel drops datagrams
from any other sender: a local process cannot pose as the vehicle on this link. When the vehicle instance has
a signing key (flightproto.signing, the file the flight core keeps), the link signs what it sends and reads
only signed frames.
"""

from __future__ import annotations

import math
import queue
import socket
import sys
import threading
import time
from collections import deque

from pymavlink.dialects.v20 import common as M

from flightproto import params_wire, signing
from flightproto.modes import PX4_MODES, SHORT_NAMES
from flightproto.ports import onboard_client_port, onboard_port
from flightproto.statustext import Joiner
from groundtools.missionclient import MissionClient, MissionError, connect

GCS_SYSID = 245  # not 255: QGroundControl's and MAVProxy's own id
ACK_TIMEOUT_S = 3.0
RESULTS = {v: k.removeprefix("MAV_RESULT_") for k, v in vars(M).items() if k.startswith("MAV_RESULT_")}


class VehicleLink:
    def __init__(self, sysid: int, host: str = "127.0.0.1", out=None, instance: int | None = None):
        """`instance`: the vehicle's instance (its ports), as its telemetry says it; else sysid - 1, the default
        MAV_SYS_ID (a vehicle whose MAV_SYS_ID was changed is found by its instance: docs/mavlink.md)."""
        self.sysid = sysid
        self.instance = sysid - 1 if instance is None else instance
        self.where = f"{host}:{onboard_port(self.instance)}"
        self.conn = connect(f"udpout:{self.where}", source_system=GCS_SYSID,
                            source_component=M.MAV_COMP_ID_MISSIONPLANNER)
        self.log: deque[str] = deque(maxlen=30)
        self.opened = time.monotonic()
        self.last_heartbeat: float | None = None  # monotonic, of the vehicle's own HEARTBEAT on this link
        self.pinned = self._pin(host)
        self._out = out or sys.stderr
        self.signing = False
        self._key_stamp = None
        self.plan_shown: tuple = ((), ())  # the (fence, rally) items the vehicle accepted from a .plan: drawn
        self._refresh_signing()
        self.params: dict[str, tuple[float, int]] = {}  # name → (value, MAV_PARAM_TYPE), as the vehicle said
        self.param_count = 0
        self._texts = Joiner()  # STATUSTEXT pieces of one id, joined again
        self._jobs: queue.Queue = queue.Queue()
        self._running = True
        self._next_beat = 0.0
        self._thread = threading.Thread(target=self._run, name=f"mavlink-{sysid}", daemon=True)
        self._thread.start()

    def _pin(self, host: str) -> bool:
        """Bind the UDP socket to the onboard link's default remote (14030 + I), the address the vehicle always
        serves, so that no other sender can take the page's place among the link's peers; then connect it to
        the vehicle's port: only its datagrams are read."""
        own = onboard_client_port(self.instance)
        try:
            self.conn.port.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", own))
        except OSError as e:  # another ground station of this vehicle has it: still usable, as one of the peers
            self.say(f"cannot bind UDP {own}, the onboard link's default client port ({e.strerror}): this page is "
                     f"one of the vehicle's peers there, and may be crowded out")
        try:
            self.conn.port.connect((socket.gethostbyname(host), onboard_port(self.instance)))
            return True
        except OSError as e:  # a name that does not resolve yet: still usable, but any sender is read
            self.say(f"cannot pin the link to {self.where} ({e}): frames from any sender are read")
            return False

    def _refresh_signing(self) -> None:
        """Sign with the instance's key whenever it has one (flightproto.signing; the flight core writes it when
        signing is set up, so it is looked at again every second); a broken key file is said, once."""
        path = signing.key_path(self.instance)
        try:
            st = path.stat()
            stamp = (st.st_mtime_ns, st.st_size)
        except OSError:
            stamp = None
        if stamp == self._key_stamp:
            return
        self._key_stamp = stamp
        try:
            key = signing.load_key(path) if stamp is not None else None
        except signing.SigningKeyError as e:
            key = None
            self.say(f"signing key unusable, sending unsigned: {e}")
            print(f"gcs: vehicle {self.sysid}: signing key unusable, sending unsigned: {e}", file=self._out, flush=True)
        if key is None:
            if self.signing:
                self.conn.disable_signing()
            self.signing = False
        else:
            self.conn.setup_signing(key, sign_outgoing=True)
            self.signing = True

    def heard_s(self) -> float | None:
        """Seconds since the vehicle's last HEARTBEAT on this link (None: never heard)."""
        return None if self.last_heartbeat is None else time.monotonic() - self.last_heartbeat

    def say(self, text: str) -> None:
        self.log.append(f"{time.strftime('%H:%M:%S')} {text}")

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        self.conn.close()

    # --- what the page asks (returns at once) --------------------------------------------------------

    def command(self, label: str, cmd: int, *params: float) -> None:
        self._jobs.put(("command", label, cmd, params))

    def arm(self) -> None:
        self.command("arm", M.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self) -> None:
        self.command("disarm", M.MAV_CMD_COMPONENT_ARM_DISARM, 0)

    def takeoff(self, altitude_m: float, home_amsl_m: float | None) -> None:
        """NAV_TAKEOFF's param7 is AMSL: home's altitude plus the one asked for (without a home yet, NaN:
        the vehicle's MIS_TAKEOFF_ALT). The parameter itself is left alone."""
        alt = home_amsl_m + altitude_m if home_amsl_m is not None else math.nan
        self.command(f"take off to {altitude_m:g} m", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan,
                     math.nan, alt)

    def land(self) -> None:
        self.command("land", M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)

    def mode(self, name: str) -> None:
        main, sub = PX4_MODES[SHORT_NAMES[name]]
        self.command(f"mode {name}", M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def start_mission(self) -> None:
        self.command("start mission", M.MAV_CMD_MISSION_START, 0, 0)

    def set_param(self, name: str, value: float) -> None:
        self._jobs.put(("param", name, float(value)))

    def fetch_params(self) -> None:
        self._jobs.put(("params",))

    def upload(self, items: list, label: str, plan=None) -> None:
        """`items`: groundtools.planfile.MissionItem list; `plan`: the .plan (planfile.Mission) they come from,
        whose fence and rally points go first (mission_type FENCE, RALLY; empty lists clear the vehicle's)."""
        self._jobs.put(("mission", list(items), label, plan))

    # --- the worker ----------------------------------------------------------------------------------

    def _run(self) -> None:
        while self._running:
            self._beat()
            try:
                job = self._jobs.get(timeout=0.1)
            except queue.Empty:
                self._drain()
                continue
            try:
                getattr(self, f"_do_{job[0]}")(*job[1:])
            except Exception as e:  # one failed request must not end the link
                self.say(f"{job[0]} failed: {type(e).__name__}: {e}")

    def _beat(self) -> None:
        now = time.monotonic()
        if now >= self._next_beat:
            self._next_beat = now + 1.0
            self._refresh_signing()
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    def _observe(self, m) -> None:
        t = m.get_type()
        if m.get_srcSystem() != self.sysid:
            return
        if t == "HEARTBEAT" and m.type != M.MAV_TYPE_GCS:
            self.last_heartbeat = time.monotonic()
        elif t == "STATUSTEXT":
            text = self._texts.add(getattr(m, "id", 0), m.text)
            if text is not None:
                self.say(f"vehicle: {text}")
        elif t == "PARAM_VALUE":
            self.params[m.param_id] = (m.param_value, m.param_type)
            self.param_count = m.param_count

    def _drain(self) -> None:
        while (m := self.conn.recv_match(blocking=False)) is not None:
            self._observe(m)

    def _wait(self, kind: str, match, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self._beat()
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is None:
                continue
            self._observe(m)
            if m.get_type() == kind and m.get_srcSystem() == self.sysid and match(m):
                return m
        return None

    def _do_command(self, label: str, cmd: int, params: tuple) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        ack = self._wait("COMMAND_ACK", lambda m: m.command == cmd, ACK_TIMEOUT_S)
        self.say(f"{label}: {RESULTS.get(ack.result, ack.result)}" if ack else f"{label}: no answer")

    def _do_param(self, name: str, value: float) -> None:
        ptype = self.params.get(name, (0.0, M.MAV_PARAM_TYPE_REAL32))[1]
        is_int = ptype == M.MAV_PARAM_TYPE_INT32  # PX4's bytewise INT32
        wire = params_wire.to_wire(round(value) if is_int else value, is_int)
        self.conn.mav.param_set_send(self.sysid, 1, name.encode(), wire, ptype)
        echo = self._wait("PARAM_VALUE", lambda m: m.param_id == name, ACK_TIMEOUT_S)
        if echo is None:
            self.say(f"{name}: no answer")
            return
        now = params_wire.from_wire(echo.param_value, echo.param_type)
        self.say(f"{name} = {now:g}" + ("" if math.isclose(now, value, rel_tol=1e-6, abs_tol=1e-9) else
                                         f" (kept; {value:g} refused)"))

    def _do_params(self) -> None:
        self.conn.mav.param_request_list_send(self.sysid, 1)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and (not self.param_count or len(self.params) < self.param_count):
            self._wait("PARAM_VALUE", lambda m: False, 0.2)
        self.say(f"{len(self.params)} parameters")

    def _do_mission(self, items: list, label: str, plan=None) -> None:
        client = MissionClient(self.conn, self.sysid, observer=self._observe)
        try:
            if plan is not None and plan.has_fence_rally:
                for mission_type, noun, lst in ((M.MAV_MISSION_TYPE_FENCE, "fence items", plan.fence),
                                                (M.MAV_MISSION_TYPE_RALLY, "rally points", plan.rally)):
                    MissionClient(self.conn, self.sysid, observer=self._observe, mission_type=mission_type).upload(lst)
                    self.say(f"{label}: {len(lst)} {noun} uploaded")
                    fence, rally = self.plan_shown  # drawn once the vehicle has it: a refused list is not its
                    self.plan_shown = (lst, rally) if mission_type == M.MAV_MISSION_TYPE_FENCE else (fence, lst)
            client.upload(items)
            self.say(f"{label}: {len(items)} items uploaded")
        except MissionError as e:
            self.say(f"{label}: {e}")

