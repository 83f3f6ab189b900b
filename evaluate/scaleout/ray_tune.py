"""Monitor threshold tuning with Ray Tune (``pip install -e '.[ray]'``).

``python -m evaluate tune monitor --monitor residual [--search grid|random --samples N] [--n 24]``
(the policy hyperparameter search built on the same trials is ``python -m train tune``, train/hpo.py)

The objective is always the benchmark's S-N ``score`` (docs/benchmark.md) on the public ``dev``
suite (its first ``n`` scenarios, as ``python -m evaluate benchmark --suite dev --n N`` flies them);
the held-out ``test`` suite is never touched here (score the winner on it once, afterwards).

* monitor tuning: the parameter spaces of evaluate/benchmark/tuning.py (``SWEEPS``): ``grid`` flies exactly
  its values, ``random`` draws ``samples`` values log-uniformly from half the smallest to twice the
  largest (tuple-valued parameters, such as band_amplitude's limits, are drawn from its list). The
  "keep" reference (which OMFs are damaging) does not depend on the monitor: it is flown once, on
  the driver's backend, and shared with every trial.

Each trial takes one CPU; Ray Tune runs as many at once as the cluster has. The best config and
every trial's metrics go to ``OUT/best_<what>.json``; Ray Tune's own records to ``OUT/ray_results``.
"""
from __future__ import annotations

import json
import math
import os
import time

from hydro_env.scenarios import Scenario
from monitors.registry import build_monitor

from ..benchmark.flights import damaging_seeds, fly_scenarios
from ..benchmark.scoring import leaderboard_row
from ..benchmark.suites import suite_hash, suite_scenarios
from ..benchmark.tuning import SWEEPS
from ..outputs import atomic_write_json, check_output_dir, check_output_path
from .backends import ensure_ray, import_ray


# ---------------------------------------------------------------------------------------------- spaces
def monitor_space(monitor: str, search: str = "grid") -> dict:
    """Ray Tune param_space for ``monitor``: evaluate/benchmark/tuning.py's values (grid) or around them (random)."""
    if search not in ("grid", "random"):
        raise ValueError(f"search = {search!r} is not allowed; allowed: ['grid', 'random']")
    if monitor not in SWEEPS:
        raise ValueError(f"monitor = {monitor!r} has no tuning space; allowed: {sorted(SWEEPS)} (evaluate/benchmark/tuning.py)")
    import_ray()
    import ray.tune as tune
    param, values = SWEEPS[monitor]
    if search == "grid":
        return {param: tune.grid_search(list(values))}
    if all(isinstance(v, (int, float)) for v in values):
        return {param: tune.loguniform(min(values) / 2.0, max(values) * 2.0)}
    return {param: tune.choice(list(values))}


# ---------------------------------------------------------------------------------------------- objective
def dev_scenarios(n: int) -> list:
    """The first ``n`` scenarios of the dev suite: the only suite tuning may see."""
    return suite_scenarios("dev", n)


def dev_score(monitor, scenario_dicts: list[dict], damaging: set[int], label: str = "m") -> dict:
    """The leaderboard row of one monitor object over the dev scenarios (``damaging``: the seeds
    the keep reference found damaging, flown once by the driver)."""
    outs = fly_scenarios({label: monitor}, (Scenario.from_dict(d) for d in scenario_dicts), damaging_seeds=damaging)
    return leaderboard_row(outs)


def finite_metrics(m: dict) -> dict:
    """``m`` without its NaN entries (Ray Tune's reports take finite numbers)."""
    return {k: (float(v) if isinstance(v, float) else v) for k, v in m.items()
            if not (isinstance(v, float) and math.isnan(v))}


def monitor_trial(config: dict, monitor: str = "", scenario_dicts=(), damaging=()) -> None:
    """Ray Tune trainable: one monitor configuration on the dev scenarios, reports its metrics."""
    from ray import tune
    t0 = time.perf_counter()
    m = dev_score(build_monitor({"spec": monitor, "params": dict(config)}), list(scenario_dicts), set(damaging),
                  monitor)
    tune.report({**finite_metrics(m), "trial_s": time.perf_counter() - t0})


# ---------------------------------------------------------------------------------------------- drivers
def run_tuner(trainable, space: dict, num_samples: int, seed: int, out_dir: str, name: str, cpus_per_trial: float = 1):
    import ray.tune as tune
    from ray.tune.search.basic_variant import BasicVariantGenerator
    storage = os.path.abspath(os.path.join(out_dir, "ray_results"))
    tuner = tune.Tuner(
        tune.with_resources(trainable, {"cpu": cpus_per_trial}),
        param_space=space,
        tune_config=tune.TuneConfig(metric="score", mode="max", num_samples=num_samples,
                                    search_alg=BasicVariantGenerator(random_state=seed)),
        run_config=tune.RunConfig(name=name, storage_path=storage, verbose=0))
    return tuner.fit()


def collect_trials(results, params: list[str]) -> list[dict]:
    trials = []
    for r in results:
        if r.error is not None:
            trials.append({"params": {k: r.config.get(k) for k in params}, "error": str(r.error)})
            continue
        trials.append({"params": {k: r.config.get(k) for k in params}, **{k: v for k, v in r.metrics.items()
                       if k in ("score", "damaging_detected", "damaging_total", "omf_detected", "omf_total",
                                "false_passivations", "wrong_lane", "early_passivations", "latency_periods_median",
                                "budget_used_max", "model", "trial_s", "train_s")}})
    return trials


def tune_monitor(monitor: str, search: str = "grid", samples: int = 8, n: int = 24, seed: int = 0,
                 out_dir: str = "results/tune", address: str | None = None, jobs: int | None = None) -> dict:
    """Ray Tune over ``monitor``'s threshold on the first ``n`` dev scenarios; the best config
    (also written to ``OUT/best_<monitor>.json``)."""
    space = monitor_space(monitor, search)
    ray = import_ray()
    started = ensure_ray(jobs, address)
    try:
        from ray import tune
        scen = dev_scenarios(n)
        damaging = damaging_seeds(scen, backend="ray")
        t0 = time.perf_counter()
        results = run_tuner(tune.with_parameters(monitor_trial, monitor=monitor, scenario_dicts=[s.to_dict() for s in scen],
                                             damaging=damaging),
                        space, 1 if search == "grid" else samples, seed, out_dir, f"monitor_{monitor}_{search}")
        wall = time.perf_counter() - t0
        best = results.get_best_result(metric="score", mode="max")
        params = list(space)
        out = {"what": "monitor", "monitor": monitor, "search": search, "suite": "dev", "n_scenarios": n,
               "suite_hash": suite_hash(scen), "objective": "score (S-N, docs/benchmark.md)",
               "best_params": {k: best.config[k] for k in params}, "best_score": best.metrics["score"],
               "best_metrics": {k: v for k, v in best.metrics.items() if k in METRIC_KEYS},
               "trials": sorted(collect_trials(results, params), key=lambda t: -t.get("score", -1)),
               "tune_wall_s": wall, "cluster_cpus": int(ray.cluster_resources().get("CPU", 0)),
               "campaign_monitor_entry": {"name": monitor, "label": f"{monitor}_tuned",
                                          "params": {k: best.config[k] for k in params}}}
    finally:
        if started:
            ray.shutdown()
    write_result(out, out_dir, f"best_{monitor}.json")
    return out


METRIC_KEYS = ("score", "damaging_detected", "damaging_total", "omf_detected", "omf_total", "false_passivations",
                "healthy_flights", "wrong_lane", "early_passivations", "latency_ms_median", "latency_periods_median",
                "budget_used_max")


def write_result(out: dict, out_dir: str, name: str) -> str:
    os.makedirs(out_dir, exist_ok=True)
    p = os.path.join(out_dir, name)
    atomic_write_json(p, json.loads(json.dumps(out, default=str)), indent=1)
    return p


def check_result_path(out_dir: str, name: str, force: bool) -> None:
    """Before any trial: ``out_dir`` can be created and ``out_dir/name`` is new (or ``force``)."""
    check_output_dir(out_dir, "--out")
    if os.path.isdir(out_dir):
        check_output_path(os.path.join(out_dir, name), force, "the tune result")


def print_result(out: dict, out_dir: str, name: str) -> None:
    print(f"{'score':>6}  params")
    for t in out["trials"]:
        print(f"{t.get('score', float('nan')):6.3f}  {t['params']}" + (f"  ERROR {t['error']}" if "error" in t else ""))
    print(f"best on dev ({out['n_scenarios']} scenarios, hash {out['suite_hash']}): {out['best_params']} "
          f"score {out['best_score']:.3f}; {len(out['trials'])} trials in {out['tune_wall_s']:.0f} s on "
          f"{out['cluster_cpus']} CPUs -> {os.path.join(out_dir, name)}")


def main_monitor(monitor, search="grid", samples=8, n=24, seed=0, out_dir="results/tune", address=None, jobs=None,
                 force=False):
    check_result_path(out_dir, f"best_{monitor}.json", force)
    out = tune_monitor(monitor, search, samples, n, seed, out_dir, address, jobs)
    print_result(out, out_dir, f"best_{monitor}.json")
    return 0
