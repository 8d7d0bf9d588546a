"""PX4's identity parameters, PROTOCOL_VERSION, AVAILABLE_MODES / CURRENT_MODE and the MAVLink shell, with a real
pymavlink client on the in-process vehicle (docs/mavlink.md, "Identity and standard parameters", "MAVLink shell")."""

from __future__ import annotations

import json

import pytest
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightproto.modes import Mode, custom_mode

RESPOND = M.SERIAL_CONTROL_FLAG_RESPOND | M.SERIAL_CONTROL_FLAG_EXCLUSIVE


def ask(vehicle, client, cmd, *params):
    """COMMAND_LONG → everything the client got until (and with) its ACK."""
    p = (list(params) + [0.0] * 7)[:7]
    client.mav.command_long_send(vehicle.sysid, 1, cmd, 0, *p)
    got = []
    while True:
        m = client.expect(["COMMAND_ACK", "PROTOCOL_VERSION", "AVAILABLE_MODES", "CURRENT_MODE"], timeout_s=2)
        got.append(m)
        if m.get_type() == "COMMAND_ACK" and m.command == cmd:
            return got


def shell(client, text: str, flags: int = RESPOND, quiet_s: float = 0.3) -> str:
    """Write `text` to the shell in 70-byte SERIAL_CONTROLs (as PX4's Tools/mavlink_shell.py), then read what comes
    back until it has been quiet for `quiet_s` of flight."""
    data = text.encode()
    for i in range(0, len(data), 70):
        chunk = data[i:i + 70]
        client.mav.serial_control_send(M.SERIAL_CONTROL_DEV_SHELL, flags, 0, 0, len(chunk),
                                       list(chunk.ljust(70, b"\0")))
    out = b""
    while (m := client.recv("SERIAL_CONTROL", timeout_s=quiet_s)) is not None:
        assert m.flags & M.SERIAL_CONTROL_FLAG_REPLY and m.device == M.SERIAL_CONTROL_DEV_SHELL
        out += bytes(m.data[:m.count])
    return out.decode()


def read_param(vehicle, client, name: str):
    client.mav.param_request_read_send(vehicle.sysid, 1, name.encode(), -1)
    return client.expect("PARAM_VALUE", lambda m: m.param_id == name, 2)


def test_identity_parameters_and_mav_sys_id_at_the_next_boot(tmp_path):
    """A fresh store says MAV_SYS_ID = 1 + instance = the HEARTBEAT's sysid; PX4 SITL's fixed identity; a bad
    MAV_SYS_ID is refused and said; a good one is kept and said to apply at the next boot, which uses it."""
    from flightproto.params_wire import int_from_wire

    path = tmp_path / "params.json"
    v = InProcessVehicle(instance=2, params_path=path)
    gcs = v.client("gcs")
    assert gcs.expect("HEARTBEAT").get_srcSystem() == 3
    expected = {"MAV_SYS_ID": 3, "MAV_COMP_ID": 1, "SYS_AUTOSTART": 10015, "SYS_HITL": 0, "CAL_GYRO0_ID": 1310988,
                "CAL_ACC0_ID": 1310988, "CAL_MAG0_ID": 197388, "RC_MAP_ROLL": 0, "RC_MAP_THROTTLE": 0,
                "COM_RC_IN_MODE": 3}
    for name, value in expected.items():
        m = read_param(v, gcs, name)
        assert m.param_type == M.MAV_PARAM_TYPE_INT32 and int_from_wire(m.param_value) == value, name
    for bad in (0, 256):
        assert int_from_wire(gcs.set_param("MAV_SYS_ID", bad, int32=True).param_value) == 3
        gcs.text(lambda t: "MAV_SYS_ID" in t and "outside [1, 255]" in t)
    assert int_from_wire(gcs.set_param("SYS_AUTOSTART", 4001, int32=True).param_value) == 10015
    assert int_from_wire(gcs.set_param("MAV_SYS_ID", 42, int32=True).param_value) == 42
    gcs.text(lambda t: t == "MAV_SYS_ID 42 applies at the next boot (sysid 3 until then)")
    assert gcs.expect("HEARTBEAT").get_srcSystem() == 3  # this boot keeps its sysid
    v.params.save()  # what the core's saver writes
    assert json.loads(path.read_text())["values"] == {"MAV_SYS_ID": 42}
    again = InProcessVehicle(instance=2, params_path=path)  # the next boot
    assert again.client("gcs").expect("HEARTBEAT").get_srcSystem() == 42 == again.sysid


def test_protocol_version_available_and_current_modes():
    v = InProcessVehicle()
    c = v.client("api")
    for cmd, params in ((M.MAV_CMD_REQUEST_PROTOCOL_VERSION, (1,)), (M.MAV_CMD_REQUEST_MESSAGE, (300,))):
        got = ask(v, c, cmd, *params)
        assert got[-1].result == M.MAV_RESULT_ACCEPTED
        pv = next(m for m in got if m.get_type() == "PROTOCOL_VERSION")
        assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)  # PX4's send_protocol_version
    got = ask(v, c, M.MAV_CMD_REQUEST_MESSAGE, 435, 0)
    modes = [m for m in got if m.get_type() == "AVAILABLE_MODES"]
    assert got[-1].result == M.MAV_RESULT_ACCEPTED and [m.mode_index for m in modes] == list(range(1, 12))
    assert {m.number_modes for m in modes} == {11} and {m.custom_mode for m in modes} == {custom_mode(x) for x in Mode}
    by_mode = {m.custom_mode: m for m in modes}
    assert by_mode[custom_mode(Mode.POSCTL)].standard_mode == 1  # MAV_STANDARD_MODE_POSITION_HOLD
    assert by_mode[custom_mode(Mode.AUTO_RTL)].standard_mode == 5  # SAFE_RECOVERY, as PX4 maps RTL
    assert by_mode[custom_mode(Mode.ORBIT)].standard_mode == 2
    assert by_mode[custom_mode(Mode.AUTO_LOITER)].mode_name == "Hold"  # non-standard: named
    assert by_mode[custom_mode(Mode.AUTO_MISSION)].mode_name == ""
    one = [m for m in ask(v, c, M.MAV_CMD_REQUEST_MESSAGE, 435, 4) if m.get_type() == "AVAILABLE_MODES"]
    assert [(m.mode_index, m.custom_mode) for m in one] == [(4, custom_mode(Mode.AUTO_LOITER))]
    assert ask(v, c, M.MAV_CMD_REQUEST_MESSAGE, 435, 12)[-1].result == M.MAV_RESULT_DENIED
    got = ask(v, c, M.MAV_CMD_REQUEST_MESSAGE, 436)
    cm = next(m for m in got if m.get_type() == "CURRENT_MODE")
    assert cm.custom_mode == cm.intended_custom_mode == c.expect("HEARTBEAT").custom_mode


@pytest.fixture(scope="module")
def flying():
    """One vehicle for the shell's tests: armed and taken off through the shell, holding."""
    v = InProcessVehicle()
    c = v.client("api")
    c.heartbeat()
    assert "MIS_TAKEOFF_ALT: curr: 2.5000 -> new: 4.0000" in shell(c, "param set MIS_TAKEOFF_ALT 4\n")
    assert c.last["PARAM_VALUE"].param_id == "MIS_TAKEOFF_ALT" and c.last["PARAM_VALUE"].param_value == 4.0
    out = shell(c, "commander arm\n")
    assert out.startswith("commander arm\n") and out.endswith("pxh> ")  # echoed, then the prompt
    assert v.commander.status.armed
    shell(c, "commander takeoff\n")
    v.run_until(lambda: v.commander.status.mode is Mode.AUTO_LOITER and v.state.z_m > 3.8, 20, "the take-off")
    return v, c


def test_shell_commands(flying):
    v, c = flying
    help_text = shell(c, "help\n")
    for word in ("commander", "failure", "listener", "param", "status"):
        assert f"\n  {word}" in help_text
    out = shell(c, "param show MIS_*\n")
    assert "x + MIS_TAKEOFF_ALT [" in out and ": 4.0000" in out and "1/" in out
    assert "Parameter NOPE not found." in shell(c, "param set NOPE 1\n")
    assert "outside" in shell(c, "param set MIS_TAKEOFF_ALT 1000\n") and v.params.get("MIS_TAKEOFF_ALT") == 4.0
    status = shell(c, "status\n")
    assert "armed: yes" in status and "mode: AUTO.LOITER" in status and "landed: no" in status
    tick = shell(c, "listener tick\n")
    z = float(tick.split("measured.z_m: ")[1].split()[0])
    assert "TOPIC: tick" in tick and abs(z - v.core.last.measured.z_m) < 0.1 and "armed: True" in tick
    assert "did not match any known topics" in shell(c, "listener nope\n")
    assert "Invalid command: bogus\ntype 'help' for a list of commands\n" in shell(c, "bogus\n")
    assert "unknown failure unit warp" in shell(c, "failure warp off\n")
    failure = shell(c, "failure gps off\n")  # INJECT_FAILURE's own answer: refused while SYS_FAILURE_EN is 0
    assert "SYS_FAILURE_EN 0" in failure and "command 420 DENIED" in failure
    assert "Command 'failure' failed, returned 1." in failure and not v.commander.failures.injected
    shell(c, "param set SYS_FAILURE_EN 1\n")
    assert "failed" not in shell(c, "failure gps off\n")
    assert v.commander.failures.injected == {M.FAILURE_UNIT_SENSOR_GPS: M.FAILURE_TYPE_OFF}
    assert "failures injected: GPS off" in shell(c, "status\n")
    assert "not supported" in shell(c, "failure airspeed off\n")  # UNSUPPORTED, with the table's reason
    shell(c, "failure gps ok\n")
    assert not v.commander.failures.injected
    out = shell(c, "commander mode warp\n")
    assert "unsupported" in out and v.commander.status.mode is Mode.AUTO_LOITER
    shell(c, "commander mode posctl\r\n")  # MAVProxy's nsh module ends its lines so
    assert v.commander.status.mode is Mode.POSCTL
    out = shell(c, "commander disarm\n")  # in the air: the commander's own refusal, said in the shell
    assert "Command 'commander' failed" in out and v.commander.status.armed
    assert shell(c, "status\n", flags=0) == ""  # no RESPOND: the command runs, nothing comes back, session ends
    line = "param show MIS_TAKEOFF_ALT" + " " * 60 + "\n"  # as MAVSDK sends a long line: pieces without RESPOND
    shell(c, line[:70], flags=0)
    assert "x + MIS_TAKEOFF_ALT [" in shell(c, line[70:])


def test_shell_refuses_a_10000_character_line_and_flies_on(flying):
    v, c = flying
    z_before = v.state.z_m
    out = shell(c, "x" * 10_000 + "\n", quiet_s=1.0)
    assert "line too long: 10000 characters, at most 120; nothing run" in out
    assert "x" * 120 in out and "x" * 121 not in out and len(out) < 400  # the echo stops at the limit
    assert abs(v.state.z_m - z_before) < 0.3 and v.commander.status.armed
    shell(c, "commander land\n")
    assert v.commander.status.mode is Mode.AUTO_LAND and "mode: AUTO.LAND" in shell(c, "status\n")
