"""Simulator instances for tests that open real ports: reserved per test, across concurrent pytest runs and xdist
workers (a lock file per instance, held until the test that took it has ended; its ports are checked free too)."""

from __future__ import annotations

import fcntl
import random
import tempfile
import time
from pathlib import Path

from flightproto.ports import API_REMOTE_BASE, onboard_client_port, port_free, vehicle_ports

# Single vehicles take instances 1 … 8: a client listens on 14540 + I as against PX4 SITL. Not 9: its client port
# 14549 is also where every vehicle past instance 9 sends its API link (PX4's rule), so a fleet running on another
# worker would talk to instance 9's client. Fleets, whose clients speak first, take 150 … 249.
INSTANCES = range(1, 9)
FLEET_INSTANCES = range(150, 250)
# Instances are reserved across processes (two pytest runs at once) with a lock file each, held until the
# test that took it has ended (flightstack.testing.plugin, and tests/conftest.py, release them).
LOCK_DIR = Path(tempfile.gettempdir()) / "flightstack-test-instances"
_held: dict[int, object] = {}


def _try_reserve(inst: int):
    """The held lock file of `inst` if nobody else has it and its ports are free, else None."""
    if inst in _held:
        return None
    f = open(LOCK_DIR / f"{inst}.lock", "a")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        return None
    if not _ports_free(inst):
        f.close()
        return None
    return f


def free_instance() -> int:
    """An instance reserved for this test whose ports nobody holds."""
    LOCK_DIR.mkdir(exist_ok=True)
    start = random.randrange(len(INSTANCES))
    for i in range(len(INSTANCES)):
        inst = INSTANCES[(start + i) % len(INSTANCES)]
        f = _try_reserve(inst)
        if f is not None:
            _held[inst] = f
            return inst
    raise RuntimeError(f"no free simulator instance in {INSTANCES}")


def free_instances(n: int) -> int:
    """The first of n consecutive instances, all reserved for this test (a fleet)."""
    if not 1 <= n <= len(FLEET_INSTANCES):
        raise ValueError(f"a fleet of {n} vehicles: 1 … {len(FLEET_INSTANCES)} fit the fleets' instances "
                         f"{FLEET_INSTANCES.start} … {FLEET_INSTANCES.stop - 1} (each vehicle takes its own ports)")
    LOCK_DIR.mkdir(exist_ok=True)
    for _ in range(200):
        first = random.randrange(FLEET_INSTANCES.start, FLEET_INSTANCES.stop - n + 1)
        got = []
        for inst in range(first, first + n):
            f = _try_reserve(inst)
            if f is None:
                break
            got.append((inst, f))
        if len(got) == n:
            _held.update(got)
            return first
        for _, f in got:
            f.close()
    raise RuntimeError(f"no {n} consecutive free instances in {FLEET_INSTANCES}")


def _ports_free(inst: int) -> bool:
    """The simulator's TCP port and the vehicle's UDP ports (its links, and its clients' ports 14540 + I and
    14030 + I): instance I's API link port 14580 + I is instance I + 40's client port, so both kinds are
    checked."""
    wanted = [*vehicle_ports(inst), ("udp", API_REMOTE_BASE + inst), ("udp", onboard_client_port(inst))]
    return all(port_free(proto, port) for proto, port in wanted)


def release_instances() -> None:
    for f in _held.values():
        f.close()
    _held.clear()


def release(first: int, n: int = 1) -> None:
    """Give back instances first … first + n − 1 (their vehicle is gone)."""
    for inst in range(first, first + n):
        f = _held.pop(inst, None)
        if f is not None:
            f.close()


def wait_for(predicate, timeout: float, what: str, poll_s: float = 0.005):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(poll_s)
