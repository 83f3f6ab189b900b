"""Input checks shared by every module that validates user values (scenarios, parameter sets, the
env, the fatigue model, campaign specs): a finite number in a range, an integer in a range, a choice
among allowed values, a pair (low, high), a mapping with known keys, a frozen dataclass from a dict.
Each raises ValueError naming the value and what is allowed (a wrong type too: a string or a tuple
where a number belongs is a bad value, not a TypeError)."""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping, Sequence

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


def choice(name: str, x, allowed: Sequence):
    """``x`` if it is one of ``allowed``, else ValueError naming ``name`` and the allowed values."""
    try:
        ok = x in allowed
    except TypeError:  # an unhashable value against a set or a dict
        ok = False
    if not ok:
        raise ValueError(f"{name} = {x!r} is not allowed; allowed: {list(allowed)}")
    return x


def as_list(name: str, x) -> list:
    """A non-empty list; a single value (not a list or tuple) stands for the list of itself."""
    if isinstance(x, (str, bytes, Mapping)) or not isinstance(x, (list, tuple)):
        x = [x]
    if not x:
        raise ValueError(f"{name} must be a non-empty list")
    return list(x)


def choices(name: str, x, allowed: Sequence) -> list:
    """A non-empty list (:func:`as_list`) of allowed values, duplicates dropped, in the given order."""
    out = []
    for i, v in enumerate(as_list(name, x)):
        choice(f"{name}[{i}]", v, allowed)
        if v not in out:
            out.append(v)
    return out


def pair(name: str, x, lo=-math.inf, hi=math.inf, ordered: bool = True, lo_open: bool = False,
         what: str = "low, high") -> tuple[float, float]:
    """Two finite numbers in the range, ``(low, high)`` with low <= high if ``ordered``."""
    rng = fmt_range(lo, hi, lo_open)
    if isinstance(x, (str, bytes)) or not isinstance(x, Sequence) or len(x) != 2:
        raise ValueError(f"{name} must be a pair ({what}) within {rng}, got {x!r}")
    a, b = (number(f"{name}[{i}]", v, lo, hi, lo_open) for i, v in enumerate(x))
    if ordered and a > b:
        raise ValueError(f"{name} = {tuple(x)!r}: low must not exceed high (allowed within {rng})")
    return a, b


def known_keys(where: str, d, allowed: Iterable[str], required: Iterable[str] = (), noun: str = "field") -> None:
    """``d`` is a mapping whose keys are all ``allowed`` and include every ``required`` one, else
    ValueError naming ``where``, the key and the allowed keys."""
    if not isinstance(d, Mapping):
        raise ValueError(f"{where} must be a mapping, got {type(d).__name__}")
    allowed = list(allowed)
    for k in d:
        if k not in allowed:
            raise ValueError(f"{where}: unknown {noun} {k!r}; allowed {noun}s: {allowed}")
    for k in required:
        if k not in d:
            raise ValueError(f"{where}: missing {noun} {k!r} ({noun}s: {allowed})")



def dataclass_from_dict(cls, d: Mapping[str, Any], where: str, required: Iterable[str] | None = None):
    """An instance of the frozen dataclass ``cls`` from a mapping of its fields (an instance passes
    as it is). Unknown keys and missing ``required`` ones (default: the fields without a default;
    an override must keep those) are refused naming the field, absent fields take their defaults,
    then ``obj._check(where)`` validates and normalises, naming each field ``where.field``."""
    if isinstance(d, cls):
        return d
    fields = dataclasses.fields(cls)
    if required is None:
        required = [f.name for f in fields
                    if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    known_keys(where, d, [f.name for f in fields], required)
    obj = cls.__new__(cls)
    for f in fields:
        if f.name in d:
            v = d[f.name]
        else:
            v = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        object.__setattr__(obj, f.name, v)
    obj._check(where)
    return obj


class Checked:
    """Base of a frozen dataclass whose ``_check(where)`` validates and normalises its fields (naming
    each ``where.field``): run on construction with the class's own name ``_WHERE``, and by
    :meth:`from_dict` with the caller's (e.g. ``command[3]``), so that both give the same checks and
    messages. ``_REQUIRED``: the keys a dict must have (None: the fields without a default)."""

    _WHERE = "value"
    _REQUIRED: tuple[str, ...] | None = None

    def __post_init__(self):
        self._check(self._WHERE)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str | None = None):
        return dataclass_from_dict(cls, d, cls._WHERE if where is None else where, cls._REQUIRED)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
