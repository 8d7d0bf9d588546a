"""zenoh sessions of the vehicles and their viewers: how a peer meshes on loopback with no router, or joins
one across machines, with credentials where the router asks for them (docs/telemetry.md, "Sessions" and
"zenoh: authenticated deployment"). Kept apart from the schema (flightproto.telemetry), so that a reader of
records needs no zenoh.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
# A zenoh config file (JSON5) every session starts from: credentials (transport/auth/usrpwd), TLS, anything
# else of zenoh's; the command line's mode, endpoints and scouting are set over it. docker/compose.yaml
# points each service at its own secret with it.
CONFIG_ENV = "FLIGHTSTACK_ZENOH_CONFIG"
# A client gives up opening after this long: a router that refuses the credentials closes each attempt
# without a word, and a client waiting forever would hang its process at start. The router's port is
# already known to take connections (flightproto.process.check_zenoh), so an attempt takes milliseconds.
CLIENT_OPEN_TIMEOUT_S = 2.0


def session_settings(connect=(), listen=(), mode: str = "peer", default: bool = True) -> list[tuple[str, str]]:
    """zenoh settings (key, JSON5 value) for a vehicle's or a viewer's session.

    Peer mode, multicast scouting off, so nothing but loopback is needed and no router. Every peer listens
    on DEFAULT_ENDPOINT — the first one gets it, the others keep trying in the background and take it over
    when its holder exits — and on a port of its own, which gossip tells the others so that all peers mesh
    (a zenoh 1.x peer does not forward between two others). Every peer also connects to DEFAULT_ENDPOINT.
    So any client that connects to DEFAULT_ENDPOINT gets every vehicle. `connect`/`listen` add endpoints (a
    router across machines); in client mode only the `connect` endpoints are used. `default=False` leaves
    DEFAULT_ENDPOINT out (a session of its own, for tests).
    """
    if mode not in ("peer", "client"):
        raise ValueError(f"zenoh mode must be peer or client, got {mode!r}")
    retry = "{period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2}"
    if mode == "client":
        if not connect:
            raise ValueError("a zenoh client needs an endpoint to connect to (--zenoh-connect)")
        listens, connects = [], list(connect)
    else:
        listens = [*([DEFAULT_ENDPOINT] if default else []), "tcp/127.0.0.1:0", *listen]
        connects = [*([DEFAULT_ENDPOINT] if default else []), *connect]
    # a peer waits for its endpoints in the background; a client cannot work without its router: it fails
    timeout_ms, give_up = ("-1", "false") if mode == "peer" else (str(int(CLIENT_OPEN_TIMEOUT_S * 1000)), "true")
    out = [("mode", json.dumps(mode)), ("scouting/multicast/enabled", "false"), ("scouting/delay", "0"),
           ("connect/endpoints", json.dumps(connects)), ("connect/timeout_ms", timeout_ms),
           ("connect/exit_on_failure", give_up), ("connect/retry", retry)]
    if listens:
        out += [("listen/endpoints", json.dumps(listens)), ("listen/timeout_ms", "-1"),
                ("listen/exit_on_failure", "false"), ("listen/retry", retry)]
    return out


class SessionError(Exception):
    """A session that cannot open, said in words a user can act on."""


def base_config(config_file: str | os.PathLike | None = None):
    """The zenoh config a session starts from: `config_file`, else the file $FLIGHTSTACK_ZENOH_CONFIG names,
    else zenoh's defaults. Read as JSON5 text whatever the file's name (a compose secret has no extension)."""
    path = config_file or os.environ.get(CONFIG_ENV)
    if not path:
        return zenoh.Config()
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise SessionError(f"cannot read the zenoh config file {path} ({e.strerror or e})") from None
    try:
        return zenoh.Config.from_json5(text)
    except Exception as e:  # zenoh's ZError: a JSON5 syntax error or a key zenoh does not know
        raise SessionError(f"the zenoh config file {path} is not a zenoh config: {e}") from None


def open_session(connect=(), listen=(), mode: str = "peer", default: bool = True,
                 config_file: str | os.PathLike | None = None):
    """A zenoh session with `session_settings` over `base_config(config_file)`. SessionError if the config
    file is bad, or if a client's router does not take it (wrong or missing credentials, most likely)."""
    path = config_file or os.environ.get(CONFIG_ENV)
    config = base_config(path)
    for k, v in session_settings(connect, listen, mode, default):
        config.insert_json5(k, v)
    try:
        return zenoh.open(config)
    except Exception as e:  # zenoh's ZError
        if mode != "client":
            raise
        given = f"check the credentials in {path}" if path else f"give them in a file named by ${CONFIG_ENV}"
        raise SessionError(
            f"the zenoh router at {', '.join(connect)} did not take this session within {CLIENT_OPEN_TIMEOUT_S:g} s "
            f"(a router that requires a user and password refuses wrong or missing ones in silence: {given}; "
            f"zenoh: {e})") from None


def close_session(session, timeout_s: float = 0.5) -> bool:
    """Close a session, waiting at most `timeout_s`. False if it did not close: a peer still trying to
    listen on DEFAULT_ENDPOINT hangs in close for 10 s (zenoh 1.10); such a process should end with
    os._exit once its own files are closed."""
    done = threading.Event()

    def close():
        try:
            session.close()
        except Exception:  # a timed-out close raises; the process is leaving anyway
            pass
        done.set()

    threading.Thread(target=close, daemon=True).start()
    return done.wait(timeout_s)
