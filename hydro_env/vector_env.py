"""The natively batched ``VectorEnv``: N plants stepped in one numba call, in parallel over plants.

Same physics and episode code as the single env (hydro_env.env_core.PlantBatch). Autoreset mode
SAME_STEP: an episode that ends is reset in the same step; its last observation and info are in
``infos["final_obs"]`` / ``infos["final_info"]`` (masks ``_final_obs`` / ``_final_info``). Env i of
a batch reset with ``seed=s`` follows the single env reset with ``seed=s + i`` exactly.
"""
from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import OBS_LIMIT, ElevatorOMFEnv, _check_action


class ElevatorOMFVectorEnv(VectorEnv):
    """``num_envs`` copies of ``HydroOMF/ElevatorOMF-v0`` in one batch (see ElevatorOMFEnv for spaces,
    rewards and arguments; ``max_episode_steps``, passed by ``gymnasium.make_vec``, caps the episode)."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 8, max_episode_steps: int | None = None, render_mode: str | None = None,
                 **kwargs):
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, (int, np.integer))
                                                  and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        # one template env owns the batch; its spaces and settings are the single env's
        self._env = ElevatorOMFEnv(render_mode=render_mode, _n=self.num_envs, _parallel=self.num_envs > 1, **kwargs)
        self.batch = self._env.batch
        self.single_observation_space = self._env.observation_space
        self.single_action_space = self._env.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, 3))
        self._rngs = [None] * self.num_envs
        self._steps = np.zeros(self.num_envs, dtype=np.int64)

    def _reset_one(self, i: int, seed=None, scenario=None):
        if seed is not None:
            self._rngs[i] = np.random.default_rng(seed)
        elif self._rngs[i] is None:
            self._rngs[i] = np.random.default_rng()
        if scenario is None:
            # the same draw as ElevatorOMFEnv.reset: gymnasium seeds np_random with np.random.default_rng-compatible PCG64
            scenario = self._env.generator.sample(int(self._rngs[i].integers(0, 2 ** 31 - 1)))
        self.batch.reset_plant(i, scenario)
        self._steps[i] = 0

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenarios"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: ['scenarios'] (one per env)")
        scenarios = options.get("scenarios") or [None] * self.num_envs
        if len(scenarios) != self.num_envs:
            raise ValueError(f"options['scenarios'] needs {self.num_envs} scenarios, got {len(scenarios)}")
        from .scenarios import as_scenario
        for i in range(self.num_envs):
            sc = None if scenarios[i] is None else as_scenario(scenarios[i])
            self._reset_one(i, seeds[i], sc)
        return self._obs(), self._infos()

    def step(self, actions):
        a = np.asarray(actions)
        if a.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), got {a.shape}")
        if not np.issubdtype(a.dtype, np.integer) or np.any((a < 0) | (a > 2)):
            acts = np.array([_check_action(v) for v in a])  # raises with the allowed values
        else:
            acts = a.astype(np.int64)
        rewards, terminated, truncated = self.batch.step(acts)
        self._steps += 1
        if self.max_episode_steps is not None:
            truncated |= (~terminated) & (self._steps >= self.max_episode_steps)
        obs = self._obs()
        done = terminated | truncated
        out_infos = self._infos()
        if done.any():
            final_obs = np.zeros_like(obs)
            final_obs[done] = obs[done]
            out_infos["final_obs"] = final_obs
            out_infos["_final_obs"] = done.copy()
            out_infos["final_info"] = self._infos()
            out_infos["_final_info"] = done.copy()
            self.last_final_infos = {int(i): self.batch.info(int(i)) for i in np.flatnonzero(done)}
            for i in np.flatnonzero(done):
                self._reset_one(int(i))
            obs = self._obs()
        else:
            self.last_final_infos = {}
        return obs, rewards.astype(np.float64), terminated, truncated, out_infos

    def _obs(self):
        return np.clip(self.batch.observations(), -OBS_LIMIT, OBS_LIMIT)

    def _infos(self) -> dict:
        out = self.batch.info_arrays()
        for k in list(out):
            out[f"_{k}"] = np.ones(self.num_envs, dtype=bool)
        return out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_frame
        return render_frame(self.batch, 0, self.batch.info(0))

    def close(self, **kwargs):
        pass
