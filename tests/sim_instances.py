"""Simulator instances for tests that open real ports: the project's tests reserve them as users' tests do, with
flightstack.testing's reservation (one lock file per instance, across concurrent pytest runs and xdist workers)."""

from flightstack.testing.instances import (  # noqa: F401  (the tests' names for them)
    FLEET_INSTANCES,
    INSTANCES,
    LOCK_DIR,
    free_instance,
    free_instances,
    release_instances,
    wait_for,
)
