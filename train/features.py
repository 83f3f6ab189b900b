"""The training side of the derived observation features (monitors/features.py): the VecEnv wrapper
that appends them to a batched env's observations (config run key ``features``)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from monitors.features import ValveResidualFeatures, n_features


class ValveResidualVecEnv(VecEnvWrapper):
    """Appends :class:`ValveResidualFeatures` to a VecEnv's (raw) observations; resets the state of an
    env when its episode ends (and extends its ``terminal_observation`` with the continued features)."""

    def __init__(self, venv, features: str = "valve_residual", decision_frames: int = 10):
        self.n_extra = n_features(features)
        sp = venv.observation_space
        low = np.concatenate([sp.low.reshape(-1), np.full(self.n_extra, -np.inf, np.float32)])
        high = np.concatenate([sp.high.reshape(-1), np.full(self.n_extra, np.inf, np.float32)])
        super().__init__(venv, observation_space=gym.spaces.Box(low, high, dtype=np.float32))
        self.feat = ValveResidualFeatures(venv.num_envs, decision_frames)

    def reset(self):
        obs = self.venv.reset()
        self.feat.reset()
        return np.concatenate([obs, self.feat(obs)], axis=1)

    def step_wait(self):
        obs, rews, dones, infos = self.venv.step_wait()
        idx = np.flatnonzero(dones)
        if len(idx):
            # the finished flights' last observations continue their state ...
            term = np.array(obs, copy=True)
            for i in idx:
                if "terminal_observation" in infos[i]:
                    term[i] = infos[i]["terminal_observation"]
            tf = _features_for(self.feat, term, idx)
            for j, i in enumerate(idx):
                if "terminal_observation" in infos[i]:
                    infos[i]["terminal_observation"] = np.concatenate([infos[i]["terminal_observation"], tf[j]])
                self.feat.reset(i)  # ... and the new flights start afresh
        return np.concatenate([obs, self.feat(obs)], axis=1), rews, dones, infos


def _features_for(feat: ValveResidualFeatures, obs: np.ndarray, idx) -> np.ndarray:
    """Features of ``obs[idx]`` with those plants' states advanced (the others untouched)."""
    sub = ValveResidualFeatures.__new__(ValveResidualFeatures)
    sub.__dict__.update(feat.__dict__)
    sub.n = len(idx)
    sub.models = [feat.models[i] for i in idx]
    sub.unexplained = feat.unexplained[idx]
    sub.count = feat.count[idx]
    out = sub(obs[idx])
    return out
