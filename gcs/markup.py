"""Text from outside — zenoh records, MAVLink STATUSTEXTs and parameter names, file names — put into the page's
markdown so that it shows as exactly that text.

viser renders GUI markdown with raw HTML passed through unsanitised (its client's Markdown.tsx: "script tags
included"), so a status text `<img src=x onerror=…>` would run in the page that holds the commands. Each
character that markdown or HTML gives a meaning is neutralised: `& < > " '` become character references (which
markdown turns back into those characters, as text), every other ASCII punctuation character is
backslash-escaped (no emphasis, link, image, heading, list, table or autolink can start), and control characters
(a newline would start a new block) become spaces.
"""

from __future__ import annotations

import string
import unicodedata

_ENTITIES = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}
_TABLE = {ord(c): _ENTITIES.get(c, "\\" + c) for c in string.punctuation}


def text(value) -> str:
    """`value` (any object, as str() spells it) as markdown that renders as that literal text, on one line."""
    s = "".join(" " if unicodedata.category(c) in ("Cc", "Zl", "Zp") else c for c in str(value))
    return s.translate(_TABLE)
