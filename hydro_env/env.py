"""``HydroOMF/ElevatorOMF-v0``: detect and passivate an oscillating actuator before the fatigue budget is spent."""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .config import EnvConfig, env_config
from .env_core import FEATURES, N_FEATURES, PlantBatch
from .scenarios import FRAME_PERIOD_S, Scenario, as_scenario

OBS_LIMIT = 10.0
RESET_OPTIONS = ("scenario", "damaging")
RENDER_MODES = (None, "rgb_array")


def flight_steps(duration_s: float, decision_frames: int = 10, frame_period_s: float = FRAME_PERIOD_S) -> int:
    """Steps of a flight of ``duration_s``: the env truncates at the first step that reaches its
    last frame (the first observation follows frame 1). The registration's ``max_episode_steps``
    is this for the default generator (10 s / 20 ms = 500 steps)."""
    n_frames = int(round(duration_s / frame_period_s))
    return max(1, math.ceil((n_frames - 1) / decision_frames))


def env_spaces(config: EnvConfig) -> tuple[spaces.Box, spaces.Discrete]:
    """One env's observation and action spaces under ``config``: the single env's, and the native
    batch's ``single_observation_space`` / ``single_action_space``."""
    return (spaces.Box(-OBS_LIMIT, OBS_LIMIT, (config.window_frames * N_FEATURES,), np.float32),
            spaces.Discrete(3))


def check_render_mode(render_mode):
    if render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {list(RENDER_MODES)}, got {render_mode!r}")
    return render_mode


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
    ``-surface_lost_penalty`` when both actuators are passivated. Each term is in the info (``reward_damage``, ...).

    ## Starting State

    A scenario (seeded by ``reset(seed=...)`` or given as ``options={"scenario": ...}``): a flight
    command (holds, steps, ramps, doublets, sine sweeps), a hinge-moment profile, per-actuator
    tolerances drawn around the thesis set, sensor noise, and either no failure or one OMF (type,
    lane, onset, frequency log-uniform 0.1 .. 100 Hz, amplitude, waveform). The plant starts at rest
    at neutral (Load_Parameters.m initial pressures) and runs one computer frame before the first
    observation.

    ## Episode End

    Terminated when the fatigue budget is spent (structure) or both actuators are passivated
    (surface lost); truncated at the end of the scenario's flight (the env truncates itself, at
    the same step as the registration's ``TimeLimit``: ``max_episode_steps`` = 500 = 10 s / 20 ms
    for the default generator; ``flight_steps()``). A plant whose state diverges (non-finite or
    outside its physical range; no default scenario does) ends its flight there: truncated, reward
    0, the observation of the step before, ``info["diverged"]`` set and ``info["diverged_state"]``
    naming the state (``hydro_env.STATE_NAMES``). In a batch only that flight ends.

    ## Info

    The same keys at every step (and at reset) of every flight, each a bool, int or float (in a
    vector env an array of them): numpy stacks them, Minari stores them. A healthy flight has the
    "no OMF" values (lane 0, kind 0, onset +inf, frequency and amplitude 0); times of what has not
    happened are +inf (no NaN: infos compare equal). ``hydro_env.INFO_KEYS`` lists keys and types.

    | key | type | meaning |
    |---|---|---|
    | ``time_s`` | float | flight time at the end of the step (s) |
    | ``budget`` | float | the exposure budget B (Miner damage) |
    | ``budget_used`` | float | Miner damage of the worst rupture point so far / B (1 = spent) |
    | ``damage_rate_per_s`` | float | Miner damage of the worst point spent in this step, per second |
    | ``damage_rod_1`` .. ``damage_lug_2`` | float | Miner damage of rod and lug of actuator 1, 2 |
    | ``reward_damage`` .. ``reward_surface_lost`` | float | the step's reward terms (sum = reward) |
    | ``passivated_1``, ``passivated_2`` | bool | actuator 1, 2 passivated (latched) |
    | ``detection_time_s`` | float | time the failed actuator was passivated after the onset; +inf before |
    | ``correct_isolation`` | bool | the failed actuator passivated and the healthy one not (False if healthy) |
    | ``omf_present`` | bool | the flight has an OMF |
    | ``omf_active`` | bool | label: the OMF is active at this step (``time_s >= omf_onset_s``) |
    | ``omf_lane`` | int | label: the failed actuator, 1 or 2; 0 = none |
    | ``omf_kind`` | int | label: ``hydro_env.OMF_KIND_NAMES[code]``; 0 = ``"none"`` |
    | ``omf_onset_s`` | float | label: the OMF's onset (s); +inf if healthy |
    | ``omf_frequency_hz`` | float | label: the OMF's frequency; 0 if healthy |
    | ``omf_amplitude`` | float | label: the OMF's amplitude (mA electrical, in LVDT); 0 if healthy |
    | ``damaging`` | int | label: the flight spends the budget if nobody passivates: 1 yes, 0 no, -1 not known (yet) |
    | ``diverged`` | bool | the plant diverged in this step (the flight ends, truncated) |
    | ``diverged_state`` | int | index into ``hydro_env.STATE_NAMES`` of the state that diverged; -1 none |
    | ``scenario_seed`` | int | the scenario's seed |

    ``damaging`` is 0 for a healthy flight. For an OMF flight it becomes known when a flight nobody
    passivated spends its budget (1) or reaches its end (0), or from the start when the caller
    passes it: ``reset(options={"scenario": sc, "damaging": True})`` (the dataset recorder flies the
    "keep" reference first, evaluate/benchmark/datasets.py).

    ## Reset Options

    ``scenario`` (a Scenario, its dict or JSON) flies that scenario instead of a seeded draw;
    ``damaging`` (bool or -1/0/1) the label above. Other keys are ignored, as Gymnasium's own envs
    do (with a one-time warning, except Minari's ``minari_*`` keys).

    ## Arguments

    ``ElevatorOMFEnv(config=None, render_mode=None, **settings)``: ``config`` is a
    ``hydro_env.config.EnvConfig`` (frozen, checked when built; or a mapping of its settings; None =
    the defaults) and ``settings``, the same names as keyword arguments, replace its own:
    ``ElevatorOMFEnv(decision_frames=5, reward={"damage_weight": 2.0})`` is
    ``ElevatorOMFEnv(config=EnvConfig(decision_frames=5, reward=RewardConfig(damage_weight=2.0)))``.
    The env keeps it as ``env.config``; the native batch and the SB3 adapter take the same.

    | setting | default | allowed | meaning |
    |---|---|---|---|
    | ``decision_frames`` | 10 | 1 .. 5000 | computer frames (2 ms) per step |
    | ``window_frames`` | 10 | 1 .. 5000 | frames in the observation |
    | ``exposure_s`` | 10.0 | (0, 3600] | exposure window (s) the flight budget is pro-rated to |
    | ``parameter_set_name`` | ``"calibrated_nominal"`` | ``hydro_env.params.PARAMETER_SETS`` | base plant parameters |
    | ``scenario_generator`` | ``ScenarioGenerator()`` | its fields | the scenario distribution: a ``ScenarioGenerator``, a ``ScenarioMixture`` of several, or a mapping of its fields |
    | ``reward`` | ``RewardConfig()`` | its fields, each >= 0 | reward weights (or a mapping of them) |

    A bad value raises a ValueError naming the setting and its allowed range before anything is
    built. ``render_mode`` (None or ``"rgb_array"``) is not a setting: it changes no number.
    The mappings make ``env.spec`` -> ``to_json()`` -> ``gym.make`` give the same env.

    ## Version History

    * v0: initial release; flat info with labels, ``max_episode_steps`` registered.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}
    feature_names = FEATURES

    def __init__(self, config: EnvConfig | Mapping[str, Any] | None = None, render_mode: str | None = None,
                 **settings):
        self.render_mode = check_render_mode(render_mode)
        self.config = env_config(config, **settings)
        self.batch = PlantBatch(self.config)
        self.observation_space, self.action_space = env_spaces(self.config)
        self._last_info: dict[str, Any] = {}
        self._warned_options: set = set()

    # the settings most used, read from the config
    decision_frames = property(lambda self: self.config.decision_frames)
    window_frames = property(lambda self: self.config.window_frames)
    generator = property(lambda self: self.config.scenario_generator)
    reward_config = property(lambda self: self.config.reward)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scenario, damaging = self._scenario(options)
        self.batch.reset_plant(0, scenario, damaging)
        self._check_time_limit(scenario)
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

    def outcome(self) -> dict:
        """The flight so far as an outcome record (hydro_env.outcome): detection, early, wrong-lane
        or false passivation, detection time, budget used, time flown."""
        return self.batch.outcome(0)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_frame
        return render_frame(self.batch, 0, self._last_info)

    # ------------------------------------------------------------------ helpers
    def _scenario(self, options) -> tuple[Scenario, Any]:
        """The flight to fly and its "damaging" label (None: the env works it out) from the reset options."""
        options = self._known_options(options)
        sc = options.get("scenario")
        if sc is not None:
            return as_scenario(sc), options.get("damaging")
        scenario = self.generator.sample(int(self.np_random.integers(0, 2 ** 31 - 1)))
        return scenario, options.get("damaging")

    def _known_options(self, options) -> dict:
        """``options`` restricted to RESET_OPTIONS; other keys are ignored (Gymnasium's envs ignore
        what they do not use), with a one-time warning for keys that are not Minari's."""
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
        unknown = sorted(str(k) for k in options if k not in RESET_OPTIONS and not str(k).startswith("minari_"))
        new = [k for k in unknown if k not in self._warned_options]
        if new:
            self._warned_options.update(new)
            gym.logger.warn(f"reset option(s) {new} ignored; this env uses {list(RESET_OPTIONS)}")
        return {k: v for k, v in options.items() if k in RESET_OPTIONS}

    def _check_time_limit(self, scenario: Scenario) -> None:
        """Warn once if a TimeLimit from the spec would cut this flight before its end."""
        limit = getattr(self.spec, "max_episode_steps", None) if self.spec is not None else None
        need = flight_steps(scenario.duration_s, self.decision_frames, self.batch.frame_s)
        if limit is not None and need > limit and "_time_limit" not in self._warned_options:
            self._warned_options.add("_time_limit")
            gym.logger.warn(f"a flight of {scenario.duration_s} s needs {need} steps but max_episode_steps = {limit} "
                            f"truncates it earlier; pass gym.make(..., max_episode_steps={need}) or more")

    def _obs(self, i: int) -> np.ndarray:
        return np.clip(self.batch.observation(i), -OBS_LIMIT, OBS_LIMIT)


def _check_action(action) -> int:
    """A single integer action in {0, 1, 2} (a Python or numpy integer, or a 0-d integer array; not a
    bool); anything else raises a ValueError saying what is allowed."""
    if isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)) and 0 <= action <= 2:
        return int(action)  # the common case, without numpy's overhead
    allowed = "0 (keep), 1 (passivate actuator 1) or 2 (passivate actuator 2)"
    a = np.asarray(action) if isinstance(action, np.ndarray) else None
    if a is None or a.ndim != 0 or not np.issubdtype(a.dtype, np.integer):
        if isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)):
            raise ValueError(f"action must be {allowed}, got {int(action)}")
        raise ValueError(f"action must be one integer, {allowed} (not a bool, a float or an array of shape "
                         f"other than ()), got {action!r}")
    v = int(a)
    if v not in (0, 1, 2):
        raise ValueError(f"action must be {allowed}, got {v}")
    return v
