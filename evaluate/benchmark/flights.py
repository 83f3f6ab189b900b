"""Flying monitors: the one path from scenarios and monitors to outcome records.

``fly`` flies one monitor on one scenario; ``fly_all`` flies several on one shared flight (forked
where one acts); ``fly_scenarios`` flies a list of scenarios and labels every record ``damaging``
from the ``keep`` reference (never passivate: an OMF is damaging when it spends the fatigue budget
left alone); ``fly_suite`` spreads ``fly_scenarios`` over a backend's workers. The benchmark, the
campaigns' shards, Ray Tune's trials, the threshold sweeps and the training callback all fly
through here; the records are hydro_env.outcome's, scored by evaluate.benchmark.scoring.
"""
from __future__ import annotations

import math
import os
import sys
import time
from typing import Iterable, Mapping

from hydro_env.env import ElevatorOMFEnv
from hydro_env.env_core import STATE_NAMES
from hydro_env.simulate import PlantDivergedError
from hydro_env.scenarios import Scenario
from monitors.registry import make_monitor

from ..scaleout.backends import check_backend, get_backend

KEEP = "keep"


def fly(monitor, scenario: Scenario, env: ElevatorOMFEnv | None = None) -> dict:
    """One flight of ``scenario`` under ``monitor``; its outcome record (hydro_env.outcome)."""
    env = env or ElevatorOMFEnv()
    obs, _info = env.reset(options={"scenario": scenario})
    monitor.reset(scenario.seed)
    while True:
        obs, _r, term, trunc, _info = env.step(int(monitor.act(obs)))
        if term or trunc:
            return env.outcome()


def fly_all(monitors: Mapping[str, object], scenario: Scenario, env: ElevatorOMFEnv | None = None) -> dict:
    """Every monitor of ``monitors`` (label -> monitor) on one scenario; outcome records by label,
    each equal to ``fly(monitor, scenario)``. The monitors share one flight while they all keep
    (until then every one of them sees the same observations); a monitor that acts forks the env at
    that step (``ElevatorOMFEnv.fork``) and flies on alone. Healthy flights that nobody trips cost
    one simulation instead of one per monitor."""
    env = env or ElevatorOMFEnv()
    obs, _info = env.reset(options={"scenario": scenario})
    for m in monitors.values():
        m.reset(scenario.seed)
    riding = list(monitors)
    out = {}
    while riding:
        actions = {name: int(monitors[name].act(obs)) for name in riding}
        for name, a in actions.items():
            if a != 0:
                branch = env.fork()
                b_obs, _r, term, trunc, _ = branch.step(a)
                while not (term or trunc):
                    b_obs, _r, term, trunc, _ = branch.step(int(monitors[name].act(b_obs)))
                out[name] = branch.outcome()
        riding = [name for name in riding if actions[name] == 0]
        if not riding:
            break
        obs, _r, term, trunc, _info = env.step(0)
        if term or trunc:
            for name in riding:
                out[name] = env.outcome()
            break
    return {name: out[name] for name in monitors}


def _fly_reference(scenario: Scenario, env: ElevatorOMFEnv | None, lane: int, at_s: float) -> dict:
    """``scenario`` kept, lane ``lane`` passivated at the first decision at or after ``at_s`` (0: never);
    its outcome record. PlantDivergedError when the plant diverged: no label comes from that flight."""
    env = env or ElevatorOMFEnv()
    _obs, info = env.reset(options={"scenario": scenario})
    while True:
        _obs, _r, term, trunc, info = env.step(lane if info["time_s"] >= at_s else 0)
        if info["diverged"]:
            raise PlantDivergedError(f"the reference flight of scenario seed {scenario.seed} diverged (state "
                                     f"{STATE_NAMES[info['diverged_state']]!r} at t = {info['time_s']:.3f} s)")
        if term or trunc:
            return env.outcome()


def fly_onset_oracle(scenario: Scenario, env: ElevatorOMFEnv | None = None) -> dict:
    """``scenario`` with its failed lane passivated at the first decision at or after the OMF onset,
    the truth known: the earliest right passivation a monitor can make without an early one. Its
    outcome record; when even this flight spends the budget, no monitor can save it (the budget went
    to loads and manoeuvres before the onset, or the remaining actuator spends it alone after).
    PlantDivergedError if the flight diverged."""
    if scenario.omf is None:
        raise ValueError("fly_onset_oracle: the scenario has no OMF")
    return _fly_reference(scenario, env, int(scenario.omf.lane), float(scenario.omf.onset_s))


def fly_healthy_twin(scenario: Scenario, env: ElevatorOMFEnv | None = None) -> dict:
    """``scenario`` without its OMF (``Scenario.healthy_twin``: the same seed, rig, loads, tolerances
    and noise), both actuators kept to the end: its outcome record. When this flight spends the
    budget too, an OMF flight is damaging with or without its OMF (the loads and the force fight of
    the rig's tolerances spend it); when it keeps the budget, the OMF is what spends it.
    PlantDivergedError if the flight diverged."""
    if scenario.omf is None:
        raise ValueError("fly_healthy_twin: the scenario has no OMF")
    return _fly_reference(scenario.healthy_twin(), env, 0, math.inf)


def _keeps_budget(fly_reference, scenario: Scenario, env) -> bool | None:
    """Whether the reference flight keeps the budget; None when it diverged (no label)."""
    try:
        return not fly_reference(scenario, env)["structure_spent"]
    except PlantDivergedError:
        return None


def fly_scenarios(monitors: Mapping[str, object], scenarios: Iterable[Scenario], damaging_seeds=None,
                  env: ElevatorOMFEnv | None = None, oracle: bool = True, twins: bool = True) -> list[dict]:
    """Every monitor (label -> monitor) on every scenario: the outcome records, scenario by scenario,
    each scenario's in ``monitors`` order, with ``monitor`` (the label) and ``damaging``. ``damaging``
    comes from the ``"keep"`` monitor's flight when ``monitors`` has one (it must then be first),
    else from ``damaging_seeds`` (the seeds of the damaging OMF scenarios, known from a keep flight
    flown before). With the keep reference, a damaging OMF is also flown under the onset oracle
    (:func:`fly_onset_oracle`) and as its healthy twin (:func:`fly_healthy_twin`), and every record
    gets ``saveable``: True when the oracle's flight keeps the budget, False when even it spends it,
    and ``damaging_by_omf``: True when the twin keeps the budget (the OMF is what spends it), False
    when the twin spends it too; both None for a flight that is not a damaging OMF, when the
    damaging seeds come from elsewhere, with ``oracle`` False (no extra flights), and each None when
    its own flight diverged. ``twins`` False flies the onset oracle without the twin (``damaging_by_omf``
    None): for a caller that keeps no such column (a campaign begun before it)."""
    labels = list(monitors)
    if KEEP in monitors:
        if labels[0] != KEEP:
            raise ValueError(f"the keep reference must be the first monitor, got {labels}")
    elif damaging_seeds is None:
        raise ValueError("fly_scenarios needs a 'keep' monitor or the damaging_seeds of a keep reference")
    else:
        damaging_seeds = set(damaging_seeds)
    env = env or ElevatorOMFEnv()
    out = []
    for sc in scenarios:
        rows = fly_all(monitors, sc, env)
        saveable = by_omf = None
        if KEEP in rows:
            dmg = rows[KEEP]["structure_spent"]
            if oracle and dmg and sc.omf is not None:
                saveable = _keeps_budget(fly_onset_oracle, sc, env)
                by_omf = _keeps_budget(fly_healthy_twin, sc, env) if twins else None
        else:
            dmg = sc.seed in damaging_seeds
        for label, r in rows.items():
            r["monitor"] = label
            r["damaging"] = bool(r["kind"] is not None and dmg)
            r["saveable"] = saveable if r["damaging"] else None
            r["damaging_by_omf"] = by_omf if r["damaging"] else None
            out.append(r)
    return out


def damaging_seeds(scenarios: list[Scenario], **suite_kwargs) -> list[int]:
    """Seeds of the damaging OMF scenarios: those whose keep flight spends the budget."""
    return sorted(r["seed"] for r in fly_suite(scenarios, [], oracle=False, **suite_kwargs) if r["damaging"])


def _chunk_worker(args):
    specs, scen_dicts, oracle = args
    mons = {s: make_monitor(s) for s in specs}
    return fly_scenarios(mons, (Scenario.from_dict(d) for d in scen_dicts), oracle=oracle)


def fly_suite(scenarios: list[Scenario], specs: list[str], jobs: int | None = None, progress: bool = False,
              backend: str = "local", address: str | None = None, oracle: bool = True) -> list[dict]:
    """Every monitor spec (and the keep reference, first) on every scenario, across the cores
    (``backend`` "local", a process pool of ``jobs``) or a Ray cluster (``backend`` "ray", ``address``
    None for a local instance, "auto" or "ray://host:10001"; evaluate/scaleout/backends.py).
    Records come in scenario order, each scenario's in ``["keep", *specs]`` order, whatever the
    backend or the number of jobs; ``oracle``: label ``saveable`` and ``damaging_by_omf``
    (:func:`fly_scenarios`)."""
    check_backend(backend)
    specs = list(dict.fromkeys([KEEP] + [s for s in specs if s != KEEP]))
    for s in specs:  # fail fast, in this process, on a bad name
        make_monitor(s)
    t0 = time.perf_counter()
    with get_backend(backend, jobs, address) as be:
        jobs = be.workers if backend == "ray" else (jobs or os.cpu_count() or 1)
        k = max(1, 4 * jobs)
        chunks = [[sc.to_dict() for sc in scenarios[i::k]] for i in range(k)]
        chunks = [c for c in chunks if c]
        per_chunk = be.map(_chunk_worker, [(specs, c, oracle) for c in chunks],
                           progress=(lambda d, t: _bar(d, t, t0)) if progress else None)
    if progress:
        sys.stderr.write("\n")
    by_pos: list[list[dict]] = [[] for _ in scenarios]
    for i, rows in enumerate(per_chunk):  # chunk i holds scenarios i, i + k, i + 2k, ...
        for j in range(len(rows) // len(specs)):
            by_pos[i + j * k] = rows[j * len(specs):(j + 1) * len(specs)]
    return [r for rows in by_pos for r in rows]


def _bar(done, total, t0):
    k = int(30 * done / total)
    sys.stderr.write(f"\rbenchmark [{'#' * k}{'.' * (30 - k)}] {done}/{total} {time.perf_counter() - t0:5.1f} s")
    sys.stderr.flush()


__all__ = ["KEEP", "damaging_seeds", "fly", "fly_all", "fly_healthy_twin", "fly_onset_oracle", "fly_scenarios",
           "fly_suite"]
