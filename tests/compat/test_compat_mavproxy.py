"""Compatibility with the real MAVProxy (headless, scripted on its standard input) against a real vehicle:
`flightstack up` on a free instance, faster than real time as far as MAVProxy's wall-clock heartbeat allows
(tests/compat/compat_vehicle.py), MAVProxy on `udpin:127.0.0.1:14540 + I` as against PX4 SITL.

What MAVProxy does is read from what it prints; an independent pymavlink client on the vehicle's GCS link
(it answers whoever speaks to it) checks that the vehicle really did it.

MAVProxy 1.8.x's `mode NAME` cannot set a PX4 mode (its mode module passes pymavlink's PX4 mode tuple where a
number is expected: "required argument is not a float"), so modes are set as its users do with PX4:
`long DO_SET_MODE 1 MAIN SUB`.
"""

import math
import re
import subprocess
import sys
import threading
import time

import pytest
from cli_process import Proc
from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from flightcore.params.store import BY_NAME, PARAMS
from flightproto.ports import api_client_port, gcs_port

TIMEOUT_S = 20.0


class MavProxy:
    """mavproxy.py on the API link, fed commands on stdin; what it prints collected with arrival times."""

    def __init__(self, instance: int, tmp_path):
        self.argv = [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{api_client_port(instance)}",
                     "--nodtr", f"--state-basedir={tmp_path / 'mavproxy'}"]
        self.popen = subprocess.Popen(self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, start_new_session=True, cwd=tmp_path)
        self.lines: list[tuple[float, str]] = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.popen.stdout:
            with self._cond:
                self.lines.append((time.monotonic(), line.rstrip("\n")))
                self._cond.notify_all()

    def text(self) -> str:
        with self._cond:
            return "\n".join(line for _, line in self.lines)

    def send(self, command: str) -> int:
        """Sends a command; returns the index of the output from which its answer is to be looked for."""
        with self._cond:
            mark = len(self.lines)
        self.popen.stdin.write(command + "\n")
        self.popen.stdin.flush()
        return mark

    def expect(self, pattern: str, since: int = 0, timeout: float = TIMEOUT_S) -> tuple[re.Match, float, int]:
        """The first output line from index `since` on with a match of the pattern: (match, arrival, index)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for i in range(since, len(self.lines)):
                    m = re.search(pattern, self.lines[i][1])
                    if m:
                        return m, self.lines[i][0], i
                left = deadline - time.monotonic()
                if left <= 0 or self.popen.poll() is not None:
                    raise AssertionError(f"MAVProxy printed nothing matching {pattern!r} within {timeout:g} s "
                                         f"(exit code {self.popen.poll()}):\n" + "\n".join(
                                             line for _, line in self.lines))
                self._cond.wait(min(left, 0.1))

    def close(self):
        if self.popen.poll() is None:
            self.popen.kill()
        self.popen.wait(10)
        self._reader.join(5)


class Observer:
    """An independent pymavlink client on the vehicle's GCS link (local port 18570 + I)."""

    def __init__(self, instance: int):
        self.mav = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port(instance)}", source_system=251)
        self._beat_at = 0.0
        self._beat()
        assert self.mav.wait_heartbeat(timeout=TIMEOUT_S) is not None

    def _beat(self):
        if time.monotonic() - self._beat_at > 0.5:  # a GCS heartbeat: the vehicle answers us, no data-link loss
            self.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._beat_at = time.monotonic()

    def recv(self, types, predicate=lambda m: True, timeout=TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._beat()
            m = self.mav.recv_match(type=types, blocking=True, timeout=0.5)
            if m is not None and m.get_srcComponent() == 1 and predicate(m):
                return m
        raise AssertionError(f"observer: no {types} as expected within {timeout:g} s")

    def heartbeat_mode(self, mode: str, timeout=TIMEOUT_S):
        return self.recv("HEARTBEAT", lambda m: mavutil.mode_string_v10(m) == mode, timeout)

    def param(self, name: str) -> float:
        self.mav.mav.param_request_read_send(self.mav.target_system, 1, name.encode(), -1)
        return self.recv("PARAM_VALUE", lambda m: m.param_id == name).param_value

    def close(self):
        self.mav.close()


@pytest.fixture(scope="module")
def started(tmp_path_factory):
    """(instance, vehicle, MAVProxy): one vehicle and one MAVProxy for the module's tests, in their order (a vehicle,
    a MAVProxy and its parameter download less to wait for). The first reads what MAVProxy printed from its start
    and the vehicle's defaults, and leaves it as the second finds a new one: disarmed on the ground in LOITER, its
    parameters at their defaults."""
    d = tmp_path_factory.mktemp("mavproxy")
    procs, proxy = [], None

    def spawn(args):
        procs.append(Proc([str(a) for a in args], d))
        return procs[-1]

    try:
        inst, vehicle = start_vehicle(spawn, d, CLIENT_PACED_SPEED)
        proxy = MavProxy(inst, d)
        yield inst, vehicle, proxy
    finally:
        if proxy is not None:
            proxy.close()
        for p in procs:
            p.kill()


def test_mavproxy_connects_fetches_parameters_sets_modes_and_arms(started):
    inst, vehicle, proxy = started
    observer = None
    try:
        m, detected_at, _ = proxy.expect(r"Detected vehicle (\d+):(\d+)")
        assert (int(m[1]), int(m[2])) == (1 + inst, 1)
        proxy.expect(r"Mode LOITER")
        # MAVProxy fetches the parameters by MAVLink FTP (@PARAM/param.pck, as from PX4; "Received N parameters
        # (ftp)": tests/compat/test_compat_mavproxy_ftp.py); `param fetch` does it again.
        m, got_at, _ = proxy.expect(r"Received (\d+) parameters")
        assert int(m[1]) == len(PARAMS)
        assert got_at - detected_at < 8.0, f"parameters {got_at - detected_at:.1f} s after detection"
        m, _, _ = proxy.expect(r"MIS_TAKEOFF_ALT\s+(\S+)", proxy.send("param show MIS_TAKEOFF_ALT"))
        assert float(m[1]) == BY_NAME["MIS_TAKEOFF_ALT"].default
        m, _, _ = proxy.expect(r"Received (\d+) parameters", proxy.send("param fetch"))
        assert int(m[1]) == len(PARAMS)

        observer = Observer(inst)
        mark = proxy.send("param set MIS_TAKEOFF_ALT 3.5")
        deadline = time.monotonic() + 5
        while not math.isclose(observer.param("MIS_TAKEOFF_ALT"), 3.5, rel_tol=1e-6):
            assert time.monotonic() < deadline, proxy.text()
            time.sleep(0.2)
        # MAVProxy's own cache follows the PARAM_VALUE that answered its set (its main loop may still be reading
        # the ones before it when the observer already sees the new value: ask again until it shows, within 5 s).
        while True:
            m, _, _ = proxy.expect(r"MIS_TAKEOFF_ALT\s+(\S+)", proxy.send("param show MIS_TAKEOFF_ALT"))
            if float(m[1]) == 3.5:
                break
            assert time.monotonic() < deadline + 5, proxy.text()
            time.sleep(0.2)

        # Modes by DO_SET_MODE (main, sub), as MAVSDK sends them too; MAVProxy reports each from the HEARTBEAT.
        for main, sub, name in ((3, 0, "POSCTL"), (4, 3, "LOITER")):
            mark = proxy.send(f"long DO_SET_MODE 1 {main} {sub}")
            proxy.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", mark)
            proxy.expect(rf"Mode {name}\b", mark)
            observer.heartbeat_mode(name, timeout=5)
        mark = proxy.send("long DO_SET_MODE 1 5 0")  # ACRO: a mode this vehicle does not fly (issue 15 adds none)
        proxy.expect(r"Got COMMAND_ACK: DO_SET_MODE: DENIED", mark)
        proxy.expect(r"AP: mode 5/0 is not flown", mark)

        mark = proxy.send("arm throttle")
        proxy.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", mark)
        proxy.expect(r"^ARMED", mark)
        observer.recv("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout=5)
        assert mavutil.mode_string_v10(observer.mav.messages["HEARTBEAT"]) == "LOITER"
        mark = proxy.send("disarm")
        proxy.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", mark)
        proxy.expect(r"^DISARMED", mark)
        observer.recv("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout=5)
        # As a new vehicle, for the module's next test (the `started` fixture): MIS_TAKEOFF_ALT back to its default.
        default = BY_NAME["MIS_TAKEOFF_ALT"].default
        proxy.send(f"param set MIS_TAKEOFF_ALT {default:g}")
        deadline = time.monotonic() + 5
        while not math.isclose(observer.param("MIS_TAKEOFF_ALT"), default, rel_tol=1e-6):
            assert time.monotonic() < deadline, proxy.text()
            time.sleep(0.2)
    finally:
        if observer is not None:
            observer.close()


def wpl_line(seq, lat, lon, alt, command=M.MAV_CMD_NAV_WAYPOINT, p1=0.0, p2=0.5):
    frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    return f"{seq}\t0\t{frame}\t{command}\t{p1}\t{p2}\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.3f}\t1"


def test_mavproxy_loads_lists_and_flies_a_mission(started, tmp_path):
    inst, vehicle, proxy = started
    observer = None
    try:
        proxy.expect(r"Received (\d+) parameters")
        observer = Observer(inst)
        home = observer.recv("HOME_POSITION")
        lat0, lon0 = home.latitude / 1e7, home.longitude / 1e7
        legs = [(4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]
        points = [(lat0 + math.degrees(n / 6371000.0),
                   lon0 + math.degrees(e / (6371000.0 * math.cos(math.radians(lat0)))), 3.0) for n, e in legs]
        plan = tmp_path / "square.txt"
        plan.write_text("QGC WPL 110\n" + "\n".join(wpl_line(i, *p) for i, p in enumerate(points)) + "\n")

        mark = proxy.send(f"wp load {plan}")
        proxy.expect(r"Loaded 3 waypoint", mark)
        proxy.expect(r"Sent all 3 waypoints", mark)
        mark = proxy.send("wp list")
        proxy.expect(r"Requesting 3 waypoints", mark)
        _, _, saved = proxy.expect(r"Saved waypoints to", mark)
        with proxy._cond:
            listed = [line for _, line in proxy.lines[mark:saved] if re.match(r"\S*?\b16 3 ", line)]
        assert len(listed) == 3, proxy.text()
        for line, (lat, lon, alt) in zip(listed, points, strict=True):
            fields = re.search(r"16 3 (\S+) (\S+) (\S+)", line)
            assert abs(float(fields[1]) - lat) < 1e-6 and abs(float(fields[2]) - lon) < 1e-6
            assert float(fields[3]) == alt

        mark = proxy.send("arm throttle")
        proxy.expect(r"^ARMED", mark)
        mark = proxy.send("long DO_SET_MODE 1 4 4")  # AUTO.MISSION: armed on the ground, it takes off first
        proxy.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", mark)
        proxy.expect(r"Mode MISSION", mark)
        observer.recv("MISSION_ITEM_REACHED", lambda m: m.seq == 2, timeout=45)
        proxy.expect(r"waypoint 2", mark)
        pos = observer.recv("LOCAL_POSITION_NED")
        assert math.hypot(pos.x - 0.0, pos.y - 4.0) < 1.0 and abs(pos.z + 3.0) < 0.5
    finally:
        if observer is not None:
            observer.close()
