import pytest
from cli_process import Proc
from sim_instances import release_instances


@pytest.fixture(autouse=True)
def _instances():
    """Set up before, torn down after every other fixture of a test: its processes are gone by then."""
    yield
    release_instances()


@pytest.fixture
def spawn(tmp_path):
    """spawn(args) → a running Proc; each (and its reported children) is killed at teardown."""
    procs: list[Proc] = []

    def start(args: list[str]) -> Proc:
        p = Proc([str(a) for a in args], tmp_path)
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.kill()
