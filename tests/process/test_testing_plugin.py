"""flightstack.testing, the pytest plugin users' CI loads through its `pytest11` entry point: a user's test file,
run by pytest in a process of its own (pytester), flies a mission under the `vehicle` fixture; a failing one gets
the vehicle's log in its report; a fleet comes from the `fleet` factory; nothing is left running."""

import os
import textwrap

import pytest

pytest_plugins = ["pytester"]

USER_TEST = '''
from pymavlink.dialects.v20 import common as M

def test_square_mission(vehicle):
    vehicle.upload_mission([(0, 0, 3), (4, 0, 3), (4, 4, 3), (0, 4, 3)])  # north, east, up (m) from home
    assert vehicle.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    vehicle.wait_mode("MISSION")
    vehicle.until(lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 5, sim_s=90)
    vehicle.wait_landed(sim_s=60)
'''


def processes_under(path) -> set[int]:
    """The flightstack processes working in a directory under `path` (the user's vehicles: `up` and its children
    run in the test's tmp_path): other tests' vehicles, started meanwhile on other workers, are not this run's."""
    out = set()
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                cmd, cwd = open(f"/proc/{pid}/cmdline", "rb").read(), os.readlink(f"/proc/{pid}/cwd")
            except OSError:
                continue
            if b"flightstack" in cmd and cwd.startswith(str(path)):
                out.add(int(pid))
    return out


@pytest.fixture
def user_run(pytester):
    def run(source: str, *args):
        pytester.makepyfile(test_user=textwrap.dedent(source))
        result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-n", "0", *args, timeout=240)
        return result, processes_under(pytester.path)
    return run


def test_a_users_test_flies_a_mission_under_the_vehicle_fixture_and_leaves_nothing_running(user_run):
    result, left = user_run(USER_TEST)
    result.assert_outcomes(passed=1)
    assert not left, left


def test_a_failing_users_test_reports_the_vehicles_log(user_run):
    result, left = user_run('''
        def test_wrong_mode(vehicle):
            vehicle.wait_mode("OFFBOARD", sim_s=2)
    ''')
    result.assert_outcomes(failed=1)
    out = result.stdout.str()
    assert "no HEARTBEAT in OFFBOARD within 2 s of simulated time" in out
    assert "flightstack vehicle" in out and "core  pid" in out  # the log's section: up's own lines
    assert not left, left


def test_a_fleet_from_the_factory(user_run):
    result, left = user_run('''
        def test_two(fleet):
            a, b = fleet(2)
            assert b.sysid == a.sysid + 1 and b.mavsdk_url is None
            a.wait_mode("LOITER", sim_s=5)
            b.wait_mode("LOITER", sim_s=5)
    ''')
    result.assert_outcomes(passed=1)
    assert not left, left


@pytest.mark.parametrize("n", [0, 101, 1000])
def test_a_fleet_larger_than_the_ports_allow_is_refused_with_a_reason(n):
    from flightstack.testing.instances import free_instances

    with pytest.raises(ValueError, match=rf"a fleet of {n} vehicles: 1 … 100 fit the fleets' instances 150 … 249"):
        free_instances(n)
