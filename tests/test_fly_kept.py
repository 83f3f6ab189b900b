"""PlantBatch.fly_kept: the keep-flights that training records and the observability index uses."""
import numpy as np
import pytest

from hydro_env.config import EnvConfig
from hydro_env.env_core import FEATURE_SCALE, PlantBatch
from hydro_env.scenarios import ScenarioGenerator
from hydro_env.vector_env import ElevatorOMFVectorEnv

GEN = ScenarioGenerator(duration_s=1.0, segment_duration_range_s=(0.2, 0.8), healthy_fraction=0.3)


def _scenarios(n=3):
    return GEN.suite("fly_kept", n)


def test_fly_kept_is_the_vector_envs_keep_flight():
    """Frame for frame the features the native batch observes, and its budget used, step by step."""
    sc = _scenarios()
    cfg = EnvConfig(decision_frames=10, window_frames=10)
    flown = PlantBatch(cfg, len(sc), parallel=True).fly_kept(sc)
    venv = ElevatorOMFVectorEnv(num_envs=len(sc), config=cfg)
    obs, _ = venv.reset(options={"scenarios": sc})
    steps = flown.budget_used.shape[1] - 1
    assert flown.features.shape == (len(sc), 1 + steps * 10, len(FEATURE_SCALE))
    np.testing.assert_allclose(flown.features[:, 0] / FEATURE_SCALE, obs.reshape(len(sc), 10, -1)[:, -1], rtol=1e-6)
    for k in range(steps):
        obs, _r, _te, _tr, info = venv.step(np.zeros(len(sc), dtype=np.int64))
        seen = flown.features[:, 1 + k * 10:1 + (k + 1) * 10] / FEATURE_SCALE
        np.testing.assert_allclose(seen, obs.reshape(len(sc), 10, -1), rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(flown.budget_used[:, k + 1], info["budget_used"])
    assert steps == int(np.ceil((flown.n_frames.max() - 1) / 10)) and (flown.diverged_step == -1).all()
    by_frame = flown.budget_by_frame()
    assert by_frame.shape == flown.features.shape[:2] and by_frame[:, 0].tolist() == [0.0] * len(sc)
    np.testing.assert_array_equal(by_frame[:, 10::10], flown.budget_used[:, 1:])


def test_fly_kept_same_in_serial_and_parallel_and_any_step_length():
    sc = _scenarios()
    a = PlantBatch(EnvConfig(decision_frames=10, window_frames=10), 3, parallel=True).fly_kept(sc)
    b = PlantBatch(EnvConfig(decision_frames=5, window_frames=5), 3, parallel=False).fly_kept(sc)
    j = min(a.features.shape[1], b.features.shape[1])
    np.testing.assert_array_equal(a.features[:, :j], b.features[:, :j])
    np.testing.assert_array_equal(a.budget_used[:, 1:], b.budget_used[:, 2::2][:, :a.budget_used.shape[1] - 1])


def test_fly_kept_refuses_a_wrong_count_before_any_reset():
    batch = PlantBatch(EnvConfig(), 2)
    with pytest.raises(ValueError, match=r"scenarios: one per plant is needed, 2; got 3"):
        batch.fly_kept(_scenarios(3))
    assert not batch.ready and batch.scenarios == [None, None]


def test_fly_kept_names_the_step_where_a_plant_diverged():
    """A plant whose state is corrupted at step 3: that step is named, the others fly on untouched."""
    sc = _scenarios()
    cfg = EnvConfig(decision_frames=10, window_frames=10)
    clean = PlantBatch(cfg, 3).fly_kept(sc)
    batch = PlantBatch(cfg, 3)
    real, calls = batch.step, []

    def corrupt_at_3(actions):
        if len(calls) == 3:
            batch.x[1, 0] = np.nan
        calls.append(1)
        return real(actions)
    batch.step = corrupt_at_3
    hit = batch.fly_kept(sc)
    assert hit.diverged_step.tolist() == [-1, 3, -1]
    np.testing.assert_array_equal(hit.features[[0, 2]], clean.features[[0, 2]])
    np.testing.assert_array_equal(hit.budget_used[1, :4], clean.budget_used[1, :4])


def test_fly_kept_flies_to_the_longest_flight_and_a_short_one_as_alone():
    short = GEN.suite("fly_kept_short", 1)[0]
    long = ScenarioGenerator(duration_s=1.4, segment_duration_range_s=(0.2, 0.8)).suite("fly_kept_long", 1)[0]
    cfg = EnvConfig(decision_frames=10, window_frames=10)
    both = PlantBatch(cfg, 2, parallel=True).fly_kept([short, long])
    alone = PlantBatch(cfg, 1).fly_kept([short])
    assert both.n_frames.tolist() == [500, 700] and both.features.shape[1] == 1 + 70 * 10
    assert alone.features.shape[1] == 1 + 50 * 10
    np.testing.assert_array_equal(both.features[0, :501], alone.features[0])
    np.testing.assert_array_equal(both.budget_used[0, :51], alone.budget_used[0])
