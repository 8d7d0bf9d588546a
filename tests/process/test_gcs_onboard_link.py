"""The web ground station's MAVLink link (gcs/commands.py) sits at the onboard link's default client port, 14030 + I:
the address the vehicle always serves (flightcore/io/mavlink/peers.py), so a crowd of other senders on the onboard
link cannot take the page's place among the link's peers. A second ground station of the same vehicle finds the
port taken, says so, and still works as one of the peers."""

import socket

from sim_instances import free_instance

from flightproto.ports import onboard_client_port, onboard_port
from gcs.commands import VehicleLink


def test_the_pages_link_is_the_onboard_links_default_client_and_a_second_one_says_it_is_not():
    instance = free_instance()
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # stands for the vehicle's onboard link
    vehicle.bind(("127.0.0.1", onboard_port(instance)))
    vehicle.settimeout(3.0)
    first = VehicleLink(1 + instance)
    second = VehicleLink(1 + instance)
    try:
        assert first.conn.port.getsockname() == ("127.0.0.1", onboard_client_port(instance))
        assert any("cannot bind UDP" in line for line in second.log), list(second.log)
        senders = set()
        while len(senders) < 2:  # both heartbeat the vehicle (1 Hz): the first from the default port
            _, addr = vehicle.recvfrom(2048)
            senders.add(addr[1])
        assert onboard_client_port(instance) in senders
    finally:
        first.close()
        second.close()
        vehicle.close()
