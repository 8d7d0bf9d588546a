"""The mission protocol over loopback UDP with real pymavlink clients, in the real processes at `--speed 0`: a round
trip and a lossy link, whose resend and drop timers are on the wall clock (flightcore/io/mavlink/missions.py says
why). Everything else the protocol does — clear, set-current, bad items, the geofence, a whole mission flown — is
tested against an in-process vehicle in tests/closed_loop/test_mavlink_missions_inprocess.py."""

import socket
import threading
import time

import pytest
from missionproto import download, item, same, six_item_plan, upload
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from test_mavlink_face import TIMEOUT_S, Vehicle

from flightmath.geo import Home
from flightproto.ports import api_client_port, api_port


def home_of(v) -> Home:
    h = v.recv("HOME_POSITION")
    return Home(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)


@pytest.fixture
def vehicle(spawn, tmp_path):
    v = Vehicle(spawn, tmp_path)
    yield v
    v.close()


def test_upload_download_clear_round_trip(vehicle):
    mav, home = vehicle.mav, home_of(vehicle)
    plan = six_item_plan(home)
    assert upload(mav, plan) == M.MAV_MISSION_ACCEPTED
    current = vehicle.recv("MISSION_CURRENT", lambda m: m.total == 6)
    assert (current.seq, current.mission_state) == (0, M.MISSION_STATE_NOT_STARTED)
    back = download(mav)
    assert len(back) == 6 and all(same(a, b) for a, b in zip(plan, back, strict=True)), back
    mav.mav.mission_clear_all_send(mav.target_system, 1)
    assert vehicle.recv("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert download(mav) == []


# The mission protocol's own messages (not the MISSION_CURRENT and MISSION_ITEM_REACHED streams).
PROTOCOL_IDS = frozenset((M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_MISSION_COUNT,
                          M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST,
                          M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_ITEM,
                          M.MAVLINK_MSG_ID_MISSION_ACK, M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL))


def message_id(datagram: bytes) -> int | None:
    """The id of the MAVLink frame a datagram starts with (pymavlink and the vehicle send one frame each)."""
    if len(datagram) >= 10 and datagram[0] == 0xFD:  # MAVLink 2: a 24-bit id at bytes 7 … 9
        return int.from_bytes(datagram[7:10], "little")
    if len(datagram) >= 6 and datagram[0] == 0xFE:  # MAVLink 1
        return datagram[5]
    return None


class LossyProxy:
    """Sits on the API link's client port (14540 + I) and drops every third datagram of the mission protocol, in
    each direction. Counted among those alone, the loss is a third of the transfer's datagrams on every run;
    counted among all datagrams, the telemetry in between made it fall on the transfer's as it happened to, and
    the same test took 12 s on one run and 28 s on another."""

    def __init__(self, instance: int):
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", api_client_port(instance)))
        self.client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_side.bind(("127.0.0.1", 0))
        self.port = self.client_side.getsockname()[1]
        self.vehicle_addr, self.client_addr = ("127.0.0.1", api_port(instance)), None
        self.passed = self.dropped = 0
        self.running = True
        self.threads = [threading.Thread(target=self._pump, args=(a, b), daemon=True)
                        for a, b in ((self.vehicle_side, self.client_side), (self.client_side, self.vehicle_side))]
        for t in self.threads:
            t.start()

    def _pump(self, src, dst):
        n = 0
        src.settimeout(0.1)
        while self.running:
            try:
                data, addr = src.recvfrom(65536)
            except (TimeoutError, OSError):
                continue
            if src is self.client_side:
                self.client_addr = addr
            to = self.vehicle_addr if src is self.client_side else self.client_addr
            protocol = message_id(data) in PROTOCOL_IDS
            n += protocol
            if protocol and n % 3 == 0:
                self.dropped += 1  # the mission protocol's datagrams dropped
                continue
            if to is None:  # the vehicle's telemetry before the client has spoken
                continue
            self.passed += 1
            dst.sendto(data, to)

    def close(self):
        self.running = False
        for t in self.threads:
            t.join()
        self.vehicle_side.close()
        self.client_side.close()


def test_upload_and_download_complete_over_a_link_that_drops_every_third_datagram(spawn, tmp_path):
    from sim_instances import free_instance

    instance = free_instance()
    proxy = LossyProxy(instance)
    try:
        # Real time: the protocol's resend and drop timers are wall-clock, and a vehicle at --speed 0 would take
        # the CPU the proxy and the client need to keep them (nothing here depends on simulated time).
        proc = spawn(["up", "--no-gcs", "--speed", "1", "--instance", instance, "--params", tmp_path / "p.json",
                      "--log-dir", tmp_path / "logs"])
        mav = mavutil.mavlink_connection(f"udpout:127.0.0.1:{proxy.port}", source_system=250)
        deadline = time.monotonic() + TIMEOUT_S
        while mav.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None:
            mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)  # so the proxy knows us
            assert time.monotonic() < deadline, proc.text()
        mav.target_system = 1 + instance
        h = mav.recv_match(type="HOME_POSITION", blocking=True, timeout=TIMEOUT_S)
        home = Home(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)
        plan = [item(0, M.MAV_CMD_NAV_TAKEOFF, z=3.0, home=home)] + [
            item(i, M.MAV_CMD_NAV_WAYPOINT, 3.0 * i, -2.0 * i, 3.0 + i % 3, home) for i in range(1, 6)]
        assert upload(mav, plan, timeout=90) == M.MAV_MISSION_ACCEPTED
        back = download(mav, timeout=90)
        assert len(back) == 6 and all(same(a, b) for a, b in zip(plan, back, strict=True))
        assert proxy.dropped > 8  # the loss was real (a third of ≈ 30 datagrams and their resends)
        mav.close()
    finally:
        proxy.close()
