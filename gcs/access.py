"""Who may use the page (docs/security.md, "The page"): only a browser that loaded it from this ground station's
own address, and only with this run's token.

Every HTTP request and every websocket handshake is decided here, before viser sees it (gcs/webserver.py puts
this in front of viser's server):

- **Host** must name this server: the bound host and port, or a loopback alias of it (127.0.0.1, localhost,
  [::1]) when bound to loopback. A page on another name that resolves here (DNS rebinding) is refused.
- **Origin** (websocket only; browsers always send it) must be the page's own, `http://` + that Host: a page of
  another origin — another port of this machine included — cannot open the websocket the commands go over.
- **The token**, `secrets.token_urlsafe`, new every run unless `FLIGHTSTACK_GCS_TOKEN` gives one (so that `up`
  can hand its child the token without a command line, which `ps` shows every user). It comes in the page's URL,
  `http://127.0.0.1:8080/?token=…`, as Jupyter's does; the page's answer sets it as a cookie (HttpOnly,
  SameSite=Strict, named after the port) because viser's client opens its websocket on the page's URL without
  the query, and the browser sends the cookie with that handshake. A non-browser client may put `?token=` on the
  websocket URL instead.

Pure: no sockets, no viser — the decision is a function of the request's path and headers.
"""

from __future__ import annotations

import html
import ipaddress
import os
import re
import secrets
import socket
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from urllib.parse import parse_qs, urlsplit

TOKEN_ENV = "FLIGHTSTACK_GCS_TOKEN"
TOKEN_RE = re.compile(r"[A-Za-z0-9_-]{16,}")  # token_urlsafe's alphabet; at least 96 bits
LOOPBACK_NAMES = frozenset({"127.0.0.1", "localhost", "[::1]"})  # as a Host header spells them
WILDCARDS = frozenset({"", "0.0.0.0", "::"})
# Headers on every page this server sends: it may not be framed by another page (a framed page would carry the
# cookie and could be clicked through a decoy), and its URL (the token) is never sent on as a Referer.
PAGE_HEADERS = {"X-Frame-Options": "DENY", "Content-Security-Policy": "frame-ancestors 'none'",
                "Referrer-Policy": "no-referrer", "Cache-Control": "no-store"}


class TokenError(ValueError):
    pass


def new_token() -> str:
    return secrets.token_urlsafe(32)


def token_from_env(env=os.environ) -> str | None:
    """The token `FLIGHTSTACK_GCS_TOKEN` gives (None if unset or empty); TokenError if it is too weak."""
    token = env.get(TOKEN_ENV) or None
    if token is not None and not TOKEN_RE.fullmatch(token):
        raise TokenError(f"{TOKEN_ENV} must be at least 16 characters of A-Z a-z 0-9 _ - (as secrets.token_urlsafe "
                         f"gives), got {len(token)} characters")
    return token


def page_token(env=os.environ) -> str:
    """This run's token: the environment's, or a new random one."""
    return token_from_env(env) or new_token()


def is_wildcard(host: str) -> bool:
    return host.strip().lower() in WILDCARDS


def is_loopback(host: str) -> bool:
    h = host.strip().lower().strip("[]")
    if h == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def _as_host_header(host: str) -> str:
    h = host.strip().lower()
    return f"[{h}]" if ":" in h and not h.startswith("[") else h


def split_host(value: str) -> tuple[str, int] | None:
    """A Host header → (name, port), the name lower-case with IPv6 in brackets, port 80 when none is given;
    None if it is not of that form."""
    v = value.strip().lower()
    if v.startswith("["):
        end = v.find("]")
        name, rest = v[:end + 1], v[end + 1:]
        if end < 0:
            return None
    else:
        name, sep, port = v.rpartition(":")
        name, rest = (name, ":" + port) if sep else (v, "")
    if rest == "":
        return (name, 80) if name else None
    if not (rest.startswith(":") and rest[1:].isdigit()) or not name:
        return None
    return name, int(rest[1:])


def _is_ip_literal(name: str) -> bool:
    try:
        ipaddress.ip_address(name.strip("[]"))
        return True
    except ValueError:
        return False


def _headers(headers, name: str) -> list[str]:
    """Every value of one header, whatever the mapping (websockets' Headers, or a dict in a test)."""
    if hasattr(headers, "get_all"):
        return list(headers.get_all(name))
    return [v for k, v in headers.items() if k.lower() == name.lower()]


@dataclass(frozen=True)
class Decision:
    allowed: bool
    kind: str = ""  # what failed: "host", "origin" or "token" ("" when allowed)
    reason: str = ""  # said to whoever was refused, and on the ground station's stderr
    set_cookie: bool = False  # the token came in the URL: give the browser its cookie


class PageAccess:
    """The page's access rule for one bound address and one run's token."""

    def __init__(self, host: str, port: int, token: str):
        if not TOKEN_RE.fullmatch(token):
            raise TokenError("the page's token must be at least 16 characters of A-Z a-z 0-9 _ -")
        self.host, self.port, self.token = host, port, token
        names = {_as_host_header(host)}
        if is_loopback(host) or is_wildcard(host):
            names |= LOOPBACK_NAMES
        if not is_loopback(host):  # reachable from elsewhere: the machine's own names too
            names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
        self.names = frozenset(names - {""})
        self.any_ip = is_wildcard(host)  # bound to every address: any address of this machine, never a name
        self.cookie_name = f"flightstack-gcs-{port}"

    @property
    def url(self) -> str:
        """The page's link, token included (a wildcard bind is shown at loopback, where it answers too)."""
        shown = "127.0.0.1" if is_wildcard(self.host) else _as_host_header(self.host)
        return f"http://{shown}:{self.port}/?token={self.token}"

    @property
    def exposed(self) -> bool:
        return not is_loopback(self.host)

    def host_ok(self, value: str) -> bool:
        parsed = split_host(value)
        if parsed is None or parsed[1] != self.port:
            return False
        name = parsed[0]
        return name in self.names or (self.any_ip and _is_ip_literal(name))

    def cookie(self) -> str:
        return f"{self.cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict"

    def _token_matches(self, given: str | None) -> bool:
        return given is not None and secrets.compare_digest(given.encode(), self.token.encode())

    def _cookie_token(self, headers) -> str | None:
        jar = SimpleCookie()
        for value in _headers(headers, "Cookie"):
            try:
                jar.load(value)
            except CookieError:
                continue
        morsel = jar.get(self.cookie_name)
        return morsel.value if morsel is not None else None

    def decide(self, path: str, headers, websocket: bool) -> Decision:
        hosts = _headers(headers, "Host")
        if len(hosts) != 1 or not self.host_ok(hosts[0]):
            asked = hosts[0] if len(hosts) == 1 else f"{len(hosts)} Host headers"
            return Decision(False, "host", f"this ground station answers only at {self._where()}; a request for "
                                           f"{asked!r} is refused (another name for this machine: DNS rebinding?)")
        host = hosts[0].strip().lower()
        if websocket:
            origins = _headers(headers, "Origin")
            own = f"http://{host}"
            if len(origins) != 1 or origins[0].strip().lower() != own:
                said = origins[0] if len(origins) == 1 else ("no Origin" if not origins else "several Origins")
                return Decision(False, "origin", f"a websocket from {said!r} is refused: only the page's own "
                                                 f"origin {own} may connect")
        query = parse_qs(urlsplit(path).query).get("token")
        given = query[0] if query else None
        if given is not None and not self._token_matches(given):
            return Decision(False, "token", "this link's token is not this run's (the ground station restarted?): "
                                            "open the link it printed last")
        if given is None and not self._token_matches(self._cookie_token(headers)):
            return Decision(False, "token", "no token: open the link the ground station printed "
                                            f"(http://{host}/?token=…); `flightstack gcs` and `flightstack up` "
                                            "print it when they start")
        return Decision(True, set_cookie=given is not None and not websocket)

    def _where(self) -> str:
        names = sorted(self.names) + (["any address of this machine"] if self.any_ip else [])
        return " or ".join(f"{n}:{self.port}" if not n.startswith("any") else n for n in names)


def refusal_page(reason: str) -> bytes:
    """What a browser shows instead of the page when refused: why, escaped."""
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>flightstack ground station: not allowed</title>"
        "</head><body style='font-family: sans-serif; max-width: 40em; margin: 3em auto'>"
        "<h1>flightstack ground station</h1><p id='refused'>Not allowed: "
        f"{html.escape(reason)}</p></body></html>"
    ).encode()
