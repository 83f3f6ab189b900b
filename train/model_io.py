"""A training run's files: saving a model folder (model.zip, vecnormalize.json, config.yml), the
normalisation statistics as JSON (read back by monitors.policy.load_norm_stats), the adapter that
scores a live model as a monitor, and the run's provenance (versions.json)."""
from __future__ import annotations

import copy
import os
import pickle
import platform
import subprocess
from importlib import metadata

import numpy as np

from evaluate.outputs import atomic_write_json
from monitors.policy import (BENCH_DECISION_FRAMES, BENCH_WINDOW_FRAMES, NORM_STATS_FILE, NORM_STATS_FORMAT,
                             ObservationAdapter)

from . import config as C


def save_model_dir(model, folder: str, cfg: dict, replay_buffer: bool = False) -> str:
    """model.zip + vecnormalize.json (if any) + config.yml (+ replay_buffer.pkl) into ``folder``."""
    os.makedirs(folder, exist_ok=True)
    model.save(os.path.join(folder, "model.zip"))
    vn = model.get_vec_normalize_env()
    if vn is not None:
        save_norm_stats(vn, os.path.join(folder, NORM_STATS_FILE))
    C.dump({**cfg, "num_timesteps": int(model.num_timesteps)}, os.path.join(folder, "config.yml"))
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(os.path.join(folder, "replay_buffer.pkl"))
    return folder


def observation_adapter(model, cfg: dict, copy_stats: bool = False):
    """The PolicyMonitor adapter for ``model`` trained with ``cfg`` (its live VecNormalize statistics)."""
    vn = model.get_vec_normalize_env()
    obs_rms, clip, eps = None, 10.0, 1e-8
    if vn is not None and vn.norm_obs:
        obs_rms = copy.deepcopy(vn.obs_rms) if copy_stats else vn.obs_rms
        clip, eps = vn.clip_obs, vn.epsilon
    ek = cfg["env_kwargs"]
    return ObservationAdapter(ek.get("window_frames", BENCH_WINDOW_FRAMES), ek.get("decision_frames", BENCH_DECISION_FRAMES),
                              cfg["frame_stack"], obs_rms, clip, eps, cfg.get("features"))


def norm_stats_dict(vn) -> dict:
    """The statistics and settings of a VecNormalize (what its pickle would hold) as plain data."""
    def rms(r):
        return {"mean": np.asarray(r.mean, np.float64).tolist(), "var": np.asarray(r.var, np.float64).tolist(),
                "count": float(r.count)}
    return {"format": NORM_STATS_FORMAT, "norm_obs": bool(vn.norm_obs), "norm_reward": bool(vn.norm_reward),
            "clip_obs": float(vn.clip_obs), "clip_reward": float(vn.clip_reward), "gamma": float(vn.gamma),
            "epsilon": float(vn.epsilon), "obs_rms": rms(vn.obs_rms), "ret_rms": rms(vn.ret_rms)}


def save_norm_stats(vn, path: str) -> str:
    """``vn``'s statistics as JSON at ``path`` (atomically; floats round-trip exactly)."""
    return atomic_write_json(path, norm_stats_dict(vn), indent=None)


def apply_norm_stats(vn, stats: dict) -> None:
    """Put :func:`load_norm_stats` statistics into a VecNormalize (a resumed training run)."""
    vn.norm_obs, vn.norm_reward = stats["norm_obs"], stats["norm_reward"]
    vn.clip_obs, vn.clip_reward, vn.gamma, vn.epsilon = (stats[k] for k in ("clip_obs", "clip_reward", "gamma",
                                                                               "epsilon"))
    for k in ("obs_rms", "ret_rms"):
        r = getattr(vn, k)
        if np.shape(r.mean) != stats[k].mean.shape:
            raise ValueError(f"{k}: statistics of shape {stats[k].mean.shape}, the env's are {np.shape(r.mean)}")
        r.mean, r.var, r.count = stats[k].mean.copy(), stats[k].var.copy(), stats[k].count


def convert_legacy_norm_stats(pkl_path: str, json_path: str | None = None, trusted: bool = False) -> str:
    """Rewrite a legacy ``vecnormalize.pkl`` as ``vecnormalize.json`` (beside it by default).
    Unpickling runs whatever code the file holds: trusted files only (``trusted=True``)."""
    if not trusted:
        raise ValueError(f"{pkl_path!r} is a pickle: reading it can run arbitrary code. Convert it only if you "
                         f"trust the file: trusted=True (python -m train.export --convert-stats FILE "
                         f"--trusted-pickle)")
    with open(pkl_path, "rb") as fh:
        vn = pickle.load(fh)  # noqa: S301 - trusted files only, explicitly asked for
    json_path = json_path or os.path.join(os.path.dirname(os.path.abspath(pkl_path)), NORM_STATS_FILE)
    return save_norm_stats(vn, json_path)


def versions(extra: dict | None = None) -> dict:
    """Package versions, git commit and the run's numbers (versions.json)."""
    out = {"python": platform.python_version(), "platform": platform.platform(), "cpu_count": os.cpu_count()}
    for name, dist in (("numpy", "numpy"), ("numba", "numba"), ("torch", "torch"), ("stable_baselines3",
                       "stable-baselines3"), ("sb3_contrib", "sb3-contrib"), ("gymnasium", "gymnasium"),
                       ("hydro_omf", "hydro-omf")):
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = None
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if out["hydro_omf"] is None:  # run from a checkout (PYTHONPATH=.) without pip install
        try:
            import tomllib
            with open(os.path.join(root, "pyproject.toml"), "rb") as fh:
                out["hydro_omf"] = tomllib.load(fh)["project"]["version"]
        except (OSError, KeyError, ImportError, ValueError):
            pass
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip() != ""
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, None
    out["git_commit"], out["git_dirty"] = commit, dirty
    try:
        import torch
        out["torch_threads"] = torch.get_num_threads()
    except ImportError:
        pass
    out.update(extra or {})
    return out
