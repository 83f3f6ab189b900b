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
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP  # Gymnasium's default
    assert venv.max_episode_steps == hydro_env.MAX_EPISODE_STEPS == 500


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
        assert len(srew) == steps and not np.array_equal(vobs[:, i], vobs[:, (i + 1) % n])  # distinct flights
    assert venv.batch.passivated_at[1, 0] == pytest.approx(20 * 0.02 + 0.002)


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
    with pytest.raises(ValueError, match="options must be a dict"):
        env.reset(options=["scenario"])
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
    assert info["reward_structure"] == -1.0 and info["damaging"] == 1  # kept to the spent budget: damaging
    assert total == pytest.approx(-info["budget_used"] - 1.0, rel=1e-6)
    env.reset(options={"scenario": sc})
    for k in range(300):
        a = 1 if k == 30 else 0  # 0.62 s: 0.12 s after the onset
        _o, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert trunc and not term
    assert info["correct_isolation"] is True and info["damaging"] == -1  # passivated before it showed
    assert info["detection_time_s"] == pytest.approx(0.062 * 10, abs=0.03)
    assert info["budget_used"] < 0.5
    # a healthy flight: passivating is a false passivation, passivating both loses the surface
    env.reset(options={"scenario": Scenario(seed=4, duration_s=1.0)})
    _o, r, term, _t, info = env.step(2)
    assert info["reward_false_passivation"] == -1.0 and not term and info["damaging"] == 0
    _o, r, term, _t, info = env.step(1)
    assert term and info["reward_surface_lost"] == -1.0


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
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=256)
    assert any(not bool((a == b.detach()).all()) for a, b in zip(before, model.policy.parameters()))  # it trained
    obs = venv.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (4,) and venv.action_space.contains(act[0])
    assert model.num_timesteps == 256
    # the adapter drives SB3's bootstrapping: episodes were counted, each terminal observation an obs
    assert len(model.ep_info_buffer) > 0 and all(np.isfinite(e["r"]) for e in model.ep_info_buffer)
    assert venv.venv.venv.autoreset_mode == gym.vector.AutoresetMode.SAME_STEP


# ------------------------------------------------------------------ info schema, vector modes, spec
# 10-step flights: autoresets come fast
TINY = ScenarioGenerator(duration_s=0.2, segment_duration_range_s=(0.1, 0.2), healthy_fraction=0.5,
                         onset_fraction_range=(0.0, 0.3), gust_duration_range_s=(0.1, 0.2))
KEYS = [k for k, _t in hydro_env.INFO_KEYS]


def _check_info(info):
    assert list(info) == KEYS
    for k, t in hydro_env.INFO_KEYS:
        assert type(info[k]) is t, (k, info[k])


def test_info_has_one_flat_schema_on_healthy_and_omf_flights():
    env = ElevatorOMFEnv(scenario_generator=TINY)
    seen = set()
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        _check_info(info)
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(0)
            _check_info(info)
            done = term or trunc
            assert r == pytest.approx(sum(info[f"reward_{t}"] for t in ("damage", "false_passivation", "structure",
                                                                       "surface_lost")))
        omf = env.batch.scenarios[0].omf
        seen.add(omf is None)
        if omf is None:
            assert (info["omf_lane"], info["omf_kind"], info["omf_present"], info["damaging"]) == (0, 0, False, 0)
            assert info["omf_onset_s"] == np.inf and info["omf_frequency_hz"] == info["omf_amplitude"] == 0.0
        else:
            assert info["omf_lane"] == omf.lane and hydro_env.OMF_KIND_NAMES[info["omf_kind"]] == omf.kind
            assert info["omf_onset_s"] == omf.onset_s and info["omf_active"] == (info["time_s"] >= omf.onset_s)
            assert info["damaging"] in (0, 1)  # kept to its end: known
        assert info["detection_time_s"] == np.inf and not info["diverged"] and info["diverged_state"] == -1
    assert seen == {True, False}
    # the label passed in by a recorder holds from the first step; a healthy flight refuses "damaging"
    sc = next(s for s in (TINY.sample(k) for k in range(50)) if s.omf is not None)
    _o, info = env.reset(options={"scenario": sc, "damaging": True})
    assert info["damaging"] == 1
    healthy = next(s for s in (TINY.sample(k) for k in range(50)) if s.omf is None)
    with pytest.raises(ValueError, match="healthy"):
        env.reset(options={"scenario": healthy, "damaging": 1})
    with pytest.raises(ValueError, match="damaging"):
        env.reset(options={"scenario": sc, "damaging": 2})


def _run_vector(venv, seed, n_steps, rng_seed=3):
    rng = np.random.default_rng(rng_seed)
    obs, info = venv.reset(seed=seed)
    out = [(obs, None, None, None, info)]
    for _ in range(n_steps):
        a = np.where(rng.random(venv.num_envs) < 0.03, rng.integers(1, 3, venv.num_envs), 0)
        out.append(venv.step(a))
    return out


def _same(a, b, where):
    if isinstance(a, dict):
        assert sorted(a) == sorted(b), where
        for k in a:
            _same(a[k], b[k], f"{where}[{k}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert a.shape == b.shape, where
        for x, y in zip(a, b):
            assert (x is None and y is None) or np.array_equal(x, y), where
    elif a is None:
        assert b is None, where
    else:
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape, (where, a.dtype, b.dtype)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), where


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_native_sync_and_async_vectors_agree(mode):
    """Same seeds, same random actions: identical obs, rewards, ends and infos through several autoresets
    of mixed healthy / OMF batches, in both autoreset modes."""
    n, steps = 3, 34
    mode_ = gym.vector.AutoresetMode(mode)
    native = gym.make_vec(ENV_ID, num_envs=n, scenario_generator=TINY, autoreset_mode=mode_)
    ref = _run_vector(native, 40, steps)
    dones = sum(int(np.sum(r[2] | r[3])) for r in ref[1:])
    assert dones >= 3 * n  # several autoresets each
    omf = {bool(r[4]["omf_present"][i]) for r in ref for i in range(n)}
    assert omf == {True, False}
    for vmode in ("sync", "async"):
        venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode=vmode, scenario_generator=TINY,
                            vector_kwargs={"autoreset_mode": mode_})
        try:
            got = _run_vector(venv, 40, steps)
        finally:
            venv.close()
        for k, (a, b) in enumerate(zip(ref, got)):
            for j, name in enumerate(("obs", "reward", "terminated", "truncated", "info")):
                _same(a[j], b[j], f"{vmode} step {k} {name}")


def test_gymnasium_vector_wrappers_run_on_the_native_batch():
    from gymnasium.wrappers import vector as vw
    venv = gym.make_vec(ENV_ID, num_envs=2, scenario_generator=TINY)
    venv = vw.RecordEpisodeStatistics(vw.NormalizeObservation(vw.FlattenObservation(venv)))
    venv.reset(seed=0)
    episodes = 0
    for _ in range(25):
        _o, _r, term, trunc, info = venv.step(np.zeros(2, dtype=np.int64))
        if "episode" in info:
            episodes += int(info["_episode"].sum())
            assert np.all(info["episode"]["l"][info["_episode"]] == 10)  # 0.2 s = 10 steps
    assert episodes >= 4


def test_spec_round_trip_unknown_options_and_time_limit():
    gen = ScenarioGenerator(duration_s=0.4, segment_duration_range_s=(0.1, 0.4), gust_duration_range_s=(0.1, 0.2),
                            healthy_fraction=0.0, lanes=(2,), noise={"lvdt_noise_in": 0.0})
    env = gym.make(ENV_ID, scenario_generator=gen, reward={"damage_weight": 2.0})
    env2 = gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert env2.unwrapped.generator == gen and env2.unwrapped.reward_config.damage_weight == 2.0
    o1, i1 = env.reset(seed=5)
    o2, i2 = env2.reset(seed=5, options={"minari_autoseed": False})  # Minari's option: ignored, no warning
    assert np.array_equal(o1, o2) and i1["omf_lane"] == 2
    for kwargs in ({"scenario_generator": {"duration": 1.0}}, {"reward": {"damage": 1.0}}):
        with pytest.raises(ValueError, match="unknown field"):
            ElevatorOMFEnv(**kwargs)
    with pytest.warns(UserWarning, match="ignored"):
        env2.reset(seed=5, options={"scenrio": None})
    # a default flight ends (the env truncates itself) at the registration's TimeLimit, not before or after
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 500
    env.reset(seed=1)
    k, term, trunc = 0, False, False
    while not (term or trunc):
        _o, _r, term, trunc, info = env.step(0)
        k += 1
    assert term or (k == 500 and info["time_s"] == pytest.approx(10.002))
    assert hydro_env.env.flight_steps(10.0) == 500


def test_bad_actions_step_before_reset_and_atomic_batched_reset():
    env = ElevatorOMFEnv(scenario_generator=SHORT)
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (True, np.bool_(True), np.array([[2]]), np.array([1]), 2.0):
        with pytest.raises(ValueError, match="0 \\(keep\\), 1 .*2"):
            env.step(bad)
    env.step(np.array(1))  # a 0-d integer array is one integer
    venv = ElevatorOMFVectorEnv(num_envs=2, scenario_generator=SHORT)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros(2, dtype=np.int64))
    venv.reset(seed=0)
    for bad in (np.array([True, False]), np.array([[2], [0]]), np.array([0.0, 1.0])):
        with pytest.raises(ValueError, match="actions? must"):
            venv.step(bad)
    before = venv.batch.fork()
    good = Scenario(seed=1, duration_s=1.0).to_dict()
    bad_sc = dict(good, duration_s=-1.0)
    with pytest.raises(ValueError, match="duration_s"):
        venv.reset(options={"scenarios": [good, bad_sc]})
    for k, v in vars(before).items():  # nothing was reset: plant 0 still flies seed 0's flight
        if isinstance(v, np.ndarray):
            assert np.array_equal(v, getattr(venv.batch, k), equal_nan=True), k
    assert venv.batch.scenarios == before.scenarios
    # a second flight that diverges in its first frame (reset runs one frame) leaves the batch as it was too
    from hydro_env.simulate import PlantDivergedError
    boom = ElevatorOMFVectorEnv(num_envs=2, scenario_generator=SHORT)
    boom.reset(seed=0)
    before = boom.batch.fork()
    real = boom.batch.reset_prepared

    def diverge_second(i, prepared):
        if i == 1:
            raise PlantDivergedError("plant 1 diverged in the first frame of its flight")
        real(i, prepared)
    boom.batch.reset_prepared = diverge_second
    with pytest.raises(PlantDivergedError):
        boom.reset(seed=5)
    assert np.array_equal(boom.batch.x, before.x) and boom.batch.scenarios == before.scenarios


def test_a_diverging_plant_ends_only_its_own_flight():
    from hydro_env.plant import layout as L
    n = 3
    ref = ElevatorOMFVectorEnv(num_envs=n, scenario_generator=SHORT)
    venv = ElevatorOMFVectorEnv(num_envs=n, scenario_generator=SHORT)
    ro, _ = ref.reset(seed=7)
    vo, _ = venv.reset(seed=7)
    acts = np.zeros(n, dtype=np.int64)
    for _ in range(5):
        ref.step(acts)
        prev_obs = venv.step(acts)[0]
    venv.batch.x[1, 0] = np.nan  # plant 1's state corrupted
    ro, rr, rte, rtr, ri = ref.step(acts)
    vo, vr, vte, vtr, vi = venv.step(acts)
    assert vtr[1] and not vte[1] and vi["diverged"][1] and vr[1] == 0.0
    assert hydro_env.STATE_NAMES[vi["diverged_state"][1]] in L.STATE_NAMES and np.array_equal(vo[1], prev_obs[1])
    others = [0, 2]
    assert np.array_equal(vo[others], ro[others]) and np.array_equal(vr[others], rr[others])
    assert not vtr[others].any() and not vi["diverged"][others].any()
    assert np.array_equal(venv.batch.d[:, L.D_FRAME][others], venv.batch.frame[others])  # clocks in step
    # NEXT_STEP: the diverged flight starts over at the next step, the others fly on untouched
    ro, rr, *_ = ref.step(acts)
    vo, vr, vte, vtr, vi = venv.step(acts)
    assert np.array_equal(vo[others], ro[others]) and not vi["diverged"][1] and vi["time_s"][1] == 0.002
    assert np.all(np.isfinite(vo)) and vr[1] == 0.0
    # the single env truncates the same way
    env = ElevatorOMFEnv(scenario_generator=SHORT)
    env.reset(seed=7)
    env.batch.x[0, 0] = np.inf
    _o, r, term, trunc, info = env.step(0)
    assert trunc and not term and info["diverged"] and r == 0.0


@pytest.mark.parametrize("omf_lane, act_lane, act_at_s, verdict", [
    (0, 2, 0.5, "false_passivation"), (1, 1, 1.5, "detection"), (1, 1, 0.5, "early"), (2, 1, 1.5, "wrong_lane")])
def test_outcome_record_says_what_a_passivation_was(omf_lane, act_lane, act_at_s, verdict):
    """env.outcome() is hydro_env.outcome's record of the flight: a passivation of the failed lane
    after the onset is a detection (at its latched time), before it early, of the other lane wrong,
    on a healthy flight false; the reward's false-passivation term agrees."""
    from hydro_env.outcome import OUTCOME_KEYS, passivation_verdict
    d = {"seed": 5, "duration_s": 2.0}
    if omf_lane:
        d["omf"] = {"kind": "electrical_liquid", "lane": omf_lane, "onset_s": 1.0, "frequency_hz": 3.0,
                    "amplitude": 2.0, "waveform": "sine", "phase_rad": 0.0}
    env = ElevatorOMFEnv()
    env.reset(options={"scenario": Scenario.from_dict(d)})
    false_term, t_act = [], None
    for k in range(200):
        t = env.batch.frame[0] * env.batch.frame_s
        a = act_lane if t_act is None and t >= act_at_s else 0
        t_act = t if a else t_act
        _o, _r, term, trunc, info = env.step(a)
        if a:
            false_term.append(info["reward_false_passivation"])
        if term or trunc:
            break
    o = env.outcome()
    assert tuple(o) == OUTCOME_KEYS and passivation_verdict(omf_lane, 1.0, act_lane, t_act) == verdict
    assert o["detected"] == (verdict == "detection") and o["early_passivation"] == (verdict == "early")
    assert o["wrong_lane"] == (verdict == "wrong_lane") and o["false_passivation"] == (verdict == "false_passivation")
    assert o[f"passivated_{act_lane}"] and not o[f"passivated_{3 - act_lane}"]
    assert o["detection_time_s"] == (pytest.approx(t_act) if verdict == "detection" else None)
    assert (false_term[0] < 0) == (verdict != "detection")  # the reward penalises all but a detection
    assert o["flight_s"] == pytest.approx(info["time_s"]) and o["budget_used"] == pytest.approx(info["budget_used"])
