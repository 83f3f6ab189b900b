"""Learned detectors: the numpy monitor is the trained network, replays equal flights, the lane
mirror is exact, the decision rule, the labels, loading without code, and the training command."""
import json
import math
import os

import numpy as np
import pytest

from evaluate.benchmark.scoring import leaderboard_row, wilson_interval
from evaluate.benchmark.suites import suite_scenarios
from monitors.registry import make_monitor
from hydro_env.env import ElevatorOMFEnv
from monitors.learned import (DecisionRule, LearnedMonitor, CNNWeights, check_architecture, first_action,
                              input_channels, is_detector, mirror_channels, n_channels, probabilities,
                              RuleState)
from monitors.residual import KV_IN_S_PER_MA, valve_velocity_residual_in_s

torch = pytest.importorskip("torch")
from train import detector as D  # noqa: E402


@pytest.fixture(scope="module")
def flights():
    sc = suite_scenarios("smoke")[:6]
    return sc, D.fly_keep(sc, family="smoke")


@pytest.fixture(scope="module", params=["base", "valve_residual"])
def net_and_weights(request):
    torch.manual_seed(3)
    net, arch = D.build_network(250, channel_set=request.param)
    assert arch.get("channel_set", "base") == request.param
    with torch.no_grad():  # biases away from 0 so that ReLUs and classes are exercised
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return net, arch, D.as_nets(net.export(), arch).members[0][0]


def _inputs(window, arch):
    return input_channels(window, arch.get("channel_set", "base"))


class _FakeTime:
    """A wall clock moved by the optimiser: every AdamW step (the calibration's and the run's)
    takes ``dt`` seconds, and ``jumps`` adds seconds after a given step; the learning rate of every
    step is recorded. Independent of how often the training reads the clock."""
    def __init__(self, dt: float, jumps: dict | None = None):
        self.t, self.dt, self.steps, self.jumps, self.lrs = 0.0, dt, 0, dict(jumps or {}), []

    def __call__(self):
        return self.t


def _train(flights, monkeypatch, clock: _FakeTime, updates: int, minutes: float):
    real_step = torch.optim.AdamW.step

    def step(opt, *a, **k):
        clock.lrs.append(opt.param_groups[0]["lr"])
        clock.steps += 1
        clock.t += clock.dt + clock.jumps.get(clock.steps, 0.0)
        return real_step(opt, *a, **k)
    monkeypatch.setattr(torch.optim.AdamW, "step", step)
    cfg = D.TrainConfig(window_frames=125, batch_size=64, max_updates=updates, minutes=minutes, seed=5)
    net, _arch, curve, schedule = D.train_network(flights[1], D.step_labels(flights[1])[1], cfg,
                                                  log=lambda *a: None, clock=clock)
    monkeypatch.setattr(torch.optim.AdamW, "step", real_step)
    schedule = {k: v for k, v in schedule.items() if k != "loop_s"}
    return net.export(), curve, schedule


def test_training_schedule_is_fixed_before_the_first_update(flights, monkeypatch):
    """The weights depend on the seed and the data, not on the clock: a run whose wall clock jumps
    by two thirds of the budget mid-run is the run whose clock ran evenly, and every update's
    learning rate is the cosine over the horizon. A budget that holds fewer updates than asked
    becomes the horizon, and asking for that many repeats the run exactly; a budget that runs out
    mid-run ends it and says so."""
    import math
    cal, n = D.CALIBRATION_UPDATES, D.CALIBRATION_UPDATES + 16

    def rates(h):
        return [2e-3 * 0.5 * (1 + math.cos(math.pi * (u / h))) for u in range(h)]
    even = _FakeTime(0.01)
    w_even, _c, s_even = _train(flights, monkeypatch, even, n, minutes=10)
    jump = _FakeTime(0.01, {cal + 5: 400.0})  # 400 s of a 600-s budget, 5 updates into the run
    w_jump, _c, s_jump = _train(flights, monkeypatch, jump, n, minutes=10)
    assert s_even == s_jump == {"horizon_updates": n, "updates": n, "stopped_by": "updates",
                                "calibrated_updates_per_s": 100.0}
    assert all(np.array_equal(w_even[k], w_jump[k]) for k in w_even)
    assert even.lrs[cal:] == jump.lrs[cal:] == rates(n)  # exactly, the formula of the shipped runs
    assert even.lrs[:cal] == [2e-3] * cal  # the throw-away calibration
    # 20 updates/s measured, 1.1 s of a 2.3-s budget left after the calibration: 0.95 * 22 -> 20
    fit_clock = _FakeTime(0.05)
    fitted, curve, s_fit = _train(flights, monkeypatch, fit_clock, n, minutes=2.3 / 60)
    assert s_fit == {"horizon_updates": 20, "updates": 20, "stopped_by": "updates", "calibrated_updates_per_s": 20.0}
    assert curve[-1]["update"] == 20 and fit_clock.lrs[cal:] == rates(20)
    again, _c, s_again = _train(flights, monkeypatch, _FakeTime(0.01), 20, minutes=10)
    assert s_again["horizon_updates"] == 20 and s_again["calibrated_updates_per_s"] is None  # too few to time
    assert all(np.array_equal(fitted[k], again[k]) for k in fitted)
    assert not all(np.array_equal(fitted[k], w_even[k]) for k in fitted)
    _w, curve, s_out = _train(flights, monkeypatch, _FakeTime(0.01, {cal + 3: 700.0}), n, minutes=10)
    assert (s_out["stopped_by"], s_out["updates"], s_out["horizon_updates"]) == ("minutes", 3, n)
    assert curve[-1]["update"] == 3
    _w, _c, s_one = _train(flights, monkeypatch, _FakeTime(100.0), n, minutes=0.5)  # spent by the calibration
    assert (s_one["horizon_updates"], s_one["updates"]) == (1, 1)  # still one update, not an untrained network


def test_numpy_forward_is_the_torch_network(flights, net_and_weights):
    _sc, fl = flights
    net, arch, w = net_and_weights
    ends = np.array([11, 301, 1201, 2001, 1991, 1501])
    x = _inputs(D.windows(fl, np.arange(6), ends, arch["window_frames"]), arch)
    assert x.shape == (6, n_channels(arch.get("channel_set", "base")), arch["window_frames"])
    with torch.no_grad():
        z = net(torch.from_numpy(x)).numpy()
    assert np.abs(z).max() > 1e-2  # not a trivial all-zero network
    np.testing.assert_allclose(w.logits(x), z, rtol=1e-4, atol=1e-5)


def test_lane_mirror_is_exact(flights, net_and_weights):
    _sc, fl = flights
    _net, arch, w = net_and_weights
    x = _inputs(D.windows(fl, np.arange(6), np.full(6, 1501), arch["window_frames"]), arch)
    p = probabilities(w, x)
    pm = probabilities(w, mirror_channels(x))
    np.testing.assert_allclose(pm, p[:, [0, 2, 1]], atol=1e-6)
    assert not np.allclose(p[:, 1], p[:, 2])  # the lanes are told apart
    # mirroring the physical window (lanes swapped) is mirroring the channels
    win = D.windows(fl, np.arange(6), np.full(6, 1501), arch["window_frames"])
    swapped = win[..., [1, 0, 3, 2, 5, 4, 6, 8, 7]]
    np.testing.assert_allclose(_inputs(swapped, arch), mirror_channels(x), atol=1e-6)


def test_monitor_in_the_env_equals_the_replayed_trace(tmp_path, flights, net_and_weights):
    sc, fl = flights
    _net, arch, w = net_and_weights
    D.write_detector(str(tmp_path / "det"), _net.export(), arch, DecisionRule(0.99, 2), {"name": "det"})
    m = LearnedMonitor(str(tmp_path / "det"))
    assert m.name == "det" and m.rule == DecisionRule(0.99, 2)
    traces = D.probability_traces(w, arch, fl)
    k = 1  # a flight with an OMF: the trace must follow it too
    env = ElevatorOMFEnv()
    obs, _ = env.reset(options={"scenario": sc[k]})
    m.reset(sc[k].seed)
    m.probabilities(obs)
    got = []
    for _ in range(traces.shape[1]):
        obs, _r, term, trunc, _i = env.step(0)
        got.append(m.probabilities(obs))
        if term or trunc:
            break
    np.testing.assert_allclose(np.array(got), traces[k, :len(got)], atol=1e-6)


def test_decision_rule_and_monitor_act_agree(tmp_path, net_and_weights):
    p = np.zeros((12, 3))
    p[:, 0] = 1.0
    p[3:5] = [0.0, 0.95, 0.05]  # two steps for lane 1: not enough for persistence 3
    p[6] = [0.0, 0.2, 0.8]
    p[7:10] = [0.0, 0.03, 0.97]  # lane 2 above 0.9 from step 7 (step 6 is below): the third such step is 9
    assert first_action(p, DecisionRule(0.9, 3)) == (9, 2)
    assert first_action(p, DecisionRule(0.75, 3)) == (8, 2)
    assert first_action(p, DecisionRule(0.9, 2)) == (4, 1)
    assert first_action(p, DecisionRule(0.99, 1)) == (-1, 0)
    with pytest.raises(ValueError, match="threshold"):
        DecisionRule(1.5, 1)
    with pytest.raises(ValueError, match="persistence"):
        DecisionRule(0.5, 0)


def test_labels_follow_the_onset(flights):
    _sc, fl = flights
    end, y = D.step_labels(fl)
    n_act = D.decision_steps(fl)
    assert (y[np.arange(len(fl)), n_act] == -1).all()  # the end's observation is never acted on: no label
    for f in range(len(fl)):
        assert (y[f, n_act[f]:] == -1).all() and (y[f, :n_act[f]] >= 0).all()
        y_f = y[f, :n_act[f]]
        end_f = end[f, :n_act[f]]
        if fl.lane[f] == 0:
            assert (y_f == 0).all()
        else:
            t = end_f * D.FRAME_S
            assert (y_f[t >= fl.onset_s[f] + D.FRAME_S] == fl.lane[f]).all()
            assert (y_f[t < fl.onset_s[f]] == 0).all()
            assert (y_f > 0).any() and (y_f == 0).any()


def test_teacher_labels_latch_the_teachers_decision(flights):
    from train.supervised import teacher_labels
    sc, fl = flights
    keep = teacher_labels(fl, "keep")
    assert (keep[keep >= 0] == 0).all() and (keep == -1).any()
    lab = teacher_labels(fl, "fusion")
    # the teacher flown in the env acts at the step where its labels turn on, on the same lane
    from evaluate.benchmark.flights import fly
    n_act = D.decision_steps(fl)
    assert (lab[np.arange(len(fl)), n_act] == -1).all()
    for f in range(len(fl)):
        o = fly(make_monitor("fusion"), sc[f])
        lanes = [ln for ln in (1, 2) if o[f"passivated_{ln}"]]
        lab_f = lab[f, :n_act[f]]
        if not lanes:
            assert (lab_f == 0).all()
        else:
            k = int(np.argmax(lab_f > 0))
            assert lab_f[k] == lanes[0] and (lab_f[k:] == lanes[0]).all() and (lab_f[:k] == 0).all()
            if o["detected"]:  # label k is the window ending at frame 1 + 10 (k + 1), latched then
                assert math.isclose(o["detection_time_s"], (11 + 10 * k) * D.FRAME_S)
    assert (lab > 0).any()  # fusion acts on some of these flights: the comparison above was exercised


def test_detector_loading_runs_no_code(tmp_path):
    folder = tmp_path / "evil"
    folder.mkdir()
    np.savez(folder / "detector.npz", **{"conv0.weight": np.array([object()], dtype=object)})
    (folder / "detector.json").write_text(json.dumps({"architecture": {"strides": [1], "window_frames": 10},
                                                      "decision_rule": {"threshold": 0.9, "persistence": 1}}))
    assert is_detector(str(folder))
    with pytest.raises(ValueError, match="pickle"):
        LearnedMonitor(str(folder))
    assert not is_detector(str(tmp_path))


def test_wilson_interval():
    lo, hi = wilson_interval(0, 1000)
    assert lo == 0.0 and 0.0038 < hi < 0.0039  # the "0 in 1,000" bound the stress target uses
    lo, hi = wilson_interval(28, 28)
    assert hi == 1.0 and 0.87 < lo < 0.89
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_metrics_small_liquid_and_intervals():
    base = {"lane": 1, "onset_s": 1.0, "frequency_hz": 1.0, "flight_s": 10.0, "budget_used": 0.1,
            "passivated_1": True, "passivated_2": False, "wrong_lane": False, "false_passivation": False,
            "early_passivation": False, "structure_spent": False, "damaging": False, "seed": 0}
    out = [dict(base, kind="electrical_liquid", amplitude=a, detected=d, detection_time_s=2.0 if d else None)
           for a, d in ((0.3, True), (0.6, True), (1.5, False), (4.0, True))]
    m = leaderboard_row(out)
    assert (m["small_liquid_isolated"], m["small_liquid_total"]) == (1, 2)
    assert m["liquid_min_detected_ma"] == 0.3
    assert m["small_liquid_isolated_ci95"] == wilson_interval(1, 2)


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    return str(tmp_path_factory.mktemp("flights"))  # keep-flights flown once, reused by every run below


@pytest.mark.parametrize("algo,teacher,channel_set", [("supervised", None, "base"), ("bc", "fusion", "base"),
                                                     ("dagger", "fusion", "base"),
                                                     ("supervised", None, "valve_residual")])
def test_training_command_writes_a_loadable_detector(tmp_path, tiny_data, algo, teacher, channel_set):
    from train.supervised import run
    out = run(algo, str(tmp_path / "det"), teacher=teacher, minutes=0.05, data_scale=0.01, tune_scale=0.01,
              data=tiny_data, dagger_rounds=1, channel_set=channel_set, log=lambda *a: None,
              torch_threads=1 if channel_set == "valve_residual" else 2)
    card = json.load(open(os.path.join(out, "detector.json")))
    assert card["training"]["torch_threads"] == (1 if channel_set == "valve_residual" else 2)
    schedules = card["training"]["schedule"] if algo == "dagger" else [card["training"]["schedule"]]
    assert len(schedules) == (2 if algo == "dagger" else 1)
    assert all(s["updates"] >= 1 and s["stopped_by"] in ("updates", "minutes") for s in schedules)
    assert schedules[-1]["updates"] == card["training"]["updates"]  # the last round's updates
    assert card["algo"] == algo and card["teacher"] == teacher and card["data"]["flights"] >= 9
    assert card["training"]["channel_set"] == channel_set == card["architecture"].get("channel_set", "base")
    assert card["decision_rule"]["threshold"] > 0 and card["wall_time_s"]["total"] > 0
    m = make_monitor(f"policy:{out}")
    assert isinstance(m, LearnedMonitor)
    from evaluate.benchmark.flights import fly
    o = fly(m, suite_scenarios("smoke")[0])
    assert o["flight_s"] > 0
    with pytest.raises(ValueError, match="already holds a detector"):
        run(algo, out, teacher=teacher, minutes=0.05, data_scale=0.01, tune_scale=0.01, data=tiny_data,
            log=lambda *a: None)


def test_training_command_refuses_bad_input(tmp_path):
    from train.supervised import run
    with pytest.raises(ValueError, match="--teacher"):
        run("bc", str(tmp_path / "bc"), minutes=0.05)
    with pytest.raises(ValueError, match="--minutes"):
        run("supervised", str(tmp_path / "s"), minutes=0)
    with pytest.raises(ValueError, match=r"--torch-threads must be an integer in \[1, 256\], got 0"):
        run("supervised", str(tmp_path / "s"), torch_threads=0)
    assert not (tmp_path / "s").exists()  # refused before anything is written
    with pytest.raises(ValueError, match="allowed"):
        run("ppo", str(tmp_path / "s"))
    with pytest.raises(ValueError, match="--mixture must be one of"):
        run("supervised", str(tmp_path / "s"), mixture="huge")
    with pytest.raises(ValueError, match="--channel-set must be one of"):
        run("supervised", str(tmp_path / "s"), channel_set="spectra")
    for bad in ("dev,test", "stress", "dev,dev", ""):  # a held-out suite is never a tuning suite
        with pytest.raises(ValueError, match=r"--tuning-suites must be distinct names from \['dev', 'stress_dev', "
                                             r"'wide_dev'\] \(never test"):
            run("supervised", str(tmp_path / "s"), tuning_suites=bad)
    assert not os.path.exists(tmp_path / "s") and not os.path.exists(tmp_path / "bc")


@pytest.mark.parametrize("name", ["cnn_omf", "cnn_omf_w125", "cnn_omf_ft", "cnn_omf_wide", "cnn_omf_ens",
                                  "cnn_omf_valve", "cnn_omf_six", "cnn_omf_quad", "cnn_omf_six18k"])
def test_shipped_detector_card_and_rule(name):
    """Each shipped detector loads without torch's help, its rule is the one its tuning table selects
    (on dev + stress_dev, and wide_dev where the card says so: never a held-out suite), and the main
    job scores it."""
    from evaluate.__main__ import shipped_detectors
    root = os.path.join(os.path.dirname(__file__), "..", "policies", name)
    m = LearnedMonitor(root)
    card = m.card
    assert card["data"]["tuning_suites"] == (["dev", "stress_dev", "wide_dev"] if name in (
        "cnn_omf_wide", "cnn_omf_ens", "cnn_omf_valve", "cnn_omf_six", "cnn_omf_quad", "cnn_omf_six18k")
        else ["dev", "stress_dev"])
    timed_recipes = {"cnn_omf_quad": (4, "runs/quad"), "cnn_omf_six18k": (6, "runs/six18k")}
    if name in timed_recipes:  # networks of their own, a valve_residual and a base one per seed, trained at 1
        k, ensemble_out = timed_recipes[name]  # torch thread, the recipe timed end to end
        assert len(m.nets.members) == k and not m.nets.is_gated
        assert [a.get("channel_set", "base") for _w, a in m.nets.members] == ["valve_residual", "base"] * (k // 2)
        assert [c["seed"] for c in card["members"]] == [10, 10, 11, 11, 12, 12][:k]
        from train.reproduce import option, recipe, torch_threads
        cmds = recipe(card)  # the from-scratch recipe python -m train.reproduce runs, and its measured time
        assert len(cmds) == k + 1 and [torch_threads(c) for c in cmds] == [1] * (k + 1)
        assert [option(c, "--updates") for c in cmds[:k]] == ["18000"] * k
        assert [option(c, "--out") for c in cmds] == [c["path"] for c in card["members"]] + [ensemble_out]
        assert card["reproduce"]["wall_time_s"]["total"] <= 3600
    if name == "cnn_omf_six18k":  # its first four networks are cnn_omf_quad's (the same commands, rebuilt bit for bit)
        quad = LearnedMonitor(os.path.join(root, "..", "cnn_omf_quad")).nets.members
        for (w, a), (w0, a0) in zip(m.nets.members[:4], quad):
            assert a == a0 and all(np.array_equal(w.arrays[key], v) for key, v in w0.arrays.items())
    if name == "cnn_omf_six":  # cnn_omf_valve's three networks then cnn_omf_ens's, the same weights, averaged
        assert len(m.nets.members) == 6 and not m.nets.is_gated
        assert [c["via"] for c in card["members"]] == ["cnn_omf_valve"] * 3 + ["cnn_omf_ens"] * 3
        parts = [LearnedMonitor(os.path.join(root, "..", p)).nets.members for p in ("cnn_omf_valve", "cnn_omf_ens")]
        for (w, a), (w0, a0) in zip(m.nets.members, parts[0] + parts[1]):
            assert a == a0 and all(np.array_equal(w.arrays[k], v) for k, v in w0.arrays.items())
    if name == "cnn_omf_valve":  # three seeds of the wide recipe on the valve_residual channel set
        assert len(m.nets.members) == 3 and [c["seed"] for c in card["members"]] == [0, 1, 2]
        assert all(a["channel_set"] == "valve_residual" and a["input_channels"] == 15 for _w, a in m.nets.members)
        assert all(c["command"][c["command"].index("--channel-set") + 1] == "valve_residual" for c in card["members"])
    if name == "cnn_omf_ens":  # three seeds of the wide recipe, each member's origin in the card
        assert len(m.nets.members) == 3 and [c["seed"] for c in card["members"]] == [0, 1, 2]
        assert all(c["command"][c["command"].index("--mixture") + 1] == "wide" for c in card["members"])
        assert card["members"][0]["name"] == "cnn_omf_wide"
        wide = LearnedMonitor(os.path.join(root, "..", "cnn_omf_wide")).nets.members[0][0].arrays
        assert all(np.array_equal(m.nets.members[0][0].arrays[k], v) for k, v in wide.items())
    table = json.load(open(os.path.join(root, "rule_table.json")))
    assert D.select_rule(table) == m.rule
    chosen = card["rule_on_tuning_suites"]
    assert chosen["false_passivations"] == chosen["wrong_lane"] == chosen["early_passivations"] == 0
    assert any(os.path.samefile(p, root) for p in shipped_detectors())


def test_monitor_acts_when_the_replay_says(tmp_path, flights, net_and_weights):
    """The monitor flown in the env passivates at the time the offline replay of its own probability
    sequence gives ((11 + 10 k) frames for trace step k), on that lane, and it counts as detected."""
    from evaluate.benchmark.flights import fly
    sc, fl = flights
    net, arch, _w = net_and_weights
    f = int(np.flatnonzero(fl.lane > 0)[0])
    D.write_detector(str(tmp_path / "det"), net.export(), arch, DecisionRule(0.9, 3), {"name": "det"})
    m = LearnedMonitor(str(tmp_path / "det"))
    end, y = D.step_labels(fl)
    k0 = int(np.argmax(y[f] > 0))  # the first step labelled with the failed lane
    seq = np.tile([1.0, 0.0, 0.0], (y.shape[1] + 1, 1))
    seq[1 + k0:, :] = [0.0, 0.0, 0.0]
    seq[1 + k0:, fl.lane[f]] = 1.0  # seq[0] is the reset observation's
    calls = iter(seq)
    m.probabilities = lambda obs: (m.push(obs), next(calls))[1]
    k, lane = D.first_action(seq[1:], m.rule)
    assert (k, lane) == (k0 + 2, fl.lane[f])
    o = fly(m, sc[f])
    assert o["detected"] and not o["early_passivation"] and not o["wrong_lane"]
    assert o["detection_time_s"] == pytest.approx(end[f, k] * D.FRAME_S)
    # a rule that acts on the first labelled step is latched after the onset: detected, not early
    assert end[f, k0] * D.FRAME_S >= fl.onset_s[f]


def test_replay_and_selection_edges():
    """The replay stops at the flight's last actionable step and at a spent budget; a table with no
    clean rule picks the fewest bad passivations; persistence 1 needs the lower threshold clean."""
    fl = D.Flights(np.zeros((1, 51, 9), np.float32), np.array([51]), np.array([1]), np.array([1]),
                   np.array([0.0]), np.array([1.0]), np.array([1.0]), np.zeros((1, 6)), np.array([False]),
                   np.array([0]), np.array(["x"]))
    tr = np.zeros((1, 5, 3), np.float32)
    tr[0, :, 0] = 1.0
    tr[0, 4] = [0.0, 1.0, 0.0]  # only the last step (the end's observation) says lane 1
    assert D.replay(tr, fl, DecisionRule(0.9, 1))["omf_detected"] == 0
    tr[0, 3] = [0.0, 1.0, 0.0]
    assert D.replay(tr, fl, DecisionRule(0.9, 1))["omf_detected"] == 1
    fl.budget[0, 2:] = 1.5  # spent after step 1: the env has ended the flight before step 3
    assert D.replay(tr, fl, DecisionRule(0.9, 1))["omf_detected"] == 0
    row = dict(early_passivations=0, damaging_total=0, damaging_detected=0, omf_total=1, omf_detected=1,
               healthy_flights=0, latency_periods_median=1.0)
    table = [dict(row, threshold=0.9, persistence=1, false_passivations=2, wrong_lane=0),
             dict(row, threshold=0.99, persistence=1, false_passivations=1, wrong_lane=0)]
    assert D.select_rule(table) == DecisionRule(0.99, 1)  # none clean: the fewest false passivations
    table = [dict(row, threshold=0.9, persistence=1, false_passivations=1, wrong_lane=0, omf_detected=5),
             dict(row, threshold=0.99, persistence=1, false_passivations=0, wrong_lane=0, omf_detected=4),
             dict(row, threshold=0.999, persistence=1, false_passivations=0, wrong_lane=0, omf_detected=3)]
    assert D.select_rule(table) == DecisionRule(0.999, 1)  # 0.99 alone is clean but its looser neighbour is not


def test_checkpoint_selection_prefers_clean_then_catches():
    """A checkpoint with a bad passivation on the tuning flights never beats a clean one, however many
    it catches; among clean ones the most damaging, then OMF catches, then the lower latency; a tie
    goes to the later checkpoint."""
    row = dict(early_passivations=0, wrong_lane=0, false_passivations=0, damaging_detected=10, omf_detected=20,
               latency_periods_median=1.0)
    rows = [dict(row, false_passivations=1, damaging_detected=12), dict(row), dict(row, omf_detected=19)]
    assert D.select_checkpoint(rows) == 1
    assert D.select_checkpoint([dict(row, latency_periods_median=0.5), dict(row)]) == 0
    assert D.select_checkpoint([dict(row), dict(row, latency_periods_median=None)]) == 0
    assert D.select_checkpoint([dict(row), dict(row)]) == 1
    assert D.select_checkpoint([dict(row, wrong_lane=2), dict(row, early_passivations=1)]) == 1  # fewer bad ones


def test_training_mixtures():
    """The wide mixture is the standard one plus the wide families (each drawing valid scenarios with
    seeds of its own); an unknown mixture is refused, naming the option and the allowed ones."""
    from evaluate.benchmark.stress import FAMILY_SUITES, STRESS_FAMILIES, WIDE_FAMILIES, family_generator
    std = D.training_mixture(1.0)
    wide = D.training_mixture(1.0, "wide")
    assert [m[0] for m in wide[:len(std)]] == [m[0] for m in std]
    assert [m[0] for m in wide[len(std):]] == list(WIDE_FAMILIES)
    assert not set(WIDE_FAMILIES) & set(STRESS_FAMILIES)
    assert sum(n for _f, _g, n in wide) == sum(n for _f, _g, n in std) + sum(v[2] for v in WIDE_FAMILIES.values())
    sc = family_generator("high_load_wide").sample(3)
    assert sc.hinge_moment.limit_inlbf == 23200.0
    assert family_generator("spring_wide").sample(0).omf.kind == "spring_rupture"
    family_draws = {s.fingerprint() for name in FAMILY_SUITES for s in suite_scenarios(name)}  # tuning and held out
    for f, g, n in wide:
        assert not family_draws & {s.fingerprint() for s in g.suite(f"train/{f}", n)}, f
    with pytest.raises(ValueError, match="--mixture.*allowed.*standard.*wide"):
        D.training_mixture(1.0, "huge")
    with pytest.raises(ValueError, match="unknown stress family 'nope'.*rate_limit_wide"):
        family_generator("nope")


def test_retune_keeps_the_network_and_chooses_the_rule_on_the_suites_given(tmp_path, tiny_data):
    """`--algo retune` writes the same detector.npz, the rule its own table selects on the tuning
    suites given, a card saying where the rule came from; a held-out suite is refused before any work."""
    from train.retune import run
    init = os.path.join(os.path.dirname(__file__), "..", "policies", "cnn_omf_w125")
    out = run(init, str(tmp_path / "rt"), "dev,stress_dev,wide_dev", data=tiny_data, tune_scale=0.02,
              log=lambda *a: None)
    with np.load(os.path.join(out, "detector.npz")) as z, np.load(os.path.join(init, "detector.npz")) as z0:
        assert sorted(z.files) == sorted(z0.files) and all(np.array_equal(z[k], z0[k]) for k in z0.files)
    card = json.load(open(os.path.join(out, "detector.json")))
    assert card["data"]["tuning_suites"] == ["dev", "stress_dev", "wide_dev"]
    assert card["retuned_from"]["name"] == "cnn_omf_w125" and card["retuned_from"]["tuning_suites"] == ["dev", "stress_dev"]
    table = json.load(open(os.path.join(out, "rule_table.json")))
    assert D.select_rule(table) == LearnedMonitor(out).rule
    assert card["rule_on_tuning_suites"]["n_flights"] == card["data"]["tuning_flights"] > 0
    with pytest.raises(ValueError, match="--tuning-suites must be distinct names"):
        run(init, str(tmp_path / "bad"), "dev,large")
    with pytest.raises(ValueError, match="already holds a detector"):
        run(init, out, "dev", data=tiny_data, tune_scale=0.02)
    assert not os.path.exists(tmp_path / "bad")
    from train.__main__ import main
    assert main(["--algo", "retune", "--init", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2


def test_cases_lists_every_flight_the_detector_gets_wrong(tmp_path):
    """train.cases: the replay row of the detector's own rule, and one case per damaging OMF not caught
    and per wrong-lane / early / false passivation; the families of the stress and wide suites line up."""
    from train.cases import cases, main, suite_families
    det = os.path.join(os.path.dirname(__file__), "..", "policies", "cnn_omf_w125")
    out = cases(det, "smoke", data=str(tmp_path))
    r = out["replay_row"]
    missed = [c for c in out["cases"] if c["damaging"] and not (c["detection_time_s"] and not c["wrong_lane"])]
    assert len(out["cases"]) >= r["false_passivations"] + r["wrong_lane"] + r["early_passivations"]
    assert len([c for c in out["cases"] if c["damaging"]]) >= r["damaging_total"] - r["damaging_detected"]
    assert all(c["family"] == "smoke" for c in out["cases"]) and missed is not None
    # a rule far too loose: it passivates healthy flights, and each of those is a case
    w, arch, card = __import__("train.finetune", fromlist=["load_detector"]).load_detector(det)
    D.write_detector(str(tmp_path / "loose"), w, arch, DecisionRule(0.01, 1), {"name": "loose"})
    loose = cases(str(tmp_path / "loose"), "smoke", data=str(tmp_path))
    n_bad = sum(loose["replay_row"][k] for k in ("false_passivations", "wrong_lane", "early_passivations"))
    assert n_bad > 0 and len(loose["cases"]) >= n_bad
    assert sum(c["false_passivation"] for c in loose["cases"]) == loose["replay_row"]["false_passivations"]
    acted = [c for c in loose["cases"] if c["false_passivation"] or c["wrong_lane"] or c["early_passivation"]]
    assert acted and all(c["action_s"] is not None and c["action_lane"] in (1, 2) and c["budget_used_at_action"] >= 0
                         for c in acted)
    spent = loose["healthy_flights_spent_kept"]
    fl = D.Flights.load(str(tmp_path / "cases_smoke.npz"))
    assert spent == {"flights": int(((fl.lane == 0) & (fl.budget.max(axis=1) >= 1.0)).sum()),
                     "by_family": {"smoke": spent["flights"]}}
    healthy_fp = [c for c in acted if c["false_passivation"]]
    i = [int(np.flatnonzero(fl.seeds == c["seed"])[0]) for c in healthy_fp]
    assert all(c["budget_used_at_action"] <= fl.budget[j].max() + 1e-9 for c, j in zip(healthy_fp, i))
    # what the mean said: a rule at 0.01 passivated these healthy flights, so a lane reached 0.01 there
    assert healthy_fp and all(0.01 <= c["max_p_either_lane"] <= 1.0 for c in healthy_fp)
    for c in loose["cases"] + out["cases"]:
        assert "max_p_either_lane" in c if c["false_passivation"] else True
        if "max_p_failed_lane" in c:
            if c["spent_before_onset"]:
                assert c["max_p_failed_lane"] is None and c["max_p_other_lane"] is None
            else:
                assert 0.0 <= c["max_p_failed_lane"] <= 1.0 and 0.0 <= c["max_p_other_lane"] <= 1.0
            n = c["steps_onset_to_spent"]
            assert (n is None) == (c["keep_spent_at_s"] is None) and (n is None or n >= 0)
            assert n != 0 or c["spent_before_onset"] or c["keep_spent_at_s"] - c["onset_s"] < 0.02 + 1e-9
    # every damaging OMF flight's healthy twin flown: the counts agree with the replay row, and the
    # twin's spending time with the one evaluate.model.omf_observability finds on its own flights
    dmg = out["damaging_omf_flights"]
    assert dmg["flights"] == r["damaging_total"] and dmg["caught"] == r["damaging_detected"]
    assert 0 <= dmg["healthy_twin_spends_budget"]["caught"] <= dmg["healthy_twin_spends_budget"]["flights"] <= dmg["flights"]
    assert dmg["healthy_twin_not_flown"] == 0
    assert os.path.exists(tmp_path / "cases_smoke_twins.npz")
    assert all("healthy_twin_spent_at_s" in c for c in out["cases"] + loose["cases"] if c["damaging"])
    from train.cases import healthy_twins_spent_at
    from evaluate.model.omf_observability import observability
    twins = healthy_twins_spent_at("smoke", fl, str(tmp_path))
    assert set(twins) == {int(s) for s in fl.seeds[fl.damaging]} and twins
    by_seed = {sc.seed: sc for sc in suite_scenarios("smoke")}
    for seed in list(twins)[:3]:
        ob = observability(by_seed[seed])
        assert twins[seed] is None  # smoke's damaging flights are damaging by their OMF
        assert ob["healthy_twin_budget_used"] < 1.0 and ob["healthy_twin_budget_spent_at_s"] is None
    # a twin that spends the budget: stress_f's 0.0023 in LVDT OMF (docs/learned_monitors.md, "What the
    # misses are made of"), its twin flown here and by the observability module, the same time to a
    # decision step (the budget counted per 20 ms step there, per 10 ms here)
    sc = next(x for x in suite_scenarios("stress_f") if x.seed == 105941868)
    one = D.fly_keep([sc], family="stress_f")
    assert bool(one.damaging[0])
    spent = healthy_twins_spent_at("stress_f", one, str(tmp_path / "f"))
    ob = observability(sc)
    assert spent[sc.seed] is not None and ob["healthy_twin_budget_spent_at_s"] is not None
    assert abs(ob["healthy_twin_budget_spent_at_s"] - spent[sc.seed]) <= 0.02 + 1e-9
    stale = tmp_path / "stale"
    stale.mkdir()
    os.replace(tmp_path / "f" / "cases_stress_f_twins.npz", stale / "cases_smoke_twins.npz")
    with pytest.raises(ValueError, match="holds twins of flights that are not"):  # a stale cache is refused
        healthy_twins_spent_at("smoke", fl, str(stale))
    with pytest.raises(ValueError, match="are not flights of 'smoke'"):
        healthy_twins_spent_at("smoke", one, str(stale))
    fam = suite_families("stress", suite_scenarios("stress"))
    assert fam[0] == "rate_limit" and fam[-1] == "spring_manoeuvre" and fam.count("hf_solid") == 100
    assert suite_families("wide_dev", suite_scenarios("wide_dev"))[-1] == "spring_wide"
    with pytest.raises(ValueError, match="--suite: unknown suite 'nope'"):
        cases(det, "nope")
    assert main([det, "--suite", "nope"]) == 2


def test_peak_probabilities_look_at_the_steps_that_can_still_keep_the_budget():
    """train.cases.peak_probabilities: trace step k (the window ending at budget step k + 1) counts when
    an action there keeps the budget, from the onset's window to the step before the budget is spent."""
    from train.cases import peak_probabilities
    dt = D.DECISION_FRAMES * D.FRAME_S
    steps, first, spent = 40, 10, 20  # onset inside budget step 10, budget spent at step 20
    budget = np.zeros((2, steps + 1))
    budget[0, spent:] = 1.5
    fl = D.Flights(np.zeros((2, 1 + steps * D.DECISION_FRAMES, 9), np.float32),
                   np.full(2, 1 + steps * D.DECISION_FRAMES), np.array([1, 0]), np.array([1, 0]),
                   np.array([(first - 0.5) * dt, np.inf]), np.ones(2), np.ones(2), budget,
                   np.array([True, False]), np.array([1, 2]), np.array(["x", "x"]))
    trace = np.zeros((steps, 3), np.float32)
    for k, p in ((first - 2, 0.9), (first - 1, 0.3), (spent - 2, 0.4), (spent - 1, 0.95), (spent, 0.99)):
        trace[k, 1] = p  # before the onset, its first window, the last that keeps the budget, after
    trace[spent - 2, 2] = 0.2
    out = peak_probabilities(trace, fl, 0, spent)
    assert out == {"max_p_failed_lane": 0.4, "max_p_other_lane": 0.2, "steps_onset_to_spent": spent - first}
    trace[first - 1, 1] = 0.6
    assert peak_probabilities(trace, fl, 0, spent)["max_p_failed_lane"] == 0.6
    assert peak_probabilities(trace, fl, 0, first)["max_p_failed_lane"] is None  # spent at the onset's step
    assert peak_probabilities(trace, fl, 1, None) == {"max_p_either_lane": pytest.approx(0.99, abs=1e-4)}


def test_near_misses_count_what_the_rule_does_not_see():
    """near_misses: per level, OMF flights whose healthy lane reaches it after the onset, healthy flights
    whose either lane does, OMF flights whose either lane does before the onset; each flight only up to
    its last decision step and the step its keep flight spends the budget."""
    n = 3
    fl = D.Flights(np.zeros((n, 51, 9), np.float32), np.full(n, 51), np.array([1, 0, 2]), np.array([1, 0, 1]),
                   np.array([0.05, math.inf, 0.0]), np.ones(n), np.ones(n), np.zeros((n, 6)),
                   np.array([False, False, True]), np.arange(n), np.array(["x"] * n))
    fl.budget[2, 2:] = 1.5  # spent after step 1: steps 2 on are never flown
    tr = np.zeros((n, 5, 3), np.float32)
    tr[:, :, 0] = 1.0
    tr[0, 0] = [0.05, 0.0, 0.95]  # before the onset (step 0 ends at 22 ms)
    tr[0, 2] = [0.08, 0.0, 0.92]  # the healthy lane 2, after the onset
    tr[1, 1] = [0.4, 0.6, 0.0]
    tr[1, 4] = [0.0, 0.99, 0.0]  # past the last decision step: not seen
    tr[2, 1] = [0.0, 0.985, 0.015]  # lane 2 failed, lane 1 (healthy) at 0.985
    tr[2, 3] = [0.0, 0.999, 0.0]  # after the budget was spent: not seen
    m = D.near_misses(tr, fl)
    assert (m["omf_flights"], m["healthy_flights"]) == (2, 1)
    assert m["0.5"] == {"wrong_lane": 2, "healthy": 1, "before_onset": 1}
    assert m["0.9"] == {"wrong_lane": 2, "healthy": 0, "before_onset": 1}
    assert m["0.98"] == {"wrong_lane": 1, "healthy": 0, "before_onset": 0}


def _flown_probabilities(monitor, scenario, steps: int) -> np.ndarray:
    """(steps, 3) the monitor's probabilities at each step of ``scenario`` flown in the env, keeping."""
    env = ElevatorOMFEnv()
    obs, _ = env.reset(options={"scenario": scenario})
    monitor.reset(scenario.seed)
    monitor.probabilities(obs)
    got = []
    for _ in range(steps):
        obs, *_rest = env.step(0)
        got.append(monitor.probabilities(obs))
    return np.array(got)


@pytest.fixture(scope="module")
def two_detectors(tmp_path_factory, net_and_weights):
    """Two one-network detectors of different windows (250 and 125 frames)."""
    root = tmp_path_factory.mktemp("members")
    net, arch, _w = net_and_weights
    D.write_detector(str(root / "a"), net.export(), arch, DecisionRule(0.9, 2), {"name": "a", "seed": 3})
    torch.manual_seed(4)
    net_b, arch_b = D.build_network(125)
    with torch.no_grad():
        for p in net_b.parameters():
            p.add_(0.05 * torch.randn_like(p))
    D.write_detector(str(root / "b"), net_b.export(), arch_b, DecisionRule(0.99, 1), {"name": "b", "seed": 4})
    return str(root / "a"), str(root / "b")


def test_ensemble_is_the_mean_of_its_members(tmp_path, flights, tiny_data, two_detectors):
    """`--algo ensemble`: one folder with both networks, the monitor's probabilities the members' mean
    (each on its own window) in the env as in the replay, the rule its own table selects on the tuning
    suites, each member's origin and near misses in the card; an ensemble of an ensemble is flattened;
    fine-tuning refuses it and retune keeps it."""
    from evaluate.benchmark.flights import fly
    from train.ensemble import run
    sc, fl = flights
    a, b = two_detectors
    out = run(f"{a},{b}", str(tmp_path / "ens"), "dev", data=tiny_data, tune_scale=0.01, log=lambda *x: None)
    m = LearnedMonitor(out)
    assert m.nets.is_ensemble and m.window_frames == 250 and len(m.nets.members) == 2
    card = m.card
    assert card["algo"] == "ensemble" and [c["name"] for c in card["members"]] == ["a", "b"]
    assert [c["architecture"]["window_frames"] for c in card["members"]] == [250, 125]
    assert all("near_misses_on_tuning_suites" in c and os.path.isdir(c["path"]) for c in card["members"])
    assert "near_misses" in card["rule_on_tuning_suites"] and card["data"]["tuning_suites"] == ["dev"]
    assert D.select_rule(json.load(open(os.path.join(out, "rule_table.json")))) == m.rule
    ta = D.probability_traces(LearnedMonitor(a).nets, None, fl)
    tb = D.probability_traces(LearnedMonitor(b).nets, None, fl)
    te = D.probability_traces(m.nets, None, fl)
    np.testing.assert_allclose(te, 0.5 * (ta + tb), atol=1e-6)
    assert np.abs(ta - tb).max() > 1e-2  # the members differ: the mean is not either of them
    # flown in the env, the monitor outputs the replayed ensemble trace
    np.testing.assert_allclose(_flown_probabilities(m, sc[1], 40), te[1, :40], atol=1e-6)
    assert fly(LearnedMonitor(out), sc[0])["flight_s"] > 0
    # an ensemble of an ensemble and a detector: three networks, each card kept
    out3 = run([out, a], str(tmp_path / "ens3"), "dev", data=tiny_data, tune_scale=0.01, log=lambda *x: None)
    m3 = LearnedMonitor(out3)
    assert len(m3.nets.members) == 3 and [c["name"] for c in m3.card["members"]] == ["a", "b", "a"]
    np.testing.assert_allclose(D.probability_traces(m3.nets, None, fl), (2 * ta + tb) / 3, atol=1e-6)
    from train.finetune import load_detector
    with pytest.raises(ValueError, match="is an ensemble of 2 networks; fine-tuning takes one"):
        load_detector(out)
    from train.retune import run as retune
    rt = retune(out, str(tmp_path / "rt"), "dev", data=tiny_data, tune_scale=0.01, log=lambda *x: None)
    with np.load(os.path.join(rt, "detector.npz")) as z, np.load(os.path.join(out, "detector.npz")) as z0:
        assert sorted(z.files) == sorted(z0.files) and all(np.array_equal(z[q], z0[q]) for q in z0.files)
    assert [c["name"] for c in LearnedMonitor(rt).card["members"]] == ["a", "b"]


def test_ensemble_search_ranks_every_subset_with_the_tools_own_rule(tmp_path, tiny_data, two_detectors):
    """`--algo ensemble-search`: each K-network mean gets the rule the ensemble tool would choose for it
    (the single networks their own table's), the rows ranked by candidate_order, the table written
    atomically; bad sizes and an existing --json are refused before any work."""
    from train.__main__ import main
    from train.ensemble import candidate_order, run, search
    from train.supervised import choose_rule, tuning_flights
    a, b = two_detectors
    singles = search(f"{a},{b}", 1, "dev", data=tiny_data, tune_scale=0.01, log=lambda *x: None)
    fl = tuning_flights(tiny_data, 0.01, lambda *x: None, ("dev",))
    for r in singles:
        path = a if r["networks"] == ["a"] else b
        rule, _t, chosen = choose_rule(D.probability_traces(LearnedMonitor(path).nets, None, fl), fl, lambda *x: None)
        assert r["rule"] == {"threshold": rule.threshold, "persistence": rule.persistence}
        assert r["near_misses"] == chosen["near_misses"] and r["omf_detected"] == chosen["omf_detected"]
    assert sorted(r["networks"][0] for r in singles) == ["a", "b"]
    assert [candidate_order(r) for r in singles] == sorted(candidate_order(r) for r in singles)
    js = str(tmp_path / "search.json")
    pair = search(f"{a},{b}", 2, "dev", data=tiny_data, tune_scale=0.01, json_path=js, log=lambda *x: None)
    ens = LearnedMonitor(run(f"{a},{b}", str(tmp_path / "ens"), "dev", data=tiny_data, tune_scale=0.01,
                             log=lambda *x: None))
    assert len(pair) == 1 and pair[0]["rule"] == {"threshold": ens.rule.threshold, "persistence": ens.rule.persistence}
    saved = json.load(open(js))
    assert saved["size"] == 2 and saved["candidates"][0]["networks"] == ["a", "b"] and "most OMFs" in saved["order"]
    for size in (0, 3, True):
        with pytest.raises(ValueError, match=r"--size must be an integer in \[1, 2\]"):
            search(f"{a},{b}", size, "dev", data=tiny_data)
    with pytest.raises(ValueError, match="--json .* exists"):
        search(f"{a},{b}", 1, "dev", data=tiny_data, json_path=js)
    assert main(["--algo", "ensemble-search", "--members", a, "--size", "1"]) == 2  # one detector: refused


def test_ensemble_refuses_bad_input_before_any_work(tmp_path, two_detectors):
    from train.__main__ import main
    from train.ensemble import run
    a, b = two_detectors
    for bad in (a, f"{a},{a}", "", f"{a},{tmp_path / 'nowhere'}", ",".join([a, b] * 9)):
        with pytest.raises(ValueError, match="--members"):
            run(bad, str(tmp_path / "e"))
    with pytest.raises(ValueError, match="--tuning-suites must be distinct names"):
        run(f"{a},{b}", str(tmp_path / "e"), "dev,stress")
    assert not os.path.exists(tmp_path / "e")
    assert main(["--algo", "ensemble", "--members", a, "--out", str(tmp_path / "e")]) == 2
    # a detector.json whose members are broken, or whose weights lack a layer, says which
    from monitors.learned import DetectorNets
    arrays = LearnedMonitor(a).nets.arrays()
    with pytest.raises(ValueError, match="'members' must be a non-empty list"):
        DetectorNets.from_card({"members": []}, arrays)
    with pytest.raises(ValueError, match=r"members\[0\]: no architecture"):
        DetectorNets.from_card({"members": [{"name": "a"}]}, arrays)
    with pytest.raises(ValueError, match=r"members\[0\]: the weights lack \['conv0.weight'"):
        DetectorNets.from_card({"members": [{"architecture": LearnedMonitor(a).nets.members[0][1]}]}, arrays)
    with pytest.raises(ValueError, match=r"lack \['out.bias'\]"):
        CNNWeights({k: v for k, v in arrays.items() if k != "out.bias"}, (2, 2, 2, 2, 1))


def test_gated_probabilities_cap_the_isolators_lanes_by_the_gate():
    """DetectorNets.gated: each lane is the isolator's, capped by the gate's P(OMF); the lane never
    comes from the gate; the result is a distribution."""
    from monitors.learned import DetectorNets
    iso = np.array([[0.05, 0.95, 0.00], [0.05, 0.95, 0.00], [0.50, 0.10, 0.40], [1.0, 0.0, 0.0]])
    gate = np.array([[0.01, 0.00, 0.99], [0.70, 0.20, 0.10], [0.00, 0.50, 0.50], [0.0, 1.0, 0.0]])
    g = DetectorNets.gated(iso, gate)
    np.testing.assert_allclose(g[:, 1:], [[0.95, 0.0], [0.30, 0.0], [0.10, 0.40], [0.0, 0.0]])
    np.testing.assert_allclose(g.sum(axis=1), 1.0)
    assert (g >= 0).all()
    # the rule fires on row 0 (both sure, the isolator's lane 1 although the gate says lane 2), never on row 1
    assert RuleState(DecisionRule(0.9, 1)).update(g[0]) == 1 and RuleState(DecisionRule(0.9, 1)).update(g[1]) == 0


def test_gated_detector_is_its_isolator_capped_by_its_gate(tmp_path, flights, tiny_data, two_detectors):
    """`--algo gated`: one folder with both roles' networks and ``gating`` in the card; in the env the
    monitor outputs the replayed gated trace; retune keeps the gating; the ensemble tool refuses a
    gated member; bad roles are refused before any work, naming the option."""
    from monitors.learned import DetectorNets
    from train.__main__ import main
    from train.ensemble import run, run_gated
    from train.retune import run as retune
    sc, fl = flights
    a, b0 = two_detectors
    nb = LearnedMonitor(b0).nets  # the gate: b leaning to keep, so that its cap binds on the isolator
    arrays_b = {**nb.arrays(), "out.bias": nb.arrays()["out.bias"] + np.array([1.5, 0.0, 0.0], np.float32)}
    b = str(tmp_path / "gate")
    D.write_detector(b, arrays_b, nb.members[0][1], DecisionRule(0.9, 1), {"name": "gate"})
    out = run_gated(a, b, str(tmp_path / "g"), "dev", data=tiny_data, tune_scale=0.01, log=lambda *x: None)
    m = LearnedMonitor(out)
    assert m.nets.is_gated and m.nets.gating == {"isolator": [0], "gate": [1]}
    assert m.card["algo"] == "gated" and [c["role"] for c in m.card["members"]] == ["isolator", "gate"]
    assert set(m.card["near_misses_by_role_on_tuning_suites"]) == {"isolator", "gate"}
    assert D.select_rule(json.load(open(os.path.join(out, "rule_table.json")))) == m.rule
    ta = D.probability_traces(LearnedMonitor(a).nets, None, fl)
    tb = D.probability_traces(LearnedMonitor(b).nets, None, fl)
    tg = D.probability_traces(m.nets, None, fl)
    np.testing.assert_allclose(tg, DetectorNets.gated(ta, tb), atol=1e-6)
    assert np.abs(tg - ta).max() > 1e-2 and np.abs(tg - 0.5 * (ta + tb)).max() > 1e-2  # neither the isolator nor the mean
    np.testing.assert_allclose(_flown_probabilities(m, sc[1], 40), tg[1, :40], atol=1e-6)
    rt = retune(out, str(tmp_path / "rt"), "dev", data=tiny_data, tune_scale=0.01, log=lambda *x: None)
    assert LearnedMonitor(rt).nets.gating == m.nets.gating
    with pytest.raises(ValueError, match="--members: .* is a gated detector"):
        run(f"{out},{a}", str(tmp_path / "e"))
    with pytest.raises(ValueError, match="--isolator and --gate must name different detectors"):
        run_gated(a, a, str(tmp_path / "x"))
    with pytest.raises(ValueError, match="--gate must be 1 to 16 distinct detector folders"):
        run_gated(a, "", str(tmp_path / "x"))
    with pytest.raises(ValueError, match="--isolator: .* is a gated detector"):
        run_gated(out, b, str(tmp_path / "x"))
    assert not os.path.exists(tmp_path / "x") and not os.path.exists(tmp_path / "e")
    assert main(["--algo", "gated", "--isolator", a, "--gate", a, "--out", str(tmp_path / "x")]) == 2
    arrays = m.nets.arrays()
    for bad in ({"isolator": [0], "gate": [0]}, {"isolator": [0, 1], "gate": []}, {"isolator": [0]}, [0, 1]):
        with pytest.raises(ValueError, match="gating must be"):
            DetectorNets.from_card({**m.card, "gating": bad}, arrays)


def test_recorded_evaluations_are_of_the_suites_as_they_are():
    """The held-out rows in the cards' eval.json were flown on the suites the code builds today (hash
    and size), and each row adds up: its healthy flights are the suite's, saveable catches and catches
    of flights damaging by their OMF are catches."""
    from evaluate.benchmark.suites import suite_hash
    root = os.path.join(os.path.dirname(__file__), "..", "policies")
    checked = by_omf = 0
    for name, key in (("cnn_omf_ens", None), ("cnn_omf_wide", "heldout_fresh"), ("cnn_omf_valve", None),
                      ("cnn_omf_six", None), ("cnn_omf_quad", None), ("cnn_omf_six18k", None)):
        ev = json.load(open(os.path.join(root, name, "eval.json")))
        for suite, s in (ev[key] if key else ev)["suites"].items():
            sc = suite_scenarios(suite)
            assert s["suite_hash"] == suite_hash(sc) and s["n_scenarios"] == len(sc), (name, suite)
            for r in s["results"]:
                assert r["healthy_flights"] == sum(x.omf is None for x in sc)
                assert r["saveable_damaging_detected"] <= min(r["damaging_detected"], r["saveable_damaging_total"])
                assert r["saveable_damaging_total"] <= r["damaging_total"] <= r["omf_total"]
                if "damaging_by_omf_total" in r:  # rows flown since the benchmark flies healthy twins
                    assert r["damaging_by_omf_detected"] <= min(r["damaging_detected"], r["damaging_by_omf_total"])
                    assert r["damaging_by_omf_total"] <= r["damaging_total"]
                    by_omf += 1
                if "saveable_by_omf_total" in r:
                    assert r["saveable_by_omf_detected"] <= min(r["saveable_damaging_detected"],
                                                                r["damaging_by_omf_detected"])
                    assert r["saveable_by_omf_total"] <= min(r["saveable_damaging_total"], r["damaging_by_omf_total"])
                checked += 1
    # cnn_omf_valve: 7 suites with fusion, 2 with cnn_omf_ens too; cnn_omf_six: stress_d and wide_d with
    # fusion, cnn_omf_valve and cnn_omf_ens, test, large, sweep and stress_e with fusion; cnn_omf_quad: test,
    # large, sweep, stress_d and wide_d with fusion, stress_e alone; cnn_omf_six18k: stress_f with fusion,
    # cnn_omf_six and cnn_omf_quad, test, large and sweep with fusion, wide_d and stress_d alone; stress_g:
    # fusion, cnn_omf_quad and cnn_omf_six18k in one run, in both detectors' eval.json; stress_h: the same
    assert checked == 2 * 5 + 3 * 2 + 2 * 2 + 2 * 7 + 3 * 2 + 4 * 2 + 2 * 4 + 2 * 5 + 1 + 4 + 2 * 3 + 2 + 2 * 3 + 2 * 3
    # flown again with the healthy twins: stress_g's three rows in both cards, stress_f's and wide_d's
    # cnn_omf_six18k row, stress_e's and wide_d's cnn_omf_quad rows and wide_d's fusion row in that card;
    # stress_h's three rows in both cards, flown with them; stress_f's fusion and cnn_omf_quad rows again;
    # stress_d's cnn_omf_quad and fusion rows in that card
    assert by_omf == 2 * 3 + 1 + 1 + 1 + 2 + 2 * 3 + 2 + 2


def test_valve_velocity_residual_is_zero_where_the_model_holds_and_marks_the_lane_it_does_not():
    """The valve-residual channels: a ram that moves as the on-board model says (the velocity of the
    current and pressure 6 frames earlier) has a residual of 0 inside the window; a velocity the
    current does not explain (an LVDT failure) or a current that moves nothing (a current failure)
    shows on that lane only."""
    from monitors.base import FRAME_PERIOD_S
    t = np.arange(400) * FRAME_PERIOD_S
    cur = np.stack([3.0 * np.sin(2 * np.pi * 1.3 * t), -2.0 + 0.0 * t])  # mA, lane 2 steady past the dead band
    dp = np.stack([500.0 * np.cos(2 * np.pi * 0.7 * t), 800.0 + 0.0 * t])  # psi
    d = 6
    cur_del = np.concatenate([np.repeat(cur[:, :1], d, 1), cur[:, :-d]], 1)
    dp_del = np.concatenate([np.repeat(dp[:, :1], d, 1), dp[:, :-d]], 1)
    s = np.where(cur_del >= 0, 1.0, -1.0)
    v = KV_IN_S_PER_MA * s * np.maximum(0, np.abs(cur_del) - 0.2) * np.sqrt(np.maximum(0, 1 - s * dp_del / 2900))
    lvdt = 0.3 + np.cumsum(v, axis=1) * FRAME_PERIOD_S  # in
    r = valve_velocity_residual_in_s(lvdt, cur, dp)
    assert r.shape == (2, 400) and r.dtype == np.float32
    assert np.abs(r[:, 2:-2]).max() < 0.02 * np.abs(v).max()  # the model explains the flight (finite differences)
    # an LVDT failure on lane 1: 0.01 in at 5 Hz on its reading
    r_lvdt = valve_velocity_residual_in_s(lvdt + np.array([[0.01], [0.0]]) * np.sin(2 * np.pi * 5 * t), cur, dp)
    amp = np.abs(r_lvdt[:, 2:-2] - r[:, 2:-2]).max(axis=1)
    assert amp[0] > 0.25 and amp[1] < 1e-6  # 2 pi 5 x 0.01 = 0.31 in/s on lane 1 only
    # a current failure on lane 2: the ram did not follow 1 mA more current
    r_cur = valve_velocity_residual_in_s(lvdt, cur + np.array([[0.0], [1.0]]), dp)
    assert np.abs(r_cur[0, 2:-2] - r[0, 2:-2]).max() < 1e-6 and np.abs(r_cur[1, 10:-2] - r[1, 10:-2]).min() > 0.4


def test_channel_sets_are_checked_by_name():
    """A card names its channel set; an unknown set or a channel count that is not the set's is refused
    naming the allowed sets, and fine-tuning (torch inputs of the base set only) refuses the others."""
    arch = {"window_frames": 125, "channels": [8] * 5, "strides": [2, 2, 2, 2, 1], "kernel": 5, "hidden": 8}
    assert check_architecture(dict(arch), "x") and n_channels("base") == 13 and n_channels("valve_residual") == 15
    with pytest.raises(ValueError, match="channel_set must be one of"):
        check_architecture({**arch, "channel_set": "spectra"}, "x")
    with pytest.raises(ValueError, match="15"):
        check_architecture({**arch, "channel_set": "valve_residual", "input_channels": 13}, "x")
    with pytest.raises(ValueError, match="channel_set must be one of"):
        input_channels(np.zeros((125, 9)), "spectra")
    with pytest.raises(ValueError, match="channels"):
        mirror_channels(np.zeros((2, 14, 5)))
    net, a = D.build_network(125, channel_set="valve_residual")
    with pytest.raises(ValueError, match="input channels"):  # weights of 15 channels read as the base set
        CNNWeights(net.export(), tuple(a["strides"]))


def test_finetune_refuses_a_detector_of_another_channel_set(tmp_path):
    from train.finetune import load_detector
    net, arch = D.build_network(125, channel_set="valve_residual")
    D.write_detector(str(tmp_path / "vr"), net.export(), arch, DecisionRule(0.9, 2), {"name": "vr"})
    assert LearnedMonitor(str(tmp_path / "vr")).nets.members[0][1]["channel_set"] == "valve_residual"
    with pytest.raises(ValueError, match="valve_residual"):
        load_detector(str(tmp_path / "vr"))
