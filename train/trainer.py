"""Build the batched env and the SB3 model from a resolved config, train, checkpoint, resume, save.

Output directory (``--out``)::

    model.zip          the final model (SB3 zip: policy weights, optimizer state, hyperparameters)
    vecnormalize.json  the VecNormalize statistics the policy's observations are scaled with (if normalize;
                       JSON, train.model_io.save_norm_stats: no pickle to trust)
    config.yml         the resolved config: algo, run keys, hyperparameters, seed (what PolicyMonitor reads)
    versions.json      python / numpy / numba / torch / SB3 / gymnasium / hydro-omf versions, git commit,
                       command, wall time, total steps, steps/s
    eval.jsonl         one line of benchmark metrics per evaluation (dev scenarios)
    best/              the best-scoring model of the evaluations (model.zip, vecnormalize.json, config.yml, eval.json)
    checkpoints/step_<N>/   periodic model.zip + vecnormalize.json + config.yml (resume from these: SB3's
                       full load, optimizer state and schedules included, i.e. cloudpickle: trusted files only)
    tb/<algo>_<k>/     TensorBoard event files (``tensorboard --logdir out/tb``)
"""
from __future__ import annotations

import json
import math
import os
import sys
import time

from stable_baselines3.common.vec_env import VecFrameStack, VecMonitor, VecNormalize

from evaluate.outputs import atomic_write_json
from hydro_env.sb3 import SB3VecEnv
from monitors.policy import LEGACY_NORM_STATS_FILE, NORM_STATS_FILE, load_norm_stats
from monitors.policy_format import algo_kwargs
from monitors.policy_nets import CUSTOM_POLICIES

from . import config as C
from .callbacks import BenchmarkEvalCallback, CheckpointEveryCallback
from .features import ValveResidualVecEnv
from .model_io import apply_norm_stats, save_model_dir, versions


def make_venv(cfg: dict, seed: int | None, vecnormalize_path: str | None = None):
    """SB3VecEnv (native batch) -> VecMonitor -> VecNormalize (if configured; with the statistics of
    ``vecnormalize_path``, a vecnormalize.json, when resuming) -> VecFrameStack (if > 1)."""

    venv = VecMonitor(SB3VecEnv(num_envs=cfg["n_envs"], seed=seed, **C.env_arguments(cfg["env_kwargs"])))
    if cfg.get("features"):
        venv = ValveResidualVecEnv(venv, cfg["features"], cfg["env_kwargs"].get("decision_frames", 10))
    if vecnormalize_path is not None:
        stats = load_norm_stats(vecnormalize_path)
        venv = VecNormalize(venv, training=True, **{k: stats[k] for k in ("norm_obs", "norm_reward", "clip_obs",
                                                                          "clip_reward", "gamma", "epsilon")})
        apply_norm_stats(venv, stats)
    elif cfg["normalize"] is not None:
        kw = dict(cfg["normalize"])
        kw.setdefault("gamma", cfg["hyperparameters"].get("gamma", 0.99))
        venv = VecNormalize(venv, **kw)
    if cfg["frame_stack"] > 1:
        venv = VecFrameStack(venv, cfg["frame_stack"])
    return venv


def _build_model(cfg: dict, venv, seed, tb_dir: str, verbose: int):
    cls = C.algo_class(cfg["algo"])
    policy = cfg["policy"]
    if policy in CUSTOM_POLICIES:
        policy = CUSTOM_POLICIES[policy]
    model = cls(policy, venv, seed=seed, device="cpu", tensorboard_log=tb_dir, verbose=verbose,
                **algo_kwargs(cfg))
    if cfg.get("initial_keep_probability") is not None:
        bias_towards_keep(model, cfg["initial_keep_probability"])
    return model


def bias_towards_keep(model, p: float) -> None:
    """Start a categorical policy at P(keep) = p, P(passivate 1) = P(passivate 2) = (1 - p) / 2.

    A uniform start passivates within a few steps of every flight, so the first updates see almost
    nothing but 3-step episodes (and the env spends its time resetting); from a policy that keeps
    most of the time, a passivation is a rare exploratory event, as in the benchmark's flights.
    SB3 initialises the action head with gain 0.01, so its bias sets the start."""

    import torch
    if hasattr(model.policy, "set_keep_probability"):  # monitors.policy_nets.LaneSymmetricPolicy
        model.policy.set_keep_probability(p)
        return
    net = model.policy.action_net
    with torch.no_grad():
        net.weight.mul_(0.1)
        net.bias.copy_(torch.tensor([math.log(p), math.log((1 - p) / 2), math.log((1 - p) / 2)]))


def train(algo: str | None = None, config: str | None = None, total_steps: int | None = None,
          n_envs: int | None = None, seed: int | None = 0, out: str | None = None, resume: str | None = None,
          eval_freq: int | None = None, eval_scenarios: int | None = None, checkpoint_freq: int | None = None,
          progress_bar: bool = True, torch_threads: int | None = 1, env_threads: int | None = None,
          verbose: int = 0, command: list | None = None):
    """One training run (or the continuation of one); returns (model, out_dir, versions dict)."""
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    overrides = {"n_timesteps": total_steps, "n_envs": n_envs, "eval_freq": eval_freq,
                 "eval_scenarios": eval_scenarios, "checkpoint_freq": checkpoint_freq}
    if torch_threads is not None:
        if not (isinstance(torch_threads, int) and torch_threads >= 1):
            raise C.ConfigError(f"--torch-threads must be an integer >= 1, got {torch_threads!r}")
    vn_path = None
    if resume:
        if not os.path.isfile(resume):
            raise C.ConfigError(f"--resume: checkpoint {resume!r} does not exist (give a checkpoint's model.zip)")
        ck = os.path.dirname(os.path.abspath(resume))
        cfg = C.load_resolved(os.path.join(ck, "config.yml"))
        if algo is not None and C.check_algo(algo) != cfg["algo"]:
            raise C.ConfigError(f"--algo {algo} does not match the checkpoint's algorithm {cfg['algo']!r}")
        if config is not None:
            raise C.ConfigError("--config cannot be given with --resume: the checkpoint's config.yml is used")
        if n_envs is not None and n_envs != cfg["n_envs"]:
            raise C.ConfigError(f"--n-envs {n_envs}: a resumed run keeps the checkpoint's n_envs = {cfg['n_envs']}")
        for k, v in overrides.items():
            if v is not None:
                cfg[k] = C._positive_int(k, v, allow_zero=k in ("eval_freq", "checkpoint_freq"))
        done = int(cfg.pop("num_timesteps", 0))
        seed = cfg.get("seed", seed)
        if os.path.exists(os.path.join(ck, NORM_STATS_FILE)):
            vn_path = os.path.join(ck, NORM_STATS_FILE)
        elif os.path.exists(os.path.join(ck, LEGACY_NORM_STATS_FILE)):
            raise C.ConfigError(f"--resume: the checkpoint's statistics are a pickle ({LEGACY_NORM_STATS_FILE}); if "
                                f"you trust it, convert it once: python -m train.export --convert-stats "
                                f"{os.path.join(ck, LEGACY_NORM_STATS_FILE)} --trusted-pickle")
        # default out dir: the run the checkpoint belongs to (<out>/checkpoints/step_N/model.zip)
        if out is None:
            parent = os.path.dirname(ck)
            out = os.path.dirname(parent) if os.path.basename(parent) == "checkpoints" else ck
    else:
        if algo is None:
            raise C.ConfigError(f"--algo is required (allowed: {list(C.ALGOS)}) unless --resume is given")
        cfg = C.resolve(algo, config, overrides)
        if seed is not None and not (isinstance(seed, int) and seed >= 0):
            raise C.ConfigError(f"--seed must be an integer >= 0, got {seed!r}")
        cfg["seed"] = seed
        out = out or os.path.join("runs", f"{cfg['algo']}_seed{seed}")
    C.algo_class(cfg["algo"])  # clear error now if the extra is missing
    if torch_threads is not None:
        import torch
        torch.set_num_threads(torch_threads)
    if env_threads is not None:
        import numba
        if not (isinstance(env_threads, int) and 1 <= env_threads <= numba.config.NUMBA_NUM_THREADS):
            raise C.ConfigError(f"--env-threads must be an integer in [1, {numba.config.NUMBA_NUM_THREADS}], "
                                f"got {env_threads!r}")
        numba.set_num_threads(env_threads)
    os.makedirs(out, exist_ok=True)
    tb_dir = os.path.join(out, "tb")

    if resume:
        cls = C.algo_class(cfg["algo"])
        # the resumed env gets fresh (still seeded) scenario streams
        env_seed = None if seed is None else int(seed) + 1_000_003 * (1 + done // max(1, cfg["n_envs"]))
        venv = make_venv(cfg, env_seed, vn_path)
        model = cls.load(resume, env=venv, device="cpu", tensorboard_log=tb_dir, verbose=verbose)
        rb = os.path.join(os.path.dirname(os.path.abspath(resume)), "replay_buffer.pkl")
        if hasattr(model, "load_replay_buffer") and os.path.exists(rb):
            model.load_replay_buffer(rb)
        done = int(model.num_timesteps)
    else:
        venv = make_venv(cfg, seed)
        model = _build_model(cfg, venv, seed, tb_dir, verbose)
        done = 0
    remaining = cfg["n_timesteps"] - done
    if remaining <= 0:
        raise C.ConfigError(f"--total-steps {cfg['n_timesteps']}: the checkpoint is already at {done} steps; "
                            f"give a larger total")
    C.dump(cfg, os.path.join(out, "config.yml"))
    callbacks = [CheckpointEveryCallback(cfg["checkpoint_freq"], out, cfg, cfg["save_replay_buffer"], verbose)]
    if cfg["eval_freq"] > 0:
        callbacks.append(BenchmarkEvalCallback(cfg["eval_freq"], cfg["eval_scenarios"], out, cfg, verbose=max(verbose, 1)))
    if progress_bar:
        import importlib.util
        missing = [m for m in ("tqdm", "rich") if importlib.util.find_spec(m) is None]
        if missing:
            print(f"note: no progress bar ({', '.join(missing)} missing: pip install -e '.[train]')", file=sys.stderr)
            progress_bar = False
    t_learn = time.perf_counter()
    model.learn(total_timesteps=remaining, callback=callbacks, progress_bar=progress_bar,
                reset_num_timesteps=not resume, tb_log_name=cfg["algo"])
    learn_s = time.perf_counter() - t_learn
    save_model_dir(model, out, cfg)
    info = versions({"command": command if command is not None else sys.argv, "started": started,
                     "wall_time_s": round(time.perf_counter() - t0, 1), "learn_time_s": round(learn_s, 1),
                     "total_steps": int(model.num_timesteps), "steps_this_run": int(model.num_timesteps - done),
                     "steps_per_s": round((model.num_timesteps - done) / max(learn_s, 1e-9), 1),
                     "resumed_from": os.path.abspath(resume) if resume else None})
    prev = os.path.join(out, "versions.json")
    if resume and os.path.exists(prev):  # keep the history of the segments of a resumed run
        with open(prev) as fh:
            old = json.load(fh)
        info["segments"] = old.get("segments", [{k: old.get(k) for k in ("command", "wall_time_s", "total_steps")}])
        info["segments"].append({k: info[k] for k in ("command", "wall_time_s", "total_steps")})
        info["wall_time_total_s"] = round(sum(s["wall_time_s"] or 0 for s in info["segments"]), 1)
    atomic_write_json(prev, info)
    venv.close()
    return model, out, info
