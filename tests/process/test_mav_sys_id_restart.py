"""MAV_SYS_ID is the HEARTBEAT's sysid from the next boot, as PX4 reads it (docs/mavlink.md, "Identity and standard
parameters"): set through the MAVLink shell over UDP, the way PX4's Tools/mavlink_shell.py speaks to it
(SERIAL_CONTROL, device SHELL, RESPOND | EXCLUSIVE, 70-byte chunks), kept by the core's parameter file, and the
restarted core heartbeats with it."""

from __future__ import annotations

import signal
import time

from cli_process import START_S
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from sim_instances import free_instance

from flightproto.ports import mavlink_links

FLAGS = M.SERIAL_CONTROL_FLAG_RESPOND | M.SERIAL_CONTROL_FLAG_EXCLUSIVE


def heartbeat_from(conn, timeout: float = START_S) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if m is not None and m.get_srcComponent() == 1 and m.type != M.MAV_TYPE_GCS:
            return m.get_srcSystem()
    raise AssertionError(f"no vehicle HEARTBEAT within {timeout:g} s")


def shell_line(conn, line: str, until: str, timeout: float = 10.0) -> str:
    """As mavlink_shell.py: the line in 70-byte SERIAL_CONTROLs, then empty polls while reading the replies."""
    data = (line + "\n").encode()
    for i in range(0, len(data), 70):
        chunk = data[i:i + 70]
        conn.mav.serial_control_send(M.SERIAL_CONTROL_DEV_SHELL, FLAGS, 0, 0, len(chunk), list(chunk.ljust(70, b"\0")))
    out, deadline = b"", time.monotonic() + timeout
    while until.encode() not in out and time.monotonic() < deadline:
        m = conn.recv_match(type="SERIAL_CONTROL", blocking=True, timeout=0.2)
        if m is None:
            conn.mav.serial_control_send(M.SERIAL_CONTROL_DEV_SHELL, FLAGS, 0, 0, 0, [0] * 70)
        elif m.flags & M.SERIAL_CONTROL_FLAG_REPLY:
            out += bytes(m.data[:m.count])
    assert until.encode() in out, out
    return out.decode()


def test_mav_sys_id_set_in_the_shell_is_the_heartbeat_sysid_after_a_restart(spawn, tmp_path):
    n = free_instance()
    params = tmp_path / "params.json"
    _, api, _ = mavlink_links(n)
    core_args = ["core", "--instance", n, "--no-telemetry", "--params", params, "--log-dir", tmp_path / "logs"]
    spawn(["sitl", "--instance", n, "--speed", "0"])
    core = spawn(core_args)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api.remote}", source_system=250)
    try:
        assert heartbeat_from(conn) == 1 + n  # a fresh store: 1 + instance, as PX4's rcS sets it
        out = shell_line(conn, "param set MAV_SYS_ID 77", "pxh> ")
        assert f"MAV_SYS_ID: curr: {1 + n} -> new: 77" in out
        assert f"MAV_SYS_ID 77 applies at the next boot (sysid {1 + n} until then)" in out
        assert heartbeat_from(conn) == 1 + n  # this boot keeps its sysid
        core.signal(signal.SIGTERM)
        assert core.wait(5) == 0  # a clean stop writes the parameter file first
        spawn(core_args)  # the spawn fixture stops it at the end
        deadline = time.monotonic() + START_S
        while (sysid := heartbeat_from(conn)) != 77:  # the old core's last heartbeats may still be queued
            assert time.monotonic() < deadline and sysid == 1 + n, sysid
    finally:
        conn.close()
