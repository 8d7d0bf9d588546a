"""Who may speak to an in-process vehicle (tests/vehicle_harness.py), and who is answered: frames with the vehicle's
own sysid dropped; several clients on one link each served, the link's default remote always; the data-link timer
fed only by GCS heartbeats on the GCS and API links; the link budget's deadline and round robin; STATUSTEXT rate
limited with a count; the .tlog capped."""

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M
from vehicle_harness import InProcessVehicle

from flightcore.io.mavlink.peers import MAX_PEERS, TIMEOUT_S


@pytest.fixture
def vehicle():
    return InProcessVehicle()


def kinds(c) -> list[str]:
    return [m.get_type() for m in c.drain()]


def test_frames_claiming_the_vehicles_own_sysid_are_dropped_and_counted(vehicle):
    spoof = vehicle.client("api", source_system=vehicle.sysid, default=False)
    spoof.mav.command_long_send(vehicle.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0)
    spoof.mav.param_set_send(vehicle.sysid, 1, b"MPC_XY_CRUISE", 9.0, M.MAV_PARAM_TYPE_REAL32)
    spoof.heartbeat()
    vehicle.run(0.5)
    assert vehicle.links["api"].own_sysid == 3
    assert not vehicle.commander.armed and vehicle.params.get("MPC_XY_CRUISE") != 9.0
    assert vehicle.commander.gcs_heard_s is None  # nor does its heartbeat count
    assert kinds(spoof) == []  # and it took no place among the link's peers
    assert vehicle.face.link_status()["links"]["api"]["own_sysid"] == 3


def test_five_clients_on_one_link_each_get_the_streams_and_their_answers(vehicle):
    clients = [vehicle.client("api", source_system=200 + i, default=False) for i in range(5)]
    listener = vehicle.client("api")  # at the default remote, silent
    for c in clients:
        c.heartbeat()
    vehicle.run(1.5)
    for c in [*clients, listener]:
        got = kinds(c)
        assert got.count("HEARTBEAT") >= 1 and got.count("ATTITUDE") >= 25, (c.addr, got.count("ATTITUDE"))
    assert clients[3].command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == \
        M.MAV_RESULT_ACCEPTED
    # The answer went to every peer of the link, as PX4 broadcasts on a link.
    assert "COMMAND_ACK" in kinds(clients[0]) and "COMMAND_ACK" in kinds(listener)


def test_a_rogues_heartbeats_do_not_cut_the_default_remotes_telemetry(vehicle):
    gcs = vehicle.client("gcs")  # QGroundControl, listening on 14550
    rogue = vehicle.client("gcs", source_system=66, default=False)
    gcs.drain()
    for _ in range(20):  # 2 s of 10 Hz heartbeats from another address
        rogue.heartbeat()
        vehicle.run(0.1)
    assert kinds(gcs).count("ATTITUDE") >= 38  # 20 Hz, untouched
    assert kinds(rogue).count("ATTITUDE") >= 30  # (served too: a peer, not a thief)


def test_the_peer_table_is_bounded_and_forgets_the_silent(vehicle):
    link = vehicle.links["api"]
    crowd = [vehicle.client("api", source_system=100 + i, default=False) for i in range(MAX_PEERS + 1)]
    for c in crowd:
        c.heartbeat()
        vehicle.run(0.01)
    vehicle.run(0.5)
    assert "ATTITUDE" not in kinds(crowd[-1]) and link.peers.refused == 1  # a full table takes no newcomer
    assert all("ATTITUDE" in kinds(c) for c in crowd[:-1])
    for _ in range(int(TIMEOUT_S) + 1):  # the first keeps speaking; the others fall silent
        crowd[0].heartbeat()
        vehicle.run(1.0)
    assert link.status()["peers"] == ["default:14540", f"{crowd[0].addr[0]}:{crowd[0].addr[1]}"]
    kinds(crowd[1])
    vehicle.run(0.5)
    assert kinds(crowd[1]) == []
    crowd[-1].heartbeat()  # there is room again
    vehicle.run(0.5)
    assert "ATTITUDE" in kinds(crowd[-1])


# --- the data link ----------------------------------------------------------------------------------------------

def data_link_lost(v) -> bool:
    return v.face.link_status()["data_link_lost"]


def heartbeats(v, c, seconds: float, mav_type=M.MAV_TYPE_GCS) -> None:
    for _ in range(int(seconds)):
        c.mav.heartbeat_send(mav_type, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        v.run(1.0)


@pytest.mark.parametrize("link", ["gcs", "api"])
def test_a_gcs_heartbeat_on_the_gcs_and_api_links_keeps_the_data_link(vehicle, link):
    c = vehicle.client(link)
    c.set_param("COM_DL_LOSS_T", 2.0)
    heartbeats(vehicle, c, 6)
    assert vehicle.commander.gcs_heard_s is not None and not data_link_lost(vehicle)


def test_data_link_loss_fires_while_only_a_non_gcs_heartbeats(vehicle):
    gcs = vehicle.client("gcs")
    gcs.set_param("COM_DL_LOSS_T", 2.0)
    heartbeats(vehicle, gcs, 2)
    companion = vehicle.client("api", source_system=42, default=False)
    heartbeats(vehicle, companion, 4, M.MAV_TYPE_ONBOARD_CONTROLLER)
    assert data_link_lost(vehicle)
    assert "data link lost" in gcs.text(lambda t: "data link lost" in t, timeout_s=1)


def test_data_link_loss_fires_while_only_the_onboard_link_hears_a_gcs(vehicle):
    gcs = vehicle.client("gcs")
    gcs.set_param("COM_DL_LOSS_T", 2.0)
    heartbeats(vehicle, gcs, 2)
    web = vehicle.client("onboard", source_system=245, default=False)  # the web ground station, still open
    heartbeats(vehicle, web, 4)
    assert data_link_lost(vehicle)


# --- the link budget --------------------------------------------------------------------------------------------

def test_a_passed_deadline_takes_one_datagram_per_link_and_serves_every_link(vehicle):
    api, gcs = vehicle.client("api"), vehicle.client("gcs")
    vehicle.run(0.1)
    for _ in range(500):  # a flood waiting on the API link
        api.heartbeat()
    gcs.mav.command_long_send(vehicle.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                              M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    before = {name: link.drained for name, link in vehicle.links.items()}
    for _ in range(3):
        vehicle.face.service(vehicle.record, deadline_ns=0)  # a budget already spent
    took = {name: link.drained - before[name] for name, link in vehicle.links.items()}
    assert took == {"gcs": 1, "api": 3, "onboard": 0}  # one each a service: the rest stays queued
    assert len(vehicle.links["api"].inbox) == 497
    assert gcs.expect("COMMAND_ACK", timeout_s=0.01).result == M.MAV_RESULT_ACCEPTED  # not starved
    vehicle.face.service(vehicle.record)  # without a deadline: the per-call bound only
    assert len(vehicle.links["api"].inbox) == 497 - 32


def test_a_passed_deadline_cuts_a_flood_of_garbage_after_one_datagram(vehicle):
    """Datagrams with no valid frame hand over no message, but parsing them is work: the deadline holds there too."""
    api = vehicle.client("api")
    vehicle.run(0.1)
    for i in range(50):
        api.raw(bytes([0xFD, 9, 0, 0, i]) + bytes(40), ("garbage", 1))
    before = vehicle.links["api"].drained
    vehicle.face.service(vehicle.record, deadline_ns=0)
    assert vehicle.links["api"].drained - before == 1 and vehicle.links["api"].bad_frames > 0


def test_the_service_starts_with_the_next_link_each_time(vehicle):
    order = []
    for link in vehicle.face.links:
        link.receive = (lambda name, original: lambda deadline_ns=None: (order.append(name), original(deadline_ns))[1])(
            link.name, link.receive)
    for _ in range(3):
        vehicle.face.service(vehicle.record or vehicle.core.tick(0, vehicle.sim.measured_state()))
    assert order == ["gcs", "api", "onboard", "api", "onboard", "gcs", "onboard", "gcs", "api"]


# --- STATUSTEXT and the .tlog -----------------------------------------------------------------------------------

def test_a_flood_of_status_texts_is_limited_and_the_suppressed_counted(vehicle):
    api = vehicle.client("api")
    vehicle.run(0.1)
    api.drain()
    for _ in range(200):  # 200 refused SET_MODEs in 0.2 s, each explained in a text
        api.mav.set_mode_send(vehicle.sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0x7F0000)
        vehicle.tick()
    vehicle.run(0.3)
    texts = [m.text for m in api.drain() if m.get_type() == "STATUSTEXT"]
    assert 20 <= len(texts) <= 20 + 5 + 1  # the burst, then 10 a second
    assert all("not supported" in t for t in texts)
    vehicle.run(2.0)  # the flood is over; the count is said with the next text that goes out
    api.mav.set_mode_send(vehicle.sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0x7F0000)
    first = api.text(lambda t: True, timeout_s=1)
    assert first == f"{200 - len(texts)} status texts suppressed"
    assert "not supported" in api.text(lambda t: True, timeout_s=1)
    assert vehicle.face.link_status()["texts_suppressed"] == 200 - len(texts)


def test_critical_texts_are_never_held_back(vehicle):
    gcs = vehicle.client("gcs")
    vehicle.run(0.1)
    for _ in range(30):
        vehicle.face.statustext("noise", M.MAV_SEVERITY_INFO)
    vehicle.face.statustext("failsafe!", M.MAV_SEVERITY_CRITICAL)
    texts = [m.text for m in gcs.drain() if m.get_type() == "STATUSTEXT"]
    assert texts == ["noise"] * 20 + ["failsafe!"]  # at once, though the bucket is empty
    vehicle.run(1.0)
    vehicle.face.statustext("calm again")
    assert [m.text for m in gcs.drain() if m.get_type() == "STATUSTEXT"] == ["10 status texts suppressed",
                                                                             "calm again"]


def test_the_tlog_stops_at_its_cap_counts_the_rest_and_says_so_once(tmp_path):
    path = tmp_path / "gcs.tlog"
    v = InProcessVehicle(tlog_path=path, tlog_max_bytes=20_000)
    gcs = v.client("gcs")
    assert "full" in gcs.text(lambda t: ".tlog" in t, timeout_s=8)
    v.run(2.0)
    assert [m.text for m in gcs.drain() if m.get_type() == "STATUSTEXT" and ".tlog" in m.text] == []  # once
    assert v.face.link_status()["tlog_dropped"] > 100
    v.face.close()
    assert 19_000 < path.stat().st_size <= 20_000
    log = mavutil.mavlink_connection(str(path))
    frames = 0
    while log.recv_msg() is not None:
        frames += 1
    assert frames > 100  # what was written reads back
