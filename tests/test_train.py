"""python -m train: configs, a smoke run on the batched env, resume, and saved policies as monitors."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from monitors.policy import ObservationAdapter
from hydro_env.env import ElevatorOMFEnv
from hydro_env.scenarios import ScenarioGenerator

SHORT_GEN = {"duration_s": 2.0, "segment_duration_range_s": [0.3, 1.0]}


def _probs(model, obs):
    """Action probabilities (PPO / RecurrentPPO from a fresh LSTM state, every step an episode start)
    or Q-values (DQN) of ``model`` on a batch of observations: what decides the action, not the
    action itself (with P(keep) = 0.99 nearly every action is 0, on any weights)."""
    import torch
    with torch.no_grad():
        o = torch.as_tensor(np.asarray(obs, np.float32))
        pol = model.policy
        if hasattr(pol, "q_net"):
            return pol.q_net(o).numpy()
        if hasattr(pol, "lstm_actor"):
            lstm = pol.lstm_actor
            zeros = torch.zeros(lstm.num_layers, len(o), lstm.hidden_size)
            dist, _ = pol.get_distribution(o, (zeros, zeros), torch.ones(len(o)))
            return dist.distribution.probs.numpy()
        return pol.get_distribution(o).distribution.probs.numpy()


def _assert_same_and_informative(p, q, other=None):
    """p == q exactly; p varies over the observations (so equal p and q say something); and a
    different policy ``other`` is told apart (the comparison would catch a wrong load)."""
    np.testing.assert_array_equal(p, q)
    assert np.ptp(p, axis=0).max() > 1e-6, "the outputs do not depend on the observation: nothing compared"
    if other is not None:
        assert np.abs(p - other).max() > 1e-7, "two different policies gave the same outputs"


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
    from monitors.policy import PolicyMonitor
    model, out, info = ppo_run
    for f in ("model.zip", "vecnormalize.json", "config.yml", "versions.json", "eval.jsonl", "best/model.zip",
              "best/vecnormalize.json", "checkpoints/step_000001024/model.zip",
              "checkpoints/step_000001024/vecnormalize.json", "checkpoints/step_000002048/config.yml"):
        assert os.path.exists(os.path.join(out, f)), f
    assert not any(f.endswith(".pkl") for _, _, fs in os.walk(out) for f in fs)  # no pickle to trust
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
    """The reloaded policy gives the live model's action probabilities on varied observations, with
    the live normalisation statistics; a checkpoint of the same run (other weights) is told apart,
    so this fails for a loader that drops the weights, the statistics or the architecture."""
    from evaluate.benchmark.flights import fly
    from evaluate.benchmark.suites import suite_scenarios
    from monitors.policy import PolicyMonitor
    live, out, _ = ppo_run
    path = os.path.join(out, "model.zip")
    m1, m2 = PolicyMonitor(path), PolicyMonitor(path)
    early = PolicyMonitor(os.path.join(out, "checkpoints", "step_000001024", "model.zip"))
    rng = np.random.default_rng(0)
    raw = rng.normal(0, 1, size=(64, 180)).astype(np.float32)  # the training env's observations (20 frames)
    vn = live.get_vec_normalize_env()
    normed = vn.normalize_obs(raw)
    p_live = _probs(live, normed)
    adapted = np.stack([m1.adapter(o) for o in raw])  # the monitor's own normalisation (window 20 as given)
    np.testing.assert_array_equal(adapted, normed)
    _assert_same_and_informative(_probs(m1.model, adapted), p_live, _probs(early.model, adapted))
    np.testing.assert_array_equal(_probs(m2.model, adapted), p_live)
    sc = suite_scenarios("smoke")[0]
    assert fly(m1, sc) == fly(m2, sc)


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
    from monitors.policy import load_norm_stats
    before = load_norm_stats(str(run / "checkpoints" / "step_000001024" / "vecnormalize.json"))["obs_rms"]
    after = load_norm_stats(str(run / "vecnormalize.json"))["obs_rms"]
    # on top of the checkpoint's: 2048 steps and the 4 envs' first observations (from scratch: 2052 alone)
    assert after.count == pytest.approx(before.count + 2048 + 4, abs=1e-6)
    assert np.abs(after.mean - before.mean).max() > 0
    with pytest.raises(ValueError, match="already at 3072 steps"):
        train(resume=str(run / "checkpoints" / "step_000003072" / "model.zip"), total_steps=3072, progress_bar=False)


def test_dqn_and_recurrent_ppo_smoke(tmp_path):
    pytest.importorskip("stable_baselines3")
    from monitors.policy import PolicyMonitor
    from train.trainer import train
    env_kw = f"env_kwargs: {{scenario_generator: {json.dumps(SHORT_GEN)}}}\n"
    cfg = _write(tmp_path / "dqn.yml", "n_envs: 4\nlearning_starts: 100\nbuffer_size: 2000\nbatch_size: 32\n"
                 "train_freq: 4\ntarget_update_interval: 200\npolicy_kwargs: {net_arch: [16]}\n" + env_kw)
    live = {"dqn": train("dqn", cfg, total_steps=600, out=str(tmp_path / "dqn"), eval_freq=0, checkpoint_freq=0,
                         progress_bar=False)[0]}
    try:
        import sb3_contrib  # noqa: F401
        cfg = _write(tmp_path / "rppo.yml", "n_envs: 2\nn_steps: 32\nbatch_size: 32\nn_epochs: 1\n"
                     "policy_kwargs: {lstm_hidden_size: 8, net_arch: [8]}\n" + env_kw)
        live["recurrent-ppo"] = train("recurrent-ppo", cfg, total_steps=128, out=str(tmp_path / "recurrent-ppo"),
                                      eval_freq=0, checkpoint_freq=0, progress_bar=False)[0]
    except ImportError:
        pass
    env = ElevatorOMFEnv(scenario_generator=ScenarioGenerator(duration_s=2.0, segment_duration_range_s=(0.3, 1.0)))
    obs = np.random.default_rng(2).normal(0, 1, size=(32, 90)).astype(np.float32)
    for algo in live:
        mon = PolicyMonitor(str(tmp_path / algo / "model.zip"))
        assert type(mon.model).__name__ == {"dqn": "DQN", "recurrent-ppo": "RecurrentPPO"}[algo]
        # Q-values / probabilities of the reloaded model = the live one's, and they vary with the
        # observation (actions alone are all 0 here, on any weights)
        _assert_same_and_informative(_probs(mon.model, obs), _probs(live[algo], obs))
        acts = []
        for _ in range(2):
            o, _ = env.reset(seed=1)
            mon.reset()
            acts.append([mon.act(o)] + [mon.act(env.step(0)[0]) for _ in range(10)])
        assert acts[0] == acts[1]


def test_export_is_small_and_acts_the_same(ppo_run, tmp_path):
    from monitors.policy import PolicyMonitor
    from train.export import export
    _, out, _ = ppo_run
    d = export(os.path.join(out, "model.zip"), str(tmp_path / "exported"))
    assert os.path.getsize(os.path.join(d, "model.zip")) < os.path.getsize(os.path.join(out, "model.zip"))
    a, b = PolicyMonitor(os.path.join(out, "model.zip")), PolicyMonitor(os.path.join(d, "model.zip"))
    early = PolicyMonitor(os.path.join(out, "checkpoints", "step_000001024", "model.zip"))
    obs = np.random.default_rng(1).normal(0, 1, size=(30, 180)).astype(np.float32)
    x = np.stack([a.adapter(o) for o in obs])
    np.testing.assert_array_equal(x, np.stack([b.adapter(o) for o in obs]))  # the statistics came along
    _assert_same_and_informative(_probs(b.model, x), _probs(a.model, x), _probs(early.model, x))


def test_lane_symmetric_policy_swaps_with_the_lanes():
    pytest.importorskip("stable_baselines3")
    import torch
    from gymnasium import spaces

    from monitors.policy_nets import LaneSymmetricPolicy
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
    from monitors.features import N_VALVE_FEATURES
    from train.features import ValveResidualVecEnv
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
    from monitors.features import ValveResidualFeatures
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


# ------------------------------------------------------------------ loading executes nothing (docs/security.md)
SHIPPED = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "policies", "ppo_valve_w10")


def test_shipped_policy_is_bit_identical_to_the_pickle_loader():
    """tests/data/shipped_policy_reference.json was recorded at 86504e5 with SB3's PPO.load and the
    pickled vecnormalize.pkl: the safe loader (zip read here, vecnormalize.json) gives the same
    actions at every step of 5 dev flights, and float32 action probabilities bit-identical to SB3's
    own PPO.load of the same zip on this machine, and bit-identical to one recording: the original,
    or one of its ``cpu_variants`` (torch's float32 kernels differ in the last bits across CPUs, up
    to 3.8e-6 relative on an AVX-512 machine; each variant was recorded with SB3's PPO.load).
    Each recording is its first 40 steps' probabilities and the hash of every step's."""
    pytest.importorskip("stable_baselines3")
    import hashlib

    from evaluate.benchmark.suites import suite_scenarios
    from monitors.policy import PolicyMonitor
    ref = json.load(open(os.path.join(os.path.dirname(__file__), "data", "shipped_policy_reference.json")))
    from stable_baselines3 import PPO
    m = PolicyMonitor(os.path.join(SHIPPED, "model.zip"))
    sb3 = PPO.load(os.path.join(SHIPPED, "model.zip"), device="cpu")  # our own shipped file, in a test
    env, scs = ElevatorOMFEnv(), suite_scenarios("dev")
    for f in ref["flights"]:
        sc = scs[f["dev_index"]]
        assert sc.seed == f["seed"]
        obs, _ = env.reset(options={"scenario": sc})
        m.reset(sc.seed)
        acts, probs, probs_sb3 = [], [], []
        while True:
            o = m.adapter(obs)
            probs.append(_probs(m.model, o[None])[0])
            probs_sb3.append(_probs(sb3, o[None])[0])
            acts.append(int(m.model.predict(o, deterministic=True)[0]))
            obs, _r, term, trunc, _ = env.step(acts[-1])
            if term or trunc:
                break
        assert acts == f["actions"]
        assert np.array_equal(np.asarray(probs), np.asarray(probs_sb3))  # the same policy as SB3's loader builds
        seen = ([[float(x) for x in p] for p in probs[:40]],
                hashlib.sha256(np.asarray(probs, np.float32).tobytes()).hexdigest())
        recordings = [f, *f.get("cpu_variants", [])]
        assert seen in [(r["probs_first_40"], r["probs_float32_sha256"]) for r in recordings]
    assert any(sum(f["actions"]) for f in ref["flights"]) and any(not sum(f["actions"]) for f in ref["flights"])


def _crafted_copy(tmp_path, marker):
    """The shipped policy with a zip whose :serialized: entries, and a vecnormalize.pkl, run code
    (create ``marker``) when unpickled."""
    import base64
    import pickle
    import shutil
    import zipfile

    class Payload:
        def __reduce__(self):
            return (exec, (f"open({str(marker)!r}, 'w').write('ran')",))
    d = tmp_path / "crafted"
    shutil.copytree(SHIPPED, d)
    src = zipfile.ZipFile(os.path.join(SHIPPED, "model.zip"))
    data = json.loads(src.read("data"))
    evil = base64.b64encode(pickle.dumps(Payload())).decode()
    for k, v in data.items():
        if isinstance(v, dict) and ":serialized:" in v:
            v[":serialized:"] = evil
    with zipfile.ZipFile(d / "model.zip", "w") as zf:
        for name in src.namelist():
            zf.writestr(name, json.dumps(data) if name == "data" else src.read(name))
    return d, pickle.dumps(Payload())


def test_loading_a_crafted_policy_runs_nothing(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from monitors.policy import PolicyMonitor
    marker = tmp_path / "ran"
    d, evil_pickle = _crafted_copy(tmp_path, marker)
    mon = PolicyMonitor(str(d / "model.zip"))  # loads and acts
    assert not marker.exists()
    ref = PolicyMonitor(os.path.join(SHIPPED, "model.zip"))
    obs = np.random.default_rng(0).normal(0, 1, size=(16, 99)).astype(np.float32)
    np.testing.assert_array_equal(_probs(mon.model, obs), _probs(ref.model, obs))
    try:  # what SB3's own loader does with the same file: the payload runs (so the test above bites)
        PPO.load(str(d / "model.zip"), device="cpu")
    except Exception:  # noqa: BLE001 - the payload returns None where SB3 expects objects
        pass
    assert marker.exists()
    marker.unlink()
    # a pickled vecnormalize.pkl is refused, not unpickled
    os.remove(d / "vecnormalize.json")
    (d / "vecnormalize.pkl").write_bytes(evil_pickle)
    with pytest.raises(ValueError, match=r"statistics are a pickle .*--convert-stats .*--trusted-pickle"):
        PolicyMonitor(str(d / "model.zip"))
    from train.model_io import convert_legacy_norm_stats
    with pytest.raises(ValueError, match="can run arbitrary code.*trusted=True"):
        convert_legacy_norm_stats(str(d / "vecnormalize.pkl"))
    assert not marker.exists()


class _NotATensor:
    pass


def test_policy_files_that_do_not_fit(tmp_path):
    pytest.importorskip("stable_baselines3")
    import shutil
    import zipfile

    import torch

    from monitors.policy import PolicyMonitor
    d = tmp_path / "p"
    shutil.copytree(SHIPPED, d)
    src = zipfile.ZipFile(os.path.join(SHIPPED, "model.zip"))

    def rezip(**entries):
        with zipfile.ZipFile(d / "model.zip", "w") as zf:
            for name in src.namelist():
                zf.writestr(name, entries.get(name, src.read(name)))
    import io
    buf = io.BytesIO()
    torch.save({"w": _NotATensor()}, buf)  # an object, not a tensor: weights_only refuses to build it
    rezip(**{"policy.pth": buf.getvalue()})
    with pytest.raises(ValueError, match="policy.pth is not a plain tensor state_dict"):
        PolicyMonitor(str(d / "model.zip"))
    rezip()
    cfg = (d / "config.yml").read_text()
    (d / "config.yml").write_text(cfg.replace("window_frames: 10", "window_frames: 12"))
    with pytest.raises(ValueError, match=r"observations of shape \[99\], its config.yml gives \[117\]"):
        PolicyMonitor(str(d / "model.zip"))
    assert "      pi:\n      - 64\n" in cfg
    (d / "config.yml").write_text(cfg.replace("      pi:\n      - 64\n", "      pi:\n      - 32\n"))
    with pytest.raises(ValueError, match="cannot rebuild the PPO policy from config.yml"):
        PolicyMonitor(str(d / "model.zip"))
    (d / "config.yml").write_text(cfg.replace("policy: MlpPolicy", "policy: os.system"))
    with pytest.raises(ValueError, match="config.yml policy = 'os.system'; allowed for PPO"):
        PolicyMonitor(str(d / "model.zip"))
    os.remove(d / "config.yml")
    with pytest.raises(ValueError, match="no config.yml beside it"):
        PolicyMonitor(str(d / "model.zip"))
    (d / "model.zip").write_bytes(b"not a zip")
    (d / "config.yml").write_text(cfg)
    with pytest.raises(ValueError, match="is not an SB3 model zip"):
        PolicyMonitor(str(d / "model.zip"))


def test_env_kwargs_take_a_scenario_mixture():
    """A training config's env_kwargs.scenario_generator may be a ScenarioMixture mapping (YAML lists
    included); a bad one is a ConfigError naming the setting."""
    from hydro_env.scenarios import ScenarioMixture
    from train.config import ConfigError, env_arguments
    args = env_arguments({"scenario_generator": {"generators": [{"tolerance_scale": 2.0},
                                                                {"segment_duration_range_s": [0.3, 1.0]}],
                                                 "weights": [1, 3], "names": ["tol", "fast"]}})
    m = args["scenario_generator"]
    assert isinstance(m, ScenarioMixture) and m.names == ("tol", "fast") and m.weights == (1.0, 3.0)
    assert m.generators[1].segment_duration_range_s == (0.3, 1.0)
    with pytest.raises(ConfigError, match=r"env_kwargs.scenario_generator: ScenarioMixture.weights"):
        env_arguments({"scenario_generator": {"generators": [{}], "weights": [1, 2]}})
    with pytest.raises(ConfigError, match=r"env_kwargs.scenario_generator"):
        env_arguments({"scenario_generator": {"tolerance_scale": 99.0}})
