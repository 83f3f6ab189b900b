"""The built-in monitors (docs/monitors.md): interface, a clear damaging OMF caught and isolated on
either lane, silence on healthy flights with manoeuvres, noise and tolerances."""
import dataclasses

import pytest

import monitors
from hydro_env.env import ElevatorOMFEnv
from hydro_env.scenarios import ScenarioGenerator
from monitors.base import Monitor

HEALTHY_SEEDS = (0, 1, 2)


def _omf_scenario(lane: int):
    """6 s flight with the generator's manoeuvres: electrical solid 100 mA square at 1 Hz from 1 s."""
    sc = ScenarioGenerator(healthy_fraction=1.0).sample(3)
    return dataclasses.replace(sc, duration_s=6.0, command=tuple(s for s in sc.command if s.end_s <= 6.0),
                               omf={"kind": "electrical_solid", "lane": lane, "onset_s": 1.0, "frequency_hz": 1.0,
                                    "amplitude": 100.0, "waveform": "square", "phase_rad": 0.0})


def _fly(mon, scenario):
    env = ElevatorOMFEnv()
    obs, info = env.reset(options={"scenario": scenario})
    mon.reset(scenario.seed)
    actions = []
    while True:
        a = mon.act(obs)
        actions.append((info["time_s"], a, info["budget_used"]))
        obs, r, term, trunc, info = env.step(a)
        if term or trunc:
            return actions, info


@pytest.fixture(scope="module", params=sorted(monitors.BUILTIN))
def monitor(request):
    return monitors.BUILTIN[request.param]()


def test_interface(monitor):
    assert isinstance(monitor, Monitor)
    assert monitor.name in monitors.BUILTIN and monitors.BUILTIN[monitor.name] is type(monitor)


@pytest.mark.parametrize("lane", [1, 2])
def test_catches_and_isolates(monitor, lane):
    actions, info = _fly(monitor, _omf_scenario(lane))
    first = next((t, a, b) for t, a, b in actions if a)  # raises StopIteration if silent
    t, a, budget = first
    assert a == lane
    assert t >= 1.0 and budget < 1.0
    assert info[f"passivated_{lane}"] and not info[f"passivated_{3 - lane}"]
    assert info["correct_isolation"] is True and info["budget_used"] < 1.0


@pytest.mark.parametrize("seed", HEALTHY_SEEDS)
def test_silent_on_healthy(monitor, seed):
    scenario = ScenarioGenerator(healthy_fraction=1.0).sample(seed)
    assert scenario.omf is None
    actions, info = _fly(monitor, scenario)
    assert all(a == 0 for _, a, _ in actions)
    assert not info["passivated_1"] and not info["passivated_2"]


# ------------------------------------------------------------------ fusion: the cases the others miss
def _loaded_scenario(lane: int, kind: str, frequency_hz: float = 1.0, amplitude: float = 0.0):
    """4 s: a ramp to -18 deg against an opposing hinge moment of 600 in.lbf/deg (a large load shared
    by the two lanes), OMF on ``lane`` from 1 s."""
    from hydro_env.scenarios import Scenario
    return Scenario.from_dict({"seed": 7, "duration_s": 4.0,
                               "command": [{"kind": "ramp", "start_s": 0.5, "duration_s": 1.5, "level_deg": -18.0}],
                               "hinge_moment": {"gain_inlbf_per_deg": 600.0},
                               "omf": {"kind": kind, "lane": lane, "onset_s": 1.0, "frequency_hz": frequency_hz,
                                       "amplitude": amplitude, "waveform": "sine", "phase_rad": 0.0}})


@pytest.mark.parametrize("lane", [1, 2])
def test_fusion_catches_spring_rupture_under_shared_load(lane):
    """Left alone this spends the budget in under 1 s; |F_ff| > 1.5 |F_sum| rarely holds under the
    shared load (force_fight and residual stay silent on it), the high-passed fight amplitude does."""
    actions, info = _fly(monitors.BUILTIN["fusion"](), _loaded_scenario(lane, "spring_rupture"))
    t, a, budget = next((t, a, b) for t, a, b in actions if a)
    assert a == lane and 1.0 <= t < 1.5 and budget < 0.5
    assert info["correct_isolation"] is True and info["budget_used"] < 1.0


@pytest.mark.parametrize("lane", [1, 2])
def test_fusion_isolates_a_lying_lvdt(lane):
    """LVDT liquid 0.05 in at 10 Hz under the same load: the failed lane's LVDT wobbles (second
    difference), its loop is the disturbed one; the vote picks it without a large fight."""
    actions, info = _fly(monitors.BUILTIN["fusion"](), _loaded_scenario(lane, "lvdt_liquid", 10.0, 0.05))
    t, a, _ = next((t, a, b) for t, a, b in actions if a)
    assert a == lane and t >= 1.0
    assert info[f"passivated_{lane}"] and not info[f"passivated_{3 - lane}"]


def test_tune_replay_is_the_flight():
    """The tuning replay of a recorded keep flight gives the outcome of the monitor's own flight up to
    its first passivation (the plant and its noise are identical until an action differs)."""
    from evaluate.benchmark.flights import fly
    from evaluate.benchmark import tuning as tune
    healthy = ScenarioGenerator(healthy_fraction=1.0).sample(1)
    healthy = dataclasses.replace(healthy, duration_s=4.0, command=tuple(s for s in healthy.command if s.end_s <= 4.0))
    for sc in (_loaded_scenario(2, "spring_rupture"), healthy):
        out = fly(monitors.BUILTIN["fusion"](), sc)
        rep = tune.replay_outcome(monitors.BUILTIN["fusion"](), tune.record_flight(sc))
        for k in ("passivated_1", "passivated_2", "detected", "false_passivation", "wrong_lane", "early_passivation"):
            assert rep[k] == out[k], k
        assert (rep["detection_time_s"] is None) == (out["detection_time_s"] is None)
        if out["detected"]:
            assert rep["detection_time_s"] == pytest.approx(out["detection_time_s"])
