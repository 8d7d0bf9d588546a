"""PX4's environment variables honoured by real processes, and the image's healthcheck against a real vehicle
(README.md, "PX4's environment variables"; docker/README.md, "One line")."""

import signal
import socket
import subprocess
import time

from sim_instances import free_instance
from test_docker import healthcheck_command

from flightproto.ports import port_free, sim_port, sysid, vehicle_ports

HOME = {"PX4_HOME_LAT": "-35.363261", "PX4_HOME_LON": "149.165230", "PX4_HOME_ALT": "584"}


def test_sitl_takes_its_speed_home_and_instance_from_px4s_variables(spawn, monkeypatch):
    instance = free_instance()
    for name, value in {**HOME, "PX4_SIM_SPEED_FACTOR": "4", "PX4_INSTANCE": str(instance)}.items():
        monkeypatch.setenv(name, value)
    sim = spawn(["sitl"])
    line = sim.wait_line(r"listening on")
    assert line == (f"listening on tcp 127.0.0.1:{sim_port(instance)}, speed 4, "
                    f"home -35.3632610,149.1652300,584.00"), line
    socket.create_connection(("127.0.0.1", sim_port(instance)), timeout=2).close()  # the port it said
    sim.signal(signal.SIGTERM)
    assert sim.wait(5) == 0


def test_a_bad_variable_starts_nothing(spawn, monkeypatch):
    instance = free_instance()
    monkeypatch.setenv("PX4_INSTANCE", str(instance))
    monkeypatch.setenv("PX4_HOME_LAT", "abc")
    up = spawn(["up", "--no-gcs", "--no-telemetry"])
    assert up.wait(30) == 2
    assert up.lines["err"] == ["flightstack up: error: environment variable PX4_HOME_LAT='abc' is not a number "
                               "(latitude in degrees)"], up.text()
    assert up.lines["out"] == []  # no child was started (up names each one it starts)
    assert all(port_free(what, port) for what, port in vehicle_ports(instance))


def test_the_healthcheck_passes_once_the_vehicle_flies_under_up(spawn, monkeypatch):
    """The image's own HEALTHCHECK command, its instance from PX4_INSTANCE as `docker run -e` would set it."""
    instance = free_instance()
    monkeypatch.setenv("PX4_INSTANCE", str(instance))
    up = spawn(["up", "--no-gcs", "--no-telemetry", "--speed", "1"])
    up.wait_line(r"core connected", stream="err")  # the simulator has its core: ticks flow
    start = time.monotonic()
    r = subprocess.run(healthcheck_command(), capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"healthy: HEARTBEAT from sysid {sysid(instance)}" in r.stdout and time.monotonic() - start < 3
    up.signal(signal.SIGTERM)
    assert up.wait(5) == 0
