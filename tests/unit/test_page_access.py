"""The ground station page's access rule (gcs/access.py) and the escaping of outside text (gcs/markup.py), as pure
logic: which Host, Origin and token a request may carry, and that any string shown through markdown renders back as
exactly itself. The same rules against the real page in chromium: tests/browser/test_gcs_access.py."""

import html
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from markdown_it import MarkdownIt

from gcs import markup
from gcs.access import PageAccess, TokenError, split_host

TOKEN = "abcdefghijklmnopqrstuvwxyz012345"


def headers(host="127.0.0.1:8080", origin=None, cookie=None) -> dict:
    h = {"Host": host}
    if origin is not None:
        h["Origin"] = origin
    if cookie is not None:
        h["Cookie"] = cookie
    return h


def test_the_page_needs_its_token_once_then_its_cookie():
    a = PageAccess("127.0.0.1", 8080, TOKEN)
    assert a.url == f"http://127.0.0.1:8080/?token={TOKEN}"
    first = a.decide(f"/?token={TOKEN}", headers(), websocket=False)
    assert first.allowed and first.set_cookie
    cookie = a.cookie().split(";")[0]
    assert a.decide("/", headers(cookie=cookie), websocket=False).allowed
    assert a.decide("/", headers(), websocket=False).kind == "token"
    assert a.decide("/?token=" + "x" * 32, headers(cookie=cookie), websocket=False).kind == "token"  # a stale link


@pytest.mark.parametrize("origin, kind", [
    ("http://127.0.0.1:8080", ""),
    ("http://evil.example", "origin"),
    ("http://127.0.0.1:8081", "origin"),  # a page on another port of this machine
    ("https://127.0.0.1:8080", "origin"),
    (None, "origin"),
])
def test_the_websocket_takes_only_the_pages_own_origin(origin, kind):
    a = PageAccess("127.0.0.1", 8080, TOKEN)
    cookie = a.cookie().split(";")[0]
    d = a.decide("/", headers(origin=origin, cookie=cookie), websocket=True)
    assert d.kind == kind and d.allowed == (kind == "")


@pytest.mark.parametrize("bound, host, ok", [
    ("127.0.0.1", "127.0.0.1:8080", True),
    ("127.0.0.1", "localhost:8080", True),
    ("127.0.0.1", "[::1]:8080", True),
    ("127.0.0.1", "evil.example:8080", False),  # DNS rebinding: a foreign name that resolves to us
    ("127.0.0.1", "127.0.0.1:8081", False),
    ("127.0.0.1", "127.0.0.1", False),  # no port: not this page's address
    ("0.0.0.0", "192.168.1.7:8080", True),  # bound to every address: any IP literal of it
    ("0.0.0.0", "evil.example:8080", False),  # … but never another name
])
def test_the_host_must_be_the_bound_address(bound, host, ok):
    a = PageAccess(bound, 8080, TOKEN)
    assert a.host_ok(host) is ok
    d = a.decide(f"/?token={TOKEN}", headers(host=host, origin=f"http://{host}"), websocket=True)
    assert d.allowed is ok and (ok or d.kind == "host")


def test_beyond_loopback_is_exposed_and_a_short_token_is_refused():
    assert PageAccess("0.0.0.0", 8080, TOKEN).exposed and not PageAccess("127.0.0.1", 8080, TOKEN).exposed
    with pytest.raises(TokenError):
        PageAccess("127.0.0.1", 8080, "short")


def test_split_host():
    assert split_host("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert split_host("[::1]:8080") == ("[::1]", 8080)
    assert split_host("LocalHost:80")[1] == 80
    assert split_host("no-port") is None or split_host("no-port")[1] != 8080


MD = MarkdownIt("commonmark").enable("table")  # raw HTML passes through, as in viser's client


def rendered_text(markdown: str) -> str | None:
    """The text a browser shows for `markdown` rendered as HTML, or None if any tag but the paragraph came out."""
    out = MD.render(markdown).strip()
    if not out:
        return ""
    m = re.fullmatch(r"<p>(.*)</p>", out, re.S)
    if m is None or "<" in m.group(1):  # another block, or an element inside the paragraph
        return None
    return html.unescape(m.group(1))


@settings(max_examples=400, deadline=None)
@given(st.text(alphabet=st.characters(codec="utf-8"), max_size=60)
       | st.text(alphabet="<>&\"'`*_[]()!#|\\-+=~:/ \t\nabc0", max_size=40))
def test_outside_text_renders_as_exactly_itself(s):
    shown = rendered_text(markup.text(s))
    expected = "".join(" " if c in "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029" or ord(c) < 32 or 0x7f <= ord(c) < 0xa0
                       else c for c in s)
    assert shown == expected.replace("\x00", "\ufffd"), (s, markup.text(s), MD.render(markup.text(s)))


@pytest.mark.parametrize("attack", ['<img src=x onerror="window.__pwned=1">',
                                    '<iframe srcdoc="<script>parent.__pwned=1</script>">',
                                    "[click](javascript:alert(1))", "# heading", "    code block", "| a | b |"])
def test_markup_in_a_status_text_is_text(attack):
    assert rendered_text(markup.text(attack)) == attack
