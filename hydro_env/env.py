"""``HydroOMF/ElevatorOMF-v0``: detect and passivate an oscillating actuator before the fatigue budget is spent."""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .env_core import FEATURES, N_FEATURES, PlantBatch, RewardConfig
from .params import parameter_set
from .scenarios import Scenario, ScenarioGenerator, as_scenario

OBS_LIMIT = 10.0


def _check_int(name, value, lo, hi):
    if not (isinstance(value, (int, np.integer)) and lo <= value <= hi):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")


class ElevatorOMFEnv(gym.Env):
    """Twin electro-hydraulic actuators on one elevator (Constantino, ITA 2010); one of them may
    develop an Oscillatory Malfunction (OMF). The agent is the flight-control computer's monitor: it
    sees what the computer sees at its 500 Hz frame and may passivate either actuator (mode-select
    valve to damped, latched) before the cyclic force-fight spends the structure's fatigue budget,
    without ever tripping a healthy actuator.

    ## Action Space

    ``Discrete(3)``, applied at the start of the decision period and latched:

    | action | meaning |
    |---|---|
    | 0 | keep both actuators active |
    | 1 | passivate actuator 1 |
    | 2 | passivate actuator 2 |

    ## Observation Space

    ``Box(-10, 10, (window_frames * 9,), float32)``: the last ``window_frames`` computer frames
    (oldest first), each with these features scaled by fixed physical ranges:

    | index | feature | scale |
    |---|---|---|
    | 0, 1 | LVDT ram position of actuator 1, 2 (ADC sample) | 2 in |
    | 2, 3 | chamber pressure difference P1 - P2 of actuator 1, 2 | 3000 psi |
    | 4, 5 | servo current the computer commands to actuator 1, 2 | 8 mA |
    | 6 | surface command after the rate limiter | 25 deg |
    | 7, 8 | mode of actuator 1, 2 (1 = passivated) | 1 |

    Sensor noise and quantisation come from the scenario.

    ## Rewards

    In units of the exposure budget B (the thesis's 10 % of fatigue life per 1-hour flight with a
    scatter factor of 4, pro-rated to ``exposure_s``): ``-damage_weight * dD/B`` per step (the Miner
    damage of the worst of the four rupture points, rod and lug of each actuator), ``-false_passivation_penalty``
    when a healthy actuator is passivated, ``-structure_penalty`` when the budget is spent and
    ``-surface_lost_penalty`` when both actuators are passivated. Every term is in ``info["reward_terms"]``.

    ## Starting State

    A scenario (seeded by ``reset(seed=...)`` or given as ``options={"scenario": ...}``): a flight
    command (holds, steps, ramps, doublets, sine sweeps), a hinge-moment profile, per-actuator
    tolerances drawn around the thesis set, sensor noise, and either no failure or one OMF (type,
    lane, onset, frequency log-uniform 0.1 .. 100 Hz, amplitude, waveform). The plant starts at rest
    at neutral (Load_Parameters.m initial pressures) and runs one computer frame before the first
    observation.

    ## Episode End

    Terminated when the fatigue budget is spent (structure) or both actuators are passivated
    (surface lost); truncated at the end of the scenario's flight (the env truncates itself).

    ## Arguments

    | argument | default | meaning |
    |---|---|---|
    | ``decision_frames`` | 10 | computer frames (2 ms) per step |
    | ``window_frames`` | 10 | frames in the observation |
    | ``exposure_s`` | 10.0 | exposure window the flight budget is pro-rated to |
    | ``parameter_set_name`` | ``"calibrated_nominal"`` | base plant parameters (hydro_env.params.parameter_set) |
    | ``scenario_generator`` | ``ScenarioGenerator()`` | the scenario distribution |
    | ``reward`` | ``RewardConfig()`` | reward weights (or a dict of them) |
    | ``render_mode`` | None | ``"rgb_array"`` |

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, decision_frames: int = 10, window_frames: int = 10, exposure_s: float = 10.0,
                 parameter_set_name: str = "calibrated_nominal", scenario_generator: ScenarioGenerator | None = None,
                 reward: RewardConfig | dict | None = None, render_mode: str | None = None, _n: int = 1,
                 _parallel: bool = False):
        _check_int("decision_frames", decision_frames, 1, 5000)
        _check_int("window_frames", window_frames, 1, 5000)
        if not (isinstance(exposure_s, (int, float)) and math.isfinite(exposure_s) and exposure_s > 0):
            raise ValueError(f"exposure_s must be a finite number > 0, got {exposure_s!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if isinstance(reward, dict):
            reward = RewardConfig(**reward)
        self.reward_config = reward or RewardConfig()
        self.generator = scenario_generator or ScenarioGenerator()
        if not isinstance(self.generator, ScenarioGenerator):
            raise ValueError("scenario_generator must be a hydro_env.scenarios.ScenarioGenerator")
        self.render_mode = render_mode
        self.decision_frames = decision_frames
        self.window_frames = window_frames
        self.batch = PlantBatch(_n, parameter_set(parameter_set_name), decision_frames, window_frames, exposure_s,
                                self.reward_config, _parallel)
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (window_frames * N_FEATURES,), np.float32)
        self.action_space = spaces.Discrete(3)
        self.feature_names = FEATURES
        self._last_info: dict[str, Any] = {}

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scenario = self._scenario(options)
        self.batch.reset_plant(0, scenario)
        self._last_info = self.batch.info(0)
        return self._obs(0), dict(self._last_info)

    def step(self, action):
        a = _check_action(action)
        rewards, terminated, truncated = self.batch.step(np.array([a]))
        info = self.batch.info(0)
        self._last_info = info
        return self._obs(0), float(rewards[0]), bool(terminated[0]), bool(truncated[0]), info

    def fork(self) -> "ElevatorOMFEnv":
        """An independent copy of this env in its current state: both step on alone and give what
        this env alone would have given (the benchmark branches one flight into every monitor's)."""
        import copy
        new = copy.copy(self)
        new.batch = self.batch.fork()
        new._last_info = dict(self._last_info)
        if getattr(self, "_np_random", None) is not None:
            new._np_random = copy.deepcopy(self._np_random)
        return new

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_frame
        return render_frame(self.batch, 0, self._last_info)

    # ------------------------------------------------------------------ helpers
    def _scenario(self, options) -> Scenario:
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; allowed: ['scenario']")
        if "scenario" in options and options["scenario"] is not None:
            return as_scenario(options["scenario"])
        return self.generator.sample(int(self.np_random.integers(0, 2 ** 31 - 1)))

    def _obs(self, i: int) -> np.ndarray:
        return np.clip(self.batch.observation(i), -OBS_LIMIT, OBS_LIMIT)


def _check_action(action) -> int:
    """A single integer action in {0, 1, 2}; anything else raises a ValueError saying what is allowed."""
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool) and 0 <= action <= 2:
        return int(action)  # the common case, without numpy's overhead
    a = np.asarray(action)
    if a.size != 1 or not (np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_):
        raise ValueError(f"action must be one integer in {{0, 1, 2}} (keep, passivate actuator 1, passivate "
                         f"actuator 2), got {action!r}")
    v = int(a.reshape(-1)[0])
    if v not in (0, 1, 2):
        raise ValueError(f"action must be 0 (keep), 1 (passivate actuator 1) or 2 (passivate actuator 2), got {v}")
    return v
