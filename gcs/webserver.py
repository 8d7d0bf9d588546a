"""The page's web server: viser's, with gcs.access in front of every HTTP request and websocket handshake.

viser 1.1.1 starts websockets' server itself (viser/infra/_infra.py, `websockets.asyncio.server.serve(...,
process_request=viser_http_server)`, in its server thread) and has no option for an origin check or a
credential. Its client opens the websocket on the page's URL with the query cut off (client/src/App.tsx,
getDefaultServerFromUrl), so the token cannot ride there either: the page's answer sets it as a cookie instead,
which the browser sends with the handshake (gcs/access.py).

The hook: while `ViserServer(...)` starts its server, `websockets.asyncio.server.serve` is replaced (under a
lock, and put back at once) by a wrapper that puts `guard` in front of viser's own `process_request`. websockets
calls that function for every request before the websocket handshake (and viser serves its files from it), so
a refusal there is an HTTP 403 before any message is read. If viser ever starts its server another way, the
wrapper is never called: the server is stopped and the ground station refuses to start (fail closed), rather
than serve a page anyone can command.
"""

from __future__ import annotations

import sys
import threading
from collections import Counter
from contextlib import contextmanager

from gcs.access import PAGE_HEADERS, PageAccess, refusal_page

_HOOK = threading.Lock()
SAID_MAX = 50  # distinct refusals said on stderr; past that they are only counted


class AccessHookMissing(RuntimeError):
    pass


class Guard:
    """The access check as websockets' process_request, in front of viser's; counts and reports refusals."""

    def __init__(self, access: PageAccess, out=None):
        self.access = access
        self.out = out or sys.stderr
        self.refused: Counter = Counter()  # kind → count
        self._said: set = set()
        self.installed = False

    def wrap(self, inner):
        self.installed = True

        def process_request(connection, request):
            from websockets.datastructures import Headers
            from websockets.http11 import Response

            websocket = "websocket" in request.headers.get("Upgrade", "").lower()
            decision = self.access.decide(request.path, request.headers, websocket)
            if not decision.allowed:
                self._report(decision, websocket)
                if websocket:
                    return connection.respond(403, f"refused: {decision.reason}\n")
                body = refusal_page(decision.reason)
                return Response(403, "Forbidden", Headers({"Content-Type": "text/html; charset=utf-8",
                                                           "Content-Length": str(len(body)), **PAGE_HEADERS}), body)
            if websocket:
                return None  # on to the handshake, then viser's handler
            response = inner(connection, request) if inner is not None else None
            if response is not None:
                for name, value in PAGE_HEADERS.items():
                    response.headers[name] = value
                if decision.set_cookie:
                    response.headers["Set-Cookie"] = self.access.cookie()
            return response

        return process_request

    def _report(self, decision, websocket: bool) -> None:
        """Each distinct refusal said once (the first SAID_MAX of them), then counted: a probing page must not
        flood stderr."""
        self.refused[decision.kind] += 1
        what = "websocket" if websocket else "page request"
        key = (what, decision.reason)
        if key not in self._said and len(self._said) < SAID_MAX:
            self._said.add(key)
            print(f"gcs: refused a {what} ({decision.reason}); {self.refused[decision.kind]} refused for their "
                  f"{decision.kind} so far", file=self.out, flush=True)


@contextmanager
def _guarded_serve(guard: Guard):
    import websockets.asyncio.server as ws_server

    real = ws_server.serve

    def serve(*args, process_request=None, **kwargs):
        return real(*args, process_request=guard.wrap(process_request), **kwargs)

    with _HOOK:
        ws_server.serve = serve
        try:
            yield
        finally:
            ws_server.serve = real


def start_page(access: PageAccess, label: str, out=None):
    """A running viser server at the access rule's host and port, every request checked by it → (server, guard)."""
    import viser

    guard = Guard(access, out)
    with _guarded_serve(guard):
        server = viser.ViserServer(host=access.host, port=access.port, label=label, verbose=False)
    if not guard.installed:
        server.stop()
        raise AccessHookMissing("viser did not start its server through websockets.asyncio.server.serve, so the "
                                "page's origin and token check is not in place: not serving it")
    return server, guard
