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
    assert info["lanes_passivated"][lane - 1] and not info["lanes_passivated"][2 - lane]
    assert info["correct_isolation"] is True and info["budget_used"] < 1.0


@pytest.mark.parametrize("seed", HEALTHY_SEEDS)
def test_silent_on_healthy(monitor, seed):
    scenario = ScenarioGenerator(healthy_fraction=1.0).sample(seed)
    assert scenario.omf is None
    actions, info = _fly(monitor, scenario)
    assert all(a == 0 for _, a, _ in actions)
    assert info["lanes_passivated"] == (False, False)
