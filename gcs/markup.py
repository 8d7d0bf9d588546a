"""Text from outside — zenoh records, MAVLink STATUSTEXTs and parameter names, file names — put into the page's
markdown so that it shows as exactly that text.

viser renders GUI markdown with raw HTML passed through unsanitised (its client's Markdown.tsx), so a status text
`<iframe srcdoc="<script>…</script>">` would run script in the page that holds the commands. Each
character that markdown or HTML gives a meaning is neutralised: `& < > " '` become character references (which
markdown turns back into those characters, as text), every other ASCII punctuation character is
backslash-escaped (no emphasis, link, image, heading, list, table or autolink can start), control characters
(a newline would start a new block) become spaces, and whitespace at either end becomes character references.
"""

from __future__ import annotations

import string
import unicodedata

_ENTITIES = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}
_TABLE = {ord(c): _ENTITIES.get(c, "\\" + c) for c in string.punctuation}


def text(value) -> str:
    """`value` (any object, as str() spells it) as markdown that renders as that literal text, on one line."""
    s = "".join(" " if unicodedata.category(c) in ("Cc", "Zl", "Zp") else c for c in str(value))
    body = s.strip()
    if not body:
        return "".join(f"&#{ord(c)};" for c in s)
    # Whitespace at either end as character references: four leading spaces would start a code block, and
    # markdown drops a line's trailing ones.
    head, tail = s[:len(s) - len(s.lstrip())], s[len(s.rstrip()):]
    return ("".join(f"&#{ord(c)};" for c in head) + body.translate(_TABLE)
            + "".join(f"&#{ord(c)};" for c in tail))
