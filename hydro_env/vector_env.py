"""The natively batched ``VectorEnv``: N plants stepped in one numba call, in parallel over plants.

Same physics, episode code and info (hydro_env.env_core.PlantBatch) as the single env, and the
same results as Gymnasium's ``SyncVectorEnv`` / ``AsyncVectorEnv`` of it for the same seeds, in
either autoreset mode (tests/test_env.py):

* ``AutoresetMode.NEXT_STEP`` (default, Gymnasium's): a flight that ends returns its last
  observation and info; the next ``step`` resets it (its action ignored, reward 0, not done) and
  returns the new flight's first observation and reset info.
* ``AutoresetMode.SAME_STEP`` (hydro_env.sb3): a flight that ends is reset in the same step; its
  last observation and info are in ``infos["final_obs"]`` (an object array, None for the others) /
  ``infos["final_info"]`` (masks ``_final_obs`` / ``_final_info`` and, inside, ``_key``).

Env i of a batch reset with ``seed=s`` follows the single env reset with ``seed=s + i`` exactly.
"""
from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .config import env_config
from .env import OBS_LIMIT, _check_action, check_render_mode, env_spaces
from .env_core import PlantBatch

_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


class ElevatorOMFVectorEnv(VectorEnv):
    """``num_envs`` copies of ``HydroOMF/ElevatorOMF-v0`` in one batch (see ElevatorOMFEnv for spaces,
    rewards, info and arguments: ``config`` and ``**settings`` as there, one config for every env;
    ``max_episode_steps``, passed by ``gymnasium.make_vec``, caps the episode; ``autoreset_mode``
    NEXT_STEP or SAME_STEP, module doc). Reset options: ``scenarios`` and ``damaging``, one per env
    (None: a seeded draw / not known); other keys are ignored."""

    metadata = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 8, max_episode_steps: int | None = None, render_mode: str | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, config=None, **settings):
        if not (isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, (int, np.integer))
                                                  and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in _MODES:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in _MODES]}, got {autoreset_mode!r}")
        self.render_mode = check_render_mode(render_mode)
        self.config = env_config(config, **settings)
        self.autoreset_mode = mode
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.batch = PlantBatch(self.config, self.num_envs, parallel=self.num_envs > 1)
        self.single_observation_space, self.single_action_space = env_spaces(self.config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, 3))
        self._rngs = [None] * self.num_envs
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)  # NEXT_STEP: reset these at the next step
        self.last_final_infos: dict = {}

    def _draw(self, i: int):
        """Env i's next seeded scenario (the same draw as ElevatorOMFEnv.reset: gymnasium seeds
        np_random with the np.random.default_rng-compatible PCG64)."""
        if self._rngs[i] is None:
            self._rngs[i] = np.random.default_rng()
        return self.config.scenario_generator.sample(int(self._rngs[i].integers(0, 2 ** 31 - 1)))

    def _reset_one(self, i: int) -> None:
        self.batch.reset_plant(i, self._draw(i))
        self._steps[i] = 0

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
        options = dict(options or {})
        from .scenarios import as_scenario
        per_env = {}
        for key in ("scenarios", "damaging"):
            v = options.get(key)
            v = [None] * self.num_envs if v is None else list(v)
            if len(v) != self.num_envs:
                raise ValueError(f"options[{key!r}] needs {self.num_envs} entries (one per env), got {len(v)}")
            per_env[key] = v
        # all or nothing: every scenario drawn and checked before the first plant is touched
        rngs = [np.random.default_rng(s) if s is not None else r for s, r in zip(seeds, self._rngs)]
        saved, self._rngs = self._rngs, rngs
        try:
            prepared = [self.batch.prepare(self._draw(i) if sc is None else as_scenario(sc), dmg)
                        for i, (sc, dmg) in enumerate(zip(per_env["scenarios"], per_env["damaging"]))]
        except Exception:
            self._rngs = saved
            raise
        snapshot = self.batch.fork()
        try:
            for i, p in enumerate(prepared):
                self.batch.reset_prepared(i, p)
        except Exception:  # a flight diverging in its first frame: the batch as it was
            vars(self.batch).update(vars(snapshot))
            self._rngs = saved
            raise
        self._steps[:] = 0
        self._autoreset[:] = False
        return self._obs(), self._infos()

    def step(self, actions):
        a = np.asarray(actions)
        if a.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), one of 0 (keep), 1, 2 (passivate "
                             f"actuator 1, 2) per env, got shape {a.shape}")
        if a.dtype == np.bool_ or not np.issubdtype(a.dtype, np.integer) or np.any((a < 0) | (a > 2)):
            acts = np.array([_check_action(v) for v in a.tolist()])  # raises, naming the allowed values
        else:
            acts = a.astype(np.int64)
        pending = np.flatnonzero(self._autoreset)
        if pending.size:  # NEXT_STEP: these start their next flight now; the batch step must not move them
            for i in pending:
                self._reset_one(int(i))
            acts = acts.copy()
            acts[pending] = 0
            kept = self.batch.save_rows(pending)
        rewards, terminated, truncated = self.batch.step(acts)
        self._steps += 1
        if pending.size:
            self.batch.restore_rows(pending, kept)
            self._steps[pending] = 0
            rewards[pending], terminated[pending], truncated[pending] = 0.0, False, False
        if self.max_episode_steps is not None:
            truncated |= (~terminated) & (self._steps >= self.max_episode_steps)
        done = terminated | truncated
        self.last_final_infos = {}
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = done
            return self._obs(), rewards.astype(np.float64), terminated, truncated, self._infos()
        if not done.any():
            return self._obs(), rewards.astype(np.float64), terminated, truncated, self._infos()
        idx = np.flatnonzero(done)
        obs, final = self._obs(), self.batch.info_arrays()
        final_obs = np.full(self.num_envs, None, dtype=object)
        final_info = {}
        for k, v in final.items():
            kept_v = np.zeros_like(v)
            kept_v[idx] = v[idx]
            final_info[k], final_info[f"_{k}"] = kept_v, done.copy()
        final_infos = self.batch.infos()
        for i in idx:
            final_obs[i] = obs[i]
            self.last_final_infos[int(i)] = final_infos[i]
            self._reset_one(int(i))
        infos = self._infos()
        infos.update({"final_obs": final_obs, "_final_obs": done.copy(), "final_info": final_info,
                      "_final_info": done.copy()})
        return self._obs(), rewards.astype(np.float64), terminated, truncated, infos

    def _obs(self):
        return np.clip(self.batch.observations(), -OBS_LIMIT, OBS_LIMIT)

    def _infos(self) -> dict:
        out = self.batch.info_arrays()
        masks = np.ones((len(out), self.num_envs), dtype=bool)  # every env has every key: one block, a row each
        for k, m in zip(list(out), masks):
            out[f"_{k}"] = m
        return out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_frame
        return render_frame(self.batch, 0, self.batch.info(0))

    def close(self, **kwargs):
        pass
