"""A saved Stable-Baselines3 policy as a monitor, so the benchmark scores it like the rule-based ones.

``PolicyMonitor("run/model.zip")`` loads the model and what ``python -m train`` saves beside it:

* ``config.yml`` (the resolved training config, required): the algorithm (PPO, RecurrentPPO or
  DQN), the policy class and its ``policy_kwargs``, the env's ``window_frames`` /
  ``decision_frames``, ``features`` and ``frame_stack``;
* ``vecnormalize.json``: the observation-normalisation statistics (used when ``norm_obs`` was on).

Loading executes nothing from the files (docs/security.md): the zip is read here, not by SB3's
``load`` (whose ``data`` entries marked ``:serialized:`` are cloudpickled objects, i.e. code): the
policy is rebuilt from config.yml, the weights come from ``policy.pth`` through
``torch.load(weights_only=True)`` and the statistics are JSON. A legacy ``vecnormalize.pkl`` (a
pickle) is refused; ``train.model_io.convert_legacy_norm_stats`` turns one into JSON, for trusted files only.

The benchmark flies every policy in the default ``HydroOMF/ElevatorOMF-v0`` (10 frames a step, a
10-frame window). A policy trained with a longer ``window_frames`` sees exactly the observation its
training env would give: the monitor keeps the last ``window_frames`` computer frames of the
default env's observations (each step's 10 frames are new; the window starts filled with the first
frame, as the env's does). Frame stacking (SB3's VecFrameStack over the normalised observation,
zeros before the first one) is replayed the same way. Actions are deterministic. Needs the
``train`` extra.
"""
from __future__ import annotations

import io
import json
import math
import os

import numpy as np

from hydro_env.checks import number
from hydro_env.env_core import N_FEATURES

from .features import make_features, n_features
from .policy_format import ALGO_CLASSES, CUSTOM_POLICIES, algo_kwargs, read_config

BENCH_DECISION_FRAMES = 10  # the default ElevatorOMFEnv the benchmark flies
BENCH_WINDOW_FRAMES = 10


NORM_STATS_FILE = "vecnormalize.json"
LEGACY_NORM_STATS_FILE = "vecnormalize.pkl"
NORM_STATS_FORMAT = "hydro-omf/vecnormalize/1"


def read_sb3_zip(path: str) -> tuple[dict, dict]:
    """(data, policy state_dict) of an SB3 model zip, executing nothing: ``data`` is the zip's JSON
    without its ``:serialized:`` (cloudpickled) values, which are replaced by their readable keys
    (e.g. a space's ``_shape``); the weights are read with ``torch.load(weights_only=True)``."""
    import zipfile

    import torch
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ValueError(f"{path!r} is not an SB3 model zip ({exc})") from None
    with zf:
        names = set(zf.namelist())
        missing = [n for n in ("data", "policy.pth") if n not in names]
        if missing:
            raise ValueError(f"{path!r} is not an SB3 model zip: no {missing} entry")
        try:
            data = json.loads(zf.read("data").decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path!r}: the 'data' entry is not JSON ({exc})") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path!r}: the 'data' entry is not a JSON object")
        try:
            state = torch.load(io.BytesIO(zf.read("policy.pth")), map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - weights_only refuses anything but tensors and plain data
            raise ValueError(f"{path!r}: policy.pth is not a plain tensor state_dict ({exc})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path!r}: policy.pth is not a state_dict of tensors")
    plain = {k: ({kk: vv for kk, vv in v.items() if kk != ":serialized:"} if isinstance(v, dict) else v)
             for k, v in data.items()}
    return plain, state


def observation_size(cfg: dict) -> int:
    """Observation values the policy of a run takes (window, extra features, frame stack)."""
    ek = cfg.get("env_kwargs") or {}
    n = int(ek.get("window_frames", BENCH_WINDOW_FRAMES)) * N_FEATURES
    if cfg.get("features"):
        n += n_features(cfg["features"])
    return n * int(cfg.get("frame_stack", 1) or 1)


def load_model(path: str, cfg: dict):
    """The SB3 model at ``path``, rebuilt from its run's resolved config ``cfg`` (config.yml) and the
    zip's weights, without executing anything stored in the zip (:func:`read_sb3_zip`). Inference
    only: the optimizer is fresh, a DQN's replay buffer is empty (one transition)."""
    from gymnasium import spaces
    algo = cfg.get("algo")
    if algo not in ALGO_CLASSES:
        raise ValueError(f"{path!r}: config.yml algo = {algo!r}; allowed: {sorted(ALGO_CLASSES)}")
    mod, name = ALGO_CLASSES[algo]
    cls = getattr(__import__(mod, fromlist=[name]), name)
    data, state = read_sb3_zip(path)
    n_obs = observation_size(cfg)
    saved = (data.get("observation_space") or {}).get("_shape")
    if saved is not None and list(saved) != [n_obs]:
        raise ValueError(f"{path!r}: the model takes observations of shape {saved}, its config.yml gives [{n_obs}] "
                         f"(window_frames, features, frame_stack): config.yml does not belong to this model")
    policy = cfg.get("policy") or ("MlpLstmPolicy" if algo == "recurrent-ppo" else "MlpPolicy")
    if policy in CUSTOM_POLICIES:
        from .policy_nets import CUSTOM_POLICIES as CLASSES  # torch: loaded with the policy only
        policy = CLASSES[policy]
    elif policy not in cls.policy_aliases:
        raise ValueError(f"{path!r}: config.yml policy = {policy!r}; allowed for {name}: "
                         f"{sorted(cls.policy_aliases) + sorted(CUSTOM_POLICIES)}")
    kw = algo_kwargs(cfg)
    if algo == "dqn":
        kw["buffer_size"] = 1  # inference: no replay memory
    try:
        model = cls(policy, env=None, device="cpu", _init_setup_model=False, **kw)
        model.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        model.action_space = spaces.Discrete(3)
        model.n_envs = 1
        model._setup_model()
        model.policy.load_state_dict(state, strict=True)
    except (TypeError, RuntimeError) as exc:  # config.yml and weights that do not fit together
        raise ValueError(f"{path!r}: cannot rebuild the {name} policy from config.yml ({exc})") from None
    model.num_timesteps = int(data.get("num_timesteps", 0)) if isinstance(data.get("num_timesteps"), int) else 0
    model.policy.set_training_mode(False)
    return model


# ------------------------------------------------------------------ normalisation statistics (JSON)
class RunningStats:
    """Mean / variance / count of VecNormalize's RunningMeanStd, as plain arrays (float64)."""

    def __init__(self, mean, var, count: float):
        self.mean, self.var, self.count = np.asarray(mean, np.float64), np.asarray(var, np.float64), float(count)


def load_norm_stats(path: str) -> dict:
    """The statistics of ``train.model_io.save_norm_stats`` (``obs_rms`` / ``ret_rms`` as :class:`RunningStats`),
    checked: finite, variances >= 0, matching lengths; ValueError naming what is wrong."""
    try:
        with open(path) as fh:
            d = json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"normalisation statistics {path!r}: not readable JSON ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != NORM_STATS_FORMAT:
        raise ValueError(f"{path!r} is not a {NORM_STATS_FORMAT!r} statistics file")
    out = {"norm_obs": d.get("norm_obs"), "norm_reward": d.get("norm_reward")}
    for k in ("norm_obs", "norm_reward"):
        if not isinstance(out[k], bool):
            raise ValueError(f"{path!r}: {k} must be true or false, got {out[k]!r}")
    for k, lo in (("clip_obs", 0.0), ("clip_reward", 0.0), ("gamma", 0.0), ("epsilon", 0.0)):
        out[k] = number(f"{path}: {k}", d.get(k), lo, math.inf, lo_open=True)
    for k in ("obs_rms", "ret_rms"):
        r = d.get(k)
        if not isinstance(r, dict):
            raise ValueError(f"{path!r}: {k} must be an object with mean, var, count")
        try:
            mean, var = np.asarray(r.get("mean"), np.float64), np.asarray(r.get("var"), np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{path!r}: {k}.mean / {k}.var must be numbers or lists of numbers") from None
        if mean.shape != var.shape or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
            raise ValueError(f"{path!r}: {k}: mean and var must be finite, of one shape, var >= 0")
        out[k] = RunningStats(mean, var, number(f"{path}: {k}.count", r.get("count"), 0.0))
    return out


class ObservationAdapter:
    """Turns the benchmark env's observations into the ones a policy was trained on (window, VecNormalize,
    frame stack), step by step; ``reset()`` at every flight."""

    def __init__(self, window_frames: int = BENCH_WINDOW_FRAMES, decision_frames: int = BENCH_DECISION_FRAMES,
                 frame_stack: int = 1, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 features: str | None = None):
        if decision_frames != BENCH_DECISION_FRAMES:
            raise ValueError(f"the policy was trained with decision_frames={decision_frames}; the benchmark env "
                             f"decides every {BENCH_DECISION_FRAMES} frames, so it cannot be scored there")
        self.window_frames, self.decision_frames = int(window_frames), int(decision_frames)
        self.frame_stack = int(frame_stack)
        self.obs_rms, self.clip_obs, self.epsilon = obs_rms, float(clip_obs), float(epsilon)
        self.features = features or None
        self._feat = None
        if self.features is not None:  # monitors/features.py: the training wrapper's computation, one plant
            self._feat = make_features(self.features, 1, self.decision_frames)
        self.reset()

    @property
    def size(self) -> int:
        return (self.window_frames * N_FEATURES + self.n_extra) * self.frame_stack

    @property
    def n_extra(self) -> int:
        return 0 if self._feat is None else n_features(self.features)

    def reset(self):
        self._frames = None
        self._stack = None
        if self._feat is not None:
            self._feat.reset()

    def __call__(self, obs) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32).reshape(-1)
        w = self.window_frames
        if o.size == w * N_FEATURES:  # already the training env's window (or the benchmark's, when equal)
            window = o
        elif o.size == BENCH_WINDOW_FRAMES * N_FEATURES:
            fr = o.reshape(-1, N_FEATURES)
            if self._frames is None:  # the env starts its window filled with the first frame
                self._frames = np.repeat(fr[:1], w, axis=0)
            new = fr[-self.decision_frames:]
            self._frames = np.concatenate([self._frames, new])[-w:]
            window = self._frames.reshape(-1)
        else:
            raise ValueError(f"observation of {o.size} values; the policy needs {w * N_FEATURES} "
                             f"(window_frames={w}) or the benchmark env's {BENCH_WINDOW_FRAMES * N_FEATURES}")
        if self._feat is not None:
            window = np.concatenate([window, self._feat(window.reshape(1, -1))[0]])
        if self.obs_rms is not None:
            window = np.clip((window - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                             -self.clip_obs, self.clip_obs).astype(np.float32)
        if self.frame_stack == 1:
            return window
        if self._stack is None:
            self._stack = np.zeros(self.size, dtype=np.float32)
        self._stack = np.concatenate([self._stack[window.size:], window])
        return self._stack


class PolicyMonitor:
    """A trained policy behind the monitor protocol (name, reset(seed), act(obs))."""

    def __init__(self, path: str):
        if not os.path.isfile(path):
            raise ValueError(f"policy file {path!r} does not exist")
        folder = os.path.dirname(os.path.abspath(path))
        import torch
        # one observation per call: threads only contend with the benchmark's other worker processes
        torch.set_num_threads(1)
        cfg = read_config(os.path.join(folder, "config.yml"))
        if cfg is None:
            raise ValueError(f"policy {path!r}: no config.yml beside it (the resolved training config the policy is "
                             f"rebuilt from; python -m train writes it next to every model.zip)")
        stats = os.path.join(folder, NORM_STATS_FILE)
        obs_rms, clip, eps = None, 10.0, 1e-8
        if os.path.exists(stats):
            st = load_norm_stats(stats)
            if st["norm_obs"]:
                obs_rms, clip, eps = st["obs_rms"], st["clip_obs"], st["epsilon"]
        elif os.path.exists(os.path.join(folder, LEGACY_NORM_STATS_FILE)):
            raise ValueError(f"policy {path!r}: its statistics are a pickle ({LEGACY_NORM_STATS_FILE}), which is not "
                             f"loaded (unpickling can run code). If you trust the file, convert it once: python -m "
                             f"train.export --convert-stats {os.path.join(folder, LEGACY_NORM_STATS_FILE)} "
                             f"--trusted-pickle")
        elif cfg.get("normalize") and (not isinstance(cfg["normalize"], dict) or cfg["normalize"].get("norm_obs", True)):
            raise ValueError(f"policy {path!r}: trained with normalised observations, but {NORM_STATS_FILE} is missing")
        model = load_model(path, cfg)
        env_kwargs = cfg.get("env_kwargs") or {}
        name = os.path.basename(folder) if os.path.basename(path) == "model.zip" else os.path.basename(path)
        self._setup(model, ObservationAdapter(env_kwargs.get("window_frames", BENCH_WINDOW_FRAMES),
                                              env_kwargs.get("decision_frames", BENCH_DECISION_FRAMES),
                                              cfg.get("frame_stack", 1) or 1, obs_rms, clip, eps,
                                              cfg.get("features")), f"policy:{name}")

    @classmethod
    def from_model(cls, model, adapter: ObservationAdapter, name: str = "policy") -> "PolicyMonitor":
        """A monitor around a live model (the training's evaluation callback)."""
        self = cls.__new__(cls)
        self._setup(model, adapter, name)
        return self

    def _setup(self, model, adapter: ObservationAdapter, name: str):
        self.model, self.adapter, self.name = model, adapter, name
        shape = getattr(model.observation_space, "shape", None)
        if shape is not None and int(np.prod(shape)) != adapter.size:
            raise ValueError(f"{name}: the model takes {int(np.prod(shape))} observation values, the adapter "
                             f"builds {adapter.size} (window_frames={adapter.window_frames}, "
                             f"frame_stack={adapter.frame_stack}): config.yml does not match the model")
        self.reset()

    def reset(self, seed=None):
        self.adapter.reset()
        self._state = None
        self._start = True

    def act(self, obs):
        o = self.adapter(obs)
        a, self._state = self.model.predict(o, state=self._state, episode_start=np.array([self._start]),
                                            deterministic=True)
        self._start = False
        return int(np.asarray(a).reshape(-1)[0])
