"""Policy hyperparameter search with Ray Tune (``python -m train tune``; ``pip install -e '.[train,ray]'``).

Each trial trains a PPO policy (train/trainer.py) with a point of :func:`policy_space` laid over the
shipped PPO config, then scores ``policy:<model.zip>`` on the first ``n`` dev scenarios with the
trials, objective and result file of evaluate/scaleout/ray_tune.py (the S-N ``score``; the test
suite is never touched). Each trial takes one CPU; the best config and every trial's metrics go to
``OUT/best_policy.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from evaluate.benchmark.flights import damaging_seeds
from evaluate.benchmark.suites import suite_hash
from evaluate.scaleout.backends import ensure_ray, import_ray
from evaluate.scaleout.ray_tune import (METRIC_KEYS, check_result_path, collect_trials, dev_scenarios, dev_score,
                                        finite_metrics, print_result, run_tuner, write_result)
from monitors.policy import PolicyMonitor

from . import config as TC
from .trainer import train

POLICY_ALGO = "ppo"


def policy_space() -> dict:
    """PPO hyperparameters searched (batch_size follows n_steps x n_envs / 4)."""
    import_ray()
    import ray.tune as tune
    return {"learning_rate": tune.loguniform(1e-4, 1e-3), "gamma": tune.choice([0.99, 0.995, 0.999]),
            "n_steps": tune.choice([64, 128, 256]), "ent_coef": tune.choice([0.0, 1e-3, 1e-2]),
            "clip_range": tune.choice([0.1, 0.2, 0.3])}


def train_policy(config: dict, out_dir: str, timesteps: int = 20_000, seed: int = 0, n_envs: int = 8) -> str:
    """Train one policy with ``config`` (PPO hyperparameters) laid over the shipped PPO config into
    ``out_dir``; the model path."""
    os.makedirs(out_dir, exist_ok=True)
    cfg = dict(config)
    n_steps = int(cfg.get("n_steps", 128))
    cfg.setdefault("batch_size", max(32, n_steps * n_envs // 4))
    import yaml
    base = TC.read_yaml(TC.default_config_path(POLICY_ALGO))
    base.update(cfg)
    path = os.path.join(out_dir, "hpo_config.yml")
    with open(path, "w") as fh:
        yaml.safe_dump({TC.ENV_ID: base}, fh, sort_keys=False)
    _model, out, _info = train(POLICY_ALGO, config=path, total_steps=timesteps, n_envs=n_envs, seed=seed,
                                     out=out_dir, eval_freq=0, checkpoint_freq=0, progress_bar=False,
                                     torch_threads=1, verbose=0, command=["train.hpo.train_policy"])
    return os.path.join(out, "model.zip")


def policy_trial(config: dict, scenario_dicts=(), damaging=(), timesteps: int = 20_000, seed: int = 0,
                 root: str = "") -> None:
    """Ray Tune trainable: train a policy with ``config``, score it on the dev scenarios."""
    from ray import tune
    t0 = time.perf_counter()
    out_dir = os.path.join(root, tune.get_context().get_trial_id())
    model = train_policy(config, out_dir, timesteps, seed)
    t1 = time.perf_counter()
    m = dev_score(PolicyMonitor(model), list(scenario_dicts), set(damaging), "policy")
    tune.report({**finite_metrics(m), "model": os.path.abspath(model), "train_s": t1 - t0,
                 "trial_s": time.perf_counter() - t0})


def tune_policy(samples: int = 4, n: int = 24, timesteps: int = 20_000, seed: int = 0, out_dir: str = "results/tune",
                address: str | None = None, jobs: int | None = None) -> dict:
    """Ray Tune over PPO hyperparameters (:func:`policy_space`), each trial trained with the train
    package and scored on the first ``n`` dev scenarios."""
    try:
        TC.algo_class(POLICY_ALGO)
    except ImportError as exc:
        raise ImportError(f"policy search needs the train extra: pip install torch==2.13.0 && "
                          f"pip install -e '.[train,ray]' ({exc})") from exc
    ray = import_ray()
    started = ensure_ray(jobs, address)
    try:
        from ray import tune
        scen = dev_scenarios(n)
        damaging = damaging_seeds(scen, backend="ray")
        root = os.path.abspath(os.path.join(out_dir, "policies"))
        space = policy_space()
        t0 = time.perf_counter()
        results = run_tuner(tune.with_parameters(policy_trial, scenario_dicts=[s.to_dict() for s in scen],
                                             damaging=damaging, timesteps=timesteps, seed=seed, root=root),
                        space, samples, seed, out_dir, "policy_ppo")
        wall = time.perf_counter() - t0
        best = results.get_best_result(metric="score", mode="max")
        params = list(space)
        out = {"what": "policy", "algo": POLICY_ALGO, "suite": "dev", "n_scenarios": n, "suite_hash": suite_hash(scen),
               "timesteps": timesteps, "objective": "score (S-N, docs/benchmark.md)",
               "best_params": {k: best.config[k] for k in params}, "best_score": best.metrics["score"],
               "best_model": best.metrics.get("model"),
               "best_metrics": {k: v for k, v in best.metrics.items() if k in METRIC_KEYS},
               "trials": sorted(collect_trials(results, params), key=lambda t: -t.get("score", -1)),
               "tune_wall_s": wall, "cluster_cpus": int(ray.cluster_resources().get("CPU", 0))}
    finally:
        if started:
            ray.shutdown()
    write_result(out, out_dir, "best_policy.json")
    return out


def main_policy(samples=4, n=24, timesteps=20_000, seed=0, out_dir="results/tune", address=None, jobs=None,
                force=False):
    check_result_path(out_dir, "best_policy.json", force)
    out = tune_policy(samples, n, timesteps, seed, out_dir, address, jobs)
    print_result(out, out_dir, "best_policy.json")
    return 0


def main(argv=None) -> int:
    """``python -m train tune [--samples 4] [--n 24] [--timesteps 20000] [--seed 0] [--out DIR]
    [--address ADDR] [--jobs N] [--force]``."""
    ap = argparse.ArgumentParser(prog="python -m train tune", description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=4, help="trials (default 4)")
    ap.add_argument("--n", type=int, default=24, help="dev scenarios per trial (default 24)")
    ap.add_argument("--timesteps", type=int, default=20_000, help="training steps per trial (default 20000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", metavar="DIR", default="results/tune", help="Ray Tune storage and best_policy.json")
    ap.add_argument("--address", help="a Ray cluster (auto or ray://host:10001); default: a local instance")
    ap.add_argument("--jobs", type=int, help="CPUs of a local Ray instance")
    ap.add_argument("--force", action="store_true", help="overwrite an existing best_policy.json")
    a = ap.parse_args(sys.argv[1:] if argv is None else argv)
    return main_policy(a.samples, a.n, a.timesteps, a.seed, a.out, a.address, a.jobs, a.force)
