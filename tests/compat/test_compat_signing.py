"""MAVLink 2 signing with the real MAVProxy's `signing` module and pymavlink's `setup_signing`, against a real
vehicle (`flightstack up`, tests/compat/compat_vehicle.py): MAVProxy on the onboard link (the trusted one, where a
first key is taken) sets the key up; an independent pymavlink client on the API link is refused until it signs
with that key; MAVProxy's commands go through while it signs and not when it stops; `signing remove` turns signing
off. The rules themselves, case by case, in process: tests/closed_loop/test_mavlink_signing_inprocess.py."""

import hashlib
import subprocess
import sys
import threading
import time

from compat_vehicle import CLIENT_PACED_SPEED, start_vehicle
from pymavlink.dialects.v20 import common as M
from test_compat_mavproxy import MavProxy

from flightproto import signing
from flightproto.ports import api_port, onboard_client_port
from groundtools.missionclient import connect

PASSPHRASE = "correct-horse-battery"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()  # MAVProxy's passphrase_to_key


class OnboardMavProxy(MavProxy):
    """mavproxy.py as tests/compat/test_compat_mavproxy.py runs it, but on the onboard link (14030 + I)."""

    def __init__(self, instance: int, tmp_path):
        self.argv = [sys.executable, "-m", "MAVProxy.mavproxy",
                     f"--master=udpin:127.0.0.1:{onboard_client_port(instance)}", "--nodtr",
                     f"--state-basedir={tmp_path / 'mavproxy'}"]
        self.popen = subprocess.Popen(self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, start_new_session=True, cwd=tmp_path)
        self.lines = []
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()


class ApiClient:
    """pymavlink's mavutil on the API link, as a script would use it (udpout to 14580 + I)."""

    def __init__(self, instance: int):
        self.mav = connect(f"udpout:127.0.0.1:{api_port(instance)}", source_system=251)  # MAVLink 2
        self.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert self.mav.wait_heartbeat(timeout=20) is not None

    def answered(self, timeout: float = 2.0) -> bool:
        """Whether a REQUEST_MESSAGE from this client gets its COMMAND_ACK."""
        self.mav.mav.command_long_send(self.mav.target_system, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                       M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.mav.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if m is not None and m.command == M.MAV_CMD_REQUEST_MESSAGE:
                return m.result == M.MAV_RESULT_ACCEPTED
        return False

    def heartbeat(self):
        m = self.mav.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert m is not None
        return m


def test_mavproxy_sets_up_signing_and_only_signed_clients_are_obeyed(spawn, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))  # the vehicle's key file, this test's own
    inst, vehicle = start_vehicle(spawn, tmp_path, CLIENT_PACED_SPEED)
    path = signing.key_path(inst)
    proxy = OnboardMavProxy(inst, tmp_path)
    client = None
    try:
        proxy.expect(r"Detected vehicle (\d+):(\d+)")
        proxy.expect(r"Received (\d+) parameters")
        client = ApiClient(inst)
        assert client.answered()  # no key yet: anyone is obeyed

        mark = proxy.send(f"signing setup {PASSPHRASE}")
        proxy.expect(r"Setup signing key", mark)
        proxy.expect(r"AP: MAVLink signing on", mark)  # said signed, and MAVProxy checked the signature
        assert signing.load_key(path) == KEY and path.stat().st_mode & 0o777 == 0o600

        assert client.heartbeat()._header.incompat_flags & M.MAVLINK_IFLAG_SIGNED  # the vehicle signs
        assert not client.answered()  # an unsigned client is no longer obeyed
        client.mav.setup_signing(KEY, sign_outgoing=True)
        assert client.answered() and client.heartbeat().get_signed()

        mark = proxy.send("arm throttle")
        proxy.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", mark)
        mark = proxy.send("disarm")
        proxy.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", mark)

        proxy.send("signing disable")  # MAVProxy stops signing; the vehicle still requires it
        mark = proxy.send("arm throttle")
        time.sleep(2.0)  # 10 s of the vehicle's time for an answer that must not come
        assert "COMPONENT_ARM_DISARM" not in "\n".join(line for _, line in proxy.lines[mark:])
        assert not client.heartbeat().base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        mark = proxy.send(f"signing key {PASSPHRASE}")
        proxy.expect(r"Setup signing key", mark)
        mark = proxy.send("arm throttle")
        proxy.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", mark)
        mark = proxy.send("disarm")
        proxy.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", mark)

        mark = proxy.send("signing remove")  # the blank key, signed: signing off on the vehicle too
        proxy.expect(r"Removed signing", mark)
        proxy.expect(r"AP: MAVLink signing off", mark)
        assert signing.load_key(path) is None
        client.mav.disable_signing()
        assert client.answered()
        assert vehicle.running() and "Traceback" not in vehicle.text()
    finally:
        proxy.close()
        if client is not None:
            client.mav.close()
