"""OMF datasets: flights flown by a monitor or policy, recorded into a Minari dataset (docs/datasets.md).

``python -m evaluate dataset --monitor NAME|module:Class|policy:FILE (--suite NAME | --n N) --out DIR
[--format hdf5|arrow]``. Each episode is one flight: observations, actions, rewards, terminations,
truncations and the env's info at every step (hydro_env.INFO_KEYS, labels included); its reset
options hold the scenario as JSON (``options["scenario"]``) and the "damaging if left alone" label
(``options["damaging"]``, from the "keep" reference flown first). The dataset card (the dataset's
``description``) gives the env spec, the suite and its hash, package versions, the code commit and
the command that made it. Needs the ``datasets`` extra (``pip install -e ".[datasets]"``). The
episodes are written with ``minari.create_dataset_from_buffers`` (Minari's ``DataCollector`` needs
jax to append steps; the env works under it too).
"""
from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import re
import subprocess
import sys
import time
import warnings

import hydro_env
from hydro_env.env import flight_steps
from hydro_env.scenarios import Scenario, ScenarioGenerator
from monitors.base import KeepMonitor
from monitors.registry import make_monitor

from .flights import KEEP, fly_scenarios
from .suites import SUITES, suite_hash, suite_scenarios


ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FORMATS = ("hdf5", "arrow")
CHUNK_FLIGHTS = 64
_VERSIONED = ("numpy", "numba", "gymnasium", "minari", "h5py", "pyarrow")


def _minari():
    try:
        import minari
    except ImportError as exc:
        raise ImportError("datasets need the datasets extra: pip install -e '.[datasets]' (minari, h5py, "
                          f"pyarrow) ({exc})") from exc
    return minari


def git_commit() -> str:
    """This checkout's commit (with "+dirty" when it has uncommitted changes), or "unknown"."""
    try:
        head = subprocess.run(["git", "-C", ROOT, "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def package_versions() -> dict:
    out = {"python": platform.python_version()}
    for name in ("hydro-omf",) + _VERSIONED:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def scenarios_for(suite: str | None, n: int | None, seed: int = 0) -> tuple[list, str]:
    """The flights to record and their name: a benchmark suite (its first ``n`` with ``n``), or
    ``n`` scenarios of the default generator from seed ``seed`` on."""

    if n is not None and not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 1_000_000):
        raise ValueError(f"--n must be an integer in [1, 1000000], got {n!r}")
    if suite is not None:
        if suite not in SUITES:
            raise ValueError(f"unknown suite {suite!r}; allowed: {list(SUITES)}")
        scenarios = suite_scenarios(suite)
        return (scenarios[:n] if n else scenarios), suite
    if n is None:
        raise ValueError("give --suite NAME or --n N (N generated scenarios)")
    if not (isinstance(seed, int) and 0 <= seed <= 2 ** 31 - 1 - n):
        raise ValueError(f"--seed must be an integer in [0, {2 ** 31 - 1 - n}], got {seed!r}")
    return ScenarioGenerator().suite(range(seed, seed + n)), f"generated-{seed}-{seed + n - 1}"


def default_id(monitor: str, name: str) -> str:
    slug = re.sub(r"[^a-z0-9]+", "_", os.path.basename(monitor).lower()).strip("_") or "monitor"
    return f"hydro_omf/{re.sub(r'[^a-z0-9]+', '_', name.lower())}-{slug}-v0"


def damaging_labels(scenarios) -> list[int]:
    """Per scenario: 1 if its OMF spends the budget when nobody passivates (the benchmark's "keep"
    reference, flown here), 0 if not or healthy."""

    rows = fly_scenarios({KEEP: KeepMonitor()}, scenarios, oracle=False)
    return [int(r["damaging"]) for r in rows]


def fly_episode(env, monitor, scenario, damaging: int | None = None, episode_id: int | None = None):
    """One flight of ``scenario`` under ``monitor`` in ``env``. With ``episode_id``, returns it as a
    Minari EpisodeBuffer (observations and infos n_steps + 1 long, the rest n_steps); else its steps."""
    options = {"scenario": scenario.to_json()}
    if damaging is not None:
        options["damaging"] = int(damaging)
    obs, info = env.reset(seed=int(scenario.seed), options=options)
    monitor.reset(scenario.seed)
    record = episode_id is not None
    observations, actions, rewards, terms, truncs = [obs], [], [], [], []
    infos = {k: [v] for k, v in info.items()}
    done = False
    while not done:
        a = int(monitor.act(obs))
        obs, r, term, trunc, info = env.step(a)
        done = term or trunc
        actions.append(a)
        if record:
            observations.append(obs)
            rewards.append(r)
            terms.append(term)
            truncs.append(trunc)
            for k, v in info.items():
                infos[k].append(v)
    if not record:
        return len(actions)
    from minari.data_collector import EpisodeBuffer
    return EpisodeBuffer(id=episode_id, seed=int(scenario.seed), options=options, observations=observations,
                         actions=actions, rewards=rewards, terminations=terms, truncations=truncs, infos=infos)


def make_env(scenarios):
    """The env the flights are recorded in: the registered one, its TimeLimit long enough for the longest."""
    import gymnasium as gym

    longest = max(flight_steps(sc.duration_s) for sc in scenarios)
    return gym.make(hydro_env.ENV_ID, max_episode_steps=max(longest, hydro_env.MAX_EPISODE_STEPS))


def card(dataset_id: str, monitor: str, suite_name: str, scenarios, env, data_format: str, command: str,
         reference: bool) -> str:
    n_omf = sum(sc.omf is not None for sc in scenarios)
    fields = {
        "dataset_id": dataset_id, "monitor": monitor, "suite": suite_name, "suite_hash": suite_hash(scenarios),
        "flights": len(scenarios), "omf_flights": n_omf, "format": data_format,
        "env_spec": json.loads(env.spec.to_json()), "packages": package_versions(), "git_commit": git_commit(),
        "command": command, "damaging_labels": "keep reference flown first" if reference else "from the flight only",
    }
    return (f"OMF monitoring flights of hydro-omf's HydroOMF/ElevatorOMF-v0 (twin electro-hydraulic elevator "
            f"actuators, Constantino ITA 2010), flown by {monitor!r} on {suite_name!r}: {len(scenarios)} flights, "
            f"{n_omf} with an oscillatory malfunction. One episode per flight; infos carry the per-step labels "
            f"(hydro_env.INFO_KEYS); each episode's reset options hold its scenario JSON and its 'damaging' "
            f"label. Field meanings: docs/datasets.md.\n\n```json\n{json.dumps(fields, indent=1)}\n```\n")


def record(monitor: str, scenarios, dataset_id: str, data_format: str = "hdf5", out_dir: str | None = None,
           reference: bool = True, suite_name: str = "custom", command: str | None = None, force: bool = False,
           timing: dict | None = None):
    """Record ``scenarios`` flown by ``monitor`` (a built-in name, ``module:Class`` or ``policy:FILE``)
    into the Minari dataset ``dataset_id`` under ``out_dir`` (default: MINARI_DATASETS_PATH or
    ~/.minari/datasets). Returns the MinariDataset. ``timing`` (a dict) receives the wall times."""
    if data_format not in FORMATS:
        raise ValueError(f"--format must be one of {list(FORMATS)}, got {data_format!r}")
    if not scenarios:
        raise ValueError("no scenarios to record")
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
        os.environ["MINARI_DATASETS_PATH"] = os.path.abspath(out_dir)
    minari = _minari()
    from minari.dataset.minari_dataset import parse_dataset_id
    try:
        parse_dataset_id(dataset_id)
    except Exception as exc:
        raise ValueError(f"--id {dataset_id!r} is not a Minari dataset id (namespace/name-vN): {exc}") from exc
    if dataset_id in minari.list_local_datasets():
        if not force:
            raise ValueError(f"dataset {dataset_id!r} exists in {os.environ.get('MINARI_DATASETS_PATH', '~/.minari')}"
                             "; pass --force to replace it")
        minari.delete_dataset(dataset_id)
    mon = make_monitor(monitor)
    t0 = time.perf_counter()
    labels = damaging_labels(scenarios) if reference else [None] * len(scenarios)
    t1 = time.perf_counter()
    env = make_env(scenarios)
    command = command or f"evaluate.benchmark.datasets.record({monitor!r}, <{len(scenarios)} scenarios of {suite_name}>, ...)"
    ds, t_write, steps = None, 0.0, 0
    warnings.filterwarnings("ignore", message=r"`(author|author_email|code_permalink|eval_env)` is set to None",
                            category=UserWarning)  # the card names the code commit; eval env = this env
    for start in range(0, len(scenarios), CHUNK_FLIGHTS):  # bounded memory: chunks appended to the dataset
        part = [fly_episode(env, mon, sc, dmg, start + k)
                for k, (sc, dmg) in enumerate(zip(scenarios[start:start + CHUNK_FLIGHTS], labels[start:]))]
        steps += sum(len(b) for b in part)
        tw = time.perf_counter()
        if ds is None:
            ds = minari.create_dataset_from_buffers(
                dataset_id, part, env, algorithm_name=mon.name, data_format=data_format,
                description=card(dataset_id, monitor, suite_name, scenarios, env, data_format, command, reference),
                requirements=[f"gymnasium>={gymnasium_version()}"])
        else:
            ds.storage.update_episodes(part)
        t_write += time.perf_counter() - tw
    t2 = time.perf_counter()
    if timing is not None:
        timing.update(reference_s=t1 - t0, fly_s=t2 - t1 - t_write, write_s=t_write, steps=steps)
    return minari.load_dataset(dataset_id)


def gymnasium_version() -> str:
    import gymnasium
    return gymnasium.__version__


def episode_scenario(dataset, episode_index: int):
    """The Scenario of a stored episode (from its reset options)."""
    meta = next(iter(dataset.storage.get_episode_metadata([episode_index])))
    opts = meta.get("options") or {}
    sc = opts.get("scenario")
    if sc is None:
        raise ValueError(f"episode {episode_index} has no scenario in its reset options: not a hydro-omf dataset")
    return Scenario.from_json(sc)


def replay(dataset, episode_index: int, env=None):
    """Fly a stored episode's scenario with its stored actions; returns the observations (n_steps + 1, obs)."""
    import numpy as np
    ep = dataset[episode_index]
    sc = episode_scenario(dataset, episode_index)
    env = env or dataset.recover_environment()
    obs, _ = env.reset(seed=int(sc.seed), options={"scenario": sc})
    out = [obs]
    for a in ep.actions:
        obs, _r, term, trunc, _i = env.step(int(a))
        out.append(obs)
        if term or trunc:
            break
    return np.asarray(out)


def measure_overhead(monitor: str, scenarios, data_format: str, out_dir: str, repeats: int = 3) -> dict:
    """Wall time of the same flights in the plain registered env and recorded (kept in lists and
    written), alternated (plain, recorded, plain, recorded) to share the machine's load; size on disk."""
    mon = make_monitor(monitor)
    env = make_env(scenarios)
    plain, rec, write, sizes = [], [], [], []
    for k in range(repeats):
        t = time.perf_counter()
        steps = sum(fly_episode(env, mon, sc, None) for sc in scenarios)
        plain.append(time.perf_counter() - t)
        timing = {}
        ds_id = f"hydro_omf/overhead-{data_format}{k}-v0"
        ds = record(monitor, scenarios, ds_id, data_format, out_dir, reference=False, force=True, timing=timing)
        rec.append(timing["fly_s"] + timing["write_s"])
        write.append(timing["write_s"])
        sizes.append(_du(os.path.join(os.environ["MINARI_DATASETS_PATH"], *ds_id.split("/"))))
        del ds
    p, r = min(plain), min(rec)
    return {"format": data_format, "flights": len(scenarios), "steps": steps, "plain_s": p, "recorded_s": r,
            "write_s": min(write), "plain_runs_s": plain, "recorded_runs_s": rec,
            "overhead_pct": 100.0 * (r - p) / p, "kb_per_flight": sizes[-1] / 1024 / len(scenarios)}


def _du(path: str) -> int:
    return sum(os.path.getsize(os.path.join(d, f)) for d, _s, fs in os.walk(path) for f in fs)


def main(monitor: str, suite: str | None, n: int | None, out_dir: str, data_format: str = "hdf5",
         dataset_id: str | None = None, seed: int = 0, reference: bool = True, force: bool = False,
         measure: bool = False) -> int:
    scenarios, name = scenarios_for(suite, n, seed)
    if measure:
        print(json.dumps(measure_overhead(monitor, scenarios, data_format, out_dir), indent=1))
        return 0
    dataset_id = dataset_id or default_id(monitor, name)
    timing = {}
    ds = record(monitor, scenarios, dataset_id, data_format, out_dir, reference, name,
                "python -m evaluate " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["dataset"] else None, force,
                timing)
    path = os.path.join(os.environ.get("MINARI_DATASETS_PATH", ""), *dataset_id.split("/"))
    size = _du(path)
    print(f"dataset {dataset_id}: {ds.total_episodes} flights, {ds.total_steps} steps, {size / 1024:.0f} KB "
          f"({size / 1024 / ds.total_episodes:.0f} KB per flight) in {path}; reference {timing['reference_s']:.1f} s, "
          f"flying {timing['fly_s']:.1f} s, writing {timing['write_s']:.1f} s")
    print(f"load it: MINARI_DATASETS_PATH={os.path.abspath(out_dir)} python -c \"import minari; "
          f"ds = minari.load_dataset('{dataset_id}'); print(ds[0].infos['omf_active'])\"")
    return 0
