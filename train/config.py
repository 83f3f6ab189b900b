"""Training configs: rl-zoo3-style YAML, defaults, validation and CLI overrides.

A config file holds one mapping, either directly or under the env id (the rl-zoo3 layout)::

    HydroOMF/ElevatorOMF-v0:
      policy: MlpPolicy
      n_timesteps: !!float 2e6
      n_envs: 32
      normalize: {norm_obs: true, norm_reward: false}
      n_steps: 128
      learning_rate: lin_3e-4
      policy_kwargs: {net_arch: [64, 64], activation_fn: tanh}
      env_kwargs: {window_frames: 50, reward: {damage_weight: 1.0}}

Keys are of two kinds. *Run keys* (``RUN_KEYS``) say how to build and drive the run: policy,
n_timesteps, n_envs, normalize, frame_stack, env_kwargs, eval and checkpoint cadence. Every other
key is a keyword argument of the algorithm's constructor (PPO, RecurrentPPO or DQN) and is checked
against its signature, so a typo fails before any training with the allowed names listed.
This module imports neither torch nor Stable-Baselines3 unless an algorithm's signature is needed.
"""
from __future__ import annotations

import copy
import inspect
import os
import re
from importlib import resources
from typing import Any, Mapping

from hydro_env.scenarios import ScenarioGenerator, ScenarioMixture
from monitors.policy_format import (
    ALGO_CLASSES,
    CUSTOM_POLICIES,
    SCHEDULE_KEYS,
    ConfigError,
    LinearSchedule,
    policy_kwargs,
    schedule,
)


ENV_ID = "HydroOMF/ElevatorOMF-v0"
ALGOS = ("ppo", "recurrent-ppo", "dqn")
DEFAULT_POLICY = {"ppo": "MlpPolicy", "recurrent-ppo": "MlpLstmPolicy", "dqn": "MlpPolicy"}

# run keys and their defaults (None: no default, filled from elsewhere)
RUN_DEFAULTS: dict[str, Any] = {
    "policy": None,  # per algorithm, DEFAULT_POLICY
    "n_timesteps": 1_000_000,  # total environment steps (all envs together)
    "n_envs": 16,  # plants in the native batch
    "normalize": False,  # VecNormalize: bool, or a mapping of VecNormalize kwargs (norm_obs, norm_reward, ...)
    "frame_stack": 1,  # VecFrameStack over the (normalised) observation; 1 = none
    "env_kwargs": {},  # ElevatorOMFEnv arguments (scenario_generator: a mapping of ScenarioGenerator or ScenarioMixture fields)
    "eval_freq": 100_000,  # environment steps between evaluations on the dev scenarios; 0 = never
    "eval_scenarios": 24,  # the first N scenarios of the dev suite
    "checkpoint_freq": 200_000,  # environment steps between checkpoints; 0 = only the final save
    "save_replay_buffer": False,  # off-policy algorithms: also checkpoint the replay buffer (large)
    "initial_keep_probability": None,  # PPO / RecurrentPPO: start the policy at P(keep) = p per step (None: uniform)
    "features": None,  # derived observation features appended to the window (monitors/features.py): None or valve_residual
}
RUN_KEYS = tuple(RUN_DEFAULTS)
# constructor arguments the trainer sets itself: not allowed in a config
RESERVED_ALGO_KEYS = ("policy", "env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model")
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")
# ElevatorOMFEnv arguments a config may set (render_mode and the private batch arguments are the trainer's)
ENV_KWARGS = ("decision_frames", "window_frames", "exposure_s", "parameter_set_name", "scenario_generator", "reward")


def check_algo(algo: str) -> str:
    if algo not in ALGOS:
        raise ConfigError(f"--algo: unknown algorithm {algo!r}; allowed: {list(ALGOS)}")
    return algo


def default_config_path(algo: str) -> str:
    """The config shipped with the package for ``algo`` (train/configs/<algo>.yml)."""
    check_algo(algo)
    return str(resources.files("train").joinpath("configs", f"{algo}.yml"))


def read_yaml(path: str) -> dict:
    try:
        import yaml
    except ImportError as exc:  # pragma: no cover - pyyaml is in the train extra
        raise ImportError("reading training configs needs pyyaml: pip install -e '.[train]'") from exc
    if not os.path.isfile(path):
        raise ConfigError(f"--config: config file {path!r} does not exist")
    with open(path) as fh:
        data = yaml.safe_load(fh)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"--config {path!r}: the file must hold a mapping of hyperparameters, got "
                          f"{type(data).__name__}")
    # rl-zoo3 layout: {env id: {hyperparameters}}
    first = next(iter(data), "")
    if len(data) == 1 and isinstance(data[first], dict) and re.fullmatch(r"(.+/)?.+-v\d+", str(first)):
        key = next(iter(data))
        if key != ENV_ID:
            raise ConfigError(f"--config {path!r}: hyperparameters are for env {key!r}; this trainer has {ENV_ID!r}")
        data = data[key]
    return dict(data)


def algo_class(algo: str):
    """The SB3 class of ``algo``, imported lazily with a clear message when the extra is missing."""
    check_algo(algo)
    mod, cls = ALGO_CLASSES[algo]
    try:
        m = __import__(mod, fromlist=[cls])
    except ImportError as exc:
        pkg = "sb3-contrib" if mod == "sb3_contrib" else "stable-baselines3 (and the CPU torch)"
        raise ImportError(f"--algo {algo} needs {pkg}: install the train extra, pip install torch==2.13.0 && "
                          f"pip install -e '.[train]'") from exc
    return getattr(m, cls)


def algo_arguments(algo: str) -> list[str]:
    """The constructor keywords of ``algo`` a config may set."""
    sig = inspect.signature(algo_class(algo).__init__)
    return sorted(k for k in sig.parameters if k not in RESERVED_ALGO_KEYS and k != "self")


def _positive_int(name: str, v, allow_zero: bool = False) -> int:
    ok = isinstance(v, int) and not isinstance(v, bool)
    if isinstance(v, float) and v.is_integer():
        v, ok = int(v), True
    if not ok or v < 0 or (v == 0 and not allow_zero):
        raise ConfigError(f"{name} must be an integer {'>= 0' if allow_zero else '> 0'}, got {v!r}")
    return int(v)


def resolve(algo: str, config_path: str | None = None, overrides: Mapping[str, Any] | None = None,
            check_algo_keys: bool = True) -> dict:
    """The full config of a run: the file (default: the shipped one for ``algo``), then CLI overrides
    (keys of RUN_DEFAULTS or algorithm arguments; None values are ignored), validated."""
    check_algo(algo)
    path = config_path or default_config_path(algo)
    data = read_yaml(path)
    for k, v in (overrides or {}).items():
        if v is not None:
            data[k] = v
    cfg = copy.deepcopy(RUN_DEFAULTS)
    cfg["policy"] = DEFAULT_POLICY[algo]
    hyper = {}
    allowed = algo_arguments(algo) if check_algo_keys else None
    for k, v in data.items():
        if k in RUN_DEFAULTS:
            cfg[k] = v
        elif k in RESERVED_ALGO_KEYS:
            raise ConfigError(f"config key {k!r} is set by the trainer (use --seed / the CLI); remove it from "
                              f"{path!r}")
        elif allowed is not None and k not in allowed:
            raise ConfigError(f"unknown config key {k!r} in {path!r} for --algo {algo}; allowed: run keys "
                              f"{list(RUN_KEYS)} and {algo} arguments {allowed}")
        else:
            hyper[k] = v
    cfg["n_timesteps"] = _positive_int("n_timesteps (--total-steps)", cfg["n_timesteps"])
    cfg["n_envs"] = _positive_int("n_envs (--n-envs)", cfg["n_envs"])
    cfg["frame_stack"] = _positive_int("frame_stack", cfg["frame_stack"])
    cfg["eval_freq"] = _positive_int("eval_freq", cfg["eval_freq"], allow_zero=True)
    cfg["eval_scenarios"] = _positive_int("eval_scenarios", cfg["eval_scenarios"])
    cfg["checkpoint_freq"] = _positive_int("checkpoint_freq", cfg["checkpoint_freq"], allow_zero=True)
    if not isinstance(cfg["policy"], str):
        raise ConfigError(f"policy must be a policy name such as {DEFAULT_POLICY[algo]!r}, got {cfg['policy']!r}")
    if cfg["policy"] in CUSTOM_POLICIES and algo not in CUSTOM_POLICIES[cfg["policy"]]:
        raise ConfigError(f"policy {cfg['policy']!r} works with --algo {list(CUSTOM_POLICIES[cfg['policy']])}, "
                          f"not {algo}")
    cfg["normalize"] = normalize_kwargs(cfg["normalize"])
    cfg["env_kwargs"] = _check_env_kwargs(cfg["env_kwargs"])
    p = cfg["initial_keep_probability"]
    if p is not None:
        if algo == "dqn":
            raise ConfigError("initial_keep_probability applies to ppo and recurrent-ppo (a stochastic policy); "
                              "DQN explores by exploration_initial_eps / exploration_final_eps")
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (1.0 / 3.0 <= p < 1.0):
            raise ConfigError(f"initial_keep_probability must be a number in [1/3, 1), got {p!r}")
        cfg["initial_keep_probability"] = float(p)
    if cfg["features"] not in (None, "valve_residual"):
        raise ConfigError(f"features must be valve_residual or null (none), got {cfg['features']!r}")
    if not isinstance(cfg["save_replay_buffer"], bool):
        raise ConfigError(f"save_replay_buffer must be true or false, got {cfg['save_replay_buffer']!r}")
    for k in SCHEDULE_KEYS:
        if k in hyper:
            schedule(k, hyper[k])  # validate only; the trainer builds it
    if "policy_kwargs" in hyper:
        policy_kwargs(hyper["policy_kwargs"])
    return {"algo": algo, "config_file": _display_path(path), **cfg, "hyperparameters": hyper}


def _display_path(path: str) -> str:
    """A shipped config as train/configs/<algo>.yml, others as given (absolute)."""
    ap = os.path.abspath(path)
    pkg = os.path.dirname(os.path.abspath(__file__))
    if os.path.dirname(ap) == os.path.join(pkg, "configs"):
        return f"train/configs/{os.path.basename(ap)}"
    return ap


def normalize_kwargs(value) -> dict | None:
    """``normalize`` as VecNormalize keyword arguments (None = no normalisation)."""
    if value is False or value is None:
        return None
    if value is True:
        return {"norm_obs": True, "norm_reward": True}
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(NORMALIZE_KEYS))
        if unknown:
            raise ConfigError(f"normalize: unknown VecNormalize argument(s) {unknown}; allowed: {list(NORMALIZE_KEYS)}")
        return dict(value)
    raise ConfigError(f"normalize must be true, false or a mapping of {list(NORMALIZE_KEYS)}, got {value!r}")


def _check_env_kwargs(value) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"env_kwargs must be a mapping of ElevatorOMFEnv arguments {list(ENV_KWARGS)}, got {value!r}")
    unknown = sorted(set(value) - set(ENV_KWARGS))
    if unknown:
        raise ConfigError(f"env_kwargs: unknown argument(s) {unknown}; allowed: {list(ENV_KWARGS)}")
    sg = value.get("scenario_generator")
    if sg is not None and not isinstance(sg, dict):
        raise ConfigError("env_kwargs.scenario_generator must be a mapping of ScenarioGenerator fields "
                          "(or of ScenarioMixture's: generators, weights, names)")
    rw = value.get("reward")
    if rw is not None and not isinstance(rw, dict):
        raise ConfigError("env_kwargs.reward must be a mapping of RewardConfig fields")
    return dict(value)


def env_arguments(env_kwargs: Mapping[str, Any]) -> dict:
    """ElevatorOMFEnv keyword arguments from a config's env_kwargs (the generator built from its mapping)."""
    out = dict(env_kwargs)
    if out.get("scenario_generator") is not None:
        sg = dict(out["scenario_generator"])
        try:
            if "generators" in sg:  # a ScenarioMixture: {generators: [...], weights: [...], names: [...]}
                out["scenario_generator"] = ScenarioMixture(**{k: tuple(v) if isinstance(v, list) else v
                                                               for k, v in sg.items()})
            else:
                for k, v in sg.items():  # YAML has lists where the dataclass has tuples
                    if isinstance(v, list):
                        sg[k] = tuple(v)
                out["scenario_generator"] = ScenarioGenerator(**sg)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"env_kwargs.scenario_generator: {exc}") from exc
    return out


def dump(cfg: Mapping[str, Any], path: str) -> None:
    """Write a resolved config as YAML (config.yml beside a saved model)."""
    import yaml
    with open(path, "w") as fh:
        yaml.safe_dump(_plain(dict(cfg)), fh, sort_keys=False)


def load_resolved(path: str) -> dict:
    """A config.yml written by :func:`dump`."""
    import yaml
    if not os.path.isfile(path):
        raise ConfigError(f"no resolved config {path!r} (config.yml is written beside every saved model)")
    with open(path) as fh:
        cfg = yaml.safe_load(fh)
    if not isinstance(cfg, dict) or "algo" not in cfg or "hyperparameters" not in cfg:
        raise ConfigError(f"{path!r} is not a resolved training config (needs 'algo' and 'hyperparameters')")
    return cfg


def _plain(x):
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, LinearSchedule):
        return repr(x)
    return x
