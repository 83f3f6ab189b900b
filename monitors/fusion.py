"""Fusion monitor: the amplitude of the *oscillating* force fight, a residual oscillation counter and
a cross-lane vote of three per-lane symptoms, with persistence rules that guard the healthy lane.

Ideas and sources (docs/references.md#industry-anchors; the thesis: docs/references.md#the-source):

* Constantino (ITA 2010) 1.2: two active actuators are never perfectly aligned, so a healthy pair
  always fights and the structure is designed for that predicted level; an OMF is a failure that
  makes the force fight *oscillate* and spends the fatigue life (4.1.1: a healthy 15 deg step with
  ff_gen.m tolerances ends at a 2728 lbf fight; 4.3: the full force fight at low frequency). Hence
  detection on the high-passed force fight, whatever the static fight and the shared load;
* amplitude against a limit, with exceedance counters (Boeing US 2009/0048689 A1, US 9,213,323), and
  a confirmation time before a failure is declared (Goupil, Control Engineering Practice 2010/2011);
* the analytical-redundancy residual (LVDT minus an on-board valve model) with an oscillation counter
  of alternating threshold crossings (Goupil 2010/2011; Lavigne, Zolghadri, Goupil, Simon, IJCAS 2011);
* isolation by comparing each lane with its own model and with the other lane (a cross-lane
  comparison: both lanes get the same position command and drive the same surface).

Detection, four channels:

* ``fight``: F_ff = Ap (dP_1 - dP_2) / 2 (lbf; the shared hinge-moment load cancels), 2nd-order
  high-pass at ``fight_highpass_hz``, amplitude sqrt(2) x RMS over an exponential window of
  ``fight_tau_s``, against ``fight_threshold_lbf``, with a leaky counter (up one per frame above the
  limit, down ``leak`` per frame below) that declares at ``fight_persist_s``. The quasi-static
  fight of a healthy pair (up to ~2400 lbf at full deflection on dev, which tripped ``force_fight``'s
  level test on dev) is removed by the high-pass; a spring rupture under a large shared load, where
  |F_ff| > 1.5 |F_sum| rarely holds (``force_fight``'s miss), keeps an oscillating fight of about
  3000 lbf.
* ``stall``: the raw |F_ff| above ``stall_threshold_lbf`` (4000 lbf, about 70 % of the full force
  fight; healthy dev flights hold at most 2440 lbf for 0.1 s, the thesis's healthy 15 deg step ends
  at 2728 lbf) for ``stall_persist_s``: a slow (<~0.3 Hz) full fight that the 1 Hz high-pass
  attenuates. It passivates only on a clear vote (|score| >= ``isolation_margin``).
* ``vote``: the isolation score below held beyond +-``vote_threshold`` with one sign for
  ``vote_persist_s``: a lane that stays much less consistent than its twin has failed, even when
  the fight is small (LVDT and current oscillations of a few Hz and up).
* ``residual``: the valve-model residual band-passed 0.15-80 Hz, ``residual_crossings`` alternating
  crossings of +-``residual_threshold_in`` with gaps under ``residual_window_s`` (``residual``'s
  counter), for slow current oscillations; it passivates only while |score| >= ``vote_threshold``.

Isolation: three per-lane symptoms, each a mean square over an exponential window of
``isolation_tau_s``, compared between the lanes:

* ``r``: the valve-model residual (LVDT minus the position the lane's own commanded current and dP
  explain, :class:`monitors.residual.ValveModel`), band-passed 0.3-80 Hz: a current failure or a
  broken feedback spring moves the ram otherwise than the commanded current says; an LVDT failure
  reads a position the ram does not have;
* ``e``: the lane's position error, lagged ram command minus LVDT, band-passed 0.3-80 Hz: the failed
  lane's loop is the disturbed one, the healthy LVDT keeps following the command;
* ``j``: the LVDT's second difference frame to frame: a lying LVDT jumps and wobbles in ways the ram,
  tied to the other one through the surface, cannot (on the healthy flights of the benchmark's dev
  suite its log10 ratio stays below 0.1), and the directly driven ram of a current failure shakes
  more than the back-driven one.

score = sum_k w_k log10(RMS_k,lane1 / RMS_k,lane2) (> 0: lane 1 looks failed). At a ``fight``
alarm the lane the score points at is passivated at once if |score| >= ``isolation_margin``, else
``isolation_wait_s`` later whatever its sign (a damaging fight spends the budget in ~0.8 s at
best: the decision may not wait long). The other channels passivate only on a clear vote (``stall``:
|score| >= ``isolation_margin``; ``residual``: >= ``vote_threshold``): an unclear vote waits rather
than risk the healthy lane.

Tuning (``python -m evaluate.benchmark.tuning fusion``, 400 public dev flights, replayed): healthy flights reach
a fight amplitude of 1069 lbf, hold a raw fight of 2440 lbf for 0.1 s and |score| 0.60 for 0.3 s at
most; damaging spring ruptures and solid failures reach >= 2887 lbf of fight amplitude before their
budget is spent (three damaging mid-frequency current failures reach only 1562-2432 lbf: the vote
takes them). The fight and vote limits are about twice the healthy maximum, the stall limit 1.6
times. Weights (1, 1, 1) or (1, 1, 2) made one false passivation at the same vote limit.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .base import COMMAND, DELTA_P, FRAME_PERIOD_S, LVDT, MODE
from .residual import (PISTON_AREA_IN2, SOSFilter, ValveModel, _biquad, _oscillation_block, bandpass_sections,
                       new_blocks, ram_command_in)


@njit(cache=True)
def _ema_square(y, ms0, b):
    out = np.empty(y.shape[0])
    m = ms0
    for k in range(y.shape[0]):
        m += b * (y[k] * y[k] - m)
        out[k] = m
    return out


class _Amplitude:
    """sqrt(2) x RMS of a high-passed signal over an exponential window, fed block by block."""

    def __init__(self, highpass_hz: float, tau_s: float):
        self.filter = SOSFilter([_biquad("highpass", highpass_hz)], 1)
        self.b = min(1.0, FRAME_PERIOD_S / max(float(tau_s), FRAME_PERIOD_S))
        self.reset()

    def reset(self):
        self.filter.reset()
        self.ms = 0.0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        ms = _ema_square(self.filter(x[:, None])[:, 0], self.ms, self.b)
        self.ms = float(ms[-1])
        return np.sqrt(2 * ms)


class FusionMonitor:
    """Parameters (defaults tuned on ``dev`` flights with ``evaluate/benchmark/tuning.py``):

    * ``fight_threshold_lbf`` = 2000: amplitude of the high-passed force fight (healthy dev flights
      <= 1069 lbf, damaging OMFs mostly >= 2900 lbf before their budget is spent); ``fight_highpass_hz`` = 1.0,
      ``fight_tau_s`` = 0.1 (RMS window), ``fight_persist_s`` = 0.06, ``leak`` = 0.5 per frame below;
    * ``stall_threshold_lbf`` = 4000 (0: off), ``stall_persist_s`` = 0.1: the raw force fight held;
    * ``isolation_margin`` = 0.3 and ``isolation_wait_s`` = 0.3: after a fight alarm the vote decides
      at once if |score| >= the margin, else after the wait whatever its sign;
    * ``vote_threshold`` = 1.2, ``vote_persist_s`` = 0.3: |score| above the threshold for that long
      declares and isolates by itself (healthy dev flights: <= 0.60 for 0.3 s); a residual alarm
      passivates once |score| >= ``vote_threshold`` too;
    * ``weights`` = (0.5, 0.5, 2.0) for (r, e, j), ``isolation_tau_s`` = 0.3 (mean-square window);
    * ``residual_threshold_in`` = 0.1, ``residual_crossings`` = 3 (0: channel off),
      ``residual_window_s`` = 3.0: the residual oscillation counter (as ``residual``);
    * ``reference_lag_s`` = 0.03: the lag from the ram command to the expected position (as
      ``band_amplitude``);
    * ``piston_area_in2`` = 2.0; ``decision_frames`` = None (the whole observation is new each step).
    """

    name = "fusion"

    def __init__(self, fight_threshold_lbf: float = 2000.0, fight_highpass_hz: float = 1.0, fight_tau_s: float = 0.1,
                 fight_persist_s: float = 0.06, leak: float = 0.5, stall_threshold_lbf: float = 4000.0,
                 stall_persist_s: float = 0.1, isolation_margin: float = 0.3,
                 isolation_wait_s: float = 0.3, vote_threshold: float = 1.2, vote_persist_s: float = 0.3,
                 weights=(0.5, 0.5, 2.0), isolation_tau_s: float = 0.3, residual_threshold_in: float = 0.1,
                 residual_crossings: int = 3, residual_window_s: float = 3.0, reference_lag_s: float = 0.03,
                 piston_area_in2: float = PISTON_AREA_IN2, decision_frames: int | None = None):
        self.fight = _Amplitude(fight_highpass_hz, fight_tau_s)
        self.fight_threshold = float(fight_threshold_lbf)
        self.fight_persist = float(fight_persist_s) / FRAME_PERIOD_S
        self.leak = float(leak)
        self.stall_threshold = float(stall_threshold_lbf)
        self.stall_persist = float(stall_persist_s) / FRAME_PERIOD_S
        self.margin = float(isolation_margin)
        self.wait_frames = float(isolation_wait_s) / FRAME_PERIOD_S
        self.vote_threshold = float(vote_threshold)
        self.vote_persist = float(vote_persist_s) / FRAME_PERIOD_S
        self.weights = np.asarray(weights, dtype=np.float64)
        if self.weights.shape != (3,):
            raise ValueError("weights: three numbers, for the residual, position-error and LVDT-jerk symptoms")
        self.beta = min(1.0, FRAME_PERIOD_S / max(float(isolation_tau_s), FRAME_PERIOD_S))
        self.res_thr, self.res_n = float(residual_threshold_in), int(residual_crossings)
        self.res_window = float(residual_window_s) / FRAME_PERIOD_S
        self.lag_a = FRAME_PERIOD_S / max(float(reference_lag_s), FRAME_PERIOD_S)
        self.ap = float(piston_area_in2)
        self.decision_frames = decision_frames
        self.model = ValveModel()
        self.res_bp = SOSFilter(bandpass_sections(0.15, 80.0), 2)
        self.iso_r = SOSFilter(bandpass_sections(0.3, 80.0), 2)
        self.iso_e = SOSFilter(bandpass_sections(0.3, 80.0), 2)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        for m in (self.model, self.fight, self.res_bp, self.iso_r, self.iso_e):
            m.reset()
        self.osc = np.zeros((2, 3))  # residual oscillation counter state per lane
        self.count = 0.0  # fight persistence counter (frames)
        self.stall_count = 0.0  # frames the raw fight has stayed above stall_threshold_lbf
        self.vote_frames, self.vote_sign = 0.0, 0  # how long |score| >= vote_threshold with one sign
        self.ms = np.full((3, 2), 1e-14)  # mean squares of r, e, j per lane
        self.tail = None  # last two LVDT frames (second difference across blocks)
        self.x_ref = None
        self.fight_frames = -1.0  # frames since the fight alarm (-1: none)
        self.alarm = ""  # the channel that passivated: fight, stall, vote or residual
        self.decided = 0

    # ------------------------------------------------------------------ pieces
    def _reference(self, cmd_deg: np.ndarray) -> np.ndarray:
        x = ram_command_in(cmd_deg)
        out = np.empty_like(x)
        y = x[0] if self.x_ref is None else self.x_ref
        for k in range(len(x)):
            y += self.lag_a * (x[k] - y)
            out[k] = y
        self.x_ref = y
        return out

    def _mean_square(self, i: int, x: np.ndarray) -> None:
        n = len(x)
        w = (1 - self.beta) ** np.arange(n - 1, -1, -1)
        self.ms[i] = (1 - self.beta) ** n * self.ms[i] + self.beta * (w[:, None] * x * x).sum(axis=0)

    def score(self) -> tuple[float, np.ndarray]:
        """The isolation vote (> 0: lane 1 looks failed) and its three terms, log10 of the lanes'
        RMS ratio of (r, e, j)."""
        lr = 0.5 * np.log10(self.ms[:, 0] / self.ms[:, 1])  # log10 of the RMS ratio
        return float(self.weights @ lr), lr

    # ------------------------------------------------------------------ step
    def act(self, obs: np.ndarray) -> int:
        if self.decided:
            return self.decided
        f = new_blocks(obs, self.decision_frames)
        n = len(f)
        lv = f[:, list(LVDT)]
        dp = f[:, list(DELTA_P)]
        r = self.model(f)
        # isolation evidence, accumulated all flight long
        self._mean_square(0, self.iso_r(r))
        self._mean_square(1, self.iso_e(self._reference(f[:, COMMAND])[:, None] - lv))
        x = lv if self.tail is None else np.vstack([self.tail, lv])
        self.tail = x[-2:]
        if len(x) > 2:
            self._mean_square(2, np.diff(x, 2, axis=0))
        s, _ = self.score()
        # detection channels
        ff = 0.5 * self.ap * (dp[:, 0] - dp[:, 1])
        over = int((self.fight(ff) > self.fight_threshold).sum())
        self.count = max(0.0, self.count + over - self.leak * (n - over))
        if self.fight_frames < 0 and self.count >= self.fight_persist:
            self.fight_frames = 0.0
        stall = False
        if self.stall_threshold > 0:
            held = np.abs(ff) > self.stall_threshold
            if held.all():
                self.stall_count += n
            else:  # the run of frames above the limit at the end of the block
                self.stall_count = float(np.argmin(held[::-1]))
            stall = self.stall_count >= self.stall_persist
        residual = False
        if self.res_n > 0:
            residual = bool(np.any(_oscillation_block(self.res_bp(r), self.res_thr, self.osc, self.res_window)
                                   >= self.res_n))
        sg = 1 if s >= self.vote_threshold else (-1 if s <= -self.vote_threshold else 0)
        self.vote_frames = (self.vote_frames + n if sg == self.vote_sign else n) if sg else 0.0
        self.vote_sign = sg
        # decision
        if self.fight_frames >= 0:
            self.fight_frames += n
            go, why = abs(s) >= self.margin or self.fight_frames > self.wait_frames, "fight"
        elif stall and abs(s) >= self.margin:
            go, why = True, "stall"
        elif sg and self.vote_frames >= self.vote_persist:
            go, why = True, "vote"
        elif sg and residual:
            go, why = True, "residual"
        else:
            return 0
        lane = 1 if s > 0 else 2
        if go and f[-1, MODE[lane - 1]] < 0.5:
            self.decided, self.alarm = lane, why
        return self.decided
