"""The pytest plugin (entry point `pytest11`: flightstack): fixtures for a test that flies a real vehicle.

    def test_takes_off(vehicle):                        # one vehicle, `up --speed 0`, its own instance and ports
        vehicle.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        vehicle.wait_mode("LOITER")

    @pytest.mark.flightstack(speed=1, args=["--config", "realistic"])   # how the vehicle is started
    def test_at_real_time(vehicle): ...

    def test_three(fleet):
        a, b, c = fleet(3)                              # one `up --vehicles 3`

Each vehicle takes an instance reserved across processes (a lock file each: parallel-safe under pytest-xdist, and
across concurrent pytest runs), runs in the test's tmp_path, and is stopped at teardown; `up` stops its children
within 2 s and they die with it. A failed test's report carries the vehicle's log (`up`'s output); its directory
(parameters, .tlog, .corelog) stays in pytest's tmp_path.
"""

from __future__ import annotations

import pytest

from flightstack.testing.instances import free_instance, free_instances, release
from flightstack.testing.vehicle import start, start_fleet

LOG_SECTION = "flightstack vehicle"
_STARTED = pytest.StashKey[list]()


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "flightstack(speed=0, args=()): how the `vehicle` fixture starts its vehicle "
                                       "(`flightstack up --speed` and more `up` arguments)")


def _options(request) -> tuple[float, tuple]:
    marker = request.node.get_closest_marker("flightstack")
    kwargs = marker.kwargs if marker is not None else {}
    return float(kwargs.get("speed", 0.0)), tuple(kwargs.get("args", ()))


@pytest.fixture
def vehicle(request, tmp_path):
    """A running vehicle (flightstack.testing.SitlVehicle): `.mavlink_url`, `.mavsdk_url`, `.sysid`, `.mav` (a
    pymavlink client on its API link), `.until`, `.wait_mode`, `.wait_landed`, `.command`, `.workdir`."""
    speed, args = _options(request)
    instance = free_instance()
    try:
        v = start(instance, tmp_path / "vehicle", speed, args)
    except BaseException:
        release(instance)
        raise
    request.node.stash.setdefault(_STARTED, []).append(v.up)
    try:
        yield v
    finally:
        v.close()
        v.up.stop()
        release(instance)


@pytest.fixture
def fleet(request, tmp_path):
    """fleet(n, speed=0, args=()) → n running vehicles of one `up --vehicles n`; stopped at teardown."""
    ups = []

    def make(n: int, speed: float | None = None, args=None):
        marked_speed, marked_args = _options(request)
        first = free_instances(n)
        try:
            vehicles = start_fleet(first, n, tmp_path / f"fleet-{len(ups)}",
                                   marked_speed if speed is None else speed, marked_args if args is None else args)
        except BaseException:
            release(first, n)
            raise
        ups.append((vehicles, vehicles[0].up, first, n))
        request.node.stash.setdefault(_STARTED, []).append(vehicles[0].up)
        return vehicles

    try:
        yield make
    finally:
        for vehicles, up, first, n in ups:
            for v in vehicles:
                v.close()
            up.stop()
            release(first, n)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.failed:
        for up in item.stash.get(_STARTED, []):
            report.sections.append((f"{LOG_SECTION} ({up.log_path})", up.log()[-20000:]))
    return report
