"""OMF datasets in Minari: record, load, labels, card, recover in a fresh process, bit-for-bit replay."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

minari = pytest.importorskip("minari")

import hydro_env  # noqa: E402
from evaluate.benchmark import datasets as D  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DTYPES = {float: np.float64, int: np.int64, bool: np.bool_}


@pytest.fixture()
def dpath(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    return tmp_path


@pytest.mark.parametrize("fmt", ["hdf5", "arrow"])
def test_record_load_labels_card_and_replay(dpath, fmt):
    scenarios, name = D.scenarios_for("smoke", 4)  # 4 s flights, healthy and OMF
    assert {sc.omf is None for sc in scenarios} == {True, False}
    ds_id = f"hydro_omf/t-{fmt}-v0"
    D.record("fusion", scenarios, ds_id, fmt, str(dpath), suite_name=name)
    ds = minari.load_dataset(ds_id)
    assert ds.total_episodes == 4
    labels = D.damaging_labels(scenarios)
    for i, sc in enumerate(scenarios):
        ep = ds[i]
        n = len(ep.actions)
        assert ep.observations.shape == (n + 1, 90) and sorted(ep.infos) == sorted(k for k, _ in hydro_env.INFO_KEYS)
        for k, t in hydro_env.INFO_KEYS:
            assert ep.infos[k].shape == (n + 1,) and ep.infos[k].dtype == DTYPES[t], k
        assert D.episode_scenario(ds, i) == sc
        inf = ep.infos
        assert np.all(inf["damaging"] == labels[i])  # the keep reference's label, from the first step
        if sc.omf is None:
            assert not inf["omf_active"].any() and np.all(inf["omf_kind"] == 0) and np.all(inf["omf_lane"] == 0)
        else:
            assert np.array_equal(inf["omf_active"], inf["time_s"] >= sc.omf.onset_s)
            assert hydro_env.OMF_KIND_NAMES[inf["omf_kind"][0]] == sc.omf.kind
            assert np.all(inf["omf_lane"] == sc.omf.lane)
        assert ep.rewards.sum() == pytest.approx(sum(inf[f"reward_{t}"][1:].sum() for t in
                                                     ("damage", "false_passivation", "structure", "surface_lost")))
        assert np.array_equal(D.replay(ds, i), ep.observations)  # bit for bit
    card = ds.storage.metadata["description"]
    fields = json.loads(card.split("```json\n")[1].split("```")[0])
    from evaluate.benchmark.suites import suite_hash
    assert fields["suite_hash"] == suite_hash(scenarios) and fields["flights"] == 4
    assert fields["env_spec"]["id"] == hydro_env.ENV_ID and fields["packages"]["minari"] == minari.__version__
    assert len(fields["git_commit"]) >= 40 or fields["git_commit"] == "unknown"
    with pytest.raises(ValueError, match="--force"):
        D.record("fusion", scenarios[:1], ds_id, fmt, str(dpath))


def test_recover_environment_and_replay_in_a_fresh_process(dpath):
    scenarios, name = D.scenarios_for(None, 2, seed=3)  # two default 10 s flights
    D.record("force_fight", scenarios, "hydro_omf/fresh-v0", "hdf5", str(dpath), reference=False, suite_name=name)
    code = ("import minari, numpy as np; from evaluate.benchmark import datasets as D; "
            "ds = minari.load_dataset('hydro_omf/fresh-v0'); env = ds.recover_environment(); "
            "print(type(env.unwrapped).__name__, env.spec.max_episode_steps, "
            "all(np.array_equal(D.replay(ds, i, env), ds[i].observations) for i in range(ds.total_episodes)))")
    env = dict(os.environ, MINARI_DATASETS_PATH=str(dpath),
               PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=str(dpath))
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-3:] == ["ElevatorOMFEnv", "500", "True"]


def test_dataset_command_line_and_bad_input(dpath, capsys):
    from evaluate.__main__ import main
    assert main(["dataset", "--monitor", "fusion", "--suite", "smoke", "--n", "1", "--out", str(dpath),
                 "--format", "arrow", "--no-reference"]) == 0
    assert "1 flights" in capsys.readouterr().out
    assert minari.load_dataset("hydro_omf/smoke-fusion-v0").total_episodes == 1
    assert main(["dataset", "--monitor", "fusion", "--suite", "smoke", "--n", "1", "--out", str(dpath),
                 "--format", "csv"]) == 2
    assert "--format" in capsys.readouterr().err
    assert main(["dataset", "--monitor", "fusion", "--out", str(dpath)]) == 2  # neither --suite nor --n
    assert main(["dataset", "--monitor", "fusion", "--n", "0", "--out", str(dpath)]) == 2


def test_minari_data_collector_runs_the_env(dpath):
    """Minari's own collector (needs jax, minari[create]) over the registered env: infos stored, no crash
    on its minari_autoseed reset option."""
    pytest.importorskip("jax")
    import gymnasium as gym
    from hydro_env.scenarios import ScenarioGenerator
    gen = ScenarioGenerator(duration_s=0.4, segment_duration_range_s=(0.1, 0.4), gust_duration_range_s=(0.1, 0.2),
                            healthy_fraction=0.0)
    env = minari.DataCollector(gym.make(hydro_env.ENV_ID, scenario_generator=gen), record_infos=True)
    for seed in range(2):
        env.reset(seed=seed, options={"minari_autoseed": True})
        done, k = False, 0
        while not done:
            _o, _r, term, trunc, _i = env.step(1 if k == 5 else 0)  # passivates mid-flight
            done, k = term or trunc, k + 1
    ds = env.create_dataset("hydro_omf/collector-v0", algorithm_name="test")
    assert ds.total_episodes == 2 and ds[0].infos["passivated_1"][-1]
