"""The env's settings as one frozen, validated value (gymnax's ``EnvParams``).

``EnvConfig`` holds every setting of ``HydroOMF/ElevatorOMF-v0``; the single env
(hydro_env.env.ElevatorOMFEnv), the native batch (hydro_env.vector_env.ElevatorOMFVectorEnv), the
SB3 adapter (hydro_env.sb3.SB3VecEnv) and ``PlantBatch`` (hydro_env.env_core) all take it. It is
checked once, on construction (``__post_init__``: a bad value raises a ValueError naming the
setting and its allowed range, before any env exists), cannot be assigned to
(``dataclasses.FrozenInstanceError``), is changed with ``replace(...)`` (checked again) and has a
JSON form (``to_dict`` / ``from_dict``, ``to_json`` / ``from_json``): a training config's
``env_kwargs`` and a Gymnasium spec's kwargs are such mappings.

>>> from hydro_env.config import EnvConfig
>>> cfg = EnvConfig(window_frames=50, reward={"damage_weight": 2.0})
>>> EnvConfig.from_dict(cfg.to_dict()) == cfg
True
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .checks import integer, known_keys, number
from .fatigue import FLIGHT_TIME_S
from .params import PARAMETER_SETS
from .scenarios import ScenarioGenerator, ScenarioMixture

MAX_FRAMES = 5000  # decision period and observation window: at most 10 s of 2 ms computer frames


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (all in units of the exposure budget)."""

    damage_weight: float = 1.0  # per unit of budget spent
    false_passivation_penalty: float = 1.0  # passivating a healthy lane
    structure_penalty: float = 1.0  # budget spent: the structure's fatigue allowance is gone
    surface_lost_penalty: float = 1.0  # both lanes passivated

    def __post_init__(self):
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, number(f"reward.{f.name}", getattr(self, f.name), 0.0))


@dataclass(frozen=True)
class EnvConfig:
    """Every setting of the env (defaults, allowed ranges and meaning: ElevatorOMFEnv's docstring,
    "Arguments"); ``scenario_generator`` and ``reward`` may be given as mappings of their fields."""

    decision_frames: int = 10
    window_frames: int = 10
    exposure_s: float = 10.0
    parameter_set_name: str = "calibrated_nominal"
    scenario_generator: ScenarioGenerator | ScenarioMixture = field(default_factory=ScenarioGenerator)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self):
        put = object.__setattr__
        put(self, "decision_frames", integer("decision_frames", self.decision_frames, 1, MAX_FRAMES))
        put(self, "window_frames", integer("window_frames", self.window_frames, 1, MAX_FRAMES))
        # the budget is the 1-hour flight's, pro-rated: at most the whole flight
        put(self, "exposure_s", number("exposure_s", self.exposure_s, 0.0, FLIGHT_TIME_S, lo_open=True))
        name = self.parameter_set_name
        if not isinstance(name, str) or name not in PARAMETER_SETS:
            raise ValueError(f"parameter_set_name: unknown parameter set {name!r}; allowed: {sorted(PARAMETER_SETS)}")
        sg = self.scenario_generator
        if isinstance(sg, ScenarioMixture) or (isinstance(sg, Mapping) and "generators" in sg):
            put(self, "scenario_generator", _dataclass_of(ScenarioMixture, "scenario_generator", sg))
        else:
            put(self, "scenario_generator", _dataclass_of(ScenarioGenerator, "scenario_generator", sg))
        put(self, "reward", _dataclass_of(RewardConfig, "reward", self.reward))

    def replace(self, **changes) -> "EnvConfig":
        """A copy with ``changes`` (setting names), checked like a new config."""
        known_keys("EnvConfig", changes, [f.name for f in dataclasses.fields(EnvConfig)], noun="setting")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The settings in JSON types (nested dicts, lists, numbers, strings)."""
        return json.loads(self.to_json())

    def to_json(self, **kw) -> str:
        return json.dumps(dataclasses.asdict(self), **kw)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "EnvConfig":
        """The config of a mapping of settings (``to_dict``'s, a spec's or a training config's)."""
        if not isinstance(d, Mapping):
            raise ValueError(f"an EnvConfig needs a mapping of its settings, got {type(d).__name__}")
        known_keys("EnvConfig", d, [f.name for f in dataclasses.fields(cls)], noun="setting")
        return cls(**d)

    @classmethod
    def from_json(cls, s: str) -> "EnvConfig":
        return cls.from_dict(json.loads(s))


def env_config(config: EnvConfig | Mapping[str, Any] | None = None, **settings) -> EnvConfig:
    """The config an env is built with: ``config`` (an EnvConfig or a mapping of its settings;
    None = the defaults) with ``settings`` (setting names as keyword arguments) replacing its own."""
    if config is None:
        config = EnvConfig()
    elif isinstance(config, Mapping):
        config = EnvConfig.from_dict(config)
    elif not isinstance(config, EnvConfig):
        raise ValueError(f"config must be a hydro_env.config.EnvConfig or a mapping of its settings, "
                         f"got {type(config).__name__}")
    return config.replace(**settings) if settings else config


def _dataclass_of(cls, name: str, value):
    """``value`` if a ``cls``, else ``cls(**value)`` from a mapping of its fields (checked by name)."""
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):  # e.g. from JSON (dataclasses.asdict of it)
        known_keys(name, value, [f.name for f in dataclasses.fields(cls)])
        return cls(**value)
    public = f"{cls.__module__.rsplit('.', 1)[0] if cls is ScenarioGenerator else cls.__module__}.{cls.__name__}"
    if cls is ScenarioGenerator:
        public += " or ScenarioMixture,"
    raise ValueError(f"{name} must be a {public} or a mapping of its fields, got {type(value).__name__}")
