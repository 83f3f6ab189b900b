"""The frozen env config (hydro_env.config.EnvConfig): checked once, frozen, round trips, and one
config drives the single env, the native batch and the SB3 adapter alike."""
import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

import hydro_env
from hydro_env import ENV_ID
from hydro_env.config import EnvConfig, RewardConfig, env_config
from hydro_env.env import ElevatorOMFEnv, env_spaces
from hydro_env.env_core import PlantBatch
from hydro_env.scenarios import ScenarioGenerator
from hydro_env.vector_env import ElevatorOMFVectorEnv

SHORT = ScenarioGenerator(duration_s=1.0, segment_duration_range_s=(0.2, 0.8))
# flights of 25 steps of 4 frames: several autoresets in a short run
TINY = ScenarioGenerator(duration_s=0.2, segment_duration_range_s=(0.1, 0.2), healthy_fraction=0.5,
                         onset_fraction_range=(0.0, 0.3), gust_duration_range_s=(0.1, 0.2))
CONFIG = EnvConfig(decision_frames=4, window_frames=7, exposure_s=5.0, scenario_generator=TINY,
                   reward=RewardConfig(damage_weight=2.0, false_passivation_penalty=0.5))

# (setting, bad value, what the message must say: the setting's name and its allowed range)
BAD = [
    ("decision_frames", 0, r"decision_frames must be an integer in \[1, 5000\], got 0"),
    ("decision_frames", 5001, r"decision_frames must be an integer in \[1, 5000\]"),
    ("decision_frames", True, r"decision_frames must be an integer in \[1, 5000\], got True"),
    ("window_frames", 1.5, r"window_frames must be an integer in \[1, 5000\], got 1.5"),
    ("exposure_s", -1.0, r"exposure_s = -1.0 is outside the allowed range \(0.0, 3600.0\]"),
    ("exposure_s", 0.0, r"exposure_s = 0.0 is outside the allowed range \(0.0, 3600.0\]"),
    ("exposure_s", float("inf"), r"exposure_s must be a finite number in \(0.0, 3600.0\]"),
    ("exposure_s", "10", r"exposure_s must be a finite number in \(0.0, 3600.0\]"),
    ("parameter_set_name", "nope", r"parameter_set_name: unknown parameter set 'nope'; allowed: \['calibrated_force"),
    ("scenario_generator", 3, r"scenario_generator must be a hydro_env.scenarios.ScenarioGenerator or ScenarioMixture, "
                              r"or a mapping"),
    ("scenario_generator", {"duration": 1.0}, r"scenario_generator: unknown field 'duration'; allowed fields"),
    ("reward", {"damage_weight": -1.0}, r"reward.damage_weight = -1.0 is outside the allowed range \[0.0, inf\]"),
    ("reward", {"damage": 1.0}, r"reward: unknown field 'damage'; allowed fields: \['damage_weight'"),
    ("reward", [1.0], r"reward must be a hydro_env.config.RewardConfig or a mapping"),
]


@pytest.mark.parametrize("name, value, match", BAD, ids=[f"{n}={v!r}" for n, v, _m in BAD])
def test_a_bad_setting_names_itself_and_its_range_before_anything_is_built(name, value, match, monkeypatch):
    built = []
    real = PlantBatch.__init__
    monkeypatch.setattr(PlantBatch, "__init__", lambda self, *a, **k: (built.append(1), real(self, *a, **k))[1])
    for make in (lambda: EnvConfig(**{name: value}), lambda: CONFIG.replace(**{name: value}),
                 lambda: EnvConfig.from_dict(dict(CONFIG.to_dict(), **{name: value})),
                 lambda: ElevatorOMFEnv(**{name: value}), lambda: ElevatorOMFEnv(config=CONFIG, **{name: value}),
                 lambda: ElevatorOMFVectorEnv(num_envs=2, **{name: value}),
                 lambda: gym.make(ENV_ID, **{name: value})):
        with pytest.raises(ValueError, match=match):
            make()
    assert built == []  # checked before any plant exists
    assert CONFIG.decision_frames == 4 and CONFIG.reward.damage_weight == 2.0  # the config replaced is intact
    ElevatorOMFEnv(config=CONFIG)  # the check itself is not what refuses
    assert built == [1]


def test_unknown_settings_and_bad_batches_are_refused():
    for make in (lambda: EnvConfig.from_dict({"decison_frames": 5}), lambda: CONFIG.replace(decison_frames=5),
                 lambda: ElevatorOMFEnv(decison_frames=5), lambda: ElevatorOMFVectorEnv(num_envs=1, decison_frames=5)):
        with pytest.raises(ValueError, match=r"EnvConfig: unknown setting 'decison_frames'; allowed settings: \['decision_frames'"):
            make()
    for bad in (None, [1], "x"):
        with pytest.raises(ValueError, match="config must be a hydro_env.config.EnvConfig"):
            PlantBatch(bad)
    with pytest.raises(ValueError, match="an EnvConfig needs a mapping"):
        EnvConfig.from_dict([("decision_frames", 5)])
    with pytest.raises(ValueError, match="config must be a hydro_env.config.EnvConfig or a mapping"):
        ElevatorOMFEnv(config=5)
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, 1000000\], got 0"):
        PlantBatch(CONFIG, 0)
    with pytest.raises(ValueError, match="parallel must be a bool"):
        PlantBatch(CONFIG, 2, parallel="yes")
    with pytest.raises(ValueError, match="render_mode"):
        ElevatorOMFVectorEnv(num_envs=2, render_mode="human")


def test_the_config_is_frozen_and_replace_checks_again():
    cfg = EnvConfig()
    for f in dataclasses.fields(EnvConfig):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(cfg, f.name, getattr(cfg, f.name))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.reward.damage_weight = 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.scenario_generator.duration_s = 1.0
    env = ElevatorOMFEnv(config=cfg)
    with pytest.raises(AttributeError):
        env.decision_frames = 3  # the env's settings are the config's, read only
    new = cfg.replace(decision_frames=5, reward={"damage_weight": 3.0})
    assert (new.decision_frames, new.reward, cfg.decision_frames) == (5, RewardConfig(damage_weight=3.0), 10)
    assert new != cfg and hash(cfg) == hash(EnvConfig()) and cfg == EnvConfig()
    # values normalised on construction: numpy and int inputs give the same config as Python ones
    assert EnvConfig(decision_frames=np.int64(5), exposure_s=10, reward={"damage_weight": 2}) \
        == EnvConfig(decision_frames=5, exposure_s=10.0, reward=RewardConfig(damage_weight=2.0))
    assert type(EnvConfig(decision_frames=np.int64(5)).decision_frames) is int


def test_dict_and_json_round_trip():
    for cfg in (EnvConfig(), CONFIG, CONFIG.replace(parameter_set_name="thesis_force_fight",
                                                    scenario_generator=ScenarioGenerator(lanes=(2,), noise={
                                                        "lvdt_noise_in": 0.0}))):
        d = cfg.to_dict()
        assert json.loads(json.dumps(d)) == d  # plain JSON types only
        assert EnvConfig.from_dict(d) == cfg and EnvConfig.from_json(cfg.to_json()) == cfg
        assert EnvConfig.from_dict(json.loads(json.dumps(d))) == cfg
        assert env_config(d) == cfg and env_config(cfg) is cfg
    assert sorted(CONFIG.to_dict()) == [f.name for f in sorted(dataclasses.fields(EnvConfig), key=lambda f: f.name)]
    assert CONFIG.to_dict()["reward"] == {"damage_weight": 2.0, "false_passivation_penalty": 0.5,
                                          "structure_penalty": 1.0, "surface_lost_penalty": 1.0}
    # keyword settings build the config, and replace the given config's own
    assert ElevatorOMFEnv(decision_frames=4, window_frames=7, exposure_s=5.0, scenario_generator=TINY,
                          reward={"damage_weight": 2.0, "false_passivation_penalty": 0.5}).config == CONFIG
    assert ElevatorOMFEnv(config=CONFIG, window_frames=3).config == CONFIG.replace(window_frames=3)
    assert ElevatorOMFEnv(config=CONFIG.to_dict()).config == CONFIG


@pytest.mark.parametrize("kwargs", [{"config": CONFIG}, {"config": CONFIG.to_dict()},
                                    {"decision_frames": 4, "window_frames": 7, "exposure_s": 5.0,
                                     "scenario_generator": TINY, "reward": {"damage_weight": 2.0,
                                                                            "false_passivation_penalty": 0.5}}],
                         ids=["config", "config_dict", "settings"])
def test_gymnasium_spec_round_trip(kwargs):
    env = gym.make(ENV_ID, **kwargs)
    env2 = gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert env.unwrapped.config == env2.unwrapped.config == CONFIG
    assert env2.observation_space == env_spaces(CONFIG)[0] and env2.observation_space.shape == (7 * 9,)
    o1, i1 = env.reset(seed=3)
    o2, i2 = env2.reset(seed=3)
    assert np.array_equal(o1, o2) and i1 == i2
    for _ in range(5):
        s1, s2 = env.step(1), env2.step(1)
        assert np.array_equal(s1[0], s2[0]) and s1[1:] == s2[1:]
    vec = gym.make_vec(ENV_ID, num_envs=2, **kwargs)
    assert vec.config == CONFIG and vec.single_observation_space == env_spaces(CONFIG)[0]


def _single_env_as_a_vector(cfg, seed, actions, same_step):
    """What env i of a vector of ``cfg`` reset with ``seed`` must give, flown by the single env
    (reset with seed + i, then unseeded at each end): per step (obs, reward, terminated,
    truncated, info, final obs, final info). NEXT_STEP: a finished flight resets at the next step
    (reward 0, not done); SAME_STEP: in the same step, its last obs and info kept as the final ones."""
    env = ElevatorOMFEnv(config=cfg)
    out = []
    for i in range(actions.shape[1]):
        obs, info = env.reset(seed=seed + i)
        steps, pending = [(obs, 0.0, False, False, info, None, None)], False
        for a in actions[:, i]:
            if pending:
                obs, info = env.reset()
                steps.append((obs, 0.0, False, False, info, None, None))
                pending = False
                continue
            obs, r, term, trunc, info = env.step(int(a))
            final_obs = final_info = None
            if same_step and (term or trunc):
                final_obs, final_info = obs, info
                obs, info = env.reset()
            steps.append((obs, r, term, trunc, info, final_obs, final_info))
            pending = not same_step and (term or trunc)
        out.append(steps)
    return out


def test_single_env_native_batch_and_sb3_adapter_of_one_config_fly_the_same():
    """Same config, same seeds, same random actions: the native batch and the SB3 adapter
    reproduce the single env bit for bit (observations, rewards, ends, infos) through autoresets;
    their infos all come from PlantBatch's one info table."""
    pytest.importorskip("stable_baselines3")
    from hydro_env.sb3 import SB3VecEnv
    n, steps, seed = 3, 60, 11
    rng = np.random.default_rng(0)
    actions = np.where(rng.random((steps, n)) < 0.03, rng.integers(1, 3, (steps, n)), 0)
    shape = env_spaces(CONFIG)[0].shape
    assert shape == (7 * 9,)

    # the native batch, NEXT_STEP (Gymnasium's default)
    ref = _single_env_as_a_vector(CONFIG, seed, actions, same_step=False)
    assert sum(s[2] or s[3] for f in ref for s in f) >= 2 * n  # several autoresets each
    assert {s[4]["omf_present"] for f in ref for s in f} == {True, False}
    venv = ElevatorOMFVectorEnv(num_envs=n, config=CONFIG)
    assert venv.config is CONFIG and venv.single_observation_space.shape == shape
    got = [venv.reset(seed=seed)] + [venv.step(a) for a in actions]
    for t, g in enumerate(got):
        obs, infos = g[0], g[-1]
        for i in range(n):
            o, r, te, tr, inf, _fo, _fi = ref[i][t]
            assert np.array_equal(obs[i], o) and {k: infos[k][i].item() for k, _t in hydro_env.INFO_KEYS} == inf
            if t:
                assert (g[1][i], g[2][i], g[3][i]) == (r, te, tr), (t, i)
    # the batch's three views of its one info table agree: per plant, all plants, arrays
    arrays, per_env = venv.batch.info_arrays(), venv.batch.infos()
    assert per_env == [venv.batch.info(i) for i in range(n)]
    assert per_env == [{k: arrays[k][i].item() for k, _t in hydro_env.INFO_KEYS} for i in range(n)]

    # the SB3 adapter (SAME_STEP): terminal_observation and the last info of a finished flight
    ref = _single_env_as_a_vector(CONFIG, seed, actions, same_step=True)
    sb3 = SB3VecEnv(num_envs=n, seed=seed, config=CONFIG)
    assert sb3.observation_space.shape == shape and sb3.get_attr("config") == [CONFIG] * n
    obs = sb3.reset()
    for i in range(n):
        assert np.array_equal(obs[i], ref[i][0][0]) and sb3.reset_infos[i] == ref[i][0][4]
    for t in range(steps):
        sb3.step_async(actions[t])
        obs, rew, dones, infos = sb3.step_wait()
        for i in range(n):
            o, r, te, tr, inf, final_obs, final_info = ref[i][t + 1]
            assert np.array_equal(obs[i], o) and rew[i] == np.float32(r) and dones[i] == (te or tr)
            info = dict(infos[i])
            if te or tr:
                assert np.array_equal(info.pop("terminal_observation"), final_obs)
                assert info.pop("TimeLimit.truncated") == (tr and not te)
                assert info == final_info
            else:
                assert info == inf
