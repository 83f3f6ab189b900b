"""Derived observation features, shared by a policy's training and its scoring as a monitor
(the training config's run key ``features``).

``features: valve_residual`` appends ``N_VALVE_FEATURES`` numbers to every observation, computed
from the raw (un-normalised) window with the on-board valve model of ``monitors.force_fight``
(``monitors.residual.ValveModel``, the same code and parameters), one model per plant, fed the
step's new ``decision_frames`` frames:

====  =====================================================================================
 0-1  running mean of |LVDT - estimate| per lane, in (force_fight's isolation signal, 0.2 s)
 2    (u1 - u2) / (u1 + u2 + 1e-3): which lane the model explains worse (-1 .. 1)
 3-4  this step's mean |LVDT - estimate| per lane, in
 5    this step's mean force-fight level 0.5 A (dP1 - dP2) / 2000 lbf (signed)
 6    this step's max |force-fight| / 2000 lbf
 7    force_fight's leaky persistence counter / its declaring level (>= 1: force_fight would act)
 8    (u1 - u2) / (u1 + u2 + 1e-3) x min(counter, 1): the isolation vote gated by the detection
====  =====================================================================================

Training applies it with ``train.features.ValveResidualVecEnv`` (a VecEnvWrapper between VecMonitor
and VecNormalize, so VecNormalize scales the features with the rest); ``monitors.policy.ObservationAdapter``
applies the same :class:`ValveResidualFeatures` (n = 1) to the rebuilt window before normalising,
so a policy is scored on exactly the features it was trained on. Only numpy and the monitors are imported.
"""
from __future__ import annotations

import numpy as np

from hydro_env.env_core import FEATURE_SCALE, FEATURES
from .base import DELTA_P
from .force_fight import ForceFightMonitor
from .residual import ValveModel

FEATURE_SETS = ("valve_residual",)
N_VALVE_FEATURES = 9
_NF = len(FEATURES)


def n_features(name: str | None) -> int:
    if name is None:
        return 0
    if name not in FEATURE_SETS:
        raise ValueError(f"features: unknown feature set {name!r}; allowed: {list(FEATURE_SETS)} or none")
    return N_VALVE_FEATURES


class ValveResidualFeatures:
    """force_fight's valve-model residual and force-fight counter for ``n`` plants (state per plant)."""

    def __init__(self, n: int, decision_frames: int = 10):
        self.n, self.decision_frames = int(n), int(decision_frames)
        ref = ForceFightMonitor()  # its tuned parameters, so the features follow the monitor
        self.threshold, self.ratio, self.leak = ref.threshold_lbf, ref.ratio, ref.leak
        self.persist, self.ap = ref.persist_frames, ref.ap
        self.alpha = ref.alpha * self.decision_frames / 10.0
        self.models = [ValveModel() for _ in range(self.n)]
        self.unexplained = np.zeros((self.n, 2))
        self.count = np.zeros(self.n)

    def reset(self, i: int | None = None) -> None:
        idx = range(self.n) if i is None else [int(i)]
        for k in idx:
            self.models[k].reset()
            self.unexplained[k] = 0.0
            self.count[k] = 0.0

    def __call__(self, windows: np.ndarray) -> np.ndarray:
        """(n, window_frames * 9) raw observations -> (n, 9) float32 features (state advanced)."""
        w = np.asarray(windows, dtype=np.float64).reshape(self.n, -1, _NF)[:, -self.decision_frames:] * FEATURE_SCALE
        out = np.empty((self.n, N_VALVE_FEATURES))
        nfr = w.shape[1]
        for k in range(self.n):
            f = w[k]
            r = np.abs(self.models[k](f))
            blk = r.mean(axis=0)
            self.unexplained[k] += self.alpha * (blk - self.unexplained[k])
            dp = f[:, list(DELTA_P)]
            ff = 0.5 * self.ap * (dp[:, 0] - dp[:, 1])
            fs = 0.5 * self.ap * (dp[:, 0] + dp[:, 1])
            hit = (np.abs(ff) > self.threshold) & (np.abs(ff) > self.ratio * np.abs(fs))
            nh = int(hit.sum())
            self.count[k] = max(0.0, self.count[k] + nh - self.leak * (nfr - nh))
            u = self.unexplained[k]
            asym = (u[0] - u[1]) / (u[0] + u[1] + 1e-3)
            c = self.count[k] / self.persist
            out[k] = (u[0], u[1], asym, blk[0], blk[1], ff.mean() / self.threshold,
                      np.abs(ff).max() / self.threshold, c, asym * min(c, 1.0))
        return out.astype(np.float32)


def make_features(name: str | None, n: int, decision_frames: int = 10):
    if n_features(name) == 0:
        return None
    return ValveResidualFeatures(n, decision_frames)
