"""The Gymnasium environments: API checks, registration, batching, determinism, bad inputs."""
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import hydro_env
from hydro_env import ENV_ID
from hydro_env.env import ElevatorOMFEnv
from hydro_env.scenarios import Scenario, ScenarioGenerator
from hydro_env.vector_env import ElevatorOMFVectorEnv

SHORT = ScenarioGenerator(duration_s=1.0, segment_duration_range_s=(0.2, 0.8))


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env
    env = ElevatorOMFEnv(scenario_generator=SHORT)
    check_env(env)


def test_sb3_check_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env
    check_env(ElevatorOMFEnv(scenario_generator=SHORT), warn=True)


def test_registration_in_a_fresh_interpreter():
    code = ("import gymnasium; env = gymnasium.make('hydro_env:HydroOMF/ElevatorOMF-v0'); "
            "obs, info = env.reset(seed=0); print(obs.shape, type(env.unwrapped).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "(90,) ElevatorOMFEnv" in out.stdout


def test_make_vec_returns_the_native_batch():
    venv = gym.make_vec(ENV_ID, num_envs=3, scenario_generator=SHORT)
    assert isinstance(venv.unwrapped if hasattr(venv, "unwrapped") else venv, ElevatorOMFVectorEnv)
    obs, info = venv.reset(seed=1)
    assert obs.shape == (3, 90)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP


def _rollout_single(seed, actions):
    env = ElevatorOMFEnv(scenario_generator=SHORT)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rew = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rew.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rew)


def test_batch_env_i_reproduces_single_env_seed_plus_i():
    n, steps = 4, 30
    rng = np.random.default_rng(5)
    acts = np.zeros((steps, n), dtype=np.int64)
    acts[20, 1] = 1  # one passivation, to exercise the latch
    venv = ElevatorOMFVectorEnv(num_envs=n, scenario_generator=SHORT)
    obs, _ = venv.reset(seed=100)
    vobs, vrew = [obs], []
    for k in range(steps):
        obs, r, term, trunc, _ = venv.step(acts[k])
        vobs.append(obs)
        vrew.append(r)
    vobs, vrew = np.array(vobs), np.array(vrew)
    for i in range(n):
        sobs, srew = _rollout_single(100 + i, acts[:, i])
        assert np.array_equal(sobs, vobs[:len(sobs), i])
        assert np.array_equal(srew, vrew[:len(srew), i])
    assert rng is not None


def test_same_seed_same_trajectory_and_scenario_replay():
    a = _rollout_single(7, [0] * 40)
    b = _rollout_single(7, [0] * 40)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    env = ElevatorOMFEnv(scenario_generator=SHORT)
    env.reset(seed=7)
    sc = env.batch.scenarios[0]
    env2 = ElevatorOMFEnv()
    obs2, _ = env2.reset(options={"scenario": sc.to_json()})
    assert np.array_equal(obs2, a[0][0])


def test_bad_inputs_raise_clear_errors():
    env = ElevatorOMFEnv(scenario_generator=SHORT)
    env.reset(seed=0)
    for bad in (3, -1, 1.5, [0, 1], "1"):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"scenrio": None})
    with pytest.raises(ValueError, match="no_such_field"):
        env.reset(options={"scenario": {"seed": 1, "no_such_field": 2}})
    bad_omf = Scenario(seed=1, duration_s=1.0).to_dict()
    bad_omf["omf"] = {"kind": "electrical_solid", "lane": 1, "onset_s": 0.1, "frequency_hz": float("nan"),
                      "amplitude": 10.0, "waveform": "square", "phase_rad": 0.0}
    with pytest.raises(ValueError, match="frequency_hz"):
        env.reset(options={"scenario": bad_omf})
    for kwargs, match in (({"decision_frames": 0}, "decision_frames"), ({"window_frames": 1.5}, "window_frames"),
                          ({"exposure_s": -1.0}, "exposure_s"), ({"render_mode": "human"}, "render_mode"),
                          ({"parameter_set_name": "nope"}, "unknown parameter set"),
                          ({"reward": {"damage_weight": -1.0}}, "damage_weight")):
        with pytest.raises(ValueError, match=match):
            ElevatorOMFEnv(**kwargs)
    venv = ElevatorOMFVectorEnv(num_envs=2, scenario_generator=SHORT)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros(3, dtype=np.int64))


def test_reward_and_info_on_a_damaging_omf():
    """A 1 Hz, 100 mA electrical OMF on lane 1 spends the 10 s exposure budget within ~3 cycles if
    left alone; passivating lane 1 right after the onset stops the damage and isolates correctly."""
    sc = Scenario.from_dict({"seed": 3, "duration_s": 6.0, "omf": {
        "kind": "electrical_solid", "lane": 1, "onset_s": 0.5, "frequency_hz": 1.0, "amplitude": 100.0,
        "waveform": "square", "phase_rad": 0.0}})
    env = ElevatorOMFEnv()
    env.reset(options={"scenario": sc})
    total, term, info = 0.0, False, {}
    while not term:
        _o, r, term, trunc, info = env.step(0)
        total += r
        if trunc:
            break
    assert term and info["budget_used"] >= 1.0
    assert 1.5 < info["time_s"] - 0.5 < 4.0  # ~2.5 full force-fight cycles of a 1 Hz OMF
    assert info["reward_terms"]["structure"] == -1.0
    assert total == pytest.approx(-info["budget_used"] - 1.0, rel=1e-6)
    env.reset(options={"scenario": sc})
    for k in range(300):
        a = 1 if k == 30 else 0  # 0.62 s: 0.12 s after the onset
        _o, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert trunc and not term
    assert info["correct_isolation"] is True
    assert info["detection_time_s"] == pytest.approx(0.062 * 10, abs=0.03)
    assert info["budget_used"] < 0.5
    # a healthy flight: passivating is a false passivation, passivating both loses the surface
    env.reset(options={"scenario": Scenario(seed=4, duration_s=1.0)})
    _o, r, term, _t, info = env.step(2)
    assert info["reward_terms"]["false_passivation"] == -1.0 and not term
    _o, r, term, _t, info = env.step(1)
    assert term and info["reward_terms"]["surface_lost"] == -1.0


def test_many_random_scenarios_stay_finite():
    """1,000 random scenarios (1 s flights, every OMF type) run to their end through the batch."""
    n = 50
    venv = ElevatorOMFVectorEnv(num_envs=n, scenario_generator=SHORT)
    obs, _ = venv.reset(seed=12345)
    episodes = 0
    acts = np.zeros(n, dtype=np.int64)
    while episodes < 1000:
        obs, r, term, trunc, info = venv.step(acts)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
        episodes += int(np.sum(term | trunc))


def test_render_rgb_array():
    env = ElevatorOMFEnv(render_mode="rgb_array", scenario_generator=SHORT)
    env.reset(seed=0)
    env.step(0)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 0


def test_sb3_ppo_trains_on_the_batch():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from hydro_env.sb3 import SB3VecEnv
    venv = VecMonitor(SB3VecEnv(num_envs=4, seed=0, scenario_generator=SHORT))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, verbose=0, device="cpu")
    model.learn(total_timesteps=256)
    obs = venv.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (4,)
    assert hydro_env is not None
