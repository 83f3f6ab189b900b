"""A saved Stable-Baselines3 policy as a monitor, so the benchmark scores it like the rule-based ones.

``PolicyMonitor("model.zip")`` loads a PPO, RecurrentPPO or DQN model (whichever loads) and, when a
``vecnormalize.pkl`` lies beside it, its observation-normalisation statistics. Actions are
deterministic. Needs the ``train`` extra.
"""
from __future__ import annotations

import os

import numpy as np


class PolicyMonitor:
    def __init__(self, path: str):
        if not os.path.exists(path):
            raise ValueError(f"policy file {path!r} does not exist")
        self.name = f"policy:{os.path.basename(path)}"
        self.model = None
        errors = []
        for mod, cls in (("stable_baselines3", "PPO"), ("stable_baselines3", "DQN"), ("sb3_contrib", "RecurrentPPO")):
            try:
                m = __import__(mod, fromlist=[cls])
                self.model = getattr(m, cls).load(path, device="cpu")
                break
            except Exception as exc:  # noqa: BLE001 - try the next algorithm
                errors.append(f"{cls}: {exc}")
        if self.model is None:
            raise ValueError(f"cannot load {path!r} as an SB3 policy: {errors}")
        stats = os.path.join(os.path.dirname(path), "vecnormalize.pkl")
        self.obs_rms = None
        if os.path.exists(stats):
            import pickle
            with open(stats, "rb") as fh:
                vn = pickle.load(fh)
            self.obs_rms, self.clip, self.eps = vn.obs_rms, vn.clip_obs, vn.epsilon
        self._state = None

    def reset(self, seed=None):
        self._state = None
        self._start = True

    def act(self, obs):
        o = np.asarray(obs, dtype=np.float32)
        if self.obs_rms is not None:
            o = np.clip((o - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps), -self.clip, self.clip)
        a, self._state = self.model.predict(o, state=self._state, episode_start=np.array([self._start]),
                                            deterministic=True)
        self._start = False
        return int(np.asarray(a).reshape(-1)[0])
