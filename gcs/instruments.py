"""The HUD's instruments: an attitude indicator (roll/pitch horizon, heading) and altitude and speed tapes with
the current value boxed, as one inline SVG drawn here from the state record.

The SVG goes into the HUD's markdown as raw HTML, so nothing from outside reaches it as text: every value is
read as a finite float (anything else is drawn as 0 and written "?") and every number in it is formatted here.

Frames: the record's attitude is roll, pitch, yaw of the FLU body in NWU (flightproto.telemetry). A positive FLU
roll is right wing down, as a pilot's; a positive FLU pitch is nose *down* (rotation about the left axis), so the
pilot's pitch is its negative; yaw turns from north toward west, so the compass heading is −yaw.
"""

from __future__ import annotations

import math

PX_PER_DEG = 2.0  # the horizon's pitch scale
ALT_PX_PER_M = 12.0
SPEED_PX_PER_MPS = 12.0


def finite(value) -> float | None:
    """A record's number as a float, None for anything else (a string, null, NaN, a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _shown(value: float | None, spec: str) -> str:
    if value is None:
        return "?"
    s = format(value, spec)
    return format(0.0, spec) if float(s) == 0.0 else s  # no "-0.00"


def pilot_angles(att) -> tuple[float | None, float | None, float | None]:
    """(roll, pitch nose-up, compass heading 0…360) in degrees from a record's [roll, pitch, yaw] (FLU in NWU)."""
    att = att if isinstance(att, (list, tuple)) and len(att) == 3 else (None, None, None)
    roll, pitch, yaw = (finite(c) for c in att)
    return (None if roll is None else math.degrees(roll),
            None if pitch is None else -math.degrees(pitch),
            None if yaw is None else math.degrees(-yaw) % 360.0)


def _tape(x: float, label: str, unit: str, value: float | None, px_per_unit: float, step: float, ident: str,
          lowest: float = -math.inf) -> str:
    """A vertical tape 40 px wide, 120 tall, centred on `value`, ticks every `step`, the value boxed."""
    v = 0.0 if value is None else value
    parts = [f'<g id="{ident}" transform="translate({x:.0f} 0)" data-value="{_shown(value, ".2f")}">',
             '<rect x="0" y="10" width="40" height="120" fill="#222" stroke="#888"/>',
             f'<text x="20" y="8" fill="#ddd" font-size="9" text-anchor="middle">{label} {unit}</text>']
    first = math.floor((v - 60.0 / px_per_unit) / step) + 1
    k = first
    while (tick := k * step) < v + 60.0 / px_per_unit:
        if tick < lowest:  # a speed is never negative
            k += 1
            continue
        y = 70.0 - (tick - v) * px_per_unit
        parts.append(f'<line x1="0" x2="8" y1="{y:.1f}" y2="{y:.1f}" stroke="#ddd"/>')
        parts.append(f'<text x="11" y="{y + 3:.1f}" fill="#ddd" font-size="8">{tick:g}</text>')
        k += 1
    parts.append('<rect x="2" y="62" width="36" height="16" fill="#000" stroke="#ff0"/>')
    parts.append(f'<text x="20" y="74" fill="#ff0" font-size="10" text-anchor="middle">'
                 f'{_shown(value, ".1f")}</text></g>')
    return "".join(parts)


def hud_svg(state: dict) -> str:
    """The instruments for one state record, as SVG markup on one line (no blank line: markdown would end the
    HTML block there)."""
    roll, pitch, heading = pilot_angles(state.get("att"))
    pos = state.get("pos")
    up = finite(pos[2]) if isinstance(pos, (list, tuple)) and len(pos) == 3 else None
    speed = finite(state.get("speed"))
    r, p = (roll or 0.0), (pitch or 0.0)
    shift = max(-50.0, min(50.0, p * PX_PER_DEG))
    pitch_lines = "".join(
        f'<line x1="-{w}" x2="{w}" y1="{-d * PX_PER_DEG:.1f}" y2="{-d * PX_PER_DEG:.1f}" stroke="#fff"/>'
        for d, w in ((-20, 14), (-10, 20), (10, 20), (20, 14)))
    horizon = (f'<g id="fs-horizon" transform="rotate({-r:.2f}) translate(0 {shift:.2f})">'
               f'<rect x="-200" y="-200" width="400" height="200" fill="#3c78c8"/>'
               f'<rect x="-200" y="0" width="400" height="200" fill="#8a5a2b"/>'
               f'<line x1="-200" x2="200" y1="0" y2="0" stroke="#fff" stroke-width="1.5"/>{pitch_lines}</g>')
    return (f'<svg id="fs-attitude" xmlns="http://www.w3.org/2000/svg" width="260" height="150" '
            f'viewBox="0 0 260 150" data-roll="{_shown(roll, ".1f")}" data-pitch="{_shown(pitch, ".1f")}" '
            f'data-heading="{_shown(heading, ".1f")}">'
            + _tape(4, "speed", "m/s", speed, SPEED_PX_PER_MPS, 1.0, "fs-speed-tape", lowest=0.0)
            + '<clipPath id="fs-ai-clip"><circle cx="0" cy="0" r="55"/></clipPath>'
            + f'<g transform="translate(130 70)"><g clip-path="url(#fs-ai-clip)">{horizon}</g>'
            + '<circle cx="0" cy="0" r="55" fill="none" stroke="#888"/>'
            + '<path d="M -30 0 L -10 0 L 0 6 L 10 0 L 30 0" fill="none" stroke="#ff0" stroke-width="2.5"/></g>'
            + '<text x="130" y="145" fill="#ccc" font-size="10" text-anchor="middle">HDG '
            + f'{_shown(None if heading is None else round(heading) % 360, "03.0f")}° · roll {_shown(roll, ".1f")}° '
            + f'· pitch {_shown(pitch, ".1f")}°</text>'
            + _tape(216, "U", "m", up, ALT_PX_PER_M, 1.0, "fs-alt-tape")
            + "</svg>")
