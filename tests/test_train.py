"""python -m train: configs, a smoke run on the batched env, resume, and saved policies as monitors."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from evaluate.policy import ObservationAdapter
from hydro_env.env import ElevatorOMFEnv
from hydro_env.scenarios import ScenarioGenerator

SHORT_GEN = {"duration_s": 2.0, "segment_duration_range_s": [0.3, 1.0]}


def _write(path, text):
    with open(path, "w") as fh:
        fh.write(text)
    return str(path)


# ------------------------------------------------------------------ observation adapter (no SB3 needed)
def test_adapter_rebuilds_a_longer_window_from_the_benchmark_env():
    sc = ScenarioGenerator(duration_s=1.0, segment_duration_range_s=(0.3, 1.0)).sample(3)
    bench, wide = ElevatorOMFEnv(), ElevatorOMFEnv(window_frames=35)
    ad = ObservationAdapter(window_frames=35)
    o1, _ = bench.reset(options={"scenario": sc})
    o2, _ = wide.reset(options={"scenario": sc})
    for k in range(30):
        np.testing.assert_array_equal(ad(o1), o2)
        a = 1 if k == 20 else 0
        o1, *_ = bench.step(a)
        o2, *_ = wide.step(a)
    ad.reset()
    o1, _ = bench.reset(options={"scenario": sc})
    o2, _ = wide.reset(options={"scenario": sc})
    np.testing.assert_array_equal(ad(o1), o2)


def test_adapter_refuses_what_the_benchmark_cannot_replay():
    with pytest.raises(ValueError, match="decision_frames"):
        ObservationAdapter(window_frames=10, decision_frames=5)
    with pytest.raises(ValueError, match="observation of 7 values"):
        ObservationAdapter(window_frames=20)(np.zeros(7))


# ------------------------------------------------------------------ configs
def test_config_errors_name_the_parameter(tmp_path):
    pytest.importorskip("stable_baselines3")
    from train.config import ConfigError, resolve
    with pytest.raises(ConfigError, match=r"unknown algorithm 'a2c'.*'ppo', 'recurrent-ppo', 'dqn'"):
        resolve("a2c")
    with pytest.raises(ConfigError, match="--config: config file .* does not exist"):
        resolve("ppo", str(tmp_path / "nope.yml"))
    bad = _write(tmp_path / "bad.yml", "n_stepz: 16\n")
    with pytest.raises(ConfigError, match=r"unknown config key 'n_stepz'.*n_steps"):
        resolve("ppo", bad)
    with pytest.raises(ConfigError, match=r"n_timesteps \(--total-steps\) must be an integer > 0"):
        resolve("ppo", overrides={"n_timesteps": 0})
    with pytest.raises(ConfigError, match=r"n_envs \(--n-envs\)"):
        resolve("ppo", overrides={"n_envs": -2})
    with pytest.raises(ConfigError, match=r"env_kwargs: unknown argument\(s\) \['windows'\]"):
        resolve("ppo", _write(tmp_path / "e.yml", "env_kwargs: {windows: 3}\n"))
    with pytest.raises(ConfigError, match="set by the trainer"):
        resolve("ppo", _write(tmp_path / "s.yml", "seed: 3\n"))
    with pytest.raises(ConfigError, match="learning_rate"):
        resolve("ppo", _write(tmp_path / "l.yml", "learning_rate: fast\n"))
    with pytest.raises(ConfigError, match="activation_fn"):
        resolve("ppo", _write(tmp_path / "a.yml", "policy_kwargs: {activation_fn: sigmoidish}\n"))
    with pytest.raises(ConfigError, match="for env 'CartPole-v1'"):
        resolve("ppo", _write(tmp_path / "z.yml", "CartPole-v1:\n  n_steps: 8\n"))
    with pytest.raises(ConfigError, match="initial_keep_probability"):
        resolve("dqn", _write(tmp_path / "k.yml", "initial_keep_probability: 0.9\n"))


def test_shipped_configs_resolve_and_cli_overrides_win():
    pytest.importorskip("stable_baselines3")
    from train.config import resolve
    for algo in ("ppo", "dqn", "recurrent-ppo"):
        if algo == "recurrent-ppo":
            pytest.importorskip("sb3_contrib")
        cfg = resolve(algo, overrides={"n_timesteps": 1234, "n_envs": 3})
        assert cfg["algo"] == algo and cfg["n_timesteps"] == 1234 and cfg["n_envs"] == 3
        assert cfg["config_file"] == f"train/configs/{algo}.yml"


def test_cli_reports_bad_input(capsys):
    pytest.importorskip("stable_baselines3")
    from train.__main__ import main
    assert main(["--algo", "sac"]) == 2
    assert "allowed: ['ppo', 'recurrent-ppo', 'dqn']" in capsys.readouterr().err
    assert main(["--algo", "ppo", "--total-steps", "-5"]) == 2
    assert "--total-steps" in capsys.readouterr().err
    assert main(["--resume", "/nonexistent/model.zip"]) == 2
    assert "--resume" in capsys.readouterr().err


# ------------------------------------------------------------------ training
@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    from train.trainer import train
    d = tmp_path_factory.mktemp("ppo")
    cfg = _write(d / "smoke.yml", f"""
HydroOMF/ElevatorOMF-v0:
  n_envs: 4
  normalize: {{norm_obs: true, norm_reward: false}}
  env_kwargs: {{window_frames: 20, scenario_generator: {json.dumps(SHORT_GEN)}}}
  initial_keep_probability: 0.99
  n_steps: 64
  batch_size: 128
  n_epochs: 2
  learning_rate: lin_3e-4
  policy_kwargs: {{net_arch: [16, 16], activation_fn: relu}}
  eval_scenarios: 2
""")
    out = str(d / "run")
    model, out, info = train("ppo", cfg, total_steps=2048, seed=3, out=out, eval_freq=1024, checkpoint_freq=1024,
                             progress_bar=False)
    return model, out, info


def test_smoke_run_saves_a_policy_that_loads_and_acts(ppo_run):
    from evaluate.policy import PolicyMonitor
    model, out, info = ppo_run
    for f in ("model.zip", "vecnormalize.pkl", "config.yml", "versions.json", "eval.jsonl", "best/model.zip",
              "best/vecnormalize.pkl", "checkpoints/step_000001024/model.zip",
              "checkpoints/step_000001024/vecnormalize.pkl", "checkpoints/step_000002048/config.yml"):
        assert os.path.exists(os.path.join(out, f)), f
    assert any(f.startswith("events") for _, _, fs in os.walk(os.path.join(out, "tb")) for f in fs)
    v = json.load(open(os.path.join(out, "versions.json")))
    for k in ("python", "numpy", "numba", "torch", "stable_baselines3", "gymnasium", "hydro_omf", "git_commit",
              "wall_time_s", "total_steps", "command"):
        assert k in v, k
    assert v["total_steps"] == 2048 and v["hydro_omf"]
    evals = [json.loads(line) for line in open(os.path.join(out, "eval.jsonl"))]
    assert [e["timesteps"] for e in evals] == [1024, 2048] and all(0 <= e["score"] <= 1 for e in evals)
    mon = PolicyMonitor(os.path.join(out, "model.zip"))
    assert mon.adapter.window_frames == 20 and mon.adapter.obs_rms is not None
    env = ElevatorOMFEnv()
    obs, _ = env.reset(seed=0)
    mon.reset(0)
    for _ in range(5):
        a = mon.act(obs)
        assert a in (0, 1, 2)
        obs, *_ = env.step(a)


def test_loaded_policy_acts_identically(ppo_run):
    from evaluate.benchmark import fly, suite_scenarios
    from evaluate.policy import PolicyMonitor
    _, out, _ = ppo_run
    path = os.path.join(out, "model.zip")
    m1, m2 = PolicyMonitor(path), PolicyMonitor(path)
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.3, size=(50, 90)).astype(np.float32)
    m1.reset(), m2.reset()
    first = [m1.act(o) for o in obs]
    assert first == [m2.act(o) for o in obs]
    m1.reset()
    assert [m1.act(o) for o in obs] == first
    sc = suite_scenarios("smoke")[0]
    assert fly(m1, sc) == fly(m2, sc)
    # the saved model and the live one agree on the training env's observations
    live, _, _ = ppo_run
    o = rng.normal(0, 1, size=(8, 180)).astype(np.float32)
    np.testing.assert_array_equal(live.predict(o, deterministic=True)[0], m1.model.predict(o, deterministic=True)[0])


def test_resume_continues_from_the_checkpoint(ppo_run, tmp_path):
    import shutil

    from train.trainer import train
    _, out, _ = ppo_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    ck = run / "checkpoints" / "step_000001024" / "model.zip"
    model, out2, info = train(resume=str(ck), total_steps=3072, eval_freq=0, progress_bar=False)
    assert out2 == str(run) and model.num_timesteps == 3072 and info["steps_this_run"] == 2048
    assert info["resumed_from"] == str(ck) and len(info["segments"]) == 2
    assert os.path.exists(run / "checkpoints" / "step_000003072" / "model.zip")
    # the normalisation statistics carried on from the checkpoint's, not from scratch
    import pickle
    before = pickle.load(open(run / "checkpoints" / "step_000001024" / "vecnormalize.pkl", "rb")).obs_rms.count
    after = pickle.load(open(run / "vecnormalize.pkl", "rb")).obs_rms.count
    assert after > before + 2000
    with pytest.raises(ValueError, match="already at 3072 steps"):
        train(resume=str(run / "checkpoints" / "step_000003072" / "model.zip"), total_steps=3072, progress_bar=False)


def test_dqn_and_recurrent_ppo_smoke(tmp_path):
    pytest.importorskip("stable_baselines3")
    from evaluate.policy import PolicyMonitor
    from train.trainer import train
    env_kw = f"env_kwargs: {{scenario_generator: {json.dumps(SHORT_GEN)}}}\n"
    cfg = _write(tmp_path / "dqn.yml", "n_envs: 4\nlearning_starts: 100\nbuffer_size: 2000\nbatch_size: 32\n"
                 "train_freq: 4\ntarget_update_interval: 200\npolicy_kwargs: {net_arch: [16]}\n" + env_kw)
    train("dqn", cfg, total_steps=600, out=str(tmp_path / "dqn"), eval_freq=0, checkpoint_freq=0, progress_bar=False)
    algos = ["dqn"]
    try:
        import sb3_contrib  # noqa: F401
        cfg = _write(tmp_path / "rppo.yml", "n_envs: 2\nn_steps: 32\nbatch_size: 32\nn_epochs: 1\n"
                     "policy_kwargs: {lstm_hidden_size: 8, net_arch: [8]}\n" + env_kw)
        train("recurrent-ppo", cfg, total_steps=128, out=str(tmp_path / "recurrent-ppo"), eval_freq=0,
              checkpoint_freq=0, progress_bar=False)
        algos.append("recurrent-ppo")
    except ImportError:
        pass
    env = ElevatorOMFEnv(scenario_generator=ScenarioGenerator(duration_s=2.0, segment_duration_range_s=(0.3, 1.0)))
    for algo in algos:
        mon = PolicyMonitor(str(tmp_path / algo / "model.zip"))
        assert type(mon.model).__name__ == {"dqn": "DQN", "recurrent-ppo": "RecurrentPPO"}[algo]
        acts = []
        for _ in range(2):
            obs, _ = env.reset(seed=1)
            mon.reset()
            acts.append([mon.act(obs)] + [mon.act(env.step(0)[0]) for _ in range(10)])
        assert acts[0] == acts[1]


def test_export_is_small_and_acts_the_same(ppo_run, tmp_path):
    from evaluate.policy import PolicyMonitor
    from train.export import export
    _, out, _ = ppo_run
    d = export(os.path.join(out, "model.zip"), str(tmp_path / "exported"))
    assert os.path.getsize(os.path.join(d, "model.zip")) < os.path.getsize(os.path.join(out, "model.zip"))
    a, b = PolicyMonitor(os.path.join(out, "model.zip")), PolicyMonitor(os.path.join(d, "model.zip"))
    obs = np.random.default_rng(1).normal(0, 0.3, size=(30, 90)).astype(np.float32)
    a.reset(), b.reset()
    assert [a.act(o) for o in obs] == [b.act(o) for o in obs]


def test_lane_symmetric_policy_swaps_with_the_lanes():
    pytest.importorskip("stable_baselines3")
    import torch
    from gymnasium import spaces

    from train.policies import LaneSymmetricPolicy
    torch.manual_seed(0)
    pol = LaneSymmetricPolicy(spaces.Box(-10, 10, (20 * 9,), np.float32), spaces.Discrete(3), lambda _: 1e-3,
                              lane_arch=[16], head_hidden=8)
    for p in pol.parameters():  # away from the near-zero output init, so the probabilities differ
        p.data.normal_(0, 0.5)
    obs = torch.randn(6, 20 * 9)
    swapped = obs.reshape(6, 20, 9)[:, :, [1, 0, 3, 2, 5, 4, 6, 8, 7]].reshape(6, -1)
    with torch.no_grad():
        p, q = pol.get_distribution(obs).distribution.probs, pol.get_distribution(swapped).distribution.probs
        torch.testing.assert_close(p[:, [0, 2, 1]], q)
        torch.testing.assert_close(pol.predict_values(obs), pol.predict_values(swapped))
    assert not torch.allclose(p[:, 1], p[:, 2])


# ------------------------------------------------------------------ derived features (features: valve_residual)
def test_valve_features_wrapper_and_adapter_agree():
    """The training wrapper (batched, with episode ends) and PolicyMonitor's adapter (one flight at a time)
    compute identical features from identical observation streams, and the benchmark env's 10-frame
    observations rebuilt by the adapter give the training env's features too."""
    pytest.importorskip("stable_baselines3")
    from hydro_env.sb3 import SB3VecEnv
    from train.config import env_arguments
    from train.features import N_VALVE_FEATURES, ValveResidualVecEnv
    w = 20
    venv = ValveResidualVecEnv(SB3VecEnv(num_envs=2, seed=3, **env_arguments(
        {"window_frames": w, "scenario_generator": SHORT_GEN})))
    assert venv.observation_space.shape == (w * 9 + N_VALVE_FEATURES,)
    rng = np.random.default_rng(0)
    obs = venv.reset()
    streams = [[[obs[i]]] for i in range(2)]  # per env: flights, each a list of observations
    ends = 0
    for _ in range(220):
        acts = np.where(rng.random(2) < 0.01, rng.integers(1, 3, 2), 0)
        obs, _r, dones, infos = venv.step(acts)
        for i in range(2):
            if dones[i]:
                ends += 1
                term = infos[i]["terminal_observation"]
                assert term.shape == (w * 9 + N_VALVE_FEATURES,)
                streams[i][-1].append(term)
                streams[i].append([])
            streams[i][-1].append(obs[i])
    assert ends >= 2
    ad = ObservationAdapter(window_frames=w, features="valve_residual")
    assert ad.size == w * 9 + N_VALVE_FEATURES
    n = 0
    for flights in streams:
        for fl in flights:
            ad.reset()
            for o in fl:
                np.testing.assert_array_equal(ad(o[: w * 9]), o)
                n += 1
    assert n > 440
    # benchmark env (10-frame observations) through the adapter == the wider training env + the wrapper's code
    from train.features import ValveResidualFeatures
    sc = ScenarioGenerator(duration_s=1.0, segment_duration_range_s=(0.3, 1.0)).sample(5)
    bench, wide = ElevatorOMFEnv(), ElevatorOMFEnv(window_frames=w)
    feat = ValveResidualFeatures(1)
    o1, _ = bench.reset(options={"scenario": sc})
    o2, _ = wide.reset(options={"scenario": sc})
    ad.reset()
    for k in range(25):
        f = ad(o1)
        np.testing.assert_array_equal(f, np.concatenate([o2, feat(o2[None])[0]]))
        o1, *_ = bench.step(0)
        o2, *_ = wide.step(0)
    assert np.any(f[w * 9:] != 0)
