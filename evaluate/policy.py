"""A saved Stable-Baselines3 policy as a monitor, so the benchmark scores it like the rule-based ones.

``PolicyMonitor("run/model.zip")`` loads the model and what ``python -m train`` saves beside it:

* ``config.yml`` (the resolved training config): the algorithm (PPO, RecurrentPPO or DQN; without
  the file each is tried in turn), the env's ``window_frames`` / ``decision_frames`` and ``frame_stack``;
* ``vecnormalize.pkl``: the observation-normalisation statistics (used when ``norm_obs`` was on).

The benchmark flies every policy in the default ``HydroOMF/ElevatorOMF-v0`` (10 frames a step, a
10-frame window). A policy trained with a longer ``window_frames`` sees exactly the observation its
training env would give: the monitor keeps the last ``window_frames`` computer frames of the
default env's observations (each step's 10 frames are new; the window starts filled with the first
frame, as the env's does). Frame stacking (SB3's VecFrameStack over the normalised observation,
zeros before the first one) is replayed the same way. Actions are deterministic. Needs the
``train`` extra.
"""
from __future__ import annotations

import os

import numpy as np

N_FEATURES = 9  # hydro_env.env_core.N_FEATURES (not imported: keeps this module light)
BENCH_DECISION_FRAMES = 10  # the default ElevatorOMFEnv the benchmark flies
BENCH_WINDOW_FRAMES = 10
ALGO_CLASSES = {"ppo": ("stable_baselines3", "PPO"), "recurrent-ppo": ("sb3_contrib", "RecurrentPPO"),
                "dqn": ("stable_baselines3", "DQN")}


def _read_config(path: str) -> dict | None:
    if not os.path.exists(path):
        return None
    import yaml
    with open(path) as fh:
        cfg = yaml.safe_load(fh)
    return cfg if isinstance(cfg, dict) else None


def load_model(path: str, algo: str | None = None):
    """An SB3 model from ``path``: the class of ``algo`` when known, else PPO, DQN, RecurrentPPO in turn."""
    order = [algo] if algo else ["ppo", "dqn", "recurrent-ppo"]
    errors = []
    for a in order:
        if a not in ALGO_CLASSES:
            raise ValueError(f"unknown algorithm {a!r} for {path!r}; allowed: {sorted(ALGO_CLASSES)}")
        mod, cls = ALGO_CLASSES[a]
        try:
            m = __import__(mod, fromlist=[cls])
        except ImportError as exc:
            errors.append(f"{cls}: {exc}")
            continue
        try:
            return getattr(m, cls).load(path, device="cpu")
        except Exception as exc:  # noqa: BLE001 - try the next algorithm
            errors.append(f"{cls}: {exc}")
    raise ValueError(f"cannot load {path!r} as an SB3 policy ({', '.join(order)}): {errors}")


def _n_extra(features: str | None) -> int:
    from train.features import n_features
    return n_features(features)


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
        if self.features is not None:  # train/features.py: the training wrapper's computation, one plant
            from train.features import make_features
            self._feat = make_features(self.features, 1, self.decision_frames)
        self.reset()

    @property
    def size(self) -> int:
        return (self.window_frames * N_FEATURES + self.n_extra) * self.frame_stack

    @property
    def n_extra(self) -> int:
        return 0 if self._feat is None else _n_extra(self.features)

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
        if not os.path.exists(path):
            raise ValueError(f"policy file {path!r} does not exist")
        folder = os.path.dirname(os.path.abspath(path))
        import torch
        # one observation per call: threads only contend with the benchmark's other worker processes
        torch.set_num_threads(1)
        cfg = _read_config(os.path.join(folder, "config.yml")) or {}
        model = load_model(path, cfg.get("algo"))
        stats = os.path.join(folder, "vecnormalize.pkl")
        obs_rms, clip, eps = None, 10.0, 1e-8
        if os.path.exists(stats):
            import pickle
            with open(stats, "rb") as fh:
                vn = pickle.load(fh)
            if getattr(vn, "norm_obs", True):
                obs_rms, clip, eps = vn.obs_rms, vn.clip_obs, vn.epsilon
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
