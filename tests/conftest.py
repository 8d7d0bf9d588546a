"""Shared fixtures, the layers, and how the suite runs in parallel (docs/testing.md).

The suite runs on pytest-xdist by default (pyproject's `-n auto`): one worker per CPU (at most MAX_WORKERS),
each worker — and every process it starts — pinned to a CPU of its own, so that two workers' vehicles never
share a CPU and `up --speed 0` picks its one-CPU placement instead of busy-polling on both. A run of named
files or tests (`pytest tests/unit/test_frames.py`) stays in this process, without workers; `-n N` says
otherwise either way.
"""

import os
from contextlib import contextmanager
from pathlib import Path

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


ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session", autouse=True)
def _processes_run_this_tree():
    """The processes tests start (`python -m flightstack.cli …`, in a directory of their own) import this tree,
    not whatever copy of the packages `pip install .` once left in site-packages."""
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), *([old] if old else [])])
    yield
    if old is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = old


@pytest.fixture(scope="session", autouse=True)
def _private_data_home(tmp_path_factory):
    """Parameters and logs that processes under test persist go to a directory of this run, never $HOME."""
    old = os.environ.get("XDG_DATA_HOME")
    os.environ["XDG_DATA_HOME"] = str(tmp_path_factory.mktemp("xdg-data"))
    yield
    if old is None:
        os.environ.pop("XDG_DATA_HOME", None)
    else:
        os.environ["XDG_DATA_HOME"] = old


RUN_CPUS = frozenset(os.sched_getaffinity(0))  # before a worker pins itself (pytest_configure)
MAX_WORKERS = 4  # a test's vehicle takes one of the instances 1 … 8 (tests/sim_instances.py)


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config):
    """`-n auto`: no workers for named files or tests or on one CPU, else one per CPU
    (PYTEST_XDIST_AUTO_NUM_WORKERS wins)."""
    if "PYTEST_XDIST_AUTO_NUM_WORKERS" in os.environ:
        return None  # xdist's own rule reads it
    named = all("::" in a or a.endswith(".py") for a in config.args)
    if config.args_source == pytest.Config.ArgsSource.ARGS and named:
        return 0
    workers = min(MAX_WORKERS, len(os.sched_getaffinity(0)))
    return workers if workers > 1 else 0  # one CPU: no worker to share it with


def pytest_configure(config):
    """An xdist worker (gw0, gw1, …) takes CPU k of its affinity; the processes its tests start inherit it."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    cpus = sorted(os.sched_getaffinity(0))
    if worker and len(cpus) > 1:
        os.sched_setaffinity(0, {cpus[int(worker.removeprefix("gw")) % len(cpus)]})


@pytest.fixture(scope="session")
def every_cpu():
    """every_cpu() → a context manager: what this worker starts inside it may run on every CPU of the run, not
    only the worker's (a browser draws its page in software; on one CPU next to the vehicle it falls behind)."""
    @contextmanager
    def widened():
        pinned = os.sched_getaffinity(0)
        os.sched_setaffinity(0, RUN_CPUS)
        try:
            yield
        finally:
            os.sched_setaffinity(0, pinned)

    return widened


LAYERS = ("unit", "closed_loop", "process", "compat", "browser")
# Under xdist, the order single tests are handed out in: the unit layer first still, then the longest — a compat
# test is a vehicle and a client flying for 5-10 s, a process test mostly 0-5 s — and the closed-loop layer's
# (most under a second) last, so that the two workers run out of work within a second of each other instead of
# one waiting out the other's last flight. (Groups go out before any single test, largest first, whatever this.)
XDIST_ORDER = ("unit", "compat", "process", "closed_loop", "browser")


def pytest_collection_modifyitems(config, items):
    """Mark every test with its layer (the folder it lives in) and run the layers fastest first.

    Under xdist (`--dist loadgroup`) tests go to whichever worker is free, one at a time, except for groups that
    stay on one worker: the browser layer (one browser, and two would starve everything else of CPU), and the
    tests of a module that share a module-scoped fixture (made once). xdist hands out the largest groups first,
    so the long browser tests start early instead of last, and the single tests in XDIST_ORDER."""
    here = Path(__file__).resolve().parent
    layers = XDIST_ORDER if os.environ.get("PYTEST_XDIST_WORKER") else LAYERS
    order = {}
    for item in items:
        layer = Path(item.fspath).resolve().relative_to(here).parts[0]
        assert layer in LAYERS, f"{item.nodeid}: a test lives in one of tests/{{{','.join(LAYERS)}}}/"
        item.add_marker(getattr(pytest.mark, layer))
        order[item.nodeid] = layers.index(layer)
        shared = sorted(name for name, defs in item._fixtureinfo.name2fixturedefs.items()
                        if defs and defs[-1].scope == "module")
        if layer == "browser":
            item.add_marker(pytest.mark.xdist_group("browser"))
        elif shared:
            item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}:{'+'.join(shared)}"))
    items.sort(key=lambda item: order[item.nodeid])  # stable: within a layer, collection order
