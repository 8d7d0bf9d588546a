"""What every flightstack process does the same way: stop on SIGTERM/SIGINT/SIGHUP within a bounded time, die
with a parent that asks for it, take a CPU, read --home, take zenoh options, report a usage error
(docs/architecture.md, "Processes").

It lives here, beside the other facts every end shares, so the simulator's main (sitl/main.py), the
flight core's (flightcore/main.py) and the ground station's (gcs/main.py) can each use it without
importing one another. Stdlib and flightmath only.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
import time

EXIT_DEADLINE_S = 1.2  # from the first stop signal (or the start of a clean-up): gone by then, whatever blocks
HARD_DEADLINE_S = 1.6  # ... and should even os._exit never run (a thread stuck holding the GIL), SIGALRM ends it
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)  # SIGHUP: the terminal closed


class Stop(BaseException):
    """Raised by SIGTERM/SIGINT handlers so blocking waits end at once. A BaseException, like
    KeyboardInterrupt: no `except Exception` on the way (a decoder counting bad frames) may swallow it."""


_stop = {"requested": None}  # the first stop signal's name, once one has come


def install_stop_handlers(on_stop=None, exit_within_s: float | None = None, prog: str = "flightstack") -> None:
    """SIGTERM, SIGINT and SIGHUP ask the process to stop.

    The first one calls `on_stop(signal name)` — the process's loop then ends at its next boundary, so that no
    stop lands in the middle of a write — or, without `on_stop`, raises Stop where the main thread is, so that a
    blocking wait ends at once. Later ones are ignored: they must not cut the clean-up short. `exit_within_s`: from
    the first signal on, the process is gone within that time whatever its clean-up does (arm_exit_deadline,
    exit code 0)."""
    _stop["requested"] = None

    def handler(signum, frame):
        name = signal.Signals(signum).name
        if _stop["requested"] is not None:
            return
        _stop["requested"] = name
        if exit_within_s is not None:
            arm_exit_deadline(prog, 0, exit_within_s)
        if on_stop is None:
            raise Stop(name)
        on_stop(name)

    for sig in STOP_SIGNALS:
        signal.signal(sig, handler)


def stop_requested() -> str | None:
    """The name of the stop signal that came, or None."""
    return _stop["requested"]


_deadline = {"armed": False}


def arm_exit_deadline(prog: str, code: int, seconds: float = EXIT_DEADLINE_S) -> None:
    """Bound the rest of the process's life: `seconds` from now it leaves with `code` (os._exit, after a line saying
    so), whatever its clean-up is still waiting for — a zenoh session that will not close, a thread that will not
    end (threading's shutdown would wait for it forever). Should even that never run, SIGALRM (its default action:
    the kernel ends the process, exit status −14) comes HARD_DEADLINE_S − EXIT_DEADLINE_S later. The first arming
    stands; later ones change nothing."""
    if _deadline["armed"]:
        return
    _deadline["armed"] = True

    def leave():
        try:
            print(f"{prog}: the clean-up did not end within {seconds:g} s; leaving now (exit code {code})",
                  file=sys.stderr, flush=True)
        finally:
            leave_now(code)

    try:  # first, being a mere system call: the timer's thread could deadlock on a lock a signal interrupted
        signal.signal(signal.SIGALRM, signal.SIG_DFL)  # (signal functions work only on the main thread)
        signal.setitimer(signal.ITIMER_REAL, seconds + HARD_DEADLINE_S - EXIT_DEADLINE_S)
    except ValueError:
        pass
    timer = threading.Timer(seconds, leave)
    timer.daemon = True
    timer.start()


def die_with_parent(parent_pid: int) -> None:
    """Ask the kernel for SIGTERM when the parent dies (Linux PR_SET_PDEATHSIG); for a child between fork and exec
    (subprocess's preexec_fn). A parent already gone before the request (the race it cannot see) is a SIGTERM now."""
    import ctypes

    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGTERM)


def choice_error(what: str, value, choices) -> str | None:
    """Why `value` is not one of `choices` (None if it is), naming the valid ones."""
    return None if value in choices else f"unknown {what} {value!r}; choose one of {', '.join(choices)}"


def first_error(*errors: str | None) -> str | None:
    """The first of the (cheap, already computed) checks that failed, or None."""
    return next((e for e in errors if e), None)


def cpu_error(cpu: int | None) -> str | None:
    """Why --cpu cannot be used here (None if it can, or is not given)."""
    if cpu is not None and cpu not in os.sched_getaffinity(0):
        return f"--cpu {cpu} is not available here; CPUs: {sorted(os.sched_getaffinity(0))}"
    return None


def pin_cpu(cpu: int | None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def fail(prog: str, text: str) -> int:
    """A usage error, as argparse words it: `flightstack PROG: error: TEXT` on stderr, exit code 2."""
    print(f"flightstack {prog}: error: {text}", file=sys.stderr)
    return 2


def leave_now(code: int) -> int:
    """Exit at once with `code`, output flushed: for a process whose zenoh session will not close quickly
    (see flightproto.zenoh_session.close_session) once everything else is closed."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a pipe whose reader is gone: leave all the same
            pass
    os._exit(code)


def parse_home(text: str | None):
    """--home LAT,LON,ALT → (Home, None), or (None, the reason); no --home: PX4's default home."""
    from flightmath.geo import DEFAULT_HOME, Home

    if text is None:
        return DEFAULT_HOME, None
    try:
        return Home.parse(text), None
    except ValueError as e:
        return None, str(e)


def add_zenoh_options(p) -> None:
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="also connect to this zenoh endpoint, e.g. a router: tcp/HOST:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="also listen on this zenoh endpoint (repeatable)")
    p.add_argument("--zenoh-mode", default="peer", choices=("peer", "client"),
                   help="peer (default: meshes on loopback, no router needed) or client of --zenoh-connect")
    p.add_argument("--zenoh-config", metavar="FILE", default=None,
                   help="a zenoh config (JSON5) every session starts from, e.g. a login for an authenticated router "
                        "(docs/telemetry.md; default $FLIGHTSTACK_ZENOH_CONFIG)")


def check_zenoh(args) -> str | None:
    for e in (*args.zenoh_connect, *args.zenoh_listen):
        proto, _, rest = e.partition("/")
        if proto not in ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream") or not rest:
            return f"zenoh endpoint {e!r} is not of the form tcp/HOST:PORT"
    config = getattr(args, "zenoh_config", None)
    if config is not None and not os.path.isfile(config):
        return f"--zenoh-config {config}: no such file"
    if args.zenoh_mode == "client" and not args.zenoh_connect:
        return "--zenoh-mode client needs --zenoh-connect ENDPOINT"
    for e in args.zenoh_connect:  # zenoh itself would retry in silence: say so now instead
        problem = unreachable(e)
        if problem:
            return f"cannot reach the zenoh endpoint {e} ({problem}); is the router running?"
    return None


def unreachable(endpoint: str, timeout_s: float = 3.0, attempts: int = 10) -> str | None:
    """Why a tcp/HOST:PORT endpoint takes no connection (None if it does, or for other protocols). A
    router starting at the same moment (docker compose) gets a few seconds."""
    proto, _, rest = endpoint.partition("/")
    if proto != "tcp":
        return None
    host, _, port = rest.rpartition(":")
    if not port.isdigit():
        return "no port"
    host = host.strip("[]")
    why = None
    for _ in range(attempts):
        try:
            socket.create_connection((host, int(port)), timeout=timeout_s).close()
            return None
        except OSError as e:
            why = e.strerror or str(e)
            time.sleep(0.3)
    return why
