"""Input checks shared by the modules that validate user values: a finite number in a range, an
integer in a range. Each raises ValueError naming the value and the allowed range (a wrong type
too: a string or a tuple where a number belongs is a bad value, not a TypeError)."""
from __future__ import annotations

import math

import numpy as np

MAX_DURATION_S = 3600.0  # one scenario / one simulate() call: an hour of flight, 1.8 M computer frames


def fmt_range(lo, hi, lo_open: bool = False, hi_open: bool = False) -> str:
    return f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"


def number(name: str, x, lo=-math.inf, hi=math.inf, lo_open: bool = False, hi_open: bool = False) -> float:
    """A finite float in the range, else ValueError naming ``name`` and the allowed range."""
    rng = fmt_range(lo, hi, lo_open, hi_open)
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number in {rng}, got {x!r}")
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number in {rng}, got {x!r}")
    if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
        raise ValueError(f"{name} = {x!r} is outside the allowed range {rng}")
    return x + 0.0  # -0.0 -> 0.0


def integer(name: str, x, lo: int, hi: int) -> int:
    """An integer (not a bool, not a float) in [lo, hi], else ValueError naming ``name`` and the range."""
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or not lo <= int(x) <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {x!r}")
    return int(x)
