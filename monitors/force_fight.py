"""Force-fight monitor: the two actuators' hydraulic forces oppose each other, with a persistence counter.

Idea and source: the force fight between active-active actuators on one surface is what spends the
fatigue budget (Constantino, ITA 2010, 4.3; docs/damage_map.md); flight-control monitors that declare a
failure only after the symptom persists for a confirmation time follow Goupil (Control Engineering
Practice 2010/2011) and the exceedance counters of Boeing US 2009/0048689 A1 / US 9,213,323 (see
docs/references.md#industry-anchors). Healthy lanes share the hinge moment (the two forces
Ap dP_1 and Ap dP_2 are alike: the sum is large, the difference small); an oscillating lane fights
the healthy one (the sum small, the difference large).

Detection: the force fight F_ff = Ap (dP_1 - dP_2) / 2 (lbf, Ap = 2 in2) and the shared load
F_sum = Ap (dP_1 + dP_2) / 2. A frame counts when |F_ff| > ``threshold_lbf`` and
|F_ff| > ``ratio`` |F_sum|; a leaky counter (up one per counting frame, down ``leak`` per other frame)
declares an OMF at ``persist_s`` of counting. Isolation, "the lane that leads": the lane whose LVDT
motion the on-board valve model (:class:`monitors.residual.ValveModel`, driven by the lane's own
commanded current and pressure difference) explains worst (largest mean |LVDT - estimate| over the
window). A current failure moves the ram otherwise than its commanded current says; an LVDT failure
reads a position the ram does not have. (An earlier rule that first picked a lane whose pressure
difference opposes its own current was dropped: in a force fight the back-driven healthy lane also
fights its current. On the dev suite's 100 OMF flights it made 6 wrong-lane isolations against 2
without it, and caught 29 against 30 of the 32 damaging OMFs; ``python -m evaluate benchmark --suite
dev --monitors force_fight``.)
"""
from __future__ import annotations

import numpy as np

from .base import DELTA_P, FRAME_PERIOD_S, MODE
from .residual import PISTON_AREA_IN2, ValveModel, new_blocks


class ForceFightMonitor:
    """Parameters (defaults tuned on ``dev`` flights with ``evaluate/benchmark/tuning.py``):

    * ``threshold_lbf`` = 2000: force-fight level (healthy flights stay below ~1200 lbf: 600 psi);
    * ``ratio`` = 1.5: |F_ff| must also exceed ``ratio`` x |F_sum| (opposing, not sharing, forces);
    * ``persist_s`` = 0.1: counting time that declares an OMF; ``leak`` = 0.5: counter decay per frame;
    * ``isolation_window_s`` = 0.2: the window the isolation means are taken over;
    * ``piston_area_in2`` = 2.0; ``decision_frames`` = None (the whole observation is new each step).
    """

    name = "force_fight"

    def __init__(self, threshold_lbf: float = 2000.0, ratio: float = 1.5, persist_s: float = 0.1,
                 leak: float = 0.5, isolation_window_s: float = 0.2, piston_area_in2: float = PISTON_AREA_IN2,
                 decision_frames: int | None = None):
        self.threshold_lbf, self.ratio, self.leak = float(threshold_lbf), float(ratio), float(leak)
        self.persist_frames = float(persist_s) / FRAME_PERIOD_S
        self.alpha = min(1.0, 10 * FRAME_PERIOD_S / max(float(isolation_window_s), 1e-9))  # per 10-frame block
        self.ap = float(piston_area_in2)
        self.decision_frames = decision_frames
        self.model = ValveModel()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.model.reset()
        self.count = 0.0
        self.unexplained = np.zeros(2)  # running mean of |LVDT - model|
        self.decided = 0

    def act(self, obs: np.ndarray) -> int:
        if self.decided:
            return self.decided
        f = new_blocks(obs, self.decision_frames)
        dp = f[:, list(DELTA_P)]
        r = self.model(f)
        a = self.alpha * len(f) / 10.0
        self.unexplained += a * (np.mean(np.abs(r), axis=0) - self.unexplained)
        ff = 0.5 * self.ap * (dp[:, 0] - dp[:, 1])
        fs = 0.5 * self.ap * (dp[:, 0] + dp[:, 1])
        hit = (np.abs(ff) > self.threshold_lbf) & (np.abs(ff) > self.ratio * np.abs(fs))
        n = int(hit.sum())
        self.count = max(0.0, self.count + n - self.leak * (len(f) - n))
        if self.count < self.persist_frames:
            return 0
        active = f[-1, list(MODE)] < 0.5
        score = np.where(active, self.unexplained, -np.inf)
        self.decided = int(np.argmax(score)) + 1
        return self.decided
