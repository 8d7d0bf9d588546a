"""Simulator instances for tests that open real ports: reserved per test, across concurrent pytest runs."""

from __future__ import annotations

import fcntl
import random
import socket
import tempfile
import time
from pathlib import Path

from flightmath.hil import sim_port

INSTANCES = range(150, 255)  # other test files use low fixed instances
# Instances are reserved across processes (two pytest runs at once) with a lock file each, held until the
# test that took it has ended (tests/conftest.py releases them).
LOCK_DIR = Path(tempfile.gettempdir()) / "flightstack-test-instances"
_held: dict[int, object] = {}


def free_instance() -> int:
    """An instance reserved for this test whose port nobody listens on."""
    LOCK_DIR.mkdir(exist_ok=True)
    start = random.randrange(len(INSTANCES))
    for i in range(len(INSTANCES)):
        inst = INSTANCES[(start + i) % len(INSTANCES)]
        if inst in _held:
            continue
        f = open(LOCK_DIR / f"{inst}.lock", "a")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            continue
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", sim_port(inst)))
        except OSError:
            f.close()
            continue
        finally:
            s.close()
        _held[inst] = f
        return inst
    raise RuntimeError(f"no free simulator instance in {INSTANCES}")


def release_instances() -> None:
    for f in _held.values():
        f.close()
    _held.clear()


def wait_for(predicate, timeout: float, what: str, poll_s: float = 0.005):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(poll_s)
