"""Amplitude of the command-minus-position error per frequency band, with exceedance counters.

Idea and source: Boeing US 2009/0048689 A1 and US 9,213,323 (see docs/references.md#industry-anchors):
the amplitude of the command-minus-position error is checked against an amplitude limit per frequency
band, with exceedance counters, because sustained surface oscillation spends fatigue life. Here the
bands and limits come from this model's damage map (docs/damage_map.md): damaging OMFs sit in
~0.24-8 Hz (the low lug band) and ~52-58 Hz (the coupled surface/actuator resonance).

Per lane: the ram command x_cmd is inferred from the surface command through the nominal kinematics
(:func:`monitors.residual.ram_command_in`; + command retracts the ram), passed through a first-order
lag of ``reference_lag_s`` (the closed position loop's response, so that manoeuvres do not count as
error), and e = x_ref - LVDT. For each band e is band-pass filtered (4th-order Butterworth) and its
amplitude estimated as sqrt(2) x RMS over a sliding exponential window of ``periods`` periods of the
band's lowest frequency. A step (20 ms) whose amplitude exceeds the band's limit increments that
lane's band counter, other steps decrement it by ``decay``; a counter reaching ``count`` steps
declares an OMF. The lane with the larger ratio amplitude / limit in the tripping band is passivated;
when the two lanes are within ``isolation_margin`` of each other (an LVDT failure moves both rams, the
error shows on both) the lane whose error the on-board valve model (:class:`monitors.residual.ValveModel`)
explains worst is taken.
"""
from __future__ import annotations

import numpy as np

from .base import COMMAND, FRAME_PERIOD_S, LVDT, MODE
from .residual import SOSFilter, ValveModel, bandpass_sections, new_blocks, ram_command_in

DEFAULT_BANDS = ((0.2, 10.0), (45.0, 65.0))  # Hz: the damage map's two lug bands, widened
DEFAULT_LIMITS = (0.05, 0.01)  # in: error amplitude limits per band


class BandAmplitudeMonitor:
    """Parameters (defaults tuned on ``dev`` flights with ``evaluate/benchmark/tuning.py``):

    * ``bands_hz`` = ((0.2, 10), (45, 65)); ``limits_in`` = (0.05, 0.01): amplitude limit per band (in);
    * ``periods`` = 1.0: RMS window in periods of the band's lower edge (>= 40 ms);
    * ``count`` = 5 steps (100 ms) to declare, ``decay`` = 1 per step below the limit;
    * ``reference_lag_s`` = 0.03: first-order lag from the ram command to the expected position;
    * ``isolation_margin`` = 1.3; ``decision_frames`` = None (the whole observation is new each step).
    """

    name = "band_amplitude"

    def __init__(self, bands_hz=DEFAULT_BANDS, limits_in=DEFAULT_LIMITS, periods: float = 1.0, count: int = 5,
                 decay: float = 1.0, reference_lag_s: float = 0.03, isolation_margin: float = 1.3,
                 decision_frames: int | None = None):
        self.bands = tuple(tuple(map(float, b)) for b in bands_hz)
        self.limits = np.asarray(limits_in, dtype=np.float64)
        if len(self.limits) != len(self.bands):
            raise ValueError("limits_in needs one limit per band")
        self.filters = [SOSFilter(bandpass_sections(lo, hi), 2) for lo, hi in self.bands]
        win = np.array([max(0.04, periods / lo) for lo, _ in self.bands])
        self.beta = FRAME_PERIOD_S / win  # per-frame EMA weight of e^2
        self.count_needed, self.decay = float(count), float(decay)
        self.lag_a = FRAME_PERIOD_S / max(float(reference_lag_s), FRAME_PERIOD_S)
        self.isolation_margin = float(isolation_margin)
        self.decision_frames = decision_frames
        self.model = ValveModel()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        for flt in self.filters:
            flt.reset()
        self.model.reset()
        self.ms = np.zeros((len(self.bands), 2))
        self.counter = np.zeros((len(self.bands), 2))
        self.x_ref = None
        self.unexplained = np.zeros(2)
        self.decided = 0

    def _reference(self, cmd_deg: np.ndarray) -> np.ndarray:
        x = ram_command_in(cmd_deg)
        out = np.empty_like(x)
        y = x[0] if self.x_ref is None else self.x_ref
        for k in range(len(x)):  # a 10-frame block
            y += self.lag_a * (x[k] - y)
            out[k] = y
        self.x_ref = y
        return out

    def act(self, obs: np.ndarray) -> int:
        if self.decided:
            return self.decided
        f = new_blocks(obs, self.decision_frames)
        e = self._reference(f[:, COMMAND])[:, None] - f[:, list(LVDT)]
        r = self.model(f)
        self.unexplained += 0.1 * (np.mean(np.abs(r), axis=0) - self.unexplained)
        n = len(f)
        amp = np.zeros_like(self.ms)
        for b, flt in enumerate(self.filters):
            y = flt(e)
            w = (1 - self.beta[b]) ** np.arange(n - 1, -1, -1)  # EMA of y^2 over the block
            self.ms[b] = (1 - self.beta[b]) ** n * self.ms[b] + self.beta[b] * (w[:, None] * y * y).sum(axis=0)
            amp[b] = np.sqrt(2 * self.ms[b])
        over = amp > self.limits[:, None]
        self.counter = np.where(over, self.counter + 1, np.maximum(0.0, self.counter - self.decay))
        trip = self.counter >= self.count_needed
        if not trip.any():
            return 0
        active = f[-1, list(MODE)] < 0.5
        b = int(np.argmax(np.where(trip, self.counter, -1).max(axis=1)))
        ratio = amp[b] / self.limits[b]
        hi, lo = max(ratio), min(ratio)
        if hi > self.isolation_margin * lo:
            score = ratio
        else:
            score = self.unexplained
        self.decided = int(np.argmax(np.where(active, score, -np.inf))) + 1
        return self.decided
