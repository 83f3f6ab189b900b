"""Spectral monitor: a recursive (sliding, exponentially windowed) DFT bank with a persistence time.

Idea and source: the frequency-domain reading of the OFC problem, amplitude per frequency checked
against a limit per frequency (Boeing US 2009/0048689 A1, US 9,213,323), computed the way on-board
software computes single DFT bins cheaply: the Goertzel / recursive sliding DFT (one complex
accumulator per bin; Goertzel, Amer. Math. Monthly 1958), and confirmed over a persistence time as in
Goupil's oscillation counter (Control Engineering Practice 2010/2011); see
docs/references.md#industry-anchors.

Signals, per lane: the pressure difference's share of the force fight, (dP_k - dP_other) / 2 (psi:
the common hinge-moment load cancels, so manoeuvres and gusts do not count), and the LVDT residual of
the on-board valve model (:class:`monitors.residual.ValveModel`, in). Each bin b (``n_bins``
log-spaced in ``f_range_hz``) keeps X_b <- lambda_b X_b + (1 - lambda_b) x e^{-j w_b n} per frame,
lambda_b = exp(-Ts / tau_b), tau_b = ``periods`` / f_b clipped to ``tau_range_s``; 2|X_b| is the
amplitude of a sine at f_b. A step where some pressure bin exceeds ``pressure_threshold_psi`` adds
to a leaky persistence counter; ``persist_s`` of it declares an OMF. Isolation compares the lanes'
LVDT-residual amplitudes in the tripping bin (the failed lane's position is the one its model does
not explain), falling back to the whole residual band when both bins are within ``isolation_margin``.
"""
from __future__ import annotations

import numpy as np

from .base import DELTA_P, FRAME_PERIOD_S, MODE
from .residual import ValveModel, new_blocks


class SpectralMonitor:
    """Parameters (defaults tuned on ``dev`` flights with ``evaluate/benchmark/tuning.py``):

    * ``n_bins`` = 30 log-spaced bins over ``f_range_hz`` = (0.2, 100) Hz;
    * ``periods`` = 3.0 periods per bin window, clipped to ``tau_range_s`` = (0.03, 1.5) s;
    * ``pressure_threshold_psi`` = 600: bin amplitude of the pressure force-fight share;
    * ``persist_s`` = 0.1 of counting to declare, ``leak`` = 1.0 per quiet step;
    * ``isolation_margin`` = 1.2; ``decision_frames`` = None (the whole observation is new each step).
    """

    name = "spectral"

    def __init__(self, n_bins: int = 30, f_range_hz: tuple[float, float] = (0.2, 100.0), periods: float = 3.0,
                 tau_range_s: tuple[float, float] = (0.03, 1.5), pressure_threshold_psi: float = 600.0,
                 persist_s: float = 0.1, leak: float = 1.0, isolation_margin: float = 1.2,
                 decision_frames: int | None = None):
        self.freqs = np.geomspace(f_range_hz[0], f_range_hz[1], int(n_bins))
        tau = np.clip(float(periods) / self.freqs, tau_range_s[0], tau_range_s[1])
        self.lam = np.exp(-FRAME_PERIOD_S / tau)
        self.w = 2 * np.pi * self.freqs * FRAME_PERIOD_S  # rad per frame
        self.threshold = float(pressure_threshold_psi)
        self.persist_steps = float(persist_s) / (10 * FRAME_PERIOD_S)
        self.leak, self.isolation_margin = float(leak), float(isolation_margin)
        self.decision_frames = decision_frames
        self.model = ValveModel()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.model.reset()
        self.n = 0  # frames seen
        self.Xp = np.zeros((len(self.freqs), 2), dtype=np.complex128)  # pressure share, per lane
        self.Xr = np.zeros((len(self.freqs), 2), dtype=np.complex128)  # LVDT residual, per lane
        self.count = 0.0
        self.decided = 0

    def _update(self, X: np.ndarray, x: np.ndarray) -> np.ndarray:
        n = x.shape[0]
        k = np.arange(n)
        ph = np.exp(-1j * np.outer(self.w, (self.n + k) % 10_000_000))  # (bins, n)
        wts = (1 - self.lam)[:, None] * self.lam[:, None] ** (n - 1 - k)[None, :]
        X *= (self.lam ** n)[:, None]
        X += (wts * ph) @ x
        return 2 * np.abs(X)

    def act(self, obs: np.ndarray) -> int:
        if self.decided:
            return self.decided
        f = new_blocks(obs, self.decision_frames)
        dp = f[:, list(DELTA_P)]
        share = 0.5 * np.column_stack([dp[:, 0] - dp[:, 1], dp[:, 1] - dp[:, 0]])
        r = self.model(f)
        amp_p = self._update(self.Xp, share)
        amp_r = self._update(self.Xr, r)
        self.n += len(f)
        peak = amp_p[:, 0]  # the two lanes' shares are equal and opposite
        over = peak > self.threshold
        self.count = self.count + 1 if over.any() else max(0.0, self.count - self.leak)
        if self.count < self.persist_steps:
            return 0
        b = int(np.argmax(peak / self.threshold))
        score = amp_r[b]
        if max(score) < self.isolation_margin * min(score):
            score = amp_r.sum(axis=0)
        active = f[-1, list(MODE)] < 0.5
        self.decided = int(np.argmax(np.where(active, score, -np.inf))) + 1
        return self.decided
