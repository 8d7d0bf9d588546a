"""Numeric backends: the same model and control code runs on Python floats or on numpy arrays.

The 1 kHz tick runs on plain floats (an RK4 step of the 12-state model costs ~10 µs in floats and
~90 µs with small numpy arrays), while Monte-Carlo batches run the *same* equations on arrays of N
vehicles at once. Code written against an `Ops` record works on both without being written twice.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Ops:
    """Elementwise functions a model or controller may call. `where` evaluates both branches."""

    name: str
    sin: Callable
    cos: Callable
    tan: Callable
    asin: Callable
    atan2: Callable
    sqrt: Callable
    exp: Callable
    sign: Callable  # sign(0) == 0
    copysign: Callable
    minimum: Callable
    maximum: Callable
    where: Callable
    isfinite: Callable


def _sign(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


def _where(cond, a, b):
    return a if cond else b


def _all_finite(x: float) -> bool:
    return math.isfinite(x)


SCALAR = Ops(
    name="scalar",
    sin=math.sin,
    cos=math.cos,
    tan=math.tan,
    asin=math.asin,
    atan2=math.atan2,
    sqrt=math.sqrt,
    exp=math.exp,
    sign=_sign,
    copysign=math.copysign,
    minimum=min,
    maximum=max,
    where=_where,
    isfinite=_all_finite,
)

ARRAY = Ops(
    name="array",
    sin=np.sin,
    cos=np.cos,
    tan=np.tan,
    asin=np.arcsin,
    atan2=np.arctan2,
    sqrt=np.sqrt,
    exp=np.exp,
    sign=np.sign,
    copysign=np.copysign,
    minimum=np.minimum,
    maximum=np.maximum,
    where=np.where,
    isfinite=np.isfinite,
)


def sig_pow(x, a: float):
    """Sign-preserving power sig(x)^a = sign(x)·|x|^a, for floats or arrays.

    A plain `x ** (5/3)` of a negative float is complex in Python and NaN in numpy; the NTSMC surface
    needs the odd-root meaning. abs() and `**` broadcast, so one body serves both backends.
    """
    m = abs(x) ** a
    if isinstance(m, np.ndarray):
        return np.copysign(m, x)
    return m if x >= 0.0 else -m
