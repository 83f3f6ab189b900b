"""RL fine-tuning of a learned detector (train/finetune.py): the initial PPO policy is the numpy
monitor's detector, lane-equivariant and latched; a tiny run writes a loadable detector whose
weights, with no policy update, are the initial detector's bit for bit; bad input is refused."""
import json
import os

import numpy as np
import pytest

from evaluate.benchmark.suites import suite_scenarios
from hydro_env.env import ElevatorOMFEnv
from hydro_env.env_core import FEATURES
from monitors.learned import LearnedMonitor

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
from train import finetune as FT  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
INIT = os.path.join(os.path.dirname(HERE), "policies", "cnn_omf_w125")
# a frame's features with the lanes swapped (hydro_env.env_core.FEATURES order)
LANE_SWAP = [FEATURES.index(n.replace("_1", "_X").replace("_2", "_1").replace("_X", "_2")) for n in FEATURES]


@pytest.fixture(scope="module")
def model():
    torch.set_num_threads(1)
    m, weights, arch, _card = FT.build_model(INIT, n_envs=2, seed=0, ppo={"n_steps": 32, "batch_size": 64})
    yield m, weights, arch
    m.get_env().close()


@pytest.fixture(scope="module")
def stream():
    """The observations of an OMF flight in the env with the detector's window (keep all along)."""
    sc = next(s for s in suite_scenarios("smoke") if s.omf is not None)
    env = ElevatorOMFEnv(window_frames=125, decision_frames=10)
    obs, _ = env.reset(options={"scenario": sc})
    out = [obs]
    for _ in range(240):
        obs, _r, term, trunc, _i = env.step(0)
        out.append(obs)
        if term or trunc:
            break
    return np.array(out)


def _probs(m, obs):
    with torch.no_grad():
        return m.policy.get_distribution(torch.as_tensor(obs)).distribution.probs.numpy()


def test_initial_policy_is_the_numpy_detector(model, stream):
    m, _w, _arch = model
    mon = LearnedMonitor(INIT)
    mon.reset()
    p_mon = np.array([mon.probabilities(o[-10 * len(FEATURES):]) for o in stream])  # the monitor's 10-frame stream
    p_pol = _probs(m, stream)
    # the reset observation is latched (the monitor does not act on it): keep with probability 1
    np.testing.assert_allclose(p_pol[0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p_pol[1:], p_mon[1:], atol=1e-5)
    np.testing.assert_allclose(m.policy.detector_probabilities(stream), p_mon, atol=1e-5)
    assert p_mon[1:, 1:].max() > 0.9  # the flight's OMF is detected: the lanes' probabilities are exercised


def test_policy_is_lane_equivariant(model, stream):
    m, _w, _arch = model
    mirrored = stream.reshape(len(stream), -1, len(FEATURES))[:, :, LANE_SWAP].reshape(len(stream), -1)
    p, q = _probs(m, stream[1:]), _probs(m, mirrored[1:])
    np.testing.assert_allclose(q, p[:, [0, 2, 1]], atol=2e-6)
    assert np.abs(p[:, 1] - p[:, 2]).max() > 0.5  # not trivially symmetric


def test_policy_keeps_once_a_lane_is_passivated(model, stream):
    m, _w, _arch = model
    fr = stream[1:].reshape(len(stream) - 1, -1, len(FEATURES)).copy()
    fr[:, -1, FEATURES.index("mode_2")] = 1.0
    p = _probs(m, fr.reshape(len(fr), -1))
    np.testing.assert_allclose(p, np.tile([1.0, 0.0, 0.0], (len(p), 1)), atol=1e-12)


def test_export_is_the_initial_detector(model):
    m, weights, _arch = model
    out = m.policy.export()
    assert set(out) == set(weights)
    for k in weights:
        assert out[k].dtype == np.float32 and np.array_equal(out[k], weights[k]), k


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    return str(tmp_path_factory.mktemp("ft_flights"))


def _tiny(out, data, **kw):
    return FT.run(INIT, out, total_steps=128, minutes=5, n_envs=2, seed=0, data=data, tune_scale=0.01,
                  ppo={"n_steps": 32, "batch_size": 32, "n_epochs": 2}, log=lambda *a: None, **kw)


def test_tiny_run_without_policy_updates_writes_the_initial_detector(tmp_path, tiny_data):
    out = _tiny(str(tmp_path / "ft0"), tiny_data, value_warmup=1000)  # only the value head trains
    with np.load(os.path.join(out, "detector.npz")) as z, np.load(os.path.join(INIT, "detector.npz")) as z0:
        assert sorted(z.files) == sorted(z0.files)
        for k in z0.files:
            assert np.array_equal(z[k], z0[k]), k
    card = json.load(open(os.path.join(out, "detector.json")))
    assert card["algo"] == "finetune" and card["init"]["name"] == "cnn_omf_w125"
    assert card["training"]["steps"] == 128 and card["training"]["updates"] == 2
    assert card["data"]["tuning_suites"] == ["dev", "stress_dev"] and card["versions"]["torch"]
    assert LearnedMonitor(out).window_frames == 125


def test_tiny_run_updates_the_network_and_its_monitor_flies(tmp_path, tiny_data):
    out = _tiny(str(tmp_path / "ft1"), tiny_data, value_warmup=0)
    with np.load(os.path.join(out, "detector.npz")) as z, np.load(os.path.join(INIT, "detector.npz")) as z0:
        assert any(not np.array_equal(z[k], z0[k]) for k in z0.files)
    curve = json.load(open(os.path.join(out, "curve.json")))
    assert len(curve) == 2 and curve[-1]["steps"] == 128
    # the supervised phase's labels are aligned with the observations: the start detector fits them
    # (a row's aux_loss is that of the update before its rollout)
    assert curve[0]["aux_loss"] is None and curve[1]["aux_loss"] < 0.5
    from evaluate.benchmark.flights import fly
    o = fly(LearnedMonitor(out), suite_scenarios("smoke")[0])
    assert o["flight_s"] > 0
    with pytest.raises(ValueError, match="already holds a detector"):
        _tiny(out, tiny_data)


def test_bad_input_is_refused_before_any_work(tmp_path, capsys):
    with pytest.raises(ValueError, match="--init"):
        FT.run(str(tmp_path / "nowhere"), str(tmp_path / "o"))
    with pytest.raises(ValueError, match="--init"):
        FT.run(str(tmp_path), str(tmp_path / "o"))  # a folder without a detector
    with pytest.raises(ValueError, match=r"--minutes = 0.0 is outside the allowed range \[0.001, 600\]"):
        FT.run(INIT, str(tmp_path / "o"), minutes=0)
    with pytest.raises(ValueError, match="--n-envs"):
        FT.run(INIT, str(tmp_path / "o"), n_envs=0)
    with pytest.raises(ValueError, match="--learning-rate"):
        FT.run(INIT, str(tmp_path / "o"), ppo={"learning_rate": 1.0})
    with pytest.raises(ValueError, match="reward"):
        FT.run(INIT, str(tmp_path / "o"), reward={"damage_weight": -1.0})
    assert not os.path.exists(tmp_path / "o")
    from train.__main__ import main
    assert main(["--algo", "finetune", "--init", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    assert "--init" in capsys.readouterr().err


def test_temperature_sharpens_the_rollout_policy_only(stream):
    """At temperature T the rollout policy is p^(1/T) / sum p^(1/T) of the detector's probabilities p
    (which stay the detector's, as exported); a latched observation still keeps."""
    m, _w, _a, _c = FT.build_model(INIT, n_envs=2, seed=0, ppo={"n_steps": 32, "batch_size": 64}, temperature=0.5)
    try:
        p = m.policy.detector_probabilities(stream)
        q = p ** 2 / (p ** 2).sum(axis=1, keepdims=True)
        live = ~m.policy.mlp_extractor.latched(torch.as_tensor(stream)).numpy()
        assert live.sum() > 100
        np.testing.assert_allclose(_probs(m, stream)[live], q[live], rtol=1e-4, atol=1e-6)
        assert np.all(_probs(m, stream)[~live][:, 0] > 0.999)
    finally:
        m.get_env().close()
    with pytest.raises(ValueError, match=r"--temperature = 0.0 is outside the allowed range \[0.05, 5.0\]"):
        FT.run(INIT, "unused_out", temperature=0.0)
    assert not os.path.exists("unused_out")


def test_wide_scenarios_are_the_wide_training_mixture():
    """--scenarios wide flies the wide training mixture's families, weighted by their flights there."""
    from train import detector as D
    m = FT.scenario_distribution("wide")
    mix = D.training_mixture(1.0, "wide")
    assert m.names == tuple(f for f, _g, _n in mix) and m.weights == tuple(float(n) for _f, _g, n in mix)
    assert m.generators[m.names.index("extreme_wide")] == mix[m.names.index("extreme_wide")][1]
    assert FT.scenario_distribution("default") == D.ScenarioGenerator()


def test_fine_tuning_is_deterministic_with_a_seed():
    def once():
        m, _w, _a, _c = FT.build_model(INIT, n_envs=2, seed=5, ppo={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
                                       value_warmup=0)
        _F, StepLabels = FT._ppo_class()
        m.learn(total_timesteps=64, callback=StepLabels(float("inf"), log=lambda *a: None))
        m.get_env().close()
        return m.policy.export()
    a, b = once(), once()
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_checkpoints_are_kept_and_the_best_on_the_tuning_flights_is_written(tmp_path, tiny_data):
    """With --checkpoint-every the card lists every kept network with its rule's tuning row, and the
    folder holds the one train.detector.select_checkpoint picks (its weights and its rule)."""
    from train import detector as D
    out = _tiny(str(tmp_path / "ftc"), tiny_data, value_warmup=0, checkpoint_every=64, scenarios="wide")
    card = json.load(open(os.path.join(out, "detector.json")))
    assert card["training"]["env"]["scenarios"] == "wide"
    rows = card["training"]["checkpoints"]
    assert [r["steps"] for r in rows] == [64, 128]
    best = rows[D.select_checkpoint(rows)]
    assert card["training"]["kept_steps"] == best["steps"]
    assert (card["decision_rule"]["threshold"], card["decision_rule"]["persistence"]) == \
        (best["threshold"], best["persistence"])
    for k in FT.CHECKPOINT_KEYS:
        assert card["rule_on_tuning_suites"][k] == best[k], k
    with pytest.raises(ValueError, match="--checkpoint-every"):
        FT.run(INIT, str(tmp_path / "o"), checkpoint_every=-1)
    with pytest.raises(ValueError, match=r"--tuning-suites must be distinct names"):
        FT.run(INIT, str(tmp_path / "o"), tuning_suites="dev,wide")
    with pytest.raises(ValueError, match=r"--scenarios must be one of \['default', 'standard', 'wide'\]"):
        FT.run(INIT, str(tmp_path / "o"), scenarios="everything")
    assert not os.path.exists(tmp_path / "o")
