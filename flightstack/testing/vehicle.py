"""A vehicle for a test: `flightstack up --no-gcs` on a reserved instance, in a directory of its own, with a pymavlink
client on its API link and waits in *simulated* time (what a vehicle at `--speed 0` runs on: a wait of 30 s of
flight may pass in 2 s of wall clock, or in 60 on a loaded CI machine — the test says what it means either way).

    v = start(instance, workdir)                    # started; its first HEARTBEAT heard
    v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)    # → the COMMAND_ACK
    v.wait_mode("LOITER", sim_s=20)
    v.until(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.z < -2.0, sim_s=30)
    v.close(); v.up.stop()                          # the processes stopped, the logs kept in workdir
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from flightmath.geo import Home, ned_to_geodetic
from flightproto.ports import api_client_port, api_port, sysid
from groundtools.missionclient import MissionClient
from groundtools.planfile import MissionItem

START_WALL_S = 90.0  # from the process's start to its first HEARTBEAT: imports on a loaded CI machine
WALL_PER_SIM_S = 20.0  # a wait of s seconds of simulated time gives up after 20 × s of wall clock (a stalled vehicle)
STOP_WALL_S = 5.0  # `up` stops its children within 2 s of SIGTERM; then SIGKILL
CLIENT_SYSID = 250  # the test's client (not 255: QGroundControl's and MAVProxy's own)


class VehicleError(AssertionError):
    """The vehicle did not do what the test waited for (its log's last lines are in the message)."""


class Up:
    """`flightstack up --no-gcs` of one vehicle or a fleet, its output in `workdir/up.log`."""

    def __init__(self, first: int, workdir: Path, n: int = 1, speed: float = 0.0, args=()):
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.log_path = self.workdir / "up.log"
        argv = [sys.executable, "-m", "flightstack.cli", "up", "--no-gcs", "--instance", str(first),
                "--speed", f"{speed:g}", "--params", str(self.workdir / "params.json"),
                "--log-dir", str(self.workdir / "logs"), *(["--vehicles", str(n)] if n > 1 else []),
                *map(str, args)]
        # Parameters, keys and logs of this vehicle only: nothing from the user's own runs, nothing left for them.
        env = {**os.environ, "XDG_DATA_HOME": str(self.workdir / "data")}
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen(argv, cwd=self.workdir, stdout=log, stderr=subprocess.STDOUT, env=env,
                                         start_new_session=True)

    def running(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def stop(self) -> int:
        """SIGTERM: `up` stops its children and itself within 2 s; SIGKILL past STOP_WALL_S. → its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(STOP_WALL_S)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)  # its children die with it (PR_SET_PDEATHSIG)
                self.proc.wait(STOP_WALL_S)
        return self.proc.returncode


class SitlVehicle:
    def __init__(self, instance: int, up: Up):
        """A client of instance `instance` of the running `up` (which it does not own: stop `up` yourself)."""
        self.instance, self.sysid, self.up = instance, sysid(instance), up
        # A single vehicle (instances 1 … 8) sends its API link to 14540 + I, as PX4 SITL does: the client listens
        # there. Past instance 9 every vehicle sends to 14549, so a fleet's client speaks first to the link.
        self.listens = instance <= 8
        port = api_client_port(instance) if self.listens else api_port(instance)
        self.mavlink_url = f"udpin:127.0.0.1:{port}" if self.listens else f"udpout:127.0.0.1:{port}"
        self.mavsdk_url = f"udp://:{port}" if self.listens else None  # MAVSDK listens: single vehicles only
        self.t_s = 0.0  # the vehicle's simulated time, as its messages' time_boot_ms say
        self._next_beat = 0.0
        self.mav = mavutil.mavlink_connection(self.mavlink_url, source_system=CLIENT_SYSID)
        self._first_heartbeat()

    @property
    def workdir(self) -> Path:
        return self.up.workdir

    # --- waiting, in simulated time ------------------------------------------------------------------------

    def recv(self, timeout_wall_s: float = 0.5):
        """The next message from this vehicle (or None), its simulated time noted."""
        self._keep_talking()
        m = self.mav.recv_match(blocking=True, timeout=timeout_wall_s)
        if m is None or m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.sysid:
            return None
        boot_ms = getattr(m, "time_boot_ms", None)
        if boot_ms is not None:
            self.t_s = boot_ms / 1000.0
        return m

    def until(self, predicate, sim_s: float = 30.0, what: str = "the condition"):
        """The first message for which `predicate(msg)` is true, within `sim_s` seconds of simulated time."""
        start_s = self.t_s
        wall_deadline = time.monotonic() + max(sim_s * WALL_PER_SIM_S, 30.0)
        while True:
            m = self.recv()
            if m is not None and predicate(m):
                return m
            if self.t_s - start_s > sim_s:
                raise VehicleError(f"vehicle {self.sysid}: no {what} within {sim_s:g} s of simulated time"
                                   f"{self._tail()}")
            if time.monotonic() > wall_deadline or not self.up.running():
                raise VehicleError(f"vehicle {self.sysid}: no {what}, and its simulated time stopped at "
                                   f"{self.t_s:.1f} s{self._tail()}")

    def wait_mode(self, mode: str, sim_s: float = 30.0):
        """The first HEARTBEAT in `mode` as pymavlink names PX4's modes (mavutil.mode_string_v10: "LOITER", "MISSION",
        "OFFBOARD", "RTL", …)."""
        return self.until(lambda m: m.get_type() == "HEARTBEAT" and mavutil.mode_string_v10(m) == mode, sim_s,
                          f"HEARTBEAT in {mode}")

    def wait_landed(self, sim_s: float = 60.0):
        """Landed and disarmed: EXTENDED_SYS_STATE on the ground, then a HEARTBEAT disarmed."""
        self.until(lambda m: m.get_type() == "EXTENDED_SYS_STATE"
                   and m.landed_state == M.MAV_LANDED_STATE_ON_GROUND, sim_s, "landing")
        return self.until(lambda m: m.get_type() == "HEARTBEAT"
                          and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, sim_s, "disarm")

    def command(self, command: int, *params: float, sim_s: float = 5.0):
        """COMMAND_LONG to the autopilot → its COMMAND_ACK."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.mav.mav.command_long_send(self.sysid, 1, command, 0, *p[:7])
        return self.until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, sim_s,
                          f"COMMAND_ACK of command {command}")

    def home(self, sim_s: float = 10.0) -> Home:
        """Where the vehicle's home is (its HOME_POSITION, asked for)."""
        self.mav.mav.command_long_send(self.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                       M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
        h = self.until(lambda m: m.get_type() == "HOME_POSITION", sim_s, "HOME_POSITION")
        return Home(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)

    def upload_mission(self, waypoints_neu_m, land: bool = True) -> list[MissionItem]:
        """Upload a mission (the mission protocol, as QGroundControl and MAVSDK speak it): take off to the first
        waypoint's height, fly the waypoints — (north, east, up) in metres from home — and land at the last one.
        → the items sent (frame GLOBAL_RELATIVE_ALT); raises groundtools.missionclient.MissionError if refused."""
        home = self.home()

        def item(command: int, north_m: float, east_m: float, up_m: float) -> MissionItem:
            lat, lon, _ = ned_to_geodetic(home, north_m, east_m, 0.0)
            return MissionItem(command, x=round(lat * 1e7), y=round(lon * 1e7), z=float(up_m))

        first, last = waypoints_neu_m[0], waypoints_neu_m[-1]
        items = [item(M.MAV_CMD_NAV_TAKEOFF, *first)]
        items += [item(M.MAV_CMD_NAV_WAYPOINT, *w) for w in waypoints_neu_m]
        if land:
            items.append(item(M.MAV_CMD_NAV_LAND, last[0], last[1], 0.0))
        MissionClient(self.mav, self.sysid).upload(items)
        return items

    # --- life ----------------------------------------------------------------------------------------------

    def _first_heartbeat(self) -> None:
        deadline = time.monotonic() + START_WALL_S
        while time.monotonic() < deadline:
            m = self.recv()
            if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.mav.target_system, self.mav.target_component = self.sysid, 1
                return
            if not self.up.running():
                break
        raise VehicleError(f"vehicle {self.sysid} (instance {self.instance}): no HEARTBEAT on "
                           f"{self.mavlink_url}{self._tail()}")

    def _keep_talking(self) -> None:
        """A client that spoke first must go on speaking, or the vehicle's link forgets it after 10 s: a heartbeat
        a second (an onboard controller's: no GCS heartbeat, so the data-link failsafe is the test's to arm)."""
        if self.listens or time.monotonic() < self._next_beat:
            return
        self._next_beat = time.monotonic() + 1.0
        self.mav.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _tail(self, lines: int = 30) -> str:
        text = self.up.log()
        return (f"\n--- the last lines of {self.up.log_path}\n" + "\n".join(text.splitlines()[-lines:])) if text else ""

    def close(self) -> None:
        self.mav.close()


def start(instance: int, workdir: Path, speed: float = 0.0, args=()) -> SitlVehicle:
    """One vehicle on `instance`, started; its first HEARTBEAT heard (or VehicleError, the processes stopped)."""
    up = Up(instance, workdir, 1, speed, args)
    try:
        return SitlVehicle(instance, up)
    except BaseException:
        up.stop()
        raise


def start_fleet(first: int, n: int, workdir: Path, speed: float = 0.0, args=()) -> list[SitlVehicle]:
    """n vehicles, instances first … first + n − 1, of one `up --vehicles n`; every one's HEARTBEAT heard."""
    up = Up(first, workdir, n, speed, args)
    fleet: list[SitlVehicle] = []
    try:
        for k in range(n):
            fleet.append(SitlVehicle(first + k, up))
        return fleet
    except BaseException:
        for v in fleet:
            v.close()
        up.stop()
        raise
