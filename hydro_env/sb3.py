"""Stable-Baselines3 ``VecEnv`` adapter over the native batch (SB3 cannot take a gymnasium VectorEnv).

>>> from hydro_env.sb3 import SB3VecEnv          # doctest: +SKIP
>>> venv = SB3VecEnv(num_envs=16)               # doctest: +SKIP

``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` drive SB3's
bootstrapping; wrap with ``VecMonitor`` for episode statistics. Needs the ``train`` extra.
"""
from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector_env import ElevatorOMFVectorEnv


class SB3VecEnv(VecEnv):
    """``num_envs`` envs of one config (``config`` and ``**env_kwargs`` as ElevatorOMFEnv's) in the
    native batch; ``get_attr`` / ``set_attr`` / ``env_method`` reach the native batch
    (``config``, ``batch``, ``render_mode``, ``render()``, ...), the same object for every index."""

    def __init__(self, num_envs: int = 8, seed: int | None = None, **env_kwargs):
        # SAME_STEP: SB3 expects the next flight's first observation with the last one's terminal_observation
        self.venv = ElevatorOMFVectorEnv(num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._seed = seed
        self._actions = None
        self.render_mode = self.venv.render_mode

    def reset(self):
        obs, _infos = self.venv.reset(seed=self._seed)
        self._seed = None  # later resets continue each env's random stream
        self.reset_infos = self.venv.batch.infos()
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        dones = terminated | truncated
        out = self.venv.batch.infos()  # = infos, one dict per env
        final = self.venv.last_final_infos
        for i in np.flatnonzero(dones):
            info = out[i] = final[int(i)]
            info["terminal_observation"] = infos["final_obs"][i]
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, out

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def close(self):
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._indices(indices)]

    def get_images(self):
        return [self.venv.render()]

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
