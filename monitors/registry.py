"""Monitors by name: a monitor spec (``keep``, a built-in name, ``module:Class`` or
``policy:PATH``) to the monitor object the benchmark, the campaigns, tuning and the datasets fly.

``policy:PATH`` is a trained detector: a learned-detector folder (monitors/learned.py, numpy only)
or a saved Stable-Baselines3 model (monitors/policy.py, needs the ``train`` extra).
"""
from __future__ import annotations

import importlib
import inspect
import os
from typing import Any, Mapping

from . import BUILTIN
from .base import KeepMonitor
from .learned import LearnedMonitor, is_detector


def builtin_monitors() -> dict:
    """The built-in rule-based monitors, name -> class (``monitors.BUILTIN``)."""
    return dict(BUILTIN)


def monitor_class(spec: str):
    """The class behind a monitor spec: ``keep``, a built-in name or ``module:Class``."""
    if spec == "keep":
        return KeepMonitor
    if ":" in spec:
        mod, _, cls = spec.partition(":")
        try:
            return getattr(importlib.import_module(mod), cls)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"cannot load monitor {spec!r}: {exc}") from exc
    table = builtin_monitors()
    if spec not in table:
        raise ValueError(f"unknown monitor {spec!r}; built-in: {sorted(table)}, or give module:Class")
    return table[spec]


def check_monitor_spec(spec: str) -> str:
    """``spec`` if it is well formed, without importing any ``module:Class`` or loading any
    ``policy:FILE`` (a plan / dry run must not run foreign code): a built-in name, ``keep``, a
    ``module:Class`` of Python identifiers, or ``policy:FILE`` of an existing file or detector folder."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"a monitor spec must be a non-empty string, got {spec!r}")
    if spec == "keep":
        return spec
    if spec.startswith("policy:"):
        path = spec[len("policy:"):]
        if not (os.path.isfile(path) or is_detector(path)):
            raise ValueError(f"monitor {spec!r}: {path!r} does not exist as a policy file or a learned "
                             f"detector folder")
        return spec
    if ":" in spec:
        mod, _, cls = spec.partition(":")
        if not all(p.isidentifier() for p in mod.split(".")) or not cls.isidentifier():
            raise ValueError(f"monitor {spec!r}: module:Class needs a dotted module path and a class name")
        return spec
    table = builtin_monitors()
    if spec not in table:
        raise ValueError(f"unknown monitor {spec!r}; built-in: {sorted(table)}, or give module:Class")
    return spec


def make_monitor(spec: str):
    """A monitor from its built-in name, ``module:Class`` or ``policy:FILE`` (a saved SB3 policy)."""
    if spec.startswith("policy:"):
        path = spec[len("policy:"):]
        if is_detector(path):  # a learned detector: JSON + npz, numpy only
            m = LearnedMonitor(path)
        else:
            from .policy import PolicyMonitor  # SB3 and torch: the train extra, loaded only here
            m = PolicyMonitor(path)
    else:
        m = monitor_class(spec)()
    for attr in ("name", "reset", "act"):
        if not hasattr(m, attr):
            raise ValueError(f"monitor {spec!r} has no {attr!r}: a monitor needs name, reset(seed) and act(obs)")
    return m


def monitor_specs(arg: str) -> list[str]:
    if arg == "all":
        return sorted(builtin_monitors())
    specs = [s.strip() for s in arg.split(",") if s.strip()]
    if not specs:
        raise ValueError("--monitors needs 'all', a name or module:Class (comma-separated)")
    return specs


def build_monitor(entry: Mapping[str, Any]):
    """A monitor from a normalised entry {"spec", "params"}: make_monitor(spec) without params,
    else the built-in (or module:Class) constructed with the params as keyword arguments."""
    spec, params = entry["spec"], dict(entry.get("params") or {})
    if not params:
        return make_monitor(spec)
    if spec.startswith("policy:"):
        raise ValueError(f"monitor {spec!r}: a saved policy takes no params, got {sorted(params)}")
    cls = monitor_class(spec)
    try:
        return cls(**params)
    except TypeError as exc:
        allowed = [p for p in inspect.signature(cls).parameters if p != "self"]
        raise ValueError(f"monitor {spec!r}: bad params {sorted(params)} ({exc}); allowed params: {allowed}") from exc
