"""Monitor threshold tuning and policy hyperparameter search with Ray Tune (``pip install -e '.[ray]'``).

``python -m evaluate tune monitor --monitor residual [--search grid|random --samples N] [--n 24]``
``python -m evaluate tune policy [--samples 4 --timesteps 20000 --n 24]``

The objective is always the benchmark's S-N ``score`` (docs/benchmark.md) on the public ``dev``
suite (its first ``n`` scenarios, as ``python -m evaluate benchmark --suite dev --n N`` flies them);
the held-out ``test`` suite is never touched here (score the winner on it once, afterwards).

* monitor tuning: the parameter spaces of ``monitors/tune.py`` (``SWEEPS``): ``grid`` flies exactly
  its values, ``random`` draws ``samples`` values log-uniformly from half the smallest to twice the
  largest (tuple-valued parameters, such as band_amplitude's limits, are drawn from its list). The
  "keep" reference (which OMFs are damaging) does not depend on the monitor: it is flown once, on
  the driver's backend, and shared with every trial.
* policy search: each trial trains a policy through the ``train`` package's Python API (``train.run(config,
  out_dir) -> model path`` if it exists, else ``train.train(algo, config=FILE, ...)`` of
  train/trainer.py), then benchmarks ``policy:<model.zip>`` on the same dev scenarios.

Each trial takes one CPU; Ray Tune runs as many at once as the cluster has. The best config and
every trial's metrics go to ``OUT/best_<what>.json``; Ray Tune's own records to ``OUT/ray_results``.
"""
from __future__ import annotations

import json
import math
import os
import time

from .backends import ensure_ray, import_ray

POLICY_ALGO = "ppo"


# ---------------------------------------------------------------------------------------------- spaces
def monitor_space(monitor: str, search: str = "grid") -> dict:
    """Ray Tune param_space for ``monitor``: monitors/tune.py's values (grid) or around them (random)."""
    from monitors.tune import SWEEPS
    if search not in ("grid", "random"):
        raise ValueError(f"search = {search!r} is not allowed; allowed: ['grid', 'random']")
    if monitor not in SWEEPS:
        raise ValueError(f"monitor = {monitor!r} has no tuning space; allowed: {sorted(SWEEPS)} (monitors/tune.py)")
    import_ray()
    import ray.tune as tune
    param, values = SWEEPS[monitor]
    if search == "grid":
        return {param: tune.grid_search(list(values))}
    if all(isinstance(v, (int, float)) for v in values):
        return {param: tune.loguniform(min(values) / 2.0, max(values) * 2.0)}
    return {param: tune.choice(list(values))}


def policy_space() -> dict:
    """PPO hyperparameters searched (batch_size follows n_steps x n_envs / 4)."""
    import_ray()
    import ray.tune as tune
    return {"learning_rate": tune.loguniform(1e-4, 1e-3), "gamma": tune.choice([0.99, 0.995, 0.999]),
            "n_steps": tune.choice([64, 128, 256]), "ent_coef": tune.choice([0.0, 1e-3, 1e-2]),
            "clip_range": tune.choice([0.1, 0.2, 0.3])}


# ---------------------------------------------------------------------------------------------- objective
def dev_scenarios(n: int) -> list:
    """The first ``n`` scenarios of the dev suite: the only suite tuning may see."""
    from .benchmark import suite_scenarios
    return suite_scenarios("dev", n)


def keep_reference(scenarios: list, backend: str = "local", jobs: int | None = None,
                   address: str | None = None) -> list[int]:
    """Seeds of the damaging OMF scenarios (the keep reference spends the budget)."""
    from .benchmark import run_suite
    outs = run_suite(scenarios, [], jobs=jobs, progress=False, backend=backend, address=address)
    return sorted(o["seed"] for o in outs if o["damaging"])


def dev_score(monitor, scenario_dicts: list[dict], damaging: set[int], label: str = "m") -> dict:
    """Benchmark metrics (with ``score``) of one monitor object over the dev scenarios."""
    from hydro_env.env import ElevatorOMFEnv
    from hydro_env.scenarios import Scenario
    from .benchmark import fly, metrics
    env = ElevatorOMFEnv()
    outs = []
    for d in scenario_dicts:
        sc = Scenario.from_dict(d)
        o = fly(monitor, sc, env)
        o["monitor"], o["damaging"] = label, bool(sc.omf is not None and sc.seed in damaging)
        outs.append(o)
    return metrics(outs)


def _finite(m: dict) -> dict:
    return {k: (float(v) if isinstance(v, float) else v) for k, v in m.items()
            if not (isinstance(v, float) and math.isnan(v))}


def monitor_trial(config: dict, monitor: str = "", scenario_dicts=(), damaging=()) -> None:
    """Ray Tune trainable: one monitor configuration on the dev scenarios, reports its metrics."""
    from ray import tune
    from .campaign import build_monitor
    t0 = time.perf_counter()
    m = dev_score(build_monitor({"spec": monitor, "params": dict(config)}), list(scenario_dicts), set(damaging),
                  monitor)
    tune.report({**_finite(m), "trial_s": time.perf_counter() - t0})


def train_policy(config: dict, out_dir: str, timesteps: int = 20_000, seed: int = 0, n_envs: int = 8) -> str:
    """Train one policy with ``config`` (PPO hyperparameters) into ``out_dir``; the model path.

    Uses ``train.run(config, out_dir) -> path`` when the train package has it; else
    ``train.train(algo, config=FILE, total_steps, n_envs, seed, out, ...)`` with FILE the shipped
    PPO config with ``config`` laid over it."""
    import train
    os.makedirs(out_dir, exist_ok=True)
    cfg = dict(config)
    n_steps = int(cfg.get("n_steps", 128))
    cfg.setdefault("batch_size", max(32, n_steps * n_envs // 4))
    if hasattr(train, "run"):
        return str(train.run({**cfg, "n_timesteps": timesteps, "n_envs": n_envs, "seed": seed}, out_dir))
    from train import config as TC
    import yaml
    base = TC.read_yaml(TC.default_config_path(POLICY_ALGO))
    base.update(cfg)
    path = os.path.join(out_dir, "hpo_config.yml")
    with open(path, "w") as fh:
        yaml.safe_dump({TC.ENV_ID: base}, fh, sort_keys=False)
    _model, out, _info = train.train(POLICY_ALGO, config=path, total_steps=timesteps, n_envs=n_envs, seed=seed,
                                     out=out_dir, eval_freq=0, checkpoint_freq=0, progress_bar=False,
                                     torch_threads=1, verbose=0, command=["ray_tune.train_policy"])
    return os.path.join(out, "model.zip")


def policy_trial(config: dict, scenario_dicts=(), damaging=(), timesteps: int = 20_000, seed: int = 0,
                 root: str = "") -> None:
    """Ray Tune trainable: train a policy with ``config``, score it on the dev scenarios."""
    from ray import tune
    from .policy import PolicyMonitor
    t0 = time.perf_counter()
    out_dir = os.path.join(root, tune.get_context().get_trial_id())
    model = train_policy(config, out_dir, timesteps, seed)
    t1 = time.perf_counter()
    m = dev_score(PolicyMonitor(model), list(scenario_dicts), set(damaging), "policy")
    tune.report({**_finite(m), "model": os.path.abspath(model), "train_s": t1 - t0,
                 "trial_s": time.perf_counter() - t0})


# ---------------------------------------------------------------------------------------------- drivers
def _tune(trainable, space: dict, num_samples: int, seed: int, out_dir: str, name: str, cpus_per_trial: float = 1):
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


def _collect(results, params: list[str]) -> list[dict]:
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
    from .benchmark import suite_hash
    ray = import_ray()
    started = ensure_ray(jobs, address)
    try:
        from ray import tune
        scen = dev_scenarios(n)
        damaging = keep_reference(scen, backend="ray")
        t0 = time.perf_counter()
        results = _tune(tune.with_parameters(monitor_trial, monitor=monitor, scenario_dicts=[s.to_dict() for s in scen],
                                             damaging=damaging),
                        space, 1 if search == "grid" else samples, seed, out_dir, f"monitor_{monitor}_{search}")
        wall = time.perf_counter() - t0
        best = results.get_best_result(metric="score", mode="max")
        params = list(space)
        out = {"what": "monitor", "monitor": monitor, "search": search, "suite": "dev", "n_scenarios": n,
               "suite_hash": suite_hash(scen), "objective": "score (S-N, docs/benchmark.md)",
               "best_params": {k: best.config[k] for k in params}, "best_score": best.metrics["score"],
               "best_metrics": {k: v for k, v in best.metrics.items() if k in _METRIC_KEYS},
               "trials": sorted(_collect(results, params), key=lambda t: -t.get("score", -1)),
               "tune_wall_s": wall, "cluster_cpus": int(ray.cluster_resources().get("CPU", 0)),
               "campaign_monitor_entry": {"name": monitor, "label": f"{monitor}_tuned",
                                          "params": {k: best.config[k] for k in params}}}
    finally:
        if started:
            ray.shutdown()
    _write(out, out_dir, f"best_{monitor}.json")
    return out


_METRIC_KEYS = ("score", "damaging_detected", "damaging_total", "omf_detected", "omf_total", "false_passivations",
                "healthy_flights", "wrong_lane", "early_passivations", "latency_ms_median", "latency_periods_median",
                "budget_used_max")


def tune_policy(samples: int = 4, n: int = 24, timesteps: int = 20_000, seed: int = 0, out_dir: str = "results/tune",
                address: str | None = None, jobs: int | None = None) -> dict:
    """Ray Tune over PPO hyperparameters (:func:`policy_space`), each trial trained with the train
    package and scored on the first ``n`` dev scenarios."""
    try:
        import train  # noqa: F401
        from train import config as TC
        TC.algo_class(POLICY_ALGO)
    except ImportError as exc:
        raise ImportError(f"policy search needs the train extra: pip install torch==2.13.0 && "
                          f"pip install -e '.[train,ray]' ({exc})") from exc
    from .benchmark import suite_hash
    ray = import_ray()
    started = ensure_ray(jobs, address)
    try:
        from ray import tune
        scen = dev_scenarios(n)
        damaging = keep_reference(scen, backend="ray")
        root = os.path.abspath(os.path.join(out_dir, "policies"))
        space = policy_space()
        t0 = time.perf_counter()
        results = _tune(tune.with_parameters(policy_trial, scenario_dicts=[s.to_dict() for s in scen],
                                             damaging=damaging, timesteps=timesteps, seed=seed, root=root),
                        space, samples, seed, out_dir, "policy_ppo")
        wall = time.perf_counter() - t0
        best = results.get_best_result(metric="score", mode="max")
        params = list(space)
        out = {"what": "policy", "algo": POLICY_ALGO, "suite": "dev", "n_scenarios": n, "suite_hash": suite_hash(scen),
               "timesteps": timesteps, "objective": "score (S-N, docs/benchmark.md)",
               "best_params": {k: best.config[k] for k in params}, "best_score": best.metrics["score"],
               "best_model": best.metrics.get("model"),
               "best_metrics": {k: v for k, v in best.metrics.items() if k in _METRIC_KEYS},
               "trials": sorted(_collect(results, params), key=lambda t: -t.get("score", -1)),
               "tune_wall_s": wall, "cluster_cpus": int(ray.cluster_resources().get("CPU", 0))}
    finally:
        if started:
            ray.shutdown()
    _write(out, out_dir, "best_policy.json")
    return out


def _write(out: dict, out_dir: str, name: str) -> str:
    from .outputs import atomic_write_json
    os.makedirs(out_dir, exist_ok=True)
    p = os.path.join(out_dir, name)
    atomic_write_json(p, json.loads(json.dumps(out, default=str)), indent=1)
    return p


def _check_out(out_dir: str, name: str, force: bool) -> None:
    """Before any trial: ``out_dir`` can be created and ``out_dir/name`` is new (or ``force``)."""
    from .outputs import check_output_dir, check_output_path
    check_output_dir(out_dir, "--out")
    if os.path.isdir(out_dir):
        check_output_path(os.path.join(out_dir, name), force, "the tune result")


def _print(out: dict, out_dir: str, name: str) -> None:
    print(f"{'score':>6}  params")
    for t in out["trials"]:
        print(f"{t.get('score', float('nan')):6.3f}  {t['params']}" + (f"  ERROR {t['error']}" if "error" in t else ""))
    print(f"best on dev ({out['n_scenarios']} scenarios, hash {out['suite_hash']}): {out['best_params']} "
          f"score {out['best_score']:.3f}; {len(out['trials'])} trials in {out['tune_wall_s']:.0f} s on "
          f"{out['cluster_cpus']} CPUs -> {os.path.join(out_dir, name)}")


def main_monitor(monitor, search="grid", samples=8, n=24, seed=0, out_dir="results/tune", address=None, jobs=None,
                 force=False):
    _check_out(out_dir, f"best_{monitor}.json", force)
    out = tune_monitor(monitor, search, samples, n, seed, out_dir, address, jobs)
    _print(out, out_dir, f"best_{monitor}.json")
    return 0


def main_policy(samples=4, n=24, timesteps=20_000, seed=0, out_dir="results/tune", address=None, jobs=None,
                force=False):
    _check_out(out_dir, "best_policy.json", force)
    out = tune_policy(samples, n, timesteps, seed, out_dir, address, jobs)
    _print(out, out_dir, "best_policy.json")
    return 0
