"""Stable-Baselines3 training of OMF detection policies on the natively batched env (``python -m train``).

``python -m train --algo ppo|recurrent-ppo|dqn [--config FILE] [--total-steps N] [--n-envs N] [--seed S]
[--out DIR] [--resume CHECKPOINT]``; configs in rl-zoo3 style ship in ``train/configs/``; the saved
run folder (model.zip, vecnormalize.pkl, config.yml, versions.json, best/, checkpoints/, tb/) is
described in ``train/trainer.py`` and docs/training.md. ``python -m train.export RUN/model.zip DIR``
makes the small inference copy that ``policies/`` ships; ``monitors/policy_nets.py`` has the
lane-symmetric PPO policy (config ``policy: LaneSymmetricPolicy``).

Importing this package imports neither torch nor Stable-Baselines3; they are imported when a run
starts, with a clear message if the ``train`` extra is missing (``pip install torch==2.13.0 &&
pip install -e '.[train]'``).
"""
from .config import ALGOS, ConfigError, resolve

__all__ = ["ALGOS", "ConfigError", "resolve", "train"]


def train(*args, **kwargs):
    """:func:`train.trainer.train` (imported lazily)."""
    from .trainer import train as _train
    return _train(*args, **kwargs)
