"""The format of a saved policy's run: what its ``config.yml`` holds and how it rebuilds the
algorithm's constructor arguments. Read by the policy monitor (monitors/policy.py) to rebuild a
saved policy and by the trainer (train/config.py) to build one; imports neither torch nor SB3
until an activation class is needed.
"""
from __future__ import annotations

import math
import os
from typing import Any, Mapping

ALGO_CLASSES = {"ppo": ("stable_baselines3", "PPO"), "recurrent-ppo": ("sb3_contrib", "RecurrentPPO"),
                "dqn": ("stable_baselines3", "DQN")}
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU",
               "silu": "SiLU"}
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
CUSTOM_POLICIES = {"LaneSymmetricPolicy": ("ppo",)}  # monitors/policy_nets.py, and the algorithms they fit


class ConfigError(ValueError):
    """A bad config or CLI value; the message names the parameter and what is allowed."""


def read_config(path: str) -> dict | None:
    """The mapping in the YAML file ``path`` (a run's config.yml), None if there is none."""
    if not os.path.exists(path):
        return None
    import yaml
    with open(path) as fh:
        cfg = yaml.safe_load(fh)
    return cfg if isinstance(cfg, dict) else None


def schedule(name: str, value):
    """A number, or rl-zoo3's ``lin_<start>`` (linear decay to 0 over the run) as an SB3 schedule."""
    if isinstance(value, bool):
        raise ConfigError(f"{name} must be a number or 'lin_<number>', got {value!r}")
    if isinstance(value, (int, float)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} must be > 0, got {value!r}")
        return float(value)
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            start = float(value[4:])
        except ValueError:
            start = math.nan
        if not (math.isfinite(start) and start > 0):
            raise ConfigError(f"{name} = {value!r}: 'lin_<number>' needs a number > 0")
        return LinearSchedule(start)
    raise ConfigError(f"{name} must be a number or 'lin_<number>', got {value!r}")


class LinearSchedule:
    """``start * progress_remaining`` (picklable, so saved models keep it)."""

    def __init__(self, start: float):
        self.start = float(start)

    def __call__(self, progress_remaining: float) -> float:
        return self.start * progress_remaining

    def __repr__(self):
        return f"lin_{self.start:g}"


def policy_kwargs(value) -> dict:
    """``policy_kwargs`` with ``activation_fn`` given by name (tanh, relu, ...) turned into the torch class."""
    if not isinstance(value, dict):
        raise ConfigError(f"policy_kwargs must be a mapping (net_arch, activation_fn, ...), got {value!r}")
    out = dict(value)
    act = out.get("activation_fn")
    if act is not None:
        if not isinstance(act, str) or act.lower() not in ACTIVATIONS:
            raise ConfigError(f"policy_kwargs.activation_fn must be one of {sorted(ACTIVATIONS)}, got {act!r}")
    return out


def torch_policy_kwargs(value) -> dict:
    out = policy_kwargs(value)
    if isinstance(out.get("activation_fn"), str):
        import torch.nn as nn
        out["activation_fn"] = getattr(nn, ACTIVATIONS[out["activation_fn"].lower()])
    return out


def algo_kwargs(cfg: Mapping[str, Any]) -> dict:
    """The algorithm's constructor arguments from a resolved config (schedules and classes built)."""
    out = dict(cfg["hyperparameters"])
    for k in SCHEDULE_KEYS:
        if k in out:
            out[k] = schedule(k, out[k])
    if "policy_kwargs" in out:
        out["policy_kwargs"] = torch_policy_kwargs(out["policy_kwargs"])
    return out
