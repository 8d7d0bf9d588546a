"""The page's attitude indicator and tapes (gcs/instruments.py): the pilot's angles from a record's FLU attitude in
the NWU world, and the SVG that draws them — banked right, nose up, heading east — and nothing but numbers in it."""

import math
import re

import pytest

from gcs.instruments import PX_PER_DEG, hud_svg, pilot_angles


def test_pilot_angles_from_flu_in_nwu():
    # FLU roll +: right wing down; FLU pitch +: nose down; NWU yaw +: towards west (counter-clockwise from north).
    roll, pitch, heading = pilot_angles([math.radians(20), math.radians(-10), math.radians(-90)])
    assert roll == pytest.approx(20) and pitch == pytest.approx(10) and heading == pytest.approx(90)  # east
    assert pilot_angles([0.0, 0.0, math.radians(90)])[2] == pytest.approx(270)  # west
    assert pilot_angles("junk") == (None, None, None)
    assert pilot_angles([math.nan, 0.0, math.inf]) == (None, -0.0, None)


def test_a_right_bank_tilts_the_horizon_left_and_nose_up_lowers_it():
    svg = hud_svg({"att": [math.radians(20), math.radians(-10), math.radians(-90)], "pos": [1.0, -2.0, 3.5],
                   "speed": 4.2})
    m = re.search(r'id="fs-horizon" transform="rotate\(([-\d.]+)\) translate\(0 ([-\d.]+)\)"', svg)
    assert m is not None, svg
    # SVG angles turn clockwise on screen: a right bank shows the horizon turned counter-clockwise.
    assert float(m[1]) == pytest.approx(-20.0) and float(m[2]) == pytest.approx(10 * PX_PER_DEG)  # below centre
    assert 'data-heading="90.0"' in svg and "HDG 090" in svg
    assert re.search(r'id="fs-alt-tape"[^>]*data-value="3.50"', svg)
    assert re.search(r'id="fs-speed-tape"[^>]*data-value="4.20"', svg)


def test_only_numbers_reach_the_svg():
    svg = hud_svg({"att": ["<script>", 0, 0], "pos": ["x", "y", "<b>"], "speed": "<img onerror=1>"})
    assert "<script" not in svg and "<b>" not in svg and "onerror" not in svg
    assert 'data-roll="?"' in svg
