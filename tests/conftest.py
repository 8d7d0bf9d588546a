import pytest
from sim_instances import release_instances


@pytest.fixture(autouse=True)
def _instances():
    """Set up before, torn down after every other fixture of a test: its processes are gone by then."""
    yield
    release_instances()
