"""MAVLink 2 signing against an in-process vehicle (tests/vehicle_harness.py): the key file (flightproto.signing,
PX4's record), SETUP_SIGNING on the trusted link only, signed clients obeyed, unsigned, wrongly signed and replayed
frames dropped and counted, the vehicle's own frames signed, MAV_SIGN_CFG. Against a real vehicle with MAVProxy's
`signing` module: tests/compat/test_compat_signing.py."""

import hashlib
import os
import struct
import zlib

import pytest
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightproto import signing

KEY = hashlib.sha256(b"correct horse").digest()
OTHER = hashlib.sha256(b"battery staple").digest()


def cruise(c) -> float:
    c.mav.param_request_read_send(c.target_system, 1, b"MPC_XY_CRUISE", -1)
    return c.expect("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_CRUISE", 2.0).param_value


def answered(c, cmd=M.MAV_CMD_REQUEST_MESSAGE, *params, timeout_s=1.0) -> bool:
    """Whether the vehicle answers a command from `c` (a COMMAND_ACK within `timeout_s`)."""
    p = list(params or (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)) + [0.0] * 7
    c.mav.command_long_send(c.target_system, 1, cmd, 0, *p[:7])
    return c.recv("COMMAND_ACK", lambda m: m.command == cmd, timeout_s) is not None


@pytest.fixture
def keyed(tmp_path):
    """A vehicle started with a key in its key file."""
    path = tmp_path / "signing.key"
    signing.save_key(path, KEY)
    return InProcessVehicle(signing_key=path)


# --- the key file ---------------------------------------------------------------------------------------------

def test_the_key_file_is_pxs_record_private_and_atomic(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    path = signing.key_path(3)
    assert path == tmp_path / "data" / "flightstack" / "instance-3" / "signing.key"
    assert signing.load_key(path) is None  # no file: no key
    signing.save_key(path, KEY, 123456)
    assert path.stat().st_mode & 0o777 == 0o600
    assert signing.load_record(path) == (KEY, 123456)
    data = path.read_bytes()
    assert len(data) == 52 and data[:32] == KEY and struct.unpack_from("<QIB", data, 32) == (123456, 0x4E47534D, 1)
    # PX4's CRC: NuttX's crc32 over the first 48 bytes (table CRC-32 from 0, no final inversion).
    assert struct.unpack_from("<I", data, 48)[0] == zlib.crc32(data[:48], 0xFFFFFFFF) ^ 0xFFFFFFFF
    assert [p.name for p in path.parent.iterdir()] == ["signing.key"]  # no temporary file left
    # PX4's older 40-byte file (key, timestamp) reads too; the all-zero record is "signing off".
    path.write_bytes(OTHER + struct.pack("<Q", 7))
    assert signing.load_record(path) == (OTHER, 7)
    signing.disable(path)
    assert signing.load_key(path) is None and len(path.read_bytes()) == 52


@pytest.mark.parametrize("damage", ["short", "crc", "magic"])
def test_a_damaged_key_file_is_a_clear_error_and_the_vehicle_does_not_start_open(tmp_path, damage):
    path = tmp_path / "signing.key"
    signing.save_key(path, KEY)
    data = bytearray(path.read_bytes())
    if damage == "short":
        data = data[:20]
    elif damage == "crc":
        data[5] ^= 1
    else:
        data[40] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(signing.SigningKeyError, match=str(path)):
        signing.load_key(path)
    with pytest.raises(OSError, match="signing.key"):  # the core's start-up reports an OSError and exits
        InProcessVehicle(signing_key=path)


# --- a vehicle with a key ---------------------------------------------------------------------------------------

def test_a_signed_client_is_obeyed_and_the_vehicle_signs_what_it_sends(keyed):
    c = keyed.client("api")
    c.setup_signing(KEY)
    hb = c.expect("HEARTBEAT")
    assert hb.get_signed() and hb.get_link_id() == 1  # the API link's link id
    assert answered(c)
    assert c.set_param("MPC_XY_CRUISE", 4.0).param_value == pytest.approx(4.0)
    assert keyed.links["api"].signing_rejected == 0


def test_unsigned_and_wrongly_signed_frames_are_dropped_and_counted(keyed):
    stranger = keyed.client("api", source_system=200, default=False)
    assert not answered(stranger)
    stranger.mav.param_set_send(keyed.sysid, 1, b"MPC_XY_CRUISE", 9.0, M.MAV_PARAM_TYPE_REAL32)
    forger = keyed.client("api", source_system=201, default=False)
    forger.setup_signing(OTHER)
    assert not answered(forger)
    forger.mav.command_long_send(keyed.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)
    keyed.run(0.1)
    assert keyed.links["api"].signing_rejected == 4
    assert not keyed.commander.armed and keyed.params.get("MPC_XY_CRUISE") != 9.0
    # Nor did either become a peer of the link: the vehicle's traffic goes to its default remote only.
    assert keyed.links["api"].status()["peers"] == ["default:14540"]
    # A keyless client still reads the (signed) telemetry: signing authenticates, it does not hide.
    assert keyed.client("gcs").expect("ATTITUDE").get_signed() is False  # (it cannot check it: no key)


def test_a_replayed_frame_is_refused_on_its_own_link_and_on_another(keyed):
    c = keyed.client("api")
    c.setup_signing(KEY)
    sent = []
    wire = c.mav.file
    c.mav.file = type("Tap", (), {"write": lambda self, d: (sent.append(bytes(d)), wire.write(d))})()
    assert c.set_param("MPC_XY_CRUISE", 4.0).param_value == pytest.approx(4.0)
    captured = sent[-1]
    assert c.set_param("MPC_XY_CRUISE", 6.0).param_value == pytest.approx(6.0)
    c.raw(captured)  # the same bytes, timestamp and all
    keyed.links["gcs"].inbox.append((captured, ("elsewhere", 1)))
    keyed.run(0.1)
    assert keyed.params.get("MPC_XY_CRUISE") == pytest.approx(6.0)
    assert keyed.links["api"].signing_rejected == 1 and keyed.links["gcs"].signing_rejected == 1


def test_a_forged_frame_with_a_far_timestamp_does_not_lock_the_client_out(keyed):
    c = keyed.client("api")
    c.setup_signing(KEY)
    assert answered(c)
    # The client's stream (link id 0, sysid 250, compid 190) with a timestamp far ahead and a wrong signature:
    # pymavlink alone would record the timestamp before it checks the signature.
    forged = c.mav.command_long_encode(keyed.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    saved = c.mav.signing.timestamp
    c.mav.signing.timestamp = (1 << 48) - 10
    data = bytearray(forged.pack(c.mav))
    data[-1] ^= 0xFF
    c.mav.signing.timestamp = saved
    c.raw(bytes(data))
    keyed.run(0.05)
    assert not keyed.commander.armed and keyed.links["api"].signing_rejected == 1
    assert answered(c)  # its next, rightly signed frames are still taken


def test_unsigned_heartbeats_are_heard_but_keep_no_data_link_alive(keyed):
    c = keyed.client("gcs")
    c.setup_signing(KEY)
    c.set_param("COM_DL_LOSS_T", 2.0)
    c.heartbeat()
    keyed.run(0.1)
    assert keyed.commander.gcs_heard_s is not None
    heard = keyed.commander.gcs_heard_s
    rogue = keyed.client("gcs", source_system=200, default=False)
    for _ in range(30):  # 3 s of unsigned GCS heartbeats (the allow-list lets them in, for discovery)
        rogue.heartbeat()
        keyed.run(0.1)
    assert keyed.links["gcs"].signing_rejected == 0  # heard, not dropped
    assert keyed.commander.gcs_heard_s == heard
    assert rogue.drain() == []  # and no place among the link's peers: the vehicle sends it nothing
    assert keyed.face.link_status()["data_link_lost"]


def test_mav_sign_cfg_1_spares_the_onboard_link_and_0_requires_nothing(keyed):
    onboard, api = keyed.client("onboard"), keyed.client("api")
    assert not answered(onboard) and not answered(api)  # 2, the default: every link
    keyed.face.signing.mode = lambda: 1
    assert answered(onboard) and not answered(api)
    keyed.face.signing.mode = lambda: 0
    assert answered(onboard) and answered(api)
    assert api.expect("HEARTBEAT").get_signed() is False and keyed.links["api"].status()["signing"] == "on"


def test_mav_sign_cfg_is_changed_only_by_a_signed_param_set(keyed):
    """MAV_SIGN_CFG 1 lets unsigned frames in on the onboard link; one of them must not switch signing off."""
    keyed.face.params.set("MAV_SIGN_CFG", 1)
    onboard = keyed.client("onboard")
    onboard.set_param("MAV_SIGN_CFG", 0, int32=True)  # unsigned: answered with the value in force
    assert keyed.face.params.get("MAV_SIGN_CFG") == 1
    onboard.text(lambda t: t.startswith("MAV_SIGN_CFG changes only in a signed PARAM_SET"), timeout_s=1)
    assert cruise(onboard) > 0  # other parameters still read unsigned on that link
    onboard.setup_signing(KEY)
    onboard.set_param("MAV_SIGN_CFG", 0, int32=True)
    assert keyed.face.params.get("MAV_SIGN_CFG") == 0


# --- SETUP_SIGNING ----------------------------------------------------------------------------------------------

def setup_signing(c, key: bytes, timestamp: int = 1) -> None:
    c.mav.setup_signing_send(c.target_system, 1, list(key), timestamp)


def test_a_first_key_says_what_a_lowered_mav_sign_cfg_leaves_open(tmp_path):
    """Before a key exists anyone may lower MAV_SIGN_CFG; the key's arrival then says what that leaves open."""
    v = InProcessVehicle(signing_key=tmp_path / "signing.key")
    onboard = v.client("onboard")
    onboard.set_param("MAV_SIGN_CFG", 0, int32=True)
    setup_signing(onboard, KEY)
    said = onboard.text(lambda t: "signing on" in t)
    assert said == "MAVLink signing on, but MAV_SIGN_CFG 0: unsigned frames are still obeyed on every link"


def test_a_first_key_is_taken_on_the_onboard_link_only_and_persisted(tmp_path):
    path = tmp_path / "signing.key"
    v = InProcessVehicle(signing_key=path)
    api = v.client("api")
    setup_signing(api, KEY)
    assert "onboard link only" in api.text(lambda t: t.startswith("SETUP_SIGNING refused"))
    assert not path.exists() and answered(api)  # nothing changed
    gs = v.client("onboard", source_system=245, default=False)  # the web ground station's way: udpout
    setup_signing(gs, KEY)
    assert api.text(lambda t: "signing on" in t) == "MAVLink signing on (MAV_SIGN_CFG 2)"
    assert signing.load_key(path) == KEY and path.stat().st_mode & 0o777 == 0o600
    assert not answered(api)  # from now on, unsigned is refused
    api.setup_signing(KEY)
    assert api.expect("HEARTBEAT").get_signed() and answered(api)
    # The key outlives the run: a vehicle started again on the same file signs and requires it.
    again = InProcessVehicle(signing_key=path)
    assert not answered(again.client("api", default=True))
    c = again.client("gcs")
    c.setup_signing(KEY)
    assert answered(c)


def test_once_signing_is_on_only_the_key_holder_changes_it_and_never_while_armed(keyed):
    holder = keyed.client("api")
    holder.setup_signing(KEY)
    onboard = keyed.client("onboard", source_system=245, default=False)
    setup_signing(onboard, OTHER)  # unsigned: dropped before any handler, even on the trusted link
    keyed.run(0.1)
    assert keyed.links["onboard"].signing_rejected == 1 and keyed.face.signing.key == KEY
    assert holder.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    setup_signing(holder, OTHER)  # signed, but armed
    assert "while armed" in holder.text(lambda t: t.startswith("SETUP_SIGNING refused"))
    assert holder.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
    setup_signing(holder, OTHER)  # signed with the current key, on any link: a new key
    holder.setup_signing(OTHER)  # (as MAVProxy's `signing setup` does: the new key at once, for the answer)
    holder.text(lambda t: "signing on" in t)
    assert signing.load_key(keyed.signing_key) == OTHER
    assert answered(holder)
    old = keyed.client("api", source_system=202, default=False)
    old.setup_signing(KEY, allow_unsigned_callback=lambda mav, msg_id: True)
    assert not answered(old)  # the old key no longer works
    holder.mav.setup_signing_send(keyed.sysid, 1, [0] * 32, 0)  # the blank key, signed: signing off
    holder.disable_signing()  # (as MAVProxy's `signing remove` does)
    assert holder.text(lambda t: "signing" in t) == "MAVLink signing off"
    assert signing.load_key(keyed.signing_key) is None and os.path.exists(keyed.signing_key)
    assert answered(keyed.client("api", source_system=200, default=False))


def test_the_web_ground_stations_way_signs_on_the_onboard_link(tmp_path, monkeypatch):
    """What gcs/ does: load_key(key_path(instance)), setup_signing(key, sign_outgoing=True), on the onboard link."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    signing.save_key(signing.key_path(0), KEY)
    v = InProcessVehicle(signing_key=signing.key_path(0))
    gs = v.client("onboard", source_system=245, default=False)
    gs.setup_signing(signing.load_key(signing.key_path(0)), sign_outgoing=True)
    gs.heartbeat()
    assert answered(gs)
    assert gs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert v.links["onboard"].signing_rejected == 0
